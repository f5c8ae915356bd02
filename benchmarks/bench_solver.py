"""Benchmark: flyer-steps per second, and time per formation against jitcdde.

Problem (issue 2): 1,000 open formations x 5 flyers x 100 periods at
dt = 0.01 period, dimensionless, M* = 0.16, Re_f = 1500, A* = 0.375,
S0 = 7/6 (each formation's S0 jittered by up to 1% so that they differ).

1. Throughput: wall time of one ``simulate`` call (kernel compiled before;
   the fastest of ``REPEATS``), for each scheme and step in ``RUNS``, as
   flyer-steps per second.
2. Accuracy: the relative position error of formation 0 over the 100 periods
   (max |X - X_ref| / max |X_ref| at every period) against jitcdde at
   atol = rtol = 1e-13, itself checked against RK4 at a quarter of the step.
3. jitcdde at a ladder of tolerances (steps of 10^0.1) on the same formation:
   its error and time.  "Equal error" takes the loosest tolerance whose error
   is no larger than ours; its time per formation is measured with two worker
   processes (the machine's two cores) over several formations, as ours uses
   two threads.

All ratios come from one run.  Usage:

    python benchmarks/bench_solver.py [--formations 1000] [--jitcdde-formations 8]

Measured on the 2-core development machine, 2026-12-22, three runs, the machine
busier than on 2026-12-18 (README, Performance; docs/performance_history.md has
earlier ones):
    ab4  dt 0.01:  0.94-1.08 s, 4.62-5.30e7 flyer-steps/s, error 1.05e-7;
                   jitcdde (tol 5e-7, error 9.5e-8) 16.1-19.9 ms per formation: 16.5-18.3x
    abm6 dt 0.01:  1.03-1.25 s, 4.01-4.87e7 flyer-steps/s, error 1.50e-10;
                   jitcdde (tol 7.9e-10, error 1.46e-10) 131.2-146.9 ms: 109.1-143.1x
    abm6 dt 0.025: 0.385-0.405 s, 4.93-5.20e7 flyer-steps/s, error 7.53e-8;
                   jitcdde (tol 3.2e-7, error 6.0e-8) 17.4-23.2 ms: 43.8-57.2x
    rk4  dt 0.01:  4.90-5.83 s, 0.86-1.02e7 flyer-steps/s, error 1.99e-9;
                   jitcdde (tol 1e-8, error 1.85e-9) 53.5-59.5 ms: 9.2-11.8x
The targets (30x at error 1e-7; 4.5e7 flyer-steps/s) are met in every run.
benchmarks/error_budget.py shows where the error at 1e-7 comes from, and
benchmarks/adams_pairs.py why ABM6's step cannot grow there.
For a change to the kernel, compare trees with
benchmarks/bench_ab.py, which alternates them in fresh processes (or in one
process, --one-process N, when the machine is busy), and count
its instructions with benchmarks/profile_kernel.py (exact, unlike timings
on this machine).
"""

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

PERIODS = 100.0
DT = 0.01
N_FLYERS = 5
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
REPEATS = 5   # our time: the fastest of these runs (the machine is shared and noisy)
JITCDDE_REPEATS = 3   # and jitcdde's likewise
# jitcdde's tolerances: 1e-5 .. 1e-10 in steps of 10^0.1, so that the matched
# one is at most 26% tighter than needed (about 8% in its time).
TOLERANCES = tuple(10.0 ** (-k / 10) for k in range(50, 101))
REFERENCE_TOL = 1e-13   # jitcdde's floor on this problem is ~1e-11 (checked against RK4 below)
# Our runs: (scheme, dt).  ABM6 at the dt, and at the step where its
# error is AB4's at dt = 0.01.
RUNS = (("ab4", DT), ("abm6", DT), ("abm6", 0.025), ("rk4", DT))


def spacings(n_formations):
    rng = np.random.default_rng(2024)
    return 7 / 6 * (1 + 0.01 * rng.uniform(-1, 1, n_formations))


def position_error(x, x_ref):
    return float(np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)))


def _jitcdde_one(args):
    spacing, tol = args
    from flonon_ti.crosscheck import jitcdde_solve
    times = np.arange(0.0, PERIODS + 0.5, 1.0)
    started = time.perf_counter()
    out = jitcdde_solve(N_FLYERS, times, spacing=spacing, atol=tol, rtol=tol, **SYSTEM)
    return time.perf_counter() - started, out["X"]


def main():
    parser = argparse.ArgumentParser(description="flonon_ti solver benchmark")
    parser.add_argument("--formations", type=int, default=1000)
    parser.add_argument("--jitcdde-formations", type=int, default=8)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    args = parser.parse_args()

    import flonon_ti as fl
    from flonon_ti.crosscheck import jitcdde_solve
    fl.init("cpu", threads=args.threads)
    s0 = spacings(args.formations)
    kw = dict(n_flyers=N_FLYERS, t_end=PERIODS, dt=DT, save_every=1.0, spacing=s0[:, None], **SYSTEM)
    steps = int(round(PERIODS / DT))
    flyer_steps = args.formations * N_FLYERS * steps
    print(f"problem: {args.formations} formations x {N_FLYERS} flyers x {PERIODS:g} periods, "
          f"dt = {DT} ({steps} steps); {args.threads} threads")

    times = np.arange(0.0, PERIODS + 0.5, 1.0)
    ref = jitcdde_solve(N_FLYERS, times, spacing=s0[0], atol=REFERENCE_TOL, rtol=REFERENCE_TOL, **SYSTEM)["X"]
    # The reference checked by an independent one: RK4 at a quarter of the step.
    fine = fl.simulate(**{**kw, "spacing": s0[:1], "dt": DT / 4}, method="rk4").X[0]
    print(f"reference: jitcdde at tol {REFERENCE_TOL:.0e}; it differs from RK4 at dt = {DT / 4} "
          f"by {position_error(fine, ref):.1e}")

    ours = {}
    for method, dt in RUNS:
        run_kw = {**kw, "dt": dt, "method": method}
        fl.simulate(**{**run_kw, "t_end": 0.2, "save_every": 0.2})   # compile
        best = np.inf
        for _ in range(REPEATS):
            started = time.perf_counter()
            res = fl.simulate(**run_kw)
            best = min(best, time.perf_counter() - started)
        err = position_error(res.X[0], ref)
        ours[method, dt] = (best, err)
        run_steps = flyer_steps * DT / dt
        print(f"{method} dt={dt}: {best:.2f} s, {run_steps / best:.3g} flyer-steps/s, "
              f"{1e3 * best / args.formations:.3f} ms per formation, position error {err:.2e}")

    print("jitcdde on formation 0 (single process):")
    ladder = []
    for tol in TOLERANCES:
        runs = [_jitcdde_one((s0[0], tol)) for _ in range(JITCDDE_REPEATS)]
        wall, x = min(runs, key=lambda r: r[0])
        ladder.append((tol, wall, position_error(x, ref)))
        print(f"  tol {tol:.1e}: {1e3 * wall:8.1f} ms, position error {ladder[-1][2]:.2e}")

    ctx = mp.get_context("spawn")
    for (method, dt), (wall, err) in ours.items():
        fit = [row for row in ladder if row[2] <= err]
        if not fit:
            print(f"{method} dt={dt}: no jitcdde tolerance in the ladder reaches error {err:.2e}")
            continue
        tol = max(row[0] for row in fit)
        m = args.jitcdde_formations
        with ctx.Pool(2) as pool:
            pool.map(_jitcdde_one, [(s0[0], tol)] * 2)      # compile and import in both workers
            per_formation = np.inf
            for _ in range(JITCDDE_REPEATS):
                started = time.perf_counter()
                pool.map(_jitcdde_one, [(s, tol) for s in s0[:m]])
                per_formation = min(per_formation, (time.perf_counter() - started) / m)
        mine = wall / args.formations
        their_err = [row[2] for row in ladder if row[0] == tol][0]
        print(f"{method} dt={dt} (error {err:.2e}) vs jitcdde at tol {tol:.1e} (error {their_err:.2e}), "
              f"2 processes: {1e3 * per_formation:.2f} ms vs {1e3 * mine:.3f} ms per formation -> "
              f"{per_formation / mine:.1f}x less time")


if __name__ == "__main__":
    main()
