"""Benchmark: the kernel of two source trees, alternating in fresh processes.

Repeated timings of one tree on the 2-core machine spread by about 20 %, so a
change is measured as a ratio of runs taken side by side: each pair runs tree A
then tree B, each in a fresh process that imports ``flonon_ti`` from its tree,
compiles, and times the issue-2 benchmark problem (1,000 formations x 5 flyers
x 100 periods, AB4 at dt = 0.01 unless told otherwise; the best of three
calls).  The last position of formation 0 is printed, so a change that should
not move results can be seen not to.

    python benchmarks/bench_ab.py TREE_A TREE_B [--pairs 3] [--threads 2]
        [--method ab4] [--dt 0.01] [--formations 1000]

A tree is a checkout's root (a ``git worktree add /tmp/before <commit>`` gives
the old one).

When the machine is busy, pairs of fresh processes spread too (0.8-1.4 for one
change on 2026-12-22).  ``--one-process N`` times both trees in one process
instead: tree A's package is imported from a copy renamed ``flonon_a`` (sharing
tree B's Taichi), and N runs of each alternate, so that both meet the same
load; it prints the median of the N paired ratios.

    python benchmarks/bench_ab.py TREE_A TREE_B --one-process 10 [--method abm6 --dt 0.025]
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

ONE_RUN = r'''
import os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import flonon_ti as fl
assert os.path.realpath(fl.__file__).startswith(os.path.realpath(sys.argv[1])), fl.__file__
method, dt, e, threads = sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
fl.init("cpu", threads=threads)
s0 = 7 / 6 * (1 + 0.01 * np.random.default_rng(2024).uniform(-1, 1, e))
kw = dict(n_flyers=5, t_end=100.0, dt=dt, save_every=1.0, spacing=s0[:, None], m_star=0.16, re_f=1500.0,
          a_star=0.375, method=method)
fl.simulate(**{**kw, "t_end": 0.2, "save_every": 0.2})
best = np.inf
for _ in range(3):
    started = time.perf_counter()
    res = fl.simulate(**kw)
    best = min(best, time.perf_counter() - started)
print(f"{e * 5 * 100 / dt / best:.4e} {res.X[0, -1, -1]!r}")
'''


def one_run(tree, args):
    out = subprocess.run([sys.executable, "-c", ONE_RUN, os.path.abspath(tree), args.method, str(args.dt),
                          str(args.formations), str(args.threads)], capture_output=True, text=True, check=True)
    rate, last = out.stdout.strip().splitlines()[-1].split(" ", 1)
    return float(rate), last


def one_process(args):
    """Both trees in this process, runs alternating: the median of the paired time ratios A / B."""
    import numpy as np
    copy = tempfile.mkdtemp(prefix="bench_ab_")
    shutil.copytree(os.path.join(os.path.abspath(args.tree_a), "flonon_ti"), os.path.join(copy, "flonon_a"))
    for folder, _, files in os.walk(os.path.join(copy, "flonon_a")):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                with open(path) as f:
                    text = f.read()
                with open(path, "w") as f:
                    f.write(re.sub(r"\bflonon_ti\b", "flonon_a", text))
    sys.path[:0] = [copy, os.path.abspath(args.tree_b)]
    import flonon_ti as fl_b
    assert os.path.realpath(fl_b.__file__).startswith(os.path.realpath(args.tree_b)), fl_b.__file__
    fl_b.init("cpu", threads=args.threads)
    import flonon_a as fl_a
    import flonon_a.backend
    flonon_a.backend._state = fl_b.backend._state      # one Taichi, initialised once
    s0 = 7 / 6 * (1 + 0.01 * np.random.default_rng(2024).uniform(-1, 1, args.formations))
    kw = dict(n_flyers=5, t_end=100.0, dt=args.dt, save_every=1.0, spacing=s0[:, None], m_star=0.16, re_f=1500.0,
              a_star=0.375, method=args.method)
    times = {"A": [], "B": []}
    last = {}
    for fl in (fl_a, fl_b):
        fl.simulate(**{**kw, "t_end": 0.2, "save_every": 0.2})     # compile
    for run in range(args.one_process):
        order = (("A", fl_a), ("B", fl_b)) if run % 2 == 0 else (("B", fl_b), ("A", fl_a))
        for name, fl in order:
            started = time.perf_counter()
            last[name] = fl.simulate(**kw).X[0, -1, -1]
            times[name].append(time.perf_counter() - started)
    flyer_steps = args.formations * 5 * 100 / args.dt
    for name in "AB":
        print(f"{name}: fastest {flyer_steps / min(times[name]):.3e}, median {flyer_steps / np.median(times[name]):.3e} "
              f"flyer-steps/s")
    ratios = np.array(times["A"]) / np.array(times["B"])
    print(f"B/A over {args.one_process} paired runs: median {np.median(ratios):.3f} (quartiles "
          f"{np.quantile(ratios, 0.25):.3f} - {np.quantile(ratios, 0.75):.3f}); last X of formation 0: "
          f"A {last['A']!r}, B {last['B']!r}")


def main():
    parser = argparse.ArgumentParser(description="A/B throughput of two source trees")
    parser.add_argument("tree_a")
    parser.add_argument("tree_b")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--method", default="ab4")
    parser.add_argument("--dt", type=float, default=0.01)
    parser.add_argument("--formations", type=int, default=1000)
    parser.add_argument("--one-process", type=int, default=0, metavar="N",
                        help="time both trees in one process, N alternating runs each")
    args = parser.parse_args()
    if args.one_process:
        one_process(args)
        return
    ratios = []
    for pair in range(args.pairs):
        (rate_a, last_a), (rate_b, last_b) = one_run(args.tree_a, args), one_run(args.tree_b, args)
        ratios.append(rate_b / rate_a)
        print(f"pair {pair + 1}: A {rate_a:.3e}, B {rate_b:.3e} flyer-steps/s, B/A {ratios[-1]:.3f}; "
              f"last X of formation 0: A {last_a}, B {last_b}")
    print(f"B/A over {args.pairs} pairs: {min(ratios):.3f} - {max(ratios):.3f}")


if __name__ == "__main__":
    main()
