"""Brute force at one point of ``rare_failure``'s table: many plain runs, the failures counted.

Usage (from the repository root)::

    python benchmarks/bench_brute_force.py [--size 2] [--level 1] [--formations 10000000]
        [--chunk 50000] [--seed 3000000000] [--log brute.jsonl]

``--formations`` pairs (or groups of ``--size``) at ``experiments.rare_failure``'s
intensity of (size, level) (its resampling points, ``RESAMPLING_INTENSITIES``) or at ``--intensity``, its gust, dt 0.02 and 20 periods, each with its own seed
(``--seed`` + its number), run in chunks of ``--chunk``.  Each finished chunk is a line
of ``--log`` (its failures and their times), so a killed run goes on where it stopped.
Prints P, its standard error and the exact (Clopper-Pearson) 95 % interval.

Measured 2026-12-25 (2-core machine, 793 s, about 12,600 formations a second): the pair at
0.08 F0, 10^7 formations: 33 failures, P = 3.30e-6 +- 0.57e-6, 95 % interval 2.27e-6 to 4.63e-6.
The pair at 0.10 F0 (``--level 2 --seed 4000000000``, 1,249 s beside other runs): 5,055 failures of
10^7, P = 5.055e-4 +- 0.071e-4, 95 % interval 4.92e-4 to 5.20e-4 (with the 10^6 of seed 3000000000,
529 failures: 5.08e-4 +- 0.07e-4 from 1.1 x 10^7).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
from scipy.stats import beta

import flonon_ti as fl


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=2)
    parser.add_argument("--level", type=int, default=1)
    parser.add_argument("--intensity", type=float, default=None, help="F0; default: the resampling point (size, level)")
    parser.add_argument("--formations", type=int, default=10_000_000)
    parser.add_argument("--chunk", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=3_000_000_000)
    parser.add_argument("--log", default="brute.jsonl")
    args = parser.parse_args(argv)
    fl.init("cpu")
    from flonon_ti.experiments import rare_failure as R

    intensity = R.RESAMPLING_INTENSITIES[args.size][args.level] if args.intensity is None else args.intensity
    done = []
    if os.path.exists(args.log):
        with open(args.log) as f:
            done = [json.loads(line) for line in f if line.strip()]
    for k in range(len(done), args.formations // args.chunk):
        started = time.perf_counter()
        seeds = args.seed + k * args.chunk + np.arange(args.chunk, dtype=np.uint64)
        res = fl.simulate(t_end=20.0, save_every=None, seed=seeds, **R.physical(args.size, intensity, 0.02))
        row = dict(chunk=k, n=args.chunk, failed=int(res.failed.sum()), invalid=int(res.invalid.sum()),
                   times=[float(t) for t in res.event_time[res.failed]], seconds=time.perf_counter() - started)
        with open(args.log, "a") as f:
            f.write(json.dumps(row) + "\n")
        done.append(row)
        print(f"chunk {k}: {row['failed']} failures, {row['seconds']:.1f} s", flush=True)
    n = sum(r["n"] for r in done)
    failed = sum(r["failed"] for r in done)
    low = beta.ppf(0.025, failed, n - failed + 1) if failed else 0.0
    high = beta.ppf(0.975, failed + 1, n - failed)
    print(f"N = {args.size} at {intensity} F0: {failed} failures of {n:,} formations "
          f"({sum(r['invalid'] for r in done)} invalid), P = {failed / n:.3e} +- {math.sqrt(failed) / n:.2e}, "
          f"95 % interval {low:.2e} to {high:.2e}; {sum(r['seconds'] for r in done):.0f} s")


if __name__ == "__main__":
    main()
