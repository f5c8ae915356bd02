"""Statistics of outcomes: binomial intervals for failure fractions.

Every probability this package reports comes with its interval and its sample
count.  The interval is Wilson's score interval, the one SciPy's
``binomtest(k, n).proportion_ci(method="wilson")`` gives (tested against it);
this version is vectorised, so a whole grid of cells is one call.  Lifetimes
come as Kaplan-Meier survival curves (:func:`survival`, :func:`cohesion_survival`)
on SciPy's ``ecdf`` of ``CensoredData``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

__all__ = ["wilson_interval", "failure_counts", "Survival", "kaplan_meier", "survival", "cohesion_survival"]


def _z(level: float) -> float:
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level={level!r} is not allowed: it must be a confidence level in (0, 1), e.g. 0.95")
    return float(ndtri(0.5 + level / 2.0))


def wilson_interval(k, n, level: float = 0.95):
    """Wilson score interval of the proportion ``k / n``.

    Parameters
    ----------
    k, n : array_like
        Successes (here: failed formations) and trials (valid formations),
        broadcast against each other; ``0 <= k <= n``.
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    p, lower, upper : ndarray
        The estimate ``k / n`` and the interval's bounds, of the broadcast
        shape; NaN where ``n == 0`` (no valid sample says nothing).
    """
    z = _z(level)
    k, n = np.broadcast_arrays(np.asarray(k, float), np.asarray(n, float))
    if np.any(k < 0) or np.any(k > n):
        raise ValueError("wilson_interval: counts must satisfy 0 <= k <= n")
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denom = 1.0 + z * z / n
        centre = (p + z * z / (2.0 * n)) / denom
        half = z * np.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / denom
        lower, upper = np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
    # exact ends, as SciPy gives them (round-off would leave 1e-17 off)
    lower = np.where(k == 0, 0.0, lower)
    upper = np.where(k == n, 1.0, upper)
    empty = n == 0
    return (np.where(empty, np.nan, p), np.where(empty, np.nan, lower), np.where(empty, np.nan, upper))


def failure_counts(failed, invalid, axis=None):
    """``(k, n, n_invalid)``: failures among valid formations, valid formations, invalid ones.

    ``failed`` and ``invalid`` are the boolean arrays of :class:`flonon_ti.Result`
    (an invalid formation is never counted as an outcome).
    """
    failed, invalid = np.asarray(failed, bool), np.asarray(invalid, bool)
    valid = ~invalid
    return (np.sum(failed & valid, axis=axis), np.sum(valid, axis=axis), np.sum(invalid, axis=axis))


# ----------------------------------------------------------------- lifetimes (Kaplan-Meier)

# A physical failure and a non-physical end, by status name (Result.failed and Result.invalid where they exist).
_FAILURE_KINDS = ("collision", "separation", "stall")
_INVALID_KINDS = ("diverged", "history_exceeded")


@dataclass(frozen=True)
class Survival:
    """A Kaplan-Meier survival curve with its band, median lifetime and mean hazard rate.

    Times are in the run's units (leader periods when dimensionless, s in cgs).

    Attributes
    ----------
    t : (M,) ndarray
        The distinct observed times (failures and censorings), increasing.
    probability, lower, upper : (M,) ndarray
        S(t), the fraction still alive just after each ``t`` (a step
        function, 1 before the first time), and its pointwise band.
    median, median_lower, median_upper : float
        The median lifetime (smallest t with S(t) <= 1/2; inf if the curve
        never gets there) and its interval, from the band: the first times
        at which ``lower`` and ``upper`` reach 1/2.
    hazard_rate, hazard_lower, hazard_upper : float
        Failures per unit of exposure time (the sum of every formation's time
        under observation) and its exact Poisson (Garwood) interval: the
        constant hazard that fits, 1 / mean lifetime for exponential lives.
    n, n_failed, n_invalid : int
        Formations counted, those that failed, and those left out as invalid.
    exposure : float
        Total time under observation.
    level : float
        Confidence level of the band and intervals.
    """

    t: np.ndarray
    probability: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    median: float
    median_lower: float
    median_upper: float
    hazard_rate: float
    hazard_lower: float
    hazard_upper: float
    n: int
    n_failed: int
    n_invalid: int
    exposure: float
    level: float

    def __call__(self, time):
        """S at ``time`` (array_like): the step function, 1 before the first observed time."""
        idx = np.searchsorted(self.t, np.asarray(time, float), side="right") - 1
        if self.t.size == 0:
            return np.full(np.shape(idx), math.nan) if np.ndim(idx) else math.nan
        out = np.where(idx < 0, 1.0, self.probability[np.maximum(idx, 0)])
        return out if out.ndim else float(out)


def kaplan_meier(times, failed, level: float = 0.95, method: str = "log-log", n_invalid: int = 0) -> Survival:
    """The Kaplan-Meier estimate of lifetimes ``times`` (E,), each a failure (``failed``) or right-censored.

    Built on ``scipy.stats.ecdf`` of ``scipy.stats.CensoredData``; the band
    is SciPy's ``confidence_interval(level, method=method)`` ("log-log", the
    exponential Greenwood band, or "linear", Greenwood's), taken as 1 where
    no failure has happened yet and 0 where none is left.
    """
    from scipy import stats

    _z(level)
    if method not in ("log-log", "linear"):
        raise ValueError(f"method={method!r} is not allowed: use 'log-log' or 'linear'")
    times, failed = np.broadcast_arrays(np.asarray(times, float), np.asarray(failed, bool))
    times, failed = times.reshape(-1), failed.reshape(-1)
    if np.any(~np.isfinite(times)) or np.any(times < 0):
        raise ValueError("kaplan_meier: times must be finite and >= 0 (censor survivors at the run's end)")
    n, k = times.size, int(np.sum(failed))
    exposure = float(np.sum(times))
    rate, rate_lo, rate_hi = _poisson_rate(k, exposure, level)
    if n == 0:
        empty = np.zeros(0)
        return Survival(empty, empty, empty, empty, math.nan, math.nan, math.nan, rate, rate_lo, rate_hi,
                        0, 0, int(n_invalid), 0.0, float(level))
    result = stats.ecdf(stats.CensoredData(uncensored=times[failed], right=times[~failed]))
    t, p = np.asarray(result.sf.quantiles, float), np.asarray(result.sf.probabilities, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # undefined where S is 0 or 1: set below
        band = result.sf.confidence_interval(level, method=method)
    lower, upper = np.asarray(band.low.probabilities, float), np.asarray(band.high.probabilities, float)
    for edge in (1.0, 0.0):
        lower = np.where(np.isnan(lower) & (p == edge), edge, lower)
        upper = np.where(np.isnan(upper) & (p == edge), edge, upper)
    return Survival(t=t, probability=p, lower=lower, upper=upper, median=_first_at_or_below(t, p, 0.5),
                    median_lower=_first_at_or_below(t, lower, 0.5), median_upper=_first_at_or_below(t, upper, 0.5),
                    hazard_rate=rate, hazard_lower=rate_lo, hazard_upper=rate_hi, n=int(n), n_failed=k,
                    n_invalid=int(n_invalid), exposure=exposure, level=float(level))


def _first_at_or_below(t, s, value):
    below = np.nonzero(s <= value)[0]
    return float(t[below[0]]) if below.size else math.inf


def _poisson_rate(k, exposure, level):
    """k events in ``exposure``: the rate and its exact (Garwood, chi-square) interval."""
    from scipy.stats import chi2

    if exposure <= 0:
        return math.nan, math.nan, math.nan
    alpha = 1.0 - float(level)
    lo = 0.0 if k == 0 else float(chi2.ppf(alpha / 2, 2 * k)) / (2 * exposure)
    hi = float(chi2.ppf(1 - alpha / 2, 2 * k + 2)) / (2 * exposure)
    return k / exposure, lo, hi


def _run_end(result, t_end):
    """The time every survivor is censored at: ``t_end`` if given, else the run's (its config, else its default)."""
    if t_end is not None:
        return float(t_end)
    import json

    from .params import DEFAULTS

    try:
        given = json.loads(getattr(result, "config", "") or "{}")
    except (TypeError, ValueError):
        given = {}
    return float(given.get("t_end", DEFAULTS["t_end"]))


def _kinds(result, names, attribute):
    value = getattr(result, attribute, None)
    if value is not None and not callable(value):
        return np.asarray(value, bool)
    return np.isin(np.asarray(result.status).astype(str), names)


def survival(result, level: float = 0.95, t_end=None, method: str = "log-log", groups=None):
    """Kaplan-Meier survival of formations: time to first failure, survivors censored at the run's end.

    Parameters
    ----------
    result : flonon_ti.Result
        A formation's lifetime is its ``event_time`` where ``failed``
        (collision, separation, stall); a survivor (status "ok") is
        right-censored at ``t_end``; an ``invalid`` formation (diverged,
        history exceeded) is left out and counted in ``n_invalid``.
    level : float
        Confidence level of the band, the median's and the hazard's intervals.
    t_end : float, optional
        The censoring time, in the run's time unit (default: the run's ``t_end``).
    method : {"log-log", "linear"}
        The band: exponential Greenwood (stays in [0, 1]) or Greenwood.
    groups : (E,) array_like, optional
        A label per formation (e.g. a grid point's index): one curve per label.

    Returns
    -------
    Survival, or a dict label -> Survival when ``groups`` is given.
    """
    status = np.asarray(result.status).astype(str)
    failed = _kinds(result, _FAILURE_KINDS, "failed")
    invalid = _kinds(result, _INVALID_KINDS, "invalid")
    end = _run_end(result, t_end)
    times = np.where(failed, np.asarray(result.event_time, float), end)
    if np.any(failed & ~(np.asarray(result.event_time, float) <= end)):
        raise ValueError(f"t_end={end!r} is not allowed: a failure happened after it (or has no time)")
    if groups is None:
        return kaplan_meier(times[~invalid], failed[~invalid], level, method, int(np.sum(invalid)))
    groups = np.asarray(groups)
    if groups.shape != status.shape:
        raise ValueError(f"groups has shape {groups.shape}: it must hold one label per formation, {status.shape}")
    return {label: kaplan_meier(times[(groups == label) & ~invalid], failed[(groups == label) & ~invalid], level,
                                method, int(np.sum((groups == label) & invalid)))
            for label in np.unique(groups)}


def cohesion_survival(result, level: float = 0.95, t_end=None, method: str = "log-log",
                      on_collision=None) -> dict:
    """Survival of the cohesive size: for each k, how long the first k flyers stay together.

    The group of the leader and the k - 1 flyers behind it holds until one
    of them fails: in truncate mode that is ``flyer_event_time`` of flyer k
    (a drop takes every flyer behind the failing one), and the run watches
    on to ``t_end``; in stop mode a failure behind flyer k ends the run with
    the first k still together, so it censors them there.  A group whose end
    is an invalid event (diverged, history exceeded) is left out.

    Parameters
    ----------
    result : flonon_ti.Result
    level, t_end, method
        As for :func:`survival`.
    on_collision : {"stop", "truncate"}, optional
        The run's mode (default: read from its config).

    Returns
    -------
    dict
        k (1..N) -> :class:`Survival` of "fewer than k flyers left".
    """
    import json

    if on_collision is None:
        try:
            on_collision = json.loads(getattr(result, "config", "") or "{}").get("on_collision", "stop")
        except (TypeError, ValueError):
            on_collision = "stop"
    if on_collision not in ("stop", "truncate"):
        raise ValueError(f"on_collision={on_collision!r} is not allowed: use 'stop' or 'truncate'")
    end = _run_end(result, t_end)
    kinds = np.asarray(result.flyer_status).astype(str)
    when = np.asarray(result.flyer_event_time, float)
    watched_to = np.full(kinds.shape[0], end)
    if on_collision == "stop":
        frozen = np.asarray(result.status).astype(str) != "ok"
        watched_to = np.where(frozen, np.asarray(result.event_time, float), end)
    ended = kinds != "ok"
    curves = {}
    for k in range(1, kinds.shape[1] + 1):
        # The first end among flyers 1..k (in truncate mode flyer k's own: drops come from behind).
        first = np.where(ended[:, :k], when[:, :k], np.inf)
        who = np.argmin(first, axis=1)
        at = first[np.arange(first.shape[0]), who]
        broke = np.isfinite(at)
        kind = kinds[np.arange(first.shape[0]), who]
        invalid = broke & np.isin(kind, _INVALID_KINDS)
        failed = broke & np.isin(kind, _FAILURE_KINDS)
        times = np.where(broke, at, watched_to)
        keep = ~invalid
        curves[k] = kaplan_meier(np.minimum(times, end)[keep], failed[keep], level, method, int(np.sum(invalid)))
    return curves
