"""Splitting and resampling against brute force on a case brute force affords (P(failure) ~ 2e-2)."""

import math
import os

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import rare
from flonon_ti.tables import bond_period

# A pair at the Fig. 15 baseline on its lattice site S* = 7/6, a gust on both flyers, 20 periods.
CASE = dict(n_flyers=2, dt=0.02, spacing=1.0 + 1.0 / 6.0, separation_spacing=2.0, stall_speed=-math.inf,
            m_star=0.16, re_f=1500.0, a_star=0.375, forcing=(fl.Gust("all", 0.13, 1.0),))
T = 20.0
REPEATS = 12


@pytest.fixture(scope="module")
def brute():
    return brute_force()


def brute_force():
    """P(failure) of CASE by brute force, with its standard error (30,000 formations)."""
    n_brute = 30_000
    res = fl.simulate(t_end=T, seed=np.arange(10**6, 10**6 + n_brute), save_every=None, **CASE)
    p = res.failed.mean()
    assert 0.01 < p < 0.03 and not res.invalid.any()
    return p, math.sqrt(p * (1 - p) / n_brute)


def _agrees(runs, brute):
    """The repeats' mean within 2 combined standard errors of brute force; their spread the reported error's."""
    p, p_se = brute
    estimates = np.array([r.probability for r in runs])
    errors = np.array([r.standard_error for r in runs])
    spread = np.std(estimates, ddof=1)
    combined = math.sqrt(spread**2 / len(runs) + p_se**2)
    assert abs(estimates.mean() - p) < 2 * combined
    # The reported standard error is the repeats' spread, within a factor of 1.5.
    assert 1 / 1.5 < spread / math.sqrt(np.mean(errors**2)) < 1.5


def test_splitting_agrees_with_brute_force_and_its_error_with_the_repeats(brute):
    runs = [rare.splitting(t_end=T, n=100, groups=8, keep=0.5, seed=100 + r, **CASE) for r in range(REPEATS)]
    _agrees(runs, brute)
    for r in runs:
        assert 0 < r.cost_formation_runs and r.cost_flyer_steps == pytest.approx(r.cost_formation_runs * 2 * T / 0.02)
        assert all(np.all(np.diff(levels) > 0) and np.all(np.isfinite(levels)) for levels in r.levels)


def test_resampling_agrees_with_brute_force_and_its_error_with_the_repeats(brute):
    # 40 repeats: the ratio of the repeats' spread to the reported error, from 20 of them, fell outside
    # (1 / 1.5, 1.5) in 11 % of 4,000 draws from 68 estimates (whose own ratio was 0.88); of 40, in 1.4 %.
    runs = [rare.resampling(t_end=T, n=200, groups=8, tilt=6.0, every=1.0, seed=200 + r, **CASE)
            for r in range(40)]
    _agrees(runs, brute)
    for r in runs:
        # Every formation runs the horizon at most once; the failures leave early.
        assert 0 < r.cost_formation_runs <= 200 * 8
        assert r.cost_flyer_steps == pytest.approx(r.cost_formation_runs * 2 * T / 0.02)
        assert all(np.allclose(times, np.arange(1.0, T)) for times in r.levels)


def test_resampling_by_a_committor_fit_agrees_with_brute_force_and_its_error_with_the_repeats(brute):
    # rare_failure's importance for a pair: the gusts held on the bond's flyers enter it.
    from flonon_ti.experiments.rare_failure import compression
    runs = [rare.resampling(t_end=T, n=200, groups=8, tilt=4.0, every=1.0, importance=compression, seed=400 + r,
                            **CASE) for r in range(40)]
    _agrees(runs, brute)
    assert all(0 < r.cost_formation_runs <= 200 * 8 for r in runs)


def test_resampling_only_where_the_weights_spread_agrees_with_brute_force(brute):
    # Checked every 0.5 period, a group resampled only when its effective size falls below half.
    runs = [rare.resampling(t_end=T, n=200, groups=8, tilt=6.0, every=0.5, ess_fraction=0.5, seed=300 + r, **CASE)
            for r in range(20)]
    p, p_se = brute
    estimates = np.array([r.probability for r in runs])
    assert abs(estimates.mean() - p) < 2 * math.sqrt(np.var(estimates, ddof=1) / len(runs) + p_se**2)
    checks = T / 0.5 - 1
    resamplings = [len(times) for r in runs for times in r.levels]
    assert 0 < np.mean(resamplings) < 0.8 * checks
    assert all(0 < r.cost_formation_runs <= 200 * 8 for r in runs)


def test_the_amplitude_is_the_bond_spacing_and_its_rate_read_off_the_state():
    res = fl.simulate(t_end=3.0, seed=np.arange(50), save_every=0.02, stop_at_score=np.inf, keep_state=True, **CASE)
    # The spacing from the saved trajectory (the events' wavelength: U0 of the lattice, f = 1), its rate
    # by the second-order one-sided difference of the last three saved positions.
    u0 = res.state.problem["form"][:, fl.params.FORMATION_COLUMNS["reference_speed"]]
    s = (res.X[:, :, 0] - res.X[:, :, 1]) / u0[:, None]
    rate = (3 * s[:, -1] - 4 * s[:, -2] + s[:, -3]) / (2 * 0.02)
    period = bond_period(*(np.array([v]) for v in (0.16, 1500.0, 0.375, 1.0, 10.0, np.inf)))[0]
    by_hand = np.hypot(s[:, -1] - CASE["spacing"], rate * period / (2 * math.pi)) / (2.0 - CASE["spacing"])
    form, stable = res.state.problem["form"], res.state.arrays["score"][:, 2]
    bonds = rare._bonds(res.state.arrays["state"], res.state.arrays["gusts"].reshape(50, 2, 1), form,
                        res.state.problem["flyer"], stable)
    assert np.allclose(rare._amplitude(bonds, form, stable, None), by_hand, rtol=0.02, atol=0.02)
    assert np.allclose(bonds[0][:, 0], s[:, -1] - CASE["spacing"], atol=1e-3)
    # The forces held on the bond's leader and follower are the state's own.
    assert np.array_equal(bonds[2][:, 0], res.state.arrays["gusts"][:, 0])
    assert np.array_equal(bonds[3][:, 0], res.state.arrays["gusts"][:, 1])
    # Without the rate the amplitude would read low by more than that.
    assert np.max(by_hand - np.abs(s[:, -1] - CASE["spacing"]) / (2.0 - CASE["spacing"])) > 0.05


def test_splitting_is_reproducible_from_its_seed():
    a = rare.splitting(t_end=5.0, n=20, groups=2, seed=3, **CASE)
    b = rare.splitting(t_end=5.0, n=20, groups=2, seed=3, **CASE)
    c = rare.splitting(t_end=5.0, n=20, groups=2, seed=4, **CASE)
    assert np.array_equal(a.group_estimates, b.group_estimates) and a.cost_flyer_steps == b.cost_flyer_steps
    assert [list(v) for v in a.levels] == [list(v) for v in b.levels]
    assert [list(v) for v in a.levels] != [list(v) for v in c.levels]
    a = rare.resampling(t_end=5.0, n=20, groups=2, tilt=8.0, seed=3, **CASE)
    b = rare.resampling(t_end=5.0, n=20, groups=2, tilt=8.0, seed=3, **CASE)
    assert np.array_equal(a.group_estimates, b.group_estimates) and a.cost_flyer_steps == b.cost_flyer_steps


@pytest.mark.parametrize("kw,pattern", [
    (dict(n=5), r"^n=5 is not allowed: it must be an integer >= 10"),
    (dict(groups=1), r"^groups=1 is not allowed"),
    (dict(keep=1.0), r"^keep=1.0 is not allowed: a fraction in \(0, 1\)"),
    (dict(seed=[1]), r"^seed=\[1\] is not allowed"),
    (dict(on_collision="truncate"), r"^on_collision='truncate' is not allowed"),
    (dict(stop_at_score=0.5), r"^stop_at_score=0.5 is not allowed: splitting sets it"),
])
def test_bad_arguments_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        rare.splitting(t_end=1.0, **{**CASE, **kw})


@pytest.mark.parametrize("kw,pattern", [
    (dict(n=5), r"^n=5 is not allowed: it must be an integer >= 10"),
    (dict(tilt=-1.0), r"^tilt=-1.0 is not allowed: it must be a number >= 0"),
    (dict(every=0.03), r"^every=0.03 is not allowed: a positive multiple of dt=0.02"),
    (dict(bond_period=0.0), r"^bond_period=0.0 is not allowed: None or a positive finite number"),
    (dict(keep_state=True), r"^keep_state=True is not allowed: resampling sets it"),
    (dict(ess_fraction=0.0), r"^ess_fraction=0.0 is not allowed: a number in \(0, 1\]"),
    (dict(ess_fraction=1.5), r"^ess_fraction=1.5 is not allowed"),
    (dict(importance=2.0), r"^importance=2.0 is not allowed: None or a function"),
    (dict(importance=lambda d, v, up, down: d[:, 0]), r"^importance returned shape \(20,\), which is not allowed"),
])
def test_bad_resampling_arguments_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        rare.resampling(t_end=1.0, **{"n": 10, "groups": 2, **CASE, **kw})


def test_a_killed_rare_failure_run_resumes_from_its_finished_estimates(tmp_path, monkeypatch):
    """Each estimate is kept as it finishes; a rerun computes only the rest, and its file is a clean run's."""
    import h5py
    from flonon_ti.experiments import rare_failure as R

    real, seeds, kill_at = R.estimate, [], [3]

    def counted(*args, **kw):
        seeds.append(args[3])
        if len(seeds) == kill_at[0]:
            raise KeyboardInterrupt          # the run is killed during this estimate
        return real(*args, **kw)

    monkeypatch.setattr(R, "estimate", counted)
    killed = str(tmp_path / "killed" / "rare_failure.h5")
    os.makedirs(os.path.dirname(killed))
    with pytest.raises(KeyboardInterrupt):
        R.run(killed, smoke=True)
    assert not os.path.exists(killed) and len(os.listdir(killed + ".parts")) == 1 + 2     # the plan, two estimates
    before, kill_at[0] = list(seeds), 0
    seeds.clear()
    R.run(killed, smoke=True)
    total = R.SMOKE["repeats"] * len(R.SMOKE["levels"]) * len(R.SMOKE["sizes"]) + R.SMOKE["refine"]["repeats"]
    assert len(seeds) == total - 2 and seeds[0] == before[2]          # the rest only, from the killed one on
    assert not os.path.exists(killed + ".parts")
    clean = str(tmp_path / "rare_failure.h5")
    R.run(clean, smoke=True)
    with h5py.File(killed, "r") as a, h5py.File(clean, "r") as b:
        for name in ("estimate", "cost", "refined/estimate"):
            assert np.array_equal(a[name][()], b[name][()])


def test_checkpoints_of_another_plan_are_discarded(tmp_path):
    from flonon_ti.experiments import _large_common as L

    out = tmp_path / "x.h5"
    L.Checkpoints(out, {"n": 1}).put("a", {"v": 1.0})
    assert L.Checkpoints(out, {"n": 1}).get("a") == {"v": 1.0}
    assert L.Checkpoints(out, {"n": 2}).get("a") is None          # other parameters: started over
    assert not (tmp_path / "x.h5.parts").exists()
