"""Check: how far the knots' cosine and sine drift from those of their stored phase.

Each knot holds theta and cos theta, sin theta; the kernel turns the latter
from knot to knot (a tabulated step for the default law's steady phase, a
series otherwise) and recomputes them with cos and sin every 64 steps.  This
runs the NumPy twin, which does the kernel's arithmetic (the kernel-vs-twin
tests are bitwise), on two flyers at dt = 0.01 and prints the worst
|cos - cos theta|, |sin - sin theta| over all knots written.  Usage:

    python benchmarks/phase_consistency.py [--tree .] [--periods 100] [--dt 0.01]

``--tree`` imports flonon_ti from another checkout (an older commit, to compare).
Measured 2026-12-18, 100 periods: 1.5e-15 (this tree), 2.7e-15 (24abe93, the series).
"""

import argparse
import math
import sys


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", default=None)
    parser.add_argument("--periods", type=float, default=100.0)
    parser.add_argument("--dt", type=float, default=0.01)
    args = parser.parse_args()
    if args.tree:
        sys.path.insert(0, args.tree)
    import flonon_ti.reference as reference
    from flonon_ti.params import build_problem

    problem = build_problem(dict(t_end=args.periods, n_flyers=2, dt=args.dt, save_every=None, m_star=0.16,
                                 re_f=1500.0, a_star=0.375, spacing=7 / 6))
    worst = [0.0]
    append = reference._Past.append

    def checked_append(past, knot):
        worst[0] = max(worst[0], abs(knot[4] - math.cos(knot[2])), abs(knot[5] - math.sin(knot[2])))
        append(past, knot)

    reference._Past.append = checked_append
    twin = reference.Twin(problem)
    twin.run()
    print(f"{args.periods:g} periods at dt = {args.dt:g} (final phase {twin.theta[0]:.1f} rad): "
          f"worst |cos, sin - of the stored phase| = {worst[0]:.2e}")


if __name__ == "__main__":
    main()
