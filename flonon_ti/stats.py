"""Statistics of outcomes: binomial intervals for failure fractions.

Every probability this package reports comes with its interval and its sample
count.  The interval is Wilson's score interval, the one SciPy's
``binomtest(k, n).proportion_ci(method="wilson")`` gives (tested against it);
this version is vectorised, so a whole grid of cells is one call.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

__all__ = ["wilson_interval", "failure_counts"]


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
