"""How the solver scales from one thread to two, against a compute-bound OpenMP C loop in the same run.

Usage (from the repository root)::

    python benchmarks/bench_threads.py [--formations 2000] [--small 16] [--repeats 3] [--small-repeats 30] [--rounds 2]

Three measurements, interleaved, each the fastest of ``--repeats``:

1. the package: ``--formations`` formations x 5 flyers x 100 periods (AB4,
   dt 0.01, the benchmark's chain, no saves) in a fresh process with
   ``fl.init("cpu", threads)`` for threads = 1 and 2: its speed-up t1 / t2;
2. the same for ``--small`` formations (two lockstep groups of eight for
   16): does a small ensemble use every thread (t2 / t1 at most 0.8)?  A
   call takes about 20 ms, so each process takes the fastest of
   ``--small-repeats`` calls (30), and the processes alternate
   ``--rounds`` times (2): the machine's hiccups last longer than a call;
3. a plain OpenMP C loop, compiled here with ``cc -O2 -fopenmp``: an
   independent damped, driven oscillator per item with a square root and a
   division a step (about the solver's mix), ``schedule(static)`` over items,
   run with OMP_NUM_THREADS = 1 and 2: the machine's own compute-bound
   scaling.  The two cores of the development machine do not double (they
   share caches and a power budget), so the package's scaling is judged
   against this one, not against 2.

Prints each time and the ratio (package scaling) / (C scaling).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap

C_LOOP = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <omp.h>
int main(int argc, char **argv) {
    long items = atol(argv[1]), steps = atol(argv[2]);
    double *out = malloc(sizeof(double) * items);
    double t0 = omp_get_wtime();
    #pragma omp parallel for schedule(static)
    for (long i = 0; i < items; i++) {
        double x = 1.0 + 1e-3 * (double)i, u = 0.0, h = 0.01;
        for (long k = 0; k < steps; k++) {
            double drive = cos(6.283185307179586 * h * (double)k);
            double a = drive * drive - 0.3 * sqrt(fabs(u)) * u - x / (1.0 + x * x);
            u += h * a;
            x += h * u;
        }
        out[i] = x + u;
    }
    double t1 = omp_get_wtime();
    double sum = 0.0;
    for (long i = 0; i < items; i++) sum += out[i];
    printf("%.6f %.17g\n", t1 - t0, sum);
    return 0;
}
"""

PACKAGE = textwrap.dedent("""
    import sys, time
    import numpy as np
    import flonon_ti as fl
    threads, formations, repeats = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    fl.init("cpu", threads)
    kw = dict(n_flyers=5, t_end=100.0, save_every=None, spacing=7 / 6, phase=np.zeros((formations, 1)))
    fl.simulate(**kw)                      # compile
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        fl.simulate(**kw)
        best = min(best, time.perf_counter() - started)
    print(best)
""")


def package_time(threads, formations, repeats):
    out = subprocess.run([sys.executable, "-c", PACKAGE, str(threads), str(formations), str(repeats)],
                         capture_output=True, text=True, check=True, env={**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0"})
    return float(out.stdout.strip().splitlines()[-1])


def c_time(binary, threads, items, steps, repeats):
    best = float("inf")
    for _ in range(repeats):
        out = subprocess.run([binary, str(items), str(steps)], capture_output=True, text=True, check=True,
                             env={**os.environ, "OMP_NUM_THREADS": str(threads), "OMP_PROC_BIND": "false"})
        best = min(best, float(out.stdout.split()[0]))
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--formations", type=int, default=2000)
    parser.add_argument("--small", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--small-repeats", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(argv)
    folder = tempfile.mkdtemp(prefix="bench_threads-")
    source, binary = os.path.join(folder, "loop.c"), os.path.join(folder, "loop")
    with open(source, "w") as f:
        f.write(C_LOOP)
    subprocess.run(["cc", "-O2", "-fopenmp", source, "-o", binary, "-lm"], check=True)
    items, steps = 2000, 40_000
    times = {}
    for threads in (1, 2) * args.rounds:          # interleaved: a busy spell touches both
        for name, measure in (("package", lambda: package_time(threads, args.formations, args.repeats)),
                              ("small", lambda: package_time(threads, args.small, args.small_repeats)),
                              ("C", lambda: c_time(binary, threads, items, steps, args.repeats))):
            key = (name, threads)
            times[key] = min(times.get(key, float("inf")), measure())
    scaling = {name: times[(name, 1)] / times[(name, 2)] for name in ("package", "small", "C")}
    flyer_steps = args.formations * 5 * 10_000
    print(f"package, {args.formations} x 5 x 100 periods: 1 thread {times[('package', 1)]:.3f} s "
          f"({flyer_steps / times[('package', 1)]:.3g} flyer-steps/s), 2 threads {times[('package', 2)]:.3f} s "
          f"({flyer_steps / times[('package', 2)]:.3g}): speed-up {scaling['package']:.2f}")
    print(f"package, {args.small} formations: 1 thread {times[('small', 1)] * 1e3:.1f} ms, "
          f"2 threads {times[('small', 2)] * 1e3:.1f} ms: t2/t1 = {1 / scaling['small']:.2f}")
    print(f"OpenMP C loop ({items} items x {steps} steps): 1 thread {times[('C', 1)]:.3f} s, "
          f"2 threads {times[('C', 2)]:.3f} s: speed-up {scaling['C']:.2f}")
    print(f"package scaling / C scaling: {scaling['package'] / scaling['C']:.2f}")


if __name__ == "__main__":
    main()
