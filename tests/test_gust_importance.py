"""Importance sampling of the gusts (fl.rare.gust_importance): the read-back of the streams, and brute force."""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import rare, rng

from test_rare import CASE, T, _agrees, brute_force

# The push of experiments.rare_failure's pairs at 0.075 F0 (linear response, benchmarks/bench_push.py).
PUSH = rare.Push((1, 2), peak=(-0.275, 0.277), lead=(0.67, -0.02), sigma=(0.92, 0.67)).scaled(0.75)


@pytest.fixture(scope="module")
def brute():
    """CASE by brute force (30,000 formations), as in test_rare."""
    return brute_force()


def test_the_path_of_normals_is_the_kernels_to_the_bit():
    for seed, flyers, term in ((0, 2, 0), (2**63 - 5, 6, 1), (12345, 9, 3)):
        path = rng.path_normals(seed, 30, flyers, term)
        one_by_one = np.array([[rng.gauss(seed, k, f, term) for f in range(flyers)] for k in range(30)])
        assert np.array_equal(path, one_by_one)


def test_the_gusts_rebuilt_from_a_formations_seed_are_the_ones_the_kernel_held():
    # The likelihood ratio rebuilds each formation's innovations from its seed: the gust they make
    # must be the one the kernel applied, at every step (read here at the end of runs of each length).
    seeds = np.array([3, 77, 2**40 + 1], dtype=np.uint64)
    kw = {**CASE, "forcing": (fl.Impulse(1, 0.1, 5.0, 1.0, 0.3), fl.Gust("all", 0.13, 1.0))}   # the gust is term 1
    gust = rare._gust_of(kw, None, 2)
    for steps in (1, 2, 37):
        res = fl.simulate(t_end=steps * 0.02, seed=seeds, save_every=None, keep_state=True, **kw)
        held = res.state.arrays["gusts"].reshape(len(seeds), 2, -1)[:, :, 1]
        for e, seed in enumerate(seeds):
            rebuilt = rare._unpushed(rng.path_normals(int(seed), steps, 2, gust["term"]), gust)
            assert np.allclose(held[e], rebuilt[-1], rtol=1e-12, atol=1e-15)


def test_gust_importance_agrees_with_brute_force_and_its_error_with_the_repeats(brute):
    runs = [rare.gust_importance(t_end=T, push=PUSH, n=1500, seed=600 + r, **CASE) for r in range(24)]
    _agrees(runs, brute)
    for r in runs:
        assert r.n_failed == r.weights.size > 0 and np.all(r.weights > 0)
        assert 0 < r.cost_formation_runs <= 1500
        assert r.cost_flyer_steps == pytest.approx(r.cost_formation_runs * 2 * T / 0.02)
        assert np.all(np.diff(r.push_times) > 0) and r.push_times[-1] <= T


def test_a_push_far_too_strong_still_gives_an_unbiased_estimate_with_its_own_error(brute):
    # Most pushed pairs fail (those pushed early, by bumps cut short, less); the weights carry the
    # estimate back down to brute force's.
    runs = [rare.gust_importance(t_end=T, push=PUSH.scaled(1.6), n=1000, seed=700 + r, **CASE) for r in range(12)]
    p, p_se = brute
    estimates = np.array([r.probability for r in runs])
    assert np.mean([r.n_failed for r in runs]) > 0.6 * 1000
    assert abs(estimates.mean() - p) < 2 * math.sqrt(np.var(estimates, ddof=1) / len(runs) + p_se**2)


def test_the_estimate_does_not_depend_on_the_chunks():
    kw = dict(t_end=6.0, push=PUSH.scaled(1.5), n=60, seed=5, **CASE)
    one, many = rare.gust_importance(chunk=60, **kw), rare.gust_importance(chunk=7, **kw)
    assert one.probability == many.probability and np.array_equal(one.weights, many.weights)
    assert one.n_failed > 0


def test_the_learned_push_of_a_pair_pulls_the_leader_back_before_it_pushes_the_follower():
    # Brute force at CASE: the failures (collisions) follow a gust holding the leader back and, later,
    # one driving the follower on, as the linear response of benchmarks/bench_push.py has it.
    push, info = rare.learn_push(t_end=T, n=4000, seed=9, **CASE)
    assert info["failures"] > 30 and push.flyers == (1, 2)
    leader, follower = 0, 1
    assert push.peak[leader] < -0.05 and push.peak[follower] > 0.05
    assert push.lead[leader] > push.lead[follower]
    # A cross-entropy step under it, weighed by the likelihood ratios, keeps the signs.
    again, info = rare.learn_push(t_end=T, n=1000, push=push, seed=10, **CASE)
    assert info["effective_failures"] > 3
    assert again.peak[leader] < 0 < again.peak[follower]


@pytest.mark.parametrize("kw,pattern", [
    (dict(method="rk4"), r"^method='rk4' is not allowed: gust importance sampling needs 'ab4'"),
    (dict(forcing=()), r"^forcing=\(\) is not allowed: gust importance sampling needs exactly one fl.Gust"),
    (dict(forcing=(fl.Gust("all", 0.1, 1.0),) * 2), r"needs exactly one fl.Gust"),
    (dict(forcing=(fl.Gust("all", 0.1, 1.0, t_on=1.0),)), r"needs intensity > 0, a finite correlation > 0 and t_on = 0"),
    (dict(forcing=(fl.Gust("all", 0.1, math.inf),)), r"a finite correlation"),
    (dict(forcing=(fl.Gust(2, 0.1, 1.0),)), r"^push.flyers=\(1, 2\) is not allowed: only flyers the gust acts on \(\[2\]\)"),
    (dict(push="up"), r"^push='up' is not allowed: a fl.rare.Push"),
    (dict(n=0), r"^n=0 is not allowed: it must be an integer >= 1"),
    (dict(every=0.03), r"^every=0.03 is not allowed: a positive multiple of dt=0.02"),
    (dict(seed=-1), r"^seed=-1 is not allowed"),
    (dict(save_every=0.1), r"^save_every=0.1 is not allowed: gust importance sampling sets it"),
    (dict(on_collision="truncate"), r"^on_collision='truncate' is not allowed"),
    (dict(t_end=0.06), r"is not allowed with t_end=0.06: no push time fits between the scheme's start-up"),
    (dict(n_flyers=np.array([2, 2])), r"^n_flyers=array\(\[2, 2\]\) is not allowed here: one integer >= 1"),
])
def test_bad_gust_importance_arguments_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        rare.gust_importance(**{"t_end": T, "push": PUSH, "n": 10, **CASE, **kw})


@pytest.mark.parametrize("kw,pattern", [
    (dict(flyers=(1, 1)), r"^Push.flyers=\(1, 1\) is not allowed: distinct flyer numbers from 1"),
    (dict(flyers=(0, 2)), r"^Push.flyers=\(0, 2\) is not allowed"),
    (dict(peak=(1.0,)), r"^Push.peak=\(1.0,\) is not allowed: one value per flyer"),
    (dict(sigma=(0.5, 0.0)), r"^Push.sigma=\(0.5, 0.0\) is not allowed: positive finite numbers"),
    (dict(reach=0), r"^Push.reach=0 is not allowed"),
])
def test_bad_pushes_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        rare.Push(**{"flyers": (1, 2), "peak": (-0.2, 0.2), "lead": (0.7, 0.0), "sigma": (0.9, 0.7), **kw})
