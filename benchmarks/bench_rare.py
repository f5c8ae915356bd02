"""Resampling and splitting against brute force where brute force still reaches: P(failure) ~ 10^-3.

A pair at the Fig. 15 baseline (M* = 0.16, Re_f = 1500, A* = 0.375) on its
lattice site S* = 7/6, separation at S = 2, no stall, a Gust on both flyers
(``--intensity`` F0, correlation 1 period), ``--t-end`` periods at dt = 0.02.
Brute force: ``--brute`` formations, P with its Wilson interval.  Then ``--repeats``
independent estimates by ``--method``: ``resampling`` (default; ``fl.rare.resampling``,
``--n`` formations a group, ``--groups`` groups, ``--tilt``, resampled ``--every``
periods) or ``splitting`` (``fl.rare.splitting``, ``--n`` trajectories a group, ``--keep``
kept a level).  It prints their mean, their spread, the mean reported standard error,
whether the mean agrees with brute force within 2 combined standard errors, the spread
over the reported error (within 1.5 of 1 passes), and the cost in formation-runs with the
speed-up over brute force at the same relative error.

    python benchmarks/bench_rare.py [--intensity 0.11] [--repeats 20]

Latest figures (2026-12-24, evening, resampling on the device; a fresh-clone test suite
running beside it):

  resampling, defaults, ``python benchmarks/bench_rare.py``: brute force 244 of 10^5
            (P = 2.44e-3, 95 % 2.15e-3 - 2.77e-3, 20.3 s); 20 repeats in 31.3 s: mean
            2.21e-3, spread 0.49e-3, reported SE 0.51e-3 (ratio 0.96); 1.2 combined SE
            low (agrees).  One estimate costs 2,963 formation-runs at relative error
            0.22; brute force at that error 9,190 (3.1x).

Earlier (2026-12-24, 2 busy cores, each interval a ``simulate`` call):

  resampling, defaults (0.11 F0, 20 periods, tilt 9, every 0.3, 20 repeats of n = 300 x
  10 groups; 700 s for the 20), ``python benchmarks/bench_rare.py``:
            brute force 244 of 10^5 (P = 2.44e-3, 95 % 2.15e-3 - 2.77e-3); resampling
            mean 2.29e-3, spread 0.55e-3, reported SE 0.51e-3 (ratio 1.08); 0.74
            combined SE low (agrees).  One estimate costs 2,961 formation-runs at
            relative error 0.24; brute force at that error 7,628 (2.6x).
  splitting (``--method splitting``, keep 0.5, n = 100 x 10 groups):
  --seed 0: brute force as above; splitting mean 1.92e-3, spread 0.86e-3, reported SE
            1.03e-3 (ratio 0.83); 2.09 combined SE low (fails the 2-SE test narrowly).
  --seed 7: brute force 207 of 10^5 (P = 2.07e-3, 1.81e-3 - 2.37e-3); splitting
            mean 2.31e-3, spread 1.06e-3, reported SE 1.17e-3 (ratio 0.91); 1.0
            combined SE high (agrees).
  One splitting estimate costs about 5,000 formation-runs at relative error 0.45,
  0.43-0.49x brute force's cost at that error.  (keep 0.2, --seed 0: mean 1.83e-3,
  ratio 1.14, 2.08 SE low.)
"""

import argparse
import math
import time

import numpy as np

import flonon_ti as fl
from flonon_ti import rare


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--intensity", type=float, default=0.11)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--brute", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--n", type=int, default=None, help="a group's size (default 100 splitting, 300 resampling)")
    ap.add_argument("--groups", type=int, default=10)
    ap.add_argument("--keep", type=float, default=0.5)
    ap.add_argument("--method", choices=("splitting", "resampling"), default="resampling")
    ap.add_argument("--tilt", type=float, default=9.0, help="resampling's tilt")
    ap.add_argument("--every", type=float, default=0.3, help="resampling's interval (periods)")
    ap.add_argument("--seed", type=int, default=0, help="offset of every seed (brute force's and the repeats')")
    args = ap.parse_args()
    if args.n is None:
        args.n = 100 if args.method == "splitting" else 300
    case = dict(n_flyers=2, dt=0.02, spacing=1.0 + 1.0 / 6.0, separation_spacing=2.0, stall_speed=-math.inf,
                m_star=0.16, re_f=1500.0, a_star=0.375, forcing=(fl.Gust("all", args.intensity, 1.0),))
    t0 = time.perf_counter()
    seeds = np.arange(10**7, 10**7 + args.brute) + args.seed * 10**6
    brute = fl.simulate(t_end=args.t_end, seed=seeds, save_every=None, **case)
    k = int(brute.failed.sum())
    p = k / args.brute
    _, low, high = fl.stats.wilson_interval(k, args.brute)
    p_se = math.sqrt(p * (1 - p) / args.brute)
    print(f"brute force: {k} of {args.brute} failed: P = {p:.3e} (95 % {low:.3e} - {high:.3e}), "
          f"SE {p_se:.2e}, {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    if args.method == "splitting":
        runs = [rare.splitting(t_end=args.t_end, n=args.n, groups=args.groups, keep=args.keep,
                               seed=1000 + r + 100 * args.seed, **case) for r in range(args.repeats)]
    else:
        runs = [rare.resampling(t_end=args.t_end, n=args.n, groups=args.groups, tilt=args.tilt, every=args.every,
                                seed=1000 + r + 100 * args.seed, **case) for r in range(args.repeats)]
    est = np.array([r.probability for r in runs])
    se = np.array([r.standard_error for r in runs])
    cost = np.mean([r.cost_formation_runs for r in runs])
    spread = np.std(est, ddof=1)
    combined = math.sqrt(spread**2 / args.repeats + p_se**2)
    rel = spread / est.mean()
    brute_cost = (1 - est.mean()) / (est.mean() * rel**2)     # formation-runs for the same relative error
    print(f"{args.method}: {args.repeats} repeats of n = {args.n} x {args.groups} groups, "
          f"{time.perf_counter() - t0:.1f} s")
    print(f"  mean {est.mean():.3e}, spread {spread:.2e}, mean reported SE {np.sqrt(np.mean(se**2)):.2e}")
    print(f"  |mean - brute| = {abs(est.mean() - p):.2e} vs 2 combined SE {2 * combined:.2e}: "
          f"{'agree' if abs(est.mean() - p) < 2 * combined else 'DISAGREE'}")
    print(f"  spread / reported SE = {spread / np.sqrt(np.mean(se**2)):.2f} (within 1.5 of 1 passes)")
    print(f"  cost {cost:.0f} formation-runs an estimate at relative error {rel:.2f}; brute force at that "
          f"error: {brute_cost:.0f} (speed-up {brute_cost / cost:.2f}x)")
    if args.method == "splitting":
        print(f"  levels of the first group: {np.round(runs[0].levels[0], 3)}")


if __name__ == "__main__":
    main()
