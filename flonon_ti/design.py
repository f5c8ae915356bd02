"""Designing formations: CMA-ES over per-flyer arguments, the ensemble as the optimiser's population.

A *design* is a vector of per-flyer arguments of :func:`flonon_ti.simulate`
(``phase``, ``amplitude_ratio``, ``frequency_ratio``, ``mass_ratio``, the cgs
``amplitude``, ``frequency``, ``mass``) and per-bond initial ``spacing``,
each coordinate with its bounds (:class:`Variable`).  :func:`optimise` runs
CMA-ES (pycma, the optional extra ``pip install "flonon_ti[design]"``)
through its ask/tell interface:

* one generation is ONE ``simulate`` call of ``candidates x realisations``
  formations, formation ``e = c * realisations + r`` being candidate ``c`` in
  realisation ``r``;
* the realisations share their seeds across the candidates (common random
  numbers: every candidate meets the same gusts) and change from one
  generation to the next; the seeds derive from the design's ``seed``
  alone (``numpy.random.SeedSequence``), as does the optimiser's own
  random stream, so a design is reproducible bit for bit;
* the score (larger is better) is a ready objective (:data:`OBJECTIVES`) or
  the user's function ``f(result, candidate) -> (C,)`` of the generation's
  :class:`flonon_ti.Result` and the (E,) candidate index of each formation;
* every generation (candidates, scores, the optimiser's mean and step size,
  the seeds) is recorded in one HDF5 file, rewritten atomically (temporary
  file and rename) after each generation; ``resume=True`` replays the record
  through the optimiser (checking that it asks for the recorded candidates
  to the bit) and carries on after the last recorded generation;
* at the end the final mean of the search distribution and the best
  candidate ever scored are evaluated on fresh seeds (never used in the
  search); the better of the two is the design's ``best``, stored with its
  score, interval and sample count.

The optimiser works in coordinates scaled to [0, 1] by the bounds (pycma's
``BoundTransform`` keeps every candidate inside them); ``sigma`` is in those
units, i.e. a fraction of each variable's range.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["Variable", "Objective", "OBJECTIVES", "Design", "optimise", "load", "evaluate", "coordinates",
           "design_arguments", "group_lifetimes", "mean_interval"]

# Streams drawn from SeedSequence(seed, spawn_key=(PURPOSE, ...)): realisations of a generation,
# the fresh evaluation, the optimiser's own normals.
_GENERATION, _FRESH, _OPTIMISER = 0, 1, 2
_FLYER_KINDS = ("flyer", "bond")


def _require_cma():
    try:
        import cma
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError('flonon_ti.design needs pycma: pip install "flonon_ti[design]" (or pip install cma)') from exc
    return cma


# ----------------------------------------------------------------- design variables

@dataclass(frozen=True)
class Variable:
    """A per-flyer argument of :func:`flonon_ti.simulate` to design, with its bounds.

    Parameters
    ----------
    name : str
        A flyer argument (``phase``, ``amplitude_ratio``, ``frequency_ratio``,
        ``mass_ratio``, ``amplitude``, ``frequency``, ``mass``) or the bond
        argument ``spacing``.
    flyers : int, sequence of int, "all" or "followers"
        The flyers (1-based) whose value is designed, one coordinate each;
        for ``spacing`` the follower of the bond (2..N: bond n is the gap in
        front of flyer n).  "all" is 1..N (2..N for ``spacing``).
    lower, upper : float or sequence
        Bounds, in the argument's units (README parameter table), scalar or
        one per listed flyer; ``lower < upper``.
    initial : float or sequence, optional
        The search's starting mean (default: the middle of the bounds).
    """

    name: str
    flyers: Any
    lower: Any
    upper: Any
    initial: Any = None


@dataclass(frozen=True)
class _Coordinates:
    names: tuple          # (D,) argument names
    flyers: np.ndarray    # (D,) 1-based flyer numbers (the bond's follower for spacing)
    lower: np.ndarray     # (D,)
    upper: np.ndarray     # (D,)
    initial: np.ndarray   # (D,)

    @property
    def size(self):
        return len(self.names)

    def to_physical(self, unit):
        """(..., D) in [0, 1] -> argument values."""
        return self.lower + np.asarray(unit, float) * (self.upper - self.lower)

    def to_unit(self, physical):
        return (np.asarray(physical, float) - self.lower) / (self.upper - self.lower)


def _flyer_list(var, n_flyers):
    first = 2 if _kind(var.name) == "bond" else 1
    if isinstance(var.flyers, str):
        if var.flyers == "all":
            return list(range(first, n_flyers + 1))
        if var.flyers == "followers":
            return list(range(2, n_flyers + 1))
        raise ValueError(f"flyers={var.flyers!r} of variable {var.name!r} is not allowed: "
                         "use 1-based flyer numbers, 'all' or 'followers'")
    flyers = np.atleast_1d(np.asarray(var.flyers))
    if flyers.ndim != 1 or flyers.size == 0 or flyers.dtype.kind not in "iu":
        raise ValueError(f"flyers={var.flyers!r} of variable {var.name!r} is not allowed: "
                         "give one or more integer flyer numbers (1-based)")
    bad = flyers[(flyers < first) | (flyers > n_flyers)]
    if bad.size:
        what = f"bond followers {first}..{n_flyers}" if first == 2 else f"flyers 1..{n_flyers}"
        raise ValueError(f"flyers={var.flyers!r} of variable {var.name!r} is not allowed: "
                         f"{int(bad[0])} is outside {what}")
    return [int(n) for n in flyers]


def _kind(name):
    from .params import PARAMETER

    if name not in PARAMETER:
        raise ValueError(f"design variable {name!r} is not allowed: it is no argument of simulate; "
                         f"use a per-flyer one ({', '.join(_designable())}) or spacing")
    kind = PARAMETER[name].kind
    if kind not in _FLYER_KINDS:
        raise ValueError(f"design variable {name!r} is not allowed: it is a {kind} argument, not a per-flyer "
                         f"one; use {', '.join(_designable())} or spacing")
    return kind


def _designable():
    from .params import PARAMETERS

    return [p.name for p in PARAMETERS if p.kind == "flyer"]


def _per_flyer(value, count, what, var):
    arr = np.asarray(value, float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size != count):
        raise ValueError(f"{what}={value!r} of variable {var.name!r} is not allowed: give a scalar or "
                         f"one value per listed flyer ({count})")
    arr = np.broadcast_to(arr, (count,)).astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}={value!r} of variable {var.name!r} is not allowed: bounds must be finite")
    return arr


def coordinates(variables, n_flyers) -> _Coordinates:
    """The D coordinates of ``variables`` in a chain of ``n_flyers``: names, flyers, bounds, initial mean.

    The record's ``to_physical(unit)`` maps (..., D) points of [0, 1]^D to the
    arguments' units and ``to_unit`` back.  Bad variables raise one-line ValueErrors.
    """
    if isinstance(variables, Variable):
        variables = [variables]
    variables = list(variables)
    if not variables:
        raise ValueError("variables=[] is not allowed: give at least one Variable")
    names, flyers, lower, upper, initial, seen = [], [], [], [], [], set()
    for var in variables:
        if not isinstance(var, Variable):
            raise ValueError(f"variables item {var!r} is not allowed: each must be a flonon_ti.design.Variable")
        _kind(var.name)
        listed = _flyer_list(var, n_flyers)
        lo = _per_flyer(var.lower, len(listed), "lower", var)
        hi = _per_flyer(var.upper, len(listed), "upper", var)
        wrong = np.nonzero(~(lo < hi))[0]
        if wrong.size:
            i = wrong[0]
            raise ValueError(f"bounds of {var.name!r} at flyer {listed[i]} are not allowed: lower={lo[i]:g} must be "
                             f"below upper={hi[i]:g}")
        start = (lo + hi) / 2 if var.initial is None else _per_flyer(var.initial, len(listed), "initial", var)
        outside = np.nonzero((start < lo) | (start > hi))[0]
        if outside.size:
            i = outside[0]
            raise ValueError(f"initial={start[i]:g} of {var.name!r} at flyer {listed[i]} is not allowed: it must "
                             f"lie within [{lo[i]:g}, {hi[i]:g}]")
        for n in listed:
            if (var.name, n) in seen:
                raise ValueError(f"variable {var.name!r} at flyer {n} is not allowed twice")
            seen.add((var.name, n))
        names += [var.name] * len(listed)
        flyers += listed
        lower.append(lo)
        upper.append(hi)
        initial.append(start)
    return _Coordinates(tuple(names), np.asarray(flyers, int), np.concatenate(lower), np.concatenate(upper),
                        np.concatenate(initial))


def design_arguments(coords: _Coordinates, designs, base: dict, n_flyers: int, realisations: int) -> dict:
    """The ``simulate`` keywords that put ``designs`` (C, D) on ``C * realisations`` formations.

    Each designed argument becomes an (E, N) array ((E, N - 1) for ``spacing``)
    filled with the base value (the caller's keyword or simulate's default)
    and the designed columns.
    """
    from .params import DEFAULTS

    designs = np.atleast_2d(np.asarray(designs, float))
    rows = np.repeat(designs, realisations, axis=0)            # formation e = c * R + r
    out = {}
    for name in dict.fromkeys(coords.names):
        width = n_flyers - 1 if _kind(name) == "bond" else n_flyers
        given = base.get(name, DEFAULTS[name])
        if given is None:
            raise ValueError(f"{name}=None is not allowed with a design of {name!r}: give its base value "
                             "(required in cgs units)")
        try:
            value = np.broadcast_to(np.asarray(given, float), (width,))
        except ValueError:
            raise ValueError(f"{name} of shape {np.shape(given)} is not allowed with a design of {name!r}: the base "
                             f"value must be a scalar or one per {'bond' if width < n_flyers else 'flyer'} "
                             f"({width})") from None
        table = np.tile(value, (rows.shape[0], 1))
        for d in np.nonzero(np.asarray(coords.names) == name)[0]:
            column = coords.flyers[d] - (2 if width < n_flyers else 1)
            table[:, column] = rows[:, d]
        out[name] = table
    return out


# ----------------------------------------------------------------- objectives

@dataclass(frozen=True)
class Objective:
    """A ready score of a candidate over its realisations (larger is better).

    ``score(result, candidate, n_candidates, **options) -> (C,)`` and
    ``summary(result, **options) -> (value, lower, upper, n)`` (one group of
    formations: the value, its interval at ``level`` and the sample count).
    """

    name: str
    long_name: str
    units: str
    score: Callable
    summary: Callable
    truncate_only: bool = False


def mean_interval(values, level=0.95):
    """Mean, Student-t interval and count of the finite ``values``."""
    from scipy.stats import t as student

    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    n = values.size
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(values.mean())
    if n == 1:
        return mean, math.nan, math.nan, 1
    half = float(student.ppf(0.5 + level / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half, n


def _cohesive(result):
    """(E,) flyers still cohesive at the end; NaN for an invalid formation (no outcome)."""
    alive = np.asarray(result.n_alive, float)
    return np.where(np.asarray(result.invalid, bool), np.nan, alive)


def _by_candidate(values, candidate, n_candidates):
    out = np.full(n_candidates, np.nan)
    for c in range(n_candidates):
        v = values[candidate == c]
        v = v[np.isfinite(v)]
        if v.size:
            out[c] = v.mean()
    return out


def _score_size(result, candidate, n_candidates, level=0.95):
    return _by_candidate(_cohesive(result), candidate, n_candidates)


def _summary_size(result, level=0.95):
    return mean_interval(_cohesive(result), level)


def _score_fraction(result, candidate, n_candidates, level=0.95):
    return _score_size(result, candidate, n_candidates) / result.n_flyers


def _summary_fraction(result, level=0.95):
    value, lo, hi, n = _summary_size(result, level)
    return value / result.n_flyers, lo / result.n_flyers, hi / result.n_flyers, n


def group_lifetimes(result, first):
    """How long the leader and the ``first - 1`` flyers behind it stay together.

    Returns ``times`` (E,) (the first end among flyers 1..first, else the
    run's end), ``failed`` (E,) (that end is a physical failure) and
    ``invalid`` (E,) (it is diverged or history_exceeded: no outcome).  As in
    :func:`flonon_ti.stats.cohesion_survival`: in stop mode a failure behind
    flyer ``first`` censors the group at that time.
    """
    from .stats import _FAILURE_KINDS, _INVALID_KINDS, _run_end

    config = json.loads(getattr(result, "config", "") or "{}")
    end = _run_end(result, None)
    kinds = np.asarray(result.flyer_status).astype(str)[:, :first]
    when = np.asarray(result.flyer_event_time, float)[:, :first]
    watched_to = np.full(kinds.shape[0], end)
    if config.get("on_collision", "stop") == "stop":
        frozen = np.asarray(result.status).astype(str) != "ok"
        watched_to = np.where(frozen, np.asarray(result.event_time, float), end)
    at_end = np.where(kinds != "ok", when, np.inf)
    who = np.argmin(at_end, axis=1)
    rows = np.arange(kinds.shape[0])
    at = at_end[rows, who]
    broke = np.isfinite(at)
    kind = kinds[rows, who]
    times = np.minimum(np.where(broke, at, watched_to), end)
    return times, broke & np.isin(kind, _FAILURE_KINDS), broke & np.isin(kind, _INVALID_KINDS)


def _median(times, failed, end, level):
    from .stats import kaplan_meier

    km = kaplan_meier(times, failed, level)
    cap = lambda x: min(x, end)                                       # noqa: E731  (inf: outlived the run)
    return cap(km.median), cap(km.median_lower), cap(km.median_upper), km.n


def _score_lifetime(result, candidate, n_candidates, level=0.95, first=None):
    from .stats import _run_end

    first = result.n_flyers if first is None else int(first)
    times, failed, invalid = group_lifetimes(result, first)
    end = _run_end(result, None)
    out = np.full(n_candidates, np.nan)
    for c in range(n_candidates):
        keep = (candidate == c) & ~invalid
        if np.any(keep):
            out[c] = _median(times[keep], failed[keep], end, level)[0]
    return out


def _summary_lifetime(result, level=0.95, first=None):
    from .stats import _run_end

    first = result.n_flyers if first is None else int(first)
    times, failed, invalid = group_lifetimes(result, first)
    return _median(times[~invalid], failed[~invalid], _run_end(result, None), level)


#: The ready objectives, by name.  ``median_lifetime`` takes ``first`` (the
#: group of the leader and the ``first - 1`` behind it; default all N) through
#: ``objective_options``; a median beyond the run's end counts as the run's end.
OBJECTIVES = {o.name: o for o in (
    Objective("cohesive_size", "mean number of flyers still cohesive at t_end (truncate mode)", "flyers",
              _score_size, _summary_size, truncate_only=True),
    Objective("cohesive_fraction", "mean fraction of the flyers still cohesive at t_end (truncate mode)", "1",
              _score_fraction, _summary_fraction, truncate_only=True),
    Objective("n_max", "mean maximal cohesive size N_max (n_alive at t_end of a truncate run)", "flyers",
              _score_size, _summary_size, truncate_only=True),
    Objective("median_lifetime", "Kaplan-Meier median lifetime of the first flyers' group", "run's time unit",
              _score_lifetime, _summary_lifetime),
)}


def _objective(objective, base):
    if callable(objective) and not isinstance(objective, str):
        return None, f"{getattr(objective, '__module__', '?')}.{getattr(objective, '__qualname__', repr(objective))}"
    if objective not in OBJECTIVES:
        raise ValueError(f"objective={objective!r} is not allowed: use one of {', '.join(OBJECTIVES)} "
                         "or a function f(result, candidate) -> (C,) scores")
    ready = OBJECTIVES[objective]
    if ready.truncate_only and base.get("on_collision", "stop") != "truncate":
        raise ValueError(f"objective={objective!r} is not allowed with on_collision="
                         f"{base.get('on_collision', 'stop')!r}: it counts the cohesive flyers of a truncate run "
                         "(give on_collision='truncate')")
    return ready, objective


# ----------------------------------------------------------------- the run

@dataclass(frozen=True)
class Design:
    """A design run as recorded in its file.

    Attributes
    ----------
    names : (D,) str
        The argument of each coordinate.
    flyers : (D,) int
        Its flyer (1-based; the bond's follower for ``spacing``).
    lower, upper : (D,) float
        Bounds, in the argument's units.
    candidates : (G, C, D) float
        Every generation's candidates.
    scores : (G, C) float
        Their scores (larger is better; NaN: no valid realisation).
    mean : (G, D) float
        The optimiser's mean after each generation (inside the bounds).
    sigma : (G,) float
        Its step size after each generation, in units of each variable's range.
    seeds : (G, R) uint64
        The realisations' seeds of each generation (shared by its candidates).
    best : (D,) float
        The best design (the final mean or the best candidate, whichever
        scored higher on fresh seeds); NaN until evaluated.
    best_from : str
        "mean" or "candidate".
    score, score_lower, score_upper : float
        The best design's score on fresh seeds and its interval (a ready
        objective; NaN for a user's function).
    n_fresh : int
        Fresh realisations behind that score (valid ones for a ready objective).
    mean_score, candidate_score : float
        The fresh scores of the final mean and of the best candidate.
    objective : str
    path : str
    """

    names: tuple
    flyers: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    candidates: np.ndarray
    scores: np.ndarray
    mean: np.ndarray
    sigma: np.ndarray
    seeds: np.ndarray
    best: np.ndarray
    best_from: str
    score: float
    score_lower: float
    score_upper: float
    n_fresh: int
    mean_score: float
    candidate_score: float
    objective: str
    path: str

    @property
    def n_generations(self) -> int:
        return int(self.scores.shape[0])

    def values(self, name, design=None):
        """``{flyer: value}`` of argument ``name`` in ``design`` (D,) (default: ``best``)."""
        design = self.best if design is None else np.asarray(design, float)
        return {int(n): float(v) for a, n, v in zip(self.names, self.flyers, design) if a == name}


def _seeds(seed, purpose, index, count):
    ss = np.random.SeedSequence(int(seed), spawn_key=(purpose, index))
    return ss.generate_state(count, dtype=np.uint64)


class _Optimiser:
    """pycma's CMA-ES on [0, 1]^D with its own random stream (the global NumPy state is left as it was)."""

    def __init__(self, cma, x0, sigma0, popsize, seed):
        key = np.random.SeedSequence(int(seed), spawn_key=(_OPTIMISER,)).generate_state(4)
        self._state = np.random.RandomState(key).get_state()
        opts = {"bounds": [0.0, 1.0], "popsize": int(popsize), "seed": np.nan, "verbose": -9,
                "verb_disp": 0, "verb_log": 0, "tolfun": 0.0, "tolx": 0.0, "tolfunhist": 0.0,
                "tolstagnation": 10**9, "tolflatfitness": 10**9, "maxiter": math.inf, "maxfevals": math.inf,
                # pycma's default cap (a third of the range) fails to apply in one dimension; the bounds suffice
                "maxstd": math.inf}
        self.es = self._with_own_stream(lambda: cma.CMAEvolutionStrategy(list(x0), float(sigma0), opts))

    def _with_own_stream(self, call):
        outside = np.random.get_state()
        np.random.set_state(self._state)
        try:
            return call()
        finally:
            self._state = np.random.get_state()
            np.random.set_state(outside)

    def ask(self):
        return np.asarray(self._with_own_stream(self.es.ask), float)

    def tell(self, unit, scores):
        # CMA-ES minimises; a candidate without a valid realisation ranks last.
        losses = np.where(np.isfinite(scores), -np.asarray(scores, float), np.inf)
        if np.all(np.isinf(losses)):
            losses = np.zeros_like(losses)
        worst = np.max(losses[np.isfinite(losses)])
        losses = np.where(np.isfinite(losses), losses, worst + 1.0 + abs(worst))
        self._with_own_stream(lambda: self.es.tell(list(unit), list(losses)))

    @property
    def mean(self):
        return np.clip(np.asarray(self.es.result.xfavorite, float), 0.0, 1.0)

    @property
    def sigma(self):
        return float(self.es.sigma)


def _fingerprint(coords, objective_name, options, base, candidates, realisations, sigma0, seed):
    from .params import config_text

    return json.dumps(dict(names=list(coords.names), flyers=coords.flyers.tolist(), lower=coords.lower.tolist(),
                           upper=coords.upper.tolist(), initial=coords.initial.tolist(), objective=objective_name,
                           objective_options=json.loads(config_text(options)), simulate=json.loads(config_text(base)),
                           candidates=int(candidates), realisations=int(realisations), sigma0=float(sigma0),
                           seed=int(seed)), sort_keys=True)


def _simulate(coords, designs, base, n_flyers, realisations, seeds):
    from .api import simulate

    kw = dict(base)
    kw.update(design_arguments(coords, designs, base, n_flyers, realisations))
    kw["seed"] = np.tile(np.asarray(seeds, np.uint64), np.atleast_2d(designs).shape[0])
    return simulate(**kw)


def _scores(ready, objective, options, res, n_candidates, realisations):
    candidate = np.repeat(np.arange(n_candidates), realisations)
    if ready is None:
        scores = np.asarray(objective(res, candidate), float)
    else:
        scores = ready.score(res, candidate, n_candidates, **options)
    if scores.shape != (n_candidates,):
        raise ValueError(f"objective returned scores of shape {scores.shape}: it must return one per candidate "
                         f"({n_candidates},)")
    return scores


def optimise(variables, objective="cohesive_size", *, simulate_kwargs, candidates=None, realisations=16,
             generations=20, sigma0=0.25, seed=0, path=None, resume=False, fresh_realisations=None,
             objective_options=None, level=0.95, progress=False) -> Design:
    """Design per-flyer arguments with CMA-ES, one ``simulate`` call per generation.

    Parameters
    ----------
    variables : Variable or sequence of Variable
        The D design coordinates and their bounds.
    objective : str or callable
        A name of :data:`OBJECTIVES`, or ``f(result, candidate) -> (C,)``:
        the scores (larger is better) of the C candidates from the
        generation's Result of ``C * realisations`` formations and the (E,)
        candidate index (0-based) of each formation.
    simulate_kwargs : dict
        Every other keyword of :func:`flonon_ti.simulate` (scalars for the
        formation arguments; the designed arguments' base values scalar or
        per flyer).  ``seed`` is the design's own; ``save_every`` defaults to
        None (no trajectories) unless given.
    candidates : int, optional
        Population size C (default: pycma's 4 + 3 ln D).
    realisations : int
        Realisations R per candidate (common seeds within a generation).
    generations : int
        Total generations (a resumed run counts those already recorded).
    sigma0 : float
        Initial step size, as a fraction of each variable's range (0, 1].
    seed : int
        Key of the realisations' seeds, the fresh seeds and the optimiser's stream.
    path : str or os.PathLike, optional
        The HDF5 record, rewritten atomically after every generation.
    resume : bool
        Continue the record at ``path`` (same arguments) after its last generation.
    fresh_realisations : int, optional
        Realisations of the final evaluation on fresh seeds (default:
        ``realisations``; 0: none).
    objective_options : dict, optional
        Keywords of a ready objective (``first`` for ``median_lifetime``).
    level : float
        Confidence level of the fresh score's interval.
    progress : bool
        Print one line per generation.

    Returns
    -------
    Design
    """
    base = dict(simulate_kwargs)
    if "seed" in base:
        raise ValueError("simulate_kwargs['seed'] is not allowed: the design draws the realisations' seeds "
                         "from its own seed")
    base.setdefault("save_every", None)
    n_flyers = int(base.get("n_flyers", 2))
    coords = coordinates(variables, n_flyers)
    ready, objective_name = _objective(objective, base)
    options = dict(objective_options or {})
    if ready is None and options:
        raise ValueError("objective_options is not allowed with a user's objective function")
    for name, value, low in (("realisations", realisations, 1), ("generations", generations, 1)):
        if not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name}={value!r} is not allowed: it must be an integer >= {low}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed={seed!r} is not allowed: it must be an integer >= 0")
    if candidates is None:
        candidates = 4 + int(3 * math.log(coords.size))
    if not isinstance(candidates, (int, np.integer)) or candidates < 2:
        raise ValueError(f"candidates={candidates!r} is not allowed: it must be an integer >= 2")
    if not 0.0 < float(sigma0) <= 1.0:
        raise ValueError(f"sigma0={sigma0!r} is not allowed: it is a fraction of each variable's range, in (0, 1]")
    fresh = int(realisations if fresh_realisations is None else fresh_realisations)
    if fresh < 0:
        raise ValueError(f"fresh_realisations={fresh_realisations!r} is not allowed: it must be >= 0")
    if resume and path is None:
        raise ValueError("resume=True is not allowed without path: the record to resume lives there")
    fingerprint = _fingerprint(coords, objective_name, options, base, candidates, realisations, sigma0, seed)
    cma = _require_cma()

    opt = _Optimiser(cma, coords.to_unit(coords.initial), sigma0, candidates, seed)
    record = dict(unit=[], scores=[], mean=[], sigma=[], seeds=[])
    if resume and os.path.exists(path):
        done = _read_record(path, fingerprint)
        for g in range(done["scores"].shape[0]):
            unit = opt.ask()
            if not np.array_equal(unit, done["unit"][g]):
                raise ValueError(f"resume from {os.fspath(path)!r} is not allowed: the optimiser does not ask for "
                                 f"the recorded candidates of generation {g} (another pycma or NumPy version?)")
            opt.tell(unit, done["scores"][g])
            # the mean and step size as the optimiser holds them (the file's mean is in the arguments' units)
            for key, value in (("unit", unit), ("scores", done["scores"][g]), ("mean", opt.mean),
                               ("sigma", opt.sigma), ("seeds", done["seeds"][g])):
                record[key].append(value)
    for g in range(len(record["scores"]), int(generations)):
        unit = opt.ask()
        seeds = _seeds(seed, _GENERATION, g, realisations)
        res = _simulate(coords, coords.to_physical(unit), base, n_flyers, realisations, seeds)
        scores = _scores(ready, objective, options, res, candidates, realisations)
        opt.tell(unit, scores)
        for key, value in (("unit", unit), ("scores", scores), ("mean", opt.mean), ("sigma", opt.sigma),
                           ("seeds", seeds)):
            record[key].append(value)
        if path is not None:
            _write(path, coords, record, fingerprint, objective_name, None)
        if progress:
            print(f"generation {g + 1}/{generations}: best {np.nanmax(scores):.6g}, mean {np.nanmean(scores):.6g}, "
                  f"sigma {opt.sigma:.3g}", flush=True)

    best = _fresh_best(coords, record, base, n_flyers, fresh, seed, ready, objective, options, level)
    if path is not None:
        _write(path, coords, record, fingerprint, objective_name, best)
    return _design(coords, record, best, objective_name, path)


def evaluate(variables, design, objective="cohesive_size", *, simulate_kwargs, realisations, seed=0,
             objective_options=None, level=0.95):
    """One design (D,) (or several, (C, D)) on ``realisations`` seeds of ``seed``'s fresh stream.

    Returns ``(scores, summaries)``: the (C,) scores and, for a ready
    objective, one ``(value, lower, upper, n)`` per design (else None).
    """
    base = dict(simulate_kwargs)
    base.setdefault("save_every", None)
    n_flyers = int(base.get("n_flyers", 2))
    coords = coordinates(variables, n_flyers)
    ready, _ = _objective(objective, base)
    designs = np.atleast_2d(np.asarray(design, float))
    return _evaluate(coords, designs, base, n_flyers, realisations, _seeds(seed, _FRESH, 0, realisations), ready,
                     objective, dict(objective_options or {}), level)


def _evaluate(coords, designs, base, n_flyers, realisations, seeds, ready, objective, options, level):
    res = _simulate(coords, designs, base, n_flyers, realisations, seeds)
    scores = _scores(ready, objective, options, res, designs.shape[0], realisations)
    if ready is None:
        return scores, None
    summaries = []
    for c in range(designs.shape[0]):
        rows = slice(c * realisations, (c + 1) * realisations)
        summaries.append(ready.summary(_rows(res, rows), level=level, **options))
    return scores, summaries


def _rows(res, rows):
    """The formations ``rows`` of a Result (events and counts; no trajectories are kept here)."""
    import dataclasses

    cut = {}
    for f in dataclasses.fields(res):
        value = getattr(res, f.name)
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == res.n_formations \
                and f.name not in ("t", "t_stats"):
            cut[f.name] = value[rows]
    cut["stats"] = {k: v[rows] for k, v in res.stats.items()}
    cut["parameters"] = {k: (v[rows] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == res.n_formations
                             else v) for k, v in res.parameters.items()}
    return dataclasses.replace(res, **cut)


def _fresh_best(coords, record, base, n_flyers, fresh, seed, ready, objective, options, level):
    if fresh == 0 or not record["scores"]:
        return None
    scores = np.asarray(record["scores"], float)
    g, c = np.unravel_index(np.nanargmax(np.where(np.isfinite(scores), scores, -np.inf)), scores.shape)
    unit = np.stack([record["mean"][-1], record["unit"][g][c]])
    designs = coords.to_physical(unit)
    fresh_scores, summaries = _evaluate(coords, designs, base, n_flyers, fresh, _seeds(seed, _FRESH, 0, fresh), ready,
                                        objective, options, level)
    pick = 1 if fresh_scores[1] > fresh_scores[0] else 0
    value, lower, upper, n = summaries[pick] if summaries else (fresh_scores[pick], math.nan, math.nan, fresh)
    return dict(best=designs[pick], best_from=("mean", "candidate")[pick], score=float(value),
                score_lower=float(lower), score_upper=float(upper), n_fresh=int(n),
                mean_score=float(fresh_scores[0]), candidate_score=float(fresh_scores[1]))


# ----------------------------------------------------------------- the file

_LAYOUT = ("flonon_ti.design record: generation/{candidates (G, C, D), candidates_unit (G, C, D), scores (G, C), "
           "mean (G, D), sigma (G,), seeds (G, R)}; variable/{name, flyer, lower, upper, initial} (D,); "
           "best/{design (D,), score, score_lower, score_upper, n_fresh, mean_score, candidate_score} once "
           "evaluated on fresh seeds. Scores: larger is better.")


def _units(coords):
    """Each coordinate's units (the parameter table's), and the one unit of a design vector if they agree."""
    from .params import PARAMETER

    each = [PARAMETER[n].units if PARAMETER[n].units not in ("-", "") else "1" for n in coords.names]
    return each, each[0] if len(set(each)) == 1 else "mixed: see variable/units"


def _write(path, coords, record, fingerprint, objective_name, best):
    import h5py

    from .store import root_attrs, seal, write_array

    each, vector = _units(coords)
    ready = OBJECTIVES.get(objective_name)
    score_units = ready.units if ready is not None else ""

    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    unit = np.asarray(record["unit"], float)
    try:
        with h5py.File(tmp, "w") as f:
            root_attrs(f, "design")
            f.attrs["layout"] = _LAYOUT
            f.attrs["design"] = fingerprint
            f.attrs["objective"] = objective_name
            v = f.create_group("variable")
            write_array(v, "name", np.asarray(coords.names, dtype=object), long_name="simulate argument designed")
            write_array(v, "units", np.asarray(each, dtype=object), long_name="units of each coordinate")
            write_array(v, "flyer", coords.flyers, units="1", long_name="flyer, 1-based (the bond's follower for spacing)")
            write_array(v, "lower", coords.lower, units=vector, long_name="lower bound, in the argument's units")
            write_array(v, "upper", coords.upper, units=vector, long_name="upper bound, in the argument's units")
            write_array(v, "initial", coords.initial, units=vector, long_name="initial mean of the search")
            g = f.create_group("generation")
            write_array(g, "candidates", coords.to_physical(unit), units=vector, long_name="candidates, in the arguments' units")
            write_array(g, "candidates_unit", unit, units="1",
                        long_name="candidates scaled to [0, 1] by the bounds, as the optimiser asked for them")
            write_array(g, "scores", np.asarray(record["scores"], float), units=score_units, long_name=f"score ({objective_name}), "
                        "larger is better; NaN: no valid realisation")
            write_array(g, "mean", coords.to_physical(np.asarray(record["mean"], float)), units=vector,
                        long_name="the optimiser's mean after the generation, in the arguments' units")
            write_array(g, "sigma", np.asarray(record["sigma"], float), units="1",
                        long_name="the optimiser's step size after the generation, as a fraction of each range")
            write_array(g, "seeds", np.asarray(record["seeds"], np.uint64), units="1",
                        long_name="seeds of the generation's realisations, shared by its candidates")
            if best is not None:
                b = f.create_group("best")
                b.attrs["best_from"] = best["best_from"]
                write_array(b, "design", best["best"], units=vector, long_name="best design, in the arguments' units")
                for key, text in (("score", "score on fresh seeds"), ("score_lower", "lower end of its interval"),
                                  ("score_upper", "upper end of its interval"),
                                  ("mean_score", "fresh score of the final mean"),
                                  ("candidate_score", "fresh score of the best candidate")):
                    write_array(b, key, np.float64(best[key]), units=score_units, long_name=text)
                write_array(b, "n_fresh", np.int64(best["n_fresh"]), units="1",
                            long_name="fresh realisations behind the score")
            seal(f)                        # every group's attributes under their digest, as every file of the package
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _read_record(path, fingerprint):
    import h5py

    with h5py.File(path, "r") as f:
        stored = f.attrs.get("design")
        if stored != fingerprint:
            raise ValueError(f"resume from {os.fspath(path)!r} is not allowed: the file records another design "
                             "(variables, bounds, objective, simulate keywords, sizes or seed differ)")
        g = f["generation"]
        return dict(unit=g["candidates_unit"][()], scores=g["scores"][()], seeds=g["seeds"][()])


def _design(coords, record, best, objective_name, path):
    nan = math.nan
    best = best or dict(best=np.full(coords.size, nan), best_from="", score=nan, score_lower=nan, score_upper=nan,
                        n_fresh=0, mean_score=nan, candidate_score=nan)
    unit = np.asarray(record["unit"], float).reshape(len(record["unit"]), -1, coords.size)
    return Design(names=coords.names, flyers=coords.flyers, lower=coords.lower, upper=coords.upper,
                  candidates=coords.to_physical(unit), scores=np.asarray(record["scores"], float),
                  mean=coords.to_physical(np.asarray(record["mean"], float).reshape(-1, coords.size)),
                  sigma=np.asarray(record["sigma"], float), seeds=np.asarray(record["seeds"], np.uint64),
                  best=np.asarray(best["best"], float), best_from=best["best_from"], score=best["score"],
                  score_lower=best["score_lower"], score_upper=best["score_upper"], n_fresh=best["n_fresh"],
                  mean_score=best["mean_score"], candidate_score=best["candidate_score"], objective=objective_name,
                  path=None if path is None else os.fspath(path))


def load(path) -> Design:
    """The :class:`Design` recorded at ``path``."""
    import h5py

    with h5py.File(path, "r") as f:
        if f.attrs.get("kind") != "design":
            raise ValueError(f"path={os.fspath(path)!r} is not allowed: it is no flonon_ti.design record")
        v, g = f["variable"], f["generation"]
        names = tuple(v["name"].asstr()[()])
        coords = _Coordinates(names, v["flyer"][()], v["lower"][()], v["upper"][()], v["initial"][()])
        record = dict(unit=list(g["candidates_unit"][()]), scores=list(g["scores"][()]),
                      mean=list(coords.to_unit(g["mean"][()])), sigma=list(g["sigma"][()]), seeds=list(g["seeds"][()]))
        best = None
        if "best" in f:
            b = f["best"]
            best = dict(best=b["design"][()], best_from=str(b.attrs["best_from"]),
                        **{k: float(b[k][()]) for k in ("score", "score_lower", "score_upper", "mean_score",
                                                        "candidate_score")}, n_fresh=int(b["n_fresh"][()]))
        return _design(coords, record, best, str(f.attrs["objective"]), path)
