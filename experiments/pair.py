"""Fig. 5: two identical flyers in a cyclic tank (paper Sec. III.C).

One ensemble over A (5 values), f = 2, 3, 4 Hz and three initial spacings
S0 = j + 0.3 (j = 1, 2, 3; each inside the basin of the state j + 1/6,
which lies between the unstable spacings ~j - 1/6 and ~j + 5/6).  Every
formation runs until the follower has settled; the gap g, speed U and
spacing S = g f/U are averaged over the last windows (whole periods).  A
formation is assigned to state j = round(S - 1/6).  Compared with the
steady theory: S* = j + 1/6 for tau -> inf (the paper's lines) and the
finite-tau roots of cos(2 pi S) = e^{-S/(f tau)}/2
(``fl.theory.equilibrium_spacings``), and U/U* = 1 (the pair flies at the
isolated speed).

Where the paper is silent (``experiments/PAPER.md``)
    The foil: the Ramananarivo foils (c = 3.8 cm, c s = 29 cm^2; ``CGS`` in
    ``experiments/_common.py``), the setup this figure reproduces.
    Tank circumference C = 400 cm: the paper does not give it.  It must hold
    the third state at the largest wavelength of the grid (3.2 lambda ~ 100 cm
    at A = 3 cm, f = 4 Hz) and leave a back gap long enough that the leader
    barely feels the follower's wake, as the paper observes (U/U* = 1 within
    small deviations at the largest gaps): the back gap of 300 cm takes
    > 4.8 tau to cross, so the wake reaching the leader has decayed below 1 %.
    A = 1-3 cm and f = 2, 3, 4 Hz as in the paper's figure; M* = 0.16 (the
    paper's one stated validation mass).
"""

from __future__ import annotations

import numpy as np

from . import _common as C

NAME = "pair"
FIGURE = "Fig. 5"

# ---- parameter block -------------------------------------------------------------
FULL = dict(
    amplitudes=[1.0, 1.5, 2.0, 2.5, 3.0],   # cm
    frequencies=[2.0, 3.0, 4.0],            # Hz (paper)
    initial_spacings=[1.3, 2.3, 3.3],       # S0, one per state
    t_end=40.0, window=1.0, average_windows=10,
)
QUICK = dict(FULL, amplitudes=[1.0, 2.0, 3.0], t_end=30.0)
LENGTH = 400.0          # cm, tank circumference (chosen)
M_STAR = C.M_STAR_VALIDATION
STEPS_PER_PERIOD = 64


def _theory_speed(amplitude, frequency):
    import flonon_ti as fl
    return fl.theory.equilibrium_speed(amplitude, frequency, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D)


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    amp, freq, s0 = (a.ravel() for a in np.meshgrid(np.asarray(p["amplitudes"], float),
                                                     np.asarray(p["frequencies"], float),
                                                     np.asarray(p["initial_spacings"], float),
                                                     indexing="ij"))
    dt = 1.0 / (STEPS_PER_PERIOD * freq.max())
    # Sample often enough that means over the last windows are period averages.
    save_every = 4 * dt
    res = fl.simulate(n_flyers=2, geometry="cyclic", length=LENGTH, **C.CGS,
                      mass=C.mass_from_m_star(M_STAR), amplitude=amp[:, None], frequency=freq[:, None],
                      spacing=s0[:, None], t_end=p["t_end"], dt=dt, save_every=save_every,
                      stats_every=p["window"])
    late = res.t > p["t_end"] - p["average_windows"] * p["window"] + 1e-9
    gap = np.mean(res.X[:, late, 0] - res.X[:, late, 1], axis=1)
    speed = np.mean(res.U[:, late, :], axis=(1, 2))
    spacing = np.nanmean(res.stats["S_mean"][:, -p["average_windows"]:, 1], axis=1)

    params = dict(p, length=LENGTH, m_star=M_STAR, dt=dt, **C.CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Identical pairs in a cyclic tank over A, f and initial spacing.") as f:
        g = f.create_group("ensemble")
        # Trajectories decimated to 0.1 s for the figure; the means used the full record.
        keep = slice(None, None, max(1, int(round(0.1 / save_every))))
        res.t, res.X, res.U = res.t[keep], res.X[:, keep], res.U[:, keep]
        C.put_result(g, res, description="one pair per (A, f, S0); trajectories every 0.1 s")
        s = f.create_group("summary")
        C.put(s, "amplitude", amp, "cm", "flapping amplitude A (both flyers)", "formation")
        C.put(s, "frequency", freq, "Hz", "flapping frequency f", "formation")
        C.put(s, "S0", s0, "wavelengths", "initial spacing", "formation")
        C.put(s, "gap", gap, "cm", "mean gap X1 - X2 over the last windows", "formation")
        C.put(s, "U", speed, "cm/s", "mean speed of the pair over the last windows", "formation")
        C.put(s, "S", spacing, "wavelengths", "mean spacing g f / U1 over the last windows", "formation")
        C.put(s, "U_star", _theory_speed(amp, freq), "cm/s", "isolated speed U* (theory)", "formation")


def _summary(h5_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        s = C.read_group(f["summary"])
        s["status"] = C.get(f["ensemble"], "status")
    s["state"] = np.round(s["S"] - 1.0 / 6.0).astype(int)
    s["wavelength"] = s["U"] / s["frequency"]
    return s


def _theory_state(j, frequency):
    import flonon_ti as fl
    stable, _ = fl.theory.equilibrium_spacings(frequency * C.TAU, j + 1.0)
    return float(stable[np.argmin(np.abs(stable - (j + 1 / 6)))])


def headline(h5_path):
    s = _summary(h5_path)
    ok = s["status"] == "ok"
    out = {
        "max_abs_U_over_Ustar_minus_1": float(np.max(np.abs(s["U"][ok] / s["U_star"][ok] - 1.0))),
        "median_abs_U_over_Ustar_minus_1": float(np.median(np.abs(s["U"][ok] / s["U_star"][ok] - 1.0))),
        "n_not_ok": float(np.sum(~ok)),
    }
    for j in (1, 2, 3):
        sel = ok & (s["state"] == j)
        out[f"S_state_{j}"] = float(np.mean(s["S"][sel])) if sel.any() else float("nan")
        out[f"n_state_{j}"] = float(np.sum(sel))
        theory = np.array([_theory_state(j, fq) for fq in s["frequency"][sel]])
        out[f"S_state_{j}_theory_finite_tau"] = float(np.mean(theory)) if sel.any() else float("nan")
        out[f"S_state_{j}_max_dev_from_theory"] = (float(np.max(np.abs(s["S"][sel] - theory)))
                                                  if sel.any() else float("nan"))
    # Each initial spacing S0 = j + 0.3 should end in state j.
    out["fraction_in_expected_state"] = float(np.mean(s["state"][ok] == np.floor(s["S0"][ok])))
    return out


def plot(h5_path, png_path):
    import flonon_ti as fl

    s = _summary(h5_path)
    ok = s["status"] == "ok"
    markers = {2.0: "^", 3.0: "o", 4.0: "s"}
    greens = {1: "#a1d99b", 2: "#41ab5d", 3: "#005a32"}
    fig, ax = C.figure(3, 1, width=4.8, height=4.0)
    a, b, c = ax[0]
    for fq in np.unique(s["frequency"]):
        for j in (1, 2, 3):
            sel = ok & (s["frequency"] == fq) & (s["state"] == j)
            kw = dict(marker=markers.get(fq, "o"), color=greens[j], ls="-", lw=0.8, ms=6)
            order = np.argsort(s["amplitude"][sel])
            a.plot(s["amplitude"][sel][order], s["gap"][sel][order], **kw)
            b.plot(s["gap"][sel] / C.CHORD, s["U"][sel] / s["U_star"][sel], ls="", marker=kw["marker"],
                   color=greens[j], ms=6)
            c.plot(s["wavelength"][sel] / C.CHORD, s["S"][sel], ls="", marker=kw["marker"], color=greens[j],
                   ms=6)
    for fq, m in markers.items():
        a.plot([], [], m, color="0.4", label=f"f = {fq:g} Hz")
    for j in (1, 2, 3):
        a.plot([], [], "s", color=greens[j], label=f"state near S = {j}+1/6")
    a.set_xlabel("flapping amplitude A [cm]")
    a.set_ylabel("equilibrium gap g [cm]")
    a.set_title("(a) gap")
    a.legend(fontsize=7)
    b.axhline(1.0, color="k", lw=0.8)
    dev = np.nanmax(np.abs(s["U"][ok] / s["U_star"][ok] - 1.0)) if ok.any() else 0.01
    b.set_ylim(1 - max(0.01, 1.3 * dev), 1 + max(0.01, 1.3 * dev))
    b.set_xlabel("gap g / c")
    b.set_ylabel("speed of the pair U / U*")
    b.set_title("(b) speed enhancement")
    lam = np.linspace(0.0, s["wavelength"].max() / C.CHORD * 1.05, 2)
    for j in (1, 2, 3):
        c.plot(lam, [j + 1 / 6] * 2, "k-", lw=0.8)
        for fq, ls in zip((2.0, 4.0), (":", "--")):
            st, _ = fl.theory.equilibrium_spacings(fq * C.TAU, j + 1.0)
            sj = st[np.argmin(np.abs(st - (j + 1 / 6)))]
            c.plot(lam, [sj] * 2, color="0.5", ls=ls, lw=0.8,
                   label=f"finite tau, f = {fq:g} Hz" if j == 1 else None)
    c.plot([], [], "k-", lw=0.8, label=r"$j + 1/6$ ($\tau\to\infty$)")
    c.set_xlabel(r"wavelength $\lambda / c = U/(f c)$")
    c.set_ylabel(r"spacing $S = g/\lambda$")
    c.set_title("(c) quantised spacings")
    c.legend(fontsize=7, loc="center right")
    C.save_figure(fig, png_path, f"Two identical flyers, cyclic tank C = {LENGTH:g} cm (paper Fig. 5), "
                                 f"tau = 0.5 s")
