"""Benchmark: long chains at a fixed number of flyers (issue 33, item 4).

10^4 flyers in all, as E = round(10^4 / N) open formations of N flyers, for
N = 2, 5, 16, 64, 128, over 10 periods at dt 0.01 (1,000 steps; the paper's
baseline M* = 0.16, Re_f = 1500, A* = 0.375 at S0 = 7/6, jittered by 1 % per
formation).  Every chain must still be whole at the end (status "ok", every
flyer alive): the rate of a chain that broke would measure a shorter one, so
a run that is not cohesive is flagged.

For each N it prints the kernel that ``ensemble.lockstep_applies`` chooses,
how the formations fall into groups of eight (``history.LANES``; since
2026-12-24 the ``E % 8`` left over fill a last, partial group, which runs in
lockstep too; before, they ran in the scalar code) and the groups per thread, then flyer-steps per second of the default path and of the
scalar kernel alone (``ensemble.LOCKSTEP = False``), the default path's
flyer-steps per CPU second (the process's CPU time, summed over its threads:
it hides a thread left idle by too few groups, and most of what other work on
a shared machine takes from the wall-clock rate), and the ratio
rate(N = 128) / rate(N = 5) of the same run (the issue's target: at least
0.8).  One more row runs N = 128 on 80 formations (10,240 flyers, ten whole
groups, nothing left over), to tell what a partial group costs from what the
length of the chain costs.  The runs rotate and each keeps its
fastest of ``--repeats``, since the machine is shared.  Usage:

    python benchmarks/bench_chains.py [--flyers 10000] [--periods 10] [--repeats 5] [--method ab4]

Measured on the 2-core development machine, 2026-12-24, default settings, the
machine busy (load average 7-8.8 from other work; 105 s):
    N    formations  groups  left over  flyer-steps/s  per CPU s  scalar alone
    2    5000        625     0          1.49e7         2.25e7     8.87e6
    5    2000        250     0          1.37e7         2.13e7     8.72e6
    16   625         78      1          1.31e7         1.97e7     9.03e6
    64   156         19      4          1.17e7         1.79e7     8.85e6
    128  78          9       6          9.70e6         1.51e7     8.57e6
    128  80          10      0          1.12e7         1.68e7     8.95e6
    N=128 / N=5: 0.706 (per CPU second 0.708; whole groups 0.812); all cohesive.
Three earlier runs (the first without the CPU column) gave 1.100 (load
1.9-4.3), 0.568 and 0.777 (load 5-8): on a machine this busy the wall-clock
ratio moves by more than the target's margin.  The scalar kernel's rate is flat
in N where the lockstep kernel's falls (per CPU second too), so the fall is in
the lockstep step, beside the 6 of 78 formations left to the scalar code.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

SIZES = (2, 5, 16, 64, 128)
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)


def main():
    p = argparse.ArgumentParser(description="rate against chain length at a fixed number of flyers")
    p.add_argument("--flyers", type=int, default=10_000)
    p.add_argument("--periods", type=float, default=10.0)
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--method", default="ab4", choices=("ab4", "abm6", "rk4"))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--no-scalar", action="store_true", help="skip the scalar kernel's column")
    args = p.parse_args()

    import flonon_ti as fl
    from flonon_ti import ensemble
    from flonon_ti.history import LANES
    from flonon_ti.params import build_problem

    fl.init("cpu", threads=args.threads)
    cases = [(n, max(1, round(args.flyers / n))) for n in SIZES] + [(128, 80)]
    kernels = ("default",) if args.no_scalar else ("default", "scalar")
    steps = int(round(args.periods / args.dt))

    def kw(n, e):
        s0 = 7 / 6 * (1 + 0.01 * np.random.default_rng(n).uniform(-1, 1, e))
        return dict(n_flyers=n, t_end=args.periods, dt=args.dt, save_every=args.periods, method=args.method,
                    spacing=s0[:, None], **SYSTEM)

    print(f"{args.method} dt {args.dt}, {args.periods:g} periods ({steps} steps), about {args.flyers} flyers, "
          f"{args.threads} threads, groups of {LANES}; fastest of {args.repeats}; "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    for kernel in kernels:                                # compile each kernel first
        ensemble.LOCKSTEP = kernel == "default"
        fl.simulate(**{**kw(5, 2 * LANES), "t_end": 0.05, "save_every": 0.05})

    best = {(case, k): math.inf for case in cases for k in kernels}
    best_cpu = dict(best)
    cohesive = {}
    runs = [(case, k) for case in cases for k in kernels]
    for r in range(args.repeats):
        for case, kernel in runs[r % len(runs):] + runs[:r % len(runs)]:
            ensemble.LOCKSTEP = kernel == "default"
            started, cpu = time.perf_counter(), time.process_time()
            res = fl.simulate(**kw(*case))
            best[case, kernel] = min(best[case, kernel], time.perf_counter() - started)
            best_cpu[case, kernel] = min(best_cpu[case, kernel], time.process_time() - cpu)
            cohesive[case, kernel] = bool(np.all(res.status == "ok") and np.all(res.n_alive == case[0]))
    ensemble.LOCKSTEP = True
    load = os.getloadavg()[0]

    head = (f"{'N':>4} {'formations':>10} {'flyers':>7} {'kernel':>9} {'groups':>6} {'in partial':>10} "
            f"{'groups/thread':>13} {'cohesive':>8} {'flyer-steps/s':>14} {'per CPU s':>10}")
    if not args.no_scalar:
        head += f" {'scalar alone':>13} {'default/scalar':>14}"
    print(head)
    rate = {}
    for case in cases:
        n, e = case
        lockstep = ensemble.lockstep_applies(build_problem(kw(n, e)), ensemble.DEFAULT_PHYSICS)
        groups, left = (-(-e // LANES), e % LANES) if lockstep else (0, e)   # (left: lanes of the partial group)
        for k in kernels:
            rate[case, k] = n * e * steps / best[case, k]
        line = (f"{n:>4} {e:>10} {n * e:>7} {'lockstep' if lockstep else 'scalar':>9} {groups:>6} {left:>10} "
                f"{groups / args.threads:>13.1f} {'yes' if all(cohesive[case, k] for k in kernels) else 'NO':>8} "
                f"{rate[case, 'default']:>14.3g} {n * e * steps / best_cpu[case, 'default']:>10.3g}")
        if not args.no_scalar:
            line += f" {rate[case, 'scalar']:>13.3g} {rate[case, 'default'] / rate[case, 'scalar']:>14.2f}"
        print(line)
    ratio = rate[(128, round(args.flyers / 128)), "default"] / rate[(5, round(args.flyers / 5)), "default"]
    per_cpu = (best_cpu[(5, round(args.flyers / 5)), "default"] / best_cpu[(128, round(args.flyers / 128)), "default"]
               * round(args.flyers / 128) * 128 / (round(args.flyers / 5) * 5))
    whole = rate[(128, 80), "default"] / rate[(5, round(args.flyers / 5)), "default"]
    print(f"rate N=128 / N=5: {ratio:.3f} ({'meets' if ratio >= 0.8 else 'MISSES'} the 0.8 target); "
          f"with 80 formations of 128 (whole groups): {whole:.3f}; per CPU second: {per_cpu:.3f}; "
          f"load average at the end {load:.2f}")
    if not all(cohesive.values()):
        print("NOT every chain stayed whole: those rates measure shorter chains")


if __name__ == "__main__":
    main()
