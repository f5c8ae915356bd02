"""Time one resampling estimate as ``experiments/rare_failure.py`` makes it (a pair at 0.075 F0).

Usage (from the repository root)::

    python benchmarks/bench_resampling_speed.py [--groups 10]
    PYTHONPATH=OLD_TREE python benchmarks/bench_resampling_speed.py   # the same with another tree's package

One estimate: ``--groups`` groups of 2,000 formations resampled every 0.1 period
over 20 periods (tilt 25), after a small call that compiles.  Prints the time,
the cost in formation-runs, the flyer-steps a second and the estimate.
"""

import argparse
import os
import sys
import time

import flonon_ti as fl
from flonon_ti import rare

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))
from experiments import _large_common as L  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--groups", type=int, default=10)
    args = parser.parse_args(argv)
    fl.init("cpu", 2)
    kw = dict(n_flyers=2, dt=0.02, spacing=L.LATTICE, forcing=(fl.Gust("all", 0.075, 1.0),), **L.FAILURE_BASE,
              **L.EVENTS)
    rare.resampling(t_end=2.0, n=100, groups=2, tilt=25.0, every=0.1, seed=9, **kw)     # compile
    started = time.perf_counter()
    out = rare.resampling(t_end=20.0, n=2000, groups=args.groups, tilt=25.0, every=0.1, seed=1, **kw)
    wall = time.perf_counter() - started
    print(f"{os.path.dirname(fl.__file__)}: {args.groups} groups of 2,000: {wall:.1f} s, "
          f"{out.cost_formation_runs:.0f} formation-runs, {out.cost_flyer_steps / wall:.3g} flyer-steps/s, "
          f"P = {out.probability:.3g} +- {out.standard_error:.2g}")


if __name__ == "__main__":
    main()
