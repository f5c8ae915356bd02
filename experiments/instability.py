"""Fig. 14a: instability time in flaps against M* for nine (Re_f, A*) pairs (paper Sec. V.B).

What runs
    For every (Re_f, A*) pair and M* a chain of 16 identical flyers starts on
    the lattice S0 = 1 + 1/6 at the leader's U* and runs until its first
    collision or separation (``on_collision="stop"``).  The failing flyer is
    flyer N_max + 1 -- the paper's "flyer N that collides with its upstream
    neighbour".  The growth of its speed deviation gives the instability time.

Instability time: the paper's fit (headline, dataset ``flaps``)
    The paper fits ``Delta U_N ~ exp(gamma (t - t0))`` to the slope of
    ``ln |Delta U_N|``, ``Delta U_N = U_N - U*`` of the instantaneous speed
    against the closed-form U* (Eq. Ueqm), from the onset ``t0`` of the
    growth, and reports ``T_I f = f / gamma`` in flaps.  Made precise here:

    1. ``Delta U_N(t) = U_N(t) - U*``, sampled every ``SAVE_EVERY`` periods.
    2. Envelope: running maximum of ``|Delta U_N|`` over one natural period
       of a bond, ``1 / f_R`` (``fl.theory.resonant_frequency_dimensionless``),
       so that the zero crossings of the flapping ripple and of the bond's
       oscillation (where ``ln |Delta U_N|`` dives to -inf) do not enter the fit.
    3. ``t0`` is the envelope's minimum; ``gamma`` the least-squares slope of
       ``ln`` envelope from ``t0`` to the failure.  Fewer than ``MIN_POINTS``
       half-periods' worth of samples, or a fitted growth from ``t0`` to the
       failure of less than ``MIN_EFOLDS`` e-folds: no estimate (NaN).

    The flapping ripple of ``U_N`` (and its bias against U*) is a floor under
    ``|Delta U_N|``.  For the lightest flyers (M* < ~0.12) the ripple is as
    large as the deviation at failure, ``ln |Delta U_N|`` barely rises, and the
    fit has no rate to give (NaN; ``estimated_fraction`` counts the rest).

Second curve (dataset ``flaps_mean_fit``)
    The same envelope fit on half-period means relative to the leader,
    ``<U_N> - <U_1>``: half a flap removes the cos^2 thrust ripple exactly and
    the leader's mean is the speed the formation holds, so the floor is much
    lower and the fit reaches back to the start of the growth.  It gives
    shorter times at moderate M* (its fit spans the fast late growth and the
    slow early one alike; see ``experiments/PAPER.md`` for both).

    At large M* the growth before failure spans only one or two oscillations
    of a bond (f_R/f ~ 0.03), so "the" growth rate depends on how it is read.
    The caption of the paper's figure calls the same quantity "from
    initialization to collision"; the time to failure is stored beside it
    (``time_to_failure``): 1.0-7.0 (median 6.5) times the paper's-fit time,
    1.5-13 (median 8) times the second curve's.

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
SAVE_EVERY = 0.05     # periods: instantaneous speeds for the paper's fit (10 samples a ripple period)
WINDOW = 0.5          # periods: half a flap removes the cos^2 thrust ripple exactly (second curve)
MIN_POINTS = 4
MIN_EFOLDS = 1.0      # growth from onset to failure below e^1: no rate (the ripple floor dominates)


def instability_time(speed_flyer, speed_leader, failure_time, resonance, window=WINDOW):
    """Instability time [flaps] from a sampled speed of the failing flyer and a reference.

    Parameters
    ----------
    speed_flyer : (W,) U_N: window means (second curve) or samples (paper's fit); NaN after the failure
    speed_leader : (W,) or scalar reference: the leader's window means, or U*
    failure_time : time of the failure [periods]
    resonance : f_R / f of a bond (sets the envelope window)
    window : sample spacing [periods]; sample i covers [i window, (i + 1) window)

    Returns
    -------
    (T_I, t0, gamma, c): flaps, onset time [periods], growth rate [1/period] and the
    fit's intercept (``ln envelope = c + gamma t``); NaNs if fewer than
    ``MIN_POINTS`` windows lie between onset and failure.
    """
    nothing = (np.nan, np.nan, np.nan, np.nan)
    n = int(np.floor(failure_time / window + 1e-9))
    ref = np.asarray(speed_leader, float)
    d = np.abs(np.asarray(speed_flyer[:n]) - (ref[:n] if ref.ndim else ref))
    if n < MIN_POINTS or not np.all(np.isfinite(d)):
        return nothing
    min_points = max(MIN_POINTS, int(round(MIN_POINTS * WINDOW / window)))
    if n < min_points:
        return nothing
    half = max(1, int(round(1.0 / (resonance * window)))) // 2
    env = np.array([d[max(0, i - half):i + half + 1].max() for i in range(n)])
    log_env = np.log(np.maximum(env, 1e-300))
    start = int(np.argmin(log_env))
    if n - start < min_points:
        return nothing
    centres = (np.arange(start, n) + 0.5) * window
    gamma, intercept = np.polyfit(centres, log_env[start:], 1)
    # A rate is defined only if the envelope grows at least MIN_EFOLDS e-folds above its floor.
    if gamma * (n - start) * window < MIN_EFOLDS:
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
    res = fl.simulate(n_flyers=L.CHAIN, t_end=p["t_end"], dt=DT, save_every=SAVE_EVERY, stats_every=WINDOW,
                      m_star=m_e, re_f=re_e, a_star=a_e, spacing=L.LATTICE, on_collision="stop", **L.EVENTS)
    e = m_e.size
    k = np.maximum(res.event_flyer - 1, 0)
    speed_n = res.stats["U_mean"][np.arange(e), :, k]
    speed_1 = res.stats["U_mean"][:, :, 0]
    u_inst = res.U[np.arange(e), :, k]                     # (E, saves): the failing flyer only
    t_save = np.asarray(res.t, float)
    res.X = res.U = None                                   # the chains' trajectories are not kept
    u_star = fl.theory.equilibrium_speed_dimensionless(re_e, c_t=L.C_T, c_d=L.C_D)
    resonance = fl.theory.resonant_frequency_dimensionless(m_e, re_e, a_e, L.LATTICE, np.inf, c_t=L.C_T, c_d=L.C_D)
    fits = {name: tuple(np.full(e, np.nan) for _ in range(4)) for name in ("paper", "mean")}
    for i in range(e):
        if res.failed[i]:                       # collision or separation (stall is off: L.EVENTS)
            for name, value in (("paper", instability_time(u_inst[i], u_star[i], res.event_time[i], resonance[i],
                                                           window=SAVE_EVERY)),
                                ("mean", instability_time(speed_n[i], speed_1[i], res.event_time[i],
                                                          resonance[i]))):
                for arr, v in zip(fits[name], value):
                    arr[i] = v
    flaps, onset, gamma, intercept = fits["paper"]
    runtime = clock.elapsed

    shape = (len(pairs), m_star.size)
    params = dict(p, dt=DT, window=WINDOW, save_every=SAVE_EVERY, min_efolds=MIN_EFOLDS, chain=L.CHAIN, spacing=L.LATTICE, c_t=L.C_T, c_d=L.C_D, tau="inf",
                  geometry="open", min_points=MIN_POINTS, **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="Instability time of the first failing flyer of an unperturbed chain, "
                                   "against M* for (Re_f, A*) pairs.") as f:
        L.put(f, "m_star", m_star, "", "dimensionless mass M*", "m_star")
        L.put(f, "re_f", [q[0] for q in pairs], "", "Re_f of each pair", "pair")
        L.put(f, "a_star", [q[1] for q in pairs], "", "A* of each pair", "pair")
        L.put(f, "flaps", flaps.reshape(shape), "flaps",
              "instability time T_I f = f / gamma, paper's fit: ln|U_N - U*| of instantaneous speeds",
              "pair, m_star")
        L.put(f, "growth_rate", gamma.reshape(shape), "1/period", "fitted growth rate gamma (paper's fit)",
              "pair, m_star")
        L.put(f, "fit_intercept", intercept.reshape(shape), "ln(A f)",
              "ln envelope = intercept + gamma t (paper's fit)", "pair, m_star")
        L.put(f, "onset", onset.reshape(shape), "periods", "onset t0 of the growth (envelope minimum, paper's fit)",
              "pair, m_star")
        m_flaps, m_onset, m_gamma, m_intercept = fits["mean"]
        L.put(f, "flaps_mean_fit", m_flaps.reshape(shape), "flaps",
              "instability time from half-period means relative to the leader (second curve)", "pair, m_star")
        L.put(f, "growth_rate_mean_fit", m_gamma.reshape(shape), "1/period", "growth rate of the second curve",
              "pair, m_star")
        L.put(f, "fit_intercept_mean_fit", m_intercept.reshape(shape), "ln(A f)",
              "ln envelope = intercept + gamma t (second curve)", "pair, m_star")
        L.put(f, "onset_mean_fit", m_onset.reshape(shape), "periods", "onset of the second curve's fit",
              "pair, m_star")
        L.put(f, "u_star", u_star.reshape(shape), "A f", "closed-form U* (Eq. Ueqm)", "pair, m_star")
        L.put(f, "t_save", t_save, "periods", "save times of the instantaneous speeds", "save")
        L.put(f, "u_failing", u_inst.reshape(shape + (-1,)), "A f",
              "instantaneous speed U_N of the failing flyer (NaN after the failure)", "pair, m_star, save")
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


def _summary(m, flaps, re_f, a_star, prefix=""):
    with np.errstate(all="ignore"):
        typical = np.exp(np.nanmean(np.log(flaps), axis=0))    # geometric mean over the pairs
    moderate = (m >= 0.5) & (m <= 2.0)
    out = {f"{prefix}flaps_min": float(np.nanmin(flaps)), f"{prefix}flaps_max": float(np.nanmax(flaps)),
           f"{prefix}M_at_shortest": float(m[np.nanargmin(typical)]),
           f"{prefix}flaps_typical_min": float(np.nanmin(typical)),
           f"{prefix}flaps_typical_small_m": float(typical[0]), f"{prefix}flaps_typical_large_m": float(typical[-1]),
           f"{prefix}flaps_moderate_m_min": float(np.nanmin(flaps[:, moderate])),
           f"{prefix}flaps_moderate_m_max": float(np.nanmax(flaps[:, moderate])),
           f"{prefix}estimated_fraction": float(np.mean(np.isfinite(flaps)))}
    base = np.nonzero((re_f == 1500.0) & (a_star == 0.375))[0]
    if base.size:
        row = flaps[base[0]]
        out[f"{prefix}flaps_baseline_at_m1"] = float(row[np.argmin(np.abs(np.log(m)))])
    return out


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, flaps, flaps_mean = f["m_star"][()], f["flaps"][()], f["flaps_mean_fit"][()]
        re_f, a_star = f["re_f"][()], f["a_star"][()]
        ttf = f["time_to_failure"][()]
    out = _summary(m, flaps, re_f, a_star)                      # the paper's fit
    out.update(_summary(m, flaps_mean, re_f, a_star, "mean_fit_"))
    out.update(time_to_failure_min=float(np.nanmin(ttf)), time_to_failure_max=float(np.nanmax(ttf)),
               m_star_min=float(m.min()), m_star_max=float(m.max()), n_pairs=float(re_f.size),
               re_f_baseline_included=float(np.any(re_f == 1500.0)),
               a_star_baseline_included=float(np.any(a_star == 0.375)))
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, flaps = f["m_star"][()], f["flaps"][()]
        re_f, a_star = f["re_f"][()], f["a_star"][()]
        ttf = f["time_to_failure"][()]
        flaps_mean = f["flaps_mean_fit"][()]
        u_n, t_save, u_star = f["u_failing"][()], f["t_save"][()], f["u_star"][()]
        onset, gamma, c = f["onset"][()], f["growth_rate"][()], f["fit_intercept"][()]
    fig, axes = L.figure(3, 1, width=5.0, height=4.0)
    ax = axes[0, 0]
    markers = "os^"
    for j in range(flaps.shape[0]):
        line, = ax.plot(m, flaps[j], marker=markers[j % 3], ms=4, lw=1,
                        label=f"Re_f = {re_f[j]:g}, A* = {a_star[j]:g}")
        ax.plot(m, flaps_mean[j], ls=":", lw=0.8, color=line.get_color(),
                label="half-period means vs leader (dotted)" if j == 0 else None)
    ax.axhspan(2, 20, color="grey", alpha=0.15, label="paper: 2-20 flaps")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$M^*$")
    ax.set_ylabel("instability time $T_I f$ (flaps)")
    ax.set_title("(a) growth time: paper's fit of ln|U_N - U*|", fontsize=10)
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
    tw = t_save
    for i in np.linspace(0, m.size - 1, min(4, m.size)).astype(int):
        y = np.abs(u_n[j, i] - u_star[j, i])
        line, = ax.semilogy(tw, y, lw=0.5, label=f"M* = {m[i]:.3g}")
        if np.isfinite(gamma[j, i]) and np.isfinite(onset[j, i]):
            good = np.isfinite(y) & (tw >= onset[j, i])
            if good.any():
                t_fit = tw[good]
                ax.semilogy(t_fit, np.exp(c[j, i] + gamma[j, i] * t_fit), "--", color=line.get_color(), lw=1)
    ax.set_xlabel("t (periods)")
    ax.set_ylabel(r"$|U_N - U^*|$ (A f)")
    ax.set_title(f"(c) Re_f = {re_f[j]:g}, A* = {a_star[j]:g}: fits (dashed)", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Instability growth of unperturbed chains (paper Fig. 14a)")


if __name__ == "__main__":
    L.script_main(NAME)
