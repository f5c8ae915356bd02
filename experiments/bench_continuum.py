"""Benchmark: the continuum solver on a long chain (a script, not a test).

Default: 10^5 cells (one per member) over 1,000 flapping periods in the stable
regime (``M* = 0.1``, ``f tau = 0.5``; the baseline chain's continuum is
absolutely unstable at short label scales and would break from round-off long
before 1,000 periods), with a kick on the leader so that something happens::

    python experiments/bench_continuum.py                         # 1e5 cells, 1000 flaps, dt 0.05
    python experiments/bench_continuum.py --dt 0.02               # finer step
    python experiments/bench_continuum.py --cells 1000000 --flaps 100
    python experiments/bench_continuum.py --check-dt              # dt error of the setting, small chain

Prints wall and CPU time, cell-steps per second, the machine's load average
(the box may be shared) and, with ``--check-dt``, the largest difference between
``dt`` and ``dt/2`` on 10^3 cells over 100 periods.
"""

from __future__ import annotations

import argparse
import os
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=100_000)
    p.add_argument("--flaps", type=float, default=1000.0)
    p.add_argument("--dt", type=float, default=0.05)
    p.add_argument("--backend", default="taichi", choices=("taichi", "numpy"))
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--check-dt", action="store_true")
    args = p.parse_args(argv)

    import numpy as np
    import flonon_ti as fl
    from flonon_ti.continuum.model import Model
    from flonon_ti.continuum.solver import Grid, solve

    fl.init("cpu", threads=args.threads)
    model = Model(m_star=0.1, f_tau=0.5)
    kick = fl.Impulse(1, -0.01, 5.0, 0.5, 0.1)
    # cells_per_member = 1: N members give N - 1/2 cells -> choose N for the requested cells
    grid = Grid(int(args.cells + 0.5 + 0.5), "open", 1.0)
    solve(model, Grid(8, "open", 1.0), 1.0, args.dt, backend=args.backend)   # compile outside the timing
    load0 = os.getloadavg()
    cpu0, wall0 = time.process_time(), time.perf_counter()
    res = solve(model, grid, args.flaps, args.dt, save_every=args.flaps / 10, forcing=kick,
                backend=args.backend, save_cells=slice(0, 2000), progress=True)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    steps = int(round(args.flaps / args.dt))
    print(f"cells {grid.n_cells}  flaps {args.flaps:g}  dt {args.dt:g}  steps {steps}  backend {res.backend}")
    print(f"wall {wall:.1f} s  cpu {cpu:.1f} s  stepping {res.wall_time:.1f} s  "
          f"{grid.n_cells * steps / res.wall_time:.3g} cell-steps/s  status {res.status}")
    print(f"load average before/after: {load0[0]:.2f} / {os.getloadavg()[0]:.2f}  (cores: {os.cpu_count()})")
    if args.check_dt:
        small = Grid(1000, "open", 1.0)
        a = solve(model, small, 100.0, args.dt, save_every=100.0, forcing=kick, backend=args.backend)
        b = solve(model, small, 100.0, args.dt / 2, save_every=100.0, forcing=kick, backend=args.backend)
        shift = abs(model.thrust_coefficient * 0.01 / model.linear_chain().damping)
        err = np.max(np.abs(a.position[-1] - b.position[-1]))
        print(f"dt check (1e3 cells, 100 flaps): max |X(dt) - X(dt/2)| = {err:.2e} A "
              f"= {err / shift:.2e} of the kick's displacement")


if __name__ == "__main__":
    main()
