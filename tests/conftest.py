"""Taichi is initialised once per test process, here, never at import; experiments run once per session."""

import pytest

import flonon_ti as fl
from flonon_ti.experiments import registry


@pytest.fixture(scope="session", autouse=True)
def taichi_cpu():
    fl.init("cpu")
    yield


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """Run an experiment once per session (quick size); return (numbers, folder)."""
    cache = {}

    def get(name):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            cache[name] = (registry.reproduce(name, out, quick=True), out)
        return cache[name]

    return get


@pytest.fixture(scope="session")
def check_experiment_outputs():
    """The shared checks of an experiment's outputs, as a function (see :func:`_check_experiment_outputs`)."""
    return _check_experiment_outputs


def _check_experiment_outputs(name, out, runtime_limit_s):
    """The checks every registered experiment's outputs share; returns (the JSON numbers, the h5 path).

    DIR/NAME.{h5,png,json} exist and are not empty, the JSON holds plain numbers
    and a quick runtime below the limit, and the HDF5 file describes itself:
    package, experiment, quick size, the parameter block, kind "experiment",
    and ``long_name``/``units``/named axes on every dataset.
    """
    import json
    import os

    import h5py

    from flonon_ti.experiments import _common

    for ext in ("h5", "png", "json"):
        assert os.path.getsize(os.path.join(out, f"{name}.{ext}")) > 0
    with open(os.path.join(out, f"{name}.json")) as f:
        stored = json.load(f)
    # Numbers, or a list of numbers (rare_failure's intensities).
    assert all(isinstance(v, (int, float)) or (isinstance(v, list) and all(isinstance(x, (int, float)) for x in v))
               for v in stored.values())
    assert stored["runtime_s"] < runtime_limit_s
    h5 = os.path.join(out, f"{name}.h5")
    with h5py.File(h5, "r") as f:
        assert f.attrs["package"] == "flonon_ti"
        assert f.attrs["experiment"] == name
        assert bool(f.attrs["quick"])
        assert isinstance(json.loads(f.attrs["parameters"]), dict)
        assert f.attrs["kind"] == "experiment"
        missing = []
        f.visititems(lambda path, obj: missing.append(path) if not _common.described(obj) else None)
    assert not missing
    return stored, h5


@pytest.fixture
def flonon(capsys):
    """Run ``flonon ARGV`` in this process: ``flonon(*argv) -> (exit status, stdout, stderr)``."""
    from flonon_ti import cli

    def run(*argv):
        status = cli.main([str(a) for a in argv])
        captured = capsys.readouterr()
        return status, captured.out, captured.err

    return run

