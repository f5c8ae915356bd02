"""External forces on single flyers (paper Sec. II.D), each kind declared once.

Magnitudes are multiples of F0 = rho C_T c s (pi A f)^2 / 2 built with the
leader's A and f, in both unit systems.  Positive pushes the flyer forward
(+x, toward its upstream neighbour).  Times and frequencies are in the call's
units (leader periods when dimensionless, seconds and Hz in cgs).  Any argument
may be an (E,) array: one value per formation.

:class:`Gust` is random: an Ornstein-Uhlenbeck force per flyer, drawn from the
formation's counter-based stream (:mod:`flonon_ti.rng`, keyed by
``simulate(seed=...)``), so the same seed gives the same gusts.

Each kind is its own record (a frozen dataclass deriving from
:class:`Forcing`): its arguments, its checks, its row of the kernels' forcing
table, its value in the kernel (a ``ti.func``) and in the twin (NumPy), and a
line describing it.  Validation, the table, the kernel, the twin, the config
reader, the continuum and the docs loop over :data:`FORCING_KINDS`; a new kind
is a new record here, appended there.
"""

import math
from dataclasses import dataclass, fields as dataclass_fields
from typing import Any, ClassVar

import numpy as np
from scipy.special import ndtr

from .backend import ti
from .checks import check_values, fail

# The kinds; the package re-exports them (``fl.DC``, ...).
__all__ = ["DC", "AC", "Impulse", "Gust"]

# A row of the kernels' forcing table: the kind's code (0 marks an empty row), the
# flyer it acts on (0-based; a Gust's groups as EVERY_*), then the kind's numbers.
KIND_NONE = 0
CODE_COLUMN, FLYER_COLUMN, FIRST_NUMBER = 0, 1, 2
# A Gust's ``flyers`` naming every flyer, or every flyer but the leader; the
# forcing table's flyer column holds them as these (0-based) numbers.
ALL_FLYERS, FOLLOWERS = "all", "followers"
EVERY_FLYER, EVERY_FOLLOWER = -1, -2


class Forcing:
    """What every forcing kind declares; each kind is a frozen dataclass deriving from it.

    Class attributes of a kind: ``kind`` (its code in the table, > 0),
    ``fields`` (its arguments, the flyer or flyers first), ``columns`` (the
    names of its numbers in a table row, after code and flyer), ``description``
    (for error text and docs), ``groups`` (names its first argument may take
    for several flyers, with their table numbers), ``unbounded`` (arguments
    that may be inf), ``continuum`` (the continuum model takes it on its
    leader), ``held`` (its force is the one ``stepper.update_gusts`` draws and
    holds for the step: the kernel and the twin read that instead of
    ``ti_value``/``np_value``), and ``ti_value``: a ``ti.func (forcing, e, k,
    t)`` giving term ``k``'s force on formation ``e`` at time ``t`` from its
    row, zero where it does not act.
    """

    kind: ClassVar[int]
    fields: ClassVar[tuple]
    columns: ClassVar[tuple]
    description: ClassVar[str]
    groups: ClassVar[dict] = {}
    unbounded: ClassVar[tuple] = ()
    continuum: ClassVar[bool] = True
    held: ClassVar[bool] = False
    ti_value: ClassVar[Any] = None

    def check(self, label, args, dt) -> None:
        """Checks of this kind beyond finite numbers; ``args`` name -> float array, ``label`` "forcing[i]"."""

    @classmethod
    def encode(cls, b, time_scale, dt) -> tuple:
        """The row's numbers, one (E,) array (or float) per column, from the arguments ``b`` (E,) and the scales."""
        raise NotImplementedError

    @staticmethod
    def np_value(p, t) -> float:
        """The force at ``t`` from the row's numbers ``p`` (after code and flyer), zero where it does not act."""
        raise NotImplementedError

    @classmethod
    def column(cls, name) -> int:
        """Index in a table row of the number ``name``."""
        return FIRST_NUMBER + cls.columns.index(name)

    def force_at(self, t) -> float:
        """The force at ``t`` (units of F0, ``t`` in periods) of a term whose arguments are scalars."""
        b = {name: float(getattr(self, name)) for name in self.fields}
        return float(self.np_value(tuple(self.encode(b, 1.0, math.nan)), t))


@ti.func
def _dc_value(forcing: ti.template(), e, k, t):
    """DC's force on term k of formation e at t, from its row (the kernel's value)."""
    v = 0.0
    if t >= forcing[e, k, 3]:
        v = forcing[e, k, 2]
    return v


@dataclass(frozen=True)
class DC(Forcing):
    """Steady force ``force`` (units of F0) on ``flyer`` (1-based) from ``t_on``."""

    flyer: Any
    force: Any
    t_on: Any = 0.0

    kind = 1
    fields = ("flyer", "force", "t_on")
    columns = ("force", "t_on")
    description = "a steady force from t_on"
    ti_value = _dc_value

    @classmethod
    def encode(cls, b, time_scale, dt) -> tuple:
        """Force, t_on in periods."""
        return b["force"], b["t_on"] / time_scale

    @staticmethod
    def np_value(p, t) -> float:
        """``force`` from t_on."""
        return p[0] if t >= p[1] else 0.0


@ti.func
def _ac_value(forcing: ti.template(), e, k, t):
    """AC's force on term k of formation e at t, from its row (the kernel's value)."""
    v = 0.0
    if t >= forcing[e, k, 5]:
        v = forcing[e, k, 2] * ti.sin(forcing[e, k, 3] * t - forcing[e, k, 4])
    return v


@dataclass(frozen=True)
class AC(Forcing):
    """Oscillatory force ``amplitude * sin(2 pi frequency t - phase)`` from ``t_on``."""

    flyer: Any
    amplitude: Any
    frequency: Any
    phase: Any = 0.0
    t_on: Any = 0.0

    kind = 2
    fields = ("flyer", "amplitude", "frequency", "phase", "t_on")
    columns = ("amplitude", "omega", "phase", "t_on")
    description = "an oscillatory force amplitude sin(2 pi frequency t - phase) from t_on"
    ti_value = _ac_value

    def check(self, label, args, dt) -> None:
        """``frequency`` >= 0."""
        check_values(f"{label}.frequency", args["frequency"], nonnegative=True)

    @classmethod
    def encode(cls, b, time_scale, dt) -> tuple:
        """Amplitude, angular frequency per period, phase, t_on in periods."""
        return b["amplitude"], 2.0 * math.pi * b["frequency"] * time_scale, b["phase"], b["t_on"] / time_scale

    @staticmethod
    def np_value(p, t) -> float:
        """``amplitude sin(omega t - phase)`` from t_on."""
        return p[0] * math.sin(p[1] * t - p[2]) if t >= p[3] else 0.0


@ti.func
def _impulse_value(forcing: ti.template(), e, k, t):
    """Impulse's force on term k of formation e at t, from its row (the kernel's value)."""
    v = 0.0
    lag = t - forcing[e, k, 3]
    if ti.abs(lag) <= forcing[e, k, 4]:
        v = forcing[e, k, 2] * ti.exp(-lag * lag * forcing[e, k, 5])
    return v


@dataclass(frozen=True)
class Impulse(Forcing):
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

    kind = 3
    fields = ("flyer", "magnitude", "t0", "duration", "sigma")
    columns = ("peak", "t0", "half_duration", "inv_two_sigma_squared")
    description = "a truncated Gaussian kick of time integral magnitude"
    ti_value = _impulse_value

    def check(self, label, args, dt) -> None:
        """``duration`` and ``sigma`` > 0; with a step ``dt``, ``duration`` >= 2 dt."""
        check_values(f"{label}.duration", args["duration"], positive=True)
        check_values(f"{label}.sigma", args["sigma"], positive=True)
        if dt is not None and np.any(args["duration"] < 2 * dt):
            fail(f"{label}.duration", self.duration, f"it must be at least 2 dt = {2 * dt!r}, or the kick falls between steps")

    @classmethod
    def encode(cls, b, time_scale, dt) -> tuple:
        """Peak (magnitude over the truncated Gaussian's integral), t0, half duration, 1 / (2 sigma^2), in periods."""
        sigma = b["sigma"] / time_scale
        half = 0.5 * b["duration"] / time_scale
        mass_inside = ndtr(half / sigma) - ndtr(-half / sigma)
        magnitude = b["magnitude"] / time_scale
        return (magnitude / (math.sqrt(2.0 * math.pi) * sigma * mass_inside), b["t0"] / time_scale, half,
                1.0 / (2.0 * sigma**2))

    @staticmethod
    def np_value(p, t) -> float:
        """``peak exp(-(t - t0)^2 / (2 sigma^2))`` within half the duration of t0."""
        return p[0] * math.exp(-(t - p[1]) ** 2 * p[3]) if abs(t - p[1]) <= p[2] else 0.0

    def force_at(self, t) -> float:
        """The force at ``t`` (units of F0, ``t`` in periods) of a term whose arguments are scalars."""
        # Written from the arguments, not the row: the continuum's leader force keeps these bits.
        half = 0.5 * float(self.duration)
        lag = t - float(self.t0)
        if abs(lag) > half:
            return 0.0
        sigma = float(self.sigma)
        inside = ndtr(half / sigma) - ndtr(-half / sigma)
        return (float(self.magnitude) / (math.sqrt(2.0 * math.pi) * sigma * inside)
                * math.exp(-lag * lag / (2.0 * sigma * sigma)))


@dataclass(frozen=True)
class Gust(Forcing):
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

    kind = 4
    fields = ("flyers", "intensity", "correlation", "t_on")
    # The lockstep kernel reads these columns of its one term by number (2 .. 5).
    columns = ("rho", "kick", "intensity", "t_on")
    description = "random Ornstein-Uhlenbeck gusts from t_on"
    groups = {ALL_FLYERS: EVERY_FLYER, FOLLOWERS: EVERY_FOLLOWER}
    unbounded = ("correlation",)
    continuum = False
    held = True

    def check(self, label, args, dt) -> None:
        """``intensity`` >= 0, ``correlation`` > 0 (inf allowed)."""
        check_values(f"{label}.intensity", args["intensity"], nonnegative=True)
        check_values(f"{label}.correlation", args["correlation"], positive=True, allow_inf=True)

    @classmethod
    def encode(cls, b, time_scale, dt) -> tuple:
        """rho = exp(-dt / correlation), intensity sqrt(1 - rho^2), intensity, t_on in periods."""
        ratio = dt / b["correlation"]          # both in the call's time unit (0 for inf)
        return np.exp(-ratio), b["intensity"] * np.sqrt(-np.expm1(-2.0 * ratio)), b["intensity"], b["t_on"] / time_scale

    def force_at(self, t) -> float:
        """A Gust has no force of its own at ``t``: it is drawn step by step from the formation's stream."""
        raise ValueError(f"{self!r} has no deterministic force: fl.Gust is drawn step by step in a run")


FORCING_KINDS = (DC, AC, Impulse, Gust)
KINDS_BY_CODE = {k.kind: k for k in FORCING_KINDS}
# Columns of the forcing table: code, flyer and the widest kind's numbers.
FORCING_WIDTH = FIRST_NUMBER + max(len(k.columns) for k in FORCING_KINDS)
# The codes kept by name: the Gust's OU update in the kernels is its own code.
KIND_DC, KIND_AC, KIND_IMPULSE, KIND_GUST = DC.kind, AC.kind, Impulse.kind, Gust.kind

assert len(KINDS_BY_CODE) == len(FORCING_KINDS) and KIND_NONE not in KINDS_BY_CODE
assert __all__ == [k.__name__ for k in FORCING_KINDS]
assert all(k.fields == tuple(f.name for f in dataclass_fields(k)) for k in FORCING_KINDS)
assert all(k.held or k.ti_value is not None for k in FORCING_KINDS)


def spelled(kinds=FORCING_KINDS) -> str:
    """The kinds as a user writes them, for error text: ``"fl.DC, fl.AC, fl.Impulse or fl.Gust"``."""
    names = [f"fl.{k.__name__}" for k in kinds]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def forcing_arrays(term) -> dict[str, np.ndarray]:
    """The term's arguments as float arrays (scalars stay 0-d); a named group of flyers as its table number plus 1."""
    def value(name):
        v = getattr(term, name)
        return term.groups[v] + 1.0 if isinstance(v, str) and name == term.fields[0] and v in term.groups else v
    return {name: np.asarray(value(name), dtype=float) for name in term.fields}
