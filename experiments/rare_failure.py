"""Beyond brute force: the probability that an open group fails within a fixed time under gusts (issue 29).

Setup
    The Fig. 15 baseline (M* = 0.16, Re_f = 1500, A* = 0.375; flyers on the
    lattice S0 = 1 + 1/6 at U*; a failure is a collision, S < 0.01, or a
    separation, S > 2, in stop mode; no stall: see :mod:`experiments._large_common`).
    Every flyer feels its own gust, ``fl.Gust("all", intensity, CORRELATION)``.
    For each group size N and intensity, ``REPEATS`` independent estimates of
    P(failure within 20 periods), each from its own seed, by the size's METHOD:
    a pair by importance sampling of its gusts (``fl.rare.gust_importance``:
    every formation once, pushed towards failure by PUSH x PUSH_SCALE at a
    random time, each failure weighed by its gust innovations' exact likelihood
    ratio); N = 4 and 6 by ``fl.rare.resampling`` (groups of formations resampled
    every ``every`` periods in proportion to exp(tilt x the growth of their
    largest bond amplitude), the failures banked as they happen).

Reported
    P (the mean of the repeats), its relative error (the repeats' spread over
    their mean: the error of one estimate), the cost of one estimate in
    formation-runs of the whole horizon, and the speed-up over brute force at
    the same relative error, (1 - P) / (P rel^2) formation-runs over the cost.

Why not ``fl.rare.splitting``, and why the pair left ``fl.rare.resampling``
    Adaptive multilevel splitting on the score (the spacing's running maximum)
    did not reach below about 1e-5: measured on a pair at 0.09 F0 (n = 100), a
    group's 100 trajectories descended from 2 ancestors by level 13 and from one
    by level 15; copies of one branch point then all reached the same maximum
    (the spacing near its turning point, the gust force continuous: the next
    steps are nearly deterministic), the levels crept up by 1e-4 and the group
    went extinct with all 50 survivors tied at 0.73246.  The resampling, weighed
    by the pair's committor direction (:func:`compression`), agreed with brute
    force at 0.10 and 0.08 F0 but was heavy-tailed at 0.075 F0 at every setting
    tried: one estimate of 10^5 formation-runs had a relative error of 0.4 to
    1.0 (fifty pooled to 6.45e-7 +- 0.68e-7, median 4.9e-7;
    experiments/GALLERY_LARGE.md keeps that table and what was tried).

Where the paper is silent
    The horizon, the intensities, the push, the tilts and the importance are
    ours.  Brute force for a pair (benchmarks/bench_brute_force.py): 7.57e-3 +-
    0.19e-3 at 0.12 F0 (2 x 10^5 formations), 5.08e-4 +- 0.07e-4 at 0.10 F0 (1.1 x
    10^7), 3.30e-6 +- 0.57e-6 at 0.08 F0 (10^7, 33 failures); N = 4: 2e-3 at 0.05 F0
    (16 of 8,000, all collisions of the last flyer); earlier probes of 4,000: N = 4
    7.5e-4 at 0.045, N = 6 0.23 at 0.02.

What was run (2026-12-25, the 2-core development machine, code 0d7a153)
    The full size, ``flonon reproduce rare_failure``: 3 sizes x 3 intensities x 10
    repeats at dt 0.02, and the pair at 0.075 F0 again at dt 0.01 (10 repeats).  A pair's estimate is 30,000 formations (about 28,000
    formation-runs: the failures stop early), the push 0.9 of the linear response at
    0.065 F0 and 0.75 at 0.075 and 0.10 F0; N = 4 and 6 take 10 groups of 2,000
    resampled every 0.1 period (about 19,900 formation-runs).  "One" is the relative
    error of one estimate (the spread over the mean; the mean of 10 has one over
    sqrt(10)); the speed-up is brute force's cost at one estimate's error,
    (1 - P) / (P one^2), over one estimate's:

      N  intensity  P (+- SE of the mean)  one    spread/SE  cost     speed-up
      2  0.065      2.23e-9 +- 0.10e-9     0.14   0.97       27,340   8.4e5
      2  0.075      4.63e-7 +- 0.06e-7     0.044  0.48       29,090   3.8e4
      2  0.10       4.91e-4 +- 0.16e-4     0.105  1.58       28,170   6.5
      4  0.045      4.10e-4 +- 0.27e-4     0.21   0.51       19,890   2.9
      4  0.05       1.91e-3 +- 0.14e-3     0.22   0.92       19,840   0.52
      4  0.055      6.93e-3 +- 0.29e-3     0.13   0.98       19,850   0.41
      6  0.008      7.64e-3 +- 0.34e-3     0.14   0.93       19,920   0.34
      6  0.010      2.57e-2 +- 0.05e-2     0.06   0.76       19,910   0.54
      6  0.012      5.45e-2 +- 0.09e-2     0.05   0.87       19,900   0.34

    It took 1,622 s (the estimates' own times; beside other runs for part of it).  The N = 4
    and 6 rows equal the earlier tables' (same seeds and settings).
    The pair against brute force: at 0.10 F0 4.91e-4 +- 0.16e-4 against 5.08e-4 +-
    0.07e-4 (1.0 combined SE); twenty more estimates (benchmarks/bench_gust_importance.py
    --intensity 0.10 --repeats 20 --seed 61000) read 5.07e-4 +- 0.10e-4, the thirty 5.02e-4 +-
    0.08e-4 (0.6 combined SE).  At 0.08 F0, ten (--intensity 0.08 --seed 64000) read 3.14e-6 +-
    0.10e-6, one 0.10, against 3.30e-6 +- 0.57e-6 (10^7; 0.3 combined SE).  At 0.075 F0
    ln P linear in 1/I^2 through the brute-force points extrapolates to 4.7-4.8e-7 (this
    table: 4.63e-7), and at 0.065 F0 to 2.3-2.5e-9 (2.23e-9); the resampling's fifty pooled to 6.45e-7 +- 0.68e-7, heavy-tailed (median
    4.9e-7).  Before the push times reached back to the start-up (a bump that would reach into
    it is now cut nearer its peak), they began at 3.5 periods, and the estimates read low in
    their typical value (4.32e-7 at 0.075 F0, 4.85e-4 at 0.10 F0): a failure that starts early
    is then rare under the push and weighs heavily (one, at dt 0.01, carried 72 % of an
    estimate, 2.8 times the mean of ten).
    Refined: at dt 0.01 the pair at 0.075 F0 reads 4.40e-7 +- 0.15e-7 (10 estimates, one
    0.11), against dt 0.02's 4.63e-7 +- 0.06e-7: 5 % apart (1.4 combined SE); the gust's own
    response converges at first order in dt / correlation (fl.Gust).
    The issue's target (a value at or below 1e-6, relative error at most 0.3 from 10
    repeats, at most 10^5 formation-runs) is met by the pair at 0.075 F0 (4.6e-7, one
    0.044 at 29,090 formation-runs) and at 0.065 F0 (2.2e-9, one 0.14 at 27,340).  N = 4 and 6 are
    shown where the resampling finds failures: below about 1e-4 it finds none (N = 4 at
    0.04 F0, P about 2.5e-5, gave no failure in 4 groups of 500 with tilts 10 to 40; N = 6
    at 0.003 and 0.005 F0 likewise), and a pair's push on a chain's last bond did not
    serve either (N = 4 at 0.045 F0, 3 estimates of 5,000 at 0.5 and 0.75 of it: 3 to 14
    failures, one carrying each estimate), nor did one fl.rare.learn_push fitted to 293
    brute-force failures at 0.055 F0 (at 0.045 F0: 5.4e-5 to 5.7e-4, one estimate's error 0.4 to 0.9).  A chain's failure starts as a wave running
    down it; its push is the next step.
    Quick size (a pair at 0.10 F0, 3 repeats of 5,000, and 2 at dt 0.01): a smoke run.
"""

from __future__ import annotations

import math
import time

import numpy as np

from flonon_ti import rare

from . import _common
from . import _large_common as L

NAME = "rare_failure"
FIGURE = "beyond the paper (rare failures under gusts, by resampling)"

# Parameter block.  The intensities (F0) of each size: longer groups break at much weaker gusts
# (N = 6 fails in a fifth of 20-period runs at 0.02 F0, a pair in one of 2,000 at 0.1 F0).  For N = 4
# and 6, where the resampling still finds failures (see "What was run").
INTENSITIES = {2: (0.065, 0.075, 0.10), 4: (0.045, 0.05, 0.055), 6: (0.008, 0.010, 0.012)}
# How each size is estimated.  A pair: importance sampling of its gusts (fl.rare.gust_importance) under
# PUSH; the longer groups: resampling (fl.rare.resampling), at TILTS, by the bond amplitude.
METHOD = {2: "gust_importance", 4: "resampling", 6: "resampling"}
# The pair's push: the gusts' mean path to its committor's q = 1/2 surface at 0.075 F0 (linear
# response, benchmarks/bench_push.py: leader -0.275 F0 peaking 0.67 period before, width 0.92;
# follower +0.277 F0 at the push time, width 0.67), times PUSH_SCALE at each intensity.  The scale
# sets only the variance.  At 0.075 F0 (three estimates of 10,000 each, one estimate's relative
# error; push times then from 3.5 periods): 0.6 0.15-0.21 (3.3e-7: too weak a push misses
# failures), 0.7 0.12-0.16, 0.8 0.11-0.17; a hand fit of the path x 1 and x 1.3 0.25 to 0.46
# (failures that happen against a push too strong weigh heavily).  At 0.065 F0, five of 30,000
# (benchmarks/bench_gust_importance.py --intensity 0.065 --repeats 5 --seed 66000): 0.75 0.40, 0.9
# 0.10; weaker gusts want the fuller path, the most likely one in the limit.
PUSH = rare.Push((1, 2), peak=(-0.275, 0.277), lead=(0.67, -0.02), sigma=(0.92, 0.67))
PUSH_SCALE = {2: (0.9, 0.75, 0.75)}
# The points the resampling was tuned at (TILTS): the pair's before its rows went to gust importance
# sampling (benchmarks/bench_rare_settings.py and bench_brute_force.py index these).
RESAMPLING_INTENSITIES = {2: (0.075, 0.08, 0.10), 4: INTENSITIES[4], 6: INTENSITIES[6]}
# The tilt of each (size, intensity); it sets only the variance, never the mean.  A pair's, on its
# committor's direction (1 where q = 1/2, 0 at the start): ln(1 / (2 P)), so that exp(tilt A) grows
# as 1 / q would, with P from brute force or its extrapolation (5e-7, 3e-6, 5e-4: 14, 12, 7).  At
# 0.075 F0 (10 estimates of 10 groups of 10,000 each, benchmarks/bench_rare_settings.py): tilt 14
# read 4.74e-7 +- 0.65e-7, one estimate's error 0.43 (--seed 32000), tilt 20 5.3e-7 +- 1.7e-7, 1.02
# (the table of 2026-12-25), and 20 with 2 groups of 50,000 6.9e-7 +- 1.9e-7, 0.90 (--seed 31000):
# too strong a tilt fills the groups with copies of one near-failure ancestor.  With the amplitude
# (1 at failure) the rule was about 1.5 ln(1 / P) (a pair: 11 at 5e-4, 23 at 1.6e-6).  The N = 4 and
# N = 6 tilts follow that rule
# from probes (N = 4: 2e-3 at 0.05 F0, 16 of 8,000 brute-force formations, all collisions of the last
# flyer; resampling 4 groups of 500: 4.2e-4 at 0.045 with 14, 5.4e-3 for N = 6 at 0.008 with 9); one
# N = 4 probe at 0.045 with tilt 18 read 1.1e-3 +- 0.9e-3, its groups filled with failures early.
TILTS = {2: (14.0, 12.0, 7.0), 4: (12.0, 10.0, 8.0), 6: (8.0, 7.0, 6.0)}
# A pair's importance: its committor's direction, fitted as benchmarks/bench_committor.py does (logit
# q = c0 + c_d d + c_v v + c_up F_up + c_down F_down over 800 states at 0.14 F0, 100 copies each, 3
# periods; a draw on other seeds than the script's, whose own fit differs by at most 0.16).  The bond
# amplitude, fl.rare.resampling's default, does not tell a state about to collide from one as far
# stretched; the longer groups keep it (no committor fit along a chain yet).
COMMITTOR = dict(c0=-6.74, d=-6.89, v=-5.32, up=0.37, down=8.50)
# every: periods between resamplings (at 0.075 F0, 0.1 left 7 of 100 groups without a failure and
# 0.3 left 20; at 0.10 F0, 0.3 halved the groups' spread of 1.0); 0.1 costs three times the launches.
# n: formations a group, by size and intensity.  The pair's two rarest points take groups of 10,000
# (10^5 formation-runs an estimate, the budget): with the amplitude, one estimate's spread at
# 0.075 F0 fell from 1.07 of the mean with groups of 2,000 to 0.46 (10 estimates each).
# refine: one point repeated at dt / 2 (its size, its intensity, and how many repeats).
FULL = dict(sizes=(2, 4, 6), levels=(0, 1, 2), repeats=10, groups=10, t_end=20.0, dt=0.02, every=0.1,
            n={2: (30_000,) * 3, 4: (2_000,) * 3, 6: (2_000,) * 3},
            refine=dict(size=2, level=1, repeats=10))
QUICK = dict(sizes=(2,), levels=(2,), repeats=3, n=5000, groups=4, t_end=20.0, dt=0.02, every=0.3,
             refine=dict(size=2, level=2, repeats=2))
SMOKE = dict(sizes=(2,), levels=(2,), repeats=2, n=200, groups=2, t_end=10.0, dt=0.02, every=0.3,
             refine=dict(size=2, level=2, repeats=2))
CORRELATION = 1.0      # periods


def compression(departure, rate, force_up, force_down):
    """A pair's importance (fl.rare.resampling): the committor's log-odds over its value at q = 1/2."""
    c = COMMITTOR
    return (c["d"] * departure + c["v"] * rate + c["up"] * force_up + c["down"] * force_down) / -c["c0"]


IMPORTANCE = {2: compression, 4: None, 6: None}


def formations_per_group(p, n_flyers, level):
    """The size's and intensity's group size under the parameter block ``p``."""
    return p["n"] if np.isscalar(p["n"]) else p["n"][n_flyers][level]


def physical(n_flyers, intensity, dt):
    """simulate's physical arguments of the table's runs (and of the benchmarks that check it)."""
    import flonon_ti as fl
    return dict(n_flyers=n_flyers, dt=dt, spacing=L.LATTICE, forcing=(fl.Gust("all", intensity, CORRELATION),),
                **L.FAILURE_BASE, **L.EVENTS)


def estimate(n_flyers, level, p, seed, dt=None):
    """One estimate at INTENSITIES[n_flyers][level] by the size's METHOD (its probability, standard_error and
    cost_formation_runs)."""
    physics = physical(n_flyers, INTENSITIES[n_flyers][level], p["dt"] if dt is None else dt)
    if METHOD[n_flyers] == "gust_importance":
        return rare.gust_importance(t_end=p["t_end"], push=PUSH.scaled(PUSH_SCALE[n_flyers][level]),
                                    n=formations_per_group(p, n_flyers, level),
                                    seed=seed, **physics)
    return rare.resampling(t_end=p["t_end"], n=formations_per_group(p, n_flyers, level), groups=p["groups"],
                           tilt=TILTS[n_flyers][level], every=p["every"], importance=IMPORTANCE[n_flyers],
                           seed=seed, **physics)


def _estimates(checkpoints, name, n_flyers, level, p, seeds, dt=None):
    """(estimate, standard error, cost, seconds) of each seed, from the checkpoints where done."""
    rows = []
    for seed in seeds:
        piece = f"{name}-seed{seed}"
        done = checkpoints.get(piece)
        if done is None:
            started = time.perf_counter()
            out = estimate(n_flyers, level, p, seed, dt)
            done = dict(estimate=out.probability, standard_error=out.standard_error,
                        cost=out.cost_formation_runs, seconds=time.perf_counter() - started)
            checkpoints.put(piece, done)
        rows.append([done["estimate"], done["standard_error"], done["cost"], done["seconds"]])
    return np.array(rows, float).reshape(len(seeds), 4)


def run(path, quick=False, smoke=False):
    p = SMOKE if smoke else QUICK if quick else FULL
    sizes = np.array(p["sizes"])
    intensities = np.array([[INTENSITIES[int(n)][k] for k in p["levels"]] for n in sizes], float)
    params = dict(p, intensities={str(k): v for k, v in INTENSITIES.items()},
                  tilts={str(k): v for k, v in TILTS.items()}, method={str(k): v for k, v in METHOD.items()},
                  committor=COMMITTOR, push=dict(flyers=PUSH.flyers, peak=PUSH.peak, lead=PUSH.lead,
                                                 sigma=PUSH.sigma, reach=PUSH.reach),
                  push_scale={str(k): v for k, v in PUSH_SCALE.items()},
                  importance={str(k): "amplitude" if f is None else f.__name__ for k, f in IMPORTANCE.items()},
                  base=L.FAILURE_BASE, correlation=CORRELATION, flyers="all", spacing=L.LATTICE,
                  c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open", on_collision="stop", **L.EVENTS)
    # Each estimate is kept as it finishes (PATH.parts/): a killed run resumes where it stopped.
    checkpoints = L.Checkpoints(path, params)
    shape = (sizes.size, intensities.shape[1], p["repeats"])
    table, n_group = np.zeros(shape + (4,)), np.zeros(shape[:2], np.int64)
    for i, n_flyers in enumerate(sizes):
        for k, level in enumerate(p["levels"]):
            n_group[i, k] = formations_per_group(p, int(n_flyers), level)
            seeds = [10_000 * int(n_flyers) + 100 * level + r for r in range(p["repeats"])]
            table[i, k] = _estimates(checkpoints, f"N{n_flyers}-I{level}", int(n_flyers), level, p, seeds)
    ref = p["refine"]
    ref_seeds = [50_000 + 10_000 * ref["size"] + 100 * ref["level"] + r for r in range(ref["repeats"])]
    refined = _estimates(checkpoints, f"N{ref['size']}-I{ref['level']}-half-dt", ref["size"], ref["level"], p,
                         ref_seeds, dt=p["dt"] / 2)
    dims = "size, intensity, repeat"
    runtime = table[..., 3].sum() + refined[:, 3].sum()
    with _common.output_file(path, experiment=NAME, figure=FIGURE, quick=quick or smoke, smoke=smoke,
                             parameters=params, runtime_s=runtime, units=L.DIMENSIONLESS_UNITS,
                             description="Estimates of the probability that an open group fails within t_end "
                                         "under Ornstein-Uhlenbeck gusts on every flyer (a pair by "
                                         "fl.rare.gust_importance, longer groups by fl.rare.resampling).") as f:
        L.put(f, "sizes", sizes, "flyers", "group size N", "size")
        L.put(f, "intensities", intensities, "F0", "gust intensity (stationary standard deviation) of each size",
              "size, intensity")
        L.put(f, "formations_per_group", n_group, "formations",
              "formations in each of the estimate's groups (gust importance sampling: in the estimate)",
              "size, intensity")
        L.put(f, "estimate", table[..., 0], "", "P(failure before t_end), one estimate (the size's method)", dims)
        L.put(f, "standard_error", table[..., 1], "", "the estimate's own standard error",
              dims)
        L.put(f, "cost", table[..., 2], "formation-runs", "cost of the estimate in runs of one formation to t_end",
              dims)
        g = f.create_group("refined")
        g.attrs.update(size=ref["size"], intensity=INTENSITIES[ref["size"]][ref["level"]], dt=p["dt"] / 2)
        L.put(g, "estimate", refined[:, 0], "", "P(failure before t_end) at dt / 2, one estimate",
              "repeat")
        L.put(g, "standard_error", refined[:, 1], "", "the estimate's own standard error", "repeat")
        L.put(g, "cost", refined[:, 2], "formation-runs", "cost of the estimate", "repeat")
    checkpoints.remove()


def _table(f):
    est, cost = f["estimate"][()], f["cost"][()]
    p = est.mean(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.std(est, axis=-1, ddof=1) / p
        brute = (1 - p) / (p * rel**2)
    return p, rel, cost.mean(axis=-1), brute


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes, intensities = f["sizes"][()], f["intensities"][()]
        p, rel, cost, brute = _table(f)
        refined, ref_attrs = f["refined/estimate"][()], dict(f["refined"].attrs)
    # Every (size, intensity) of the table, size by size, in F0.
    out = {"intensities": [float(v) for v in intensities.ravel()]}
    for i, n in enumerate(sizes):
        for k in range(intensities.shape[1]):
            out[f"intensity_N{n}_I{k}"] = float(intensities[i, k])
            out[f"p_N{n}_I{k}"] = float(p[i, k])
            out[f"rel_err_N{n}_I{k}"] = float(rel[i, k])
            out[f"cost_N{n}_I{k}"] = float(cost[i, k])
            out[f"speedup_N{n}_I{k}"] = float(brute[i, k] / cost[i, k]) if cost[i, k] > 0 else math.nan
    # The refined point: one size and intensity again at dt / 2.
    for key in ("size", "intensity", "dt"):
        out[f"refined_{key}"] = float(ref_attrs[key])
    out["p_refined"] = float(refined.mean())
    out["rel_err_refined"] = float(refined.std(ddof=1) / refined.mean()) if refined.mean() > 0 else math.nan
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes, intensities = f["sizes"][()], f["intensities"][()]
        est = f["estimate"][()]
        p, rel, cost, _ = _table(f)
    fig, axes = L.figure(1, 1, width=5.0, height=4.0)
    ax = axes[0, 0]
    for i, n in enumerate(sizes):
        ok = p[i] > 0
        ax.errorbar(intensities[i][ok], p[i][ok], yerr=(p[i] * np.nan_to_num(rel[i]))[ok] / math.sqrt(est.shape[-1]),
                    marker="o", capsize=3, label=f"N = {n}")
    ax.set_yscale("log")
    ax.set_xlabel("gust intensity [F0]")
    ax.set_ylabel("P(failure before t_end)")
    ax.legend(fontsize=8)
    L.save_figure(fig, png_path, title="Rare failures by resampling (error bars: the mean's)")


if __name__ == "__main__":
    L.script_main(NAME)
