"""Probe: does the CPU backend turn work across formations into SIMD instructions?

The stepping kernel runs one formation per thread, in scalar code.  A kernel
that stepped several formations side by side in one thread could use the
CPU's vector registers, if the compiler made vector instructions of it.  This
probe builds the smallest case: a chain of dependent floating-point work on a
value gathered from a table (as the delay root gathers knots), once a
formation in a parallel loop, and once for 8 formations side by side in a
statically unrolled loop.  It prints the time per formation-step of each
and how many LLVM vector values (``<N x double>``) the optimised code of the
side-by-side kernel holds.

    python benchmarks/probe_lanes.py

A speed-up with no vector values is instruction-level parallelism (eight
independent chains hide each other's latency), not SIMD: the stepping
kernel already overlaps its flyers that way.
"""

import glob
import os
import re
import tempfile
import time

import numpy as np

FORMATIONS, KNOTS, STEPS, LANES = 4096, 64, 2000, 8


def main():
    workdir = tempfile.mkdtemp(prefix="probe_lanes_")
    os.chdir(workdir)          # the optimised IR is written to the working directory
    from flonon_ti.backend import ti
    ti.init(arch=ti.cpu, cpu_max_num_threads=1, advanced_optimization=False, offline_cache=False, fast_math=False,
            default_fp=ti.f64, print_kernel_llvm_ir_optimized=True, log_level=ti.WARN)

    @ti.func
    def halley_like(x, knot_value):
        a = knot_value * 0.5 + 1.0
        r = x * (x - 1.0) * (a + 0.25 * (x + 1.0))
        dr = a + x * (2.0 * a + 0.75 * x)
        return x - 2.0 * r * dr / (2.0 * dr * dr - r * (2.0 * a)) * 1e-3

    @ti.kernel
    def one_per_thread(x: ti.types.ndarray(), start: ti.types.ndarray(), table: ti.types.ndarray()):
        for e in range(x.shape[0]):
            value = x[e]
            j = start[e]
            for s in range(STEPS):
                value = halley_like(value, table[e * KNOTS + (j + s) % KNOTS])
            x[e] = value

    @ti.kernel
    def side_by_side(x: ti.types.ndarray(), start: ti.types.ndarray(), table: ti.types.ndarray()):
        for g in range(x.shape[0] // LANES):
            values = ti.Vector([x[g * LANES + m] for m in ti.static(range(LANES))])
            starts = ti.Vector([start[g * LANES + m] for m in ti.static(range(LANES))])
            for s in range(STEPS):
                for m in ti.static(range(LANES)):
                    e = g * LANES + m
                    values[m] = halley_like(values[m], table[e * KNOTS + (starts[m] + s) % KNOTS])
            for m in ti.static(range(LANES)):
                x[g * LANES + m] = values[m]

    rng = np.random.default_rng(0)
    x0 = rng.random(FORMATIONS)
    x = ti.ndarray(ti.f64, FORMATIONS)
    start = ti.ndarray(ti.i32, FORMATIONS)
    table = ti.ndarray(ti.f64, FORMATIONS * KNOTS)
    start.from_numpy(rng.integers(0, KNOTS, FORMATIONS).astype(np.int32))
    table.from_numpy(rng.random(FORMATIONS * KNOTS))
    results = {}
    for kernel in (one_per_thread, side_by_side):
        before = set(glob.glob("*.ll"))
        x.from_numpy(x0)
        kernel(x, start, table)
        ti.sync()
        new_ir = sorted(set(glob.glob("*.ll")) - before)
        best = np.inf
        for _ in range(3):
            x.from_numpy(x0)
            started = time.perf_counter()
            kernel(x, start, table)
            ti.sync()
            best = min(best, time.perf_counter() - started)
        results[kernel.__name__] = x.to_numpy()
        vectors = sum(len(re.findall(r"<\d+ x double>", open(path).read())) for path in new_ir)
        print(f"{kernel.__name__:15s} {best * 1e9 / (FORMATIONS * STEPS):6.2f} ns a formation-step, "
              f"{vectors} vector values of doubles in its optimised IR")
    assert np.array_equal(results["one_per_thread"], results["side_by_side"])


if __name__ == "__main__":
    main()
