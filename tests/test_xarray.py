"""Run and sweep files open in xarray (h5netcdf) with named dimensions and CF units; plain h5py still works."""

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.config import parse_config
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
        assert ds.status.values.tolist() == ["ok", "ok"]            # str, not bytes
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
        assert f["status"].asstr()[()].tolist() == ["ok", "ok"]
        assert f["X"].dims[2].label == "flyer" and f["parameters/spacing"].dims[1].label == "bond"
    assert plain == ["flyer_status", "status"]          # HDF5 cannot checksum variable-length strings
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
    assert root.X.dims == ("formation", "time", "flyer") and root.status.dtype.kind in "OU"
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
