"""flonon_ti.design: CMA-ES over per-flyer arguments with the ensemble as the population.

The known optimum.  An open pair at tau = inf settles where the follower's
mean thrust balances; a phase lag phi of the follower is a time shift of its
flapping by phi / 2 pi periods, and with a wake frozen in space that is an
exact symmetry of the model: the shifted trajectory X_2(t - phi / 2 pi) is a
solution, so the settled period-mean spacing is S(phi) = S(0) + phi / 2 pi
(the paper's S* = j + 1/6 + phi / 2 pi, Figs. 7-8, with the README's sign:
V_n = cos(2 pi f t - phi_n), a positive phi a lag, the follower further
back).  The phase that puts the pair at S = 1.40 is therefore
phi* = 2 pi (1.40 - S(0)), with S(0) from one plain run of the identical pair.
The steady theory's S(0) = 7/6 (``fl.theory.equilibrium_spacings``) differs
from the flapping pair's by 0.0051 (0.44 %, independent of phi): the test
checks the optimiser's phase against phi* and the theory's spacing at that
phase against the target, each within 1 %.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import design

TARGET = 1.40
PAIR = dict(n_flyers=2, t_end=30.0, dt=0.01, stats_every=1.0, spacing=TARGET)


def settled_spacing(res):
    """(E,) the last period's mean spacing of the follower."""
    return res.stats["S_mean"][:, -1, 1]


def distance_score(res, candidate):
    """Minus the squared distance of the settled spacing from TARGET, averaged over each candidate's formations."""
    loss = (settled_spacing(res) - TARGET) ** 2
    return -np.bincount(candidate, weights=loss) / np.bincount(candidate)


def test_optimiser_finds_the_phase_that_sets_the_spacing(tmp_path):
    pytest.importorskip("cma", reason="flonon_ti.design needs the optional pycma (the design extra)")
    s0 = float(settled_spacing(fl.simulate(**PAIR, save_every=None))[0])
    phi_star = 2 * math.pi * (TARGET - s0)
    d = design.optimise(design.Variable("phase", flyers=2, lower=0.0, upper=2.5, initial=0.5), distance_score,
                        simulate_kwargs=PAIR, candidates=6, realisations=1, generations=14, sigma0=0.25, seed=1,
                        path=tmp_path / "pair.h5", fresh_realisations=1)
    phi = d.values("phase")[2]
    assert phi > 0.5                                        # the lag moved the follower back, as the sign says
    assert abs(phi - phi_star) < 0.01 * phi_star
    stable, _ = fl.theory.equilibrium_spacings(math.inf, 3.0, phase=phi)
    s_theory = stable[np.argmin(abs(stable - TARGET))]
    assert abs(s_theory - TARGET) < 0.01 * TARGET
    assert d.score > -1e-4                                  # (S - 1.4)^2 on fresh seeds: within 0.01 of the target
    # every generation is in the file, with the optimiser's mean and step size
    back = design.load(tmp_path / "pair.h5")
    assert back.candidates.shape == (14, 6, 1) and back.scores.shape == (14, 6)
    assert np.array_equal(back.best, d.best) and back.sigma[-1] < back.sigma[0]
    assert np.all((back.candidates >= 0.0) & (back.candidates <= 2.5))


GUSTY = dict(n_flyers=3, t_end=6.0, dt=0.02, on_collision="truncate", spacing=7 / 6,
             forcing=(fl.Gust("all", 0.5, 0.5),), separation_spacing=2.0, stall_speed=-math.inf)
TRIO = [design.Variable("amplitude_ratio", flyers=[2, 3], lower=0.6, upper=1.4),
        design.Variable("phase", flyers="followers", lower=-1.0, upper=1.0)]


def test_resume_continues_bit_for_bit_and_seeds_are_common(tmp_path):
    pytest.importorskip("cma", reason="flonon_ti.design needs the optional pycma (the design extra)")
    seen = []

    def cohesive(res, candidate):
        seen.append(np.asarray(json.loads(res.config)["seed"], dtype=np.uint64))
        return np.bincount(candidate, weights=res.n_alive.astype(float)) / np.bincount(candidate)

    kw = dict(simulate_kwargs=GUSTY, candidates=4, realisations=3, sigma0=0.3, seed=5, fresh_realisations=3)
    whole = design.optimise(TRIO, cohesive, generations=4, path=tmp_path / "whole.h5", **kw)
    half = design.optimise(TRIO, cohesive, generations=2, path=tmp_path / "part.h5", **kw)
    assert half.n_generations == 2
    resumed = design.optimise(TRIO, cohesive, generations=4, path=tmp_path / "part.h5", resume=True, **kw)
    for name in ("candidates", "scores", "mean", "sigma", "seeds", "best"):
        assert np.array_equal(getattr(resumed, name), getattr(whole, name), equal_nan=True), name
    assert resumed.score == whole.score and resumed.best_from == whole.best_from
    # common random numbers: one generation's candidates share the seeds; generations differ
    for seeds in seen[:4]:
        assert np.array_equal(seeds.reshape(4, 3), np.tile(seeds[:3], (4, 1)))
    assert len({tuple(s[:3]) for s in seen[:4]}) == 4
    # another design refuses to resume this record
    with pytest.raises(ValueError, match="another design"):
        design.optimise(TRIO, cohesive, generations=5, path=tmp_path / "part.h5", resume=True,
                        **{**kw, "seed": 6})


def test_ready_objective_scores_the_cohesive_size():
    pytest.importorskip("cma", reason="flonon_ti.design needs the optional pycma (the design extra)")
    # A quiet identical chain stays whole: the mean cohesive size is N exactly, for every candidate.
    quiet = dict(GUSTY, forcing=(fl.Gust("all", 0.0, 0.5),))     # the gusty kernel, gusts of size 0
    d = design.optimise(design.Variable("phase", 3, -0.1, 0.1), "cohesive_size", simulate_kwargs=quiet,
                        candidates=3, realisations=2, generations=1, fresh_realisations=4)
    assert np.all(d.scores == 3.0) and d.score == 3.0 and d.n_fresh == 4


@pytest.mark.parametrize("variables, kwargs, message", [
    (design.Variable("wingspan", 2, 0, 1), {}, "design variable 'wingspan' is not allowed"),
    (design.Variable("m_star", 2, 0.1, 0.2), {}, "'m_star' is not allowed: it is a formation argument"),
    (design.Variable("phase", 2, 1.0, 0.5), {}, "lower=1 must be below upper=0.5"),
    (design.Variable("phase", 4, 0.0, 1.0), {}, "4 is outside flyers 1..3"),
    (design.Variable("spacing", 1, 1.0, 1.5), {}, "1 is outside bond followers 2..3"),
    (design.Variable("phase", 2, 0.0, 1.0, initial=2.0), {}, "initial=2 of 'phase' at flyer 2 is not allowed"),
    (design.Variable("phase", 2, 0.0, 1.0), {"objective": "happiness"}, "objective='happiness' is not allowed"),
    (design.Variable("phase", 2, 0.0, 1.0), {"simulate_kwargs": dict(GUSTY, seed=3)}, r"\['seed'\] is not allowed"),
    (design.Variable("phase", 2, 0.0, 1.0), {"simulate_kwargs": dict(GUSTY, on_collision="stop")},
     "on_collision='stop'"),
    (design.Variable("phase", 2, 0.0, 1.0), {"candidates": 1}, "candidates=1 is not allowed"),
])
def test_bad_inputs_are_one_line_value_errors(variables, kwargs, message):
    kw = dict(objective="cohesive_size", simulate_kwargs=GUSTY, generations=1)
    kw.update(kwargs)
    with pytest.raises(ValueError, match=message) as info:
        design.optimise(variables, **kw)
    assert "\n" not in str(info.value)


def test_missing_pycma_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)        # import cma now raises ImportError
    with pytest.raises(ImportError, match=r"flonon_ti\[design\]"):
        design.optimise(design.Variable("phase", 2, 0.0, 1.0), simulate_kwargs=GUSTY, generations=1)


def test_median_lifetime_is_the_event_time_of_identical_formations():
    # No randomness: every realisation of the pair collides at the same time, so the median is that time.
    pushed = dict(n_flyers=2, t_end=20.0, spacing=7 / 6, forcing=(fl.DC(2, 0.8),))
    plain = fl.simulate(**pushed, save_every=None)
    assert plain.status[0] == "collision"
    scores, summaries = design.evaluate(design.Variable("phase", 2, -0.5, 0.5), [0.0], "median_lifetime",
                                        simulate_kwargs=pushed, realisations=3)
    assert scores[0] == pytest.approx(plain.event_time[0], rel=1e-12)
    value, lower, upper, n = summaries[0]
    assert n == 3 and lower <= value <= upper
