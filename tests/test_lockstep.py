"""The lockstep kernel: the scalar kernel's results to the bit, events and hand-overs included."""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import ensemble
from flonon_ti.ensemble import lockstep_applies, run
from flonon_ti.history import KNOT_SIZE, LANES, by_formation, in_lanes
from flonon_ti.params import DEFAULT_SEPARATION_SPACING, build_problem
from flonon_ti.physics import Physics
from flonon_ti.reference import reference_run
from flonon_ti.stepper import SLOPE_RING, slopes_from_ring, slopes_in_ring

OUTPUTS = ("X", "U", "status", "event_time", "event_flyer", "n_alive", "flyer_status", "flyer_event_time")


def both_kernels(monkeypatch, **kw):
    """(scalar result, lockstep result) of one problem."""
    problem = build_problem(kw)
    assert lockstep_applies(problem, ensemble.DEFAULT_PHYSICS)
    monkeypatch.setattr(ensemble, "LOCKSTEP", False)
    scalar = run(problem)
    monkeypatch.setattr(ensemble, "LOCKSTEP", True)
    return scalar, run(problem)


def assert_same(a, b):
    for name in OUTPUTS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert np.array_equal(x, y), name


def spread(e, seed, width):
    return (7 / 6 * (1 + width * np.random.default_rng(seed).uniform(-1, 1, e)))[:, None]


@pytest.mark.parametrize("method", ["ab4", "abm6"])
def test_steady_chains_equal_the_scalar_kernel_bit_for_bit(monkeypatch, method):
    # 2 whole groups and 5 formations left over, launched in short chunks.
    monkeypatch.setattr(ensemble, "LOCKSTEP_LAUNCH_FACTOR", 1)
    monkeypatch.setattr(ensemble, "FLYER_STEPS_PER_LAUNCH", 20_000)
    scalar, lockstep = both_kernels(monkeypatch, method=method, n_flyers=5, t_end=30.0, dt=0.01, save_every=0.5,
                                    spacing=spread(2 * LANES + 5, 1, 0.01), m_star=0.16, re_f=1500.0, a_star=0.375)
    assert np.all(scalar.status == "ok")
    assert_same(scalar, lockstep)


@pytest.mark.parametrize("method", ["ab4", "abm6"])
def test_failing_chains_hand_over_and_equal_the_scalar_kernel(monkeypatch, method):
    # Collisions, separations and stalls in different lanes at different
    # steps (and chains that hold), each handed to the scalar code.
    e = 3 * LANES
    kind = np.arange(e) % 3
    scalar, lockstep = both_kernels(
        monkeypatch, method=method, n_flyers=8, t_end=60.0, dt=0.01, save_every=1.0,
        spacing=np.random.default_rng(5).uniform(1.0, 1.35, (e, 7)), m_star=np.where(kind == 2, 0.04, 0.16),
        re_f=1500.0, a_star=0.375, separation_spacing=np.where(kind == 0, 1.15, DEFAULT_SEPARATION_SPACING),
        stall_speed=np.where(kind == 1, 7.45, 0.0))
    assert len({"ok", "collision", "separation", "stall"} & set(scalar.status)) >= 3
    assert np.unique(scalar.event_time[scalar.status != "ok"]).size > 3     # events at many steps
    assert_same(scalar, lockstep)


@pytest.mark.parametrize("method", ["ab4", "abm6"])
@pytest.mark.parametrize("flyers", ["followers", "all", 3])
def test_gusty_chains_equal_the_scalar_kernel_bit_for_bit(monkeypatch, method, flyers):
    # A Gust per formation (its flyers, intensities and t_on differ by lane; gusts strong enough
    # in some lanes to break the chain and hand it over), in short chunks, with 6 flyers (two blocks).
    monkeypatch.setattr(ensemble, "LOCKSTEP_LAUNCH_FACTOR", 1)
    monkeypatch.setattr(ensemble, "FLYER_STEPS_PER_LAUNCH", 30_000)
    e = 2 * LANES + 3
    g = np.random.default_rng(8)
    who = flyers if isinstance(flyers, str) else g.integers(1, 7, e)
    gust = fl.Gust(who, g.choice([0.0, 0.02, 0.3], e), g.uniform(0.3, 2.0, e), t_on=g.choice([0.0, 0.05, 4.0], e))
    scalar, lockstep = both_kernels(monkeypatch, method=method, n_flyers=6, t_end=20.0, dt=0.01, save_every=0.5,
                                    spacing=spread(e, 2, 0.01), seed=g.integers(0, 2**64, e, dtype=np.uint64),
                                    forcing=(gust,))
    if flyers == "followers":
        assert "ok" in set(scalar.status) and len(set(scalar.status)) > 1      # some chains broke
    assert_same(scalar, lockstep)


@pytest.mark.parametrize("method", ["ab4", "abm6"])
def test_a_lane_agrees_with_the_numpy_twin(method):
    kw = dict(method=method, n_flyers=3, t_end=6.0, dt=0.01, save_every=0.25)
    problem = build_problem(dict(kw, spacing=np.full((LANES, 1), 1.25)))
    assert lockstep_applies(problem, ensemble.DEFAULT_PHYSICS)
    one = build_problem(dict(kw, spacing=1.25))
    twin = reference_run(one)
    res = run(problem)
    assert np.max(np.abs(res.X[0] - twin["X"])) <= 1e-12 * np.max(np.abs(twin["X"]))
    assert np.all(res.X == res.X[:1])     # the eight lanes, stepped side by side, the same to the bit


def test_one_thread_equals_two(monkeypatch):
    kw = dict(n_flyers=4, t_end=20.0, dt=0.01, save_every=1.0, spacing=spread(2 * LANES, 3, 0.02))
    two = run(build_problem(kw))
    fl.init("cpu", threads=1)
    try:
        one = run(build_problem(kw))
    finally:
        fl.init("cpu")
    assert_same(one, two)


@pytest.mark.parametrize("change", [dict(geometry="cyclic", length=40.0), dict(method="rk4"), dict(tau=1.5),
                                    dict(forcing=(fl.DC(2, 0.1),)), dict(stats_every=1.0), dict(n_formations=LANES - 1)])
def test_other_runs_take_the_scalar_kernel(change):
    kw = dict(n_flyers=3, t_end=4.0, dt=0.01, save_every=1.0, spacing=np.full((LANES, 1), 1.25))
    if "n_formations" in change:
        kw["spacing"] = np.full((change.pop("n_formations"), 1), 1.25)
    kw.update(change)
    assert not lockstep_applies(build_problem(kw), ensemble.DEFAULT_PHYSICS)


def test_a_user_physics_takes_the_scalar_kernel():
    class Mine(Physics):
        pass
    problem = build_problem(dict(n_flyers=3, t_end=4.0, dt=0.01, spacing=np.full((LANES, 1), 1.25)))
    assert lockstep_applies(problem, ensemble.DEFAULT_PHYSICS)
    assert not lockstep_applies(problem, Mine())


def test_the_lane_layout_puts_a_groups_numbers_side_by_side():
    # 13 formations: a whole group and a padded one.  Flyer n's ring slot s,
    # entry c of formation g LANES + m is row ((g N + n) L + s) 6 + c, lane m.
    e, n, length = 13, 3, 4
    values = np.random.default_rng(0).standard_normal((e, n, length, KNOT_SIZE))
    lanes = in_lanes(values)
    assert lanes.shape == (2 * n * length * KNOT_SIZE, LANES)
    g, m = divmod(9, LANES)
    assert lanes[((g * n + 2) * length + 3) * KNOT_SIZE + 5, m] == values[9, 2, 3, 5]
    assert np.all(lanes.reshape(2, -1, LANES)[1, :, e - LANES:] == 0.0)     # the padding
    assert np.array_equal(by_formation(lanes, e).reshape(values.shape), values)


def test_the_acceleration_ring_keeps_the_newest_first():
    # Before step k, slot (k - m) mod SLOPE_RING holds the m-th newest.
    f = np.random.default_rng(1).standard_normal((2, 3, 6))
    ring = slopes_in_ring(f, 13)
    assert np.array_equal(ring[..., (13 - 2) % SLOPE_RING], f[..., 2])
    assert np.array_equal(slopes_from_ring(ring, 13, 6), f)
    # A step writes its acceleration one slot on: the ring then holds the next step's.
    ring[..., 14 % SLOPE_RING] = 7.0
    assert np.array_equal(slopes_from_ring(ring, 14, 6), np.concatenate([np.full((2, 3, 1), 7.0), f[..., :5]], -1))
