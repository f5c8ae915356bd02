"""Fig. 14b: relative propagation speed of a disturbance against M* (paper Sec. V.B).

What runs
    Three flyers at (Re_f, A*) = (400, 0.25) on the lattice S0 = 1 + 1/6.  Once
    the start-up transient has died out the leader gets the paper's kick
    ``F1 = eta M*`` (a velocity change ``eta`` in A f; in our units an impulse
    ``-eta M* / (pi^2 C_T A*/2)`` F0 x periods, backward as in the paper's
    Eq. ImpulseForceGaussian), ``eta in {0.5, 1, 2, 4} x 1e-3``.  Each M* runs as
    one ensemble of five formations: the four kicks and an unkicked twin, so
    ``Delta U_n = U_n(kicked) - U_n(twin)`` is the disturbance alone (results
    do not depend on the batch, bitwise).

Propagation speed (the paper's Eq. Unprop, made precise)
    The paper: "each flyer slows down slightly later than the previous one".
    The disturbance is at flyer n when that flyer's slow-down peaks: ``t_n`` is
    the first local maximum of ``|Delta U_n|`` that reaches 30 % of its largest
    value (later maxima can be larger: flyer 3 is driven near resonance by
    flyer 2 and keeps growing for a while).  In the lab frame the disturbance
    went from ``X_1(t_1)`` to ``X_3(t_3)``: ``U_P = (X_3(t_3) - X_1(t_1)) / (t_3 - t_1)``
    and ``U_P^rel = |U_P - <U>| / <U>`` with ``<U>`` the mean speed of the three
    (unkicked) flyers after the kick.  ``U_P^rel = 1`` is a disturbance that
    stays put in the lab: the wake itself does not move.

Bounds overlaid (``fl.theory``)
    flight speed: ``U_P^rel = 1`` (small M*);
    wave speed: the group speed of the diodic mass-spring chain at the fastest
    allowed wave number of N = 3, ``q lambda = pi/4`` (``allowed_wave_numbers``),
    ``U_wave/U = group_speed(pi/4, omega_0)`` with ``omega_0 = 2 pi f_R/f``
    (``resonant_frequency_dimensionless``) and ``lambda = U/f`` as in the paper.

Parameter choices (the paper is silent)
    M*: 16 log-spaced values in [0.05, 28] (the paper's range).  Kick at
    ``t0 = 20 + 4 tau_d`` (``tau_d = 2/gamma``, ``gamma`` the drag damping of a
    bond from ``fl.theory.linear_chain``: the transient has decayed by e^-4),
    rounded to a whole period; run ``max(20, 8 pi / omega_0)`` periods past it.
    Kick duration 0.2 periods (the paper's ``2 Delta`` with a solver step
    ``Delta`` of 0.1 period), ``sigma = duration / 4``.  dt = 0.01 periods;
    saved every step (the peak times are read off the saves).

    python -m flonon_ti.experiments.propagation  (or: flonon reproduce propagation -o out)
"""

from __future__ import annotations

import math

import numpy as np

from . import _large_common as L

NAME = "propagation"
FIGURE = "Fig. 14b"

# ---- parameter block -------------------------------------------------------------
FULL = dict(m_star=np.geomspace(0.05, 28.0, 16))
QUICK = dict(m_star=np.geomspace(0.05, 28.0, 4))
RE_F = 400.0
A_STAR = 0.25
N_FLYERS = 3
ETA = [0.5e-3, 1e-3, 2e-3, 4e-3]     # velocity change of the kick, A f
# The paper: "stronger impulse forces lead to collisions, so we do not pursue those here";
# these stronger kicks run beside the others and only their outcome is kept.
STRONGER_ETA = [8e-3, 32e-3, 128e-3, 512e-3]
DURATION = 0.2
DT = 0.01
PEAK_FRACTION = 0.3
LARGE_M = 3.0          # M* from which the wave-speed regime is fitted (headline slope)


def first_peak(y, fraction=PEAK_FRACTION):
    """Index of the first local maximum of ``|y|`` reaching ``fraction`` of its maximum."""
    a = np.abs(np.asarray(y, float))
    thr = fraction * np.nanmax(a)
    inner = np.nonzero((a[1:-1] >= a[:-2]) & (a[1:-1] > a[2:]) & (a[1:-1] >= thr))[0] + 1
    return int(inner[0]) if inner.size else int(np.nanargmax(a))


def wave_bound(m_star, re_f=RE_F, a_star=A_STAR, n_flyers=N_FLYERS):
    """``U_wave / U`` at the fastest allowed wave number (paper Eq. uwave), per M*."""
    import flonon_ti as fl
    q = float(np.min(fl.theory.allowed_wave_numbers(n_flyers)))
    omega0 = 2 * math.pi * np.asarray(fl.theory.resonant_frequency_dimensionless(
        m_star, re_f, a_star, L.LATTICE, np.inf, c_t=L.C_T, c_d=L.C_D))
    return np.asarray(fl.theory.group_speed(q, omega0, 1.0)), q


def _one_mass(m_star):
    import flonon_ti as fl

    chain = fl.theory.linear_chain(m_star, RE_F, A_STAR, L.LATTICE, np.inf, c_t=L.C_T, c_d=L.C_D)
    t0 = float(np.round(20.0 + 4.0 * 2.0 / chain.damping))
    t_end = t0 + float(np.ceil(max(20.0, 8.0 * math.pi / chain.natural_frequency)))
    kicks = np.concatenate([[0.0], -L.impulse_for_velocity(ETA + STRONGER_ETA, m_star, A_STAR)])
    res = fl.simulate(n_flyers=N_FLYERS, t_end=t_end, dt=DT, save_every=DT, m_star=m_star, re_f=RE_F,
                      a_star=A_STAR, spacing=L.LATTICE, forcing=(fl.Impulse(1, kicks, t0, DURATION, DURATION / 4),),
                      **L.EVENTS)
    keep = res.t >= t0 - 1.0
    t, x_twin, u_twin = res.t[keep], res.X[0, keep], res.U[0, keep]
    du = res.U[1:, keep] - u_twin[None]
    u_mean = float(np.mean(u_twin[t >= t0]))
    times, places = np.zeros((len(ETA), N_FLYERS)), np.zeros((len(ETA), N_FLYERS))
    for k in range(len(ETA)):
        after = t >= t0 - DURATION
        for n in range(N_FLYERS):
            i = first_peak(np.where(after, du[k, :, n], 0.0))
            times[k, n] = t[i]
            places[k, n] = res.X[k + 1, keep][i, n]
    speed_lab = (places[:, -1] - places[:, 0]) / (times[:, -1] - times[:, 0])
    rel = np.abs(speed_lab - u_mean) / u_mean
    # Downsample the traces for the figure (every 0.05 periods).
    step = 5
    n = 1 + len(ETA)
    return dict(rel=rel, times=times - t0, places=places, u_mean=u_mean, t0=t0, t_end=t_end,
                status=np.asarray(res.status)[:n], stronger_failed=np.asarray(res.failed)[n:],
                stronger_invalid=np.asarray(res.invalid)[n:], trace_t=t[::step] - t0, trace_du=du[:len(ETA), ::step],
                zeta=chain.damping_ratio)


def run(path, quick=False):
    p = QUICK if quick else FULL
    clock = L.Stopwatch()
    m_star = np.asarray(p["m_star"], float)
    rows = [_one_mass(m) for m in m_star]
    runtime = clock.elapsed
    bound, q = wave_bound(m_star)
    params = dict(p, re_f=RE_F, a_star=A_STAR, n_flyers=N_FLYERS, eta=ETA, duration=DURATION, sigma=DURATION / 4,
                  dt=DT, spacing=L.LATTICE, peak_fraction=PEAK_FRACTION, c_t=L.C_T, c_d=L.C_D, tau="inf",
                  geometry="open", **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="Relative propagation speed of a kick on the leader of three flyers, "
                                   "against M*, with the flight-speed and wave-speed bounds.") as f:
        L.put(f, "m_star", m_star, "", "dimensionless mass M*", "m_star")
        L.put(f, "eta", ETA, "A f", "velocity change of the kick (F1 = eta M*)", "kick")
        L.put(f, "speed_rel", np.array([r["rel"] for r in rows]), "",
              "relative propagation speed U_P^rel", "m_star, kick")
        L.put(f, "peak_times", np.array([r["times"] for r in rows]), "periods",
              "time after the kick of each flyer's first slow-down peak", "m_star, kick, flyer")
        L.put(f, "mean_speed", [r["u_mean"] for r in rows], "A f", "mean flight speed after the kick", "m_star")
        L.put(f, "kick_time", [r["t0"] for r in rows], "periods", "kick time t0", "m_star")
        L.put(f, "damping_ratio", [r["zeta"] for r in rows], "", "bond damping ratio (fl.theory.linear_chain)",
              "m_star")
        L.put(f, "all_ok", np.array([np.all(r["status"] == "ok") for r in rows]), "",
              "no formation failed", "m_star")
        L.put(f, "stronger_eta", STRONGER_ETA, "A f", "velocity change of the stronger kicks", "stronger")
        L.put(f, "stronger_failed", np.array([r["stronger_failed"] for r in rows]).astype(np.int8), "",
              "1: the stronger kick broke the group (Result.failed)", "m_star, stronger")
        L.put(f, "stronger_invalid", np.array([r["stronger_invalid"] for r in rows]).astype(np.int8), "",
              "1: no outcome (Result.invalid)", "m_star, stronger")
        L.put(f, "wave_bound", bound, "flight speeds", "group speed of the diodic chain at q lambda = pi/4",
              "m_star")
        f["wave_bound"].attrs["wave_number"] = q
        tr = f.create_group("traces")
        for i, r in enumerate(rows):
            g = tr.create_group(f"{i:02d}")
            g.attrs["m_star"] = float(m_star[i])
            L.put(g, "t", r["trace_t"], "periods", "time after the kick", "save")
            L.put(g, "delta_u", r["trace_du"], "A f", "U_n(kicked) - U_n(twin)", "kick, save, flyer")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, rel, bound = f["m_star"][()], f["speed_rel"][()], f["wave_bound"][()]
        ok = f["all_ok"][()]
        strong_eta, strong = f["stronger_eta"][()], f["stronger_failed"][()].astype(bool)
        strong_invalid = f["stronger_invalid"][()].astype(bool)
    mean = rel.mean(axis=1)
    heavy = m >= LARGE_M
    slope = np.polyfit(np.log(m[heavy]), np.log(mean[heavy]), 1)[0] if heavy.sum() >= 2 else np.nan
    return dict(speed_rel_small_M=float(mean[0]), speed_rel_large_M=float(mean[-1]),
                wave_bound_large_M=float(bound[-1]), ratio_to_wave_bound_large_M=float(mean[-1] / bound[-1]),
                large_m_log_slope=float(slope),
                kick_spread_max=float(np.max((rel.max(axis=1) - rel.min(axis=1)) / mean)),
                max_over_bounds=float(np.max(mean / np.minimum(1.0, bound))),
                all_ok=float(np.all(ok)),
                stronger_invalid=float(strong_invalid.sum()),
                **{f"stronger_kick_failed_fraction_eta_{e * 1e3:g}e-3": float(np.mean(strong[~strong_invalid[:, j], j]))
                   for j, e in enumerate(strong_eta)})


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, rel, bound = f["m_star"][()], f["speed_rel"][()], f["wave_bound"][()]
        eta = f["eta"][()]
        traces = [(f[f"traces/{k}"].attrs["m_star"], f[f"traces/{k}/t"][()], f[f"traces/{k}/delta_u"][()])
                  for k in sorted(f["traces"])]
        times = f["peak_times"][()]
    fig, axes = L.figure(2, 1, width=5.6, height=4.2)
    ax = axes[0, 0]
    for k, e in enumerate(eta):
        ax.loglog(m, rel[:, k], "o", ms=5 - k, mfc="none", label=f"$\\eta$ = {e * 1e3:g}e-3")
    mm = np.geomspace(m.min() / 1.5, m.max() * 1.5, 200)
    wb, _ = wave_bound(mm)
    ax.loglog(mm, np.ones_like(mm), "k--", lw=1, label=r"$\tilde U_{flight}$")
    ax.loglog(mm, wb, "k-.", lw=1, label=r"$\tilde U_{wave}$ ($q\lambda = \pi/4$)")
    ax.set_ylim(min(rel.min(), bound.min()) / 2, 5)
    ax.set_xlabel("$M^*$")
    ax.set_ylabel(r"$U_P^{rel}$")
    ax.set_title(r"(a) N = 3, Re$_f$ = 400, A* = 0.25")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    pick = np.unique(np.linspace(0, len(traces) - 1, min(3, len(traces))).astype(int))
    for j, i in enumerate(pick):
        ms, t, du = traces[i]
        scale = np.max(np.abs(du[-1]))
        for n in range(du.shape[2]):
            ax.plot(t, du[-1, :, n] / scale + 2.5 * j, color=f"C{n}", lw=0.8,
                    label=f"flyer {n + 1}" if j == 0 else None)
            ax.plot(times[i, -1, n], np.interp(times[i, -1, n], t, du[-1, :, n]) / scale + 2.5 * j, "kx", ms=5)
        ax.text(t[-1], 2.5 * j + 0.5, f"M* = {ms:.3g}", ha="right", fontsize=8)
    ax.set_xlabel("time after the kick (periods)")
    ax.set_ylabel(r"$\Delta U_n$ / max (offset per M*)")
    ax.set_title("(b) slow-down peaks (x) for the largest kick")
    ax.legend(fontsize=7, loc="lower right")
    L.save_figure(fig, png_path, title="Disturbance propagation down a three-flyer chain (paper Fig. 14b)")


if __name__ == "__main__":
    L.script_main(NAME)
