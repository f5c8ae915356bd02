"""A sweep's random streams: each formation keyed by the sweep seed and its index, whatever runs it.

A gusty sweep computed in chunks of one on two Dask worker processes, the
same sweep in one chunk in this process, and one ``simulate`` call given the
documented seeds (``sweep_engine.formation_seeds``) hold the same trajectories,
bit for bit: the noise depends neither on the chunking nor on the worker, and
repeats differ.
"""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.sweep_engine import formation_seeds

KEYWORDS = dict(n_flyers=3, t_end=20.0, save_every=0.5, forcing=(fl.Gust("followers", 0.05, 1.0),))


def test_gusty_sweep_equals_one_call_with_the_documented_seeds(tmp_path):
    grid = {"spacing": [1.1, 1.3]}
    chunked = fl.sweep(grid=grid, repeats=3, seed=9, chunk_size=1, workers=2, out=tmp_path / "a.h5",
                       progress=False, **KEYWORDS)
    fl.sweep.close()
    whole = fl.sweep(grid=grid, repeats=3, seed=9, workers=0, out=tmp_path / "b.h5", progress=False, **KEYWORDS)
    direct = fl.simulate(spacing=np.repeat(grid["spacing"], 3)[:, None], seed=formation_seeds(9, 0, 6), **KEYWORDS)
    for res in (chunked.result, whole.result):
        assert np.array_equal(res.X, direct.X, equal_nan=True)
        assert np.array_equal(res.U, direct.U, equal_nan=True)
    assert np.array_equal(chunked.result.parameters["seed"], formation_seeds(9, 0, 6))
    # Repeats of one grid point see different gusts; another sweep seed gives other ones.
    assert not np.array_equal(direct.X[0], direct.X[1])
    other = fl.simulate(spacing=np.repeat(grid["spacing"], 3)[:, None], seed=formation_seeds(10, 0, 6), **KEYWORDS)
    assert not np.array_equal(other.X, direct.X)


def test_sweep_survival_gives_one_curve_per_grid_point(tmp_path):
    import scipy.stats
    from flonon_ti import stats
    kw = dict(n_flyers=2, t_end=40.0, save_every=None,
              forcing=(fl.Impulse(1, 0.0, 20.0, 2.0, 0.5),))
    res = fl.sweep(grid={"forcing[0].magnitude": [-1.6, 0.0]}, random={"forcing[0].t0": {"uniform": [5.0, 30.0]}},
                   repeats=6, seed=2, workers=0, out=tmp_path / "life.h5", progress=False, **kw)
    life = res.survival()
    assert list(life.n.values) == [6, 6] and list(life.n_failed.values) == [6, 0]
    # The kicked cell: every formation fails; the median is the middle of its lifetimes,
    # as SciPy's own Kaplan-Meier (no censoring) gives it.
    times = np.sort(res.result.event_time[:6])
    km = scipy.stats.ecdf(times).sf
    assert life.median_lifetime.values[0] == pytest.approx(times[2])
    assert km.evaluate(times[2]) == pytest.approx(0.5)
    assert np.isinf(life.median_lifetime.values[1])           # the calm cell never reaches 1/2
    assert isinstance(life.attrs["curves"][0], stats.Survival)
