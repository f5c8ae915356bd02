"""What survives a second writer, a code change, a corrupted file, a huge call, a full disk and Ctrl-C.

Real processes and real files: `flonon` is started as a subprocess where the
guarantee is about processes (locks, resume across code, Ctrl-C); a disk-full
merge is a small tmpfs where one can be mounted, else an OSError(ENOSPC)
raised at the write call.
"""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import cli
from flonon_ti.journal import LockedError, OutputLock
from flonon_ti.store import code_fingerprint

FLONON = [sys.executable, "-m", "flonon_ti.cli"]
PKG = os.path.dirname(os.path.abspath(fl.__file__))

PAIR = "n_flyers = 2\nt_end = 2.0\ndt = 0.01\nsave_every = 0.1\n"
LONG_RUN = "n_flyers = 2\nt_end = 200000.0\ndt = 0.01\nsave_every = \"none\"\n"
TINY = """n_flyers = 2
t_end = 1.0
dt = 0.01
save_every = 0.1

[sweep]
chunk_size = 1

[sweep.grid]
spacing = [1.0, 1.25, 1.5]
"""
# 12 chunks of ~0.3 s: long enough to stop a sweep in the middle.
SLOW = """n_flyers = 2
t_end = 800.0
dt = 0.01
save_every = 0.5

[sweep]
chunk_size = 1

[sweep.grid]
spacing = [1.0, 1.05, 1.1, 1.15, 1.2, 1.25, 1.3, 1.35, 1.4, 1.45, 1.5, 1.55]
"""


def write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def run(*argv, env=None, timeout=300, cwd=None):
    return subprocess.run(FLONON + [str(a) for a in argv], capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=cwd)


def one_line_error(proc, *words):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("flonon: error:"), proc.stderr[-3000:]
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def wait_for(condition, proc, timeout=180.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        time.sleep(0.01)
    raise AssertionError("timed out")


def chunk_files(out):
    parts = out + ".parts"
    return sorted(n for n in os.listdir(parts) if n.endswith(".npz")) if os.path.isdir(parts) else []


# ----------------------------------------------------------------- (1) one lock for every writer

def test_run_sweep_and_to_hdf5_on_one_output_refuse_each_other(tmp_path):
    out = str(tmp_path / "out.h5")
    long_run = subprocess.Popen(FLONON + ["run", write(tmp_path, LONG_RUN, "long.toml"), "-o", out, "--quiet"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: os.path.exists(out + ".lock"), long_run)
        one_line_error(run("sweep", write(tmp_path, TINY, "s.toml"), "-o", out, "--workers", "0", "--quiet"),
                       "another process is writing")
        one_line_error(run("run", write(tmp_path, PAIR), "-o", out, "--force", "--quiet"),
                       "another process is writing")
        with pytest.raises(LockedError):
            fl.simulate(n_flyers=2, t_end=0.1).to_hdf5(out, overwrite=False)
    finally:
        long_run.kill()
        long_run.wait()
    assert not os.path.exists(out)                      # the killed run left nothing under the name
    # The reverse order: a sweep holds the output; a run is refused.  Its chunks
    # take seconds each (2 flyers x 10^5 periods), so it still holds the output
    # while the refused run's process starts, however fast the kernel.
    longer = SLOW.replace("t_end = 800.0", "t_end = 100000.0")
    sweep = subprocess.Popen(FLONON + ["sweep", write(tmp_path, longer, "slow.toml"), "-o", out, "--workers", "0",
                                       "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len(chunk_files(out)) >= 1, sweep)
        one_line_error(run("run", write(tmp_path, PAIR), "-o", out, "--force", "--quiet"),
                       "another process is writing")
    finally:
        sweep.kill()
        sweep.wait()
    # An existing file is never replaced without --force, by any writer.
    first = str(tmp_path / "first.h5")
    assert run("run", write(tmp_path, PAIR), "-o", first, "--quiet").returncode == 0
    before = open(first, "rb").read()
    one_line_error(run("run", write(tmp_path, PAIR), "-o", first, "--quiet"), "exists", "--force")
    with pytest.raises(FileExistsError):
        fl.simulate(n_flyers=2, t_end=0.1).to_hdf5(first, overwrite=False)
    assert open(first, "rb").read() == before


# ----------------------------------------------------------------- (2) resume across a code change

def test_resume_refuses_chunks_computed_by_other_code(tmp_path):
    copy = tmp_path / "pkg" / "flonon_ti"
    shutil.copytree(PKG, copy, ignore=shutil.ignore_patterns("__pycache__", "continuum", "experiments"))
    env = {**os.environ, "PYTHONPATH": str(copy.parent)}
    cfg, out = write(tmp_path, SLOW), str(tmp_path / "s.h5")
    # Run from tmp_path: `python -m` puts the working folder first on sys.path.
    proc = subprocess.Popen(FLONON + ["sweep", cfg, "-o", out, "--workers", "0", "--quiet"], env=env,
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: len(chunk_files(out)) >= 1, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with open(out + ".parts/plan.json") as f:
        assert json.load(f)["code"] == code_fingerprint()      # the copy is this code, byte for byte
    assert "Result" in (copy / "result.py").read_text()
    table = copy / "parameters.py"            # where the default lives (params re-exports it)
    text = table.read_text()
    assert "DEFAULT_SEPARATION_SPACING = 4.0" in text
    table.write_text(text.replace("DEFAULT_SEPARATION_SPACING = 4.0", "DEFAULT_SEPARATION_SPACING = 4.5"))
    line = one_line_error(run("sweep", cfg, "-o", out, "--resume", "--workers", "0", "--quiet", env=env, cwd=tmp_path),
                          "other flonon_ti code", "--force")
    assert code_fingerprint()[:12] in line
    assert chunk_files(out)                                    # nothing was thrown away
    done = run("sweep", cfg, "-o", out, "--force", "--workers", "0", "--quiet", env=env, timeout=600,
               cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    with h5py.File(out, "r") as f:
        assert f.attrs["code_sha256"] != code_fingerprint()   # made by the edited copy, and says so


# ----------------------------------------------------------------- (3) corruption is detected

@pytest.fixture(scope="module")
def good_file(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("files") / "good.h5")
    fl.simulate(n_flyers=2, t_end=1.0, save_every=0.1, stats_every=0.5).to_hdf5(path)
    return path


def _copy(good_file, tmp_path, name):
    path = str(tmp_path / name)
    shutil.copy(good_file, path)
    return path


def _flip_a_bit(path, name):
    with h5py.File(path, "r") as f:
        offset = f[name].id.get_chunk_info(0).byte_offset
    with open(path, "r+b") as f:
        f.seek(offset + 3)
        byte = f.read(1)[0]
        f.seek(offset + 3)
        f.write(bytes([byte ^ 0x10]))


def test_every_code_path_refuses_a_malformed_file_with_one_line_naming_file_and_dataset(good_file, tmp_path):
    with h5py.File(good_file, "r") as f:
        assert f.attrs["code_sha256"] == code_fingerprint()
        assert all(f[n].fletcher32 for n in ("t", "X", "U", "event_time", "stats/t", "stats/S_mean"))
    cases = {}
    cases["t"] = _copy(good_file, tmp_path, "bit_t.h5")
    _flip_a_bit(cases["t"], "t")
    cases["X"] = _copy(good_file, tmp_path, "bit_x.h5")
    _flip_a_bit(cases["X"], "X")
    mismatch = cases["t "] = _copy(good_file, tmp_path, "mismatch.h5")
    with h5py.File(mismatch, "r+") as f:
        n = f["t"].shape[0]
        del f["t"]
        f.create_dataset("t", data=np.arange(n + 1.0))
    missing = cases["attribute 'units'"] = _copy(good_file, tmp_path, "noattr.h5")
    with h5py.File(missing, "r+") as f:
        del f.attrs["units"]
    numbers = cases["status"] = _copy(good_file, tmp_path, "intstatus.h5")
    with h5py.File(numbers, "r+") as f:
        del f["status"]
        f.create_dataset("status", data=np.zeros(1, dtype=np.int64))
    external = cases["/event_time"] = _copy(good_file, tmp_path, "external.h5")
    (tmp_path / "elsewhere.bin").write_bytes(np.full(1, 7.0).tobytes())
    with h5py.File(external, "r+") as f:
        del f["event_time"]
        f.create_dataset("event_time", shape=(1,), dtype="f8", external=[(str(tmp_path / "elsewhere.bin"), 0, 8)])
    for where, path in cases.items():
        with pytest.raises(ValueError) as info:
            fl.load(path)
        message = str(info.value)
        assert "\n" not in message and path in message and where.strip() in message, (where, message)
        assert "external" in message or where != "/event_time"
    fl.load(good_file)                                                  # the intact file reads
    proc = run("info", cases["X"])
    one_line_error(proc, cases["X"], "/X", "checksum")
    assert run("info", good_file).returncode == 0


# ----------------------------------------------------------------- (4) memory, from the shapes

@pytest.mark.parametrize("kw,keyword", [
    (dict(m_star=np.full(10**5, 0.16)), "save_every"),
    (dict(t_end=1e12), "save_every"),
    (dict(m_star=np.full(10**7, 0.16), save_every=None), "split the ensemble"),
])
def test_a_call_too_big_for_the_machine_is_refused_at_once(kw, keyword):
    started = time.perf_counter()
    with pytest.raises(ValueError) as info:
        fl.simulate(**kw)
    assert time.perf_counter() - started < 1.0
    message = str(info.value)
    assert "\n" not in message and "GiB" in message and "this machine has" in message and keyword in message


def test_estimate_memory_counts_every_allocation_from_the_shapes():
    est = fl.estimate_memory(n_flyers=3, t_end=1.0, save_every=0.1, stats_every=0.5)
    saves = 11 * 3 * 2 * 8                    # nt x N x (X, U) x float64, one formation
    stats = 2 * 3 * 8 * 8                     # nw x N x 8 statistics x float64
    assert est["saves"] == 4 * saves and est["statistics"] == 4 * stats    # device + 3 host copies
    assert est["exact"] and est["history_length"] == fl.params.build_problem(
        dict(n_flyers=3, t_end=1.0, save_every=0.1, stats_every=0.5)).history_length
    assert est["history"] == 3 * 6 * 8 * est["history_length"]   # knots of X, U, theta, rate, cos, sin
    assert est["total"] == sum(est[k] for k in ("history", "state", "saves", "statistics", "host_copies",
                                                "inputs", "hdf5_write"))
    big = fl.estimate_memory(m_star=np.full(10**5, 0.16))             # returns, does not refuse
    assert big["saves"] == 4 * 10**5 * 6001 * 2 * 2 * 8 and big["total"] > 30 * 2**30


# ----------------------------------------------------------------- (5) errors before the work

def test_an_output_that_cannot_be_written_is_refused_before_any_compute(tmp_path):
    cfg = write(tmp_path, PAIR)
    one_line_error(run("run", cfg, "-o", tmp_path / "no" / "such" / "x.h5", "--quiet"), "does not exist")
    folder = tmp_path / "dir.h5"
    folder.mkdir()
    for command in (["run", cfg], ["sweep", write(tmp_path, TINY, "s.toml"), "--workers", "0"]):
        one_line_error(run(*command, "-o", folder, "--force", "--quiet"), "is a folder")
    assert sorted(os.listdir(tmp_path)) == ["c.toml", "dir.h5", "s.toml"]       # no DIR.tmp-*
    if os.geteuid() != 0:                                   # root writes anywhere
        locked = tmp_path / "ro"
        locked.mkdir()
        locked.chmod(0o555)
        one_line_error(run("run", cfg, "-o", locked / "x.h5", "--quiet"), "not writable")


def _small_fs(tmp_path):
    mount = tmp_path / "small"
    mount.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)],
                        capture_output=True).returncode == 0
    return mount if ok else None


def test_disk_full_keeps_finished_chunks_and_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    small = _small_fs(tmp_path)
    if small is not None:                   # a real small disk: refused before anything is computed
        try:
            big = "n_flyers = 8\nt_end = 100.0\ndt = 0.01\nsave_every = 0.01\n"
            one_line_error(run("run", write(tmp_path, big, "big.toml"), "-o", small / "x.h5", "--quiet"),
                           "262 KB free")
            assert os.listdir(small) == []
        finally:
            subprocess.run(["umount", str(small)])
    # The disk fills during the merge: OSError(ENOSPC) at the write call.
    from flonon_ti.store import EnsembleWriter
    cfg, out = write(tmp_path, TINY, "s.toml"), str(tmp_path / "s.h5")
    real_write = EnsembleWriter.write

    def full(self, start, result):
        if start == 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(self, start, result)

    monkeypatch.setattr(EnsembleWriter, "write", full)
    status = cli.main(["sweep", cfg, "-o", out, "--workers", "0", "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "No space left on device" in err and "--resume" in err
    assert chunk_files(out) == ["chunk-0000000.npz", "chunk-0000001.npz", "chunk-0000002.npz"]
    assert not [n for n in os.listdir(tmp_path) if ".tmp-" in n] and not os.path.exists(out)
    monkeypatch.undo()
    assert cli.main(["sweep", cfg, "-o", out, "--resume", "--workers", "0", "--quiet"]) == 0
    assert fl.load(out).n_formations == 3


def test_a_failed_scheduler_leaves_nothing_that_blocks_the_next_run(tmp_path):
    cfg, out = write(tmp_path, TINY, "s.toml"), str(tmp_path / "s.h5")
    one_line_error(run("sweep", cfg, "-o", out, "--scheduler", str(tmp_path / "gone.json"), "--quiet"),
                   "--scheduler")
    assert not os.path.exists(out + ".parts") and not os.path.exists(out + ".lock")
    done = run("sweep", cfg, "-o", out, "--workers", "0", "--quiet")
    assert done.returncode == 0, done.stderr


def _ctrl_c_reaches_python():
    # A background job of a non-interactive shell starts with SIGINT ignored, and its children inherit
    # that; the sweep then (rightly) carries on through a Ctrl-C.  The test delivers Ctrl-C as a
    # terminal would, however the test run itself was started.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_on_a_sweep_prints_the_resume_command_and_no_traceback(tmp_path):
    cfg, out = write(tmp_path, SLOW), str(tmp_path / "s.h5")
    proc = subprocess.Popen(FLONON + ["sweep", cfg, "-o", out, "--workers", "1", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_ctrl_c_reaches_python)
    wait_for(lambda: len(chunk_files(out)) >= 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err and "CommClosedError" not in err, err[-3000:]
    assert f"flonon sweep {cfg} -o {out} --resume" in err and "chunks are kept" in err


# ----------------------------------------------------------------- (7) which physics made a file

def test_info_names_the_physics_a_file_was_made_with(good_file, tmp_path):
    proc = run("info", good_file)
    assert "physics: the built-in laws (fl.Physics)" in proc.stdout
    named = _copy(good_file, tmp_path, "named.h5")
    record = {"physics": "laws.py:Damped", "class": "Damped", "path": "/x/laws.py", "module": None,
              "args": {"gain": 0.5}, "sha256": "ab" * 32}
    with h5py.File(named, "r+") as f:
        f.attrs["physics"] = json.dumps(record)
    one_line_error(run("info", named), "attrs_sha256")          # an edited attribute: refused ...
    with h5py.File(named, "r+") as f:
        fl.store.seal(f)                                         # ... until the file is sealed again
    assert "physics: laws.py:Damped (class Damped(gain=0.5) from /x/laws.py" in run("info", named).stdout


# ----------------------------------------------------------------- (8) a killed reproduce completes

SLOW_PLOT_EXPERIMENT = '''
import os, time
import flonon_ti as fl
from flonon_ti.experiments import _common as C
def run(path, quick=False):
    with C.output_file(path, experiment="slowplot", figure="-", quick=quick, parameters={}, description="x") as f:
        C.put_result(f.create_group("r"), fl.simulate(n_flyers=2, t_end=0.5, save_every=0.1))
def plot(h5_path, png_path):
    while os.path.exists(os.environ["HOLD"]):         # killed here, after NAME.h5 is in place
        time.sleep(0.05)
    fl.load(h5_path)
    open(png_path, "wb").write(b"png")
def headline(h5_path):
    return {"n_formations": float(fl.load(h5_path).n_formations)}
'''
REPRODUCE = """
import sys
sys.path.insert(0, sys.argv[1])
from flonon_ti.experiments import registry
registry.EXPERIMENTS = {"slowplot": registry.Experiment("slowplot_experiment", "slow plot", 1, 1)}
from flonon_ti.cli import main
sys.exit(main(["reproduce", "slowplot", "--quick", "-o", sys.argv[2], "--quiet"]))
"""


def test_a_reproduce_killed_before_its_figure_completes_on_a_plain_rerun(tmp_path):
    (tmp_path / "slowplot_experiment.py").write_text(SLOW_PLOT_EXPERIMENT)
    hold, folder = tmp_path / "hold", tmp_path / "figs"
    hold.write_text("")
    env = {**os.environ, "HOLD": str(hold)}
    argv = [sys.executable, "-c", REPRODUCE, str(tmp_path), str(folder)]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: (folder / "slowplot.h5").exists(), proc)
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    h5 = (folder / "slowplot.h5").read_bytes()
    assert sorted(os.listdir(folder)) == ["slowplot.h5", "slowplot.h5.lock"]     # no figure, no JSON
    hold.unlink()
    again = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert sorted(os.listdir(folder)) == ["slowplot.h5", "slowplot.json", "slowplot.png"]
    assert (folder / "slowplot.h5").read_bytes() == h5                            # drawn from, not recomputed
    assert json.loads((folder / "slowplot.json").read_text())["n_formations"] == 1.0
    refused = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    one_line_error(refused, "exists", "--force")                                 # complete: not replaced


def test_to_hdf5_during_a_sweep_of_the_same_path_is_refused(tmp_path):
    out = str(tmp_path / "s.h5")
    longer = SLOW.replace("t_end = 800.0", "t_end = 100000.0")
    sweep = subprocess.Popen(FLONON + ["sweep", write(tmp_path, longer, "slow.toml"), "-o", out, "--workers", "0",
                                       "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: os.path.exists(out + ".parts"), sweep)
        res = fl.simulate(n_flyers=2, t_end=0.1)
        with pytest.raises(LockedError, match="another process is writing"):
            res.to_hdf5(out)                                   # the default overwrite=True too
        assert not os.path.exists(out) and not [n for n in os.listdir(tmp_path) if ".tmp-" in n]
    finally:
        sweep.kill()
        sweep.wait()


# ----------------------------------------------------------------- (9) what the process may really use

def test_the_memory_limit_is_the_smallest_of_available_cgroup_and_batch_job(tmp_path):
    from flonon_ti.resources import memory_limit
    proc, cgroup = tmp_path / "proc", tmp_path / "cgroup"
    (proc / "self").mkdir(parents=True)
    (proc / "meminfo").write_text("MemTotal:       16000000 kB\nMemAvailable:    8000000 kB\n")
    (proc / "self" / "cgroup").write_text("0::/job/42\n")
    (cgroup / "job" / "42").mkdir(parents=True)
    (cgroup / "job" / "42" / "memory.max").write_text("max\n")                 # no limit
    assert memory_limit({}, str(cgroup), str(proc)) == (8000000 * 1024, "available now (MemAvailable in /proc/meminfo)")
    (cgroup / "job" / "42" / "memory.max").write_text(f"{6 * 2**30}\n")
    (cgroup / "job" / "42" / "memory.current").write_text(f"{2 * 2**30}\n")
    got = memory_limit({}, str(cgroup), str(proc))
    assert got.bytes == 4 * 2**30 and "cgroup" in got.source and "job/42/memory.max" in got.source
    got = memory_limit({"SLURM_MEM_PER_CPU": "1024", "SLURM_CPUS_ON_NODE": "2"}, str(cgroup), str(proc))
    assert got.bytes == 2 * 2**30 and "SLURM_MEM_PER_CPU" in got.source
    assert memory_limit({"SLURM_MEM_PER_NODE": "512"}, str(cgroup), str(proc)).bytes == 512 * 2**20
    v1 = tmp_path / "v1"
    (proc / "self" / "cgroup").write_text("4:memory:/batch\n0::/\n")
    (v1 / "memory" / "batch").mkdir(parents=True)
    (v1 / "memory" / "batch" / "memory.limit_in_bytes").write_text(f"{3 * 2**30}\n")
    (v1 / "memory" / "batch" / "memory.usage_in_bytes").write_text(f"{2**30}\n")
    got = memory_limit({}, str(v1), str(proc))
    assert got.bytes == 2 * 2**30 and "memory.limit_in_bytes" in got.source


def test_a_call_over_the_limit_that_binds_is_refused_naming_it_and_the_argument(monkeypatch):
    from flonon_ti import resources
    est = fl.estimate_memory(n_flyers=2, m_star=np.full(2000, 0.16))["total"]
    monkeypatch.setattr(resources, "memory_limit", lambda: resources.MemoryLimit(
        est, "left under its cgroup's limit (/sys/fs/cgroup/job/memory.max)"))
    with pytest.raises(ValueError) as info:
        fl.simulate(n_flyers=2, m_star=np.full(2000, 0.16))               # over 80 % of what is left
    message = str(info.value)
    assert "\n" not in message and "cgroup's limit (/sys/fs/cgroup/job/memory.max)" in message
    assert "2000 formations (the ensemble axis of m_star)" in message
    monkeypatch.undo()
    for kw, words in ((dict(n_flyers=10**9), "n_flyers=1000000000"), (dict(n_flyers=2**70), f"n_flyers={2**70}"),
                      (dict(reaction_delay=1e9), "reaction_delay=1e+09")):
        with pytest.raises(ValueError) as info:
            fl.simulate(**kw)
        assert words in str(info.value) and "available now" in str(info.value), str(info.value)


@pytest.mark.parametrize("kw,words", [
    (dict(m_star=[]), "m_star=[] is not allowed: an empty array"),
    (dict(phase=np.zeros((0, 2))), "phase=[] is not allowed: an empty array (shape (0, 2))"),
    (dict(spacing=np.zeros((3, 0))), "spacing=[] is not allowed: an empty array"),
    (dict(m_star=np.ma.masked_array([0.16, 0.2], [False, True])), "m_star=[0.16, 0.2] is not allowed: a masked array"),
    (dict(progress="yes"), "progress='yes' is not allowed: it must be True or False"),
    (dict(progress=1), "progress=1 is not allowed"),
])
def test_the_last_inputs_are_refused_by_name(kw, words):
    with pytest.raises(ValueError) as info:
        fl.simulate(n_flyers=2, t_end=0.1, **kw)
    assert str(info.value).startswith(words) and "\n" not in str(info.value), str(info.value)


def test_a_0d_integer_array_counts_flyers():
    assert fl.simulate(n_flyers=np.array(3), t_end=0.1).n_flyers == 3
    assert fl.simulate(n_flyers=np.int64(2), t_end=0.1).n_flyers == 2
    with pytest.raises(ValueError, match="n_flyers=2. is not allowed: it must be an integer"):
        fl.simulate(n_flyers=np.array(2.0), t_end=0.1)


def test_the_next_writer_removes_what_a_killed_writer_left(tmp_path, capsys, monkeypatch):
    from flonon_ti.experiments import registry
    out = tmp_path / "r.h5"
    stale = [tmp_path / "r.h5.tmp-999999", tmp_path / "r.png.tmp-999999.png", tmp_path / "r.json.tmp-999999"]

    def leave():
        for path in stale:
            path.write_bytes(b"x" * 1000)              # as a writer killed mid-write leaves them

    leave()
    fl.simulate(n_flyers=2, t_end=0.1).to_hdf5(out)
    assert not stale[0].exists()
    leave()
    cfg = write(tmp_path, PAIR)
    assert cli.main(["run", cfg, "-o", str(out), "--force", "--quiet"]) == 0
    assert not stale[0].exists()
    leave()
    (tmp_path / "r_experiment.py").write_text('''
def run(path, quick=False):
    import flonon_ti as fl
    from flonon_ti.experiments import _common as C
    with C.output_file(path, experiment="r", figure="-", quick=quick, parameters={}, description="r") as f:
        C.put_result(f.create_group("r"), fl.simulate(n_flyers=2, t_end=0.1))
def plot(h5_path, png_path):
    open(png_path, "wb").write(b"png")
def headline(h5_path):
    return {"n": 1.0}
''')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "EXPERIMENTS", {"r": registry.Experiment("r_experiment", "r", 1, 1)})
    assert cli.main(["reproduce", "r", "--quick", "-o", str(tmp_path), "--force", "--quiet"]) == 0
    assert not [p for p in stale if p.exists()] and not [n for n in os.listdir(tmp_path) if ".tmp-" in n]
