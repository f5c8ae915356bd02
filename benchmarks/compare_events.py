"""Check: the first event of 12-flyer chains on two source trees, scheme by scheme.

A change that should move results only at round-off must leave every chain's
first event (kind, flyer) the same and its time within round-off.  Chains of
12 at S0 = 7/6, Re_f = 1500, A* = 0.375 and M* = 0.16, 0.08, 0.04 (the
lighter ones break sooner), 400 periods, each scheme at dt = 0.01.  Each tree
runs in a fresh process.  Usage:

    python benchmarks/compare_events.py TREE_A TREE_B

Measured 2026-12-18, 24abe93 against the steady-phase tree (e9d57e2): the same
kinds and flyers everywhere, times within 1.8e-11; e9d57e2 against the next
round's tree (the linear steady upstream phase): the same, within 5.7e-12.
"""

import json
import subprocess
import sys

ONE_TREE = r'''
import json, sys
sys.path.insert(0, sys.argv[1])
import flonon_ti as fl
fl.init("cpu")
out = []
for m in (0.16, 0.08, 0.04):
    for method in ("ab4", "abm6", "rk4"):
        r = fl.simulate(n_flyers=12, t_end=400.0, dt=0.01, save_every=None, m_star=m, re_f=1500.0,
                        a_star=0.375, spacing=7 / 6, method=method)
        out.append([m, method, str(r.status[0]), int(r.event_flyer[0]), float(r.event_time[0])])
print(json.dumps(out))
'''


def events(tree):
    done = subprocess.run([sys.executable, "-c", ONE_TREE, tree], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    if len(sys.argv) != 3:
        print("usage: python benchmarks/compare_events.py TREE_A TREE_B", file=sys.stderr)
        sys.exit(2)
    worst = 0.0
    for a, b in zip(events(sys.argv[1]), events(sys.argv[2])):
        same = a[2:4] == b[2:4]
        worst = max(worst, abs(a[4] - b[4]))
        print(f"M* {a[0]:<5g} {a[1]:5s} A: {a[2]} of flyer {a[3]} at {a[4]!r}   B: {b[2]} of flyer {b[3]} at {b[4]!r}"
              f"{'' if same else '   DIFFERENT'}")
    print(f"largest difference in event time: {worst:.2e}")


if __name__ == "__main__":
    main()
