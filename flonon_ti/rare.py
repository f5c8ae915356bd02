"""Rare failures: the probability that a formation fails before ``t_end``, by adaptive multilevel splitting.

:func:`splitting` estimates P(failure before t_end) for one set of physical
arguments under random forcing (``fl.Gust``), far below what brute force
reaches.  It needs only what :func:`flonon_ti.simulate` offers: the score (the
largest bond progress from the stable spacing towards a failure threshold, 1 at
one; ``simulate``'s ``stop_at_score``), a formation's complete state
(``keep_state=True``, ``start=``) and fresh random streams for copies
(``State.reseed``).

The method (fixed-effort adaptive splitting, with independent groups for the
error).  Each of ``groups`` independent groups holds ``n`` trajectories.  At
each stage, every trajectory of a group runs from its state to ``t_end`` with
the score tracked (one launch over all groups together); the stage's level is
the score that a fraction ``keep`` of them reached (a failure counts as
reaching every level).  If at least that many failed, or the level is at or
above 1, the group ends: its estimate is the product of the stage fractions
times the fraction that failed.  Otherwise the trajectories that reached the
level are run again from the same states with the same streams, now stopped at
the level (a second launch): their states there are resampled, ``n`` with
replacement, and each copy gets a stream of its own.  The estimate is the mean of
the groups' estimates and its standard error their standard deviation over
sqrt(groups): the groups are independent, so this is the method's own variance
estimator, with no assumption that the stages are independent.  Levels chosen
from the sample bias each group by O(1/n).

Cost is counted in flyer-steps (each formation's steps actually taken, times N)
and in formation-runs of the whole horizon (flyer-steps / (N t_end / dt)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["splitting", "SplittingResult"]


@dataclass
class SplittingResult:
    """The outcome of :func:`splitting`.

    Attributes
    ----------
    probability : the estimate of P(failure before t_end).
    standard_error : its standard error (spread of the group estimates over sqrt(groups)).
    group_estimates : (groups,) each group's estimate.
    levels : list of (stages,) arrays, each group's levels (scores in [0, 1)).
    fractions : list of (stages,) arrays, the fraction of each group reaching each level.
    cost_flyer_steps : flyer-steps taken by every launch.
    cost_formation_runs : the same in runs of one formation over the whole horizon.
    n_trajectories : trajectories per group and stage.
    n_invalid : trajectories that ended "diverged" or "history_exceeded" (counted as not failing).
    """

    probability: float
    standard_error: float
    group_estimates: np.ndarray
    levels: list = field(default_factory=list)
    fractions: list = field(default_factory=list)
    cost_flyer_steps: int = 0
    cost_formation_runs: float = 0.0
    n_trajectories: int = 0
    n_invalid: int = 0

    @property
    def relative_error(self) -> float:
        return self.standard_error / self.probability if self.probability > 0 else math.inf


def _check(name, value, kind, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float, np.floating)) or not (
            value >= low) or (kind is int and int(value) != value):
        raise ValueError(f"{name}={value!r} is not allowed: it must be {'an integer' if kind is int else 'a number'} "
                         f">= {low}")


def splitting(*, t_end, n=200, groups=10, keep=0.2, seed=0, max_stages=60, **kwargs) -> SplittingResult:
    """Estimate the probability that a formation fails before ``t_end`` under the given random forcing.

    Parameters
    ----------
    t_end : float
        The horizon, in the call's time unit.
    n : int
        Trajectories per group and stage (>= 10).
    groups : int
        Independent groups (>= 2); the standard error comes from their spread.
    keep : float
        Fraction of a group kept at each level, in (0, 1).
    seed : int
        Seed of the whole estimate (its streams and resampling): the same seed gives the same result.
    max_stages : int
        Stages at most per group; a group still going then counts as failing with probability 0.
    **kwargs
        The physical arguments of :func:`flonon_ti.simulate` (scalars: one formation's), e.g.
        ``n_flyers``, ``forcing`` (a ``fl.Gust``), ``dt``, ``spacing``.  Not ``seed``, ``t_end``,
        ``save_every``, ``stop_at_score``, ``keep_state``, ``start``, ``on_collision`` (stop).

    Returns
    -------
    SplittingResult
    """
    from .api import simulate
    for name in ("save_every", "stop_at_score", "keep_state", "start"):
        if name in kwargs:
            raise ValueError(f"{name}={kwargs[name]!r} is not allowed: splitting sets it")
    if kwargs.get("on_collision", "stop") != "stop":
        raise ValueError(f"on_collision={kwargs['on_collision']!r} is not allowed: splitting needs 'stop'")
    _check("n", n, int, 10)
    _check("groups", groups, int, 2)
    _check("max_stages", max_stages, int, 1)
    if not (isinstance(keep, (float, int, np.floating)) and 0.0 < keep < 1.0):
        raise ValueError(f"keep={keep!r} is not allowed: a fraction in (0, 1)")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} is not allowed: a non-negative integer")
    n, groups = int(n), int(groups)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    run = dict(kwargs, t_end=t_end, save_every=None)
    n_flyers = int(kwargs.get("n_flyers", 2))
    dt = float(kwargs.get("dt", 0.01))
    horizon_steps = int(round(t_end / dt))
    cost = 0
    n_invalid = 0

    def fresh(count):
        return rng.integers(0, 2**63, size=count, dtype=np.uint64)

    def steps_taken(res, start_steps):
        ends = np.where(np.isnan(res.event_time), horizon_steps, np.round(res.event_time / dt))
        return int(np.sum(ends - start_steps)) * n_flyers

    # Each group's particles: the first ones a State (None at the first stage: they start at t = 0 from
    # their seeds), the rest failed already (a failure is absorbing: a copy of a failed particle is failed).
    seeds0 = fresh(n * groups).reshape(groups, n)
    states = [None] * groups
    n_absorbed = np.zeros(groups, dtype=int)
    product = np.ones(groups)
    estimates = np.full(groups, np.nan)
    levels = [[] for _ in range(groups)]
    fractions = [[] for _ in range(groups)]
    m = max(1, int(math.ceil(keep * n)))

    def launch(groups_here, level_of=None, picks=None):
        """One launch over the groups' particles (``picks[g]``: which; default those with a state)."""
        nonlocal cost
        level = math.inf if level_of is None else None
        chosen = {g: (picks[g] if picks is not None else np.arange(n - n_absorbed[g])) for g in groups_here}
        chosen = {g: idx for g, idx in chosen.items() if idx.size}
        if not chosen:
            return {}, None
        levels_here = (np.concatenate([np.full(idx.size, level_of[g]) for g, idx in chosen.items()])
                       if level is None else level)
        if states[next(iter(chosen))] is None:        # the first stage: every group from t = 0
            seeds = np.concatenate([seeds0[g][idx] for g, idx in chosen.items()])
            res = simulate(**run, seed=seeds, stop_at_score=levels_here, keep_state=True)
            begun = np.zeros(seeds.size)
        else:
            start = _concat([states[g][idx] for g, idx in chosen.items()])
            res = simulate(**run, start=start, stop_at_score=levels_here, keep_state=True)
            begun = start.steps
        cost += steps_taken(res, begun)
        out, offset = {}, 0
        for g, idx in chosen.items():
            out[g] = slice(offset, offset + idx.size)
            offset += idx.size
        return out, res

    going = list(range(groups))
    for stage in range(1, max_stages + 2):
        # Every particle with a state runs to t_end, the score tracked: one launch for all groups.
        where, res = launch(going)
        levels_at, reruns = {}, {}
        for g in list(going):
            live = n - n_absorbed[g]
            score = np.full(n, np.inf)
            failed = np.ones(n, dtype=bool)
            if g in where:
                score[:live] = res.max_score[where[g]]
                failed[:live] = res.failed[where[g]]
                n_invalid += int(np.sum(res.invalid[where[g]]))
            phi = np.where(failed, np.inf, score)
            level = np.sort(phi)[::-1][m - 1]
            if level >= 1.0 or stage > max_stages:
                estimates[g] = product[g] * (np.mean(failed) if stage <= max_stages else 0.0)
                going.remove(g)
                continue
            reached = phi >= level
            levels[g].append(float(level))
            fractions[g].append(float(np.mean(reached)))
            product[g] *= np.mean(reached)
            # Those whose score crossed the level are run to it again; the others that reached it failed
            # on the way (a failure jumps past every level) or had failed already.
            crossed = np.flatnonzero(reached & (score >= level) & (np.arange(n) < live))
            reruns[g] = (crossed, int(np.sum(reached)) - crossed.size)
            levels_at[g] = level
        if not going:
            break
        # The crossing ones again, from the same states and streams, stopped at their group's level.
        where, res = launch(going, levels_at, {g: reruns[g][0] for g in going})
        for g in going:
            pool_states = np.zeros(0, dtype=int)
            n_failed_pool = reruns[g][1]
            if g in where:
                rows = np.arange(where[g].start, where[g].stop)
                stopped = res.status[where[g]] == "stopped"
                pool_states = rows[stopped]
                n_failed_pool += int(np.sum(~stopped))
            # n copies, uniformly from the pool; each copy of a state gets a stream of its own.
            choice = rng.integers(0, pool_states.size + n_failed_pool, size=n)
            picked = np.sort(choice[choice < pool_states.size])
            n_absorbed[g] = n - picked.size
            if picked.size:
                copies = res.state[pool_states[picked]].reseed(fresh(picked.size))
                states[g] = _pad(copies, n)
            else:
                states[g] = _pad(None, n, like=states, seeds=None)
    estimate = float(np.mean(estimates))
    se = float(np.std(estimates, ddof=1) / math.sqrt(groups))
    return SplittingResult(probability=estimate, standard_error=se, group_estimates=estimates,
                           levels=[np.array(v) for v in levels], fractions=[np.array(v) for v in fractions],
                           cost_flyer_steps=cost, cost_formation_runs=cost / (n_flyers * horizon_steps),
                           n_trajectories=n, n_invalid=n_invalid)


def _pad(state, n, like=None, seeds=None):
    """``state``'s formations then, up to n, repeats of its first (the failed particles' rows, never run)."""
    if state is None:
        return _Empty()
    if state.n_formations == n:
        return state
    return state[np.concatenate([np.arange(state.n_formations), np.zeros(n - state.n_formations, int)])]


class _Empty:
    """A group whose particles have all failed: nothing to run."""


def _concat(states):
    """Several States of one problem as one (formations in order)."""
    from .state import State
    first = states[0]
    return State(step=max(s.step for s in states),
                 arrays={k: np.concatenate([s.arrays[k] for s in states]) for k in first.arrays},
                 problem={k: np.concatenate([s.problem[k] for s in states]) for k in first.problem},
                 settings=dict(first.settings))
