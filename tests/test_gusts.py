"""Random gusts: the Philox stream against NumPy's, the OU force's law, a lone flyer's response, layout independence."""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import backend, ensemble, rng
from flonon_ti.backend import ti
from flonon_ti.params import FORMATION_COLUMNS, build_problem
from flonon_ti.reference import reference_run
from flonon_ti.stepper import METHODS, advance


# ----------------------------------------------------------------- the stream

def _numpy_block(counter, key):
    """NumPy's Philox4x64-10 block at ``counter``: it increments its counter before each block."""
    c = sum(int(v) << (64 * i) for i, v in enumerate(counter))
    k = int(key[0]) + (int(key[1]) << 64)
    return [int(w) for w in np.random.Philox(key=k, counter=c - 1).random_raw(4)]


@ti.kernel
def _draw_blocks(counters: ti.types.ndarray(dtype=ti.u64, ndim=2), keys: ti.types.ndarray(dtype=ti.u64, ndim=2),
                 out: ti.types.ndarray(dtype=ti.u64, ndim=2)):
    for i in range(counters.shape[0]):
        w = rng.ti_philox(counters[i, 0], counters[i, 1], counters[i, 2], counters[i, 3], keys[i, 0], keys[i, 1])
        for c in ti.static(range(4)):
            out[i, c] = w[c]


@ti.kernel
def _draw_normals(seeds: ti.types.ndarray(dtype=ti.u64, ndim=1), steps: ti.types.ndarray(dtype=ti.i32, ndim=1),
                  out: ti.types.ndarray(dtype=ti.f64, ndim=1)):
    for i in range(seeds.shape[0]):
        out[i] = rng.ti_gauss(seeds[i], steps[i], i % 7, i % 3, rng.STREAM_GUST)


def test_philox_equals_numpy_bit_for_bit():
    g = np.random.default_rng(2026)
    m = 200
    counters = g.integers(0, 2**64, (m, 4), dtype=np.uint64)
    counters[:4] = [[0, 0, 0, 1], [2**64 - 1, 0, 0, 1], [5, 2**64 - 1, 3, 1], [1, 2, 3, 4]]
    keys = g.integers(0, 2**64, (m, 2), dtype=np.uint64)
    keys[0] = [0, 0]
    expected = [_numpy_block(c, k) for c, k in zip(counters, keys)]
    assert [rng.philox(c, k) for c, k in zip(counters, keys)] == expected
    arrays = [ti.ndarray(ti.u64, a.shape) for a in (counters, keys, counters)]
    arrays[0].from_numpy(counters)
    arrays[1].from_numpy(keys)
    _draw_blocks(*arrays)
    assert arrays[2].to_numpy().astype(object).tolist() == expected


def test_normals_in_taichi_equal_the_python_ones_and_are_standard():
    m = 20000
    seeds = np.arange(m, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    steps = (np.arange(m) % 1000).astype(np.int32)
    s, k, out = ti.ndarray(ti.u64, m), ti.ndarray(ti.i32, m), ti.ndarray(ti.f64, m)
    s.from_numpy(seeds)
    k.from_numpy(steps)
    _draw_normals(s, k, out)
    z = out.to_numpy()
    python = [rng.gauss(int(seeds[i]), int(steps[i]), i % 7, i % 3) for i in range(0, m, 97)]
    # Four flyers share a block: its two Box-Muller pairs, (cos, sin) each.
    assert rng.gauss(9, 3, 6, 1) == rng.block_normals(9, 3, 1, 1)[2]
    assert np.array_equal(z[::97], python)
    # The own logarithm and cosine and sine are the library's to a few units of the last place.
    g = np.random.default_rng(4)
    for x in list(g.uniform(0, 1, 2000)) + [1.0, 2.0**-53, 0.5, math.sqrt(0.5)]:
        assert abs(rng.log_unit(x) - math.log(x)) <= 4e-16 * max(abs(math.log(x)), 1.0)
    for j in [int(v) for v in g.integers(0, 2**53, 2000)] + [0, 2**51, 2**52, 3 * 2**51, 2**53 - 1]:
        c, s = rng.cos_sin_turn(j)
        assert abs(c - math.cos(2 * math.pi * j * 2.0**-53)) < 1e-15
        assert abs(s - math.sin(2 * math.pi * j * 2.0**-53)) < 1e-15
    # Mean 0 and variance 1 within 4 standard errors; the fourth moment 3.
    assert abs(z.mean()) < 4 / math.sqrt(m)
    assert abs(z.var() - 1) < 4 * math.sqrt(2 / m)
    assert abs(np.mean(z**4) - 3) < 4 * math.sqrt(96 / m)


# ----------------------------------------------------------------- the OU force

def _held_gusts(problem):
    """The Gust forces the kernel holds for the problem's last step, (E, N, K), in F0."""
    backend.ensure_initialized()
    alloc = ensemble._Allocation()
    arrays = ensemble._device_arrays(problem, ensemble.DEFAULT_PHYSICS, alloc)
    advance(**arrays._asdict(), first_step=0, n_steps=problem.n_steps, save_stride=problem.save_stride,
            stats_stride=0, truncate=0, n_workers=problem.n_formations, history_length=problem.history_length,
            method=METHODS[problem.method], physics=ensemble.DEFAULT_PHYSICS, worker_block=1)
    return arrays.gusts.to_numpy().reshape(problem.n_formations, problem.n_flyers, -1)


def test_ou_force_has_its_stationary_variance_and_autocorrelation():
    e, sigma, tc, dt = 100_000, 0.3, 0.5, 0.01
    lag = round(tc / dt)          # one correlation time
    kw = dict(n_flyers=1, dt=dt, save_every=None, seed=np.arange(e) + 17,
              forcing=(fl.Gust(1, sigma, tc, t_on=0.2),))
    first = _held_gusts(build_problem(dict(t_end=0.2 + dt, **kw)))[:, 0, 0]     # drawn at t_on
    later = _held_gusts(build_problem(dict(t_end=0.2 + dt * (lag + 1), **kw)))[:, 0, 0]
    for f in (first, later):
        assert abs(f.mean()) < 3 * sigma / math.sqrt(e)
        assert abs(f.var() / sigma**2 - 1) < 3 * math.sqrt(2 / e)
    r = np.corrcoef(first, later)[0, 1]
    assert abs(r - math.exp(-1)) < 3 * (1 - math.exp(-2)) / math.sqrt(e)
    # Before t_on there is no force.
    assert np.all(_held_gusts(build_problem(dict(t_end=0.1, **kw))) == 0.0)


def test_lone_flyer_speed_variance_matches_linear_response():
    # dU/dt = a V^2 - b |U|^(1/2) U + a F (params.py: thrust a, drag b; the force in F0 enters as a F).
    # Linearised about U*, dU' = -lambda dU + a F with lambda = (3/2) b U*^(1/2), so an OU force of
    # variance sigma^2 and correlation time tc gives Var dU = a^2 sigma^2 tc / (lambda (1 + lambda tc)).
    e, sigma, tc = 1000, 0.002, 1.0
    kw = dict(n_flyers=1, t_end=210.0, dt=0.01, save_every=0.5)
    gusty = fl.simulate(seed=np.arange(e), forcing=(fl.Gust(1, sigma, tc),), **kw)
    calm = fl.simulate(**kw)
    p = build_problem(dict(n_flyers=1))
    a, b = p.form[0, FORMATION_COLUMNS["thrust"]], p.form[0, FORMATION_COLUMNS["drag"]]
    u_star = fl.theory.equilibrium_speed_dimensionless(1500.0)
    lam = 1.5 * b * math.sqrt(u_star)
    expected = a**2 * sigma**2 * tc / (lam * (1 + lam * tc))
    tail = gusty.t >= 10.0            # the response's start transient decays as exp(-lambda t)
    du = gusty.U[:, tail, 0] - calm.U[0, tail, 0]
    assert np.all(gusty.status == "ok")
    assert abs(du.var() / expected - 1) < 0.05, (du.var(), expected)


# ----------------------------------------------------------------- the twin

@pytest.mark.parametrize("method", ["ab4", "abm6", "rk4"])
def test_kernel_agrees_with_twin_under_gusts(method):
    forcing = (fl.Gust("all", 0.05, 0.5), fl.Gust(2, np.array([0.1, 0.0, 0.2]), 2.0, t_on=1.5), fl.DC(3, 0.05),
               fl.Gust("followers", 0.02, 0.3, t_on=0.5))
    problem = build_problem(dict(n_flyers=3, t_end=6.0, dt=0.01, save_every=0.25, method=method, spacing=1.2,
                                 seed=np.array([0, 1, 2**64 - 1], dtype=np.uint64), forcing=forcing))
    res = ensemble.run(problem)
    calm = ensemble.run(build_problem(dict(n_flyers=3, t_end=6.0, dt=0.01, save_every=0.25, method=method,
                                           spacing=1.2)))
    for f in range(3):
        twin = reference_run(problem, f)
        assert np.max(np.abs(res.X[f] - twin["X"])) <= 1e-12 * np.max(np.abs(twin["X"]))
        assert np.max(np.abs(res.U[f] - twin["U"])) <= 1e-12 * np.max(np.abs(twin["U"]))
        assert res.status[f] == twin["status"] == "ok"
        assert np.max(np.abs(res.U[f] - calm.U[0])) > 1e-3      # the gusts did push


# ----------------------------------------------------------------- independence of the layout

_GUSTY = dict(n_flyers=3, t_end=8.0, dt=0.01, save_every=0.1, spacing=1.2,
              forcing=(fl.Gust("all", 0.03, 0.7), fl.Gust(3, 0.05, 0.2, t_on=2.0)))


def _batch(e=24):
    g = np.random.default_rng(5)
    return dict(seed=g.integers(0, 2**64, e, dtype=np.uint64), m_star=g.uniform(0.14, 0.2, e), **_GUSTY)


def test_formation_is_the_same_alone_and_at_another_index_of_a_batch():
    kw = _batch()
    batch = fl.simulate(**kw)
    reordered = fl.simulate(**{**kw, "seed": kw["seed"][::-1], "m_star": kw["m_star"][::-1]})
    i = 9
    alone = fl.simulate(**{**kw, "seed": kw["seed"][i], "m_star": kw["m_star"][i]})
    for other, j in ((alone, 0), (reordered, len(kw["seed"]) - 1 - i)):
        assert np.array_equal(batch.X[i], other.X[j]) and np.array_equal(batch.U[i], other.U[j])
    # Its gusts moved it: without them it flies otherwise.
    calm = fl.simulate(**{**kw, "forcing": (), "seed": 0, "m_star": kw["m_star"][i]})
    assert not np.array_equal(batch.U[i], calm.U[0])


def test_formation_is_the_same_with_one_thread_or_two_and_in_chunked_launches(monkeypatch):
    kw = _batch()
    both = fl.simulate(**kw)
    try:
        fl.init("cpu", threads=1)
        one = fl.simulate(**kw)
    finally:
        fl.init("cpu")
    monkeypatch.setattr(ensemble, "LOCKSTEP_LAUNCH_FACTOR", 1)
    monkeypatch.setattr(ensemble, "FLYER_STEPS_PER_LAUNCH", 24 * 3 * 37)    # launches of 37 steps
    chunked = fl.simulate(**kw)
    for other in (one, chunked):
        assert np.array_equal(both.X, other.X) and np.array_equal(both.U, other.U)


def test_same_seeds_same_gusts_other_seeds_other_gusts():
    kw = _batch(8)
    first, again = fl.simulate(**kw), fl.simulate(**kw)
    assert np.array_equal(first.U, again.U)
    other = fl.simulate(**{**kw, "seed": kw["seed"] + np.uint64(1)})
    assert np.all(np.max(np.abs(other.U - first.U), axis=(1, 2)) > 1e-4)
    # One seed for all: every formation meets the same gusts (common random numbers).
    common = fl.simulate(**{**_GUSTY, "seed": 11, "m_star": np.full(4, 0.16)})
    assert all(np.array_equal(common.U[0], common.U[m]) for m in range(1, 4))


@pytest.mark.parametrize("kw,name", [
    (dict(seed=-1), "seed"), (dict(seed=2**64), "seed"), (dict(seed=1.5), "seed"), (dict(seed=True), "seed"),
    (dict(seed="7"), "seed"), (dict(seed=np.zeros((2, 2), int)), "seed"),
    (dict(forcing=(fl.Gust(3, 0.1, 1.0),)), "forcing[0].flyers"),
    (dict(forcing=(fl.Gust("every", 0.1, 1.0),)), "forcing[0].flyers"),
    (dict(forcing=(fl.Gust(1, -0.1, 1.0),)), "forcing[0].intensity"),
    (dict(forcing=(fl.Gust(1, 0.1, 0.0),)), "forcing[0].correlation"),
    (dict(forcing=(fl.Gust(1, 0.1, 1.0, np.nan),)), "forcing[0].t_on"),
])
def test_bad_seed_or_gust_is_a_one_line_value_error(kw, name):
    with pytest.raises(ValueError) as err:
        build_problem(dict(n_flyers=2, **kw))
    message = str(err.value)
    assert message.startswith(name) and "\n" not in message


def test_seed_is_per_formation_and_recorded():
    p = build_problem(dict(n_flyers=2, seed=np.array([3, 2**64 - 1], dtype=np.uint64)))
    assert p.n_formations == 2 and p.seed.dtype == np.uint64 and int(p.seed[1]) == 2**64 - 1
    assert build_problem(dict(n_flyers=2, seed=2**63 + 5)).seed.tolist() == [2**63 + 5]
    with pytest.raises(ValueError, match="seed has 3 formations"):
        build_problem(dict(n_flyers=2, seed=[1, 2, 3], m_star=[0.1, 0.2]))
    # A correlation time of inf is a random force constant in time.
    res = fl.simulate(n_flyers=1, t_end=1.0, dt=0.01, save_every=None, forcing=(fl.Gust(1, 0.1, math.inf),))
    assert res.status[0] == "ok"


# ----------------------------------------------------------------- lifetimes

def _by_hand(times, failed):
    """Kaplan-Meier's product over the distinct failure times: S(t) = prod (1 - d_i / n_i)."""
    s, curve = 1.0, {}
    for t in sorted(set(times[failed])):
        at_risk = np.sum(times >= t)          # a censoring tied with a failure is still at risk
        d = np.sum((times == t) & failed)
        s *= 1.0 - d / at_risk
        curve[t] = s
    return curve


def test_survival_equals_the_kaplan_meier_product_by_hand():
    from types import SimpleNamespace

    from scipy.stats import norm, poisson

    # Six failures (two tied at t = 3), five survivors censored at t_end = 10, and a diverged
    # formation that must be left out.
    status = ["collision", "ok", "separation", "stall", "collision", "ok", "ok", "collision", "diverged", "ok",
              "collision", "ok"]
    event = [2.0, np.nan, 3.0, 3.0, 5.0, np.nan, np.nan, 8.0, 1.0, np.nan, 9.5, np.nan]
    res = SimpleNamespace(status=np.array(status), event_time=np.array(event), config='{"t_end": 10.0}')
    curve = fl.stats.survival(res)
    times = np.array([2, 10, 3, 3, 5, 10, 10, 8, 10, 9.5, 10.0])
    failed = np.array([1, 0, 1, 1, 1, 0, 0, 1, 0, 1, 0], bool)
    hand = _by_hand(times, failed)
    assert curve.n == 11 and curve.n_failed == 6 and curve.n_invalid == 1
    for t, s in hand.items():
        assert curve(t) == pytest.approx(s, rel=1e-14)
        assert curve(t - 1e-9) == pytest.approx(hand.get(max([u for u in hand if u < t], default=-1), 1.0))
    assert list(hand.values()) == pytest.approx(np.cumprod([10 / 11, 8 / 10, 7 / 8, 6 / 7, 5 / 6]))
    assert curve.median == 9.5                      # S first at or below 1/2 there
    # Greenwood's band, by hand: S +- z S sqrt(sum d / (n (n - d))).
    linear = fl.stats.survival(res, method="linear")
    z, acc = norm.ppf(0.975), 0.0
    for t, s in hand.items():
        n_t, d = np.sum(times >= t), np.sum((times == t) & failed)
        acc += d / (n_t * (n_t - d))
        i = np.searchsorted(linear.t, t)
        assert linear.lower[i] == pytest.approx(max(s - z * s * np.sqrt(acc), 0.0), rel=1e-12)
        assert linear.upper[i] == pytest.approx(min(s + z * s * np.sqrt(acc), 1.0), rel=1e-12)
    # The hazard: failures over the exposure, with an exact Poisson interval.
    exposure = times.sum()
    assert curve.exposure == pytest.approx(exposure) and curve.hazard_rate == pytest.approx(6 / exposure)
    assert poisson.cdf(6, curve.hazard_upper * exposure) == pytest.approx(0.025, rel=1e-9)
    assert poisson.sf(5, curve.hazard_lower * exposure) == pytest.approx(0.025, rel=1e-9)
    # One curve per label.
    split = fl.stats.survival(res, groups=np.arange(12) % 2)
    assert split[0].n + split[1].n == 11 and split[0].n_invalid == 1


def test_cohesion_survival_from_flyer_events():
    from types import SimpleNamespace

    nan = np.nan
    # Truncate mode, four flyers: a drop takes the failing flyer and all behind it.
    flyer_status = np.array([["ok", "ok", "collision", "collision"],
                             ["ok", "ok", "ok", "separation"],
                             ["ok", "collision", "collision", "collision"],
                             ["ok", "ok", "ok", "ok"],
                             ["ok", "ok", "diverged", "diverged"]])
    flyer_time = np.array([[nan, nan, 4.0, 4.0], [nan, nan, nan, 2.0], [nan, 6.0, 6.0, 6.0], [nan] * 4,
                           [nan, nan, 1.0, 1.0]])
    res = SimpleNamespace(flyer_status=flyer_status, flyer_event_time=flyer_time,
                          status=np.array(["collision", "separation", "collision", "ok", "diverged"]),
                          event_time=np.array([4.0, 2.0, 6.0, nan, 1.0]),
                          config='{"t_end": 10.0, "on_collision": "truncate"}')
    curves = fl.stats.cohesion_survival(res)
    assert curves[1].n_failed == 0 and curves[1](10.0) == 1.0
    assert curves[2].n == 5 and curves[2].n_failed == 1 and curves[2](6.0) == pytest.approx(4 / 5)
    # Three together: the fifth formation's third flyer diverged, so it is left out.
    assert curves[3].n == 4 and curves[3].n_invalid == 1
    assert curves[3](4.0) == pytest.approx(3 / 4) and curves[3](6.0) == pytest.approx(3 / 4 * 2 / 3)
    assert curves[4](2.0) == pytest.approx(3 / 4) and curves[4](6.0) == pytest.approx(3 / 4 * 2 / 3 * 1 / 2)
    # In stop mode the run ends at the first event: a failure behind flyer k censors the first k there.
    stop = fl.stats.cohesion_survival(res, on_collision="stop")
    # (censored at 4, 2, 10 and 1, the fifth run's end: at 6 two are at risk)
    assert stop[2].n == 5 and stop[2].n_failed == 1 and stop[2](10.0) == pytest.approx(1 / 2)


def test_followers_gust_leaves_the_leader_alone():
    kw = dict(n_flyers=3, t_end=3.0, dt=0.01, save_every=0.1)
    gusty = fl.simulate(forcing=(fl.Gust("followers", 0.1, 0.5),), seed=4, **kw)
    calm = fl.simulate(**kw)
    assert np.array_equal(gusty.U[0, :, 0], calm.U[0, :, 0])
    assert np.all(np.max(np.abs(gusty.U[0, :, 1:] - calm.U[0, :, 1:]), axis=0) > 1e-3)
