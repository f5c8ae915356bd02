"""One meaning of "failed", intervals built in, every forcing argument sweepable.

A stall, a collision, a diverged member and a survivor in one call: ``failed``
and ``invalid`` are the same in the Result, both xarray views, the files and
``flonon info``; a sweep's ``failure_fraction`` equals SciPy's Wilson interval
on counts the test knows; ``forcing[0].t0`` can be drawn; the work-sized chunk
rule and the one-line refusals of a script that cannot start workers.
"""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import scipy.stats

import flonon_ti as fl
from flonon_ti import stats
from flonon_ti.sweep_engine import CHUNK_FLYER_STEPS, default_chunk_size, formation_seeds

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")
# ok, collision (a strong forward push on the follower), stall (the leader kicked hard
# backwards), diverged (an absurd force: a runaway state, no physical outcome).
FOUR = dict(n_flyers=2, t_end=40.0, forcing=(
    fl.DC(2, np.array([0.0, 1.0, 0.0, 0.0])),
    fl.Impulse(1, np.array([0.0, 0.0, -1.6, 0.0]), 20.0, 2.0, 0.5),
    fl.DC(1, np.array([0.0, 0.0, 0.0, 1e14]), t_on=10.0)))
KINDS = ["ok", "collision", "stall", "diverged"]


@pytest.fixture(scope="module")
def four():
    return fl.simulate(**FOUR)


def test_four_kinds_split_into_failed_and_invalid(four, tmp_path):
    assert list(four.status) == KINDS
    assert list(four.failed) == [False, True, True, False]
    assert list(four.invalid) == [False, False, False, True]
    assert four.flyer_failed.shape == four.flyer_status.shape
    frac = four.failure_fraction()
    assert (frac["k"], frac["n"], frac["n_invalid"]) == (2, 3, 1)         # the diverged one is no outcome
    ci = scipy.stats.binomtest(2, 3).proportion_ci(0.95, method="wilson")
    assert frac["lower"] == pytest.approx(ci.low, abs=1e-12) and frac["upper"] == pytest.approx(ci.high, abs=1e-12)
    ds = four.to_xarray()
    assert list(ds.failed.values) == list(four.failed) and list(ds.invalid.values) == list(four.invalid)
    path = tmp_path / "four.h5"
    four.to_hdf5(path)
    with h5py.File(path, "r") as f:                 # plain h5py (and xr.open_dataset) users see them
        assert list(f["failed"][()]) == [0, 1, 1, 0] and list(f["invalid"][()]) == [0, 0, 0, 1]
    back = fl.load(path)
    assert list(back.failed) == list(four.failed) and list(back.invalid) == list(four.invalid)
    info = subprocess.run([FLONON, "info", str(path)], capture_output=True, text=True, timeout=120)
    assert "2 of 3 valid formations" in info.stdout and "excluded): 1" in info.stdout, info.stdout


def test_a_damaged_status_or_failed_flag_is_refused(four, tmp_path):
    path = tmp_path / "four.h5"
    four.to_hdf5(path)
    with h5py.File(path, "r+") as f:
        data = f["failed"][()]
        data[0] = 1                                # says failed where status says ok
        del f["failed"]
        f.create_dataset("failed", data=data)
    with pytest.raises(ValueError, match="failed: disagrees with status"):
        fl.load(path)
    four.to_hdf5(path)
    with h5py.File(path, "r+") as f:
        f["status"][0] = 200                       # a code no kind has, under a valid checksum
    with pytest.raises(ValueError, match="code 200, not one of the known kinds"):
        fl.load(path)


def test_wilson_interval_equals_scipy():
    for k, n in [(0, 1), (0, 50), (1, 50), (25, 50), (49, 50), (50, 50), (3, 1000), (999, 1000)]:
        for level in (0.9, 0.95, 0.99):
            p, lower, upper = stats.wilson_interval(k, n, level)
            ci = scipy.stats.binomtest(k, n).proportion_ci(level, method="wilson")
            assert p == k / n
            assert lower == pytest.approx(ci.low, abs=1e-12) and upper == pytest.approx(ci.high, abs=1e-12)
    assert np.isnan(stats.wilson_interval(0, 0)[0])
    with pytest.raises(ValueError, match="level"):
        stats.wilson_interval(1, 2, level=95)


def test_sweep_failure_fraction_has_the_known_counts(tmp_path):
    # Grid: a steady force on the leader from a drawn time. Backwards at 1.6 F0 it
    # stalls every pair, none leaves the pair alone, a huge one diverges: known counts.
    res = fl.sweep(grid={"forcing[0].force": [-1.6, 0.0, 1e14]}, repeats=5, out=tmp_path / "map.h5",
                   workers=0, progress=False, n_flyers=2, t_end=30.0, save_every=1.0,
                   forcing=(fl.DC(1, 0.0, t_on=10.0),), random={"forcing[0].t_on": {"uniform": [5.0, 10.0]}},
                   seed=4)
    ff = res.failure_fraction(over="repeat")
    assert list(ff["forcing[0].force"].values) == [-1.6, 0.0, 1e14]
    assert list(ff.k.values) == [5, 0, 0] and list(ff.n.values) == [5, 5, 0]
    assert list(ff.n_invalid.values) == [0, 0, 5]
    for cell, (k, n) in enumerate([(5, 5), (0, 5)]):
        ci = scipy.stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert ff.lower.values[cell] == pytest.approx(ci.low, abs=1e-12)
        assert ff.upper.values[cell] == pytest.approx(ci.high, abs=1e-12)
    assert np.isnan(ff.p.values[2])                 # no valid formation: no estimate
    pooled = res.failure_fraction(over=("forcing[0].force", "repeat"))
    assert (int(pooled.k), int(pooled.n), int(pooled.n_invalid)) == (5, 10, 5)
    with pytest.raises(ValueError, match="over="):
        res.failure_fraction(over="flyer_count")
    # The drawn switch-on times are in the result, and each formation used its own.
    drawn = res.draws["forcing[0].t_on"]
    assert drawn.shape == (15,) and np.all((drawn >= 5.0) & (drawn <= 10.0)) and np.unique(drawn).size == 15
    stalled = res.result.event_time[:5]
    assert np.all(stalled > drawn[:5])


def test_config_draws_a_kick_time(tmp_path):
    cfg = tmp_path / "kick.toml"
    cfg.write_text(textwrap.dedent("""
        n_flyers = 2
        t_end = 30.0
        save_every = 1.0
        [[forcing]]
        type = "Impulse"
        flyer = 1
        magnitude = -1.6
        t0 = 20.0
        duration = 2.0
        sigma = 0.5
        [sweep]
        repeats = 4
        seed = 3
        [sweep.random]
        "forcing[0].t0" = {uniform = [5.0, 15.0]}
    """))
    out = tmp_path / "kick.h5"
    done = subprocess.run([FLONON, "sweep", str(cfg), "-o", str(out), "--workers", "0", "--quiet"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    res = fl.load_sweep(out)
    t0 = res.draws["forcing[0].t0"]
    assert np.all((t0 >= 5.0) & (t0 <= 15.0)) and np.unique(t0).size == 4
    assert list(res.result.status) == ["stall"] * 4
    assert np.all(res.result.event_time > t0 - 2.0)      # each stalled after its own kick began
    bad = cfg.read_text().replace('"forcing[0].t0"', '"forcing[0].t1"')
    cfg.write_text(bad)
    refused = subprocess.run([FLONON, "sweep", str(cfg), "-o", str(tmp_path / "x.h5"), "--workers", "0"],
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2
    assert "magnitude, t0, duration, sigma" in refused.stderr and len(refused.stderr.strip().splitlines()) == 1


def test_chunks_are_sized_by_work_and_seeds_by_index():
    # 300 pairs x 100 periods at dt 0.01: 6e6 flyer-steps in all, one chunk.
    assert default_chunk_size(300, 2 * 10_000, 3.2e5) == 300
    # 10^5 pairs: about CHUNK_FLYER_STEPS a chunk.
    size = default_chunk_size(100_000, 2 * 10_000, 1e3)
    assert size == int(np.ceil(CHUNK_FLYER_STEPS / 2e4))
    # results of 10 MB a formation: memory caps the chunk
    assert default_chunk_size(1000, 10.0, 1e7) == (128 << 20) // 10**7
    a, b = formation_seeds(7, 0, 10), formation_seeds(7, 4, 6)
    assert np.array_equal(a[4:6], b) and np.unique(a).size == 10 and a.dtype == np.uint64
    assert not np.array_equal(formation_seeds(8, 0, 10), a)


def test_to_hdf5_into_a_missing_folder_is_one_line(four, tmp_path):
    from flonon_ti.journal import OutputError
    with pytest.raises(OutputError, match="output folder .*missing_dir' does not exist"):
        four.to_hdf5(tmp_path / "missing_dir" / "x.h5")
    assert os.listdir(tmp_path) == []


SCRIPT = """
import flonon_ti as fl
{indent}res = fl.sweep(grid={{"spacing": [1.0, 1.25]}}, repeats=2, chunk_size=1, out="s.h5", workers=2,
{indent}               progress=False, n_flyers=2, t_end=2.0)
{indent}print("fraction", res.failure_fraction().p.values.tolist())
"""


@pytest.mark.parametrize("how", ["unguarded", "stdin"])
def test_a_script_that_cannot_start_workers_stops_in_one_line(tmp_path, how):
    script = tmp_path / "s.py"
    script.write_text(SCRIPT.format(indent=""))
    env = {**os.environ, "PYTHONPATH": ROOT}
    if how == "unguarded":
        done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                              timeout=120, env=env)
    else:
        done = subprocess.run([sys.executable, "-"], input=script.read_text(), capture_output=True, text=True,
                              cwd=tmp_path, timeout=120, env=env)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and 'if __name__ == "__main__":' in lines[0], done.stderr
    assert not os.path.exists(tmp_path / "s.h5")


def test_the_guarded_script_runs_and_keeps_its_cluster(tmp_path):
    # Two sweeps in one process: the second finds the first's workers (same pids).
    body = textwrap.indent(textwrap.dedent("""
        import os
        pids = []
        for name in ("a.h5", "b.h5"):
            res = fl.sweep(grid={"spacing": [1.0, 1.25]}, repeats=2, chunk_size=1, out=name, workers=2,
                           progress=False, n_flyers=2, t_end=2.0)
            import h5py
            with h5py.File(name) as f:
                pids.append(sorted(set(f["sweep/chunk_pid"][()].tolist())))
        print("pids", pids[0] == pids[1], os.getpid() not in pids[0])
        fl.sweep.close()
    """), "    ")
    script = tmp_path / "g.py"
    script.write_text("import flonon_ti as fl\n\nif __name__ == '__main__':\n" + body)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                          timeout=300, env={**os.environ, "PYTHONPATH": ROOT})
    assert done.returncode == 0, done.stderr
    assert "pids True True" in done.stdout, done.stdout
    assert "8787" not in done.stderr and "Traceback" not in done.stderr, done.stderr
