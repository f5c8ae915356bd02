"""Probe: the lockstep kernel against the scalar kernel on the same arrays, one thread each.

``flonon_ti/lockstep.py`` steps groups of 8 formations side by side, each
flyer-step written without branches, so that LLVM's SLP vectoriser makes
vector instructions of the lanes, on arrays laid out in lanes (history.Past).
This probe runs the benchmark problem's first 100 steps with the scalar
kernel (its RK4 start included), copies the arrays into the lane layout, then
times the scalar kernel and the lockstep kernel over the same steps on one
thread and compares the histories, past accelerations, root intervals and
uncertified knots, rearranged back, bit for bit.  (It starts after the RK4
start, so the hand-over from the start is the tests' to check.)  Unlike ``bench_ab.py`` it times the stepping alone (no
allocation, no saves, no download).

    python benchmarks/probe_lockstep.py [--formations 200] [--periods 30] [--method ab4] [--dt 0.01]
"""

import argparse
import time

import numpy as np

import flonon_ti as fl
from flonon_ti import ensemble
from flonon_ti.backend import ti
from flonon_ti.history import LANES, by_formation, in_lanes, lane_f64, lane_i32
from flonon_ti.lockstep import advance_lockstep
from flonon_ti.params import build_problem
from flonon_ti.stepper import METHODS, advance, slopes_from_ring, slopes_in_ring

FIRST = 100          # steps the scalar kernel takes before the copy
COMPARED = ("hist", "slopes", "root_interval", "last_uncertified")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--formations", type=int, default=200)
    parser.add_argument("--periods", type=float, default=30.0)
    parser.add_argument("--method", default="ab4", choices=["ab4", "abm6"])
    parser.add_argument("--dt", type=float, default=0.01)
    args = parser.parse_args()
    e = args.formations - args.formations % LANES
    fl.init("cpu", threads=1)
    kw = dict(t_end=args.periods, n_flyers=5, dt=args.dt, save_every=None, m_star=0.16, re_f=1500.0, a_star=0.375,
              method=args.method, spacing=(7 / 6 * (1 + 0.01 * np.random.default_rng(2024).uniform(-1, 1, e)))[:, None])
    problem = build_problem(kw)
    assert ensemble.lockstep_applies(problem, ensemble.DEFAULT_PHYSICS)
    steps = problem.n_steps - FIRST
    arrays = ensemble._device_arrays(problem, ensemble.DEFAULT_PHYSICS, ensemble._Allocation())

    def launch(kernel, on, first, n_steps):
        # One worker: one thread (fl.init above), taking the items one by one.
        on.next_item.fill(1)
        kernel(**on._asdict(), first_step=first, n_steps=n_steps, save_stride=0, stats_stride=0, truncate=1,
               n_workers=1, history_length=problem.history_length, method=METHODS[args.method],
               physics=ensemble.DEFAULT_PHYSICS, worker_block=1,
               **({"gusty": False} if kernel is advance_lockstep else {}))

    launch(advance, arrays, 0, FIRST)
    copied = {name: getattr(arrays, name).to_numpy() for name in COMPARED}
    # The lockstep kernel's per-flyer arrays are in lanes (history.Past): the same numbers, rearranged.
    # (The past accelerations as their ring: stepper.past_accelerations.)
    depth = copied["slopes"].shape[-1]
    as_ring = {**copied, "slopes": slopes_in_ring(copied["slopes"].reshape(e, problem.n_flyers, depth), FIRST)}
    in_groups = {name: in_lanes(values.reshape(e, -1)) for name, values in as_ring.items()}
    mine = arrays._replace(**{name: ti.ndarray(dtype=lane_i32 if values.dtype == np.int32 else lane_f64,
                                               shape=values.shape[:1]) for name, values in in_groups.items()},
                           gusts=ti.ndarray(dtype=lane_f64, shape=(1,)))     # no Gust: a placeholder in lanes

    def restore():
        for name, values in in_groups.items():
            getattr(mine, name).from_numpy(values)

    def final(on, name):
        values = getattr(on, name).to_numpy()
        if on is not mine:
            return values
        values = by_formation(values, e)
        if name == "slopes":
            values = slopes_from_ring(values.reshape(e, problem.n_flyers, -1), FIRST + steps, depth)
        return values.reshape(copied[name].shape)

    restore()
    launch(advance_lockstep, mine, FIRST, 1)      # it compiles here; the step is taken again below
    restore()
    timings = {}
    for name, kernel, on in (("scalar", advance, arrays), ("lockstep", advance_lockstep, mine)):
        started = time.perf_counter()
        launch(kernel, on, FIRST, steps)
        ti.sync()
        timings[name] = time.perf_counter() - started
    flyer_steps = e * problem.n_flyers * steps
    for name, seconds in timings.items():
        print(f"{name:9s}: {seconds * 1e9 / flyer_steps:5.1f} ns a flyer-step "
              f"({args.method}, {e} formations x 5 flyers x {steps} steps, one thread)")
    print(f"lockstep / scalar time: {timings['lockstep'] / timings['scalar']:.3f}")
    same = all(np.array_equal(final(arrays, name), final(mine, name)) for name in COMPARED)
    print(f"histories, past accelerations, root intervals, last uncertified knots bitwise equal: {same}")


if __name__ == "__main__":
    main()
