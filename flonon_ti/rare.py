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
:class:`flonon_ti.ensemble.DeviceEnsemble` throughout: an interval is one
launch, a resampling copies only the formations that change, in place, and
only their state and status come back to the host (an estimate of 20,000
formation-runs of a pair took 15.8 s, against 149.7 s when each interval was a
``simulate`` call from a ``State``: docs/performance_history.md).

Cost is counted in flyer-steps (each formation's steps actually taken, times N)
and in formation-runs of the whole horizon (flyer-steps / (N t_end / dt)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["splitting", "resampling", "SplittingResult"]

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


def _check_common(method, kwargs, n, groups, seed):
    """The arguments both estimators share: what they set themselves, stop mode, sizes and seed."""
    for name in ("save_every", "stop_at_score", "keep_state", "start"):
        if name in kwargs:
            raise ValueError(f"{name}={kwargs[name]!r} is not allowed: {method} sets it")
    if kwargs.get("on_collision", "stop") != "stop":
        raise ValueError(f"on_collision={kwargs['on_collision']!r} is not allowed: {method} needs 'stop'")
    _check("n", n, int, 10)
    _check("groups", groups, int, 2)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r} is not allowed: a non-negative integer")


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
    _check_common("splitting", kwargs, n, groups, seed)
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
    _check_common("resampling", kwargs, n, groups, seed)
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
