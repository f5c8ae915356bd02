"""Fig. 3: the single isolated flyer (paper Sec. III.A).

One open-geometry ensemble: every (A, f) of the grid is one formation of a
single flyer started at a tenth of its equilibrium speed, so the terminal
speed is reached by the dynamics and not imposed.  The terminal speed is the
mean of U over the last windows (whole flapping periods), compared with the
closed form U* (paper Eq. Ueqm, ``fl.theory.equilibrium_speed``); Re = rho U c/mu
is shown against Re_f = rho A f c/mu, and the Strouhal number St = A f/U over
the grid.

Parameter choices (paper Sec. III.A; where it is silent, see experiments/GALLERY.md)
    rho = 1, mu = 0.01, c = 3.8 cm, C_T = 1, C_D = 10 as in the paper.  The
    grid spans A = 0.5-2.5 cm and f = 0.5-4 Hz: the paper does not list it,
    and because St = A f/U* = (A f)^(-1/3) / K depends on A f alone
    (U* = K (A f)^(4/3), K = 4.53 in cgs), its statement that St lies between
    0.1 and 0.5 fixes the range of A f to about 0.09-10.7 cm/s;
    this grid (A f = 0.25-10 cm/s) sits inside it, like the flapping foils of
    the experiments it reproduces.  The speed does not depend on the mass;
    the mass only sets how fast U relaxes: M* = 0.16 (the paper's one stated
    validation mass).  The experimental points of the paper's panel (a) are
    not reproduced (no data).

Headline keys
    St_min, St_max (paper: within 0.1-0.5), max_rel_err_U_vs_Ustar,
    speed_exponent (theory 4/3) and speed_prefactor (theory
    (rho c/mu)^(1/3) (C_T/(2 C_D))^(2/3) pi^(4/3) ~ 21 (C_T/C_D)^(2/3)).
"""

from __future__ import annotations

import numpy as np

from . import _common as C

NAME = "solo"
FIGURE = "Fig. 3"

# ---- parameter block -------------------------------------------------------------
FULL = dict(
    amplitudes=[0.5, 1.0, 1.5, 2.0, 2.5],                 # cm, peak-to-peak
    frequencies=[0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0],  # Hz (half-Hz grid: 2 s = whole periods)
    t_end=40.0,          # s: >= 15 relaxation times of the slowest flyer
    window=2.0,          # s, statistics window (a whole number of periods for every f)
    average_windows=5,   # terminal speed: mean over the last 5 windows (10 s)
)
QUICK = dict(FULL, amplitudes=[0.5, 1.5, 2.5], frequencies=[0.5, 2.0, 4.0], t_end=30.0)
M_STAR = C.M_STAR_VALIDATION
START_FRACTION = 0.1     # initial speed / U*
STEPS_PER_PERIOD = 64    # at the highest frequency


def _theory_speed(amplitude, frequency):
    import flonon_ti as fl
    return fl.theory.equilibrium_speed(amplitude, frequency, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D)


def run(path, quick=False):
    """Simulate the (A, f) grid in one ensemble and write ``path`` (HDF5)."""
    import flonon_ti as fl

    p = QUICK if quick else FULL
    amp, freq = np.meshgrid(np.asarray(p["amplitudes"], float), np.asarray(p["frequencies"], float),
                            indexing="ij")
    amp, freq = amp.ravel(), freq.ravel()
    u_star = _theory_speed(amp, freq)
    dt = 1.0 / (STEPS_PER_PERIOD * freq.max())
    res = fl.simulate(n_flyers=1, geometry="open", **C.CGS, mass=C.mass_from_m_star(M_STAR),
                      amplitude=amp[:, None], frequency=freq[:, None], speed=START_FRACTION * u_star,
                      t_end=p["t_end"], dt=dt, save_every=0.25, stats_every=p["window"])
    u_sim = np.nanmean(res.stats["U_mean"][:, -p["average_windows"]:, 0], axis=1)

    params = dict(p, m_star=M_STAR, start_fraction=START_FRACTION, dt=dt, **{k: v for k, v in C.CGS.items()})
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Isolated flyers over an (A, f) grid: terminal speed vs U*, Re vs Re_f, St.") as f:
        C.put_result(f.create_group("ensemble"), res,
                     description="one formation of one open flyer per (A, f), started at 0.1 U*")
        g = f.create_group("summary")
        C.put(g, "amplitude", amp, "cm", "peak-to-peak flapping amplitude A", "formation")
        C.put(g, "frequency", freq, "Hz", "flapping frequency f", "formation")
        C.put(g, "U_sim", u_sim, "cm/s", "terminal speed: mean U over the last windows", "formation")
        C.put(g, "U_star", u_star, "cm/s", "theory U* (paper Eq. Ueqm)", "formation")


def _summary(h5_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        s = C.read_group(f["summary"])
        status = C.get(f["ensemble"], "status")
    s["status"] = status
    s["Re"] = C.RHO * s["U_sim"] * C.CHORD / C.MU
    s["Re_f"] = C.RHO * s["amplitude"] * s["frequency"] * C.CHORD / C.MU
    s["St"] = s["amplitude"] * s["frequency"] / s["U_sim"]
    return s


def headline(h5_path):
    s = _summary(h5_path)
    af = s["amplitude"] * s["frequency"]
    slope, intercept = np.polyfit(np.log(af), np.log(s["U_sim"]), 1)
    theory_prefactor = float(_theory_speed(1.0 / np.pi, 1.0)) * np.pi ** (4.0 / 3.0)  # U*/(A f)^(4/3)
    return {
        "St_min": float(np.min(s["St"])),
        "St_max": float(np.max(s["St"])),
        "max_rel_err_U_vs_Ustar": float(np.max(np.abs(s["U_sim"] / s["U_star"] - 1.0))),
        "speed_exponent": float(slope),
        "speed_exponent_theory": 4.0 / 3.0,
        "speed_prefactor": float(np.exp(intercept)),
        "speed_prefactor_theory": theory_prefactor,
        "n_formations": float(len(af)),
        "n_not_ok": float(np.sum(s["status"] != "ok")),
    }


def plot(h5_path, png_path):
    import h5py

    s = _summary(h5_path)
    with h5py.File(h5_path, "r") as f:
        ens = f["ensemble"]
        t, u = C.get(ens, "t"), C.get(ens, "U")[:, :, 0]
    fig, ax = C.figure(4, 1, width=4.3, height=3.8)
    a, b, c, d = ax[0]
    amps = np.unique(s["amplitude"])
    f_line = np.linspace(0.2, s["frequency"].max() * 1.05, 200)
    for k, amp in enumerate(amps):
        sel = s["amplitude"] == amp
        col = C.COLORS[k % len(C.COLORS)]
        a.plot(s["frequency"][sel], s["U_sim"][sel], "o", color=col, label=f"A = {amp:g} cm")
        a.plot(f_line, _theory_speed(amp, f_line), "-", color="k", lw=0.8)
    a.plot([], [], "k-", lw=0.8, label="U* (theory)")
    a.set_xlabel("flapping frequency f [Hz]")
    a.set_ylabel("flight speed U [cm/s]")
    a.set_title("(a) terminal speed vs U*")
    a.legend(fontsize=7)

    ref_line = np.geomspace(s["Re_f"].min() / 1.5, s["Re_f"].max() * 1.5, 100)
    af_line = ref_line * C.MU / (C.RHO * C.CHORD)
    b.loglog(s["Re_f"], s["Re"], "o", color=C.COLORS[0], label="simulation")
    b.loglog(ref_line, C.RHO * _theory_speed(af_line, 1.0) * C.CHORD / C.MU, "k-", lw=0.8,
             label=r"theory, Re $\propto$ Re$_f^{4/3}$")
    b.set_xlabel(r"flapping Reynolds number Re$_f = \rho A f c/\mu$")
    b.set_ylabel(r"Reynolds number Re $= \rho U c/\mu$")
    b.set_title("(b) Re vs Re$_f$")
    b.legend(fontsize=7)

    c.semilogx(s["Re_f"], s["St"], "o", color=C.COLORS[1], label="simulation")
    c.semilogx(ref_line, af_line / _theory_speed(af_line, 1.0), "k-", lw=0.8, label="theory A f/U*")
    c.axhspan(0.2, 0.4, color="0.9", label="optimal 0.2-0.4")
    c.axhline(0.1, color="0.5", ls="--", lw=0.8)
    c.axhline(0.5, color="0.5", ls="--", lw=0.8, label="paper: 0.1-0.5")
    c.set_xlabel(r"Re$_f$")
    c.set_ylabel("Strouhal number St = A f / U")
    c.set_title("(c) Strouhal number")
    c.legend(fontsize=7)

    for k in np.linspace(0, len(u) - 1, min(6, len(u))).astype(int):
        d.plot(t, u[k] / s["U_star"][k], lw=0.8,
               label=f"A={s['amplitude'][k]:g} cm, f={s['frequency'][k]:g} Hz")
    d.axhline(1.0, color="k", lw=0.8, ls="--")
    d.set_xlabel("time t [s]")
    d.set_ylabel("U(t) / U*")
    d.set_title("(d) relaxation from 0.1 U*")
    d.legend(fontsize=6)
    C.save_figure(fig, png_path, "Single isolated flyer (paper Fig. 3): open geometry, M* = 0.16")
