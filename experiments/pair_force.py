"""Fig. 6: restoring force on the follower and the springiness of the bond (paper Sec. III.C, IV.B-C).

Force-spacing curves (Fig. 6a)
    An identical pair (A = 1.7 cm, f = 3 Hz) in the cyclic tank of the ``pair``
    experiment, the follower started at the theoretical equilibrium of state
    j = 1, 2, 3 and loaded with a steady force F (units of F0; F > 0 pushes it
    toward the leader).  All states and forces run as one ensemble.  Two
    protocols, both stored:

    * ``"step"`` (the headline): the paper's literal protocol, a constant force
      from t = 0 (paper Eq. dcperturbation, ``fl.DC(2, F, t_on=0)``) on a pair
      started at its steady state; the follower overshoots, so a bond breaks
      below its static strength;
    * ``"ramp"``: quasi-static, ``LOAD_STEPS`` equal DC steps ``STAIR`` seconds
      apart (a sum of ``fl.DC`` terms), then held; it follows the steady
      theory up to the static strengths.

    Both run ``LOAD_STEPS * STAIR + HOLD`` seconds; the spacing is the mean
    over the last windows.  A formation is intact when it is "ok", has
    stopped drifting and still sits in the basin of its state (|S - S*| < 0.5);
    a stronger load makes the follower collide, stall, or jump to a
    neighbouring state.  A second ensemble refines each failure threshold
    between the last intact and the first broken load of the first pass.
    Theory (dotted): F(S) = cos(2 pi S) e^{-S/(f tau)} - e^{-2 S/(f tau)}/2
    (paper Eq. eqmF, ``fl.theory.force_spacing``) and Hooke's lines
    F = -k (S - S*) with k from Eq. DeltaTSstarAndSpringConst.

Strength and strain
    Compressive strength: the largest intact push; compressive strain: the
    relative shortening (S* - S_c)/S* at that load (paper: "about 20 %").
    Tensile likewise, (S_t - S*)/S* (paper: "about 10 %", and its theory
    overestimating it).  Theory: ``fl.theory.bond_strengths``.

Spring constants (Fig. 6b)
    A second ensemble over an (f, A) grid applies small forces around state 1
    and fits the slope -dF/dS; the normalised stiffness k_bar = k c/F0 is
    compared with ``fl.theory.normalized_spring_constant``.

Where the paper is silent (see ``experiments/PAPER.md``)
    The Ramananarivo foils (c = 3.8 cm, c s = 29 cm^2; the caption's planform),
    since this figure reproduces that setup; at A = 1.7 cm, f = 3 Hz the
    model's lambda/c = U*/(f c) = 3.48, not the caption's 3.2.
    M* = 0.16 (the paper's one stated mass), tank C = 400 cm as in ``pair``;
    the (f, A) grid spans f = 2-4 Hz, A = 1-3 cm (the paper's range "relevant
    to the experiments").  The loaded pairs start at the theoretical S* of
    their state (``START = "equilibrium"``); ``START = "integer"`` starts them
    at S = 1, 2, 3 (the paper's "three initial spacings"), so that the
    follower arrives at S* with momentum -- with M_STAR raised, the protocol
    study of ``experiments/PAPER.md``.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _common as C

NAME = "pair_force"
FIGURE = "Fig. 6"

# ---- parameter block -------------------------------------------------------------
AMPLITUDE = 1.7       # cm
FREQUENCY = 3.0       # Hz
LENGTH = 400.0        # cm (as in ``pair``)
M_STAR = C.M_STAR_VALIDATION
# Start of the loaded pairs: "equilibrium" (state j at its theoretical S*, the headline)
# or "integer" (state j at S = j, the paper's three initial spacings 1, 2, 3).
START = "equilibrium"
STARTS = ("equilibrium", "integer")
PROTOCOLS = ("step", "ramp")   # the first is the headline
LOAD_STEPS = 8        # ramp: the load rises in 8 equal steps ...
STAIR = 2.0           # ... 2 s apart, then is held
HOLD = 12.0           # s after the last step
WINDOW = 1.0          # s, statistics window (3 periods at 3 Hz)
AVERAGE_WINDOWS = 4
DRIFT_TOLERANCE = 0.005   # change of S between the last two windows for "settled"
BASIN = 0.5
LINEAR_FRACTION = 0.25    # Hooke fit on |F| below this fraction of the weaker strength
FULL = dict(n_forces=40, n_refine=16,
            k_frequencies=[2.0, 2.5, 3.0, 3.5, 4.0], k_amplitudes=[1.0, 1.5, 2.0, 2.5, 3.0],
            k_forces=[-0.06, -0.03, 0.0, 0.03, 0.06])
QUICK = dict(n_forces=20, n_refine=8, k_frequencies=[2.0, 3.0, 4.0], k_amplitudes=[1.0, 2.0, 3.0],
             k_forces=[-0.05, 0.0, 0.05])
STEPS_PER_PERIOD = 64
K_T_END = 24.0        # s, small-force runs (step load)
K_WINDOW = 2.0        # s, whole periods for f on the half-Hz grid


def _theory_strengths():
    import flonon_ti as fl
    return fl.theory.bond_strengths(FREQUENCY * C.TAU, 3)


def _loaded_pairs(state, force, spacing0, protocol):
    """One ensemble of loaded pairs at (AMPLITUDE, FREQUENCY); returns (result, S_end, drift)."""
    import flonon_ti as fl

    dt = 1.0 / (STEPS_PER_PERIOD * FREQUENCY)
    if protocol == "step":
        forcing = [fl.DC(2, force, t_on=0.0)]
    elif protocol == "ramp":
        forcing = [fl.DC(2, force / LOAD_STEPS, t_on=STAIR * (k + 1)) for k in range(LOAD_STEPS)]
    else:
        raise ValueError(f"protocol={protocol!r} is not one of {PROTOCOLS}")
    t_end = STAIR * LOAD_STEPS + HOLD
    res = fl.simulate(n_flyers=2, geometry="cyclic", length=LENGTH, **C.CGS,
                      mass=C.mass_from_m_star(M_STAR), amplitude=AMPLITUDE, frequency=FREQUENCY,
                      spacing=spacing0[:, None], forcing=forcing, t_end=t_end, dt=dt, save_every=None,
                      stats_every=WINDOW)
    s = res.stats["S_mean"][:, :, 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # NaN rows: formations that failed
        s_end = np.nanmean(s[:, -AVERAGE_WINDOWS:], axis=1)
    drift = np.abs(s[:, -1] - s[:, -2])
    return res, s_end, drift


def _intact(status, s_end, drift, s_star):
    """Settled, "ok" and still in the basin of the state whose theoretical spacing is ``s_star``."""
    return (status == "ok") & (drift < DRIFT_TOLERANCE) & (np.abs(s_end - s_star) < BASIN)


def _start_spacing(j):
    """Start of a pair loaded in state ``j`` (1-based) under :data:`START`."""
    if START not in STARTS:
        raise ValueError(f"START={START!r} is not allowed: it must be one of {', '.join(map(repr, STARTS))}")
    return float(_theory_strengths().spacing[j - 1]) if START == "equilibrium" else float(j)


def _protocol_curves(p, b, protocol):
    """Force-spacing points of the three states under one protocol: (first pass, refinement)."""
    n_half = p["n_forces"] // 2
    states, forces, starts = [], [], []
    for j in range(3):
        grid = np.concatenate([np.linspace(1.3 * b.tensile_strength[j], 0.0, n_half, endpoint=False),
                               np.linspace(0.0, 1.3 * b.compressive_strength[j], n_half + 1)])
        states.append(np.full(grid.size, j + 1))
        forces.append(grid)
        starts.append(np.full(grid.size, b.spacing[j]))
    state, force, start = (np.concatenate(v) for v in (states, forces, starts))
    begin = np.array([_start_spacing(j) for j in state])
    curve, s_end, drift = _loaded_pairs(state, force, begin, protocol)
    intact = _intact(curve.status, s_end, drift, start)

    # Refine each failure threshold: between the last intact and the first broken load.
    r_state, r_force, r_start = [], [], []
    for j in (1, 2, 3):
        for sign in (+1.0, -1.0):
            sel = (state == j) & (np.sign(force) * sign > 0)
            f_sel, ok_sel = force[sel], intact[sel]
            order = np.argsort(sign * f_sel)
            f_sel, ok_sel = f_sel[order], ok_sel[order]
            if not ok_sel.any():
                continue
            last_ok = f_sel[ok_sel].max() if sign > 0 else f_sel[ok_sel].min()
            broken = f_sel[~ok_sel & (sign * f_sel > sign * last_ok)]
            if broken.size == 0:
                continue
            first_broken = broken[np.argmin(np.abs(broken - last_ok))]
            fine = np.linspace(last_ok, first_broken, p["n_refine"] + 2)[1:-1]
            r_state.append(np.full(fine.size, j))
            r_force.append(fine)
            r_start.append(np.full(fine.size, b.spacing[j - 1]))
    if not r_state:   # every load held (a grid that stops short of the strengths): refine at zero
        r_state, r_force, r_start = [np.array([1])], [np.array([0.0])], [np.array([b.spacing[0]])]
    r_state, r_force, r_start = (np.concatenate(v) for v in (r_state, r_force, r_start))
    r_begin = np.array([_start_spacing(j) for j in r_state])
    refine, r_s_end, r_drift = _loaded_pairs(r_state, r_force, r_begin, protocol)
    r_intact = _intact(refine.status, r_s_end, r_drift, r_start)
    return ((curve, state, force, start, s_end, intact), (refine, r_state, r_force, r_start, r_s_end, r_intact))


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    b = _theory_strengths()
    passes = {protocol: _protocol_curves(p, b, protocol) for protocol in PROTOCOLS}

    # Spring constants over an (f, A) grid: small step loads around state 1.
    kf, ka, kF = (a.ravel() for a in np.meshgrid(np.asarray(p["k_frequencies"], float),
                                                  np.asarray(p["k_amplitudes"], float),
                                                  np.asarray(p["k_forces"], float), indexing="ij"))
    s1 = np.array([fl.theory.equilibrium_spacings(fq * C.TAU, 2.0)[0][1] for fq in kf])
    dt = 1.0 / (STEPS_PER_PERIOD * kf.max())
    kres = fl.simulate(n_flyers=2, geometry="cyclic", length=LENGTH, **C.CGS,
                       mass=C.mass_from_m_star(M_STAR), amplitude=ka[:, None], frequency=kf[:, None],
                       spacing=s1[:, None], forcing=[fl.DC(2, kF, t_on=0.0)], t_end=K_T_END, dt=dt,
                       save_every=None, stats_every=K_WINDOW)
    k_s = np.nanmean(kres.stats["S_mean"][:, -3:, 1], axis=1)
    k_u = np.nanmean(kres.stats["U_mean"][:, -3:, :], axis=(1, 2))

    params = dict(p, amplitude=AMPLITUDE, frequency=FREQUENCY, length=LENGTH, m_star=M_STAR, start=START,
                  re_f=float(C.RHO * AMPLITUDE * FREQUENCY * C.CHORD / C.MU), a_star=AMPLITUDE / C.CHORD,
                  protocols=PROTOCOLS, load_steps=LOAD_STEPS, stair=STAIR, hold=HOLD, window=WINDOW,
                  average_windows=AVERAGE_WINDOWS, drift_tolerance=DRIFT_TOLERANCE, basin=BASIN,
                  linear_fraction=LINEAR_FRACTION, k_t_end=K_T_END, k_window=K_WINDOW, **C.CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Force-spacing curves of an identical pair under a DC load on the "
                                   "follower, and spring constants over (f, A).") as f:
        for protocol in PROTOCOLS:
            prefix = "" if protocol == PROTOCOLS[0] else f"{protocol}_"
            first, second = passes[protocol]
            for name, (res, st, fo, s0, se, ok) in ((prefix + "curve", first), (prefix + "refine", second)):
                g = f.create_group(name)
                g.attrs["protocol"] = protocol
                C.put_result(g.create_group("result"), res, trajectories=False,
                             description=f"loaded pairs ({name}, {protocol} load), A = {AMPLITUDE} cm, "
                                         f"f = {FREQUENCY} Hz")
                C.put(g, "state", st, "", "lattice state j of the start (S* ~ j + 1/6)", "formation")
                C.put(g, "force", fo, "F0", "final DC load on the follower (> 0: toward the leader)", "formation")
                C.put(g, "S_star_theory", s0, "wavelengths",
                      "theoretical equilibrium of the state (the start when START is 'equilibrium')", "formation")
                C.put(g, "S_end", se, "wavelengths", "mean spacing over the last windows", "formation")
                C.put(g, "intact", ok.astype(np.int8), "", "1: settled, ok, still in its basin", "formation")
        g = f.create_group("stiffness")
        C.put_result(g.create_group("result"), kres, trajectories=False,
                     description="small step loads around state 1 over (f, A)")
        C.put(g, "frequency", kf, "Hz", "flapping frequency", "formation")
        C.put(g, "amplitude", ka, "cm", "flapping amplitude", "formation")
        C.put(g, "force", kF, "F0", "DC load on the follower", "formation")
        C.put(g, "S_end", k_s, "wavelengths", "mean spacing over the last windows", "formation")
        C.put(g, "U_end", k_u, "cm/s", "mean speed over the last windows", "formation")
        C.put(g, "S_star_theory", s1, "wavelengths", "theoretical state-1 spacing", "formation")


# ---- analysis (reads only the file) ----------------------------------------------

def _load(h5_path, protocol=PROTOCOLS[0]):
    import h5py
    prefix = "" if protocol == PROTOCOLS[0] else f"{protocol}_"
    with h5py.File(h5_path, "r") as f:
        curve = C.read_group(f[prefix + "curve"])
        refine = C.read_group(f[prefix + "refine"])
        stiff = C.read_group(f["stiffness"])
    both = {k: np.concatenate([curve[k], refine[k]]) for k in curve}
    both["intact"] = both["intact"].astype(bool)
    curve["intact"] = curve["intact"].astype(bool)
    return curve, both, stiff


def _hooke_fit(s, force, strength):
    """Slope -dF/dS and zero-load spacing from the linear part of one curve."""
    lin = np.abs(force) <= LINEAR_FRACTION * strength
    slope, intercept = np.polyfit(s[lin], force[lin], 1)
    return -slope, -intercept / slope


def _stiffness(stiff):
    """Per (f, A): simulated and theoretical normalised stiffness k_bar = k c / F0."""
    import flonon_ti as fl
    rows = []
    for fq in np.unique(stiff["frequency"]):
        for amp in np.unique(stiff["amplitude"]):
            sel = (stiff["frequency"] == fq) & (stiff["amplitude"] == amp)
            slope, intercept = np.polyfit(stiff["S_end"][sel], stiff["force"][sel], 1)
            lam = np.mean(stiff["U_end"][sel]) / fq
            s_star = stiff["S_star_theory"][sel][0]
            k_hat_theory = float(fl.theory.spring_constant(s_star, fq * C.TAU))
            rows.append((fq, amp, -slope, k_hat_theory, -slope * C.CHORD / lam,
                         float(fl.theory.normalized_spring_constant(amp, fq, s_star, fq * C.TAU, rho=C.RHO,
                                                                    mu=C.MU, chord=C.CHORD, c_t=C.C_T,
                                                                    c_d=C.C_D))))
    return np.array(rows)   # f, A, k_hat_sim, k_hat_theory, k_bar_sim, k_bar_theory


def _strengths(both, b):
    """Stiffness, rest spacing, strengths and strains of the three states from intact points."""
    import flonon_ti as fl
    out = {}
    for j in (1, 2, 3):
        sel = (both["state"] == j) & both["intact"]
        s, force = both["S_end"][sel], both["force"][sel]
        weaker = min(b.compressive_strength[j - 1], -b.tensile_strength[j - 1])
        k_sim, s_star = _hooke_fit(s, force, weaker)
        k_th = float(fl.theory.spring_constant(b.spacing[j - 1], FREQUENCY * C.TAU))
        i_c, i_t = np.argmax(force), np.argmin(force)
        out[f"k_state_{j}"] = float(k_sim)
        out[f"k_state_{j}_theory"] = k_th
        out[f"S_star_state_{j}"] = float(s_star)
        out[f"S_star_state_{j}_theory"] = float(b.spacing[j - 1])
        out[f"compressive_strength_state_{j}"] = float(force[i_c])
        out[f"compressive_strength_state_{j}_theory"] = float(b.compressive_strength[j - 1])
        out[f"tensile_strength_state_{j}"] = float(-force[i_t])
        out[f"tensile_strength_state_{j}_theory"] = float(-b.tensile_strength[j - 1])
        out[f"compressive_strain_state_{j}"] = float((s_star - s[i_c]) / s_star)
        out[f"compressive_strain_state_{j}_theory"] = float(-b.compressive_strain[j - 1])
        out[f"tensile_strain_state_{j}"] = float((s[i_t] - s_star) / s_star)
        out[f"tensile_strain_state_{j}_theory"] = float(b.tensile_strain[j - 1])
    # The paper's strains refer to the first (strongest) bond.
    out["compressive_strain"] = out["compressive_strain_state_1"]
    out["tensile_strain"] = out["tensile_strain_state_1"]
    out["compressive_strain_theory"] = out["compressive_strain_state_1_theory"]
    out["tensile_strain_theory"] = out["tensile_strain_state_1_theory"]
    return out


def headline(h5_path):
    import flonon_ti as fl

    _, both, stiff = _load(h5_path)
    b = _theory_strengths()
    out = _strengths(both, b)        # the headline protocol (step load from t = 0)
    for protocol in PROTOCOLS[1:]:
        other = _strengths(_load(h5_path, protocol)[1], b)
        out.update({f"{protocol}_{k}": v for k, v in other.items() if not k.endswith("_theory")})
    import h5py
    with h5py.File(h5_path, "r") as f:
        stored = C.read_parameters(f)
    # The paper's "theory overestimates ... by 40 % / 60 %", read as (theory - numerics) / theory.
    for key in ("tensile_strength_state_1", "tensile_strain_state_1"):
        out[key.replace("_state_1", "_overestimate")] = 1.0 - out[key] / out[key + "_theory"]
    out.update(m_star=float(stored["m_star"]), start_at_integer_spacing=float(stored.get("start") == "integer"),
               re_f=float(C.RHO * AMPLITUDE * FREQUENCY * C.CHORD / C.MU),
               a_star=AMPLITUDE / C.CHORD,
               wavelength_over_chord=float(fl.theory.equilibrium_speed(AMPLITUDE, FREQUENCY, C.RHO, C.MU, C.CHORD,
                                                                      C.C_T, C.C_D) / (FREQUENCY * C.CHORD)))
    # Paper: under the loads the pair keeps within 0.1 % of U*.
    import h5py
    u_star = float(fl.theory.equilibrium_speed(AMPLITUDE, FREQUENCY, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D))
    dev = []
    with h5py.File(h5_path, "r") as f:
        for name in ("curve", "refine"):
            u = f[f"{name}/result/stats/U_mean"][()][:, -AVERAGE_WINDOWS:, :]
            ok = f[f"{name}/intact"][()].astype(bool)
            dev.append(np.abs(np.mean(u[ok], axis=(1, 2)) / u_star - 1.0))
    out["max_abs_U_over_Ustar_minus_1"] = float(np.max(np.concatenate(dev)))
    rows = _stiffness(stiff)
    rel = np.abs(rows[:, 2] / rows[:, 3] - 1.0)
    out["k_rel_err_max"] = float(np.max(rel))
    out["k_bar_rel_err_max"] = float(np.max(np.abs(rows[:, 4] / rows[:, 5] - 1.0)))
    out["n_k_points"] = float(len(rows))
    # Fig. 6b: k_bar rising with f (at each A) and falling with A (at each f), as the paper says
    grid = {(r[0], r[1]): r[4] for r in rows}
    fs, amps = sorted({r[0] for r in rows}), sorted({r[1] for r in rows})
    out["k_bar_rises_with_f"] = float(all(np.all(np.diff([grid[(fq, a)] for fq in fs]) > 0) for a in amps))
    out["k_bar_falls_with_a"] = float(all(np.all(np.diff([grid[(fq, a)] for a in amps]) < 0) for fq in fs))
    # Deviation of every intact point from the steady curve F(S), in units of F0.
    intact = both["intact"]
    resid = both["force"][intact] - fl.theory.force_spacing(both["S_end"][intact], FREQUENCY * C.TAU)
    out["max_force_residual_vs_theory"] = float(np.max(np.abs(resid)))
    return out


def plot(h5_path, png_path):
    import flonon_ti as fl

    curve, both, stiff = _load(h5_path)
    ramp = _load(h5_path, "ramp")[1]
    b = _theory_strengths()
    ft = FREQUENCY * C.TAU
    fig, ax = C.figure(3, 1, width=5.0, height=4.2)
    a, bx, c = ax[0]
    greens = {1: "#a1d99b", 2: "#41ab5d", 3: "#005a32"}
    s_line = np.linspace(0.75, 3.9, 600)
    a.plot(s_line, fl.theory.force_spacing(s_line, ft), "k:", lw=1.0, label=r"theory $\bar F(S)$ (Eq. eqmF)")
    for j in (1, 2, 3):
        ok = (both["state"] == j) & both["intact"]
        a.plot(both["S_end"][ok], both["force"][ok], "o", ms=3.5, color=greens[j],
               label=f"step load from t = 0, state {j}")
        ok = (ramp["state"] == j) & ramp["intact"]
        a.plot(ramp["S_end"][ok], ramp["force"][ok], "o", ms=5, mfc="none", mew=0.6, color=greens[j],
               label="quasi-static ramp" if j == 3 else None)
        s_star = b.spacing[j - 1]
        k = float(fl.theory.spring_constant(s_star, ft))
        ds = np.linspace(-0.25, 0.25, 2)
        a.plot(s_star + ds, -k * ds, "k-", lw=0.8, label="Hooke, k from theory" if j == 1 else None)
        a.plot([b.compressive_spacing[j - 1]], [b.compressive_strength[j - 1]], "kx", ms=6)
        a.plot([b.tensile_spacing[j - 1]], [b.tensile_strength[j - 1]], "kx", ms=6,
               label="theory strengths" if j == 1 else None)
    a.axhline(0.0, color="0.7", lw=0.6)
    a.set_xlabel(r"spacing $S = g/\lambda$")
    a.set_ylabel(r"applied force $\bar F = F/F_0$ (> 0: toward the leader)")
    a.set_title(f"(a) A = {AMPLITUDE} cm, f = {FREQUENCY:g} Hz")
    a.legend(fontsize=6, loc="upper right")

    rows = _stiffness(stiff)
    fg, ag = np.meshgrid(np.linspace(rows[:, 0].min() - 0.25, rows[:, 0].max() + 0.25, 60),
                         np.linspace(rows[:, 1].min() - 0.25, rows[:, 1].max() + 0.25, 60))
    s_grid = np.vectorize(lambda fq: fl.theory.equilibrium_spacings(fq * C.TAU, 2.0)[0][1])(fg)
    kbar = fl.theory.normalized_spring_constant(ag, fg, s_grid, fg * C.TAU, rho=C.RHO, mu=C.MU,
                                                chord=C.CHORD, c_t=C.C_T, c_d=C.C_D)
    vmin, vmax = float(np.min(kbar)), float(np.max(kbar))
    mesh = bx.pcolormesh(fg, ag, kbar, shading="auto", cmap="viridis", vmin=vmin, vmax=vmax)
    bx.scatter(rows[:, 0], rows[:, 1], c=rows[:, 4], cmap="viridis", vmin=vmin, vmax=vmax, s=90,
               edgecolors="k", linewidths=0.8)
    fig.colorbar(mesh, ax=bx, label=r"$\bar k = k c / F_0$ (background: theory, circles: simulation)")
    bx.set_xlabel("flapping frequency f [Hz]")
    bx.set_ylabel("flapping amplitude A [cm]")
    bx.set_title("(b) spring constant of state 1 (matching colours: agreement)")

    c.plot(rows[:, 5], rows[:, 4], "o", color=greens[2], label="(f, A) grid")
    lim = np.array([0.0, rows[:, 4:6].max() * 1.1])
    c.plot(lim, lim, "k-", lw=0.8, label="simulation = theory")
    c.set_xlabel(r"theory $\bar k$ (Eq. DeltaTSstarAndSpringConst)")
    c.set_ylabel(r"simulated $\bar k$ (slope of $\bar F(S)$)")
    c.set_title("(c) stiffness: simulation vs theory")
    c.legend(fontsize=7)
    C.save_figure(fig, png_path, "Restoring force and springiness of the bond (paper Fig. 6), cyclic tank, "
                                 "tau = 0.5 s, M* = 0.16")
