"""Benchmark: the continuum solver on a long chain (a script, not a test).

Default: 10^5 cells (4 per member, the resolution ``continuum_kick`` found
converged: its front moves < 0.3 % from 4 to 8 cells per member and from dt 0.05
to 0.025) over 1,000 flapping periods, the Taichi and the NumPy kernels one
after the other in the same process, in the stable regime (``M* = 0.1``, ``f tau = 0.5``; the baseline chain's continuum is
absolutely unstable at short label scales and would break from round-off long
before 1,000 periods), with a kick on the leader so that something happens::

    python benchmarks/bench_continuum.py                         # 1e5 cells, 1000 flaps, dt 0.05, both kernels
    python benchmarks/bench_continuum.py --backend taichi        # one kernel only
    python benchmarks/bench_continuum.py --cells 1000000 --flaps 100
    python benchmarks/bench_continuum.py --check-dt              # dt error of the setting, small chain

Prints wall and CPU time, cell-steps per second, the machine's load average
(the box may be shared) per kernel, the largest difference between the two
kernels' final states and, with ``--check-dt``, the largest differences between
``dt`` and ``dt/2`` and between the cells and twice the cells on 10^3 cells over
100 periods (the refinement study of the benchmark's setting).
"""

from __future__ import annotations

import argparse
import os
import time


CELLS_PER_MEMBER = 4.0


def _timed(model, grid, args, backend, kick):
    from flonon_ti.continuum.solver import Grid, solve
    solve(model, Grid(8, "open", CELLS_PER_MEMBER), 1.0, args.dt, backend=backend)   # compile outside
    load0 = os.getloadavg()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    res = solve(model, grid, args.flaps, args.dt, save_every=args.flaps / 10, forcing=kick,
                backend=backend, save_cells=slice(0, 2000), progress=True)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    steps = int(round(args.flaps / args.dt))
    print(f"{res.backend:>6}: cells {grid.n_cells}  flaps {args.flaps:g}  dt {args.dt:g}  steps {steps}  "
          f"wall {wall:.1f} s  cpu {cpu:.1f} s  stepping {res.wall_time:.1f} s  "
          f"{grid.n_cells * steps / res.wall_time:.3g} cell-steps/s  status {res.status}  "
          f"load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}", flush=True)
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=100_000)
    p.add_argument("--flaps", type=float, default=1000.0)
    p.add_argument("--dt", type=float, default=0.05)
    p.add_argument("--backend", default="both", choices=("both", "taichi", "numpy"))
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--check-dt", action="store_true")
    args = p.parse_args(argv)

    import numpy as np
    import flonon_ti as fl
    from flonon_ti.continuum.model import Model
    from flonon_ti.continuum.solver import Grid, solve

    fl.init("cpu", threads=args.threads)
    model = Model(m_star=0.1, f_tau=0.5)
    kick = fl.Impulse(1, -0.001, 5.0, 0.5, 0.1)
    # N members give (N - 1/2) CELLS_PER_MEMBER cells -> choose N for the requested cells
    grid = Grid(int(round(args.cells / CELLS_PER_MEMBER + 0.5)), "open", CELLS_PER_MEMBER)
    print(f"cores: {os.cpu_count()}, {grid.n_members} members x {CELLS_PER_MEMBER:g} cells")
    backends = ("taichi", "numpy") if args.backend == "both" else (args.backend,)
    runs = [_timed(model, grid, args, b, kick) for b in backends]
    if len(runs) == 2:
        diff = max(np.nanmax(np.abs(getattr(runs[0], k) - getattr(runs[1], k))) for k in ("position", "gap", "speed"))
        print(f"taichi vs numpy: max |difference| of X, g, U at the saved cells = {diff:.2e}; "
              f"speed-up {runs[1].wall_time / runs[0].wall_time:.2f}")
    if args.check_dt:
        shift = abs(model.thrust_coefficient * kick.magnitude / model.linear_chain().damping)
        small = [solve(model, Grid(250, "open", CELLS_PER_MEMBER * fc), 100.0, args.dt / fs, save_every=100.0,
                       forcing=kick, backend=backends[0]) for fc, fs in ((1, 1), (1, 2), (2, 1))]
        members = np.arange(2, 251, dtype=float)
        ref = small[0].at_members(small[0].position, members)[-1]
        for (fc, fs), r in zip(((1, 2), (2, 1)), small[1:]):
            err = np.max(np.abs(r.at_members(r.position, members)[-1] - ref))
            print(f"refinement (250 members, 100 flaps): cells x{fc}, steps x{fs}: max |dX| = {err:.2e} A "
                  f"= {err / shift:.2e} of the kick's displacement")


if __name__ == "__main__":
    main()
