"""A config names a Physics class: ``physics = "FILE.py:CLASS"`` (or "MODULE:CLASS") plus [physics_args].

`flonon run` and `flonon sweep` (two spawned Dask workers, which re-create
the instance from the spec) must equal one ``fl.simulate(..., physics=...)``
call made here with the class imported separately, bit for bit; every bad
spec is a one-line message naming the key, exit status 2 (a ValueError from
the Python loader).  One law on a small problem: its kernel compiles twice on
a cold Taichi cache (in the `flonon run` process, whose cache the workers
reuse, and in this one), about 25 s each; a few seconds in all when warm.
"""

import dataclasses
import importlib.util
import json
import math
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import cli
from flonon_ti.config import PhysicsSpec, load_config, parse_config
from flonon_ti.sweep_engine import plan_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FLONON = os.path.join(os.path.dirname(sys.executable), "flonon")

LAWS = '''
import flonon_ti as fl
from flonon_ti.backend import ti

SCALE = 2.0


@ti.data_oriented
class QuadraticDrag(fl.Physics):
    """Pressure drag c U|U| instead of skin friction."""

    def __init__(self, coefficient):
        if coefficient <= 0:
            raise ValueError(f"coefficient must be > 0, got {coefficient}")
        self.coefficient = coefficient

    @ti.func
    def drag(self, drag_coeff, speed):
        return self.coefficient * speed * ti.abs(speed)


@ti.data_oriented
class WrongSignature(fl.Physics):
    @ti.func
    def drag(self, speed):
        return speed


@ti.data_oriented
class DoesNotCompile(fl.Physics):
    @ti.func
    def drag(self, drag_coeff, speed):
        return no_such_name * speed


class NotPhysics:
    pass
'''

CONFIG = """\
n_flyers = 3
t_end = 20.0
dt = 0.01
save_every = 0.5
stats_every = 10.0
physics = "laws/my_laws.py:QuadraticDrag"

[physics_args]
coefficient = 0.25

[sweep]
chunk_size = 2

[sweep.grid]
spacing = [1.1, 1.2, 1.3, 1.4]
"""

# Per-chunk bookkeeping differs between one run and a chunked sweep.
CHUNKING = ("sweep/chunk_pid", "sweep/chunk_rss_bytes", "sweep/chunk_seconds", "sweep/chunk_snode_trees",
            "sweep/chunk_start", "sweep/done", "sweep/chunk", "sweep/chunk_boundary")   # the last two: dimensions


@pytest.fixture
def project(tmp_path):
    """tmp_path/laws/my_laws.py and tmp_path/c.toml naming it relative to the config."""
    (tmp_path / "laws").mkdir()
    (tmp_path / "laws" / "my_laws.py").write_text(LAWS)
    (tmp_path / "c.toml").write_text(CONFIG)
    return tmp_path


def own_import(path):
    """The laws file imported here, independently of the config machinery (another class object)."""
    spec = importlib.util.spec_from_file_location("test_config_physics_laws", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset) else None)
    return {k: v for k, v in out.items() if k not in CHUNKING}


def assert_file_equals(path, ref):
    back = fl.load(path)
    assert np.array_equal(back.t, ref.t)
    for name in ("X", "U", "event_time"):
        assert np.array_equal(getattr(back, name), getattr(ref, name), equal_nan=True), name
    assert list(back.status) == list(ref.status)
    for name, value in ref.stats.items():
        assert np.array_equal(back.stats[name], value, equal_nan=True), name


def test_run_and_sweep_naming_a_physics_file_equal_simulate_in_process(project, capsys, monkeypatch, flonon):
    elsewhere = project / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)                       # the path is relative to the config, not the cwd
    cfg = project / "c.toml"
    config = load_config(cfg)
    assert config.physics == PhysicsSpec(
        text="laws/my_laws.py:QuadraticDrag", class_name="QuadraticDrag",
        path=str(project / "laws" / "my_laws.py"), args={"coefficient": 0.25}, digest=config.physics.digest)

    # Through the entry point first: its process compiles the laws and leaves them in
    # Taichi's offline cache, where the sweep's spawned workers find them.
    run, sweep = project / "run.h5", project / "sweep.h5"
    done = subprocess.run([FLONON, "run", str(cfg), "-o", str(run), "--quiet"], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    status, _, err = flonon("sweep", cfg, "-o", sweep, "--workers", 2, "--quiet")
    assert status == 0, err

    mine = own_import(project / "laws" / "my_laws.py").QuadraticDrag(0.25)
    plan = plan_sweep(config)
    ref = fl.simulate(**{**plan.kwargs_for(0, plan.n_formations), "physics": mine})
    a = math.pi**2 * 0.375 / (2 * 0.16)                # the law matters: U* from a <V^2> = c U^2
    assert abs(ref.stats["U_mean"][0, -1, 0] / math.sqrt(a * 0.5 / 0.25) - 1) < 0.01
    assert_file_equals(run, ref)
    assert_file_equals(sweep, ref)
    a, b = datasets(run), datasets(sweep)
    assert sorted(a) == sorted(b)
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=a[name].dtype.kind == "f"), name

    with h5py.File(sweep, "r") as f:
        assert f.attrs["config_toml"] == CONFIG                          # the spec, verbatim
        assert json.loads(f.attrs["config"])["physics_args"] == {"coefficient": 0.25}
        pids = set(f["sweep/chunk_pid"][()])
        assert len(pids) == 2 and os.getpid() not in pids               # two spawned workers built it
        recorded = json.loads(f.attrs["physics"])
    with h5py.File(run, "r") as f:
        assert f.attrs["config_toml"] == CONFIG
        assert json.loads(f.attrs["physics"]) == recorded
    assert recorded["physics"] == "laws/my_laws.py:QuadraticDrag" and recorded["class"] == "QuadraticDrag"
    assert recorded["path"] == str(project / "laws" / "my_laws.py") and recorded["args"] == {"coefficient": 0.25}
    assert recorded["sha256"] == config.physics.digest


def test_one_instance_per_process_and_spec_and_the_spec_is_plain_data(project):
    import pickle
    a, b = load_config(project / "c.toml"), load_config(project / "c.toml")
    assert a.simulate["physics"] is b.simulate["physics"]              # one kernel per process
    assert isinstance(a.simulate["physics"], fl.Physics)
    spec = pickle.loads(pickle.dumps(a.physics))                       # what a worker receives
    assert spec == a.physics and spec.create() is a.simulate["physics"]
    other = load_config(project / "c.toml").physics
    assert other.create().coefficient == 0.25
    # The same class from an importable module; a module's class is named the same way.
    module = parse_config('physics = "flonon_ti.physics:Physics"\n', folder=project)
    assert type(module.simulate["physics"]) is fl.Physics and module.physics.module == "flonon_ti.physics"


def test_edited_laws_are_refused_by_a_worker_and_change_the_fingerprint(project):
    config = load_config(project / "c.toml")
    before = plan_sweep(config).fingerprint
    path = project / "laws" / "my_laws.py"
    path.write_text(LAWS.replace("SCALE = 2.0", "SCALE = 3.0"))
    stale = dataclasses.replace(config.physics, args={"coefficient": 0.5})     # not built yet
    with pytest.raises(ValueError, match="physics.*changed since"):
        stale.create()
    assert plan_sweep(load_config(project / "c.toml")).fingerprint != before


def test_physics_cannot_be_swept(project):
    text = CONFIG + 'physics = ["a.py:A", "b.py:B"]\n'
    with pytest.raises(ValueError, match=r"sweep.grid.physics"):
        parse_config(text, folder=project)


BAD = [
    ("missing file", 'physics = "laws/nope.py:QuadraticDrag"', "nope.py"),
    ("missing module", 'physics = "no_such_module_for_flonon:QuadraticDrag"', "no_such_module_for_flonon"),
    ("missing class", 'physics = "laws/my_laws.py:Quadratic"', "Quadratic"),
    ("not a class", 'physics = "laws/my_laws.py:SCALE"', "SCALE"),
    ("not a Physics", 'physics = "laws/my_laws.py:NotPhysics"', "fl.Physics"),
    ("module class not a Physics", 'physics = "json:JSONDecoder"', "fl.Physics"),
    ("no class named", 'physics = "laws/my_laws.py"', "FILE.py:CLASS"),
    ("neither file nor module", 'physics = "laws/my_laws:QuadraticDrag"', ".py"),
    ("wrong type", "physics = 3", "string"),
    ("unknown argument", 'physics = "laws/my_laws.py:QuadraticDrag"\n[physics_args]\ncoefficent = 0.25',
     "coefficent"),
    ("missing argument", 'physics = "laws/my_laws.py:QuadraticDrag"', "coefficient"),
    ("argument refused", 'physics = "laws/my_laws.py:QuadraticDrag"\n[physics_args]\ncoefficient = -1.0',
     "coefficient must be > 0"),
    ("arguments not a table", 'physics = "laws/my_laws.py:QuadraticDrag"\nphysics_args = 1', "table"),
    ("arguments without physics", "[physics_args]\ncoefficient = 0.25", "no physics key"),
    ("wrong law signature", 'physics = "laws/my_laws.py:WrongSignature"', "physics.drag"),
    ("file does not import", 'physics = "laws/broken.py:QuadraticDrag"', "SyntaxError"),
]


@pytest.mark.parametrize("label,line,detail", BAD, ids=[b[0] for b in BAD])
def test_bad_physics_spec_is_one_line_naming_the_key_and_exit_status_2(project, capsys, label, line, detail, flonon):
    (project / "laws" / "broken.py").write_text("def oops(:\n")
    cfg = project / "bad.toml"
    cfg.write_text(f"n_flyers = 2\nt_end = 2.0\n{line}\n")
    with pytest.raises(ValueError, match="physics"):
        load_config(cfg)
    for command in ("run", "sweep"):
        where = ["--workers", 0] if command == "sweep" else []
        out = project / f"{command}.h5"
        status, text, err = flonon(command, cfg, "-o", out, *where, "--quiet")
        assert status == 2, (command, err)
        assert err.startswith("flonon: error: ") and err.count("\n") == 1, err
        assert "physics" in err and detail in err and "Traceback" not in err, err
        assert text == "" and not out.exists()


def test_laws_that_do_not_compile_are_one_line_and_exit_status_2(project, capsys, flonon):
    cfg = project / "bad.toml"
    cfg.write_text('n_flyers = 2\nt_end = 0.1\nphysics = "laws/my_laws.py:DoesNotCompile"\n')
    status, _, err = flonon("run", cfg, "-o", project / "o.h5", "--quiet")
    assert status == 2 and err.count("\n") == 1 and "physics" in err and "no_such_name" in err, err
    assert not (project / "o.h5").exists()


def test_the_example_config_names_the_example_laws():
    config = load_config(os.path.join(ROOT, "examples", "custom_physics.toml"))
    assert type(config.simulate["physics"]).__name__ == "PressureDrag"
    assert config.physics.path == os.path.join(ROOT, "examples", "custom_physics.py")
    assert config.simulate["physics"].coefficient == 0.25 and config.simulate["physics"].rate == 0.25
    plan_sweep(config).validate()
