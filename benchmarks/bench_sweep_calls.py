"""What a sweep costs over one ``simulate`` of the same formations, in one process.

Usage (from the repository root)::

    python benchmarks/bench_sweep_calls.py [--workers 2] [--large 100000] [--repeats 3]

Measured in one process, in this order (kernels compiled first, so every
figure is a warm one):

1. ``small``: 300 pairs x 100 periods (a 30-value grid of the leader's kick x
   10 repeats): one ``fl.simulate``, then ``fl.sweep(workers=W)`` twice.  At
   the default chunk rule the whole sweep is one chunk, run in this process.
2. ``small, 6 chunks``: the same sweep with ``chunk_size=50``, so that a
   local cluster serves it: the first call starts the cluster, the second
   finds it kept.
3. ``large``: ``--large`` pairs x 100 periods (saves every 10 periods): one
   ``fl.simulate`` against ``fl.sweep(workers=W)`` at the default chunk rule,
   in flyer-steps per second.

Targets (issue "Monte Carlo failure statistics"): the second small sweep
within 0.5 s of the simulate, the first within 3 s, and the large sweep at
>= 0.9x the simulate's flyer-steps per second.  Every figure is the fastest
of ``--repeats`` (the machine may be shared).  Prints a table and writes
``bench_sweep_calls.json`` next to the outputs (a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

import flonon_ti as fl

T_END = 100.0
KICKS = list(np.linspace(-1.0, 1.0, 30))


def keywords(save_every):
    return dict(n_flyers=2, t_end=T_END, save_every=save_every,
                forcing=(fl.Impulse(1, 0.0, 20.0, 2.0, 0.5),))


def simulate_same(kicks, repeats, save_every):
    magnitudes = np.repeat(np.asarray(kicks), repeats)        # grid point slowest, repeat innermost
    kw = keywords(save_every)
    kw["forcing"] = (fl.Impulse(1, magnitudes, 20.0, 2.0, 0.5),)
    started = time.perf_counter()
    res = fl.simulate(**kw)
    return time.perf_counter() - started, res


def sweep_same(folder, name, kicks, repeats, save_every, workers, **extra):
    started = time.perf_counter()
    res = fl.sweep(grid={"forcing[0].magnitude": list(kicks)}, repeats=repeats, out=os.path.join(folder, name),
                   force=True, workers=workers, progress=False, **keywords(save_every), **extra)
    return time.perf_counter() - started, res


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--large", type=int, default=100_000, help="pairs of the large run")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    fl.init("cpu")
    folder = tempfile.mkdtemp(prefix="bench_sweep_calls-")
    out = {}
    simulate_same(KICKS, 10, 0.01)                             # compile
    out["small_simulate_s"] = min(simulate_same(KICKS, 10, 0.01)[0] for _ in range(args.repeats))
    first, res = sweep_same(folder, "s0.h5", KICKS, 10, 0.01, args.workers)
    out["small_sweep_first_s"] = first
    out["small_sweep_second_s"] = min(sweep_same(folder, f"s{i}.h5", KICKS, 10, 0.01, args.workers)[0]
                                      for i in range(1, args.repeats + 1))
    out["small_chunks"] = res.report["n_chunks"]
    fl.sweep.close()
    first, _ = sweep_same(folder, "c0.h5", KICKS, 10, 0.01, args.workers, chunk_size=50)
    out["chunked_sweep_first_s"] = first
    out["chunked_sweep_second_s"] = min(sweep_same(folder, f"c{i}.h5", KICKS, 10, 0.01, args.workers,
                                                   chunk_size=50)[0] for i in range(1, args.repeats + 1))
    repeats = max(1, args.large // len(KICKS))
    pairs = repeats * len(KICKS)
    flyer_steps = pairs * 2 * T_END / 0.01
    t_sim = min(simulate_same(KICKS, repeats, 10.0)[0] for _ in range(max(1, args.repeats - 1)))
    fl.sweep.close()
    t_cold, res = sweep_same(folder, "large.h5", KICKS, repeats, 10.0, args.workers)   # starts the cluster
    t_sweep = min(sweep_same(folder, "large.h5", KICKS, repeats, 10.0, args.workers)[0]
                  for _ in range(max(1, args.repeats - 1)))
    fl.sweep.close()
    out.update(large_pairs=pairs, large_chunks=res.report["n_chunks"],
               large_simulate_flyer_steps_per_s=flyer_steps / t_sim,
               large_sweep_cold_flyer_steps_per_s=flyer_steps / t_cold,
               large_sweep_flyer_steps_per_s=flyer_steps / t_sweep,
               large_ratio_cold=t_sim / t_cold, large_ratio=t_sim / t_sweep)
    rows = [
        ("300 pairs: simulate", f"{out['small_simulate_s']:.3f} s"),
        (f"300 pairs: first fl.sweep ({out['small_chunks']} chunk)",
         f"{out['small_sweep_first_s']:.3f} s (+{out['small_sweep_first_s'] - out['small_simulate_s']:.3f})"),
        ("300 pairs: second fl.sweep",
         f"{out['small_sweep_second_s']:.3f} s (+{out['small_sweep_second_s'] - out['small_simulate_s']:.3f})"),
        ("300 pairs, 6 chunks: first fl.sweep (starts the cluster)", f"{out['chunked_sweep_first_s']:.3f} s"),
        ("300 pairs, 6 chunks: second fl.sweep (kept cluster)", f"{out['chunked_sweep_second_s']:.3f} s"),
        (f"{pairs} pairs: simulate", f"{out['large_simulate_flyer_steps_per_s']:.3g} flyer-steps/s"),
        (f"{pairs} pairs: first fl.sweep ({out['large_chunks']} chunks, starts the cluster)",
         f"{out['large_sweep_cold_flyer_steps_per_s']:.3g} flyer-steps/s ({out['large_ratio_cold']:.2f}x)"),
        (f"{pairs} pairs: next fl.sweep (kept cluster)",
         f"{out['large_sweep_flyer_steps_per_s']:.3g} flyer-steps/s ({out['large_ratio']:.2f}x)"),
    ]
    width = max(len(r[0]) for r in rows)
    for label, value in rows:
        print(f"{label:<{width}}  {value}")
    with open(os.path.join(folder, "bench_sweep_calls.json"), "w") as f:
        json.dump(out, f, indent=2)
    print(f"(outputs in {folder})")


if __name__ == "__main__":
    main()
