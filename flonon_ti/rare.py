"""Rare failures: the probability that a formation fails before ``t_end``, by splitting or by resampling.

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

Below P ~ 1e-5 this splitting fails on a gusted pair (measured at 0.09 F0,
n = 100): a group descends from one ancestor by level 15, and the copies of a
branch point, made where the spacing first passes the level (near its turning
point; the gust force is continuous, so the next steps are nearly
deterministic), all reach the same maximum: the levels creep by 1e-4 and the
group goes extinct, every survivor tied.  More trajectories do not help (four
groups of 400: three extinct).  The score counts the spacing, not the bond's
speed, so a copy starts past its peak.

:func:`resampling` (the genealogical particle method of Del Moral and Garnier)
is the method for those probabilities: groups of formations run side by side
and are resampled every ``every`` in proportion to exp(tilt x the growth of
their largest bond amplitude, or of an importance function of the bonds' spacing,
its rate and the gusts on their flyers), the amplitude a quantity of the state
that grows while a bond gathers energy, before its spacing peaks; a failure is
banked when it happens.  Its formations stay in one
``flonon_ti.ensemble.DeviceEnsemble`` throughout: an interval is one
launch, a resampling copies only the formations that change, in place, and
only their state and status come back to the host (an estimate of 20,000
formation-runs of a pair took 15.8 s, against 149.7 s when each interval was a
``simulate`` call from a ``State``: docs/performance_history.md).

Cost is counted in flyer-steps (each formation's steps actually taken, times N)
and in formation-runs of the whole horizon (flyer-steps / (N t_end / dt)).

:func:`gust_importance` changes the law of the gusts instead of copying
formations: each formation runs once, with a deterministic :class:`Push` (a
Gaussian bump of force on some flyers) added to its gust at a random push time,
and each failure is weighed by the exact likelihood ratio of its gust's
innovations.  A held force added to an Ornstein-Uhlenbeck gust is a shift of its
innovations, so the ratio needs only the formation's own normals, read back from
its seed on the host (``flonon_ti.rng.path_normals``, equal to the kernels'
to the bit); no kernel changes, and the estimate is unbiased for any push.  It
is the method for a pair far below brute force: at 0.075 F0 (P about 4.6e-7) one
estimate of 30,000 formations (9-13 s) has a relative error of 0.04-0.08, where
the resampling's of 10^5 had 0.4-1.0.  Its push wants the failures' most likely gust
path: :func:`learn_push` fits one to the mean gust before the failures (brute
force at stronger gusts, or a cross-entropy step under a push);
benchmarks/bench_push.py takes a pair's from linear response to its committor's
direction, which served better.  A chain's failures (N = 4) followed neither a
pair's push on its last bond nor a learned one (measured: a few failures, one or
two carrying each estimate).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["splitting", "resampling", "SplittingResult", "Push", "gust_importance", "learn_push",
           "ImportanceResult"]

# The most bytes of formation states :func:`resampling` holds at once (it runs its groups in batches; a step's copies take about four times this).
STATE_BYTES = 200 * 2**20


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


def _is_number(value) -> bool:
    """A real number, not a bool (which Python counts as an int)."""
    return not isinstance(value, bool) and isinstance(value, (int, np.integer, float, np.floating))


def _check(name, value, kind, low):
    if not _is_number(value) or not (value >= low) or (kind is int and int(value) != value):
        raise ValueError(f"{name}={value!r} is not allowed: it must be {'an integer' if kind is int else 'a number'} "
                         f">= {low}")


def _check_common(method, kwargs, seed):
    """The arguments every estimator shares: what it sets itself, stop mode and seed."""
    for name in ("save_every", "stop_at_score", "keep_state", "start"):
        if name in kwargs:
            raise ValueError(f"{name}={kwargs[name]!r} is not allowed: {method} sets it")
    if kwargs.get("on_collision", "stop") != "stop":
        raise ValueError(f"on_collision={kwargs['on_collision']!r} is not allowed: {method} needs 'stop'")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} is not allowed: a non-negative integer")


def _check_groups(n, groups):
    """The sizes of splitting and resampling: trajectories a group and independent groups."""
    _check("n", n, int, 10)
    _check("groups", groups, int, 2)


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
    _check_common("splitting", kwargs, seed)
    _check_groups(n, groups)
    _check("max_stages", max_stages, int, 1)
    if not (isinstance(keep, (float, int, np.floating)) and 0.0 < keep < 1.0):
        raise ValueError(f"keep={keep!r} is not allowed: a fraction in (0, 1)")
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


def resampling(*, t_end, n=2000, groups=10, tilt=10.0, every=0.5, ess_fraction=1.0, bond_period=None, importance=None,
               seed=0, **kwargs) -> SplittingResult:
    """Estimate P(failure before ``t_end``) by resampling at fixed times, tilted towards failure.

    The genealogical particle method (Del Moral and Garnier 2005): ``groups`` independent groups of
    ``n`` formations; every ``every`` each group is resampled in proportion to
    exp(tilt (A_now - A_then)), A a formation's importance (by default its bond amplitude, below;
    capped at 1), A_then its value at the last resampling; the copies go on with streams of their
    own.  A formation that fails within an interval is banked there, with exp(tilt (A_0 - A_then))
    (A_0 the value at t = 0, where every formation starts alike) times the product of the group's mean
    weights so far, and leaves the group (weight 0; so does an invalid one): a group's estimate is
    the sum of what it banked, unbiased for any tilt and interval, which set only the variance.
    Every formation runs each interval once, so an estimate costs at most ``n groups``
    formation-runs, whatever P.

    The amplitude: for each bond, the spacing's departure d = S - S* and its rate v = dS/dt (both
    with the events' wavelength U0 / f_up) make the amplitude sqrt(d^2 + (v / omega)^2) of a bond
    oscillating at its natural frequency omega = 2 pi / bond_period, in units of the distance from S*
    to the nearer threshold; A is the largest over bonds.  Unlike the spacing's running maximum (the
    score of :func:`splitting`), it grows with the energy a bond gathers before its spacing peaks, so
    the resampling picks formations on their way to a failure rather than past their peak.  It
    does not tell a bond on its way to a collision from one as far stretched, which is what a
    pair's committor (the chance to fail, measured from copies: benchmarks/bench_committor.py)
    turns on, with the gust on the follower; ``importance`` takes such a function instead.

    Parameters
    ----------
    t_end : float
        The horizon, in the call's time unit.
    n : int
        Formations per group (>= 10).
    groups : int
        Independent groups (>= 2); the standard error comes from their spread.
    tilt : float
        The weight's exponent per unit of amplitude (>= 0; 0 is brute force).  Too weak and the
        groups seldom fail; too strong and the failures fill the groups early and their weights spread.
        With the amplitude (1 at failure) about 1.5 ln(1 / P) served a gusted pair: 9 at 2.4e-3, 11 at
        5e-4, 23 at 1.6e-6, 25 at 7e-7.  With an ``importance`` that reads 1 where the chance to fail
        is 1/2 and 0 at the start, ln(1 / (2 P)), so that exp(tilt A) grows as 1 / q: 14 at 5e-7.
    every : float
        The time between resamplings, in the call's time unit (a positive multiple of dt).
    ess_fraction : float
        In (0, 1]: at each ``every`` a group is resampled only when its effective sample size,
        (sum w)^2 / sum w^2 over its n formations (a failed one weighs 0), is below this fraction of n;
        otherwise its weights carry on to the next check, and its failures are banked with the same
        exp(tilt (A_0 - A_then)).  1 (the default): at every check.  Fewer resamplings copy fewer
        formations: a pair at 0.075 F0, 10^5 formations an estimate, every 0.1 period, took 29 s an
        estimate at 0.5 (2 groups of 50,000) and 53 s at 1 (10 of 10,000), with the same spread
        (0.45 and 0.46 of the mean, 10 estimates each); 0.2 spread 0.62.
    bond_period : float or None
        The bond's natural period in leader periods; None: the formation's separation dwell (by
        default one period of the pair's bond mode, ``simulate``'s ``separation_dwell``).
    importance : callable or None
        What A is.  None: the bond amplitude above.  Otherwise ``importance(departure, rate,
        force_up, force_down)``, four (E, B) arrays with a column per bond (an open group's followers
        2 to N, a ring's flyers 1 to N): the spacing's departure S - S* and its rate dS/dt (event
        wavelengths, per leader period) and the gust force held on the bond's upstream and downstream
        flyer (F0, summed over the Gust terms; 0 without one).  It returns each bond's value, (E, B),
        1 where failure is as likely as not; a formation's A is its bonds' largest, within [0, 1].
        Whatever it is, the estimate stays unbiased; a function that ranks states by their chance
        to fail lowers the variance.
    seed : int
        Seed of the whole estimate (its streams and resampling): the same seed gives the same result.
    **kwargs
        The physical arguments of :func:`flonon_ti.simulate`, as for :func:`splitting`.

    Returns
    -------
    SplittingResult (``levels``: each group's resampling times; ``fractions``: its mean weights there)
    """
    from .ensemble import DEFAULT_PHYSICS, DeviceEnsemble
    from .outcomes import CODES, FAILURES, INVALID
    from .params import build_problem
    from .physics import check_physics
    _check_common("resampling", kwargs, seed)
    _check_groups(n, groups)
    _check("tilt", tilt, float, 0.0)
    if not _is_number(ess_fraction) or not 0 < ess_fraction <= 1:
        raise ValueError(f"ess_fraction={ess_fraction!r} is not allowed: a number in (0, 1]")
    dt = float(kwargs.get("dt", 0.01))
    horizon_steps = int(round(t_end / dt))
    if not _is_number(every) or not every > 0 or abs(every / dt - round(every / dt)) > 1e-9 * max(1.0, every / dt):
        raise ValueError(f"every={every!r} is not allowed: a positive multiple of dt={dt!r}")
    if bond_period is not None and (not _is_number(bond_period) or not 0 < bond_period < math.inf):
        raise ValueError(f"bond_period={bond_period!r} is not allowed: None or a positive finite number")
    if importance is not None and not callable(importance):
        raise ValueError(f"importance={importance!r} is not allowed: None or a function of (departure, rate, "
                         "force_up, force_down)")
    n, groups, tilt = int(n), int(groups), float(tilt)
    stride = int(round(every / dt))
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    params = {k: v for k, v in kwargs.items() if k != "physics"}
    physics = kwargs.get("physics") or DEFAULT_PHYSICS
    check_physics(physics)
    n_flyers = int(kwargs.get("n_flyers", 2))
    marks = list(range(stride, horizon_steps, stride)) + [horizon_steps]
    cost, n_invalid = 0, 0
    estimates = np.zeros(groups)
    times, means = [[] for _ in range(groups)], [[] for _ in range(groups)]
    failure_codes = [CODES[name] for name in FAILURES]
    invalid_codes = [CODES[name] for name in INVALID]

    def fresh(count):
        return rng.integers(0, 2**63, size=count, dtype=np.uint64)

    # Groups run side by side, as many as keep their device arrays within STATE_BYTES (a pair's
    # formation is 12 kB, six flyers' 37 kB); each is resampled within itself.  The formations stay
    # on the device throughout: an interval is one advance, a resampling copies only the formations
    # that change (DeviceEnsemble.copy_formations), and only state and status come to the host.
    one = build_problem(dict(params, t_end=t_end, save_every=None, seed=0), check_memory=False)
    g0 = 0
    while g0 < groups:
        batch = int(min(groups - g0, max(1, STATE_BYTES // (n * one.memory_bytes() // one.n_formations))))
        total = n * batch
        # stop_at_score only for S*, the amplitude's centre: the score is not tracked (NaN level).
        problem = build_problem(dict(params, t_end=t_end, save_every=None, seed=fresh(total), stop_at_score=1.0))
        problem = dataclasses.replace(problem, score=np.column_stack([np.full(total, np.nan), problem.score[:, 1]]))
        ensemble = DeviceEnsemble(problem, physics)

        def value_now():
            # A now, capped at 1: a bond past its barrier goes on to fail with little help, and weighting
            # its run to the collision would put one formation over the whole group.
            now = ensemble.problem
            held = None
            if now.gusty and importance is not None:
                held = ensemble.read("gusts").reshape(total, n_flyers, -1)
            bonds = _bonds(ensemble.read("state"), held, now.form, now.flyer, now.score[:, 1])
            if importance is None:
                return np.minimum(_amplitude(bonds, now.form, now.score[:, 1], bond_period), 1.0)
            values = np.asarray(importance(*bonds), dtype=float)
            if values.shape != bonds[0].shape:
                raise ValueError(f"importance returned shape {values.shape}, which is not allowed: "
                                 f"{bonds[0].shape}, a value per formation and bond")
            # Below 0 reads as 0: a bond swinging away from failure (a pair's extension half a period
            # after its compression) would otherwise take its lineage's weight down and up again.
            return np.clip(values.max(axis=1), 0.0, 1.0) if values.shape[1] else np.zeros(total)

        first = value_now()                      # every formation starts from the same state
        then = first.copy()                      # A at the group's last resampling
        log_product, begin = np.zeros(batch), 0  # log of the product of the mean weights so far
        running = np.ones(total, dtype=bool)     # ok at the interval's start: not yet banked
        for mark in marks:
            ensemble.reseed(fresh(total))
            ensemble.advance(mark)
            status, event_time = ensemble.read("status"), ensemble.read("event_time")
            ends = np.where(np.isnan(event_time), mark, np.round(event_time / problem.dt))
            cost += int(np.sum(np.where(running, ends - begin, 0))) * n_flyers
            begin = mark
            failed = running & np.isin(status[:, 0], failure_codes)
            n_invalid += int(np.sum(running & np.isin(status[:, 0], invalid_codes)))
            # The failures of this interval count now, each by exp(tilt (A_0 - A_then)) times the product
            # so far (A_0 at t = 0, 0 for the amplitude); then they (and any invalid formation) leave the
            # group, weight 0.
            banked = np.where(failed, np.exp(tilt * (first - then)), 0.0).reshape(batch, n).mean(axis=1)
            estimates[g0:g0 + batch] += np.exp(log_product) * banked
            if mark == horizon_steps:
                break
            value = value_now()
            alive = (status[:, 0] == CODES["ok"]).reshape(batch, n)
            log_w = (tilt * (value - then)).reshape(batch, n)
            top = np.max(np.where(alive, log_w, -np.inf), axis=1, keepdims=True)
            gone = ~alive.any(axis=1)            # a group with nothing left to run contributes no more
            top[gone] = 0.0
            w = np.where(alive, np.exp(log_w - top), 0.0)
            # Which groups resample now: every one (ess_fraction 1), or those whose weights spread so
            # that their effective size fell below ess_fraction n; the others carry their weights on.
            with np.errstate(invalid="ignore", divide="ignore"):
                ess = np.sum(w, axis=1) ** 2 / np.sum(w * w, axis=1) / n
            resample = ~gone & ((ess_fraction >= 1.0) | (ess < ess_fraction))
            log_product += np.where(gone, -np.inf, np.where(
                resample, top[:, 0] + np.log(np.maximum(w.mean(axis=1), 1e-300)), 0.0))
            # Systematic resampling within each group: a formation's number of copies is its weight's
            # share of n, rounded up or down at random (unbiased); the mean weight enters the estimate.
            # A formation with copies keeps its place, and its extra copies take the places of the
            # formations with none (the order within a group does not matter).
            into, source = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]
            for b in np.flatnonzero(resample):
                held = np.flatnonzero(w[b] > 0)          # only a formation with weight can be copied
                edges = np.cumsum(w[b, held]) / np.sum(w[b, held])
                edges[-1] = 1.0
                picks = held[np.minimum(np.searchsorted(edges, (rng.random() + np.arange(n)) / n, side="right"),
                                        held.size - 1)]
                copies = np.bincount(picks, minlength=n)
                into.append(b * n + np.flatnonzero(copies == 0))
                source.append(b * n + np.repeat(np.arange(n), np.maximum(copies - 1, 0)))
            into, source = np.concatenate(into), np.concatenate(source)
            ensemble.copy_formations(into, source)
            fresh_start = np.repeat(resample, n)
            then = np.where(fresh_start, value, then)
            then[into] = value[source]
            # A resampled group's slots all hold live copies; elsewhere the banked and invalid stay out
            # (a gone group has none alive and is not resampled).
            running = fresh_start | alive.ravel()
            for b in np.flatnonzero(resample):
                times[g0 + b].append(mark * dt)
                means[g0 + b].append(float(np.exp(log_product[b])))
        ensemble.close()
        g0 += batch
    estimate = float(np.mean(estimates))
    se = float(np.std(estimates, ddof=1) / math.sqrt(groups))
    return SplittingResult(probability=estimate, standard_error=se, group_estimates=estimates,
                           levels=[np.array(v) for v in times], fractions=[np.array(v) for v in means],
                           cost_flyer_steps=cost, cost_formation_runs=cost / (n_flyers * horizon_steps),
                           n_trajectories=n, n_invalid=n_invalid)



# ----------------------------------------------------------------- importance sampling of the gusts

@dataclass(frozen=True)
class Push:
    """A deterministic push towards failure: a Gaussian bump of force on each of ``flyers``.

    The bump on flyer ``flyers[i]`` peaks at ``peak[i]`` (F0, signed) ``lead[i]`` before the push
    time (the call's time unit; negative: after it), with width ``sigma[i]``, and is cut beyond
    ``reach`` widths.  :func:`gust_importance` adds it at a random push time to the flyer's gust force;
    :func:`learn_push` fits one to the mean gust force of the failures.
    """

    flyers: tuple
    peak: tuple
    lead: tuple
    sigma: tuple
    reach: float = 3.0

    def __post_init__(self):
        for name in ("flyers", "peak", "lead", "sigma"):
            value = getattr(self, name)
            if np.ndim(value) != 1 or len(value) != len(self.flyers) or len(value) == 0:
                raise ValueError(f"Push.{name}={value!r} is not allowed: one value per flyer of "
                                 f"flyers={self.flyers!r} (at least one)")
            object.__setattr__(self, name, tuple(float(v) if name != "flyers" else v for v in value))
        if not all(isinstance(f, (int, np.integer)) and not isinstance(f, bool) and f >= 1 for f in self.flyers) \
                or len(set(self.flyers)) != len(self.flyers):
            raise ValueError(f"Push.flyers={self.flyers!r} is not allowed: distinct flyer numbers from 1")
        object.__setattr__(self, "flyers", tuple(int(f) for f in self.flyers))
        if not all(math.isfinite(v) for v in self.peak + self.lead):
            raise ValueError(f"Push.peak={self.peak!r}, lead={self.lead!r} are not allowed: finite numbers")
        if not all(math.isfinite(v) and v > 0 for v in self.sigma):
            raise ValueError(f"Push.sigma={self.sigma!r} is not allowed: positive finite numbers")
        if not (_is_number(self.reach) and 0 < self.reach < math.inf):
            raise ValueError(f"Push.reach={self.reach!r} is not allowed: a positive finite number")

    def scaled(self, factor) -> "Push":
        """The same push with every peak times ``factor``."""
        return dataclasses.replace(self, peak=tuple(factor * v for v in self.peak))


@dataclass
class ImportanceResult:
    """The outcome of :func:`gust_importance`.

    Attributes
    ----------
    probability : the estimate of P(failure before t_end).
    standard_error : its standard error (the weighted failures' spread over sqrt(n)).
    n_formations : formations run.
    n_failed : of them, failures (under the push).
    n_invalid : formations that ended "diverged" or "history_exceeded" (counted as not failing).
    weights : (n_failed,) each failure's likelihood ratio (its share of the estimate, times n).
    failure_times : (n_failed,) when each failed.
    effective_failures : (sum w)^2 / sum w^2 over the failures: how many carry the estimate.
    cost_flyer_steps, cost_formation_runs : as in :class:`SplittingResult`.
    push : the :class:`Push`; push_times : (J,) the times it was placed at.
    """

    probability: float
    standard_error: float
    n_formations: int
    n_failed: int
    n_invalid: int
    weights: np.ndarray
    failure_times: np.ndarray
    effective_failures: float
    cost_flyer_steps: int
    cost_formation_runs: float
    push: Push
    push_times: np.ndarray

    @property
    def relative_error(self) -> float:
        return self.standard_error / self.probability if self.probability > 0 else math.inf


class _PushPlan:
    """A push on the step grid, and the likelihood ratios of the gusts' innovations it implies.

    A Gust's force is F_0 = I xi_0, F_k = rho F_{k-1} + kick xi_k, held over step k.  Adding a
    deterministic force G_k (held too: the bump is read at the step's start, which "ab4" does once a
    step) is the same process driven by xi_k + b_k, b_0 = G_0 / I and b_k = (G_k - rho G_{k-1}) / kick,
    so a path under the push weighs p / q = exp(-sum b xi - sum b^2 / 2) against the unpushed law: exact
    at any dt, with the formation's own xi read back from its seed (flonon_ti.rng.path_normals).  The
    push time is one of J on a grid, drawn uniformly; the weight is that of the mixture, 1 / mean_j
    q_j / p, which stays bounded where any one push time's would not.

    Push times start as soon as a bump fits after the scheme's start-up steps (RK4 reads a force between
    step times): a bump that would reach back into them is cut nearer its peak, on both sides, so that
    failures that start early have push times too (without them, one failure at t = 5 carried 72 % of
    an estimate: a gust at t = 1.5 - 2.5 that no push time matched).
    """

    def __init__(self, push, *, dt, horizon_steps, every_steps, startup_steps, rho, kick, intensity):
        self.push, self.dt, self.rho, self.kick, self.intensity = push, dt, rho, kick, intensity
        self.columns = [f - 1 for f in push.flyers]
        # Each bump on whole steps: its peak lead steps before the push step, cut half a step beyond its
        # last whole step (no step time on an edge), and after the start-up steps.
        lead = np.array([int(round(v / dt)) for v in push.lead])
        reach = np.array([max(1, int(round(push.reach * s / dt))) for s in push.sigma])
        self.push_steps = np.arange(max(1, startup_steps + 2 + lead.min()), horizon_steps + 1, every_steps)
        if self.push_steps.size == 0:
            raise ValueError(f"push={push!r} is not allowed with t_end={horizon_steps * dt!r}: no push time fits "
                             "between the scheme's start-up and the horizon")
        centre = self.push_steps[:, None] - lead[None, :]                      # (J, flyers)
        self.half = np.clip(np.minimum(reach[None, :], centre - startup_steps - 1), 0, None)
        # The bump's first step (where a flyer has none under a push time, anywhere in range: no shift).
        self.first = np.where(self.half > 0, centre - self.half, np.clip(centre, 0, horizon_steps))
        # beta[i][j, l]: flyer i's innovation shift at step first[j, i] + l under push time j, l from 0 to
        # 2 half + 1 (one past the bump: its OU decay), zeros beyond; no bump where half is 0.
        self.beta, self.cumulative = [], []
        for i in range(len(push.flyers)):
            width = 2 * int(reach[i]) + 2
            offset = np.arange(width)[None, :] - self.half[:, [i]]               # steps from the peak
            inside = (np.abs(offset) <= self.half[:, [i]]) & (self.half[:, [i]] > 0)
            g = np.where(inside, push.peak[i] * np.exp(-(offset * dt) ** 2 / (2 * push.sigma[i] ** 2)), 0.0)
            b = np.empty_like(g)
            b[:, 0] = g[:, 0] / kick            # the step before the bump holds no push
            b[:, 1:] = (g[:, 1:] - rho * g[:, :-1]) / kick
            self.beta.append(b)
            self.cumulative.append(np.concatenate([np.zeros((b.shape[0], 1)), np.cumsum(b * b, axis=1)], axis=1))

    @property
    def times(self):
        return self.push_steps * self.dt

    def impulses(self, chosen):
        """The Impulse terms of formations whose push times are ``chosen`` (E,) indices of the grid."""
        from scipy.special import erf

        from .forcing import Impulse
        out = []
        for i, flyer in enumerate(self.push.flyers):
            sigma, steps = self.push.sigma[i], self.half[chosen, i]
            half = (steps + 0.5) * self.dt
            magnitude = np.where(steps > 0, self.push.peak[i] * math.sqrt(2.0 * math.pi) * sigma
                                 * erf(half / (sigma * math.sqrt(2.0))), 0.0)
            # No bump: a kick of 0, as long as Impulse allows (two steps).
            out.append(Impulse(flyer, magnitude, (self.first[chosen, i] + steps) * self.dt,
                               np.where(steps > 0, 2.0 * half, 2.0 * self.dt), sigma))
        return tuple(out)

    def shift(self, i, j, length):
        """(length,) flyer i's innovation shifts b_k, k = 0 .. length - 1, under push time j."""
        b = np.zeros(length)
        lo = int(self.first[j, i])
        hi = min(lo + self.beta[i].shape[1], length)
        if hi > lo:
            b[lo:hi] = self.beta[i][j, :hi - lo]
        return b

    def log_ratios(self, eta, i):
        """(J,) log q_j / p of flyer i's innovations ``eta`` (k = 0 .. m; the path stops there)."""
        m = eta.size - 1
        beta, first = self.beta[i], self.first[:, i]
        padded = np.zeros(max(eta.size, int(first.max()) + beta.shape[1]))
        padded[:eta.size] = eta
        windows = np.lib.stride_tricks.sliding_window_view(padded, beta.shape[1])[first]
        inside = np.clip(m - first + 1, 0, beta.shape[1])
        return np.einsum("jl,jl->j", windows, beta) - 0.5 * self.cumulative[i][np.arange(first.size), inside]

    def weight(self, xi, j):
        """A failure's likelihood ratio p / q_mixture from its unpushed innovations ``xi`` (m + 1, flyers),
        pushed at push time j."""
        total = np.zeros(self.push_steps.size)
        for i, column in enumerate(self.columns):
            eta = xi[:, column] + self.shift(i, j, xi.shape[0])
            total += self.log_ratios(eta, i)
        top = total.max()
        return math.exp(-(top + math.log(np.mean(np.exp(total - top)))))

    def applied(self, xi, j):
        """(m + 1, n_flyers) each flyer's gust force under push time j, from the innovations ``xi``."""
        eta = xi.copy()
        for i, column in enumerate(self.columns):
            eta[:, column] += self.shift(i, j, xi.shape[0])
        return _ou_path(eta, self.intensity, self.rho, self.kick)


def _gust_of(kwargs, push, n_flyers):
    """The call's one Gust (its term number, rho and kick at dt, intensity), checked against ``push``."""
    from .forcing import ALL_FLYERS, FOLLOWERS, Gust
    from .schemes import SCHEMES
    method = kwargs.get("method", "ab4")
    if method != "ab4":
        raise ValueError(f"method={method!r} is not allowed: gust importance sampling needs 'ab4', which reads "
                         "the force once a step, at its start (the push is held as the gust is)")
    forcing = kwargs.get("forcing", ())
    forcing = (forcing,) if not isinstance(forcing, (tuple, list)) else tuple(forcing)
    gusts = [k for k, term in enumerate(forcing) if isinstance(term, Gust)]
    if len(gusts) != 1:
        raise ValueError(f"forcing={forcing!r} is not allowed: gust importance sampling needs exactly one fl.Gust")
    term = forcing[gusts[0]]
    for name in ("intensity", "correlation", "t_on"):
        if not _is_number(getattr(term, name)):
            raise ValueError(f"Gust.{name}={getattr(term, name)!r} is not allowed here: one number for every formation")
    if not term.intensity > 0 or not 0 < term.correlation < math.inf or term.t_on != 0:
        raise ValueError(f"forcing={term!r} is not allowed: gust importance sampling needs intensity > 0, a finite "
                         "correlation > 0 and t_on = 0")
    who = term.flyers
    gusted = (set(range(1, n_flyers + 1)) if who == ALL_FLYERS else set(range(2, n_flyers + 1)) if who == FOLLOWERS
              else {int(who)} if _is_number(who) else None)
    if gusted is None:
        raise ValueError(f"Gust.flyers={who!r} is not allowed here: one flyer, 'all' or 'followers'")
    if push is not None and not set(push.flyers) <= gusted:
        raise ValueError(f"push.flyers={push.flyers!r} is not allowed: only flyers the gust acts on "
                         f"({sorted(gusted)}); a push elsewhere has no likelihood ratio")
    dt = float(kwargs.get("dt", 0.01))
    ratio = dt / float(term.correlation)
    rho, kick = math.exp(-ratio), float(term.intensity) * math.sqrt(-math.expm1(-2.0 * ratio))
    return dict(term=gusts[0], forcing=forcing, rho=rho, kick=kick, intensity=float(term.intensity),
                startup=SCHEMES[method].startup_steps, gusted=sorted(f for f in gusted if f <= n_flyers))


def _pushed_runs(*, t_end, push, n, chunk, every, seed, kwargs, keep_forces=0):
    """Run ``n`` formations under ``push`` (or none) at random push times; each failure's weight (and
    its gust forces before it, ``keep_forces`` steps, when asked)."""
    from .api import simulate
    _check_common("gust importance sampling", kwargs, seed)
    _check("n", n, int, 1)
    _check("chunk", chunk, int, 1)
    if push is not None and not isinstance(push, Push):
        raise ValueError(f"push={push!r} is not allowed: a fl.rare.Push")
    n_flyers = _one_size(kwargs)
    if push is not None and max(push.flyers) > n_flyers:
        raise ValueError(f"push.flyers={push.flyers!r} is not allowed: flyers 1 to n_flyers={n_flyers}")
    gust = _gust_of(kwargs, push, n_flyers)
    dt = float(kwargs.get("dt", 0.01))
    if not _is_number(t_end) or not t_end > 0:
        raise ValueError(f"t_end={t_end!r} is not allowed: a positive number")
    horizon_steps = int(round(t_end / dt))
    every = 5 * dt if every is None else every
    if not _is_number(every) or not every > 0 or abs(every / dt - round(every / dt)) > 1e-9 * max(1.0, every / dt):
        raise ValueError(f"every={every!r} is not allowed: a positive multiple of dt={dt!r}")
    plan = None if push is None else _PushPlan(
        push, dt=dt, horizon_steps=horizon_steps, every_steps=int(round(every / dt)), startup_steps=gust["startup"],
        rho=gust["rho"], kick=gust["kick"], intensity=gust["intensity"])
    # Every formation's seed and push time from the call's seed alone: the estimate does not depend on chunk.
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    seeds = rng.integers(0, 2**63, size=int(n), dtype=np.uint64)
    chosen = None if plan is None else rng.integers(0, plan.push_steps.size, size=int(n))   # push time indices
    from .rng import path_normals
    weights, times, forces, cost, n_invalid = [], [], [], 0, 0
    for lo in range(0, int(n), int(chunk)):
        rows = slice(lo, min(int(n), lo + int(chunk)))
        forcing = gust["forcing"] if plan is None else gust["forcing"] + plan.impulses(chosen[rows])
        res = simulate(**dict(kwargs, forcing=forcing), t_end=t_end, seed=seeds[rows], save_every=None)
        ends = np.where(np.isnan(res.event_time), horizon_steps, np.round(res.event_time / dt)).astype(np.int64)
        cost += int(ends.sum()) * n_flyers
        n_invalid += int(res.invalid.sum())
        for e in np.flatnonzero(res.failed):
            # The innovations the failure depends on: to the step it was found in (a collision or stall at
            # its crossing time within that step; one more is harmless, its ratio averaging 1).  A
            # separation's time is where the spacing first crossed, a dwell before it was found: all of
            # the horizon's, then.
            m = horizon_steps if res.status[e] == "separation" else min(
                int(math.floor(res.event_time[e] / dt + 1e-9)) + 1, horizon_steps)
            xi = path_normals(int(seeds[rows][e]), m + 1, n_flyers, gust["term"])
            j = None if plan is None else int(chosen[rows][e])
            weights.append(1.0 if plan is None else plan.weight(xi, j))
            times.append(res.event_time[e])
            if keep_forces:
                applied = (_unpushed(xi, gust) if plan is None else plan.applied(xi, j))
                window = np.full((keep_forces, n_flyers), np.nan)
                take = applied[-keep_forces:]
                window[keep_forces - take.shape[0]:] = take
                forces.append(window)
    return dict(weights=np.array(weights), times=np.array(times), forces=forces, cost=cost, n_invalid=n_invalid,
                plan=plan, horizon_steps=horizon_steps, n_flyers=n_flyers)


def _one_size(kwargs):
    """The call's ``n_flyers``: one integer for every formation (the push names its flyers)."""
    value = kwargs.get("n_flyers", 2)
    if not _is_number(value) or int(value) != value or value < 1:
        raise ValueError(f"n_flyers={value!r} is not allowed here: one integer >= 1 for every formation")
    return int(value)


def _unpushed(xi, gust):
    """(m + 1, N) the gust forces from the innovations ``xi`` without a push."""
    return _ou_path(xi, gust["intensity"], gust["rho"], gust["kick"])


def _ou_path(eta, intensity, rho, kick):
    """(m + 1, N) F_0 = I eta_0, F_k = rho F_{k-1} + kick eta_k (a linear filter along axis 0)."""
    from scipy.signal import lfilter
    drive = kick * eta
    drive[0] = intensity * eta[0]
    return lfilter([1.0], [1.0, -rho], drive, axis=0)


def gust_importance(*, t_end, push, n=10_000, chunk=20_000, every=None, seed=0, **kwargs) -> ImportanceResult:
    """Estimate P(failure before ``t_end``) by importance sampling of the gusts: a push towards failure.

    Each of ``n`` formations runs once, with the deterministic ``push`` (:class:`Push`) added to its
    gust force at a push time drawn uniformly from a grid (every ``every``, from the scheme's start-up to
    ``t_end``; a bump that would reach back into the start-up is cut nearer its peak).  Adding a held force
    G_k to an Ornstein-Uhlenbeck gust is the same as shifting its innovations, so each failure's
    likelihood ratio against the unpushed gusts is exact (docs/numerics.md), and the estimate,
    the mean over the formations of failed x ratio, is unbiased for any push; the push sets only the
    variance.  The ratio is the mixture's over every push time, read back from each formation's own
    random stream (flonon_ti.rng.path_normals).  A push close to the failures' mean gust force path
    (:func:`learn_push`) serves best: a pair at 0.075 F0, P about 5e-7, gave one estimate's relative
    error 0.18 from 20,000 formations.

    Parameters
    ----------
    t_end : float
        The horizon, in the call's time unit.
    push : Push
        The push, on flyers the gust acts on.
    n : int
        Formations (>= 1); the standard error is their weighted failures' spread over sqrt(n).
    chunk : int
        Formations a ``simulate`` call (memory only: the estimate does not depend on it).
    every : float or None
        Spacing of the push times, a positive multiple of dt (None: 5 dt).
    seed : int
        Seed of the whole estimate (streams and push times): the same seed gives the same result.
    **kwargs
        The physical arguments of :func:`flonon_ti.simulate` for one formation, with exactly one
        ``fl.Gust`` in ``forcing`` (scalar intensity > 0, finite correlation, t_on 0) and ``method``
        "ab4" (one read of the force a step, at its start, as the gust is held).  Not ``seed``,
        ``t_end``, ``save_every``, ``stop_at_score``, ``keep_state``, ``start``, ``on_collision`` (stop).

    Returns
    -------
    ImportanceResult
    """
    if not isinstance(push, Push):
        raise ValueError(f"push={push!r} is not allowed: a fl.rare.Push (learn_push fits one)")
    out = _pushed_runs(t_end=t_end, push=push, n=n, chunk=chunk, every=every, seed=seed, kwargs=kwargs)
    w, n = out["weights"], int(n)
    total = np.zeros(n)
    total[:w.size] = w
    p = float(total.mean())
    se = float(total.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
    return ImportanceResult(probability=p, standard_error=se, n_formations=n, n_failed=int(w.size),
                            n_invalid=out["n_invalid"], weights=w, failure_times=out["times"],
                            effective_failures=float(w.sum() ** 2 / np.sum(w * w)) if w.size else 0.0,
                            cost_flyer_steps=out["cost"],
                            cost_formation_runs=out["cost"] / (out["n_flyers"] * out["horizon_steps"]),
                            push=push, push_times=out["plan"].times)


def learn_push(*, t_end, n, push=None, window=None, every=None, chunk=20_000, seed=0, flyers=None, **kwargs):
    """A :class:`Push`: a Gaussian bump fitted to each flyer's mean gust force before the failures.

    Runs ``n`` formations, unpushed (``push=None``: brute force, at gusts strong enough that
    failures are common) or under ``push`` (a cross-entropy step: the failures' forces weighed by
    their likelihood ratios, at the gusts of interest), takes every failure's gust force on each
    flyer over the ``window`` before it (the call's time unit; None: four correlation times) and
    fits peak exp(-(t + lead)^2 / (2 sigma^2)), t the time to the failure, to their weighted mean
    (scipy.optimize.curve_fit).  In the limit of weak gusts that mean tends to the most likely
    force path to a failure, the push that serves :func:`gust_importance` best.

    Parameters
    ----------
    t_end, chunk, every, seed, **kwargs : as for :func:`gust_importance`.
    n : int
        Formations to run.
    push : Push or None
        The proposal to learn under (None: none).
    window : float or None
        How far back from each failure the forces are averaged.
    flyers : sequence of int or None
        The flyers to push (1-based; None: every flyer the gust acts on).

    Returns
    -------
    (Push, dict): the push, and what it was fitted to (``lag`` (W,) the time before failure,
    ``mean_force`` (W, N), ``failures``, ``effective_failures``, ``cost_formation_runs``).
    """
    from scipy.optimize import curve_fit
    n_flyers = _one_size(kwargs)
    gust = _gust_of(kwargs, push, n_flyers)
    dt = float(kwargs.get("dt", 0.01))
    correlation = float(gust["forcing"][gust["term"]].correlation)
    window = 4.0 * correlation if window is None else window
    if not _is_number(window) or not window > 0:
        raise ValueError(f"window={window!r} is not allowed: a positive number")
    steps = int(round(window / dt)) + 1
    out = _pushed_runs(t_end=t_end, push=push, n=n, chunk=chunk, every=every, seed=seed, kwargs=kwargs,
                       keep_forces=steps)
    w = out["weights"]
    if w.size < 3:
        raise ValueError(f"n={n!r} is not enough: {w.size} failures, learn_push needs at least 3 (more formations, "
                         "or stronger gusts)")
    forces = np.stack(out["forces"])                       # (failures, W, N), NaN before t = 0
    have = np.isfinite(forces)
    mean = np.nansum(forces * w[:, None, None], axis=0) / np.maximum(np.sum(have * w[:, None, None], axis=0), 1e-300)
    lag = (steps - 1 - np.arange(steps)) * dt              # time before the failure
    chosen = gust["gusted"] if flyers is None else list(flyers)
    peak, lead, sigma = [], [], []
    for f in chosen:
        y = mean[:, f - 1]
        top = int(np.argmax(np.abs(y)))

        def bump(t, a, t0, s):
            return a * np.exp(-(t - t0) ** 2 / (2 * s * s))

        guess = (y[top], lag[top], max(correlation / 2, 2 * dt))
        span = float(lag[0])
        try:
            (a, t0, s), _ = curve_fit(bump, lag, y, p0=guess, maxfev=20_000,
                                      bounds=([-np.inf, -span, dt], [np.inf, 2 * span, 2 * span]))
        except RuntimeError:
            # No bump fits (a flat mean): its largest value where it is, as wide as the correlation.
            a, t0, s = guess
        peak.append(float(a))
        lead.append(float(t0))
        sigma.append(float(s))
    fitted = Push(tuple(chosen), tuple(peak), tuple(lead), tuple(sigma))
    return fitted, dict(lag=lag, mean_force=mean, failures=int(w.size),
                        effective_failures=float(w.sum() ** 2 / np.sum(w * w)),
                        cost_formation_runs=out["cost"] / (n_flyers * out["horizon_steps"]))


def _bonds(state, held, form, flyer, stable):
    """Each bond's departure S - S*, its rate dS/dt, and the held gust force on its upstream and
    downstream flyer, four (E, B) arrays (:func:`resampling`'s ``importance``): ``state`` (E, N, 3)
    X, U, theta, ``held`` (E, N, terms) the held forces (stepper.held_gust; a term that is no Gust
    holds 0) or None, ``form`` and ``flyer`` the problem's tables, ``stable`` (E,) the score's S*."""
    from .params import FLYER_COLUMNS, FORMATION_COLUMNS
    e, n = state.shape[:2]
    x, u = state[:, :, 0], state[:, :, 1]
    # The events' spacing g f_up / U0 and its rate; the open leader has no bond (a ring's first flyer
    # follows the last across the length).
    per_length = flyer[:, :, FLYER_COLUMNS["omega"]] / (2 * math.pi) / form[:, [FORMATION_COLUMNS["reference_speed"]]]
    up = np.roll(np.arange(n), 1)
    gap = x[:, up] - x
    gap[:, 0] += form[:, FORMATION_COLUMNS["length"]]
    bonds = slice(0, None) if np.all(form[:, FORMATION_COLUMNS["cyclic"]] > 0.5) else slice(1, None)
    departure = (gap * per_length[:, up] - stable[:, None])[:, bonds]
    rate = ((u[:, up] - u) * per_length[:, up])[:, bonds]
    force = np.zeros((e, n)) if held is None else held.sum(axis=2)
    return departure, rate, force[:, up][:, bonds], force[:, bonds]


def _amplitude(bonds, form, stable, bond_period):
    """(E,) the largest bond amplitude of each formation now (:func:`resampling`): ``bonds`` from
    :func:`_bonds`, ``form`` the problem's formation table, ``stable`` (E,) the score's S*."""
    from .params import FORMATION_COLUMNS
    departure, rate = bonds[0], bonds[1]
    e = departure.shape[0]
    period = form[:, FORMATION_COLUMNS["separation_dwell"]] if bond_period is None else np.full(e, bond_period)
    if not np.all((period > 0) & np.isfinite(period)):
        raise ValueError("bond_period=None is not allowed with an infinite separation_dwell: give the bond's period")
    reach = np.minimum(stable - form[:, FORMATION_COLUMNS["collision_spacing"]],
                       form[:, FORMATION_COLUMNS["separation_spacing"]] - stable)
    amplitude = np.hypot(departure, rate * period[:, None] / (2 * math.pi)) / reach[:, None]
    return amplitude.max(axis=1) if amplitude.shape[1] else np.zeros(e)


def _assign(births, rows, copies):
    """``births`` with its formations ``rows`` replaced by ``copies`` (a State of len(rows))."""
    from .state import State
    arrays = {k: v.copy() for k, v in births.arrays.items()}
    for k in arrays:
        arrays[k][rows] = copies.arrays[k]
    return State(step=max(births.step, copies.step), arrays=arrays, problem=births.problem,
                 settings=births.settings)
