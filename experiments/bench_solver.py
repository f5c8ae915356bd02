"""Benchmark: flyer-steps per second, and time per formation against jitcdde.

Problem (issue 2): 1,000 open formations x 5 flyers x 100 periods at
dt = 0.01 period, dimensionless, M* = 0.16, Re_f = 1500, A* = 0.375,
S0 = 7/6 (each formation's S0 jittered by up to 1% so that they differ).

1. Throughput: wall time of one ``simulate`` call (kernel compiled before;
   the fastest of ``REPEATS``), for each scheme, as flyer-steps per second.
2. Accuracy: the relative position error of formation 0 over the 100 periods
   (max |X - X_ref| / max |X_ref| at every period) against jitcdde at
   atol = rtol = 1e-11.
3. jitcdde at a ladder of tolerances on the same formation: its error and
   time.  "Matched accuracy" takes the loosest tolerance whose error is no
   larger than ours; its time per formation is measured with two worker
   processes (the machine's two cores) over several formations, as ours uses
   two threads.

All ratios come from one run.  Usage:

    python experiments/bench_solver.py [--formations 1000] [--jitcdde-formations 8]

Measured on the 2-core development machine (quiet, load ~1), 2026-12-13, two runs:
    ab4: 1.62 / 1.64 s, 3.08e7 / 3.04e7 flyer-steps/s, 1.62 / 1.64 ms per formation,
         position error 1.05e-07
    rk4: 4.26 / 4.51 s, 1.17e7 / 1.11e7 flyer-steps/s, 4.26 / 4.51 ms per formation,
         position error 2.00e-09
    jitcdde (2 processes) at matched accuracy: 12.3 / 12.7 ms (tol 3e-7, error 5.8e-8) and
    36.1 / 36.7 ms (tol 1e-8, error 1.9e-9) per formation: 7.6-7.7x and 8.1-8.5x more than ours.
    One thread: 1.61e7 flyer-steps/s (two threads scale by 1.9).
Targets were 3e7 flyer-steps/s and 30x; the first is met, the second missed (see the README).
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
TOLERANCES = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9)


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
    kw = dict(n_flyers=N_FLYERS, t_end=PERIODS, dt=DT, save_every=1.0, spacing=s0, **SYSTEM)
    steps = int(round(PERIODS / DT))
    flyer_steps = args.formations * N_FLYERS * steps
    print(f"problem: {args.formations} formations x {N_FLYERS} flyers x {PERIODS:g} periods, "
          f"dt = {DT} ({steps} steps); {args.threads} threads")

    times = np.arange(0.0, PERIODS + 0.5, 1.0)
    ref = jitcdde_solve(N_FLYERS, times, spacing=s0[0], atol=1e-11, rtol=1e-11, **SYSTEM)["X"]

    ours = {}
    for method in ("ab4", "rk4"):
        fl.simulate(**{**kw, "t_end": 0.05, "save_every": 0.05}, method=method)   # compile
        best = np.inf
        for _ in range(REPEATS):
            started = time.perf_counter()
            res = fl.simulate(**kw, method=method)
            best = min(best, time.perf_counter() - started)
        err = position_error(res.X[0], ref)
        ours[method] = (best, err)
        print(f"{method}: {best:.2f} s, {flyer_steps / best:.3g} flyer-steps/s, "
              f"{1e3 * best / args.formations:.3f} ms per formation, position error {err:.2e}")

    print("jitcdde on formation 0 (single process):")
    ladder = []
    for tol in TOLERANCES:
        wall, x = _jitcdde_one((s0[0], tol))
        ladder.append((tol, wall, position_error(x, ref)))
        print(f"  tol {tol:.0e}: {1e3 * wall:8.1f} ms, position error {ladder[-1][2]:.2e}")

    ctx = mp.get_context("spawn")
    for method, (wall, err) in ours.items():
        fit = [row for row in ladder if row[2] <= err]
        if not fit:
            print(f"{method}: no jitcdde tolerance in the ladder reaches error {err:.2e}")
            continue
        tol = max(row[0] for row in fit)
        m = args.jitcdde_formations
        with ctx.Pool(2) as pool:
            pool.map(_jitcdde_one, [(s0[0], tol)] * 2)      # compile and import in both workers
            started = time.perf_counter()
            pool.map(_jitcdde_one, [(s, tol) for s in s0[:m]])
            per_formation = (time.perf_counter() - started) / m
        mine = wall / args.formations
        print(f"{method} vs jitcdde at matched accuracy (tol {tol:.0e}, 2 processes): "
              f"{1e3 * per_formation:.2f} ms vs {1e3 * mine:.3f} ms per formation -> "
              f"{per_formation / mine:.1f}x less time")


if __name__ == "__main__":
    main()
