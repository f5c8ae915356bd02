"""Benchmark: what a newcomer waits for the compiler, cold against warm, in one run.

Each case runs twice in fresh processes sharing one empty Taichi offline cache
(``TI_OFFLINE_CACHE_FILE_PATH`` in a temporary folder): the first run compiles
("cold"), the second loads what the first stored ("warm").  Wall time of the
whole process, Python start and imports included.

* demo: ``python -m flonon_ti.experiments.demo`` (the README's first command);
* copied physics: a 5-flyer ``simulate`` with a ``Physics`` subclass whose
  laws are the defaults written out again (``bench_physics.CopiedLaws``);
* sweep after run: ``flonon run`` of a small config, then ``flonon sweep`` of
  the same config on one worker and on two; the cache must gain no files.

Target (issue 16): cold costs at most 5 s more than warm, and the sweep adds
nothing to the cache.  Usage:

    python benchmarks/bench_compile.py
"""

import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TARGET_S = 5.0
COPIED = f"""
import sys
sys.path.insert(0, {HERE!r})
import flonon_ti as fl
from bench_physics import CopiedLaws
fl.simulate(n_flyers=5, t_end=1.0, dt=0.01, save_every=None, spacing=7 / 6, physics=CopiedLaws())
"""
CONFIG = """n_flyers = 3
t_end = 2.0
dt = 0.01
save_every = 0.5
m_star = 0.16
re_f = 1500.0
a_star = 0.375

[sweep.grid]
spacing = [1.1, 1.25, 1.4, 1.6]
"""


def timed(cmd, env, cwd):
    started = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stderr[-2000:]}")
    return time.perf_counter() - started


def cache_files(path):
    return sum(len(files) for _, _, files in os.walk(path))


def cold_and_warm(name, cmd, cwd):
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": cache}
        cold = timed(cmd, env, cwd)
        warm = timed(cmd, env, cwd)
    extra = cold - warm
    verdict = "meets" if extra <= TARGET_S else "MISSES"
    print(f"{name:15s} cold {cold:6.2f} s, warm {warm:6.2f} s: compile costs {extra:5.2f} s "
          f"({verdict} the {TARGET_S:g} s target)")
    return cold, warm


def sweep_after_run(work):
    flonon = [sys.executable, "-m", "flonon_ti.cli"]
    config = os.path.join(work, "bench.toml")
    with open(config, "w") as f:
        f.write(CONFIG)
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": cache}
        wall = timed(flonon + ["run", config, "-o", os.path.join(work, "run.h5")], env, work)
        after_run = cache_files(cache)
        print(f"flonon run      {wall:6.2f} s, cache {after_run} files")
        for workers in (1, 2):
            out = os.path.join(work, f"sweep{workers}.h5")
            wall = timed(flonon + ["sweep", config, "-o", out, "--workers", str(workers), "-q"], env, work)
            now = cache_files(cache)
            print(f"flonon sweep --workers {workers}: {wall:6.2f} s, cache {now} files "
                  f"({now - after_run:+d}; target +0)")


def main():
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as work:
        cold_and_warm("demo", [sys.executable, "-m", "flonon_ti.experiments.demo", "--out", work], work)
        cold_and_warm("copied physics", [sys.executable, "-c", COPIED], work)
        sweep_after_run(work)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
