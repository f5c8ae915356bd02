"""One resampling setting at one point of ``rare_failure``'s table, repeated: the spread of its estimates.

Usage (from the repository root)::

    python benchmarks/bench_rare_settings.py [--size 2] [--level 0] [--n 10000] [--groups 10]
        [--repeats 10] [--ess-fraction 1.0] [--every 0.1] [--tilt TILT] [--seed 800]
        [--intensity F0] [--dt 0.02] [--amplitude]

``--repeats`` independent ``fl.rare.resampling`` estimates at
``experiments.rare_failure``'s resampling point (size, level) (``RESAMPLING_INTENSITIES``, or ``--intensity``), its gust,
dt 0.02 (or ``--dt``) and 20 periods (the tilt the table's unless given), weighed by the table's
importance of that size (``--amplitude``: the bond amplitude, resampling's default), from
seeds ``--seed``, ``--seed`` + 1, ...
Prints each estimate (its reported SE, its cost in formation-runs, its time and how
often its groups resampled), then their mean, one estimate's relative error (the
spread of the repeats over their mean) and the reported SE over the mean.  Issue 29
asks for a relative error of at most 0.3 within 10^5 formation-runs at P <= 1e-6.

Measured 2026-12-25 with ``--amplitude`` (2-core machine; the pair at 0.075 F0, tilt 25,
10 repeats each):
``--n 50000 --groups 2 --ess-fraction 0.5 --seed 700``: 3.2e-7, relative error 0.45,
29 s an estimate; ``--n 10000 --ess-fraction 0.2 --seed 800``: 2.9e-7, 0.62, 27 s;
``--n 2000 --ess-fraction 0.5 --seed 500`` with ``--tilt`` 18, 25, 32, 40: relative
errors 1.43, 0.87, 0.86, 1.00 (means 3.7, 2.9, 1.1, 0.63e-7).  The table's own setting
(``--n 10000 --seed 20000``): 2.7e-7, 0.46, 53 s.  With the pair's committor direction
(the default now): ``--level 1 --n 10000 --seed 900`` before its floor at 0: 3.03e-6, 0.67,
61 s; ``--level 2 --n 2000 --repeats 14 --seed 5000``: 4.76e-4, 0.14; at 0.12 F0 (brute force
7.57e-3 +- 0.19e-3), ``--intensity 0.12 --n 2000 --seed 7100 --tilt 5``: 7.48e-3 +- 0.13e-3,
and ``--intensity 0.12 --n 2000 --seed 7000 --tilt 0 --amplitude`` (no weights: the
survivors' copies replace the failures) 7.23e-3 +- 0.22e-3.
The tilt, at 0.075 F0: ``--n 50000 --groups 2 --tilt 20 --seed 31000`` (the table's earlier
tilt): 6.9e-7 +- 1.9e-7, 0.90; the table's tilt now, 14 (ln(1 / (2 P))), ``--n 10000 --seed
32000``: 4.74e-7 +- 0.65e-7, 0.43, 69 s an estimate; ``--every 0.2 --seed 34000``: 5.72e-7 +-
0.72e-7, 0.40, 51 s; ``--every 0.2 --n 50000 --groups 2 --seed 35000``: 6.8e-7 +- 1.4e-7, 0.63.
At 0.10 F0 with 7, ``--level 2 --n 2000 --seed 33000``: 4.85e-4 +- 0.20e-4, 0.13 (brute force
5.08e-4 +- 0.07e-4 from 1.1 x 10^7); at dt 0.01, ``--level 2 --n 2000 --dt 0.01 --seed 38000``:
4.91e-4 +- 0.17e-4, 0.11, 17 s an estimate.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import flonon_ti as fl


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=2)
    parser.add_argument("--level", type=int, default=0)
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--groups", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--ess-fraction", type=float, default=1.0)
    parser.add_argument("--every", type=float, default=0.1)
    parser.add_argument("--tilt", type=float, default=None)
    parser.add_argument("--intensity", type=float, default=None, help="F0; default: the resampling point (size, level)")
    parser.add_argument("--seed", type=int, default=800)
    parser.add_argument("--dt", type=float, default=0.02, help="the step (the table's 0.02; 0.01 to refine)")
    parser.add_argument("--amplitude", action="store_true",
                        help="weigh by the bond amplitude (resampling's default), not the table's importance")
    args = parser.parse_args(argv)
    fl.init("cpu")
    from flonon_ti import rare
    from flonon_ti.experiments import rare_failure as R

    tilt = R.TILTS[args.size][args.level] if args.tilt is None else args.tilt
    intensity = R.RESAMPLING_INTENSITIES[args.size][args.level] if args.intensity is None else args.intensity
    importance = None if args.amplitude else R.IMPORTANCE[args.size]
    print(f"N = {args.size} at {intensity} F0, dt {args.dt}, tilt {tilt}, {args.groups} groups of {args.n}, "
          f"every {args.every}, "
          f"ess_fraction {args.ess_fraction}, {args.repeats} repeats, importance "
          f"{'amplitude' if importance is None else importance.__name__}", flush=True)
    rows = []
    for r in range(args.repeats):
        started = time.perf_counter()
        out = rare.resampling(t_end=20.0, n=args.n, groups=args.groups, tilt=tilt, every=args.every,
                              ess_fraction=args.ess_fraction, importance=importance, seed=args.seed + r,
                              **R.physical(args.size, intensity, args.dt))
        rows.append((out.probability, out.standard_error, out.cost_formation_runs, time.perf_counter() - started,
                     np.mean([len(times) for times in out.levels])))
        print("  %2d: %.3e (SE %.2e), %.0f formation-runs, %.1f s, %.0f resamplings a group" % ((r,) + rows[-1]),
              flush=True)
    est = np.array([row[0] for row in rows])
    se = np.array([row[1] for row in rows])
    one = est.std(ddof=1) / est.mean() if est.mean() > 0 else float("nan")
    print("mean %.3e (SE of the mean %.2e), one estimate's relative error %.2f, reported SE / mean %.2f, "
          "%.1f s an estimate" % (est.mean(), est.std(ddof=1) / np.sqrt(len(est)), one,
                                  np.sqrt(np.mean(se**2)) / est.mean(), np.mean([row[3] for row in rows])))


if __name__ == "__main__":
    main()
