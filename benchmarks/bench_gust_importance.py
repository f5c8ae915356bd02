"""``fl.rare.gust_importance`` at one gust intensity, repeated: the spread of its estimates against their reported error.

Usage (from the repository root)::

    python benchmarks/bench_gust_importance.py [--size 2] [--intensity 0.08] [--n 30000] [--repeats 10]
        [--scale 0.75] [--dt 0.02] [--seed 60000] [--brute]

``--repeats`` independent estimates of P(failure within 20 periods) for a group of ``--size``
under ``experiments.rare_failure``'s baseline and gust at ``--intensity`` (F0), each of ``--n``
formations under the experiment's push (``rare_failure.PUSH``, the pair's linear response) times
``--scale`` (the table's ``PUSH_SCALE``: 0.9 at 0.065 F0, 0.75 at 0.075 and 0.10), from seeds
``--seed``, ``--seed`` + 1, ...  Prints each estimate (its reported SE, failures, the effective
number of failures, cost, time), then their mean, one estimate's relative error (their spread
over their mean) and the reported SE over the mean.  ``--brute`` also times ``--n`` unpushed
formations of the same physics in the same run (twice: the second call's time, after its kernel
compiled): the seconds a formation-run costs each way.  Unpushed runs take the lockstep kernel;
pushed ones, with the push's Impulse terms, the scalar one.

Measured 2026-12-25 (2-core machine): see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import flonon_ti as fl


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2)
    parser.add_argument("--intensity", type=float, default=0.08)
    parser.add_argument("--n", type=int, default=30_000)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--scale", type=float, default=0.75, help="times the experiment's push")
    parser.add_argument("--dt", type=float, default=0.02)
    parser.add_argument("--seed", type=int, default=60_000)
    parser.add_argument("--brute", action="store_true", help="also time --n unpushed formations")
    args = parser.parse_args(argv)
    fl.init("cpu")
    from flonon_ti import rare
    from flonon_ti.experiments import rare_failure as R

    push = R.PUSH.scaled(args.scale)
    print(f"N = {args.size} at {args.intensity} F0, dt {args.dt}, {args.n} formations an estimate, {push}", flush=True)
    rows = []
    for r in range(args.repeats):
        started = time.perf_counter()
        out = rare.gust_importance(t_end=20.0, push=push, n=args.n, seed=args.seed + r,
                                   **R.physical(args.size, args.intensity, args.dt))
        rows.append((out.probability, out.standard_error, out.n_failed, out.effective_failures,
                     out.cost_formation_runs, time.perf_counter() - started))
        print("  %2d: %.3e (SE %.2e), %d failures (effective %.0f), %.0f formation-runs, %.1f s" % ((r,) + rows[-1]),
              flush=True)
    est, se = np.array([row[0] for row in rows]), np.array([row[1] for row in rows])
    one = est.std(ddof=1) / est.mean() if est.mean() > 0 else float("nan")
    print("mean %.3e (SE of the mean %.2e), one estimate's relative error %.3f, reported SE / mean %.3f, "
          "%.1f s an estimate" % (est.mean(), est.std(ddof=1) / np.sqrt(len(est)), one,
                                  np.sqrt(np.mean(se**2)) / est.mean(), np.mean([row[5] for row in rows])))
    if args.brute:
        for repeat in range(2):          # the second call's time: the first compiles its kernel
            started = time.perf_counter()
            res = fl.simulate(t_end=20.0, seed=np.arange(args.n) + 10**9 + repeat * args.n, save_every=None,
                              **R.physical(args.size, args.intensity, args.dt))
            seconds = time.perf_counter() - started
        pushed = np.mean([row[5] / row[4] for row in rows[1:] or rows])   # past the first, which compiles
        print("unpushed: %d formations in %.1f s (%d failures), %.2e s a formation-run; pushed %.2e s a "
              "formation-run, %.1f times as much" % (args.n, seconds, int(res.failed.sum()), seconds / args.n,
                                                     pushed, pushed / (seconds / args.n)))


if __name__ == "__main__":
    main()
