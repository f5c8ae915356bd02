"""Benchmark: flyer-steps per second, and time per formation against jitcdde, for every method and path.

Problem (issue 2): 1,000 open formations x 5 flyers x 100 periods at
dt = 0.01 period, dimensionless, M* = 0.16, Re_f = 1500, A* = 0.375,
S0 = 7/6 (each formation's S0 jittered by up to 1% so that they differ).
The paths (issue 33, item 3), each a row of ``PATHS``:

* AB4 at dt 0.01 (the default), ABM6 at dt 0.01 and at 0.025 (the step where
  its error is AB4's, about 1e-7), RK4 at dt 0.01;
* a custom ``fl.Physics``: the built-in laws written out again as user
  functions (``CopiedLaws`` of benchmarks/bench_physics.py); bitwise the
  default's results, but ``lockstep_applies`` hands any subclass to the
  scalar kernel;
* gusts: ``fl.Gust("all", 0.01, 1.0)`` (0.01 F0, correlation one period; a
  seed per formation), AB4 dt 0.01 and ABM6 dt 0.025.  A random force held
  over each step has no continuous reference, so its rows have no error and
  no jitcdde figure: the rate is what they report;
* a cyclic ring: the five flyers on a closed lap C = 5 S0 U* (every bond,
  the closing one too, at S0), with the wake decaying over tau = 1.25 periods
  (the paper's 0.5 s at 2.5 Hz; with tau = inf this ring collides within 100
  periods), AB4 dt 0.01 and ABM6 dt 0.025; its reference is jitcdde on the
  same ring.

For each path:

1. Throughput: wall time of one ``simulate`` call (kernel compiled before;
   the fastest of ``--repeats``, the paths rotating each round), as
   flyer-steps per second and time per formation, and the kernel it takes.
2. Accuracy: the relative position error of formation 0 over the 100 periods
   (max |X - X_ref| / max |X_ref| at every period) against jitcdde at
   atol = rtol = 1e-13 on the same geometry, itself checked against RK4 at a
   quarter of the step.
3. jitcdde at a ladder of tolerances (steps of 10^0.1) on the same formation:
   its error and time.  "Equal error" takes the loosest tolerance whose error
   is no larger than ours; its time per formation is measured with two worker
   processes (the machine's two cores) over several formations, as ours uses
   two threads.

All ratios come from one run.  Usage:

    python benchmarks/bench_solver.py [--formations 1000] [--jitcdde-formations 8] [--repeats 3]
    python benchmarks/bench_solver.py --quick      # about a minute: 200 formations, a coarser ladder

Compiled jitcdde modules are kept in ``$FLONON_TI_JITCDDE_CACHE`` (default: a
folder in the temporary directory), so a second run compiles none.

Measured on the 2-core development machine, 2026-12-22, three runs, the machine
busier than on 2026-12-18 (README, Performance; docs/performance_history.md has
earlier ones):
    ab4  dt 0.01:  0.94-1.08 s, 4.62-5.30e7 flyer-steps/s, error 1.05e-7;
                   jitcdde (tol 5e-7, error 9.5e-8) 16.1-19.9 ms per formation: 16.5-18.3x
    abm6 dt 0.01:  1.03-1.25 s, 4.01-4.87e7 flyer-steps/s, error 1.50e-10;
                   jitcdde (tol 7.9e-10, error 1.46e-10) 131.2-146.9 ms: 109.1-143.1x
    abm6 dt 0.025: 0.385-0.405 s, 4.93-5.20e7 flyer-steps/s, error 7.53e-8;
                   jitcdde (tol 3.2e-7, error 6.0e-8) 17.4-23.2 ms: 43.8-57.2x
    rk4  dt 0.01:  4.90-5.83 s, 0.86-1.02e7 flyer-steps/s, error 1.99e-9;
                   jitcdde (tol 1e-8, error 1.85e-9) 53.5-59.5 ms: 9.2-11.8x
Every path, 2026-12-24, ``python benchmarks/bench_solver.py`` (297 s; load
average 4.7-5.0 from other work, so the rates are low; the ratios are one run's):
    path                   dt     kernel    flyer-steps/s  ms/formation  error     jitcdde tol  ms      ratio
    ab4 (default)          0.01   lockstep  3.98e7         1.256         1.05e-7   5.0e-7       31.36   25.0x
    abm6                   0.01   lockstep  3.83e7         1.306         1.50e-10  7.9e-10      249.81  191.3x
    abm6                   0.025  lockstep  2.66e7         0.751         7.53e-8   3.2e-7       40.12   53.5x
    rk4                    0.01   scalar    4.25e6         11.767        1.99e-9   1.0e-8       184.98  15.7x
    ab4, custom Physics    0.01   scalar    1.05e7         4.776         1.05e-7   5.0e-7       31.36   6.6x
    ab4, gusts             0.01   lockstep  1.13e7         4.408         n/a
    abm6, gusts            0.025  lockstep  1.20e7         1.671         n/a
    ab4, cyclic ring       0.01   scalar    1.15e7         4.344         5.03e-7   7.9e-8       131.71  30.3x
    abm6, cyclic ring      0.025  scalar    9.95e6         2.011         3.74e-8   5.0e-9       245.55  122.1x
    (custom Physics bitwise equal to the default; the ring's reference differs
    from RK4 at dt 0.0025 by 2.2e-9, the open one's by 1.3e-11: the kernel's
    ring has an error floor near 2e-9 that does not fall with dt, see
    docs/performance_history.md, well below the ring errors above.)
benchmarks/error_budget.py shows where the error at 1e-7 comes from, and
benchmarks/adams_pairs.py why ABM6's step cannot grow there.
For a change to the kernel, compare trees with
benchmarks/bench_ab.py, which alternates them in fresh processes (or in one
process, --one-process N, when the machine is busy), and count
its instructions with benchmarks/profile_kernel.py (exact, unlike timings
on this machine).
"""

import argparse
import multiprocessing as mp
import os
import sys
import tempfile
import time

import numpy as np

PERIODS = 100.0
DT = 0.01
N_FLYERS = 5
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
JITCDDE_REPEATS = 3   # jitcdde's time: the fastest of these
REFERENCE_TOL = 1e-13   # jitcdde's floor on this problem is ~1e-11 (checked against RK4 below)
RING_TAU = 1.25         # periods: the paper's 0.5 s at 2.5 Hz
GUST = dict(flyers="all", intensity=0.01, correlation=1.0)

# (label, method, dt, what the path changes): "physics" a copied-default Physics,
# "gusts" a Gust on every flyer, "ring" the cyclic ring.
PATHS = (
    ("ab4 (default)", "ab4", DT, None),
    ("abm6", "abm6", DT, None),
    ("abm6", "abm6", 0.025, None),
    ("rk4", "rk4", DT, None),
    ("ab4, custom Physics", "ab4", DT, "physics"),
    ("ab4, gusts", "ab4", DT, "gusts"),
    ("abm6, gusts", "abm6", 0.025, "gusts"),
    ("ab4, cyclic ring", "ab4", DT, "ring"),
    ("abm6, cyclic ring", "abm6", 0.025, "ring"),
)


def spacings(n_formations):
    rng = np.random.default_rng(2024)
    return 7 / 6 * (1 + 0.01 * rng.uniform(-1, 1, n_formations))


def ring_length(spacing, u_star):
    """The lap on which every bond, the closing one included, is ``spacing`` wavelengths."""
    return N_FLYERS * spacing * u_star


def position_error(x, x_ref):
    return float(np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)))


def _jitcdde_one(args):
    spacing, tol, geometry = args
    from flonon_ti.crosscheck import jitcdde_solve
    from flonon_ti.theory import equilibrium_speed_dimensionless
    times = np.arange(0.0, PERIODS + 0.5, 1.0)
    extra = {}
    if geometry == "ring":
        extra = dict(geometry="cyclic", tau=RING_TAU,
                     length=ring_length(spacing, equilibrium_speed_dimensionless(SYSTEM["re_f"])))
    started = time.perf_counter()
    out = jitcdde_solve(N_FLYERS, times, spacing=spacing, atol=tol, rtol=tol, **extra, **SYSTEM)
    return time.perf_counter() - started, out["X"]


def main():
    parser = argparse.ArgumentParser(description="flonon_ti solver benchmark, every method and path")
    parser.add_argument("--formations", type=int, default=None, help="default 1000 (200 with --quick)")
    parser.add_argument("--jitcdde-formations", type=int, default=None, help="default 8 (4 with --quick)")
    parser.add_argument("--repeats", type=int, default=None, help="rounds; each path keeps its fastest (default 3)")
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--quick", action="store_true",
                        help="about a minute: 200 formations, 2 rounds, a ladder in steps of 10^0.2 timed once")
    args = parser.parse_args()
    formations = args.formations or (200 if args.quick else 1000)
    m_jit = args.jitcdde_formations or (4 if args.quick else 8)
    repeats = args.repeats or (2 if args.quick else 3)
    # jitcdde's tolerances: 1e-5 .. 1e-10 in steps of 10^0.1, so that the matched
    # one is at most 26% tighter than needed (about 8% in its time).
    tolerances = tuple(10.0 ** (-k / 10) for k in range(50, 101, 2 if args.quick else 1))
    ladder_repeats = 1 if args.quick else JITCDDE_REPEATS
    os.environ.setdefault("FLONON_TI_JITCDDE_CACHE", os.path.join(tempfile.gettempdir(), "flonon_ti_jitcdde"))
    os.makedirs(os.environ["FLONON_TI_JITCDDE_CACHE"], exist_ok=True)

    import flonon_ti as fl
    from flonon_ti import ensemble
    from flonon_ti.params import build_problem
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_physics import CopiedLaws

    fl.init("cpu", threads=args.threads)
    u_star = fl.theory.equilibrium_speed_dimensionless(SYSTEM["re_f"])
    s0 = spacings(formations)
    base = dict(n_flyers=N_FLYERS, t_end=PERIODS, dt=DT, save_every=1.0, spacing=s0[:, None], **SYSTEM)
    steps = int(round(PERIODS / DT))
    print(f"problem: {formations} formations x {N_FLYERS} flyers x {PERIODS:g} periods, "
          f"dt = {DT} ({steps} steps); {args.threads} threads; load average {os.getloadavg()[0]:.2f}", flush=True)

    def path_kw(method, dt, change):
        kw = {**base, "method": method, "dt": dt}
        if change == "physics":
            kw["physics"] = CopiedLaws()
        elif change == "gusts":
            kw.update(forcing=(fl.Gust(**GUST),), seed=np.arange(formations))
        elif change == "ring":
            kw.update(geometry="cyclic", length=ring_length(s0, u_star), tau=RING_TAU)
        return kw

    refs = {}
    for geometry in ("open", "ring"):
        refs[geometry] = _jitcdde_one((s0[0], REFERENCE_TOL, geometry))[1]
        # The reference checked by an independent one: RK4 at a quarter of the step.
        one = path_kw("rk4", DT / 4, "ring" if geometry == "ring" else None)
        one["spacing"] = s0[:1]
        if geometry == "ring":
            one["length"] = one["length"][:1]
        fine = fl.simulate(**one).X[0]
        print(f"reference ({geometry}): jitcdde at tol {REFERENCE_TOL:.0e}; it differs from RK4 at dt = {DT / 4} "
              f"by {position_error(fine, refs[geometry]):.1e}", flush=True)

    kernels, calls = {}, {}
    for i, (label, method, dt, change) in enumerate(PATHS):
        kw = path_kw(method, dt, change)
        physics = kw.get("physics", ensemble.DEFAULT_PHYSICS)
        kernels[i] = "lockstep" if ensemble.lockstep_applies(
            build_problem({k: v for k, v in kw.items() if k != "physics"}), physics) else "scalar"
        calls[i] = kw
        fl.simulate(**{**kw, "t_end": 0.2, "save_every": 0.2})   # compile
    best = {i: np.inf for i in calls}
    results = {}
    order = list(calls)
    for r in range(repeats):
        for i in order[r % len(order):] + order[:r % len(order)]:
            started = time.perf_counter()
            results[i] = fl.simulate(**calls[i])
            best[i] = min(best[i], time.perf_counter() - started)
    load_ours = os.getloadavg()[0]

    print("jitcdde on formation 0 (single process):", flush=True)
    ladders = {}
    for geometry in ("open", "ring"):
        ladder = []
        for tol in tolerances:
            runs = [_jitcdde_one((s0[0], tol, geometry)) for _ in range(ladder_repeats)]
            wall, x = min(runs, key=lambda r: r[0])
            ladder.append((tol, wall, position_error(x, refs[geometry])))
        ladders[geometry] = ladder
        print(f"  {geometry}: " + "; ".join(f"tol {t:.1e} {1e3 * w:.1f} ms err {e:.1e}"
                                           for t, w, e in ladder[::5 if not args.quick else 3]), flush=True)

    ctx = mp.get_context("spawn")
    matched = {}      # (geometry, tol) -> jitcdde's time per formation in 2 processes
    rows = []
    default_rate = None
    with ctx.Pool(2) as pool:
        pool.map(_jitcdde_one, [(s0[0], tolerances[0], g) for g in ("open", "ring")] * 2)   # import, load modules
        for i, (label, method, dt, change) in enumerate(PATHS):
            res = results[i]
            n_steps = int(round(PERIODS / dt))
            rate = formations * N_FLYERS * n_steps / best[i]
            default_rate = default_rate or rate
            mine = best[i] / formations
            ok = int(np.sum(res.status == "ok"))
            row = dict(label=label, dt=dt, kernel=kernels[i], rate=rate, rel=rate / default_rate, ms=1e3 * mine,
                       ok=ok, err=None, tol=None, jit_ms=None, ratio=None)
            if change != "gusts":
                geometry = "ring" if change == "ring" else "open"
                err = position_error(res.X[0], refs[geometry])
                row["err"] = err
                fit = [t for t in ladders[geometry] if t[2] <= err]
                if fit:
                    tol = max(t[0] for t in fit)
                    if (geometry, tol) not in matched:
                        per = np.inf
                        for _ in range(JITCDDE_REPEATS):
                            started = time.perf_counter()
                            pool.map(_jitcdde_one, [(s, tol, geometry) for s in s0[:m_jit]])
                            per = min(per, (time.perf_counter() - started) / m_jit)
                        matched[geometry, tol] = per
                    row.update(tol=tol, jit_err=[t[2] for t in ladders[geometry] if t[0] == tol][0],
                               jit_ms=1e3 * matched[geometry, tol], ratio=matched[geometry, tol] / mine)
            rows.append(row)
    same = all(np.array_equal(getattr(results[0], k), getattr(results[4], k), equal_nan=True) for k in ("X", "U"))

    print(f"\n{'path':<22} {'dt':>6} {'kernel':>8} {'flyer-steps/s':>13} {'vs default':>10} {'ms/formation':>12} "
          f"{'ok':>5} {'error':>9} {'jitcdde tol':>11} {'jitcdde ms':>10} {'jitcdde/ours':>12}")
    for row in rows:
        err = f"{row['err']:.2e}" if row["err"] is not None else "n/a"
        jit = (f"{row['tol']:>11.1e} {row['jit_ms']:>10.2f} {row['ratio']:>11.1f}x" if row["tol"] is not None
               else f"{'n/a':>11} {'':>10} {'':>12}")
        print(f"{row['label']:<22} {row['dt']:>6g} {row['kernel']:>8} {row['rate']:>13.3g} {row['rel']:>10.2f} "
              f"{row['ms']:>12.3f} {row['ok']:>5} {err:>9} {jit}")
    print(f"custom Physics: results bitwise {'equal to' if same else 'DIFFERENT from'} the default's; "
          "gusts: no error or jitcdde figure (a random force held over each step has no continuous reference)")
    print(f"load average while ours ran {load_ours:.2f}, at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
