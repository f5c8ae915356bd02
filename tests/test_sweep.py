"""Sweeps: grids and draws, bit-for-bit equality with one simulate call, crash safety.

The crash tests kill real processes with SIGKILL: the `flonon sweep` client at
several moments (then `--resume`), and a worker of a real LocalCluster
mid-chunk.  Every finished file is compared, bit for bit, with one
``simulate`` call over the whole ensemble made here, in the test process (a
different process, thread count and batch than the sweep's workers).
"""

import json
import os
import signal
import subprocess
import sys
import time
import zlib

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.config import ConfigError, parse_config
from flonon_ti.params import build_problem
from flonon_ti.store import read_kinds
from flonon_ti.sweep_engine import SweepError, plan_sweep, run_sweep
import flonon_ti.sweep_engine as sweep_module  # noqa: E402

FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")
TWO_PI = 2 * np.pi

TINY = """
n_flyers = 3
t_end = 2.0
dt = 0.01
save_every = 0.1
stats_every = 1.0

[[forcing]]
type = "DC"
flyer = 2
force = 0.0

[sweep]
repeats = 2
seed = 3
chunk_size = 3

[sweep.grid]
spacing = [0.9, 1.25]
"forcing[0].force" = [0.0, 0.05]

[sweep.random]
phase = {uniform = [0.0, 6.283185307179586], flyers = [2, 3]}
amplitude_ratio = {normal = [1.0, 0.05], per = "formation"}
"""

# 24 formations in 12 chunks of ~0.3 s each: long enough to kill things mid-run.
SLOW = """
n_flyers = 3
t_end = 800.0
dt = 0.01
save_every = 0.5

[sweep]
repeats = 8
seed = 11
chunk_size = 2

[sweep.grid]
spacing = [1.0, 1.25, 1.5]

[sweep.random]
phase = {uniform = [0.0, 6.283185307179586], flyers = [2, 3]}
"""

RESULT_DATASETS = ("X", "U", "status", "event_time", "event_flyer", "n_alive")
# Per-chunk diagnostics (which process, how long) legitimately differ between runs.
DIAGNOSTICS = ("sweep/chunk_pid", "sweep/chunk_rss_bytes", "sweep/chunk_seconds", "sweep/chunk_snode_trees")


def config_file(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def file_data(path):
    """Every dataset of a file, diagnostics excluded."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return {k: v for k, v in out.items() if k not in DIAGNOSTICS}


def assert_same(a, b, label=""):
    assert a.shape == b.shape, label
    if a.dtype.kind == "f":
        assert np.array_equal(a, b, equal_nan=True), label
    else:
        assert np.array_equal(a, b), label


def assert_file_equals_result(path, ref):
    """The file's data equal those of a Result, bit for bit."""
    with h5py.File(path, "r") as f:
        assert_same(f["t"][()], ref.t, "t")
        for name in RESULT_DATASETS:
            value = read_kinds(f[name]) if name == "status" else f[name][()]
            assert_same(np.asarray(value), np.asarray(getattr(ref, name)), name)
        for name, value in ref.stats.items():
            assert_same(f["stats"][name][()], value, f"stats/{name}")
        for name, value in ref.parameters.items():
            assert_same(f["parameters"][name][()], np.asarray(value), f"parameters/{name}")  # seeds: exact


def reference(text):
    """One simulate call over the whole ensemble, in this process."""
    plan = plan_sweep(parse_config(text))
    return plan, fl.simulate(**plan.kwargs_for(0, plan.n_formations))


@pytest.fixture(scope="module")
def slow_reference():
    return reference(SLOW)


# ----------------------------------------------------------------- the plan

def test_grid_is_full_factorial_first_key_slowest_repeats_innermost():
    plan = plan_sweep(parse_config(TINY))
    assert plan.n_formations == 2 * 2 * 2 and plan.n_chunks == 3
    assert [plan.chunk(i) for i in range(3)] == [(0, 3), (3, 6), (6, 8)]
    kw = plan.kwargs_for(0, 8)
    assert kw["spacing"].tolist() == [[0.9]] * 4 + [[1.25]] * 4      # (E, 1): one spacing per formation
    assert kw["forcing"][0].force.tolist() == [0.0, 0.0, 0.05, 0.05] * 2
    assert plan.repeat.tolist() == [0, 1] * 4 and plan.point.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    # A slice is the same formations as the whole (no chunk-dependent values).
    part = plan.kwargs_for(3, 6)
    assert part["spacing"].tolist() == kw["spacing"][3:6].tolist()
    assert np.array_equal(part["phase"], kw["phase"][3:6])


def test_random_draws_are_per_formation_and_do_not_depend_on_chunking():
    plan = plan_sweep(parse_config(TINY))
    other = plan_sweep(parse_config(TINY.replace("chunk_size = 3", "chunk_size = 1")))
    assert np.array_equal(plan.draws["phase"], other.draws["phase"])
    # The documented stream: SeedSequence(seed, spawn_key=(formation, crc32(key))).
    for i in (0, 5, 7):
        rng = np.random.default_rng(np.random.SeedSequence(3, spawn_key=(i, zlib.crc32(b"phase"))))
        assert np.array_equal(plan.draws["phase"][i, 1:], rng.uniform(0.0, TWO_PI, 2))
    assert np.all(plan.draws["phase"][:, 0] == 0.0)                 # the leader keeps phase 0
    assert len(np.unique(plan.draws["phase"][:, 1])) == 8           # repeats differ
    assert plan.draws["amplitude_ratio"].shape == (8,)
    assert plan.kwargs_for(0, 8)["amplitude_ratio"].shape == (8, 1)  # one ratio for all flyers
    # Another key's draws are independent of this one's presence; another seed differs.
    alone = plan_sweep(parse_config(TINY.replace('amplitude_ratio = {normal = [1.0, 0.05], per = "formation"}', "")))
    assert np.array_equal(alone.draws["phase"], plan.draws["phase"])
    reseeded = plan_sweep(parse_config(TINY.replace("seed = 3", "seed = 4")))
    assert not np.any(reseeded.draws["phase"][:, 1:] == plan.draws["phase"][:, 1:])


def test_sweep_rejects_ensemble_axes_at_the_top_level():
    with pytest.raises(ConfigError, match="m_star.*one formation"):
        plan_sweep(parse_config("m_star = [0.1, 0.2]\n[sweep]\nrepeats = 2\n"))
    with pytest.raises(ConfigError, match=r"sweep.grid.m_star.*must be > 0"):
        plan_sweep(parse_config("[sweep.grid]\nm_star = [0.1, -0.2]\n")).validate()


# ----------------------------------------------------------------- bit for bit

def test_chunked_sweep_equals_one_simulate_call_bit_for_bit(tmp_path):
    out = str(tmp_path / "s.h5")
    plan, ref = reference(TINY)
    report = run_sweep(parse_config(TINY), out, workers=0, quiet=True)
    assert report["computed"] == 3
    assert_file_equals_result(out, ref)
    back = fl.load(out)
    assert np.array_equal(back.X, ref.X, equal_nan=True) and list(back.status) == list(ref.status)
    with h5py.File(out, "r") as f:
        assert f.attrs["kind"] == "sweep" and f.attrs["config_toml"] == TINY
        assert f["sweep/done"][()].tolist() == [1, 1, 1]
        assert np.array_equal(f["sweep/random/phase"][()], plan.draws["phase"])
        assert json.loads(f["sweep"].attrs["grid_keys"]) == ["spacing", "forcing[0].force"]
        assert f["sweep/grid/forcing[0].force"][()].tolist() == [0.0, 0.0, 0.05, 0.05] * 2
    assert not os.path.exists(out + ".parts")                     # the journal is gone


def test_existing_output_needs_resume_or_force(tmp_path):
    out = str(tmp_path / "s.h5")
    config = parse_config(TINY)
    run_sweep(config, out, workers=0, quiet=True)
    with pytest.raises(ConfigError, match="exists.*--resume.*--force"):
        run_sweep(config, out, workers=0, quiet=True)
    assert run_sweep(config, out, resume=True, workers=0, quiet=True)["computed"] == 0
    changed = parse_config(TINY.replace("seed = 3", "seed = 5"))
    with pytest.raises(ConfigError, match="not this configuration"):
        run_sweep(changed, out, resume=True, workers=0, quiet=True)
    assert run_sweep(changed, out, force=True, workers=0, quiet=True)["computed"] == 3


def test_resume_recovers_from_a_corrupt_journal_file_and_stale_temporaries(tmp_path, monkeypatch):
    out = str(tmp_path / "s.h5")
    config = parse_config(TINY)
    _, ref = reference(TINY)

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "_merge", killed)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, out, workers=0, quiet=True)
    monkeypatch.undo()
    parts = out + ".parts"
    assert sorted(os.listdir(parts)) == ["chunk-0000000.npz", "chunk-0000001.npz", "chunk-0000002.npz",
                                         "plan.json"]
    assert not os.path.exists(out + ".lock")                          # released, and removed
    with pytest.raises(ConfigError, match="interrupted sweep"):
        run_sweep(config, out, workers=0, quiet=True)
    with open(os.path.join(parts, "chunk-0000001.npz"), "wb") as f:
        f.write(b"not a zip file")                                   # e.g. a disk error
    stale = [os.path.join(parts, "chunk-0000002.npz.tmp-99999"), out + ".tmp-99999"]
    for path in stale:
        with open(path, "wb") as f:
            f.write(b"half a file")
    with pytest.raises(SweepError, match="chunk 1.*--resume"):
        run_sweep(config, out, resume=True, workers=0, quiet=True)
    assert not any(os.path.exists(p) for p in stale)
    report = run_sweep(config, out, resume=True, workers=0, quiet=True)
    assert report["computed"] == 1
    assert_file_equals_result(out, ref)


# ----------------------------------------------------------------- crashes

def _wait_until(condition, proc, timeout=120.0):
    """Poll ``condition()`` until true (True) or until ``proc`` exits (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.0005)
    raise AssertionError("timed out")


def _journal_pids(parts):
    pids = {}
    for name in os.listdir(parts):
        if name.startswith("chunk-") and name.endswith(".npz"):
            with np.load(os.path.join(parts, name)) as z:
                pids[int(name[6:13])] = json.loads(str(z["meta"]))["worker_pid"]
    return pids


def _temporaries(out):
    folder, base = os.path.split(out)
    names = os.listdir(folder)
    found = [n for n in names if n.startswith(base + ".tmp-")]
    if base + ".parts" in names:
        found += [n for n in os.listdir(out + ".parts") if ".tmp-" in n]
    return found


def test_sweep_killed_at_several_moments_resumes_bit_for_bit(tmp_path, slow_reference):
    plan, ref = slow_reference
    cfg = config_file(tmp_path, SLOW)
    out = str(tmp_path / "killed.h5")
    parts = out + ".parts"

    def chunks_done():
        return len(_journal_pids(parts)) if os.path.isdir(parts) else 0

    moments = [
        ("during start-up", lambda: True, 0.5),
        ("after 3 chunks", lambda: chunks_done() >= 3, 0.0),
        ("while a file is being written", lambda: bool(_temporaries(out)), 0.0),
        ("during the merge", lambda: any(n.startswith("killed.h5.tmp-") for n in os.listdir(tmp_path)), 0.0),
    ]
    landed, before = [], {}
    for label, condition, delay in moments:
        if os.path.exists(out):
            break                                          # finished before this moment came
        argv = [FLONON, "sweep", cfg, "-o", out, "--workers", "1", "--quiet"]
        if os.path.exists(parts):
            argv.append("--resume")
        with open(tmp_path / "stderr.txt", "w+") as stderr:
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=stderr)
            if _wait_until(condition, proc):
                time.sleep(delay)
                proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=60)
            stderr.seek(0)
            message = stderr.read()
        if proc.returncode == -signal.SIGKILL:
            landed.append(label)
            if os.path.exists(out):                       # killed just after the merge's rename:
                with h5py.File(out, "r") as f:            # OUT.h5 is then complete, never partial
                    assert f["sweep/done"][()].all()
            if label == "after 3 chunks":
                before = _journal_pids(parts)
        else:
            assert proc.returncode == 0, message
    print("killed:", landed)
    assert "during start-up" in landed and "after 3 chunks" in landed, landed
    assert len(before) >= 3
    done = subprocess.run([FLONON, "sweep", cfg, "-o", out, "--resume", "--quiet"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert_file_equals_result(out, ref)
    with h5py.File(out, "r") as f:
        pids = f["sweep/chunk_pid"][()]
        assert f["sweep/done"][()].all()
    # --resume recomputed nothing that had finished: those chunks keep the first run's worker.
    assert all(pids[i] == pid for i, pid in before.items())
    assert not os.path.exists(parts)


def test_killed_worker_chunk_is_retried_and_nothing_is_lost(tmp_path, slow_reference):
    from distributed import Client, LocalCluster
    plan, ref = slow_reference
    cfg = config_file(tmp_path, SLOW)
    out = str(tmp_path / "worker.h5")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        stderr = open(tmp_path / "stderr.txt", "w+")
        proc = subprocess.Popen([FLONON, "sweep", cfg, "-o", out, "--scheduler", cluster.scheduler_address,
                                 "--quiet"], stdout=subprocess.DEVNULL, stderr=stderr)

        def message():
            stderr.seek(0)
            return stderr.read()

        def executing(dask_worker):
            return [str(ts.key) for ts in dask_worker.state.executing]

        busy = {}
        deadline = time.monotonic() + 120
        while not busy and time.monotonic() < deadline:
            assert proc.poll() is None, message()
            busy = {a: k for a, k in client.run(executing).items() if any("flonon-chunk" in x for x in k)}
            time.sleep(0.02)
        address, keys = next(iter(busy.items()))
        victim = client.run(os.getpid, workers=[address])[address]
        chunk = int(keys[0].rsplit("-", 1)[1])
        time.sleep(0.1)
        os.kill(victim, signal.SIGKILL)                     # mid-chunk
        assert proc.wait(timeout=180) == 0, message()
        stderr.close()
    assert_file_equals_result(out, ref)
    with h5py.File(out, "r") as f:
        pids = f["sweep/chunk_pid"][()]
    assert victim not in pids                               # its chunk was recomputed elsewhere
    assert pids[chunk] != victim


def test_2000_chunks_in_one_worker_process_neither_leak_nor_grow_snode_trees(tmp_path):
    # A long history buffer (separation_spacing = 40: ~4600 knots per flyer)
    # makes any per-chunk leak of the solver's device arrays visible.
    text = """
n_flyers = 2
t_end = 0.05
dt = 0.01
save_every = "none"
separation_spacing = 40.0
[sweep]
chunk_size = 1
repeats = 2000
"""
    config = parse_config(text)
    plan = plan_sweep(config)
    buffers = build_problem(plan.kwargs_for(0, 1)).memory_bytes()      # device bytes of one chunk
    out = str(tmp_path / "long.h5")
    report = run_sweep(config, out, workers=1, quiet=True)
    assert report["n_chunks"] == 2000 and report["status"] == {"ok": 2000}
    with h5py.File(out, "r") as f:
        pid = f["sweep/chunk_pid"][()]
        rss = f["sweep/chunk_rss_bytes"][()]
        trees = f["sweep/chunk_snode_trees"][()]
    assert len(set(pid)) == 1                               # one worker process ran all 2000
    assert trees.max() == trees[0] and trees.max() < 512    # ndarrays only: no SNode tree per chunk
    growth = np.median(rss[-100:]) - np.median(rss[100:200])
    leak_if_any = 1800 * buffers                            # what keeping each chunk's buffers would cost
    assert leak_if_any > 300e6
    assert growth < 32e6, f"worker memory grew by {growth / 1e6:.1f} MB over 1800 chunks"


def test_a_sweep_being_written_by_another_process_is_left_alone(tmp_path):
    from flonon_ti.journal import Journal
    out = str(tmp_path / "s.h5")
    other = Journal(out)
    other.lock()                                  # as a running `flonon sweep` holds it
    try:
        with pytest.raises(ConfigError, match="another process is writing"):
            run_sweep(parse_config(TINY), out, resume=True, workers=0, quiet=True)
    finally:
        other.unlock()
    assert run_sweep(parse_config(TINY), out, resume=True, workers=0, quiet=True)["computed"] == 3


# ----------------------------------------------------------------- cluster faults in one line

DIE_AT_START = "import os\nos._exit(3)\n"
DIE_AT_EACH_TASK = '''
import os
from distributed.diagnostics.plugin import WorkerPlugin


class Die(WorkerPlugin):
    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and "flonon-chunk" in str(key):
            os._exit(9)                  # the worker process dies with its chunk, every time


async def dask_setup(worker):
    await worker.plugin_add(Die(), name="die")
'''
FOUR_CHUNKS = "n_flyers = 2\nt_end = 1.0\n[sweep]\nchunk_size = 1\n[sweep.grid]\nspacing = [1.0, 1.1, 1.2, 1.3]\n"


@pytest.mark.parametrize("preload,words", [
    (DIE_AT_START, "the local cluster of 2 worker process(es) could not start"),
    (DIE_AT_EACH_TASK, "every worker that ran it died (KilledWorker"),
])
def test_lost_workers_are_one_line_with_the_resume_command(tmp_path, preload, words):
    (tmp_path / "preload.py").write_text(preload)
    cfg, out = tmp_path / "s.toml", tmp_path / "s.h5"
    cfg.write_text(FOUR_CHUNKS)
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__PRELOAD": json.dumps([str(tmp_path / "preload.py")]),
           "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    proc = subprocess.run([FLONON, "sweep", str(cfg), "-o", str(out), "--workers", "2", "--quiet"],
                          capture_output=True, text=True, env=env, timeout=300)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, proc.stderr[-3000:]
    assert words in lines[0] and f"finish with: flonon sweep {cfg} -o {out} --resume" in lines[0], lines[0]
    assert "Traceback" not in proc.stderr and "distributed." not in proc.stderr
    assert not out.exists() and not os.path.exists(str(out) + ".parts")      # nothing finished, nothing kept


def test_the_local_cluster_serves_no_dashboard():
    import urllib.error
    import urllib.request
    cluster, client = sweep_module._start_local_cluster(1)
    try:
        link = cluster.dashboard_link
        assert link.startswith("http://127.0.0.1:")                           # this machine only, a free port
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(link, timeout=10)
        assert info.value.code == 404
    finally:
        client.close()
        cluster.close()
