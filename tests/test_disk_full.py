"""A full disk, whatever fills it and whenever: one line, no traceback, no crash, nothing partial.

Real small file systems (a tmpfs this test mounts; skipped, with the reason,
where mounting is not allowed) for ``flonon run``, ``flonon sweep`` and
``Result.to_hdf5``, another process filling the disk while the run computes;
and h5py's ``RuntimeError`` at the file's close, simulated, for every writer.
"""

import os
import shutil
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import cli
from flonon_ti.config import load_config
from flonon_ti.files import HDF5_OVERHEAD_BYTES, OutputError, size_text

FLONON = [sys.executable, "-m", "flonon_ti.cli"]
EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")
# ~2 s of compute and a ~700 KB file: time for another process to fill the disk.
LONG = "n_flyers = 2\nt_end = 20000.0\ndt = 0.01\nsave_every = 1.0\n"
SWEEP = """n_flyers = 2
t_end = 3000.0
dt = 0.01
save_every = 1.0

[sweep]
chunk_size = 1

[sweep.grid]
spacing = [1.0, 1.1, 1.2, 1.3]
"""


@pytest.fixture
def small_disk(tmp_path):
    """Mount a tmpfs of the given size under tmp_path; unmount after the test."""
    mounted = []

    def mount(size):
        where = tmp_path / f"disk{len(mounted)}"
        where.mkdir()
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a small tmpfs here: {proc.stderr.strip() or 'mount failed'}")
        mounted.append(where)
        return where

    yield mount
    for where in mounted:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def fill(folder, leave=0):
    """Fill ``folder``'s disk, as another process would, leaving about ``leave`` bytes free."""
    free = shutil.disk_usage(folder).free
    size = max(0, free - leave)
    subprocess.run(["dd", "if=/dev/zero", f"of={folder}/filler", "bs=4096", f"count={size // 4096}"],
                   capture_output=True)
    return folder / "filler"


def one_line(proc):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])      # not -11: no crash
    assert len(lines) == 1 and lines[0].startswith("flonon: error:"), proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    return lines[0]


def leftovers(folder):
    return sorted(n for n in os.listdir(folder) if ".tmp-" in n)


def test_sizes_are_printed_in_a_unit_that_shows_them():
    assert size_text(39536) == "39.5 KB" and size_text(812) == "812 B" and size_text(183083) == "183 KB"
    assert size_text(3.2e6) == "3.2 MB" and size_text(1.4e9) == "1.4 GB"


def test_the_free_space_check_counts_the_files_own_overhead(small_disk, tmp_path):
    # examples/pair.toml: 39.5 KB of data, a 180 KB file.  A disk between the two used to pass the
    # check and then fail at the write; now it is refused before any compute.
    config = os.path.join(EXAMPLES, "pair.toml")
    estimate = fl.estimate_memory(**load_config(config).simulate)["file"]
    ran = subprocess.run(FLONON + ["run", config, "-o", str(tmp_path / "pair.h5"), "--quiet"], capture_output=True,
                         text=True, timeout=300)
    assert ran.returncode == 0, ran.stderr
    written = os.path.getsize(tmp_path / "pair.h5")
    assert estimate < 50_000 < 150_000 < written <= estimate + HDF5_OVERHEAD_BYTES
    disk = small_disk("160k")
    assert estimate < shutil.disk_usage(disk).free < written
    line = one_line(subprocess.run(FLONON + ["run", config, "-o", str(disk / "pair.h5"), "--quiet"],
                                   capture_output=True, text=True, timeout=300))
    assert "needs about" in line and "KB free" in line and "0.0 MiB" not in line
    assert os.listdir(disk) == []


@pytest.mark.parametrize("leave", [0, 64 << 10, 320 << 10])
def test_a_run_whose_disk_another_process_fills_fails_in_one_line(small_disk, tmp_path, leave):
    disk = small_disk("1m")
    cfg = tmp_path / "long.toml"
    cfg.write_text(LONG)
    out = disk / "x.h5"
    proc = subprocess.Popen(FLONON + ["run", str(cfg), "-o", str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not os.path.exists(str(out) + ".lock"):             # checked, computing: now the disk fills
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    filler = fill(disk, leave)
    stdout, stderr = proc.communicate(timeout=300)
    line = one_line(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
    assert "No space left on device" in line and "nothing partial was left" in line
    assert os.listdir(disk) == ["filler"]                    # no x.h5, no x.h5.tmp-*, no lock
    os.remove(filler)


def test_a_sweep_whose_disk_fills_keeps_its_chunks_and_resumes(small_disk, tmp_path):
    disk = small_disk("2m")
    cfg = tmp_path / "s.toml"
    cfg.write_text(SWEEP)
    out = disk / "s.h5"
    proc = subprocess.Popen(FLONON + ["sweep", str(cfg), "-o", str(out), "--workers", "0", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parts = disk / "s.h5.parts"
    deadline = time.monotonic() + 120
    while not (parts.is_dir() and any(n.endswith(".npz") for n in os.listdir(parts))):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    filler = fill(disk)
    stdout, stderr = proc.communicate(timeout=300)
    line = one_line(subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr))
    assert "No space left on device" in line and f"flonon sweep {cfg} -o {out} --resume" in line
    kept = sorted(n for n in os.listdir(parts) if n.endswith(".npz"))
    assert kept and leftovers(parts) == [] and leftovers(disk) == [] and not out.exists()
    os.remove(filler)
    done = subprocess.run(FLONON + ["sweep", str(cfg), "-o", str(out), "--resume", "--workers", "0", "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert fl.load(out).n_formations == 4 and not parts.exists()


def test_to_hdf5_on_a_full_disk_is_one_line_and_leaves_nothing(small_disk, capfd, monkeypatch):
    from flonon_ti import files
    disk = small_disk("512k")
    res = fl.simulate(n_flyers=2, t_end=200.0, save_every=0.01)          # ~640 KB of saves
    with pytest.raises(OutputError, match="needs about 9.+ KB but .* has 524 KB free"):
        res.to_hdf5(disk / "r.h5")                                      # refused before writing
    monkeypatch.setattr(files, "check_output", lambda *a, **k: None)     # the disk fills after the check
    with pytest.raises(OutputError) as info:
        res.to_hdf5(disk / "r.h5")
    monkeypatch.undo()
    message = str(info.value)
    assert "\n" not in message and "No space left on device" in message and "nothing partial" in message
    assert os.listdir(disk) == []
    err = capfd.readouterr().err
    assert "HDF5" not in err and "Exception ignored" not in err and "Traceback" not in err
    small = fl.simulate(n_flyers=2, t_end=1.0, save_every=0.1)
    small.to_hdf5(disk / "ok.h5")                                         # the process writes on
    assert fl.load(disk / "ok.h5").n_formations == 1


# ----------------------------------------------------------------- h5py's error at close, simulated

@pytest.fixture
def close_fails(monkeypatch):
    """h5py's RuntimeError at the close of a file being written (never of one being read)."""
    real_close = h5py.File.close

    def close(self):
        if self.id.valid and self.mode == "r+" and ".tmp-" in self.filename:
            raise RuntimeError("Unable to synchronously close file (file write failed: errno = 28, "
                               "error message = 'No space left on device')")
        return real_close(self)

    monkeypatch.setattr(h5py.File, "close", close)


def test_a_failed_close_is_one_line_for_run_sweep_and_to_hdf5(tmp_path, capsys, close_fails):
    cfg = tmp_path / "pair.toml"
    cfg.write_text("n_flyers = 2\nt_end = 1.0\nsave_every = 0.1\n")
    assert cli.main(["run", str(cfg), "-o", str(tmp_path / "r.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "run it again" in err
    scfg = tmp_path / "s.toml"
    scfg.write_text(SWEEP.replace("t_end = 3000.0", "t_end = 1.0"))
    out = tmp_path / "s.h5"
    assert cli.main(["sweep", str(scfg), "-o", str(out), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "4/4 chunks are kept" in err
    with pytest.raises(OutputError, match="No space left on device; nothing partial was left"):
        fl.simulate(n_flyers=2, t_end=0.1).to_hdf5(tmp_path / "t.h5")
    assert sorted(os.listdir(tmp_path)) == ["pair.toml", "s.h5.parts", "s.toml"]
    assert leftovers(tmp_path / "s.h5.parts") == []


def test_a_failed_close_of_an_experiment_file_is_one_line(tmp_path, capsys, monkeypatch, close_fails):
    from flonon_ti.experiments import registry
    (tmp_path / "tiny_experiment.py").write_text(TINY_EXPERIMENT)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "EXPERIMENTS", {"tiny": registry.Experiment("tiny_experiment", "tiny", 1, 1)})
    folder = tmp_path / "figs"
    assert cli.main(["reproduce", "tiny", "--quick", "-o", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "tiny.h5" in err
    assert os.listdir(folder) == []


TINY_EXPERIMENT = '''
import flonon_ti as fl
from flonon_ti.experiments import _common as C
def run(path, quick=False):
    with C.output_file(path, experiment="tiny", figure="-", quick=quick, parameters={}, description="x") as f:
        C.put_result(f.create_group("r"), fl.simulate(n_flyers=2, t_end=0.5, save_every=0.1))
def plot(h5_path, png_path):
    open(png_path, "wb").write(b"png")
def headline(h5_path):
    return {"n": 1.0}
'''
