"""Rare failures: the probability that a formation fails before ``t_end``, by adaptive multilevel splitting.

:func:`splitting` estimates P(failure before t_end) for one set of physical
arguments under random forcing (``fl.Gust``), far below what brute force
reaches.  It needs only what :func:`flonon_ti.simulate` offers: the score (the
largest bond progress from the stable spacing towards a failure threshold, 1 at
one; ``simulate``'s ``stop_at_score``), a formation's complete state
(``keep_state=True``, ``start=``) and fresh random streams for copies
(``State.reseed``).

The method: adaptive multilevel splitting (the generalised form of Brehier,
Lelievre and Rousset, which stays unbiased with ties and many kills a level),
in ``groups`` independent groups of ``n`` trajectories.  Every trajectory is
run from its birth (t = 0 at first) to ``t_end`` with its score tracked; its
value is its score's maximum (a failure counts as above every level).  At each
level, a group kills every trajectory at or below its level, the value all but
about ``keep n`` of them reach, and replaces each with a copy of a surviving
one, chosen uniformly, from the point where that one's score first exceeded
the level, with a stream of its own.  The branch points come from one launch
(the parents again from their births, with their own streams, stopped just
above the level: ``stop_at_score``), the copies' futures from another.  A group
ends when its level reaches the failures (a score can pass 1 without one: a
bond beyond separation_spacing that comes back within the dwell): its estimate is the product of
its surviving fractions times the fraction that failed.  The estimate is the
mean of the groups' estimates and its standard error their standard deviation
over sqrt(groups): the groups are independent, so this is the method's own
variance estimator, whatever the score.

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
    levels : list of (stages,) arrays, each group's levels (scores; above 1 only where a score passed
        a threshold without a failure).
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


def splitting(*, t_end, n=200, groups=10, keep=0.5, seed=0, max_stages=100, **kwargs) -> SplittingResult:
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
        Fraction of a group kept at each level, in (0, 1).  At P ~ 2e-2 (30 repeats against 2 x 10^5
        brute-force formations) keep 0.5 agreed (+0.2 combined SE) and 0.2 read low (-1.7 SE).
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
    from .ensemble import initial_state
    from .params import build_problem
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

    # Every particle has a birth state (t = 0 at first, later the branch point it was copied from, with
    # a stream of its own) and its outcome to t_end: its score's maximum and whether it failed.  A copy
    # made from a trajectory that failed without crossing the level first is failed for good
    # ("absorbed": there is no state to continue).
    total = n * groups
    params = {k: v for k, v in run.items() if k != "physics"}
    problem = build_problem(dict(params, seed=fresh(total)))
    births = initial_state(problem, kwargs.get("physics"))
    absorbed = np.zeros(total, dtype=bool)

    def forward(rows):
        """Run the particles ``rows`` from their births to t_end, the score tracked (one launch)."""
        nonlocal cost
        start = births[rows]
        res = simulate(**run, start=start, stop_at_score=math.inf)
        cost += steps_taken(res, start.steps)
        return res

    res = forward(np.arange(total))
    score, failed = res.max_score.copy(), res.failed.copy()
    n_invalid += int(res.invalid.sum())
    product = np.ones(groups)
    estimates = np.full(groups, np.nan)
    levels = [[] for _ in range(groups)]
    fractions = [[] for _ in range(groups)]
    m = max(1, int(math.ceil(keep * n)))
    going = list(range(groups))
    for stage in range(1, max_stages + 2):
        parents, children, level_of = [], [], []
        for g in list(going):
            rows = np.arange(g * n, (g + 1) * n)
            phi = np.where(failed[rows], np.inf, score[rows])
            # The level: all but about m particles are at or below it (ties killed with it).
            level = np.sort(phi)[n - m - 1]
            alive = phi > level
            # A score can pass 1 without a failure (a bond beyond separation_spacing that comes back
            # within the dwell): only the failures themselves (+inf) are the target.
            if np.isinf(level) or not alive.any() or stage > max_stages:
                # Done: the level reached the failures (a group still going after max_stages counts 0).
                estimates[g] = product[g] * (np.mean(failed[rows]) if np.isinf(level) else 0.0)
                going.remove(g)
                continue
            levels[g].append(float(level))
            fractions[g].append(float(np.mean(alive)))
            product[g] *= np.mean(alive)
            killed = rows[~alive]
            parents.append(rng.choice(rows[alive], size=killed.size))
            children.append(killed)
            level_of.append(np.full(killed.size, np.nextafter(level, np.inf)))
        if not going:
            break
        parents, children, level_of = np.concatenate(parents), np.concatenate(children), np.concatenate(level_of)
        # Each parent once, from its birth with its own stream, stopped where its score first exceeded the
        # level: the branch point of its copies (one launch).
        real = ~absorbed[parents]
        unique, first = np.unique(parents[real], return_index=True)
        branch_of = {}
        if unique.size:
            start = births[unique]
            again = simulate(**run, start=start, stop_at_score=level_of[real][first], keep_state=True)
            cost += steps_taken(again, start.steps)
            branches = again.state
            for j, parent in enumerate(unique):
                branch_of[int(parent)] = (j, again.status[j] == "stopped")
        # The copies: a branch state with a fresh stream each, or absorbed.
        take, into = [], []
        for parent, child in zip(parents, children):
            j, stopped = branch_of.get(int(parent), (-1, False))
            if stopped:
                take.append(j)
                into.append(child)
                absorbed[child] = False
            else:
                absorbed[child] = True
                score[child], failed[child] = np.inf, True
        if take:
            take, into = np.array(take), np.array(into)
            copies = branches[take].reseed(fresh(take.size))
            births = _assign(births, into, copies)
            res = forward(into)
            score[into], failed[into] = res.max_score, res.failed
            n_invalid += int(res.invalid.sum())
    estimate = float(np.mean(estimates))
    se = float(np.std(estimates, ddof=1) / math.sqrt(groups))
    return SplittingResult(probability=estimate, standard_error=se, group_estimates=estimates,
                           levels=[np.array(v) for v in levels], fractions=[np.array(v) for v in fractions],
                           cost_flyer_steps=cost, cost_formation_runs=cost / (n_flyers * horizon_steps),
                           n_trajectories=n, n_invalid=n_invalid)


def _assign(births, rows, copies):
    """``births`` with its formations ``rows`` replaced by ``copies`` (a State of len(rows))."""
    from .state import State
    arrays = {k: v.copy() for k, v in births.arrays.items()}
    for k in arrays:
        arrays[k][rows] = copies.arrays[k]
    return State(step=max(births.step, copies.step), arrays=arrays, problem=births.problem,
                 settings=births.settings)
