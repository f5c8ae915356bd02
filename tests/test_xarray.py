"""Run and sweep files open in xarray (h5netcdf) with named dimensions and CF units; plain h5py still works."""

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.config import parse_config
from flonon_ti.outcomes import NAMES
from flonon_ti.runs import run_config

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

SWEEP = """
n_flyers = 3
t_end = 0.5
dt = 0.01
save_every = 0.1
stats_every = 0.25

[sweep]
repeats = 2
seed = 1

[sweep.grid]
spacing = [1.2, 1.3]
m_star = [0.16, 0.3, 0.5]

[sweep.random]
phase = {uniform = [0.0, 1.0], flyers = [2, 3]}
"""


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("xr") / "run.h5"
    res = fl.simulate(n_flyers=3, t_end=1.0, save_every=0.1, stats_every=0.5, m_star=[0.16, 0.2])
    res.to_hdf5(path)
    return path, res


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("xr") / "sweep.h5"
    res = run_config(parse_config(SWEEP), path, quiet=True)
    return path, res


def flag_names(var):
    """A CF flag variable's values as their meanings, read from its own attributes only."""
    meanings = dict(zip(np.asarray(var.attrs["flag_values"]).tolist(), var.attrs["flag_meanings"].split()))
    return [meanings[v] for v in np.asarray(var.values).ravel().tolist()]


def no_phony(ds):
    assert not [d for d in ds.dims if str(d).startswith("phony_dim")], dict(ds.sizes)


def test_run_file_has_named_dims_units_and_strings(run_file):
    path, res = run_file
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        no_phony(ds)
        assert dict(ds.sizes) == {"formation": 2, "time": 11, "flyer": 3}
        assert ds.X.dims == ("formation", "time", "flyer") and ds.X.attrs["units"] == "leader amplitudes A"
        assert ds.U.attrs["units"] == "A f" and ds.event_flyer.attrs["units"] == "1"
        assert "t" in ds.coords and ds.t.dims == ("time",) and ds.t.attrs["units"] == "leader flapping periods"
        np.testing.assert_allclose(ds.t.values, np.arange(11) * 0.1, rtol=0, atol=1e-12)
        assert flag_names(ds.status) == ["ok", "ok"]                # CF flags name the codes
        assert ds.status.dtype == np.uint8 and ds.flyer_status.dims == ("formation", "flyer")
        assert np.array_equal(ds.X.values, res.X, equal_nan=True)
        assert "long_name" in ds.X.attrs
    tree = xr.open_datatree(path, engine="h5netcdf")
    stats, params = tree["stats"].ds, tree["parameters"].ds
    assert stats.S_mean.dims == ("formation", "window", "flyer") and stats.sizes["window"] == 2
    assert stats.S_mean.attrs["units"] == "upstream wavelengths U/f" and "t" in stats.coords
    assert params.spacing.dims == ("formation", "bond") and params.sizes["bond"] == 2
    assert params.phase.dims == ("formation", "flyer") and params.phase.attrs["units"] == "rad"
    for node in tree.subtree:
        no_phony(node.ds)
    tree.close()


def test_every_dataset_is_checksummed_and_h5py_reads_it(run_file):
    path, res = run_file
    plain = []
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: plain.append(name)
                     if isinstance(obj, h5py.Dataset) and not obj.fletcher32 else None)
        assert f["status"][()].tolist() == [NAMES.index("ok")] * 2        # codes
        assert f["status"].attrs["flag_meanings"].split()[:len(NAMES)] == list(NAMES)
        assert f["X"].dims[2].label == "flyer" and f["parameters/spacing"].dims[1].label == "bond"
    assert plain == []                                  # outcome codes are checksummed like the rest
    back = fl.load(path)
    assert back.status.tolist() == ["ok", "ok"] and np.array_equal(back.X, res.X, equal_nan=True)


def test_sweep_file_has_its_axes_as_coordinates(sweep_file):
    path, res = sweep_file
    tree = xr.open_datatree(path, engine="h5netcdf")
    axes = tree["sweep/axes"].ds
    assert axes.spacing.dims == ("spacing",) and axes.spacing.values.tolist() == [1.2, 1.3]
    assert axes.m_star.values.tolist() == [0.16, 0.3, 0.5] and "m_star" in axes.coords
    sweep = tree["sweep"].ds
    assert sweep.point.dims == ("formation",) and sweep.sizes["formation"] == 12
    assert sweep.done.dims == ("chunk",) and sweep.chunk_start.dims == ("chunk_boundary",)
    assert tree["sweep/random"].ds.phase.dims == ("formation", "flyer")
    assert tree["sweep/grid"].ds.spacing.values.tolist() == [1.2] * 6 + [1.3] * 6
    root = tree.ds
    assert root.X.dims == ("formation", "time", "flyer") and root.status.dtype == np.uint8
    for node in tree.subtree:
        no_phony(node.ds)
    tree.close()


def test_result_to_xarray_matches_the_result(run_file):
    _, res = run_file
    ds = res.to_xarray()
    assert ds.X.dims == ("formation", "time", "flyer") and np.array_equal(ds.X.values, res.X, equal_nan=True)
    assert ds.flyer.values.tolist() == [1, 2, 3] and ds.t.values.tolist() == res.t.tolist()
    assert ds.m_star.values.tolist() == [0.16, 0.2] and ds.spacing.dims == ("formation", "bond")
    assert ds.X.attrs["units"] == "leader amplitudes A" and ds.S_mean.dims == ("formation", "window", "flyer")
    assert ds.status.values.tolist() == ["ok", "ok"]


# ----------------------------------------------------------------- experiment (reproduce) files

def two_results():
    a = fl.simulate(n_flyers=2, t_end=0.5, save_every=0.1, stats_every=0.25, m_star=[0.16, 0.2, 0.3])
    b = fl.simulate(n_flyers=3, t_end=0.3, save_every=0.1, spacing=[1.2, 1.3])
    return a, b


@pytest.fixture(scope="module")
def experiment_file(tmp_path_factory):
    """A file written as ``flonon reproduce`` writes one: two Result groups and derived arrays."""
    from flonon_ti.experiments import _common as C
    path = tmp_path_factory.mktemp("xr") / "exp.h5"
    a, b = two_results()
    with C.output_file(path, experiment="fake", figure="Fig. 0", quick=True, parameters={"n": 3, "s": [1.2]},
                       description="two ensembles") as f:
        C.put_result(f.create_group("runs"), a, description="three masses")
        C.put_result(f.create_group("twin").create_group("result"), b, trajectories=False, description="one")
        g = f.create_group("summary")
        C.put(g, "m_star", [0.16, 0.2, 0.3], "", "mass number", "m_star")
        C.put(g, "gap", np.ones((3, 6)), "cm", "gaps", "m_star, save")
        C.put(g, "label", np.array(["a", "bb", "ccc"]), "", "labels", "m_star")
        C.put(g, "cells", np.arange(4.0), "A", "cell centres", "cell")
    return path, a, b


def test_experiment_file_has_named_dims_units_and_result_groups(experiment_file):
    path, a, b = experiment_file
    tree = xr.open_datatree(path, engine="h5netcdf")
    assert tree.attrs["kind"] == "experiment" and tree.attrs["package"] == "flonon_ti"
    assert tree.attrs["format_version"] == fl.store.FORMAT_VERSION and "Result group" in tree.attrs["layout"]
    runs = tree["runs"].ds
    assert dict(runs.sizes) == {"formation": 3, "time": 6, "flyer": 2}
    assert runs.X.dims == ("formation", "time", "flyer") and runs.X.attrs["units"] == "leader amplitudes A"
    assert "t" in runs.coords and flag_names(runs.status) == ["ok"] * 3
    assert tree["runs/stats"].ds.S_mean.dims == ("formation", "window", "flyer")
    twin = tree["twin/result"].ds
    assert dict(twin.sizes) == {"formation": 1, "time": 0, "flyer": 3}       # trajectories dropped
    assert tree["twin/result/parameters"].ds.spacing.dims == ("formation", "bond")
    summary = tree["summary"].ds
    assert summary.gap.dims == ("m_star", "time") and summary.gap.attrs["units"] == "cm"
    assert summary.m_star.values.tolist() == [0.16, 0.2, 0.3] and "m_star" in summary.coords
    assert summary.label.values.tolist() == ["a", "bb", "ccc"] and summary.cells.dims == ("cell",)
    assert summary.m_star.attrs == {"long_name": "mass number", "units": "1"}
    for node in tree.subtree:
        no_phony(node.ds)
        for var in node.ds.variables.values():
            assert "long_name" in var.attrs and ("units" in var.attrs or var.dtype.kind in "OU"), var
    tree.close()
    with xr.open_dataset(path, engine="h5netcdf", group="runs") as ds:
        no_phony(ds)
        assert np.array_equal(ds.U.values, a.U, equal_nan=True)


ROOT_LAYOUT = ["U", "X", "event_flyer", "event_time", "failed", "flyer_event_time", "flyer_status", "invalid",
               "n_alive", "parameters", "stats", "stats/t", "status", "t"]


def layout(group):
    """Names of a group's variables (dimensions without values left out), recursively, sorted."""
    from flonon_ti.store import NOT_A_VARIABLE
    names = []
    group.visititems(lambda name, obj: None if isinstance(obj, h5py.Dataset) and (
        NOT_A_VARIABLE in str(obj.attrs.get("NAME", b"")) or name.startswith("parameters/")
        or (name.startswith("stats/") and name != "stats/t")) else names.append(name))
    return sorted(names)


def test_run_file_layout(run_file):
    with h5py.File(run_file[0], "r") as f:
        assert layout(f) == ROOT_LAYOUT


def test_experiment_file_reads_like_the_package_files_in_h5py(experiment_file):
    from flonon_ti.experiments import _common as C
    path, a, b = experiment_file
    with h5py.File(path, "r") as f:
        unchecked = []
        f.visititems(lambda name, obj: unchecked.append(name)
                     if isinstance(obj, h5py.Dataset) and obj.ndim and not obj.fletcher32 else None)
        assert sorted(unchecked) == ["summary/label"]          # a variable-length string of the experiment
        for name in ("runs", "twin/result"):           # the same layout a result file has at its root
            assert layout(f[name]) == ROOT_LAYOUT, name
            assert f[name].attrs["kind"] == "result" and f[name].attrs["units"] == "dimensionless"
        assert C.get(f["summary"], "label").tolist() == ["a", "bb", "ccc"]
        assert sorted(C.read_group(f["summary"])) == ["cells", "gap", "label", "m_star"]
        assert C.get(f["runs"], "status").tolist() == ["ok"] * 3
    with pytest.raises(ValueError) as info:
        fl.load(path)
    assert str(info.value) == f"{path}: holds 2 Results; name one with group=: runs, twin/result"
    back = fl.load(path, group="runs")
    assert np.array_equal(back.X, a.X, equal_nan=True) and back.status.tolist() == ["ok"] * 3
    assert back.parameters["m_star"].tolist() == [0.16, 0.2, 0.3] and back.t_stats.tolist() == [0.25, 0.5]
    twin = fl.load(path, group="/twin/result")
    assert twin.X.shape == (1, 0, 3) and twin.parameters["spacing"].tolist() == [[1.2, 1.3]]
    with pytest.raises(ValueError, match="no Result group 'summary'; its Result groups: runs, twin/result"):
        fl.load(path, group="summary")


def test_load_keeps_its_checks_in_result_groups(experiment_file, tmp_path):
    import shutil
    path = tmp_path / "bad.h5"
    shutil.copy(experiment_file[0], path)
    with h5py.File(path, "r+") as f:
        del f["runs/event_time"]
        f.create_dataset("runs/event_time", data=np.zeros(4))
        del f["twin/result/n_alive"]
        (tmp_path / "ext.bin").write_bytes(np.zeros(1, "i8").tobytes())
        f.create_dataset("twin/result/n_alive", shape=(1,), dtype="i8", external=[(str(tmp_path / "ext.bin"), 0, 8)])
    with pytest.raises(ValueError) as info:
        fl.load(path, group="runs")
    assert str(info.value) == (f"{path}: /runs/event_time: shape (4,) does not fit X's formations "
                               "(expected (3,))")
    with pytest.raises(ValueError, match=r"/twin/result/n_alive: the data is stored in external files"):
        fl.load(path, group="twin/result")


def test_run_file_refuses_a_group(run_file):
    path, _ = run_file
    with pytest.raises(ValueError, match="holds one Result at its root; it has no group 'x'"):
        fl.load(path, group="x")


def test_a_reproduce_file_opens_in_xarray_and_loads(tmp_path):
    from flonon_ti.experiments import registry
    registry.reproduce("pair", tmp_path, quick=True)
    path = tmp_path / "pair.h5"
    tree = xr.open_datatree(path, engine="h5netcdf")
    assert tree["ensemble"].ds.X.dims == ("formation", "time", "flyer")
    assert tree["ensemble"].ds.X.attrs["units"] == "cm" and tree["summary"].ds.gap.dims == ("formation",)
    assert tree["summary"].ds.sizes["formation"] == tree["ensemble"].ds.sizes["formation"] == 27
    for node in tree.subtree:
        no_phony(node.ds)
    tree.close()
    res = fl.load(path)                                   # its one Result group
    assert res.n_formations == 27 and res.units == "cgs" and set(res.status) == {"ok"}
