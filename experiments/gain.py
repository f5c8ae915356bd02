"""Fig. 11: gain factor of a forced pair against the driven damped oscillator (paper Sec. IV.D).

An open identical pair (A = 1.5 cm, f = 2.5 Hz, tau = 0.5 s) sits at its first
bond S* (finite tau).  From ``AC_ON`` the leader feels
a_AC sin(2 pi f_AC t - phi) with f_AC = omega_bar f_R, f_R = sqrt(k/M)/(2 pi)
(paper Eq. fRresonance), omega_bar in [0.025, 1.5], and phi = 0, pi/4, ...,
7 pi/4.  Every (zeta, omega_bar, phi) is one formation, plus one unforced
twin per zeta; Delta X_n(t) = X_n^AC(t) - X_n(t) (the twin's X_n) and
G = sigma(Delta X_2)/sigma(Delta X_1) (paper Eq. gainfactor), sigma over
the whole forcing periods at the end of the run, after ``SETTLE``.  Compared
with the classical gain G = 1/sqrt((1 - w^2)^2 + (2 zeta w)^2)
(``fl.theory.gain``); the shaded band is min/max over phi, the line the mean.

Where the paper is silent (see ``experiments/PAPER.md``)
    The foil: the baseline foil of ``experiments/_common.py`` (c = 4.0 cm),
    which with the caption's A = 1.5 cm, f = 2.5 Hz, M* = 0.16 is the paper's
    dimensionless baseline (Re_f = 1500, A* = 0.375).
    The paper quotes zeta = 0.1, 0.2, 0.4 at that baseline, but in this model
    zeta is not free: the paper's Eq. zeta is the drag derivative, a damping
    coefficient in g/s (56.3 g/s here), and the ratio is that over
    2 M omega_0 (``fl.theory.damping_ratio``), 0.317 at M* = 0.16.  We set
    zeta through the mass, M*(zeta) = 0.16 (0.317/zeta)^2 (M* = 1.60, 0.40,
    0.100): the mass changes neither U*, nor lambda, nor S*, only omega_0
    (prop. M^-1/2) and zeta (prop. M^-1/2).  a_AC = 0.005 F0 keeps the
    response linear (the paper's 1e-3 M*/(f^2 A) in its units is of this size).
    One ensemble per zeta: each run lasts ``SETTLE`` plus two forcing periods
    of the slowest frequency.
"""

from __future__ import annotations

import numpy as np

from . import _common as C

NAME = "gain"
FIGURE = "Fig. 11"

# ---- parameter block -------------------------------------------------------------
AMPLITUDE = C.BASELINE_AMPLITUDE    # 1.5 cm (the paper's caption)
FREQUENCY = C.BASELINE_FREQUENCY    # 2.5 Hz
CHORD = C.BASELINE_CHORD            # 4.0 cm: the baseline foil (Re_f = 1500, A* = 0.375)
M_STAR_REFERENCE = C.BASELINE_M_STAR
ZETAS = (0.1, 0.2, 0.4)
AC_AMPLITUDE = 0.005   # F0
AC_ON = 5.0            # s
SETTLE = 20.0          # s after AC_ON before the gain is measured
MIN_MEASURE = 20.0     # s, at least this long and two forcing periods
DT = 1.0 / 160.0       # s, 64 steps per flapping period
SAVE_EVERY = 0.05      # s
N_PHASES = 8
FULL = dict(omega_bar=list(np.round(np.concatenate([np.linspace(0.025, 0.7, 10),
                                                    np.linspace(0.75, 1.25, 21),
                                                    np.linspace(1.3, 1.5, 5)]), 5)))
QUICK = dict(omega_bar=[0.025, 0.3, 0.6, 0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.5])


def _theory():
    import flonon_ti as fl
    ft = FREQUENCY * C.TAU
    stable, _ = fl.theory.equilibrium_spacings(ft, 3.0)
    s_star = float(stable[np.argmin(np.abs(stable - 7 / 6))])
    kw = dict(span=C.BASELINE_SPAN, rho=C.RHO, mu=C.MU, chord=CHORD, c_t=C.C_T, c_d=C.C_D)
    m_ref = float(C.mass_from_m_star(M_STAR_REFERENCE, chord=CHORD, span=C.BASELINE_SPAN))
    zeta_ref = float(fl.theory.damping_ratio(m_ref, AMPLITUDE, FREQUENCY, s_star, ft, **kw))
    masses = np.array([m_ref * (zeta_ref / z) ** 2 for z in ZETAS])
    f_r = np.asarray(fl.theory.resonant_frequency(masses, AMPLITUDE, FREQUENCY, s_star, ft, **kw), float)
    zetas = np.asarray(fl.theory.damping_ratio(masses, AMPLITUDE, FREQUENCY, s_star, ft, **kw), float)
    return dict(s_star=s_star, zeta_ref=zeta_ref, masses=masses, f_r=f_r, zetas=zetas)


def _gains(t, x, ref, f_ac, t_end):
    """G = sigma(dX_2)/sigma(dX_1) over whole forcing periods at the end; per formation."""
    g = np.full(len(f_ac), np.nan)
    for k, fq in enumerate(f_ac):
        period = 1.0 / fq
        n_per = max(1, int((t_end - AC_ON - SETTLE) // period))
        sel = t >= t_end - n_per * period - 1e-9
        dx = x[k, sel, :] - ref[sel, :]
        g[k] = np.std(dx[:, 1]) / np.std(dx[:, 0])
    return g


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    th = _theory()
    wbar = np.asarray(p["omega_bar"], float)
    phases = 2 * np.pi * np.arange(N_PHASES) / N_PHASES
    params = dict(p, amplitude=AMPLITUDE, frequency=FREQUENCY, m_star_reference=M_STAR_REFERENCE, zetas=ZETAS,
                  ac_amplitude=AC_AMPLITUDE, ac_on=AC_ON, settle=SETTLE, min_measure=MIN_MEASURE, dt=DT,
                  save_every=SAVE_EVERY, n_phases=N_PHASES, masses=th["masses"],
                  m_stars=C.m_star_from_mass(th["masses"], chord=CHORD, span=C.BASELINE_SPAN),
                  m_star=M_STAR_REFERENCE, re_f=C.BASELINE_RE_F, a_star=C.BASELINE_A_STAR,
                  zeta_at_m_star_reference=th["zeta_ref"], **C.BASELINE_CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Gain factor G = sigma(dX_2)/sigma(dX_1) of an open pair with an AC force "
                                   "on the leader, for three damping ratios.") as f:
        for iz, zeta in enumerate(ZETAS):
            w, ph = (a.ravel() for a in np.meshgrid(wbar, phases, indexing="ij"))
            f_ac = w * th["f_r"][iz]
            amp = np.full(w.size, AC_AMPLITUDE)
            # The unforced twin (last formation) gives the unperturbed X_n(t).
            f_ac_all, amp_all, ph_all = (np.append(f_ac, 1.0), np.append(amp, 0.0), np.append(ph, 0.0))
            t_end = AC_ON + SETTLE + max(MIN_MEASURE, 2.0 / f_ac.min())
            t_end = float(np.ceil(t_end / (16 * DT)) * 16 * DT)
            res = fl.simulate(n_flyers=2, geometry="open", **C.BASELINE_CGS, mass=float(th["masses"][iz]),
                              amplitude=AMPLITUDE, frequency=FREQUENCY, spacing=th["s_star"],
                              forcing=[fl.AC(1, amp_all, f_ac_all, ph_all, AC_ON)], t_end=t_end, dt=DT,
                              save_every=SAVE_EVERY)
            gains = _gains(res.t, res.X[:-1], res.X[-1], f_ac, t_end)
            g = f.create_group(f"zeta_{zeta:g}".replace(".", "p"))
            g.attrs["zeta"] = zeta
            g.attrs["description"] = f"open pairs, zeta = {zeta:g}; AC on the leader"
            C.put(g, "omega_bar", w, "", "driving frequency over the natural one, omega/omega_0", "formation")
            C.put(g, "phase", ph, "rad", "phase lag phi of the AC force", "formation")
            C.put(g, "f_ac", f_ac, "Hz", "forcing frequency", "formation")
            C.put(g, "G", gains, "", "gain factor sigma(dX_2)/sigma(dX_1)", "formation")
            C.put(g, "status", np.asarray(res.status).astype("S10"), "", "events (last: unforced twin)",
                  "formation")
            C.put(g, "mass", th["masses"][iz], "g", "flyer mass setting zeta")
            C.put(g, "f_R", th["f_r"][iz], "Hz", "theory resonant frequency sqrt(k/M)/(2 pi)")
            C.put(g, "zeta_theory", th["zetas"][iz], "", "theory damping ratio (Eq. zeta / 2 M omega_0)")
            # One example near resonance for panel (a).
            k = int(np.argmin(np.abs(w - 1.0) + ph))
            C.put(g, "example_t", res.t, "s", "save times")
            C.put(g, "example_dX", res.X[k] - res.X[-1], "cm", "Delta X_n of one run near resonance", "save, flyer")
            C.put(g, "example_omega_bar", w[k], "", "its omega_bar")


def _load(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        for name in f:
            g = f[name]
            out[float(g.attrs["zeta"])] = C.read_group(g)
    return out


def _curves(d):
    """Per zeta: omega_bar grid, mean/min/max of G over the phases."""
    out = {}
    for zeta, g in d.items():
        w = np.unique(g["omega_bar"])
        gs = np.array([g["G"][g["omega_bar"] == wv] for wv in w])
        out[zeta] = (w, gs.mean(axis=1), gs.min(axis=1), gs.max(axis=1))
    return out


def headline(h5_path):
    import flonon_ti as fl

    d = _load(h5_path)
    curves = _curves(d)
    out = {}
    for zeta, (w, mean, lo, hi) in curves.items():
        key = f"{zeta:g}".replace(".", "p")
        w_peak, g_peak = C.parabolic_peak(w, mean)
        w_cl, g_cl = fl.theory.gain_peak(zeta)
        out[f"G_peak_zeta_{key}"] = g_peak
        out[f"omega_peak_zeta_{key}"] = w_peak
        out[f"G_peak_classical_zeta_{key}"] = float(g_cl)
        out[f"omega_peak_classical_zeta_{key}"] = float(w_cl)
        out[f"max_rel_dev_from_classical_zeta_{key}"] = float(np.max(np.abs(mean / fl.theory.gain(w, zeta) - 1)))
        out[f"max_phase_spread_zeta_{key}"] = float(np.max((hi - lo) / mean))
        out[f"zeta_theory_{key}"] = float(d[zeta]["zeta_theory"])
        out[f"n_not_ok_zeta_{key}"] = float(np.sum(d[zeta]["status"] != "ok"))
        # the top of the grid: the paper says G "saturates at 1"; the classical curve falls to 0
        out[f"G_high_freq_zeta_{key}"] = float(mean[np.argmax(w)])
        out[f"G_high_freq_classical_zeta_{key}"] = float(fl.theory.gain(np.max(w), zeta))
    low = [mean[np.argmin(w)] for w, mean, _, _ in curves.values()]
    out["G_low_freq"] = float(np.mean(low))
    out["omega_low_freq"] = float(min(np.min(w) for w, _, _, _ in curves.values()))
    out["omega_high_freq"] = float(max(np.max(w) for w, _, _, _ in curves.values()))
    import h5py
    with h5py.File(h5_path, "r") as f:
        p = C.read_parameters(f)
    out.update(m_star=float(p["m_star"]), re_f=float(p["re_f"]), a_star=float(p["a_star"]),
               zeta_at_m_star_0p16=float(p["zeta_at_m_star_reference"]))
    return out


def plot(h5_path, png_path):
    import flonon_ti as fl

    d = _load(h5_path)
    curves = _curves(d)
    fig, ax = C.figure(2, 1, width=6.0, height=4.3)
    a, b = ax[0]
    g = d[min(d)]
    t, dx = g["example_t"], g["example_dX"]
    a.plot(t, dx[:, 0], color="tab:blue", lw=0.8, label=r"leader $\Delta X_1$")
    a.plot(t, dx[:, 1], color="tab:green", lw=0.8, label=r"follower $\Delta X_2$")
    a.axvline(AC_ON, color="k", ls="--", lw=0.8, label="AC force on")
    a.set_xlim(0, min(t[-1], AC_ON + 40.0))
    a.set_xlabel("time t [s]")
    a.set_ylabel(r"$\Delta X_n = X_n^{AC} - X_n$ [cm]")
    a.set_title(rf"(a) $\zeta$ = {min(d):g}, $\bar\omega$ = {float(g['example_omega_bar']):.3g}")
    a.legend(fontsize=7)
    w_line = np.linspace(0.0, 1.55, 400)
    for (zeta, (w, mean, lo, hi)), col in zip(sorted(curves.items()), C.COLORS):
        b.fill_between(w, lo, hi, color=col, alpha=0.3)
        b.plot(w, mean, "x-", color=col, ms=4, lw=1.0, label=rf"simulation, $\zeta$ = {zeta:g}")
        b.plot(w_line, fl.theory.gain(w_line, zeta), "-", color=col, lw=2.0, alpha=0.5,
               label=rf"classical, $\zeta$ = {zeta:g}")
    b.axhline(1.0, color="0.6", lw=0.6)
    b.set_xlabel(r"driving frequency $\bar\omega = \omega/\omega_0$")
    b.set_ylabel(r"gain factor $G = \sigma(\Delta X_2)/\sigma(\Delta X_1)$")
    b.set_title("(b) resonance curves; band: min/max over 8 phases")
    b.legend(fontsize=7)
    C.save_figure(fig, png_path, f"Gain factor of a forced pair (paper Fig. 11): A = {AMPLITUDE:g} cm, "
                                 f"f = {FREQUENCY:g} Hz, tau = 0.5 s, open; zeta set by the mass")
