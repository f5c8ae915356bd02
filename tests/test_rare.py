"""Splitting against brute force on a case brute force affords (P(failure) ~ 2e-2)."""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import rare

# A pair at the Fig. 15 baseline on its lattice site S* = 7/6, a gust on both flyers, 20 periods.
CASE = dict(n_flyers=2, dt=0.02, spacing=1.0 + 1.0 / 6.0, separation_spacing=2.0, stall_speed=-math.inf,
            m_star=0.16, re_f=1500.0, a_star=0.375, forcing=(fl.Gust("all", 0.13, 1.0),))
T = 20.0
REPEATS = 12


def test_splitting_agrees_with_brute_force_and_its_error_with_the_repeats():
    runs = [rare.splitting(t_end=T, n=100, groups=8, keep=0.5, seed=100 + r, **CASE) for r in range(REPEATS)]
    estimates = np.array([r.probability for r in runs])
    errors = np.array([r.standard_error for r in runs])
    n_brute = 30_000
    brute = fl.simulate(t_end=T, seed=np.arange(10**6, 10**6 + n_brute), save_every=None, **CASE)
    p = brute.failed.mean()
    p_se = math.sqrt(p * (1 - p) / n_brute)
    assert 0.01 < p < 0.03 and not brute.invalid.any()
    spread = np.std(estimates, ddof=1)
    combined = math.sqrt(spread**2 / REPEATS + p_se**2)
    assert abs(estimates.mean() - p) < 2 * combined
    # The reported standard error is the repeats' spread, within a factor of 1.5.
    assert 1 / 1.5 < spread / math.sqrt(np.mean(errors**2)) < 1.5
    for r in runs:
        assert 0 < r.cost_formation_runs and r.cost_flyer_steps == pytest.approx(r.cost_formation_runs * 2 * T / 0.02)
        assert all(np.all(np.diff(levels) > 0) and np.all(np.isfinite(levels)) for levels in r.levels)


def test_splitting_is_reproducible_from_its_seed():
    a = rare.splitting(t_end=5.0, n=20, groups=2, seed=3, **CASE)
    b = rare.splitting(t_end=5.0, n=20, groups=2, seed=3, **CASE)
    c = rare.splitting(t_end=5.0, n=20, groups=2, seed=4, **CASE)
    assert np.array_equal(a.group_estimates, b.group_estimates) and a.cost_flyer_steps == b.cost_flyer_steps
    assert [list(v) for v in a.levels] == [list(v) for v in b.levels]
    assert [list(v) for v in a.levels] != [list(v) for v in c.levels]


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
