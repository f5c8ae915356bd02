"""The machine's own limit for the lockstep AB4 step: the package against hand-written AVX-512 C of the same method.

The C (``benchmarks/c_reference/lockstep_ab4.c``) is the lockstep kernel's AB4
flyer-step (``flonon_ti/lockstep.py``, ``step_group``) written by hand: eight
formations in one zmm register, the package's knot layout, its arithmetic in
its order (no fused multiply-adds, no fast-math), the walk + Halley /
Newton-after-Halley / safeguarded-Newton delay root, the steady phase, the
step-end checks; lanes leaving the common path are counted, not continued
(the package hands them to its scalar code).  The package takes the RK4 start
and writes its State at step 3 (``keep_state=True``); the C reads that State
and takes every AB4 step from there to ``t_end``.  Its final knots, past
accelerations, root intervals and uncertified knots are then compared bit for
bit with the package's own continuation of the same State
(``simulate(start=state)``).

Problem: the benchmark's (``bench_solver.py``): 2,000 open formations x 5
flyers, AB4, dt 0.01, 100 periods, M* = 0.16, Re_f = 1500, A* = 0.375, S0 =
7/6 jittered by up to 1 % per formation; no saves (the C saves nothing).
``--identical``: every formation at S0 = 7/6, as ``bench_threads.py`` runs
it (then every lane's root lies in the same knot, always).

Measured, alternating in one script, each the fastest of ``--repeats``:

* the package: the whole run from t = 0 (``simulate``'s wall time, its start
  and allocation included), its continuation from the State at step 3 (the
  C's steps), and its stepping alone: the whole run less a run of a
  hundredth of the steps (the fixed costs cancel);
* the C, built here with ``cc -O3 -march=native -fopenmp -ffp-contract=off``
  (GCC contracts into fused multiply-adds without the last flag),
  on 2 threads and 1 (OpenMP, one group of eight formations an iteration,
  ``schedule(dynamic)``), its stepping alone (``omp_get_wtime``);
* its variants (2 threads), each bitwise checked the same way:
  ``same_row``: vector loads of the upstream knots when all eight lanes' delay
  roots lie in the same knot (the share of such flyer-steps is printed);
  ``shared_phase``: one phase table for the whole ensemble, valid only because
  every formation here has the same kinematics (the knots then carry X and U
  only); ``both``; ``scalar_gather``: eight scalar loads for each upstream
  knot entry instead of ``vgatherdpd``; ``pair``: two groups a thread, their
  operations side by side (sixteen lanes, two zmm registers a value);
  ``ring_256``: a ring of the newest 256 knots instead of the package's 468
  (sized for the separation threshold's delay); ``fastest``: same_row,
  shared_phase and scalar_gather together.  shared_phase rests on a fact
  about this ensemble (the same kinematics everywhere, checked here before
  it runs); same_row is a test made at run time, which the package does not
  make; the others are code generation and layout.

Rates are flyer-steps per second: formations x 5 x steps run (the package's
whole run counts all 10,000 steps, the continuation and the C the 9,997 after
the start, the stepping alone the 9,900 between the two runs), by wall time
and per CPU-second of the process (all threads): on a busy machine the CPU
time is what the other users distort least.

Usage::

    python benchmarks/bench_machine_limit.py [--periods 100] [--formations 2000] [--repeats 3]
        [--identical] [--threads 2] [--no-variants] [--folder DIR]

Measured 2026-12-24 on the 2-core development machine while it was overloaded
(load 7-8.4), ``--repeats 3``, two runs, the fastest of the rounds (wall;
CPU-seconds of the process, all threads, in brackets):
    package whole run   5.40, 7.56 s (2.61, 2.94): 1.85e7, 1.32e7 flyer-steps/s,
                        3.84e7, 3.41e7 a CPU-second
    package stepping    (second run) 6.76 s (2.64): 1.46e7, 3.75e7 a CPU-second
    package continuation 7.41, 7.58 s (3.37, 3.15)
    C plain, 2 threads  2.48, 2.56 s (1.22, 1.27): 4.03e7, 3.91e7; 8.21e7, 7.87e7 a CPU-second
    C plain, 1 thread   2.82, 2.42 s (1.19, 1.21): 8.43e7, 8.27e7 a CPU-second
    package / C (plain, 2 threads), CPU: whole run 0.47, 0.43; stepping 0.48
    variants, CPU s: same_row 0.94, 0.98; shared_phase 1.18, 1.24; both 0.87,
        0.93; scalar_gather 1.06, 1.08; pair 1.34, 1.50; ring_256 1.19, 1.18;
        fastest 0.94, 0.89
    every variant: all 2,000 formations bitwise the package's, none off the path;
    91.5 % of follower-steps had all eight roots in one knot
With ``--identical`` (two rounds): package 2.33 CPU-s, C plain 1.19, both
0.87, fastest 0.78; package / C 0.51 (plain), 0.34 (fastest).
Wall times at that load mean little (the C on 2 threads took 0.87-1.19x its
1-thread time): compare CPU times, or rerun on a quiet machine.
benchmarks/README.md (section "The machine's own limit") has the rest.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "c_reference", "lockstep_ab4.c")
DT = 0.01
N_FLYERS = 5
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
# The C's variants: name -> preprocessor flags.
VARIANTS = {"plain": [], "same_row": ["-DSAME_ROW"], "shared_phase": ["-DSHARED_PHASE"],
            "both": ["-DSAME_ROW", "-DSHARED_PHASE"], "scalar_gather": ["-DSCALAR_GATHER"], "pair": ["-DPAIR=2"],
            "ring_256": ["-DRING=256"], "fastest": ["-DSAME_ROW", "-DSHARED_PHASE", "-DSCALAR_GATHER"]}
CFLAGS = ["-O3", "-march=native", "-fopenmp", "-ffp-contract=off", "-Wno-psabi"]
# The formation columns the C reads, in its order.
FORM_COLUMNS = ("dt", "thrust", "drag", "collision_spacing", "reference_speed", "collision_gap",
                "separation_spacing", "stall_speed")


def spacings(n_formations):
    """bench_solver.py's: S0 = 7/6 jittered by up to 1 %."""
    rng = np.random.default_rng(2024)
    return 7 / 6 * (1 + 0.01 * rng.uniform(-1, 1, n_formations))


def build(folder):
    """The C's variants, built in ``folder``: name -> binary."""
    binaries = {}
    for name, flags in VARIANTS.items():
        binary = os.path.join(folder, f"lockstep_ab4_{name}")
        subprocess.run(["cc", *CFLAGS, *flags, SOURCE, "-o", binary, "-lm"], check=True)
        binaries[name] = binary
    return binaries


def write_input(path, state):
    """The State's arrays the AB4 step reads, for the C: its formations in whole groups of eight, in lanes."""
    from flonon_ti.history import LANES, in_lanes
    from flonon_ti.params import FORMATION_COLUMNS
    from flonon_ti.stepper import COL_ALIVE, COL_FROZEN, NOT_PENDING, slopes_in_ring

    a = state.arrays
    e_all, n, length = a["hist"].shape[:3]
    groups = e_all // LANES
    e = groups * LANES
    status = a["status"][:e]
    active = ((status[:, 0] == 0) & (status[:, COL_FROZEN] == 0) & (status[:, COL_ALIVE] == n)
              & np.all(a["sep_since"][:e, 1:] == NOT_PENDING, axis=1)).astype(np.int32)
    form = state.problem["form"][:e][:, [FORMATION_COLUMNS[c] for c in FORM_COLUMNS]]
    with open(path, "wb") as f:
        np.array([e, groups, n, length, state.step, 0], dtype=np.int64).tofile(f)
        in_lanes(a["hist"][:e]).astype(np.float64).tofile(f)
        in_lanes(slopes_in_ring(a["slopes"][:e], state.step)).astype(np.float64).tofile(f)
        in_lanes(a["root_interval"][:e].astype(np.int32)).tofile(f)
        in_lanes(a["last_uncertified"][:e].astype(np.int32)).tofile(f)
        active.tofile(f)
        np.ascontiguousarray(form, dtype=np.float64).tofile(f)
        np.ascontiguousarray(state.problem["flyer"][:e], dtype=np.float64).tofile(f)
    return e, int(active.sum())


def read_output(path, e, n, length):
    """The C's final arrays, per formation."""
    from flonon_ti.history import LANES, by_formation
    from flonon_ti.stepper import SLOPE_RING

    groups = e // LANES
    raw = open(path, "rb").read()
    sizes = [(np.float64, groups * n * length * 6 * LANES), (np.float64, groups * n * SLOPE_RING * LANES),
             (np.int32, groups * n * LANES), (np.int32, groups * n * LANES), (np.int32, groups * LANES)]
    out, at = [], 0
    for dtype, count in sizes:
        out.append(np.frombuffer(raw, dtype=dtype, count=count, offset=at))
        at += count * np.dtype(dtype).itemsize
    knots, slopes, ri, lu, on_path = out
    return dict(hist=by_formation(knots.reshape(-1, LANES), e).reshape(e, n, length, 6),
                ring=by_formation(slopes.reshape(-1, LANES), e).reshape(e, n, SLOPE_RING),
                root_interval=by_formation(ri.reshape(-1, LANES), e).reshape(e, n),
                last_uncertified=by_formation(lu.reshape(-1, LANES), e).reshape(e, n),
                on_path=on_path.astype(bool))


def run_c(binary, infile, outfile, n_steps, threads):
    out = subprocess.run([binary, infile, outfile, str(n_steps), str(threads), "1"], capture_output=True,
                         text=True, check=True, env={**os.environ, "OMP_PROC_BIND": "false", "OMP_WAIT_POLICY": "passive"})
    wall, flyer_steps, off, uniform, cpu = out.stdout.split()[:5]
    return float(wall), float(cpu), int(flyer_steps), int(off), float(uniform)


def ring_of(flags):
    """The C's ring length (-DRING), or None: the package's."""
    rings = [int(f.split("=")[1]) for f in flags if f.startswith("-DRING=")]
    return rings[0] if rings else None


def compare(c_out, ref, e, flags):
    """Bitwise comparison of the C's arrays with the package's continuation: (formations that differ, the largest
    relative difference of the final X and U)."""
    from flonon_ti.stepper import slopes_from_ring

    columns = [0, 1] if "-DSHARED_PHASE" in flags else [0, 1, 2, 4, 5]   # the shared-phase C keeps no phase
    length = ref["hist"].shape[2]
    slots = np.arange(length)
    ring = ring_of(flags)
    if ring is not None:       # a shorter ring knows the newest knots only
        slots = np.arange(ref["j_newest"] - ring + 1, ref["j_newest"] + 1) % length
    hist_c, hist_p = c_out["hist"][:, :, slots][..., columns], ref["hist"][:e][:, :, slots][..., columns]
    differs = np.any((hist_c != hist_p).reshape(e, -1), axis=1)
    slopes_c = slopes_from_ring(c_out["ring"], ref["step"], 3)
    differs |= np.any((slopes_c != ref["slopes"][:e]).reshape(e, -1), axis=1)
    differs |= np.any(c_out["root_interval"][:, 1:] != ref["root_interval"][:e, 1:], axis=1)
    differs |= np.any(c_out["last_uncertified"] != ref["last_uncertified"][:e], axis=1)
    newest = ref["newest_slot"]
    x_c, x_p = c_out["hist"][:, :, newest, 0], ref["hist"][:e, :, newest, 0]
    u_c, u_p = c_out["hist"][:, :, newest, 1], ref["hist"][:e, :, newest, 1]
    # On the lanes that stayed on the path (the others stopped where the package's scalar code took over).
    on = c_out["on_path"]
    worst = max(float(np.max(np.abs(x_c - x_p)[on] / np.abs(x_p)[on], initial=0.0)),
                float(np.max(np.abs(u_c - u_p)[on] / np.abs(u_p)[on], initial=0.0)))
    return differs, worst


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--periods", type=float, default=100.0)
    parser.add_argument("--formations", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2, help="the package's threads and the C's (besides 1)")
    parser.add_argument("--no-variants", action="store_true", help="the plain C only")
    parser.add_argument("--identical", action="store_true",
                        help="every formation at S0 = 7/6 (bench_threads.py's problem) instead of the jittered S0")
    parser.add_argument("--folder", help="keep the binaries and the State file here (default: a temporary folder, removed)")
    args = parser.parse_args(argv)
    try:
        with open("/proc/cpuinfo") as f:
            flags = f.read()
    except OSError:
        flags = ""
    if not all(f" {flag}" in flags for flag in ("avx512f", "avx512vl", "avx512dq")):
        print("bench_machine_limit: the C needs AVX-512 (F, VL, DQ) and Linux's /proc/cpuinfo to say so")
        return 2

    import flonon_ti as fl
    from flonon_ti.lockstep import start_of
    from flonon_ti.stepper import METHOD_AB4
    fl.init("cpu", threads=args.threads)
    folder = args.folder or tempfile.mkdtemp(prefix="bench_machine_limit-")
    os.makedirs(folder, exist_ok=True)
    try:
        _measure(args, fl, folder, start_of(METHOD_AB4))
    finally:
        if not args.folder:
            shutil.rmtree(folder, ignore_errors=True)


def _measure(args, fl, folder, first):
    binaries = build(folder)
    if args.no_variants:
        binaries = {"plain": binaries["plain"]}
    print(f"C: cc {' '.join(CFLAGS)} ({subprocess.run(['cc', '--version'], capture_output=True, text=True).stdout.splitlines()[0]})")

    n_steps = int(round(args.periods / DT))
    spacing = np.full(args.formations, 7 / 6) if args.identical else spacings(args.formations)
    kw = dict(n_flyers=N_FLYERS, dt=DT, save_every=None, spacing=spacing[:, None], **SYSTEM)
    fl.simulate(**{**kw, "t_end": 0.2})      # compile
    state = fl.simulate(**{**kw, "t_end": first * DT}, keep_state=True).state
    assert state.step == first, state.step
    infile, outfile = os.path.join(folder, "state.bin"), os.path.join(folder, "out.bin")
    e, n_active = write_input(infile, state)
    length = state.arrays["hist"].shape[2]
    flyer = state.problem["flyer"][:e]
    same_kinematics = bool(np.all(flyer == flyer[:1]) and np.all(state.arrays["hist"][:e, :, :, 2:] ==
                                                                   state.arrays["hist"][:1, :, :, 2:]))
    if not same_kinematics:
        binaries = {k: v for k, v in binaries.items() if "-DSHARED_PHASE" not in VARIANTS[k]}
    if (e // 8) % 2:
        binaries = {k: v for k, v in binaries.items() if not {"-DGROUPS=2", "-DPAIR=2"} & set(VARIANTS[k])}
    binaries = {k: v for k, v in binaries.items() if (ring_of(VARIANTS[k]) or 0) <= length}
    c_steps = n_steps - first
    print(f"problem: {args.formations} formations x {N_FLYERS} flyers x {args.periods:g} periods, AB4, dt {DT} "
          f"({n_steps} steps; the C takes the {c_steps} after the RK4 start, {e} formations in {e // 8} groups, "
          f"{n_active} on the path at the start); history {length} knots; load {os.getloadavg()[0]:.2f}")

    # (wall, CPU) seconds, the fastest of the repeats each; CPU time is all threads' and is what a busy machine
    # distorts least (wall time there counts the other users' turns as well).
    times = {}

    def best(key, wall, cpu):
        old = times.get(key, (np.inf, np.inf))
        times[key] = (min(old[0], wall), min(old[1], cpu))

    def package(t_end=args.periods, **extra):
        started, cpu = time.perf_counter(), time.process_time()
        fl.simulate(**{**kw, "t_end": t_end}, **extra)
        return time.perf_counter() - started, time.process_time() - cpu

    # A run of a hundredth of the steps: the whole run less it is the stepping alone (the fixed costs cancel).
    short_steps = max(first + 1, n_steps // 100)

    ref = None
    results = {}
    for rep in range(args.repeats):
        this = {}
        this["package", "whole run"] = package()
        this["package", "short run"] = package(t_end=short_steps * DT)
        this["package", "continuation"] = package(start=state)
        if ref is None:
            res = fl.simulate(**{**kw, "t_end": args.periods}, start=state, keep_state=True)
            a = res.state.arrays
            j_newest = n_steps + length - 1
            ref = dict(hist=a["hist"], slopes=a["slopes"], root_interval=a["root_interval"],
                       last_uncertified=a["last_uncertified"], step=res.state.step, newest_slot=j_newest % length,
                       j_newest=j_newest)
            del res, a
        for name, binary in binaries.items():
            for threads in ((args.threads, 1) if name == "plain" else (args.threads,)):
                wall, cpu, flyer_steps, off, uniform = run_c(binary, infile, outfile, c_steps, threads)
                this[name, threads] = (wall, cpu)
                if rep == 0 and threads == args.threads:
                    c_out = read_output(outfile, e, N_FLYERS, length)
                    differs, worst = compare(c_out, ref, e, VARIANTS[name])
                    results[name] = (off, uniform, differs, worst, c_out["on_path"])
                    results["flyer_steps"] = flyer_steps
                    del c_out
        for key, value in this.items():
            best(key, *value)
        print(f"  round {rep + 1} (load {os.getloadavg()[0]:.2f}), wall (CPU) s: "
              + ", ".join(f"{k[0]} {k[1]} {v[0]:.2f} ({v[1]:.2f})" for k, v in this.items()), flush=True)

    counts = {"whole run": args.formations * N_FLYERS * n_steps, "continuation": args.formations * N_FLYERS * c_steps,
              "stepping": args.formations * N_FLYERS * (n_steps - short_steps)}
    whole, short = times[("package", "whole run")], times[("package", "short run")]
    times[("package", "stepping")] = (whole[0] - short[0], whole[1] - short[1])
    del times[("package", "short run")]
    c_flyer_steps = results["flyer_steps"]
    rate = {}
    for part, count in counts.items():
        wall, cpu = times[("package", part)]
        rate[part] = (count / wall, count / cpu)
        print(f"package {part} ({args.threads} threads): {wall:.3f} s -> {rate[part][0]:.3g} flyer-steps/s "
              f"(CPU {cpu:.3f} s -> {rate[part][1]:.3g} a CPU-second)"
              + (f" [whole run less a run of {short_steps} steps]" if part == "stepping" else ""))
    for (name, threads), (wall, cpu) in times.items():
        if name == "package":
            continue
        r = (c_flyer_steps / wall, c_flyer_steps / cpu)
        off, uniform, differs, worst, on_path = results[name]
        line = (f"C {name}, {threads} thread{'s' if threads > 1 else ''}: {wall:.3f} s -> {r[0]:.3g} flyer-steps/s "
                f"(CPU {cpu:.3f} s -> {r[1]:.3g} a CPU-second); package / C (wall, CPU): "
                + ", ".join(f"{part} {rate[part][0] / r[0]:.3f}, {rate[part][1] / r[1]:.3f}" for part in counts))
        if threads == args.threads:
            line += (f"\n    off the path {off}; formations differing from the package {int(differs.sum())} "
                     f"(of them off the path {int(np.sum(differs & ~on_path))}); largest relative difference "
                     f"of final X, U on the path {worst:.2e}")
            if "-DSAME_ROW" in VARIANTS[name]:
                line += f"; follower-steps with all eight roots in one knot {100 * uniform:.1f} %"
        print(line)
    if ("plain", 1) in times:
        print(f"C plain, 1 -> {args.threads} threads: {times[('plain', 1)][0] / times[('plain', args.threads)][0]:.2f}x "
              f"(wall)")
    print(f"load after: {os.getloadavg()[0]:.2f}")

if __name__ == "__main__":
    sys.exit(main())
