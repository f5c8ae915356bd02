"""Fig. 14a: instability time in flaps against M* for nine (Re_f, A*) pairs (paper Sec. V.B).

What runs
    For every (Re_f, A*) pair and M* a chain of 16 identical flyers starts on
    the lattice S0 = 1 + 1/6 at the leader's U* and runs until its first
    collision or separation (``on_collision="stop"``).  The failing flyer is
    flyer N_max + 1 -- the paper's "flyer N that collides with its upstream
    neighbour".  The growth of its speed deviation gives the instability time.

Instability time (the paper's definition, made precise)
    The paper fits ``Delta U_N ~ exp(gamma (t - t0))`` to the slope of
    ``ln |Delta U_N|``, ``Delta U_N = U_N - U*``, from the onset ``t0`` of the
    growth, and reports ``T_I f = f / gamma`` in flaps.  Here:

    1. ``Delta U_N = <U_N> - <U_1>``: means over half-period windows, which
       remove the flapping ripple exactly (thrust varies as cos^2, period 1/2),
       taken relative to the leader's mean speed -- the speed the formation
       actually holds (it differs from the closed-form U* by the ripple's
       nonlinear bias, up to 0.5 % at small M*, which would otherwise put a
       floor under ``ln |Delta U_N|``).
    2. Envelope: running maximum of ``|Delta U_N|`` over one natural period of
       a bond, ``1 / f_R`` (``fl.theory.resonant_frequency_dimensionless``), so
       that the zero crossings of the oscillation do not enter the fit.
    3. ``t0`` is the envelope's minimum (the initial transient has decayed and
       the flonon starts to grow); ``gamma`` is the least-squares slope of
       ``ln`` envelope from ``t0`` to the failure.  Fewer than four windows in
       that interval: no estimate (NaN).

    At large M* the growth before failure spans only one or two oscillations
    of a bond (f_R/f ~ 0.03), so "the" growth rate depends on how it is read:
    a fit through the successive maxima instead of the envelope gives up to
    twice the time there (20-35 flaps at M* ~ 30); below M* ~ 3 the two agree
    within ~20 %.

    The caption of the paper's figure calls the same quantity "from
    initialization to collision"; the time to failure is stored beside it
    (``time_to_failure``) and is 1.5-13 (median 8) times longer.

Parameter choices (the paper is silent)
    The nine pairs: Re_f in {400, 1500, 5000} x A* in {0.25, 0.375, 0.5}; they
    contain the paper's baseline (1500, 0.375) and the pair of its Fig. 14b
    (400, 0.25).  M*: 16 log-spaced values in [0.05, 32] (the paper's range).
    300 periods (every chain has failed by 140), dt = 0.01.

    python -m flonon_ti.experiments.instability  (or: flonon reproduce instability -o out)
"""

from __future__ import annotations

import numpy as np

from . import _large_common as L

NAME = "instability"
FIGURE = "Fig. 14a"

# ---- parameter block -------------------------------------------------------------
FULL = dict(m_star=np.geomspace(0.05, 32.0, 16), re_f=[400.0, 1500.0, 5000.0], a_star=[0.25, 0.375, 0.5],
            t_end=300.0)
QUICK = dict(m_star=np.geomspace(0.05, 32.0, 6), re_f=[1500.0], a_star=[0.375], t_end=200.0)
DT = 0.01
WINDOW = 0.5          # periods: half a flap removes the cos^2 thrust ripple exactly
MIN_POINTS = 4


def instability_time(speed_flyer, speed_leader, failure_time, resonance, window=WINDOW):
    """Instability time [flaps] from window-mean speeds of the failing flyer and the leader.

    Parameters
    ----------
    speed_flyer, speed_leader : (W,) window means of U_N and U_1 (NaN after the failure)
    failure_time : time of the failure [periods]
    resonance : f_R / f of a bond (sets the envelope window)

    Returns
    -------
    (T_I, t0, gamma, c): flaps, onset time [periods], growth rate [1/period] and the
    fit's intercept (``ln envelope = c + gamma t``); NaNs if fewer than
    ``MIN_POINTS`` windows lie between onset and failure.
    """
    nothing = (np.nan, np.nan, np.nan, np.nan)
    n = int(np.floor(failure_time / window + 1e-9))
    d = np.abs(np.asarray(speed_flyer[:n]) - np.asarray(speed_leader[:n]))
    if n < MIN_POINTS or not np.all(np.isfinite(d)):
        return nothing
    half = max(1, int(round(1.0 / (resonance * window)))) // 2
    env = np.array([d[max(0, i - half):i + half + 1].max() for i in range(n)])
    log_env = np.log(np.maximum(env, 1e-300))
    start = int(np.argmin(log_env))
    if n - start < MIN_POINTS:
        return nothing
    centres = (np.arange(start, n) + 0.5) * window
    gamma, intercept = np.polyfit(centres, log_env[start:], 1)
    if gamma <= 0:
        return np.nan, start * window, gamma, intercept
    return 1.0 / gamma, start * window, gamma, intercept


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    clock = L.Stopwatch()
    m_star = np.asarray(p["m_star"], float)
    pairs = [(r, a) for r in p["re_f"] for a in p["a_star"]]
    re_e = np.repeat([q[0] for q in pairs], m_star.size)
    a_e = np.repeat([q[1] for q in pairs], m_star.size)
    m_e = np.tile(m_star, len(pairs))
    res = fl.simulate(n_flyers=L.CHAIN, t_end=p["t_end"], dt=DT, save_every=None, stats_every=WINDOW,
                      m_star=m_e, re_f=re_e, a_star=a_e, spacing=L.LATTICE, on_collision="stop", **L.EVENTS)
    e = m_e.size
    k = np.maximum(res.event_flyer - 1, 0)
    speed_n = res.stats["U_mean"][np.arange(e), :, k]
    speed_1 = res.stats["U_mean"][:, :, 0]
    resonance = fl.theory.resonant_frequency_dimensionless(m_e, re_e, a_e, L.LATTICE, np.inf, c_t=L.C_T, c_d=L.C_D)
    flaps, onset, gamma, intercept = (np.full(e, np.nan) for _ in range(4))
    for i in range(e):
        if res.status[i] in ("collision", "separation"):
            flaps[i], onset[i], gamma[i], intercept[i] = instability_time(speed_n[i], speed_1[i], res.event_time[i], resonance[i])
    runtime = clock.elapsed

    shape = (len(pairs), m_star.size)
    params = dict(p, dt=DT, window=WINDOW, chain=L.CHAIN, spacing=L.LATTICE, c_t=L.C_T, c_d=L.C_D, tau="inf",
                  geometry="open", min_points=MIN_POINTS, **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="Instability time of the first failing flyer of an unperturbed chain, "
                                   "against M* for (Re_f, A*) pairs.") as f:
        L.put(f, "m_star", m_star, "", "dimensionless mass M*", "m_star")
        L.put(f, "re_f", [q[0] for q in pairs], "", "Re_f of each pair", "pair")
        L.put(f, "a_star", [q[1] for q in pairs], "", "A* of each pair", "pair")
        L.put(f, "flaps", flaps.reshape(shape), "flaps", "instability time T_I f = f / gamma", "pair, m_star")
        L.put(f, "growth_rate", gamma.reshape(shape), "1/period", "fitted growth rate gamma", "pair, m_star")
        L.put(f, "fit_intercept", intercept.reshape(shape), "ln(A f)", "ln envelope = intercept + gamma t",
              "pair, m_star")
        L.put(f, "onset", onset.reshape(shape), "periods", "onset t0 of the growth (envelope minimum)",
              "pair, m_star")
        L.put(f, "time_to_failure", res.event_time.reshape(shape), "periods", "time of the first failure",
              "pair, m_star")
        L.put(f, "failing_flyer", res.event_flyer.reshape(shape), "", "1-based flyer that failed first (N_max + 1)",
              "pair, m_star")
        L.put(f, "first_event", res.status.reshape(shape), "", "kind of the first failure", "pair, m_star")
        L.put(f, "resonance", resonance.reshape(shape), "1/period", "bond natural frequency f_R / f (theory)",
              "pair, m_star")
        L.put(f, "t_window", res.t_stats - WINDOW / 2, "periods", "centres of the half-period windows", "window")
        L.put(f, "delta_u", (speed_n - speed_1).reshape(shape + (-1,)), "A f",
              "window mean of U_N - U_1 for the failing flyer (NaN after the failure)", "pair, m_star, window")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, flaps = f["m_star"][()], f["flaps"][()]
        re_f, a_star = f["re_f"][()], f["a_star"][()]
        ttf = f["time_to_failure"][()]
    with np.errstate(all="ignore"):
        typical = np.exp(np.nanmean(np.log(flaps), axis=0))    # geometric mean over the pairs
    base = np.nonzero((re_f == 1500.0) & (a_star == 0.375))[0]
    out = dict(flaps_min=float(np.nanmin(flaps)), flaps_max=float(np.nanmax(flaps)),
               M_at_shortest=float(m[np.nanargmin(typical)]),
               flaps_typical_min=float(np.nanmin(typical)),
               flaps_typical_small_m=float(typical[0]), flaps_typical_large_m=float(typical[-1]),
               time_to_failure_min=float(np.nanmin(ttf)), time_to_failure_max=float(np.nanmax(ttf)),
               estimated_fraction=float(np.mean(np.isfinite(flaps))))
    if base.size:
        row = flaps[base[0]]
        out["flaps_baseline_at_m1"] = float(row[np.argmin(np.abs(np.log(m)))])
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, flaps = f["m_star"][()], f["flaps"][()]
        re_f, a_star = f["re_f"][()], f["a_star"][()]
        ttf = f["time_to_failure"][()]
        du, tw = f["delta_u"][()], f["t_window"][()]
        onset, gamma, c = f["onset"][()], f["growth_rate"][()], f["fit_intercept"][()]
    fig, axes = L.figure(3, 1, width=5.0, height=4.0)
    ax = axes[0, 0]
    markers = "os^"
    for j in range(flaps.shape[0]):
        ax.plot(m, flaps[j], marker=markers[j % 3], ms=4, lw=1,
                label=f"Re_f = {re_f[j]:g}, A* = {a_star[j]:g}")
    ax.axhspan(2, 20, color="grey", alpha=0.15, label="paper: 2-20 flaps")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$M^*$")
    ax.set_ylabel("instability time $T_I f$ (flaps)")
    ax.set_title("(a) growth time of the failing flyer")
    ax.legend(fontsize=6)
    ax = axes[0, 1]
    for j in range(ttf.shape[0]):
        ax.plot(m, ttf[j], marker=markers[j % 3], ms=4, lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$M^*$")
    ax.set_ylabel("time to the first failure (periods)")
    ax.set_title("(b) from initialization to failure")
    ax = axes[0, 2]
    j = int(np.argmin(np.abs(re_f - 1500.0) + np.abs(a_star - 0.375)))
    for i in np.linspace(0, m.size - 1, min(4, m.size)).astype(int):
        y = np.abs(du[j, i])
        line, = ax.semilogy(tw, y, lw=0.8, label=f"M* = {m[i]:.3g}")
        if np.isfinite(gamma[j, i]) and np.isfinite(onset[j, i]):
            good = np.isfinite(y) & (tw >= onset[j, i])
            if good.any():
                t_fit = tw[good]
                ax.semilogy(t_fit, np.exp(c[j, i] + gamma[j, i] * t_fit), "--", color=line.get_color(), lw=1)
    ax.set_xlabel("t (periods)")
    ax.set_ylabel(r"$|\langle U_N\rangle - \langle U_1\rangle|$ (A f)")
    ax.set_title(f"(c) Re_f = {re_f[j]:g}, A* = {a_star[j]:g}: fits (dashed)", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Instability growth of unperturbed chains (paper Fig. 14a)")


if __name__ == "__main__":
    L.script_main(NAME)
