"""Where the benchmark's position error comes from: by flyer and by time.

The benchmark (``bench_solver.py``) reports one number per scheme, the largest
relative position error of formation 0 over 100 periods.  This script splits it:
the error of each flyer against RK4 at dt = 0.0025 (whose own error is about
10^-11), at the times given, and the time and flyer where the largest is reached.
It shows whether a scheme's error is made all along or in the start-up
transient, and how much the chain amplifies the leader's.  As in the benchmark,
errors are relative to the largest |X| of the run, so they scale with
1 / ``--periods``.

    python benchmarks/error_budget.py [--method abm6] [--dt 0.025] [--periods 100]

Measured on 2026-12-18 (docs/performance_history.md): ABM6 at dt = 0.025 reaches its
largest error, 7.53e-8, at t = 10 on the last flyer, a start-up transient that
the chain amplifies (the leader's stays below 1e-8 until then, and is 5.4e-9
already at t = 0.6, where RK4 at the same step has 1.5e-10); after it every
flyer's error follows the leader's, which grows to 5.0e-8 at t = 100.
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_solver import N_FLYERS, SYSTEM, spacings  # noqa: E402  (the benchmark's problem)

REFERENCE_DT = 0.0025
TIMES = (0.1, 0.3, 0.6, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0, 100.0)


def main():
    parser = argparse.ArgumentParser(description="position error by flyer and time")
    parser.add_argument("--method", default="abm6")
    parser.add_argument("--dt", type=float, default=0.025)
    parser.add_argument("--periods", type=float, default=100.0)
    args = parser.parse_args()

    import flonon_ti as fl
    fl.init("cpu")
    s0 = spacings(1)   # formation 0 of the benchmark
    save = 0.05   # a whole number of both steps
    kw = dict(n_flyers=N_FLYERS, t_end=args.periods, save_every=save, spacing=s0[:, None], **SYSTEM)
    ref = fl.simulate(**kw, dt=REFERENCE_DT, method="rk4")
    run = fl.simulate(**kw, dt=args.dt, method=args.method)
    scale = np.max(np.abs(ref.X[0]))
    error = np.abs(run.X[0] - ref.X[0]) / scale          # (saves, flyers)
    print(f"{args.method} dt = {args.dt}: relative position error of each flyer against rk4 at dt = {REFERENCE_DT}")
    print("      t  " + "  ".join(f"flyer {n + 1}" for n in range(error.shape[1])))
    for t in TIMES:
        if t <= args.periods:
            row = error[int(round(t / save))]
            print(f"{t:7.1f}  " + "  ".join(f"{v:.2e}" for v in row))
    # The benchmark samples once a period; the finer saves here show the peak.
    whole = error[::int(round(1.0 / save))]
    i, n = np.unravel_index(np.argmax(whole), whole.shape)
    print(f"largest at whole periods: {whole[i, n]:.3e}, flyer {n + 1} at t = {i:.0f} "
          f"(the leader's largest: {whole[:, 0].max():.2e})")


if __name__ == "__main__":
    main()
