"""Fig. 9: five flyers (paper Sec. III.E): lattice, bonds and resonant amplification.

A = 3 cm, f = 2.5 Hz, tau = 0.5 s.  Three ensembles:

Ring (Fig. 9a-c)
    Five flyers in a cyclic domain of C = 92 cm, started as a uniform ring at
    the theoretical steady spacing of a ring of this length
    (``fl.theory.self_interacting_spacings`` with L = C/5) and its speed.
    S_mean is the mean spacing of all five bonds over a quasi-steady window
    [``RING_SETTLE``, min(end, breakup - ``RING_MARGIN``)].  Note the
    geometry: five bonds of 1 + 1/6 wavelengths at U* would need 155 cm, so
    in 92 cm the ring flies slower than U* (about 0.63 U*) at the spacing
    where the ring's averaged balance closes, S ~ 1.10 - the paper's
    "S ~ 1 + 1/6".  With the mass chosen below this uniform ring is unstable in
    the model: seeded only by round-off and the start-up transient,
    positional oscillations grow around the ring (about 0.75 per second once
    visible) and it collides after about 50 s (``ring_breakup_time``; a 1 %
    perturbation of the gaps breaks it within 6 s).  A light ring (M* = 0.05)
    is stable; the paper's ring survives its [70, 100] s window, so its mass
    was probably lighter than the one that gives f_R = 0.77 Hz.

DC force-displacement, open (Fig. 9d)
    An open chain of five at the bond's equilibrium S* (finite tau); a steady
    force F on flyer n = 2..5 (one ensemble over n and F), applied in
    ``LOAD_STEPS`` equal DC steps and held.  On a collision behind the loaded
    flyer the chain is truncated (``on_collision="truncate"``), so flyer n's
    own bond decides its curve.  Theory: paper Eq. eqmF.

AC forcing of the leader, open (Fig. 9e)
    An open chain of five, a force a_AC sin(2 pi f_p t) on the leader, one
    formation per forcing frequency f_p plus an unforced twin.  Because the
    coupling is one-way, flyer N of a chain of five moves exactly as the last
    flyer of a chain of N, so one ensemble gives sigma(S_N) of the groups
    N = 2..5.  sigma(S_N) is the standard deviation of S_N over whole forcing
    periods after the transient; it contains the flapping-induced floor
    sigma_0 (the unforced twin's).  The peak of sigma(S_5) (refined with a
    parabola) is compared with f_R = sqrt(k/M)/(2 pi) (paper Eq. fRresonance).
    Also overlaid: the linearised delayed chain (``fl.theory.linear_chain``,
    ``transfer_function``), sqrt(sigma_0^2 + |dS_N|^2/2).

Parameter choices (where the paper is silent; listed in experiments/GALLERY.md)
    Mass M = 29.4 g (M* = 0.267), chosen so that the paper's theoretical
    resonance is 0.77 Hz (``fl.theory.mass_for_resonance`` at the finite-tau
    state S* = 1.22); the simulated peak is then compared with the paper's
    0.6-0.7 Hz.  a_AC = 0.05 F0: large enough that the forced response stands
    well above the flapping floor sigma_0 ~ 0.06, small enough that no bond
    breaks.  The paper gives neither.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _common as C

NAME = "five"
FIGURE = "Fig. 9"

# ---- parameter block -------------------------------------------------------------
AMPLITUDE = 3.0        # cm
FREQUENCY = 2.5        # Hz
N_FLYERS = 5
RING_LENGTH = 92.0     # cm (paper)
RESONANCE_TARGET = 0.77  # Hz, the paper's theoretical f_R
AC_AMPLITUDE = 0.05    # F0
DT = 1.0 / 160.0       # s, 64 steps per flapping period
RING_SETTLE = 10.0     # s
RING_MARGIN = 10.0     # s before a breakup
LOAD_STEPS = 8
STAIR = 2.0            # s
HOLD = 14.0            # s
WINDOW = 1.2           # s, 3 flapping periods
AC_ON = 5.0            # s
AC_SETTLE = 25.0       # s after the forcing starts
FULL = dict(ring_t_end=100.0, dc_n_forces=48, ac_frequencies=list(np.round(np.arange(0.2, 1.401, 0.025), 4)),
            ac_t_end=70.0)
QUICK = dict(ring_t_end=60.0, dc_n_forces=10, ac_frequencies=list(np.round(np.arange(0.4, 1.001, 0.05), 4)),
             ac_t_end=50.0)


def _theory():
    """S*, mass, f_R and the strengths of the first bond (finite tau)."""
    import flonon_ti as fl
    ft = FREQUENCY * C.TAU
    stable, _ = fl.theory.equilibrium_spacings(ft, 3.0)
    s_star = float(stable[np.argmin(np.abs(stable - 7 / 6))])
    mass = float(fl.theory.mass_for_resonance(RESONANCE_TARGET, AMPLITUDE, FREQUENCY, s_star, ft, span=C.SPAN,
                                              rho=C.RHO, mu=C.MU, chord=C.CHORD, c_t=C.C_T, c_d=C.C_D))
    f_r = float(fl.theory.resonant_frequency(mass, AMPLITUDE, FREQUENCY, s_star, ft, span=C.SPAN, rho=C.RHO,
                                             mu=C.MU, chord=C.CHORD, c_t=C.C_T, c_d=C.C_D))
    strengths = fl.theory.bond_strengths(ft, 1)
    u_star = float(fl.theory.equilibrium_speed(AMPLITUDE, FREQUENCY, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D))
    s0_ring = float(fl.theory.noninteracting_spacing(RING_LENGTH / N_FLYERS, AMPLITUDE, FREQUENCY, C.RHO, C.MU,
                                                     C.CHORD, C.C_T, C.C_D))
    ring_stable, _ = fl.theory.self_interacting_spacings(s0_ring, ft, 3.0)
    s_ring = float(ring_stable[np.argmin(np.abs(ring_stable - 7 / 6))])
    return dict(f_tau=ft, s_star=s_star, mass=mass, f_r=f_r, compressive=float(strengths.compressive_strength[0]),
                tensile=float(strengths.tensile_strength[0]), u_star=u_star, s_ring=s_ring)


def _kw(th):
    return dict(n_flyers=N_FLYERS, **C.CGS, mass=th["mass"], amplitude=AMPLITUDE, frequency=FREQUENCY, dt=DT)


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    th = _theory()

    # Ring: uniform at the ring's steady spacing and speed.
    u_ring = FREQUENCY * RING_LENGTH / (N_FLYERS * th["s_ring"])
    ring = fl.simulate(**_kw(th), geometry="cyclic", length=RING_LENGTH, speed=u_ring, spacing=th["s_ring"],
                       t_end=p["ring_t_end"], save_every=0.05, stats_every=WINDOW)

    # DC: flyer n = 2..5 loaded with F, open chain.
    n_half = p["dc_n_forces"] // 2
    grid = np.concatenate([np.linspace(1.25 * th["tensile"], 0.0, n_half, endpoint=False),
                           np.linspace(0.0, 1.25 * th["compressive"], n_half + 1)])
    dc_flyer, dc_force = (a.ravel() for a in np.meshgrid(np.arange(2, N_FLYERS + 1), grid, indexing="ij"))
    forcing = [fl.DC(dc_flyer, dc_force / LOAD_STEPS, t_on=STAIR * (k + 1)) for k in range(LOAD_STEPS)]
    dc = fl.simulate(**_kw(th), geometry="open", spacing=th["s_star"], forcing=forcing, on_collision="truncate",
                     t_end=STAIR * LOAD_STEPS + HOLD, save_every=None, stats_every=WINDOW)

    # AC on the leader: one formation per forcing frequency, plus an unforced twin (last).
    fp = np.asarray(p["ac_frequencies"], float)
    ac_freq = np.concatenate([fp, [1.0]])
    ac_amp = np.concatenate([np.full(fp.size, AC_AMPLITUDE), [0.0]])
    ac = fl.simulate(**_kw(th), geometry="open", spacing=th["s_star"], on_collision="truncate",
                     forcing=[fl.AC(1, ac_amp, ac_freq, 0.0, AC_ON)], t_end=p["ac_t_end"], save_every=4 * DT,
                     stats_every=WINDOW)
    s_ac = ac.spacing
    t0 = AC_ON + AC_SETTLE
    sigma = np.full((ac_freq.size, N_FLYERS), np.nan)
    for k, fq in enumerate(ac_freq):
        # Whole forcing periods (and whole flapping periods for the twin) at the end of the run.
        period = 1.0 / fq
        n_per = int((p["ac_t_end"] - t0) // period)
        sel = ac.t >= p["ac_t_end"] - n_per * period - 1e-9
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            sigma[k] = np.nanstd(s_ac[k, sel, :], axis=0)

    params = dict(p, amplitude=AMPLITUDE, frequency=FREQUENCY, n_flyers=N_FLYERS, ring_length=RING_LENGTH,
                  resonance_target=RESONANCE_TARGET, mass=th["mass"], m_star=float(C.m_star_from_mass(th["mass"])),
                  ac_amplitude=AC_AMPLITUDE, dt=DT, ring_settle=RING_SETTLE, ring_margin=RING_MARGIN,
                  load_steps=LOAD_STEPS, stair=STAIR, hold=HOLD,
                  window=WINDOW, ac_on=AC_ON, ac_settle=AC_SETTLE, **C.CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Five flyers: a ring of C = 92 cm, DC force-displacement of flyers 2-5 "
                                   "and AC forcing of the leader (open chains).") as f:
        g = f.create_group("ring")
        C.put_result(g, ring, description="five flyers in a ring of 92 cm, trajectories every 0.05 s")
        C.put(g, "S_theory", th["s_ring"], "wavelengths", "steady spacing of a uniform ring (averaged balance)")
        g = f.create_group("dc")
        C.put_result(g.create_group("result"), dc, trajectories=False,
                     description="open chains of five, flyer n loaded with a staircase DC force")
        C.put(g, "flyer", dc_flyer, "", "loaded flyer n (1-based)", "formation")
        C.put(g, "force", dc_force, "F0", "final DC load (> 0: toward the upstream neighbour)", "formation")
        g = f.create_group("ac")
        C.put_result(g.create_group("result"), ac, trajectories=False,
                     description="open chains of five, AC force on the leader; last formation unforced")
        C.put(g, "forcing_frequency", ac_freq, "Hz", "f_p (the last formation is unforced)", "formation")
        C.put(g, "forcing_amplitude", ac_amp, "F0", "a_AC", "formation")
        C.put(g, "sigma_S", sigma, "wavelengths", "std of S_n over whole forcing periods after the transient",
              "formation, flyer")
        # Trajectories of a few forcing frequencies near the peak, for the figure.
        pick = np.unique(np.argsort(np.abs(ac_freq[:-1] - 0.68))[:1].tolist() + [ac_freq.size - 1])
        keep = ac.t >= t0
        C.put(g, "example_index", pick, "", "formations whose spacings are stored below", "example")
        C.put(g, "example_t", ac.t[keep], "s", "times of the stored spacings", "save")
        C.put(g, "example_S", s_ac[pick][:, keep, :], "wavelengths", "spacings S_n of the examples",
              "example, save, flyer")
        g = f.create_group("theory")
        for key, unit, text in (("s_star", "wavelengths", "equilibrium spacing of a bond (finite tau)"),
                                ("mass", "g", "flyer mass"), ("f_r", "Hz", "resonant frequency (Eq. fRresonance)"),
                                ("compressive", "F0", "compressive strength of the first bond"),
                                ("tensile", "F0", "tensile strength (negative)"),
                                ("u_star", "cm/s", "isolated speed U*"),
                                ("s_ring", "wavelengths", "steady spacing of the uniform ring")):
            C.put(g, key, th[key], unit, text)


# ---- analysis (reads only the file) ----------------------------------------------

def _load(h5_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        ring = C.read_group(f["ring"])
        ring["S_windows"] = f["ring/stats/S_mean"][()][0]
        ring["stats_t"] = f["ring/stats/t"][()]
        dc = C.read_group(f["dc"])
        dc["status"] = C.get(f["dc/result"], "status")
        dc["n_alive"] = f["dc/result/n_alive"][()]
        dc["S_windows"] = f["dc/result/stats/S_mean"][()]
        ac = C.read_group(f["ac"])
        ac["status"] = C.get(f["ac/result"], "status")
        th = C.read_group(f["theory"])
        p = C.read_parameters(f)
    # Ring spacings from the trajectories (leader's bond: to flyer 5 one lap ahead).
    x, u = ring["X"][0], ring["U"][0]
    s = np.empty_like(x)
    s[:, 1:] = (x[:, :-1] - x[:, 1:]) * FREQUENCY / u[:, :-1]
    s[:, 0] = (x[:, -1] + RING_LENGTH - x[:, 0]) * FREQUENCY / u[:, -1]
    ring["S"] = s
    breakup = float(ring["event_time"][0])
    end = p["ring_t_end"] if not np.isfinite(breakup) else min(p["ring_t_end"], breakup - RING_MARGIN)
    ring["window"] = (RING_SETTLE, max(end, RING_SETTLE + 2 * WINDOW))
    ring["breakup"] = breakup
    return ring, dc, ac, th, p


def _dc_curves(dc, th):
    """Per loaded flyer: (force, S_end) of the intact runs."""
    out = {}
    for n in np.unique(dc["flyer"]):
        sel = dc["flyer"] == n
        s = dc["S_windows"][sel][:, :, n - 1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            s_end = np.nanmean(s[:, -4:], axis=1)
        settled = np.abs(s[:, -1] - s[:, -2]) < 0.005
        alive = dc["n_alive"][sel] >= n
        intact = alive & settled & (np.abs(s_end - th["s_star"]) < 0.5)
        out[int(n)] = (dc["force"][sel][intact], s_end[intact])
    return out


def _linear_sigma(th, fp, sigma0):
    """Linearised chain: sqrt(sigma0^2 + |dS_n|^2/2) for n = 2..N at forcing frequencies fp [Hz]."""
    import flonon_ti as fl
    m_star = float(C.m_star_from_mass(th["mass"]))
    re_f = float(fl.theory.flapping_reynolds_number(AMPLITUDE, FREQUENCY, C.RHO, C.MU, C.CHORD))
    a_star = AMPLITUDE / C.CHORD
    chain = fl.theory.linear_chain(m_star, re_f, a_star, float(th["s_star"]), FREQUENCY * C.TAU, c_t=C.C_T,
                                   c_d=C.C_D)
    a_coef, _ = fl.theory.model_coefficients(m_star, re_f, a_star, C.C_T, C.C_D)
    s = 2j * np.pi * np.asarray(fp, float) / FREQUENCY          # rate per flapping period
    u = a_coef * AC_AMPLITUDE / (s * s + chain.damping * s)      # leader displacement [A]
    h = fl.theory.transfer_function(s, chain)
    out = np.zeros((len(fp), N_FLYERS))
    for n in range(1, N_FLYERS):
        # S_n = g f/U_{n-1}: the gap change and the upstream speed change both count.
        ds = u * ((1.0 - s * float(th["s_star"])) - h) / chain.speed
        out[:, n] = np.sqrt(sigma0[n] ** 2 + np.abs(ds) ** 2 / 2.0)
        u = u * h
    return out


def headline(h5_path):
    ring, dc, ac, th, p = _load(h5_path)
    lo, hi = ring["window"]
    sel = (ring["t"] >= lo) & (ring["t"] <= hi)
    s_ring = ring["S"][sel]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # an empty window leaves NaN
        sig_ring = np.nanstd(s_ring, axis=0)
    out = {
        "S_mean": float(np.nanmean(s_ring)),
        "S_mean_theory_ring": float(th["s_ring"]),
        "S_paper": 1 + 1 / 6,
        "ring_breakup_time": float(ring["breakup"]) if np.isfinite(ring["breakup"]) else -1.0,
        "ring_window_end": float(hi),
        "ring_U_over_Ustar": float(np.nanmean(ring["U"][0][sel]) / th["u_star"]),
        "ring_sigma_ratio_last_to_second": float(sig_ring[4] / sig_ring[1]),
    }
    # While the ring breaks up, fluctuations relative to the leader grow down the group (Fig. 9b).
    if np.isfinite(ring["breakup"]):
        late = (ring["t"] >= ring["breakup"] - RING_MARGIN) & (ring["t"] < ring["breakup"] - 0.5)
        rel = ring["X"][0][late] - ring["X"][0][late][:, :1]
        out["ring_breakup_sigma_ratio_X5_over_X2"] = float(np.std(rel[:, 4]) / np.std(rel[:, 1]))
    forced = ac["forcing_amplitude"] > 0
    fp = ac["forcing_frequency"][forced]
    sigma = ac["sigma_S"][forced]
    sigma0 = ac["sigma_S"][~forced][0]
    for n in range(2, N_FLYERS + 1):
        f_peak, s_peak = C.parabolic_peak(fp, sigma[:, n - 1])
        out[f"f_peak_N{n}"] = f_peak
        out[f"sigma_peak_N{n}"] = s_peak
    out["f_peak_sim"] = out[f"f_peak_N{N_FLYERS}"]
    out["f_R_theory"] = float(th["f_r"])
    i = int(np.nanargmax(sigma[:, N_FLYERS - 1]))
    out["sigma_ratio_last_to_second"] = float(sigma[i, N_FLYERS - 1] / sigma[i, 1])
    out["sigma_floor"] = float(np.mean(sigma0[1:]))
    lin = _linear_sigma(th, fp, sigma0)
    out["f_peak_linear_theory"] = C.parabolic_peak(fp, lin[:, N_FLYERS - 1])[0]
    out["max_rel_dev_sigma_vs_linear"] = float(np.nanmax(np.abs(sigma[:, 1:] / lin[:, 1:] - 1.0)))
    out["n_ac_not_ok"] = float(np.sum(ac["status"] != "ok"))
    curves = _dc_curves(dc, th)
    for n, (force, s) in curves.items():
        lin_sel = np.abs(force) <= 0.25 * min(th["compressive"], -th["tensile"])
        out[f"dc_k_flyer_{n}"] = float(-np.polyfit(s[lin_sel], force[lin_sel], 1)[0])
        out[f"dc_compressive_strength_flyer_{n}"] = float(force.max())
        out[f"dc_tensile_strength_flyer_{n}"] = float(-force.min())
    import flonon_ti as fl
    out["dc_k_theory"] = float(fl.theory.spring_constant(float(th["s_star"]), FREQUENCY * C.TAU))
    return out


def plot(h5_path, png_path):
    import flonon_ti as fl

    ring, dc, ac, th, p = _load(h5_path)
    fig, ax = C.figure(3, 2, width=5.0, height=3.8)
    (a, b, c), (d, e, g) = ax
    t = ring["t"]
    x = ring["X"][0]
    lo, hi = ring["window"]
    brk = ring["breakup"]
    end = brk if np.isfinite(brk) else t[-1]
    show = (t >= max(0.0, end - 30.0)) & (t <= end)
    for n in range(N_FLYERS):
        a.plot(t[show], x[show, n], lw=0.8, color=C.COLORS[n], label=f"n = {n + 1}")
        if n:
            b.plot(t[show], x[show, n] - x[show, 0], lw=0.8, color=C.COLORS[n], label=f"n = {n + 1}")
    # Period averages (window means of S_n) over the whole run show the slow growth.
    tw = ring["stats_t"] - WINDOW / 2
    for n in range(N_FLYERS):
        c.plot(tw, ring["S_windows"][:, n], lw=0.9, color=C.COLORS[n], label=f"$S_{n + 1}$")
    a.set_xlabel("time t [s]")
    a.set_ylabel(r"position $X_n$ [cm]")
    a.set_title(f"(a) ring C = {RING_LENGTH:g} cm, last 30 s")
    a.legend(fontsize=6)
    b.set_xlabel("time t [s]")
    b.set_ylabel(r"$X_n - X_1$ [cm]")
    b.set_title("(b) positions relative to the leader")
    c.axhline(1 + 1 / 6, color="k", lw=0.8, label="1 + 1/6 (paper)")
    c.axhline(float(th["s_ring"]), color="k", ls="--", lw=0.8, label="uniform-ring theory")
    c.axvspan(lo, hi, color="0.92", label="window of S_mean")
    c.set_xlabel("time t [s]")
    c.set_ylabel(r"period-averaged spacing $\langle S_n\rangle$ (1.2 s)")
    c.set_title("(c) spacings" + (f"; the ring collides at t = {brk:.0f} s" if np.isfinite(brk) else ""))
    c.legend(fontsize=6, ncol=2)

    curves = _dc_curves(dc, th)
    s_line = np.linspace(0.85, 1.6, 300)
    d.plot(s_line, fl.theory.force_spacing(s_line, FREQUENCY * C.TAU), "k:", lw=1.0, label="theory (Eq. eqmF)")
    blues = ("#08306b", "#2171b5", "#41ab5d", "#74c476")
    for (n, (force, s)), col in zip(sorted(curves.items()), blues):
        d.plot(s, force, "o-", ms=3, lw=0.6, color=col, label=f"force on flyer {n}")
    d.axhline(0, color="0.7", lw=0.6)
    d.set_xlabel(r"spacing $S_n$")
    d.set_ylabel(r"applied force $F/F_0$")
    d.set_title("(d) DC force-displacement, open chain")
    d.legend(fontsize=6)

    forced = ac["forcing_amplitude"] > 0
    fp = ac["forcing_frequency"][forced]
    sigma = ac["sigma_S"][forced]
    sigma0 = ac["sigma_S"][~forced][0]
    lin = _linear_sigma(th, np.linspace(fp.min(), fp.max(), 300), sigma0)
    fl_ = np.linspace(fp.min(), fp.max(), 300)
    for n, col in zip(range(2, N_FLYERS + 1), blues):
        e.plot(fp, sigma[:, n - 1], "o-", ms=3, lw=0.8, color=col, label=f"N = {n}")
        e.plot(fl_, lin[:, n - 1], "-", lw=0.6, color=col, alpha=0.5)
    e.plot([], [], "-", color="0.5", alpha=0.5, label="linearised chain")
    e.axvline(float(th["f_r"]), color="k", ls="--", lw=0.8, label=f"theory f_R = {float(th['f_r']):.2f} Hz")
    e.axvspan(0.6, 0.7, color="0.9", label="paper: 0.6-0.7 Hz")
    e.set_xlabel(r"forcing frequency $f_p$ [Hz]")
    e.set_ylabel(r"$\sigma(S_N)$ of the last flyer")
    e.set_title(rf"(e) AC on the leader, $a_{{AC}}$ = {AC_AMPLITUDE:g} $F_0$")
    e.legend(fontsize=6)

    ts, ss = ac["example_t"], ac["example_S"]
    idx = ac["example_index"]
    k = 0
    for n, col in zip(range(2, N_FLYERS + 1), blues):
        g.plot(ts, ss[k, :, n - 1], lw=0.7, color=col, label=f"$S_{n}$")
    g.set_xlim(ts[0], min(ts[-1], ts[0] + 12))
    g.set_xlabel("time t [s]")
    g.set_ylabel(r"spacing $S_n$")
    g.set_title(f"(f) spacings at f_p = {ac['forcing_frequency'][idx[k]]:.3g} Hz")
    g.legend(fontsize=6, ncol=2)
    C.save_figure(fig, png_path, f"Five flyers (paper Fig. 9): A = {AMPLITUDE:g} cm, f = {FREQUENCY:g} Hz, "
                                 f"M = {float(th['mass']):.1f} g (f_R = 0.77 Hz), tau = 0.5 s")
