"""Benchmark: the kernel of two source trees, alternating in fresh processes.

Repeated timings of one tree on the 2-core machine spread by about 20 %, so a
change is measured as a ratio of runs taken side by side: each pair runs tree A
then tree B, each in a fresh process that imports ``flonon_ti`` from its tree,
compiles, and times the issue-2 benchmark problem (1,000 formations x 5 flyers
x 100 periods, AB4 at dt = 0.01 unless told otherwise; the best of three
calls).  The last position of formation 0 is printed, so a change that should
not move results can be seen not to.

    python experiments/bench_ab.py TREE_A TREE_B [--pairs 3] [--threads 2]
        [--method ab4] [--dt 0.01] [--formations 1000]

A tree is a checkout's root (a ``git worktree add /tmp/before <commit>`` gives
the old one).
"""

import argparse
import os
import subprocess
import sys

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


def main():
    parser = argparse.ArgumentParser(description="A/B throughput of two source trees")
    parser.add_argument("tree_a")
    parser.add_argument("tree_b")
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--method", default="ab4")
    parser.add_argument("--dt", type=float, default=0.01)
    parser.add_argument("--formations", type=int, default=1000)
    args = parser.parse_args()
    ratios = []
    for pair in range(args.pairs):
        (rate_a, last_a), (rate_b, last_b) = one_run(args.tree_a, args), one_run(args.tree_b, args)
        ratios.append(rate_b / rate_a)
        print(f"pair {pair + 1}: A {rate_a:.3e}, B {rate_b:.3e} flyer-steps/s, B/A {ratios[-1]:.3f}; "
              f"last X of formation 0: A {last_a}, B {last_b}")
    print(f"B/A over {args.pairs} pairs: {min(ratios):.3f} - {max(ratios):.3f}")


if __name__ == "__main__":
    main()
