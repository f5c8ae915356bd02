"""One installed name: pyproject maps continuum/ and experiments/ into flonon_ti."""

import importlib
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_pyproject_installs_only_flonon_ti():
    from setuptools.config.pyprojecttoml import read_configuration
    tool = read_configuration(os.path.join(ROOT, "pyproject.toml"))["tool"]["setuptools"]
    packages = tool["packages"]
    assert sorted(packages) == ["flonon_ti", "flonon_ti.continuum", "flonon_ti.experiments"]
    assert tool["package-dir"] == {"flonon_ti": "flonon_ti", "flonon_ti.continuum": "continuum",
                                   "flonon_ti.experiments": "experiments"}
    for folder in tool["package-dir"].values():
        assert os.path.isfile(os.path.join(ROOT, folder, "__init__.py"))
    # Every package of the tree is listed (a new sub-folder would be left out of the wheel).
    for folder in ("flonon_ti", "continuum", "experiments"):
        subdirs = [d for d in os.listdir(os.path.join(ROOT, folder))
                   if os.path.isfile(os.path.join(ROOT, folder, d, "__init__.py"))]
        assert subdirs == [], (folder, subdirs)


def test_checkout_serves_the_installed_names():
    registry = importlib.import_module("flonon_ti.experiments.registry")
    solver = importlib.import_module("flonon_ti.continuum.solver")
    assert registry.__file__ == os.path.join(ROOT, "experiments", "registry.py")
    assert solver.__file__ == os.path.join(ROOT, "continuum", "solver.py")
    for name, path in ((n, e.module) for n, e in registry.EXPERIMENTS.items()):
        assert path == f"flonon_ti.experiments.{name}"
        assert os.path.isfile(os.path.join(ROOT, "experiments", f"{name}.py"))


def test_no_bare_top_level_imports():
    # After an install the bare names do not exist, so nothing may import them.
    for folder in ("flonon_ti", "continuum", "experiments", "tests"):
        for name in os.listdir(os.path.join(ROOT, folder)):
            if name.endswith(".py"):
                with open(os.path.join(ROOT, folder, name)) as f:
                    for line in f:
                        s = line.strip()
                        assert not s.startswith(("from experiments", "import experiments",
                                                 "from continuum", "import continuum")), (name, s)


def test_a_run_prints_nothing_to_stdout():
    # A library call (and a CLI whose stdout is data) must not carry Taichi's
    # "[Taichi] Starting on arch=..." line.
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", "import flonon_ti as fl; fl.simulate(n_flyers=2, t_end=0.1)"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout == ""
