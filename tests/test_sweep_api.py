"""fl.sweep: the CLI's engine from Python; a real Dask cluster; resume of a killed sweep, to the CLI's bytes."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.config import parse_config
from flonon_ti.sweep_engine import plan_sweep
from flonon_ti.sweep_api import sweep_toml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")
DIAGNOSTICS = ("sweep/chunk_pid", "sweep/chunk_rss_bytes", "sweep/chunk_seconds", "sweep/chunk_snode_trees")

# The same sweep from both faces (keyword order differs on purpose).
KEYWORDS = dict(n_flyers=3, dt=0.01, t_end=300.0, save_every=1.0)
SWEEP = dict(grid={"spacing": [1.0, 1.25, 1.5]}, repeats=4, seed=5, chunk_size=1,
             random={"phase": {"uniform": [0.0, 6.283185307179586], "flyers": [2, 3]}})
TOML = """
t_end = 300.0
n_flyers = 3
save_every = 1.0
dt = 0.01

[sweep]
seed = 5
repeats = 4
chunk_size = 1

[sweep.random]
phase = {uniform = [0.0, 6.283185307179586], flyers = [2, 3]}

[sweep.grid]
spacing = [1.0, 1.25, 1.5]
"""


def data(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return {k: v for k, v in out.items() if k not in DIAGNOSTICS}


def assert_same_data(a, b):
    da, db = data(a), data(b)
    assert sorted(da) == sorted(db)
    for name in da:
        x, y = np.asarray(da[name]), np.asarray(db[name])
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes() if x.dtype.kind != "O" else x.tolist() == y.tolist(), name


def test_python_and_toml_give_one_plan():
    text = sweep_toml(**SWEEP, **KEYWORDS)
    ours, theirs = plan_sweep(parse_config(text)), plan_sweep(parse_config(TOML))
    assert ours.fingerprint == theirs.fingerprint and ours.n_formations == 12 and ours.n_chunks == 12
    assert np.array_equal(ours.draws["phase"], theirs.draws["phase"])


def test_bad_arguments_name_the_key(tmp_path):
    with pytest.raises(ValueError, match="sweep.grid.dt"):
        fl.sweep(grid={"dt": [0.01, 0.02]}, out=tmp_path / "x.h5", workers=0, t_end=1.0)
    with pytest.raises(ValueError, match="^physics="):
        fl.sweep(grid={"spacing": [1.0]}, out=tmp_path / "x.h5", physics=fl.Physics())
    assert not os.listdir(tmp_path)


def test_sweep_on_a_local_dask_cluster_gives_a_failure_map(tmp_path):
    xr = pytest.importorskip("xarray")
    grid = {"spacing": [0.3, 1.25], "forcing[0].force": [0.0, -3.0]}
    res = fl.sweep(grid=grid, repeats=2, out=tmp_path / "map.h5", workers=2, chunk_size=2, progress=False,
                   n_flyers=2, t_end=20.0, save_every=1.0, forcing=(fl.DC(2, 0.0),))
    assert res.report["n_chunks"] == 4 and res.report["computed"] == 4
    with h5py.File(tmp_path / "map.h5", "r") as f:
        assert len(set(f["sweep/chunk_pid"][()])) >= 1 and os.getpid() not in f["sweep/chunk_pid"][()]
    ds = res.to_xarray()
    assert ds.status.dims == ("spacing", "forcing[0].force", "repeat")
    assert ds.spacing.values.tolist() == [0.3, 1.25] and ds.repeat.values.tolist() == [0, 1]
    # The same formations as one simulate() call over the grid, here: formation i = point * 2 + repeat.
    ref = fl.simulate(n_flyers=2, t_end=20.0, save_every=1.0, spacing=np.repeat([0.3, 1.25], 4)[:, None],
                      forcing=(fl.DC(2, np.tile(np.repeat([0.0, -3.0], 2), 2)),))
    assert ds.status.values.reshape(-1).tolist() == ref.status.tolist()
    assert np.array_equal(ds.X.values.reshape(ref.X.shape), ref.X, equal_nan=True)
    failed = ds.status.isin(["collision", "separation"]).mean("repeat")
    assert failed.dims == ("spacing", "forcing[0].force")
    expected = np.isin(ref.status, ["collision", "separation"]).reshape(2, 2, 2).mean(axis=2)
    assert np.array_equal(failed.values, expected)
    assert isinstance(failed.plot(), object)          # draws (matplotlib, Agg)


def _journal_count(parts):
    return len([n for n in os.listdir(parts) if n.startswith("chunk-") and n.endswith(".npz")]) \
        if os.path.isdir(parts) else 0


def test_python_resumes_a_killed_sweep_to_the_bytes_of_the_cli(tmp_path):
    out = str(tmp_path / "killed.h5")
    code = ("import flonon_ti as fl, json, sys; kw = json.loads(sys.argv[1]); "
            "fl.sweep(out=sys.argv[2], workers=0, progress=False, **kw)")
    argv = [sys.executable, "-c", code, json.dumps({**SWEEP, **KEYWORDS}), out]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path,
                            env={**os.environ, "PYTHONPATH": ROOT})
    deadline = time.monotonic() + 120
    while _journal_count(out + ".parts") < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()
    assert not os.path.exists(out) and 3 <= _journal_count(out + ".parts") < 12
    # Finished chunks only: a killed writer's chunk-*.npz.tmp-PID is no finished chunk.
    before = {n: os.path.getmtime(os.path.join(out + ".parts", n)) for n in os.listdir(out + ".parts")
              if n.startswith("chunk-") and n.endswith(".npz")}
    res = fl.sweep(out=out, workers=0, resume=True, progress=False, **SWEEP, **KEYWORDS)
    assert res.report["computed"] == 12 - len(before)            # nothing finished was recomputed
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(TOML)
    cli = subprocess.run([FLONON, "sweep", str(cfg), "-o", str(tmp_path / "cli.h5"), "--workers", "0", "--quiet"],
                         capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": ROOT})
    assert cli.returncode == 0, cli.stderr
    assert_same_data(out, tmp_path / "cli.h5")
