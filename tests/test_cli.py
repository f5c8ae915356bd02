"""The flonon command line: files it writes, one-line errors, info, plot, reproduce, progress.

Most commands run in this process through ``cli.main`` (fast, output captured);
a few go through the installed ``flonon`` entry point, as a user would.
"""

import datetime
import glob
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import cli, params
import flonon_ti.sweep_engine as sweep_module  # noqa: E402
from flonon_ti.config import CONFIG_KEYS, NOT_IN_FILES, load_config, parse_config
from flonon_ti.sweep_engine import plan_sweep

FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PAIR = """\
n_flyers = 2
t_end = 2.0
dt = 0.01
save_every = 0.1
stats_every = 1.0
spacing = 1.25
tau = inf
"""

GRID = """\
n_flyers = 2
t_end = 2.0
dt = 0.01
save_every = 0.1

[sweep]
chunk_size = 2

[sweep.grid]
spacing = [0.5, 1.25, 2.0]
m_star = [0.16, 0.3]
"""


def write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def data(path):
    """A file's datasets, per-chunk diagnostics excluded."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return {k: v for k, v in out.items() if not k.startswith(("sweep/chunk_", "sweep/done"))}


# ----------------------------------------------------------------- files

def test_run_entry_point_writes_a_self_describing_file(tmp_path):
    cfg = write(tmp_path, PAIR)
    out = str(tmp_path / "pair.h5")
    done = subprocess.run([FLONON, "run", cfg, "-o", out, "--quiet"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    ref = fl.simulate(**load_config(cfg).simulate)                    # this process, not the CLI's
    with h5py.File(out, "r") as f:                                    # plain h5py suffices
        a = f.attrs
        assert a["package"] == "flonon_ti" and a["version"] == fl.__version__
        assert datetime.datetime.fromisoformat(a["created"]).tzinfo is not None
        assert a["config_toml"] == PAIR and a["units"] == "dimensionless"
        assert a["time_unit"] == "leader flapping periods" and a["length_unit"] == "leader amplitudes A"
        assert "/parameters/<name>" in a["layout"]
        assert f["X"].attrs["units"] == "leader amplitudes A"
        assert [d.label for d in f["X"].dims] == ["formation", "time", "flyer"]
        assert f["t"].attrs["units"] == "leader flapping periods"
        assert f["X"].chunks is not None and f["X"].compression == "gzip"
        assert np.array_equal(f["X"][()], ref.X, equal_nan=True)
        assert np.array_equal(f["stats/S_mean"][()], ref.stats["S_mean"], equal_nan=True)
        assert f["parameters/spacing"][()].tolist() == [[1.25]]
        assert f["parameters/tau"][()].tolist() == [np.inf]


def test_sweep_on_local_workers_equals_one_run(tmp_path, capsys, flonon):
    cfg = write(tmp_path, GRID)
    a, b = tmp_path / "sweep.h5", tmp_path / "run.h5"
    assert flonon("sweep", cfg, "-o", a, "--workers", 2, "--quiet")[0] == 0
    assert flonon("run", cfg, "-o", b, "--quiet")[0] == 0
    da, db = data(a), data(b)
    assert sorted(da) == sorted(db)
    for name in da:
        same = np.array_equal(da[name], db[name], equal_nan=da[name].dtype.kind == "f")
        assert same or name in ("sweep/chunk_start", "sweep/chunk", "sweep/chunk_boundary"), name  # chunking
    with h5py.File(a, "r") as f:
        assert f["sweep/chunk_start"][()].tolist() == [0, 2, 4, 6]
        assert len(set(f["sweep/chunk_pid"][()])) == 2               # both workers took chunks
        assert os.getpid() not in f["sweep/chunk_pid"][()]


# ----------------------------------------------------------------- errors

BAD = [
    ("unknown key", "n_flyer = 2\n", "n_flyer"),
    ("wrong type", 'dt = "0.01"\n', "dt"),
    ("boolean for an integer", "n_flyers = true\n", "n_flyers"),
    ("out of range", "dt = -0.01\n", "dt"),
    ("out of range spacing", "spacing = 0.0\n", "spacing"),
    ("bad choice", 'geometry = "ring"\n', "geometry"),
    ("other unit system", 'units = "cgs"\nm_star = 0.2\n', "m_star"),
    ("forcing field missing", '[[forcing]]\ntype = "DC"\nflyer = 2\n', "forcing[0].force"),
    ("forcing flyer out of range", '[[forcing]]\ntype = "DC"\nflyer = 3\nforce = 0.1\n', "forcing[0].flyer"),
    ("not TOML", "dt = = 1\n", "TOML"),
    ("sweep unknown key", "[sweep]\nrepeat = 2\n", "sweep.repeat"),
    ("sweep of a call-wide key", "[sweep.grid]\nt_end = [1.0, 2.0]\n", "t_end"),
    ("sweep value out of range", "[sweep.grid]\nm_star = [0.1, -1.0]\n", "sweep.grid.m_star"),
    ("draws without a seed", "[sweep.random]\nphase = {uniform = [0.0, 1.0]}\n", "sweep.seed"),
    ("unknown distribution", "[sweep]\nseed = 1\n[sweep.random]\nphase = {gauss = [0.0, 1.0]}\n", "gauss"),
    ("ensemble axis at the top level", "m_star = [0.1, 0.2]\n[sweep]\nrepeats = 2\n", "m_star"),
    ("a Python object", "physics = 1\n", "physics"),
]


@pytest.mark.parametrize("label,text,key", BAD, ids=[b[0] for b in BAD])
def test_bad_config_is_one_line_naming_the_key_and_exit_status_2(tmp_path, capsys, label, text, key, flonon):
    cfg = write(tmp_path, text)
    for command in ("run", "sweep"):
        where = ["--workers", 0] if command == "sweep" else []
        status, out, err = flonon(command, cfg, "-o", tmp_path / f"{command}.h5", *where, "--quiet")
        assert status == 2, (command, err)
        assert err.count("\n") == 1 and err.startswith("flonon: error: "), err
        assert key in err and "Traceback" not in err
        assert out == ""
        assert not os.path.exists(tmp_path / f"{command}.h5")


@pytest.mark.parametrize("case", ["missing config", "existing run output", "existing sweep output",
                                  "negative workers", "resume and force", "no command"])
def test_bad_command_line_is_one_line_and_exit_status_2(tmp_path, capsys, case, flonon):
    cfg = write(tmp_path, PAIR)
    out = tmp_path / "out.h5"
    out.write_bytes(b"something")
    argv, key = {
        "missing config": (["run", tmp_path / "nope.toml", "-o", tmp_path / "x.h5"], "nope.toml"),
        "existing run output": (["run", cfg, "-o", out], "--force"),
        "existing sweep output": (["sweep", cfg, "-o", out, "--workers", "0"], "--resume"),
        "negative workers": (["sweep", cfg, "-o", tmp_path / "y.h5", "--workers", "-1"], "--workers"),
        "resume and force": (["sweep", cfg, "-o", out, "--resume", "--force"], "--force"),
        "no command": ([], "command"),
    }[case]
    status, _, err = flonon(*argv)
    assert status == 2 and err.count("\n") == 1 and err.startswith("flonon: error: ") and key in err, err
    assert out.read_bytes() == b"something"                   # nothing was overwritten


def test_bad_config_through_the_entry_point_has_no_traceback(tmp_path):
    cfg = write(tmp_path, "n_flyers = 2\nt_edn = 5.0\n")
    done = subprocess.run([FLONON, "sweep", cfg, "-o", str(tmp_path / "o.h5")], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.startswith("flonon: error: ") and done.stderr.count("\n") == 1
    assert "t_edn" in done.stderr and "t_end" in done.stderr          # ... and suggests the right name


def test_config_keys_are_simulate_keywords():
    assert set(CONFIG_KEYS) | set(NOT_IN_FILES) == set(params._KNOWN)


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(ROOT, "examples", "*.toml"))),
                         ids=os.path.basename)
def test_examples_are_valid(path):
    plan = plan_sweep(load_config(path))
    plan.validate()                                   # simulate()'s own checks, no kernel runs
    assert plan.n_formations >= 1


# ----------------------------------------------------------------- info, plot, progress

def test_info_prints_what_is_inside(tmp_path, capsys, flonon):
    cfg = write(tmp_path, GRID)
    out = tmp_path / "grid.h5"
    assert flonon("sweep", cfg, "-o", out, "--workers", 0, "--quiet")[0] == 0
    status, text, err = flonon("info", out)
    assert status == 0 and err == ""
    for piece in ("sweep file", "formations: 6, flyers: 2, saves: 21", "grid spacing[3] x m_star[2]",
                  "chunks: 3/3 done", "/X", "(6, 21, 2)", "leader amplitudes A", "spacing = [0.5, 1.25, 2.0]"):
        assert piece in text, piece
    assert flonon("info", tmp_path / "none.h5")[0] == 2
    assert flonon("info", cfg)[0] == 2                       # not an HDF5 file


def test_info_reports_an_interrupted_sweep(tmp_path, capsys, monkeypatch, flonon):
    cfg = write(tmp_path, GRID)
    out = tmp_path / "cut.h5"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "_merge", interrupted)
    status, _, err = flonon("sweep", cfg, "-o", out, "--workers", 0, "--quiet")
    assert status == 130 and err == "flonon: error: interrupted\n"
    status, text, _ = flonon("info", out)
    assert status == 0 and "3/3 chunks done" in text and "--resume" in text


def test_plot_draws_trajectories_and_status_maps(tmp_path, capsys, flonon):
    run_cfg, grid_cfg = write(tmp_path, PAIR, "pair.toml"), write(tmp_path, GRID, "grid.toml")
    pair, grid = tmp_path / "pair.h5", tmp_path / "grid.h5"
    assert flonon("run", run_cfg, "-o", pair, "--quiet")[0] == 0
    assert flonon("run", grid_cfg, "-o", grid, "--quiet")[0] == 0
    for argv, png in [((pair,), tmp_path / "pair.png"), ((grid,), tmp_path / "grid.png"),
                      ((grid, "--formation", 4, "-o", tmp_path / "f4.png"), tmp_path / "f4.png")]:
        status, out, err = flonon("plot", *argv)
        assert status == 0, err
        assert out.strip() == str(png)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert flonon("plot", grid, "--formation", 99)[0] == 2


def test_progress_bars_show_formations_rate_and_eta_and_quiet_silences_them(tmp_path, capsys, flonon):
    cfg = write(tmp_path, GRID)
    status, _, err = flonon("sweep", cfg, "-o", tmp_path / "a.h5", "--workers", 0)
    assert status == 0
    assert "6/6" in err and "formation/s" in err and "<" in err       # done/total, rate, ETA
    assert "wrote" in err and "3 chunks" in err
    status, out, err = flonon("sweep", cfg, "-o", tmp_path / "b.h5", "--workers", 0, "--quiet")
    assert status == 0 and err == "" and out == ""


# ----------------------------------------------------------------- reproduce

FAKE_EXPERIMENT = '''
import h5py, json
def run(path, quick=False):
    with h5py.File(path, "w") as f:
        f["x"] = [1.0, 2.0] if quick else [1.0, 2.0, 3.0]
def plot(h5_path, png_path):
    with open(png_path, "wb") as f:
        f.write(b"\\x89PNG fake")
def headline(h5_path):
    with h5py.File(h5_path, "r") as f:
        return {"n_points": len(f["x"])}
'''


def test_reproduce_lists_and_runs_registered_experiments(tmp_path, capsys, monkeypatch, flonon):
    from flonon_ti.experiments import registry
    (tmp_path / "fake_experiment.py").write_text(FAKE_EXPERIMENT)
    monkeypatch.syspath_prepend(str(tmp_path))
    fake = registry.Experiment("fake_experiment", "a fake figure", 1.5, 20)
    monkeypatch.setattr(registry, "EXPERIMENTS", {"zeta": fake, "fake": fake})
    status, out, _ = flonon("reproduce", "--list")
    assert status == 0
    assert out == ("fake\ta fake figure (quick ~1.5 s, full ~20 s)\n"
                   "zeta\ta fake figure (quick ~1.5 s, full ~20 s)\n")
    folder = tmp_path / "figs"
    status, _, err = flonon("reproduce", "fake", "--quick", "-o", folder, "--quiet")
    assert status == 0, err
    assert sorted(os.listdir(folder)) == ["fake.h5", "fake.json", "fake.png"]
    numbers = json.loads((folder / "fake.json").read_text())
    assert numbers["n_points"] == 2 and numbers["runtime_s"] >= 0
    status, _, err = flonon("reproduce", "nope", "-o", folder)
    assert status == 2 and "nope" in err and err.count("\n") == 1
    assert flonon("reproduce", "fake")[0] == 2                 # no -o DIR


def test_parse_config_reads_forcing_and_special_values():
    c = parse_config('save_every = "none"\ntau = inf\nstall_speed = -inf\ncollision_spacing = "chord"\n'
                     '[[forcing]]\ntype = "Impulse"\nflyer = 2\nmagnitude = -0.5\nt0 = 1.0\n'
                     'duration = 0.5\nsigma = 0.1\n')
    kw = c.simulate
    assert kw["save_every"] is None and kw["tau"] == np.inf and kw["stall_speed"] == -np.inf
    assert kw["collision_spacing"] == "chord"
    assert kw["forcing"] == [fl.Impulse(flyer=2.0, magnitude=-0.5, t0=1.0, duration=0.5, sigma=0.1)]


# ----------------------------------------------------------------- the CLI explains itself

def test_gpu_arch_without_a_device_is_one_line_exit_2(tmp_path, capsys, flonon):
    import taichi as ti
    probe = subprocess.run([sys.executable, "-c", cli._PROBE, "cuda"], capture_output=True, timeout=300)
    if probe.returncode == 0:
        pytest.skip("this machine has CUDA")
    cfg = write(tmp_path, PAIR)
    for arch in ("cuda", "gpu"):
        status, out, err = flonon("run", cfg, "-o", tmp_path / f"{arch}.h5", "--arch", arch, "--quiet")
        assert status == 2 and out == ""
        assert err.count("\n") == 1 and err.startswith(f"flonon: error: --arch {arch}: ")
        assert not os.path.exists(tmp_path / f"{arch}.h5")
    assert ti.lang.impl.current_cfg().arch == ti.x64          # this process was never asked for CUDA


def test_plot_names_an_out_of_range_formation_and_skips_empty_ones(tmp_path, capsys, flonon):
    path = tmp_path / "r.h5"
    # Formation 0 collides at once (S0 below the collision spacing); formation 1 flies.
    res = fl.simulate(n_flyers=2, t_end=1.0, save_every=0.1, spacing=[[0.005], [1.25]])
    assert res.status.tolist() == ["collision", "ok"] and np.isnan(res.X[0, 1:, 0]).all()
    res.to_hdf5(path)
    status, out, err = flonon("plot", path, "--formation", 99)
    assert status == 2 and err.strip() == f"flonon: error: plot: --formation 99 is out of range: {path} has formations 0..1"
    assert cli._pick_formation(fl.load(path), None, path, np) == 1       # the first formation with data
    status, out, err = flonon("plot", path, "-o", tmp_path / "r.png")
    assert status == 0 and os.path.getsize(tmp_path / "r.png") > 0
    import matplotlib.image
    assert matplotlib.image.imread(tmp_path / "r.png").shape[0] > 100


def test_status_map_axes_have_units_and_log_scale():
    import matplotlib
    matplotlib.use("Agg")
    assert cli._log_spaced(np.geomspace(0.01, 10.0, 7), np) and not cli._log_spaced(np.linspace(0.1, 10, 7), np)
    assert cli._axis_label("spacing", "upstream wavelengths U/f") == "spacing [upstream wavelengths U/f]"
    assert cli._axis_label("m_star", "1") == "m_star"


RESULTS_EXPERIMENT = '''
import numpy as np
import flonon_ti as fl
from flonon_ti.experiments import _common as C
def run(path, quick=False):
    a = fl.simulate(n_flyers=2, t_end=1.0, save_every=0.1, m_star=[0.16, 0.3])
    b = fl.simulate(n_flyers=3, t_end=0.5, save_every=0.1, spacing=0.2, collision_spacing=0.5)  # collides at once
    with C.output_file(path, experiment="two", figure="Fig. 0", quick=quick, parameters={"masses": [0.16, 0.3]},
                       description="two ensembles") as f:
        C.put_result(f.create_group("pairs"), a, description="two masses")
        C.put_result(f.create_group("crash").create_group("result"), b, description="too close")
        C.put(f, "m_star", [0.16, 0.3], "", "mass number", "m_star")
def plot(h5_path, png_path):
    with open(png_path, "wb") as f:
        f.write(b"\\\\x89PNG fake")
def headline(h5_path):
    return {"n": float(fl.load(h5_path, group="pairs").n_formations)}
'''


def test_info_load_and_plot_read_a_reproduce_file(tmp_path, capsys, monkeypatch, flonon):
    from flonon_ti.experiments import registry
    (tmp_path / "two_experiment.py").write_text(RESULTS_EXPERIMENT)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "EXPERIMENTS", {"two": registry.Experiment("two_experiment", "two", 1, 1)})
    folder = tmp_path / "figs"
    status, _, err = flonon("reproduce", "two", "--quick", "-o", folder, "--quiet")
    assert status == 0, err
    h5 = folder / "two.h5"
    status, text, err = flonon("info", h5)
    assert status == 0 and err == "", err
    lines = text.splitlines()
    assert lines[0].startswith(f"{h5}: flonon_ti ") and " experiment file (format 4), created " in lines[0]
    assert "  experiment: two (Fig. 0), quick size" in lines
    assert "  parameters:" in lines and "    masses = [0.16, 0.3]" in lines
    assert "    /pairs: formations: 2, flyers: 2, saves: 11, units: dimensionless; status: ok 2" in lines
    assert "    /crash/result: formations: 1, flyers: 3, saves: 6, units: dimensionless; status: collision 1" in lines
    assert any(line.split()[:2] == ["/pairs/X", "(2,"] and line.endswith("leader amplitudes A") for line in lines)
    with pytest.raises(ValueError, match=r"holds 2 Results; name one with group=: crash/result, pairs"):
        fl.load(h5)
    assert fl.load(h5, group="crash/result").status.tolist() == ["collision"]
    status, out, err = flonon("plot", h5, "-o", tmp_path / "p.png")
    assert status == 2 and err == (f"flonon: error: plot: {h5}: holds 2 Results; name one with group=: "
                                   "crash/result, pairs; pass --group NAME\n")
    status, out, err = flonon("plot", h5, "--group", "pairs", "-o", tmp_path / "p.png")
    assert status == 0 and out.strip() == str(tmp_path / "p.png"), err
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "p.png").stat().st_size > 5000
    status, _, err = flonon("plot", h5, "--group", "nope")
    assert status == 2 and err.count("\n") == 1 and "its Result groups: crash/result, pairs" in err
    status, _, err = flonon("plot", h5, "--group", "crash/result")       # ended at its first save
    assert status == 2 and "no formation" in err and err.count("\n") == 1


def test_plot_group_on_a_run_file_is_one_line_exit_2(tmp_path, capsys, flonon):
    cfg = write(tmp_path, PAIR)
    out = tmp_path / "pair.h5"
    assert flonon("run", cfg, "-o", out, "--quiet")[0] == 0
    status, _, err = flonon("plot", out, "--group", "x")
    assert status == 2 and err == f"flonon: error: plot: {out} is a result file, which has no Result groups; " \
                                  "drop --group x\n"
