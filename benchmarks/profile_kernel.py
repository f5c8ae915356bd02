"""Profile: the stepping kernel's instructions per flyer-step, counted by valgrind.

The 2-core machine is noisy and its VM exposes no hardware counters, but an
instruction count is exact and repeatable: a change to the kernel can be
judged by it in one run, beside the timed A/B of ``bench_ab.py``.

The problem is the benchmark's (5 flyers, M* = 0.16, Re_f = 1500, A* = 0.375,
S0 = 7/6), with 20 formations x 30 periods on one thread.  Under callgrind
the compiled kernel is one function without a symbol; its cost is the
largest of those, divided by the flyer-steps.  Each of its instructions ran
a whole number of times per formation-step, so their counts sort them into
parts: executed for every flyer (5 a step), for the four followers only (the
wake: root, phase, rotation), once a formation-step (loop and launch
overhead), and rarely (start-up, saves).  A native run of the same problem
with more formations gives the time, hence instructions per nanosecond.

    python benchmarks/profile_kernel.py [--tree .] [--method ab4] [--dt 0.01] [--lockstep]

It counts the scalar kernel (``stepper.advance``) unless ``--lockstep`` is
given; a tree from before the lockstep kernel ignores the switch.

Needs ``valgrind`` on the PATH; takes 2-3 minutes (Taichi's start under
valgrind is most of it).
"""

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile

FORMATIONS, FLYERS, PERIODS = 20, 5, 30.0
NATIVE_FORMATIONS = 200   # timed natively: enough that the call's set-up is a few per cent

RUN = r'''
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import flonon_ti as fl
fl.init("cpu", threads=1)
from flonon_ti import ensemble
ensemble.LOCKSTEP = sys.argv[8] == "1"
kw = dict(t_end=float(sys.argv[4]), n_flyers=int(sys.argv[5]), dt=float(sys.argv[3]), save_every=1.0,
          m_star=0.16, re_f=1500.0, a_star=0.375, method=sys.argv[2],
          spacing=np.full((int(sys.argv[6]), 1), 7 / 6))
fl.simulate(**{**kw, "t_end": 1.0})
best = np.inf
for _ in range(int(sys.argv[7])):
    started = time.perf_counter()
    fl.simulate(**kw)
    best = min(best, time.perf_counter() - started)
print(best)
'''


def per_instruction_costs(path):
    """{function: {address: executions}} for the symbol-less functions of a callgrind file."""
    names, costs = {}, collections.defaultdict(collections.Counter)
    fn, addr, after_call = None, 0, False
    with open(path) as lines:
        for line in lines:
            if line.startswith(("fn=", "cfn=")):
                m = re.match(r"c?fn=\((\d+)\)(?: (.*))?", line.strip())
                if m.group(2):
                    names[m.group(1)] = m.group(2)
                if line.startswith("fn="):
                    fn = names.get(m.group(1))
                continue
            if line.startswith("calls="):
                after_call = True     # the next cost line is the call's inclusive cost
                continue
            head = line[:1]
            if not (head.isdigit() or head in "+-*"):
                continue
            parts = line.split()
            pos = parts[0]
            if pos.startswith("0x"):
                addr = int(pos, 16)
            elif pos[0] == "+":
                addr += int(pos[1:])
            elif pos[0] == "-":
                addr -= int(pos[1:])
            if after_call:
                after_call = False
                continue
            if fn and fn.startswith("0x") and len(parts) >= 3:
                costs[fn][addr] += int(parts[2])
    return costs


def main():
    parser = argparse.ArgumentParser(description="instructions per flyer-step of the stepping kernel")
    parser.add_argument("--tree", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    parser.add_argument("--method", default="ab4")
    parser.add_argument("--dt", type=float, default=0.01)
    parser.add_argument("--lockstep", action="store_true",
                        help="count the lockstep kernel (its 16 formations in groups, 4 left over in scalar code)")
    args = parser.parse_args()
    if shutil.which("valgrind") is None:
        sys.exit("profile_kernel: valgrind is not on the PATH")
    steps = round(PERIODS / args.dt)
    common = [os.path.abspath(args.tree), args.method, str(args.dt), str(PERIODS), str(FLYERS)]
    lockstep = "1" if args.lockstep else "0"   # the scalar kernel unless asked
    with tempfile.TemporaryDirectory() as tmp:
        script = os.path.join(tmp, "run.py")
        with open(script, "w") as f:
            f.write(RUN)
        seconds = float(subprocess.run([sys.executable, script, *common, str(NATIVE_FORMATIONS), "5", lockstep],
                                       capture_output=True, text=True, check=True).stdout.split()[-1])
        out = os.path.join(tmp, "callgrind.out")
        subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes", "--smc-check=all",
                        f"--callgrind-out-file={out}", sys.executable, script, *common, str(FORMATIONS), "1", lockstep],
                       capture_output=True, text=True, check=True)
        costs = per_instruction_costs(out)
    kernel = max(costs.values(), key=lambda c: sum(c.values()))
    # One simulate of t_end = 1 and one of PERIODS ran under valgrind.
    formation_steps = FORMATIONS * (steps + round(1.0 / args.dt))
    flyer_steps = formation_steps * FLYERS
    total = sum(kernel.values())
    parts = collections.Counter()
    for count in kernel.values():
        per_step = count / formation_steps
        if abs(per_step - FLYERS) < 0.05:
            parts["every flyer"] += count
        elif abs(per_step - (FLYERS - 1)) < 0.05:
            parts["followers only (the wake)"] += count
        elif per_step >= 0.5:
            parts["other, at least once a formation-step"] += count
        else:
            parts["rare (start-up, saves, events)"] += count
    print(f"{args.method}, dt {args.dt}: {FORMATIONS} formations x {FLYERS} flyers x {PERIODS:g} periods, one thread")
    print(f"kernel: {total / flyer_steps:.1f} instructions per flyer-step")
    for name, count in parts.most_common():
        print(f"  {name:40s} {count / flyer_steps:7.1f}")
    ns = seconds / (NATIVE_FORMATIONS * steps * FLYERS) * 1e9
    print(f"native, {NATIVE_FORMATIONS} formations: {ns:.1f} ns per flyer-step (whole simulate call, best of 5): "
          f"{total / flyer_steps / ns:.2f} instructions per ns")


if __name__ == "__main__":
    main()
