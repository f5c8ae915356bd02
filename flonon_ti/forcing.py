"""External forces on single flyers (paper Sec. II.D).

Magnitudes are multiples of F0 = rho C_T c s (pi A f)^2 / 2 built with the
leader's A and f, in both unit systems.  Positive pushes the flyer forward
(+x, toward its upstream neighbour).  Times and frequencies are in the call's
units (leader periods when dimensionless, seconds and Hz in cgs).  Any argument
may be an (E,) array: one value per formation.

:class:`Gust` is random: an Ornstein-Uhlenbeck force per flyer, drawn from the
formation's counter-based stream (:mod:`flonon_ti.rng`, keyed by
``simulate(seed=...)``), so the same seed gives the same gusts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DC", "AC", "Impulse", "Gust", "FORCING_KINDS", "ALL_FLYERS", "FOLLOWERS", "EVERY_FLYER", "EVERY_FOLLOWER"]

# Kind codes used in the kernels' forcing table; 0 marks an empty row.
KIND_NONE, KIND_DC, KIND_AC, KIND_IMPULSE, KIND_GUST = 0, 1, 2, 3, 4
# A Gust's ``flyers`` naming every flyer, or every flyer but the leader; the
# forcing table's flyer column holds them as these (0-based) numbers.
ALL_FLYERS, FOLLOWERS = "all", "followers"
EVERY_FLYER, EVERY_FOLLOWER = -1, -2


@dataclass(frozen=True)
class DC:
    """Steady force ``force`` (units of F0) on ``flyer`` (1-based) from ``t_on``."""

    flyer: Any
    force: Any
    t_on: Any = 0.0

    kind = KIND_DC
    fields = ("flyer", "force", "t_on")


@dataclass(frozen=True)
class AC:
    """Oscillatory force ``amplitude * sin(2 pi frequency t - phase)`` from ``t_on``."""

    flyer: Any
    amplitude: Any
    frequency: Any
    phase: Any = 0.0
    t_on: Any = 0.0

    kind = KIND_AC
    fields = ("flyer", "amplitude", "frequency", "phase", "t_on")


@dataclass(frozen=True)
class Impulse:
    """The paper's truncated Gaussian kick (Eq. ImpulseForceGaussian), signed.

    The force is ``magnitude / sqrt(2 pi sigma^2) * exp(-(t - t0)^2 / (2 sigma^2))
    / (Phi(duration / (2 sigma)) - Phi(-duration / (2 sigma)))`` for
    ``|t - t0| <= duration / 2`` and zero outside, so that its time integral is
    ``magnitude`` (units of F0 times the call's time unit).  The paper's kick,
    written with a minus sign, is ``magnitude < 0`` here.
    """

    flyer: Any
    magnitude: Any
    t0: Any
    duration: Any
    sigma: Any

    kind = KIND_IMPULSE
    fields = ("flyer", "magnitude", "t0", "duration", "sigma")


@dataclass(frozen=True)
class Gust:
    """Random gusts: an Ornstein-Uhlenbeck force on each of ``flyers`` from ``t_on``.

    ``flyers`` is one flyer (1-based, or an (E,) array of them), ``"all"`` or
    ``"followers"`` (every flyer but the leader);
    each named flyer feels its own independent force F(t), stationary,
    Gaussian, of mean 0, standard deviation ``intensity`` (units of F0) and
    autocorrelation ``exp(-|s| / correlation)`` (``correlation`` in the
    call's time unit; ``inf`` gives a random force constant in time).  At the
    first step at or after ``t_on`` F is drawn from its stationary law, and
    after each step it takes the exact discrete update

        F <- F exp(-dt / correlation) + intensity sqrt(1 - exp(-2 dt / correlation)) xi,

    xi a standard normal of the formation's stream counted by (step, flyer,
    term), so its statistics are exact at any ``dt``.

    In every scheme (AB4, ABM6, RK4) the force is held over a step at its
    value at the step's start: all the step's evaluations (RK4's four stages,
    ABM6's at the prediction) see F(t_k).  The deterministic terms keep the
    scheme's order; the gust's own part of the response converges at first
    order in dt / correlation (a held, rough signal), so a statistic wants
    ``dt`` well below ``correlation`` and a check at dt / 2.
    """

    flyers: Any
    intensity: Any
    correlation: Any
    t_on: Any = 0.0

    kind = KIND_GUST
    fields = ("flyers", "intensity", "correlation", "t_on")


FORCING_KINDS = (DC, AC, Impulse, Gust)


def forcing_arrays(term) -> dict[str, np.ndarray]:
    """The term's arguments as float arrays (scalars stay 0-d); a Gust's named groups as table numbers plus 1."""
    groups = {ALL_FLYERS: EVERY_FLYER + 1.0, FOLLOWERS: EVERY_FOLLOWER + 1.0}

    def value(name):
        v = getattr(term, name)
        return groups[v] if isinstance(v, str) and name == "flyers" and v in groups else v
    return {name: np.asarray(value(name), dtype=float) for name in term.fields}
