"""Benchmark of the sweep machinery: its overhead over one simulate call, and 2 workers against 1.

Usage (from the repository root)::

    /work/venv/bin/python benchmarks/bench_sweep.py [--formations 256] [--t-end 6000]
        [--chunk-size 16] [--repeats 3] [--wait-load L] [--out DIR]

It writes ``DIR/bench.toml`` (E formations of 2 flyers, a spacing x mass grid
chosen so that every formation runs to the end: equal work per chunk) and
times, each in a fresh process on this machine:

1. ``simulate``: one ``fl.simulate`` call over the whole ensemble with one
   Taichi thread, kernels already compiled: the computation itself;
2. ``flonon run DIR/bench.toml -o DIR/run.h5 --threads 1 --quiet``: the same
   call from the command line, end to end (imports, Taichi start, writing);
3. ``flonon sweep DIR/bench.toml -o DIR/sweep1.h5 --workers 1 --quiet``: the
   sweep machinery end to end (cluster start, Taichi in the worker,
   validation, one task per chunk, journal, merge);
4. the same with ``--workers 2``.

Overhead of the sweep machinery = T3 / T1 - 1 (against the bare call) and
T3 / T2 - 1 (against the command-line run); speed-up = T3 / T4.  The
commands run ``--repeats`` times, interleaved, and each counts with its fastest
time (the machine may be shared; ``--wait-load`` also waits for a quiet
machine).  CPU seconds (all processes of a command, from ``getrusage``) are
reported beside wall times: they measure the machinery's own cost even when
other work competes for the cores.  All outputs are checked to hold the same
data, bit for bit.  The numbers go to
stdout and to ``DIR/bench_sweep.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")


def config_text(formations: int, t_end: float, chunk_size: int) -> str:
    masses = [0.12, 0.14, 0.16, 0.18, 0.2, 0.22, 0.26, 0.3]
    if formations % len(masses):
        raise SystemExit(f"--formations must be a multiple of {len(masses)}")
    spacings = np.round(np.linspace(1.15, 1.35, formations // len(masses)), 6).tolist()
    return (f"n_flyers = 2\nt_end = {t_end}\ndt = 0.01\nsave_every = 10.0\nstats_every = {t_end / 4}\n\n"
            f"[sweep]\nchunk_size = {chunk_size}\n\n[sweep.grid]\nspacing = {spacings}\nm_star = {masses}\n")


def single_call(config_path: str) -> None:
    """(Child process) time one simulate() over the whole ensemble, one thread, warm kernels."""
    import flonon_ti as fl
    from flonon_ti.config import load_config
    from flonon_ti.sweep_engine import plan_sweep
    fl.init("cpu", threads=1)
    plan = plan_sweep(load_config(config_path))
    kwargs = plan.kwargs_for(0, plan.n_formations)
    fl.simulate(**plan.kwargs_for(0, 1) | {"t_end": kwargs["dt"] * 10, "save_every": kwargs["dt"],
                                            "stats_every": kwargs["dt"]})          # compile
    started, cpu = time.perf_counter(), time.process_time()
    result = fl.simulate(**kwargs)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    np.save(config_path + ".single_X.npy", result.X)
    print(json.dumps({"seconds": seconds, "cpu_seconds": cpu, "status": sorted(set(result.status.tolist()))}))


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(argv) -> tuple[float, float, str]:
    """(wall seconds, CPU seconds of the command and all its processes, stdout)."""
    cpu = _children_cpu()
    started = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed: {done.stderr.strip()}")
    return seconds, _children_cpu() - cpu, done.stdout


def wait_for_idle(load: float | None, patience: float = 1800.0) -> float:
    """Wait (up to ``patience`` s) until the 1-minute load average is below ``load``."""
    deadline = time.monotonic() + patience
    while load is not None and os.getloadavg()[0] >= load and time.monotonic() < deadline:
        time.sleep(5)
    return os.getloadavg()[0]


def same_data(a: str, b: str) -> bool:
    import h5py
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        names = ["X", "U", "status", "event_time", "event_flyer", "n_alive", "t"]
        names += [f"stats/{k}" for k in fa["stats"]] + [f"parameters/{k}" for k in fa["parameters"]]
        return all(np.array_equal(fa[n][()], fb[n][()], equal_nan=fa[n].dtype.kind == "f") for n in names)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--formations", type=int, default=256)
    p.add_argument("--t-end", type=float, default=6000.0)
    p.add_argument("--chunk-size", type=int, default=16)
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats; the fastest of each counts")
    p.add_argument("--wait-load", type=float, default=None,
                   help="before each repeat, wait until the 1-min load average is below this")
    p.add_argument("--out", default=None, help="folder for the files (default: a temporary one)")
    p.add_argument("--single-call", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.single_call:
        single_call(args.single_call)
        return {}
    out = args.out or tempfile.mkdtemp(prefix="bench_sweep_")
    os.makedirs(out, exist_ok=True)
    cfg = os.path.join(out, "bench.toml")
    with open(cfg, "w") as f:
        f.write(config_text(args.formations, args.t_end, args.chunk_size))

    commands = {
        "simulate": [sys.executable, os.path.abspath(__file__), "--single-call", cfg],
        "run": [FLONON, "run", cfg, "-o", os.path.join(out, "run.h5"), "--threads", "1", "--quiet", "--force"],
        "sweep_1_worker": [FLONON, "sweep", cfg, "-o", os.path.join(out, "sweep1.h5"), "--workers", "1",
                           "--quiet", "--force"],
        "sweep_2_workers": [FLONON, "sweep", cfg, "-o", os.path.join(out, "sweep2.h5"), "--workers", "2",
                            "--quiet", "--force"],
    }
    # This machine may be shared: interleave the repeats and keep each command's fastest.
    times = {name: [] for name in commands}
    cpus = {name: [] for name in commands}
    chunk_sums, loads = [], []
    for _ in range(args.repeats):
        loads.append(wait_for_idle(args.wait_load))
        _, _, stdout = timed(commands["simulate"])
        single = json.loads(stdout.strip().splitlines()[-1])
        times["simulate"].append(single["seconds"])
        cpus["simulate"].append(single["cpu_seconds"])
        for name in ("run", "sweep_1_worker", "sweep_2_workers"):
            wall, cpu, _ = timed(commands[name])
            times[name].append(wall)
            cpus[name].append(cpu)
        with h5py.File(os.path.join(out, "sweep1.h5"), "r") as f:
            chunk_sums.append(float(f["sweep/chunk_seconds"][()].sum()))
            n_chunks = int(f["sweep"].attrs["n_chunks"])
    best = {name: min(values) for name, values in times.items()}
    best_cpu = {name: min(values) for name, values in cpus.items()}

    with h5py.File(os.path.join(out, "run.h5"), "r") as f:
        single_same = np.array_equal(np.load(cfg + ".single_X.npy"), f["X"][()], equal_nan=True)
    identical = single_same and all(same_data(os.path.join(out, "run.h5"), os.path.join(out, n))
                                    for n in ("sweep1.h5", "sweep2.h5"))
    report = {
        "machine_cpus": os.cpu_count(), "load_average_1min_before_each_repeat": loads,
        "formations": args.formations, "flyers": 2, "t_end": args.t_end, "dt": 0.01,
        "chunk_size": args.chunk_size, "chunks": n_chunks, "status": single["status"],
        "repeats": args.repeats, "all_times_s": times, "all_cpu_s": cpus,
        "simulate_s": best["simulate"], "run_cli_s": best["run"],
        "sweep_1_worker_s": best["sweep_1_worker"], "sweep_2_workers_s": best["sweep_2_workers"],
        "sweep_1_worker_simulate_in_chunks_s": min(chunk_sums),
        "overhead_vs_simulate": best["sweep_1_worker"] / best["simulate"] - 1.0,
        "overhead_vs_run_cli": best["sweep_1_worker"] / best["run"] - 1.0,
        "speedup_2_vs_1_workers": best["sweep_1_worker"] / best["sweep_2_workers"],
        "cpu_s": best_cpu,
        "cpu_overhead_vs_simulate": best_cpu["sweep_1_worker"] / best_cpu["simulate"] - 1.0,
        "cpu_overhead_vs_run_cli": best_cpu["sweep_1_worker"] / best_cpu["run"] - 1.0,
        "bit_for_bit_identical": bool(identical),
        "commands": {k: " ".join(v) for k, v in commands.items()},
    }
    with open(os.path.join(out, "bench_sweep.json"), "w") as f:
        json.dump(report, f, indent=2)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
