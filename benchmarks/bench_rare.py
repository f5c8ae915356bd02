"""Splitting against brute force where brute force still reaches: P(failure) ~ 10^-3.

A pair at the Fig. 15 baseline (M* = 0.16, Re_f = 1500, A* = 0.375) on its
lattice site S* = 7/6, separation at S = 2, no stall, a Gust on both flyers
(``--intensity`` F0, correlation 1 period), ``--t-end`` periods at dt = 0.02.
Brute force: ``--brute`` formations, P with its Wilson interval.  Splitting:
``--repeats`` independent ``fl.rare.splitting`` estimates (``--n`` trajectories
a group, ``--groups`` groups, keep 0.2); it prints their mean, their spread,
the mean reported standard error, whether the mean agrees with brute force
within 2 combined standard errors, the spread over the reported error (within
1.5 of 1 passes), and the cost in formation-runs with the speed-up over brute
force at the same relative error.

    python benchmarks/bench_rare.py [--intensity 0.11] [--repeats 20]

Latest figures (2026-12-24, 2 busy cores, defaults: intensity 0.11 F0, 20 periods):
brute force 244 of 10^5 failed, P = 2.44e-3 (95 % 2.15e-3 - 2.77e-3), 41 s;
20 splitting repeats (n = 100 x 10 groups, 58 s): mean 1.83e-3, spread 1.11e-3,
mean reported SE 0.97e-3 (spread / SE 1.14: passes); the mean is 2.08 combined
standard errors below brute force (6.1e-4 against 5.9e-4: fails the 2-SE test,
narrowly); one estimate costs 3,779 formation-runs at relative error 0.61,
0.39x brute force's cost at that error: at 10^-3 this score buys nothing yet.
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
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--groups", type=int, default=10)
    args = ap.parse_args()
    case = dict(n_flyers=2, dt=0.02, spacing=1.0 + 1.0 / 6.0, separation_spacing=2.0, stall_speed=-math.inf,
                m_star=0.16, re_f=1500.0, a_star=0.375, forcing=(fl.Gust("all", args.intensity, 1.0),))
    t0 = time.perf_counter()
    brute = fl.simulate(t_end=args.t_end, seed=np.arange(10**7, 10**7 + args.brute), save_every=None, **case)
    k = int(brute.failed.sum())
    p = k / args.brute
    _, low, high = fl.stats.wilson_interval(k, args.brute)
    p_se = math.sqrt(p * (1 - p) / args.brute)
    print(f"brute force: {k} of {args.brute} failed: P = {p:.3e} (95 % {low:.3e} - {high:.3e}), "
          f"SE {p_se:.2e}, {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    runs = [rare.splitting(t_end=args.t_end, n=args.n, groups=args.groups, keep=0.2, seed=1000 + r, **case)
            for r in range(args.repeats)]
    est = np.array([r.probability for r in runs])
    se = np.array([r.standard_error for r in runs])
    cost = np.mean([r.cost_formation_runs for r in runs])
    spread = np.std(est, ddof=1)
    combined = math.sqrt(spread**2 / args.repeats + p_se**2)
    rel = spread / est.mean()
    brute_cost = (1 - est.mean()) / (est.mean() * rel**2)     # formation-runs for the same relative error
    print(f"splitting: {args.repeats} repeats of n = {args.n} x {args.groups} groups, "
          f"{time.perf_counter() - t0:.1f} s")
    print(f"  mean {est.mean():.3e}, spread {spread:.2e}, mean reported SE {np.sqrt(np.mean(se**2)):.2e}")
    print(f"  |mean - brute| = {abs(est.mean() - p):.2e} vs 2 combined SE {2 * combined:.2e}: "
          f"{'agree' if abs(est.mean() - p) < 2 * combined else 'DISAGREE'}")
    print(f"  spread / reported SE = {spread / np.sqrt(np.mean(se**2)):.2f} (within 1.5 of 1 passes)")
    print(f"  cost {cost:.0f} formation-runs an estimate at relative error {rel:.2f}; brute force at that "
          f"error: {brute_cost:.0f} (speed-up {brute_cost / cost:.2f}x)")
    print(f"  levels of the first group: {np.round(runs[0].levels[0], 3)}")


if __name__ == "__main__":
    main()
