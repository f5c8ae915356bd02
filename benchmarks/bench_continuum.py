"""Benchmark: the continuum solver on a long chain (a script, not a test), against a plain loop's cost.

Default: 10^5 cells at 4 per member and dt 0.05, the resolution the continuum
experiments use (``CELLS_PER_MEMBER = 4``, ``DT_CONTINUUM = 0.05`` in
experiments/continuum_kick.py, _school.py, _lattice.py; ``continuum_kick``
found it converged: its front moves < 0.3 % from 4 to 8 cells per member and
from dt 0.05 to 0.025), over 30 flapping periods (600 steps), the Taichi and
the NumPy kernels one after the other in the same process, in the stable
regime (``M* = 0.1``, ``f tau = 0.5``; the baseline chain's continuum is
absolutely unstable at short label scales and would break from round-off long
before 1,000 periods), with a kick on the leader so that something happens::

    python benchmarks/bench_continuum.py                         # 1e5 cells, 30 flaps, dt 0.05, both kernels
    python benchmarks/bench_continuum.py --flaps 1000            # the long run of experiments/GALLERY_LARGE.md
    python benchmarks/bench_continuum.py --backend taichi        # one kernel only
    python benchmarks/bench_continuum.py --cells 1000000 --flaps 100
    python benchmarks/bench_continuum.py --check-dt              # dt error of the setting, small chain

Prints wall and CPU time, cell-steps per second, the machine's load average
(the box may be shared) per kernel, the largest difference between the two
kernels' final states and, with ``--check-dt``, the largest differences between
``dt`` and ``dt/2`` and between the cells and twice the cells on 10^3 cells over
100 periods (the refinement study of the benchmark's setting).

The plain loop's figure (issue 33, item 5).  ``STENCIL`` counts, from
continuum/taichi_scheme.py's ``stage_kernel`` (MUSCL, open chain, finite
f tau), the floating-point operations and the bytes a cell costs in one
SSP-RK3 stage: every +, -, x, /, min, max, abs, floor and sqrt is one
operation, the library ``exp`` is counted as ``EXP_FLOPS``, and the bytes are
the compulsory traffic of one fused loop over the cells (each array a stage
reads or writes passes once: the state, the stage's base state y_n on two
stages of three, the two knots of the wake's past, the wake age; the flux
recurrence's sources and fluxes stay in registers; once a step the new knot
and the step's outputs).  Newton's iterations for the wake age are counted in
the same run: a short NumPy solve on a smaller chain, traced, gives the
iterations its vectorised loop takes a stage (the most any cell needed, so
the Taichi kernel's per-cell mean is at most that).  The machine's one-core
peaks are measured in the same run: memory bandwidth by NumPy's copy of
2^24 doubles (16 bytes an element) and a two-pass scale-and-add, flop rate by
a Taichi loop of 32 independent multiply-add chains on one thread (and, for
the latency, of one chain).  A plain loop then takes max(flops / flop rate,
bytes / bandwidth) a cell-step at the peaks (vectorised and overlapped
across cells), or flops / one chain's rate if every operation waited for the
one before; the script prints each kernel's rate against both, per wall
second and per CPU second (on a shared machine the process gets less than
its threads).

Measured on the 2-core development machine, 2026-12-24, default settings, twice,
the machine busy (load average 5.4-8.3 from other work; 97 and 100 s):
    taichi: 2.44e6 / 1.81e6 cell-steps/s (wall 24.6 / 33.1 s, CPU 10.4 / 10.5 s:
            5.7e6 per CPU second)
    numpy:  8.88e5 / 1.02e6 (wall 67.6 / 58.8 s, CPU 28.2 s: 2.1e6 per CPU second)
    states agree to 5.7e-14
    stencil: 603 flops, 368 bytes a cell-step (1.54 Newton iterations a stage)
    one core: 25.1 / 20.6 GB/s (copy), 35.6 / 25.9 Gflop/s (32 chains),
              0.63 Gflop/s (one chain, second run)
    plain loop at the peaks 5.9e7 / 4.3e7 cell-steps/s (compute bound);
    one dependent chain 1.05e6
    taichi per CPU second 0.13x the plain loop at the peaks, 5.4x the one-chain
    figure; numpy 0.05x and 2.0x.
2026-12-18, ``--flaps 1000``: Taichi 3.65e6 cell-steps/s (548 s), NumPy 1.19e6
(1674 s), states agreeing to 1e-10 A (experiments/GALLERY_LARGE.md).
"""

import argparse
import inspect
import os
import sys
import time


CELLS_PER_MEMBER = 4.0
CHAINS = 32          # the compute loop's independent multiply-add chains (its peak); 1 gives the latency
CPU_SECONDS = {}     # backend -> process CPU time of its timed solve (the machine is shared)
EXP_FLOPS = 20      # the library exp: range reduction and a polynomial of about degree 11

# Per cell and SSP-RK3 stage, counted from stage_kernel (see the docstring).
# "newton" is one iteration of wake_age; "step" is what happens once a step
# (the push stage): the event checks and the knot and outputs it writes.
STENCIL = {
    #  part                    flops  bytes   what
    "flux source":             (14,     0,    "MC limiter on U's neighbours (read with the state, below); w_i"),
    "flux recurrence":         (2,      0,    "Phi_{i+1/2} = e Phi_{i-1/2} + w_i (in registers in a fused loop)"),
    "cell: gap rate, knot":    (5,     24,    "the state (X, g, U) read once"),
    "newton":                  (59,     0,    "one iteration: clamp, knot index, cubic Hermite value and slope, update, test"),
    "newton knots":            (0,     32,    "the two knots of the past (Y, dY/dt), read once a stage"),
    "speed rate":              (52 + EXP_FLOPS, 0, "exp(-h / f tau), cos(2 pi h) by its series, thrust, drag"),
    "new state, SSP blend":    (14,    16 + 24 + 16, "y_n on 2 stages of 3 (16 on average), the stage's output, the wake age read and written"),
}
PER_STEP = (10, 32, "events (once a step), the new knot and the step's wake age and upstream speed")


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
    CPU_SECONDS[res.backend] = cpu
    return res


def newton_iterations(model, dt, kick, members=1000, flaps=10.0):
    """Mean Newton iterations a stage of the NumPy kernel takes (the most any cell needed), traced on a short run."""
    from flonon_ti.continuum import numpy_scheme
    from flonon_ti.continuum.solver import Grid, solve
    code = numpy_scheme.NumpyScheme._wake_age.__code__
    lines, start = inspect.getsourcelines(numpy_scheme.NumpyScheme._wake_age)
    test = [start + k for k, line in enumerate(lines) if line.strip().startswith("if np.all(")]
    if not test:
        return None
    counts = {"calls": 0, "iterations": 0}

    def local(frame, event, arg):
        if event == "line" and frame.f_lineno == test[0]:
            counts["iterations"] += 1
        return local

    def tracer(frame, event, arg):
        if frame.f_code is code:
            counts["calls"] += 1
            return local
        return None

    sys.settrace(tracer)
    try:
        solve(model, Grid(members, "open", CELLS_PER_MEMBER), flaps, dt, forcing=kick, backend="numpy")
    finally:
        sys.settrace(None)
    return counts["iterations"] / max(1, counts["calls"])


def machine_peaks():
    """One core: (copy bandwidth, two-pass scale-and-add bandwidth) in bytes/s, and a compiled loop's flop rate."""
    import numpy as np
    n = 1 << 24
    a, b, c = (np.full(n, 1.0 + k) for k in range(3))
    copy = triad = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        np.copyto(a, b)
        copy = min(copy, time.perf_counter() - t0)
        t0 = time.perf_counter()
        np.multiply(c, 0.5, out=a)
        np.add(a, b, out=a)
        triad = min(triad, time.perf_counter() - t0)
    rates = []
    for chains, iterations in ((CHAINS, 5_000_000), (1, 50_000_000)):
        compute_loop(chains, 1000)                        # compile
        best = np.inf
        for _ in range(3):
            t0 = time.perf_counter()
            compute_loop(chains, iterations)
            best = min(best, time.perf_counter() - t0)
        rates.append(2 * chains * iterations / best)
    return 16 * n / copy, 40 * n / triad, rates[0], rates[1]


def _compute_loop_source():
    from flonon_ti.backend import ti

    @ti.kernel
    def loop(chains: ti.template(), n: ti.i32) -> ti.f64:
        v = ti.Vector([1.0 + 0.01 * k for k in ti.static(range(chains))], dt=ti.f64)
        ti.loop_config(serialize=True)
        for _ in range(n):
            v = v * 0.999999 + 1e-7       # independent chains of 2 operations: many give throughput, one latency
        return v.sum()
    return loop


def compute_loop(chains, n):
    global _LOOP
    if "_LOOP" not in globals():
        _LOOP = _compute_loop_source()
    return _LOOP(chains, n)


def plain_loop_estimate(iterations, peaks, runs, n_cells, steps):
    """Print the stencil's cost per cell-step, the plain loop's rate and each kernel's against it."""
    newton = iterations if iterations is not None else 1.0
    flops = bytes_ = 0.0
    print(f"stencil, per cell and stage ({newton:.2f} Newton iterations a stage"
          f"{', measured' if iterations is not None else ': not measured, 1 assumed'}):")
    for part, (f, b, what) in STENCIL.items():
        times = newton if part == "newton" else 1.0
        flops += 3 * f * times
        bytes_ += 3 * b
        print(f"  {part:<22} {f * times:7.1f} flops {b:4d} bytes  {what}")
    flops += PER_STEP[0]
    bytes_ += PER_STEP[1]
    print(f"  {'once a step':<22} {PER_STEP[0]:7.1f} flops {PER_STEP[1]:4d} bytes  {PER_STEP[2]}")
    copy, triad, flop_rate, chain_rate = peaks
    bandwidth = max(copy, triad)
    t_flops, t_bytes = flops / flop_rate, bytes_ / bandwidth
    plain = 1.0 / max(t_flops, t_bytes)
    serial = 1.0 / max(flops / chain_rate, t_bytes)
    print(f"per cell-step: {flops:.0f} flops, {bytes_:.0f} bytes ({flops / bytes_:.2f} flops a byte)")
    print(f"one core: bandwidth {copy / 1e9:.2f} GB/s (copy), {triad / 1e9:.2f} GB/s (scale and add, two passes); "
          f"compute loop {flop_rate / 1e9:.2f} Gflop/s ({CHAINS} chains), {chain_rate / 1e9:.2f} Gflop/s (one chain)")
    print(f"plain loop on one core at the peaks: {1e9 * t_flops:.1f} ns of arithmetic, {1e9 * t_bytes:.1f} ns of "
          f"memory traffic a cell-step -> {plain:.3g} cell-steps/s ({'compute' if t_flops > t_bytes else 'memory'} "
          f"bound); every operation waiting for the one before: {serial:.3g}")
    for res in runs:
        rate = n_cells * steps / res.wall_time
        cpu = CPU_SECONDS.get(res.backend)
        per_cpu = f"; per CPU second {n_cells * steps / cpu:.3g} = {n_cells * steps / cpu / plain:.3f} x" if cpu else ""
        print(f"  {res.backend:>6}: {rate:.3g} cell-steps/s = {rate / plain:.3f} x the plain loop's at the peaks, "
              f"{rate / serial:.2f} x the one-chain figure{per_cpu}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=100_000)
    p.add_argument("--flaps", type=float, default=30.0)
    p.add_argument("--dt", type=float, default=0.05)
    p.add_argument("--backend", default="both", choices=("both", "taichi", "numpy"))
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--check-dt", action="store_true")
    p.add_argument("--no-estimate", action="store_true", help="skip the plain loop's figure")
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
    if not args.no_estimate:
        steps = int(round(args.flaps / args.dt))
        plain_loop_estimate(newton_iterations(model, args.dt, kick), machine_peaks(), runs, grid.n_cells, steps)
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
