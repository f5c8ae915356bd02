"""Benchmark: the package on Taichi 1.7.4 against the maintained fork ``quadrants``.

The same AB4 problem as benchmarks/bench_solver.py at a smaller size (default
400 formations x 5 flyers x 100 periods, dt 0.01, M* = 0.16, Re_f = 1500,
A* = 0.375, S0 = 7/6 jittered by 1 %), once in the lockstep kernel (the
default path) and once in the scalar kernel (``ensemble.LOCKSTEP = False``),
in fresh processes that alternate between the two engines round by round, so
that both see the same load.  Each process compiles first (its time is
printed: the first call's wait), then keeps the fastest of ``--repeats``
calls.  The results of the two engines are compared bit for bit.

The package keeps Taichi as its engine; the fork is run without editing it.
Its module is ``quadrants``, so this script writes a shim package named
``taichi`` into a temporary directory, put first on the child's
``PYTHONPATH``: it imports ``quadrants`` and enters it and every loaded
submodule in ``sys.modules`` under the ``taichi`` name (flonon_ti/backend.py
does ``import taichi as ti`` and ``from taichi.lang import matrix``).  One
name differs between the two: a ``ti.func`` carries ``_is_quadrants_function``
where Taichi's carries ``_is_taichi_function`` (which ``physics.check_physics``
reads), so the shim gives quadrants' callables the Taichi name as well.  A
real swap would change that one check in flonon_ti/physics.py besides the
import in backend.py.

The fork needs its own environment (it cannot share one with Taichi: both are
large native modules with their own LLVM)::

    python3 -m venv /work/qvenv
    /work/qvenv/bin/pip install quadrants numpy scipy h5py matplotlib tqdm "dask[distributed]"
    python benchmarks/bench_fork.py [--quadrants-python /work/qvenv/bin/python] [--formations 400] [--rounds 3]

Run it with the Taichi environment's python (``sys.executable`` runs the
Taichi side).  Prints, per engine and kernel, the compile time, the fastest
time and flyer-steps per second, the ratio quadrants / Taichi of the rates
(above 1: the fork is faster), and whether the positions and speeds are
bitwise equal (or their largest relative difference).

Measured on the 2-core development machine, 2026-12-24, quadrants 1.3.3 (LLVM
22.1.0) against Taichi 1.7.4 (LLVM 15.0.4), ``python benchmarks/bench_fork.py``
(load average 5.3-6.4 from other work, so the absolute rates are low; the
ratios are side by side):
    lockstep: taichi 0.437 s (4.58e7 flyer-steps/s), quadrants 1.627 s (1.23e7):
              0.269 (rounds 0.297, 0.348, 0.269)
    scalar:   taichi 1.633 s (1.22e7), quadrants 1.011 s (1.98e7): 1.616
              (rounds 0.726, 0.714, 1.867: too noisy to judge)
    compile (first call): taichi 3.5 / 2.0 s, quadrants 7.2 / 2.9 s
    results bitwise equal, both kernels.
One thread (``--threads 1 --formations 200 --rounds 2 --repeats 2``): lockstep
0.633, 0.540; scalar 1.146, 1.123; bitwise equal.  So quadrants' lockstep
kernel runs no faster on two threads than on one (1.23e7 against 1.27e7),
where its scalar kernel and Taichi's lockstep kernel scale: the fork splits
the lockstep kernel's loop (one iteration per formation, one in eight doing a
group's work) differently over its threads; and on one thread its code for
the eight lanes is slower, its scalar code a little faster.
With 2,000 formations x 20 periods (two rounds, load 8.7) the two-thread
ratios were lockstep 0.421, 0.592 and scalar 1.402, 1.099: near the
one-thread ones, so at 400 formations the fork leaves one thread with most of
the 50 groups.
benchmarks/probe_lanes.py under the fork: one formation per iteration 14.4 ns
(Taichi 20.4), eight side by side 2.41 ns (Taichi 1.82) a formation-step.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

N_FLYERS = 5
DT = 0.01
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The shim: the fork under Taichi's name, for a package that imports taichi.
SHIM = '''\
"""quadrants under the name taichi (written by benchmarks/bench_fork.py)."""
import sys
import quadrants
for _name, _module in list(sys.modules.items()):
    if _name == "quadrants" or _name.startswith("quadrants."):
        sys.modules["taichi" + _name[len("quadrants"):]] = _module
from quadrants.lang._quadrants_callable import QuadrantsCallable
QuadrantsCallable._is_taichi_function = property(lambda self: getattr(self, "_is_quadrants_function", False))
'''


def child(args):
    """One engine in this process: compile, time, save the results; one JSON line on stdout."""
    import flonon_ti as fl
    from flonon_ti import ensemble
    from flonon_ti.backend import ti
    from flonon_ti.params import build_problem

    fl.init("cpu", threads=args.threads)
    s0 = 7 / 6 * (1 + 0.01 * np.random.default_rng(2024).uniform(-1, 1, args.formations))
    kw = dict(n_flyers=N_FLYERS, t_end=args.periods, dt=DT, save_every=1.0, spacing=s0[:, None], **SYSTEM)
    out = dict(engine=ti.__name__, version=".".join(map(str, ti.__version__)), kernels={})
    for kernel in ("lockstep", "scalar"):
        ensemble.LOCKSTEP = kernel == "lockstep"
        took = ensemble.lockstep_applies(build_problem(kw), ensemble.DEFAULT_PHYSICS)
        started = time.perf_counter()
        fl.simulate(**{**kw, "t_end": 0.05, "save_every": 0.05})
        compile_s = time.perf_counter() - started
        best = np.inf
        for _ in range(args.repeats):
            started = time.perf_counter()
            res = fl.simulate(**kw)
            best = min(best, time.perf_counter() - started)
        np.savez(os.path.join(args.child_dir, f"{ti.__name__}_{kernel}.npz"), X=res.X, U=res.U)
        out["kernels"][kernel] = dict(lockstep=took, compile_s=compile_s, best_s=best,
                                      statuses=sorted(set(res.status.tolist())))
    print("RESULT " + json.dumps(out), flush=True)


def run_child(python, pythonpath, args, child_dir):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(pythonpath), ENABLE_TAICHI_HEADER_PRINT="1")
    cmd = [python, os.path.abspath(__file__), "--child", "--child-dir", child_dir,
           "--formations", str(args.formations), "--periods", str(args.periods),
           "--repeats", str(args.repeats), "--threads", str(args.threads)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
    text = proc.stdout + proc.stderr
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        return None, text
    out = json.loads(lines[-1][len("RESULT "):])
    banner = re.search(r"version ([\d.]+), llvm ([\d.]+)", text)
    out["llvm"] = banner.group(2) if banner else "?"
    return out, text


def compare(child_dir, kernel):
    a = np.load(os.path.join(child_dir, f"taichi_{kernel}.npz"))
    b = np.load(os.path.join(child_dir, f"quadrants_{kernel}.npz"))
    if all(np.array_equal(a[k], b[k], equal_nan=True) for k in ("X", "U")):
        return "bitwise equal"
    rel = max(float(np.nanmax(np.abs(a[k] - b[k])) / np.nanmax(np.abs(a[k]))) for k in ("X", "U"))
    return f"NOT bitwise equal: largest relative difference {rel:.2e}"


def main():
    p = argparse.ArgumentParser(description="Taichi 1.7.4 against the fork quadrants, same problem, side by side")
    p.add_argument("--formations", type=int, default=400)
    p.add_argument("--periods", type=float, default=100.0)
    p.add_argument("--repeats", type=int, default=3, help="timed calls in each process; the fastest is kept")
    p.add_argument("--rounds", type=int, default=3, help="pairs of fresh processes, alternating the engines")
    p.add_argument("--threads", type=int, default=os.cpu_count())
    p.add_argument("--quadrants-python", default="/work/qvenv/bin/python",
                   help="python of an environment with quadrants installed")
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--child-dir", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        child(args)
        return

    flyer_steps = args.formations * N_FLYERS * int(round(args.periods / DT))
    print(f"problem: {args.formations} formations x {N_FLYERS} flyers x {args.periods:g} periods, AB4 dt {DT}; "
          f"{args.threads} threads; {args.rounds} rounds of fresh processes, fastest of {args.repeats} calls each; "
          f"load average {os.getloadavg()[0]:.2f}")
    if not os.path.exists(args.quadrants_python):
        print(f"quadrants: not run: no python at {args.quadrants_python} (make the environment as the docstring says)")
        return
    probe = subprocess.run([args.quadrants_python, "-c", "import quadrants"], capture_output=True, text=True)
    if probe.returncode != 0:
        print(f"quadrants: not run: `import quadrants` fails in {args.quadrants_python}:\n{probe.stderr.strip()}")
        return

    with tempfile.TemporaryDirectory(prefix="bench_fork_") as tmp:
        os.makedirs(os.path.join(tmp, "shim", "taichi"))
        with open(os.path.join(tmp, "shim", "taichi", "__init__.py"), "w") as f:
            f.write(SHIM)
        engines = {"taichi": (sys.executable, [REPO]),
                   "quadrants": (args.quadrants_python, [os.path.join(tmp, "shim"), REPO])}
        runs = {name: [] for name in engines}
        for r in range(args.rounds):
            order = list(engines) if r % 2 == 0 else list(engines)[::-1]
            for name in order:
                out, text = run_child(*engines[name], args, tmp)
                if out is None:
                    print(f"{name}: the run failed; its output ends:\n{text[-3000:]}")
                    return
                runs[name].append(out)
                print(f"  round {r + 1} {name}: " + ", ".join(
                    f"{k} {v['best_s']:.3f} s" for k, v in out["kernels"].items()), flush=True)

        print(f"\n{'engine':>10} {'version':>8} {'llvm':>8} {'kernel':>9} {'compile s':>10} "
              f"{'best s':>8} {'flyer-steps/s':>14}")
        best = {}
        for name, outs in runs.items():
            for kernel in ("lockstep", "scalar"):
                rows = [o["kernels"][kernel] for o in outs]
                best[name, kernel] = min(row["best_s"] for row in rows)
                compile_s = min(row["compile_s"] for row in rows)
                print(f"{name:>10} {outs[0]['version']:>8} {outs[0]['llvm']:>8} {kernel:>9} {compile_s:>10.2f} "
                      f"{best[name, kernel]:>8.3f} {flyer_steps / best[name, kernel]:>14.3g}"
                      + ("" if rows[0]["lockstep"] == (kernel == "lockstep") else "  (kernel not taken!)"))
        for kernel in ("lockstep", "scalar"):
            per_round = [runs["taichi"][r]["kernels"][kernel]["best_s"] / runs["quadrants"][r]["kernels"][kernel]["best_s"]
                         for r in range(args.rounds)]
            print(f"{kernel}: quadrants / taichi rate {best['taichi', kernel] / best['quadrants', kernel]:.3f} "
                  f"(rounds: {', '.join(f'{x:.3f}' for x in per_round)}); results {compare(tmp, kernel)}")
        print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
