"""The outcome kinds of a formation, declared once.

Each kind is one record: its name (the string in ``Result.status``), its code
(the kernel's integer, the index in :data:`KINDS`), what it means, whether it is
a physical failure (counted in every failure fraction) or invalid (a numerical
or buffer problem, never counted as an outcome), and the colour plots give it.
Every consumer (the result's ``failed``/``invalid``, the files' descriptions,
the plots, the statistics) loops over these records.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Outcome", "KINDS", "NAMES", "CODES", "FAILURES", "INVALID", "COLOURS", "is_failed", "is_invalid"]


@dataclass(frozen=True)
class Outcome:
    """One outcome kind.

    Attributes
    ----------
    name : the string stored in ``status`` and ``flyer_status``.
    meaning : one sentence for files and docs.
    failure : a physical failure (collision, separation, stall).
    invalid : not an outcome of the physics (diverged, history buffer too short).
    colour : matplotlib colour of the kind in ``flonon plot``.
    continuum : the density-field solver (``flonon_ti.continuum``) reports it too
        (it has no history buffer to outgrow).
    """

    name: str
    meaning: str
    failure: bool
    invalid: bool
    colour: str
    continuum: bool = True


KINDS: tuple[Outcome, ...] = (
    Outcome("ok", "no event: still flying at the end", False, False, "#4c9a2a"),
    Outcome("collision", "a spacing fell below collision_spacing", True, False, "#c0392b"),
    Outcome("separation", "a spacing stayed beyond separation_spacing for good", True, False, "#2e86c1"),
    Outcome("stall", "a flyer's speed reached zero", True, False, "#8e44ad"),
    Outcome("diverged", "a non-finite or runaway state (numerical, not physical)", False, True, "#555555"),
    Outcome("history_exceeded", "the wake delay outgrew the history buffer (not physical)", False, True,
            "#d4a017", continuum=False),
    # Last, so the codes of the kinds before it stay what files hold.
    Outcome("stopped", "its score reached stop_at_score (a splitting level: neither a failure nor invalid)", False,
            False, "#95a5a6", continuum=False),
)
NAMES = tuple(k.name for k in KINDS)
FAILURES = tuple(k.name for k in KINDS if k.failure)
INVALID = tuple(k.name for k in KINDS if k.invalid)
COLOURS = {k.name: k.colour for k in KINDS}
CODES = {k.name: code for code, k in enumerate(KINDS)}     # the kernels' integer for each kind


def is_failed(status) -> np.ndarray:
    """Boolean array: the status (strings) names a physical failure."""
    return np.isin(np.asarray(status).astype(str), FAILURES)


def is_invalid(status) -> np.ndarray:
    """Boolean array: the status (strings) names an invalid (non-physical) ending."""
    return np.isin(np.asarray(status).astype(str), INVALID)
