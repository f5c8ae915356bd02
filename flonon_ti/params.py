"""Validation, broadcasting and unit conversion: keyword arguments -> :class:`Problem`.

Everything that reaches the kernels is dimensionless (paper Sec. II.C), scaled
with the leader's amplitude A_1 and frequency f_1: time in periods 1/f_1,
length in A_1, speed in A_1 f_1, heave speed in pi A_1 f_1.  Each formation
carries its own scale, so a cgs ensemble may mix frequencies; the step count is
common because ``dt`` is given in the call's units.

Invalid input raises ``ValueError`` naming the parameter, its value and what is
allowed, before any kernel is compiled.
"""

from __future__ import annotations

import json
import math
import os
import textwrap
from dataclasses import dataclass, field
from numbers import Integral

import numpy as np
from scipy.special import ndtr

from .forcing import ALL_FLYERS, EVERY_FLYER, EVERY_FOLLOWER, FOLLOWERS, FORCING_KINDS, KIND_AC, KIND_DC, KIND_GUST, KIND_IMPULSE

__all__ = ["Problem", "build_problem", "FORMATION_COLUMNS", "FLYER_COLUMNS", "DIMENSIONLESS_ONLY", "CGS_ONLY", "FLYER_ARGS",
           "Parameter", "PARAMETERS", "PARAMETER", "DEFAULTS", "keys_of", "numpydoc_parameters", "readme_table",
           "config_text", "estimate_memory"]

# Columns of the per-formation parameter table (E, len(FORMATION_COLUMNS)).
FORMATION_COLUMNS = {name: i for i, name in enumerate((
    "dt", "thrust", "drag", "inv_tau", "length", "cyclic",
    "collision_spacing", "collision_gap", "separation_spacing", "separation_dwell", "stall_speed",
    "reference_speed",
    "reaction_steps", "window_steps",
    "forcing_terms",
))}
# Columns of the per-flyer parameter table (E, N, 7): 1/mass ratio, kappa_A,
# flapping angular frequency 2 pi kappa_f; period_steps: the flyer's prescribed
# period in whole steps (the separation check's window); phase_step = omega dt,
# and its cosine and sine: a steady phase turns by it every step (the kernel
# rotates the newest knot's cosine and sine by it, no series).
FLYER_COLUMNS = {name: i for i, name in enumerate(("inv_mass", "amplitude", "omega", "period_steps",
                                                   "phase_step", "cos_step", "sin_step"))}

# Paper's "gap slightly above zero" (Sec. V.A), as a spacing S = g f / U.
DEFAULT_COLLISION_SPACING = 0.01
DEFAULT_SEPARATION_SPACING = 4.0
# The buffer covers the longest delay this much over its steady estimate,
# because the speed (hence the delay) oscillates within a period.
HISTORY_MARGIN = 1.15
HISTORY_EXTRA_KNOTS = 8
KNOT_BYTES = 48          # a history knot: X, U, theta, its rate, cos and sin of theta (f64)


@dataclass
class Problem:
    """A validated, broadcast, dimensionless ensemble (shapes: E formations, N flyers)."""

    n_formations: int
    n_flyers: int
    n_steps: int
    save_stride: int            # steps between saves (0: final state only)
    stats_stride: int           # steps per statistics window (0: none)
    history_length: int         # knots per flyer in the ring buffer
    form: np.ndarray            # (E, len(FORMATION_COLUMNS))
    flyer: np.ndarray           # (E, N, len(FLYER_COLUMNS))
    forcing: np.ndarray         # (E, K, 6): kind, flyer (0-based; -1: every flyer, -2: every follower), 4 parameters
    control: np.ndarray         # (E, 4) numbers for a Physics controller
    x0: np.ndarray              # (E, N) initial positions
    u0: np.ndarray              # (E, N) initial speeds
    theta0: np.ndarray          # (E, N) initial flapping phases
    time_scale: np.ndarray      # (E,) call-time units per period
    length_scale: np.ndarray    # (E,) call-length units per A_1
    dt: float                   # in the call's time unit
    units: str
    geometry: str
    truncate: bool
    method: str = "ab4"
    config: dict = field(default_factory=dict)          # the call's keywords
    per_formation: dict = field(default_factory=dict)   # broadcast inputs, for storage
    seed: np.ndarray = None     # (E,) uint64: each formation's key of its random stream (flonon_ti.rng)
    score: np.ndarray = None    # (E, 2): the level stop_at_score (NaN: the score is not tracked) and S*

    def __post_init__(self):
        if self.seed is None:
            self.seed = np.zeros(self.n_formations, dtype=np.uint64)
        if self.score is None:
            self.score = np.full((self.n_formations, 2), np.nan)

    @property
    def gusty(self) -> bool:
        """True when a forcing term is a Gust: the kernels then keep a force per flyer and term."""
        return bool(np.any(self.forcing[..., 0] == KIND_GUST))

    @property
    def speed_scale(self) -> np.ndarray:
        return self.length_scale / self.time_scale

    def memory_bytes(self) -> int:
        """Device memory of state, history and bookkeeping (outputs excluded).

        Per flyer: 48 B per history knot (X, U, theta, rate, cos and sin of
        theta), plus state (24), Adams-Bashforth
        accelerations (24, and 48 more for ABM6; the lockstep kernel keeps a
        ring of 8, 64 B, for AB4 and ABM6 alike), root bookkeeping (8),
        parameters (56), window sums (88); with a Gust, the held force of
        each forcing term (8 K), and the seed (8 per formation).
        """
        flyers = self.n_formations * self.n_flyers
        per_flyer = 200 + {"abm6": 48, "ab4": 40}.get(self.method, 0) + (8 * self.forcing.shape[1] if self.gusty else 0)
        return (flyers * (KNOT_BYTES * self.history_length + per_flyer) + self.form.nbytes + self.forcing.nbytes
                + 8 * self.n_formations)


def config_text(config: dict) -> str:
    """The call's keywords as JSON (arrays as lists, forcing terms as dicts): a file's ``config``."""
    def encode(value):
        if isinstance(value, np.ndarray):
            return encode(value.tolist())
        if isinstance(value, (np.floating, np.integer)):
            return encode(value.item())
        if hasattr(value, "fields") and hasattr(value, "kind"):
            return {"type": type(value).__name__, **{k: encode(getattr(value, k)) for k in value.fields}}
        if isinstance(value, (list, tuple)):
            return [encode(v) for v in value]
        if isinstance(value, float) and not np.isfinite(value):
            return str(value)
        if isinstance(value, (str, int, float, bool)) or value is None:
            return value
        return f"{type(value).__module__}.{type(value).__qualname__}"
    return json.dumps({k: encode(v) for k, v in config.items()}, sort_keys=True)


def _fail(name, value, allowed):
    raise ValueError(" ".join(f"{name}={_show(value)} is not allowed: {allowed}".split()))


def _show(value):
    """A value for a one-line message: small arrays in full, others by shape, long text cut."""
    if isinstance(value, np.ndarray) and value.size > 4:
        return f"<array of shape {value.shape}>"
    if isinstance(value, np.ndarray):
        return " ".join(np.array2string(value, separator=", ").split())
    if isinstance(value, (list, tuple)) and len(value) > 4:
        return f"<{type(value).__name__} of {len(value)} items>"
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


def _not_real(value):
    """Why ``value`` is not a real number or array of them (None if it is): bools, strings, complex."""
    if isinstance(value, (bool, np.bool_)):
        return "a boolean is not a number"
    if isinstance(value, (str, bytes)):
        return "a string is not a number (write 60.0, not \"60\")"
    if isinstance(value, (complex, np.complexfloating)):
        return "it must be real (a complex value's imaginary part would be lost)"
    if isinstance(value, (list, tuple)):
        for item in value:
            why = _not_real(item)
            if why:
                return why
    return None


def _as_float_array(name, value):
    if isinstance(value, np.ma.MaskedArray):
        # np.asarray would drop the mask and use the masked values.
        _fail(name, np.ma.getdata(value).tolist(), "a masked array is not allowed: pass value.filled(x) or only the valid values")
    why = _not_real(value)
    if why:
        _fail(name, value, why)
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        kinds = {"b": "a boolean array is not numbers", "c": "it must be real (complex values given)",
                 "U": "strings are not numbers", "S": "strings are not numbers"}
        _fail(name, value, kinds.get(value.dtype.kind, f"it must hold numbers, not {value.dtype}"))
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, value, "it must be a number or an array of numbers (of one shape)")
    if arr.size == 0:
        _fail(name, value, f"an empty array (shape {arr.shape}) is not allowed: give at least one value")
    return arr


def _check_values(name, arr, *, positive=False, nonnegative=False, allow_inf=False):
    if np.any(np.isnan(arr)):
        _fail(name, arr, "NaN is not allowed")
    if not allow_inf and np.any(np.isinf(arr)):
        _fail(name, arr, "it must be finite")
    if positive and np.any(arr <= 0):
        _fail(name, arr, "it must be > 0" + (" (inf allowed)" if allow_inf else ""))
    if nonnegative and np.any(arr < 0):
        _fail(name, arr, "it must be >= 0")
    return arr


class _Shapes:
    """Collects the ensemble size E that all array arguments must agree on."""

    def __init__(self):
        self.size = 1
        self.source = None

    def claim(self, name, length):
        if length == 1:
            return
        if self.size == 1:
            self.size, self.source = length, name
        elif length != self.size:
            raise ValueError(
                f"{name} has {length} formations but {self.source} has {self.size}: "
                "array arguments must share one ensemble size E (or have size 1)")


def _formation_arg(name, value, shapes, **checks):
    arr = _check_values(name, _as_float_array(name, value), **checks)
    if arr.ndim > 1:
        _fail(name, arr, "a formation argument is a scalar or a 1-D array of shape (E,)")
    if arr.ndim == 1:
        shapes.claim(name, arr.shape[0])
    return arr


def _flyer_arg(name, value, n, shapes, **checks):
    arr = _check_values(name, _as_float_array(name, value), **checks)
    if arr.ndim == 1 and arr.shape[0] not in (1, n):
        _fail(name, arr, f"a 1-D flyer argument has one value per flyer, shape ({n},)")
    if arr.ndim == 2:
        if arr.shape[1] not in (1, n):
            _fail(name, arr, f"a 2-D flyer argument has shape (E, 1) or (E, {n})")
        shapes.claim(name, arr.shape[0])
    if arr.ndim > 2:
        _fail(name, arr, "a flyer argument is a scalar, (N,), (E, 1) or (E, N)")
    return arr


def _bond_arg(name, value, n, shapes, **checks):
    """A bond argument (``spacing``): broadcasts against (E, N-1) like a flyer argument."""
    arr = _check_values(name, _as_float_array(name, value), **checks)
    m = max(n - 1, 1)
    accepted = (f"with n_flyers={n} it is a scalar, one value per bond of shape ({n - 1},), "
                f"one per formation of shape (E, 1), or (E, {n - 1})")
    if arr.ndim > 2 or (arr.ndim >= 1 and arr.shape[-1] not in (1, m)):
        _fail(name, arr, accepted)
    if arr.ndim == 2:
        shapes.claim(name, arr.shape[0])
    return arr


def _to_ensemble(arr, e):
    """Broadcast a validated formation argument to (E,)."""
    return np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (e,)).astype(float).copy()


def _to_flyers(arr, e, n):
    """Broadcast a validated flyer argument to (E, N)."""
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    return np.broadcast_to(arr, (e, n)).astype(float).copy()


def _stride(name, value, dt, t_end, allow_none=True):
    if value is None:
        if allow_none:
            return 0
        _fail(name, value, "it must be a positive multiple of dt")
    arr = _as_float_array(name, value)
    if arr.ndim != 0:
        _fail(name, value, "it must be a single number (a multiple of dt)")
    v = float(arr)
    if not math.isfinite(v) or v <= 0:
        _fail(name, value, "it must be a finite positive multiple of dt, or None")
    ratio = v / dt
    k = int(round(ratio))
    if k < 1 or abs(ratio - k) > 1e-9 * max(1.0, ratio):
        _fail(name, value, f"it must be a whole multiple of dt={dt!r}")
    if v > t_end * (1 + 1e-12):
        _fail(name, value, f"it must not exceed t_end={t_end!r}")
    return k


def _scalar_choice(name, value, choices):
    if not isinstance(value, str) or value not in choices:
        _fail(name, value, f"use one of {', '.join(repr(c) for c in choices)}")
    return value


# ----------------------------------------------------------------- build_problem, in stages
#
# choices -> timing -> validated inputs (unbroadcast) -> memory estimate from
# the shapes -> unit groups -> initial lattice -> events -> forcing table ->
# history length -> the exact memory estimate -> Problem.  Each stage is a
# frozen record; nothing of size E x N exists before the shapes' estimate.


@dataclass(frozen=True)
class Choices:
    """The string choices of a call, and the names of the other unit system."""

    units: str
    geometry: str
    on_collision: str
    method: str
    foreign: tuple


@dataclass(frozen=True)
class Timing:
    """Flyers per formation and the step counts (dt in the call's time unit)."""

    n: int
    t_end: float
    dt: float
    n_steps: int
    save_stride: int
    stats_stride: int

    @property
    def n_saves(self) -> int:
        return self.n_steps // self.save_stride + 1 if self.save_stride else 1

    @property
    def n_windows(self) -> int:
        return self.n_steps // self.stats_stride if self.stats_stride else 0


@dataclass(frozen=True)
class Inputs:
    """Every array argument validated but not broadcast (each as given, scalar or small)."""

    e: int
    values: dict               # name -> validated array (or None where None is allowed)
    gap_in_chords: bool
    forcing: tuple             # (term, its argument arrays)
    controls: tuple
    sensing_window: float
    varies_amplitude: bool


@dataclass(frozen=True)
class Groups:
    """Per-formation dimensionless groups and scales, (E,) and (E, N)."""

    m_star: np.ndarray
    re_f: np.ndarray
    a_star: np.ndarray
    c_t: np.ndarray
    c_d: np.ndarray
    tau: np.ndarray            # dimensionless (periods)
    kA: np.ndarray
    kf: np.ndarray
    mass_ratio: np.ndarray
    time_scale: np.ndarray
    length_scale: np.ndarray
    thrust: np.ndarray
    drag: np.ndarray
    u0: np.ndarray


@dataclass(frozen=True)
class Lattice:
    """The initial formation: positions, spacings, phases, and the ring's length (dimensionless)."""

    x0: np.ndarray
    gaps_s: np.ndarray
    phi: np.ndarray
    length_d: np.ndarray


def _choices(take, kw) -> Choices:
    units = _scalar_choice("units", take("units"), ("dimensionless", "cgs"))
    geometry = _scalar_choice("geometry", take("geometry"), ("open", "cyclic"))
    on_collision = _scalar_choice("on_collision", take("on_collision"), ("stop", "truncate"))
    method = _scalar_choice("method", take("method"), ("ab4", "abm6", "rk4"))
    if on_collision == "truncate" and geometry == "cyclic":
        raise ValueError("on_collision='truncate' is not allowed with geometry='cyclic': "
                         "dropping the tail of a ring changes the leader's upstream neighbour")
    foreign = CGS_ONLY if units == "dimensionless" else DIMENSIONLESS_ONLY
    for name in foreign:
        if name in kw:
            raise ValueError(f"{name}={_show(kw[name])} is not allowed with units={units!r}: "
                             f"it belongs to the other unit system")
    return Choices(units, geometry, on_collision, method, foreign)


def _single_number(name, value, **checks):
    arr = _check_values(name, _as_float_array(name, value), **checks)
    if arr.ndim != 0:
        _fail(name, value, "it must be a single number")
    return float(arr)


def _timing(take) -> Timing:
    n = take("n_flyers")
    if isinstance(n, np.ndarray) and n.ndim == 0 and n.dtype.kind in "iu":
        n = n.item()                      # a 0-d integer array counts, as in NumPy
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, Integral) or n < 1:
        _fail("n_flyers", n, "it must be an integer >= 1")
    n = int(n)
    t_end = _single_number("t_end", take("t_end"), positive=True)
    dt = _single_number("dt", take("dt"), positive=True)
    ratio = t_end / dt
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        _fail("dt", dt, f"t_end / dt = {ratio:.3g} steps is more than {MAX_STEPS:.0e}: raise dt or shorten t_end")
    n_steps = int(round(ratio))
    if n_steps < 1 or abs(ratio - n_steps) > 1e-9 * max(1.0, ratio):
        _fail("t_end", t_end, f"it must be a whole multiple of dt={dt!r}")
    save_stride = _stride("save_every", take("save_every"), dt, t_end)
    stats_stride = _stride("stats_every", take("stats_every"), dt, t_end)
    return Timing(n, t_end, dt, n_steps, save_stride, stats_stride)


def _system_inputs(take, kw, units, n, shapes) -> dict:
    """The arguments of the call's unit system, validated."""
    v = {}
    if units == "dimensionless":
        for name in ("m_star", "re_f", "a_star"):
            v[name] = _formation_arg(name, take(name), shapes, positive=True)
        for name in ("amplitude_ratio", "frequency_ratio", "mass_ratio"):
            v[name] = _flyer_arg(name, take(name), n, shapes, positive=True)
        return v
    for name in ("rho", "mu", "chord", "span"):
        v[name] = _formation_arg(name, take(name), shapes, positive=True)
    for name, unit in (("mass", "g"), ("amplitude", "cm, peak-to-peak"), ("frequency", "Hz")):
        if kw.get(name) is None:
            raise ValueError(f"{name} is required with units='cgs' ({unit})")
        v[name] = _flyer_arg(name, kw.pop(name), n, shapes, positive=True)
    return v


def _event_inputs(take, shapes) -> tuple:
    """collision_spacing (or "chord"), separation_spacing, separation_dwell, stall_speed."""
    v = {}
    coll_arg = take("collision_spacing")
    gap_in_chords = isinstance(coll_arg, str)
    if gap_in_chords:
        if coll_arg != "chord":
            _fail("collision_spacing", coll_arg, "a spacing >= 0 or the string 'chord' (gap below one chord)")
        v["collision_spacing"] = np.asarray(0.0)
    else:
        v["collision_spacing"] = _formation_arg("collision_spacing", coll_arg, shapes, nonnegative=True)
    v["separation_spacing"] = _formation_arg("separation_spacing", take("separation_spacing"),
                                             shapes, positive=True, allow_inf=True)
    dwell_arg = take("separation_dwell")
    v["separation_dwell"] = None if dwell_arg is None else _formation_arg("separation_dwell", dwell_arg, shapes,
                                                                          nonnegative=True)
    stall_arg = take("stall_speed")
    v["stall_speed"] = _formation_arg("stall_speed", stall_arg, shapes, allow_inf=True)
    if np.any(v["stall_speed"] == np.inf):
        _fail("stall_speed", stall_arg, "it must be finite or -inf (never stall)")
    return v, gap_in_chords


def _forcing_inputs(forcing, n, dt, shapes) -> tuple:
    if not isinstance(forcing, (list, tuple)):
        forcing = (forcing,)
    terms = []
    for i, term in enumerate(forcing):
        if not isinstance(term, FORCING_KINDS):
            _fail(f"forcing[{i}]", term, "use fl.DC, fl.AC, fl.Impulse or fl.Gust")
        gust = term.kind == KIND_GUST
        who = term.fields[0]          # "flyer", or a Gust's "flyers"
        given = getattr(term, who)
        groups = {ALL_FLYERS: EVERY_FLYER + 1.0, FOLLOWERS: EVERY_FOLLOWER + 1.0}   # as 1-based numbers
        every = gust and isinstance(given, str) and given in groups
        named = f", {ALL_FLYERS!r} or {FOLLOWERS!r}" if gust else ""
        if isinstance(given, str) and not every:
            _fail(f"forcing[{i}].{who}", given, f"a flyer 1..{n}{named}")
        args = {name: np.asarray(groups[given]) if (every and name == who)
                else _as_float_array(f"forcing[{i}].{name}", getattr(term, name)) for name in term.fields}
        for name, arr in args.items():
            label = f"forcing[{i}].{name}"
            if arr.ndim > 1:
                _fail(label, arr, "a scalar or an (E,) array")
            _check_values(label, arr, allow_inf=gust and name == "correlation")
            if arr.ndim == 1:
                shapes.claim(label, arr.shape[0])
        flyer_idx = args[who]
        if not every and (np.any(flyer_idx != np.round(flyer_idx)) or np.any(flyer_idx < 1) or np.any(flyer_idx > n)):
            _fail(f"forcing[{i}].{who}", given, f"flyers are numbered 1..{n}{named}")
        if gust:
            _check_values(f"forcing[{i}].intensity", args["intensity"], nonnegative=True)
            _check_values(f"forcing[{i}].correlation", args["correlation"], positive=True, allow_inf=True)
        if term.kind == KIND_IMPULSE:
            _check_values(f"forcing[{i}].duration", args["duration"], positive=True)
            _check_values(f"forcing[{i}].sigma", args["sigma"], positive=True)
            if np.any(args["duration"] < 2 * dt):
                _fail(f"forcing[{i}].duration", term.duration,
                      f"it must be at least 2 dt = {2 * dt!r}, or the kick falls between steps")
        if term.kind == KIND_AC:
            _check_values(f"forcing[{i}].frequency", args["frequency"], nonnegative=True)
        terms.append((term, args))
    return tuple(terms)


def _seed_arg(value, shapes):
    """``seed``: an integer in [0, 2**64) or an (E,) array of them, as uint64 (scalar stays 0-d)."""
    allowed = "an integer in [0, 2**64) or a 1-D (E,) array of them"
    why = _not_real(value)
    if why:
        _fail("seed", value, f"{allowed} ({why})")
    arr = np.asarray(value)
    if arr.dtype == object:
        try:
            arr = np.asarray([int(v) for v in np.ravel(arr)], dtype=object).reshape(arr.shape)
        except (TypeError, ValueError):
            _fail("seed", value, allowed)
        if any(not (0 <= int(v) < 2**64) for v in np.ravel(arr)):
            _fail("seed", value, allowed)
        arr = np.array([int(v) for v in np.ravel(arr)], dtype=np.uint64).reshape(arr.shape)
    elif arr.dtype.kind == "f":
        # A whole float (a config's number) is taken where it is exact.
        if not (np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)) and np.all(arr >= 0)
                and np.all(arr <= 2.0**53)):
            _fail("seed", value, f"{allowed}; a float must be a whole number up to 2**53")
        arr = arr.astype(np.uint64)
    elif arr.dtype.kind == "i":
        if np.any(arr < 0):
            _fail("seed", value, allowed)
        arr = arr.astype(np.uint64)
    elif arr.dtype.kind != "u":
        _fail("seed", value, allowed)
    if arr.ndim > 1:
        _fail("seed", value, allowed)
    if arr.ndim == 1:
        shapes.claim("seed", arr.shape[0])
    return arr.astype(np.uint64)


SPACING_BEYOND_SEPARATION = 10.0


def _check_widest_spacing(v, geometry, n, dt):
    """Refuse a bond started far beyond the separation threshold: it separates at once, and the
    wake history, which must reach back over the widest bond, would be sized by it."""
    sep = np.asarray(v["separation_spacing"], dtype=float)
    if geometry != "open" or n < 2 or not np.all(np.isfinite(sep)):
        return
    widest, limit = float(np.max(v["spacing"])), SPACING_BEYOND_SEPARATION * float(np.max(sep))
    if widest > limit:
        knots = HISTORY_MARGIN * widest / dt
        _fail("spacing", v["spacing"], f"a bond {widest:.6g} wavelengths wide is more than "
              f"{SPACING_BEYOND_SEPARATION:g} x separation_spacing={float(np.max(sep)):g}: it separates at once, "
              f"and its wake history alone would take ~{knots * KNOT_BYTES * n / 2**30:.3g} GiB per formation; "
              "start it closer or raise separation_spacing")


def _inputs(take, kw, choices, timing) -> Inputs:
    """Validate every remaining argument (no broadcasting) and the ensemble size E."""
    n, shapes = timing.n, _Shapes()
    v = {name: _formation_arg(name, take(name), shapes, positive=True) for name in ("c_t", "c_d")}
    v["tau"] = _formation_arg("tau", take("tau"), shapes, positive=True, allow_inf=True)
    v["phase"] = _flyer_arg("phase", take("phase"), n, shapes)
    v.update(_system_inputs(take, kw, choices.units, n, shapes))
    length_arg = take("length")
    if choices.geometry == "cyclic":
        if length_arg is None:
            raise ValueError("length is required with geometry='cyclic' (the domain's circumference)")
        v["length"] = _formation_arg("length", length_arg, shapes, positive=True)
    elif length_arg is not None:
        _fail("length", length_arg, "it is only used with geometry='cyclic'; leave it None for 'open'")
    v["spacing"] = _bond_arg("spacing", take("spacing"), n, shapes, positive=True)
    events, gap_in_chords = _event_inputs(take, shapes)
    v.update(events)
    _check_widest_spacing(v, choices.geometry, n, timing.dt)
    speed_arg = take("speed")
    v["speed"] = None if speed_arg is None else _formation_arg("speed", speed_arg, shapes, positive=True)
    forcing = _forcing_inputs(take("forcing"), n, timing.dt, shapes)
    v["seed"] = _seed_arg(take("seed"), shapes)
    control_arg = take("control")
    if not isinstance(control_arg, (list, tuple)) or len(control_arg) > 4:
        _fail("control", control_arg, "a tuple of at most four formation arguments (scalars or (E,) arrays)")
    controls = tuple(_formation_arg(f"control[{i}]", c, shapes) for i, c in enumerate(control_arg))
    v["reaction_delay"] = _formation_arg("reaction_delay", take("reaction_delay"), shapes, nonnegative=True)
    history_arg = take("history")
    v["history"] = None if history_arg is None else _single_number("history", history_arg, positive=True)
    progress = take("progress")
    if not isinstance(progress, (bool, np.bool_)):
        _fail("progress", progress, "it must be True or False")
    physics = take("physics")
    keep_state = take("keep_state")
    if not isinstance(keep_state, (bool, np.bool_)):
        _fail("keep_state", keep_state, "it must be True or False")
    start = take("start")
    if start is not None and type(start).__name__ != "State":
        _fail("start", start, "a fl.State (res.state of a run with keep_state=True) or None")
    level = take("stop_at_score")
    if level is not None:
        level = _formation_arg("stop_at_score", level, shapes, allow_inf=True)
        if choices.on_collision != "stop":
            _fail("stop_at_score", level, "it needs on_collision='stop' (a stopped formation is continued whole)")
    v["stop_at_score"] = level
    if kw:
        name = sorted(kw)[0]
        allowed = sorted(set(_KNOWN) - set(choices.foreign))
        raise ValueError(f"{name}={_show(kw[name])} is not a parameter of simulate(); "
                         f"known names: {' '.join(allowed)}")
    return Inputs(e=shapes.size, values=v, gap_in_chords=gap_in_chords, forcing=forcing, controls=controls,
                  sensing_window=float(getattr(physics, "sensing_window", 0.0) or 0.0),
                  varies_amplitude=bool(getattr(physics, "varies_amplitude", False)))


def _unit_groups(inputs, units, e, n) -> Groups:
    """The unit system's arguments as dimensionless groups, per-flyer ratios and scales."""
    v = inputs.values
    fe = lambda a: _to_ensemble(a, e)  # noqa: E731
    ff = lambda a: _to_flyers(a, e, n)  # noqa: E731
    if units == "dimensionless":
        m_star, re_f, a_star = fe(v["m_star"]), fe(v["re_f"]), fe(v["a_star"])
        kA, kf, mr = ff(v["amplitude_ratio"]), ff(v["frequency_ratio"]), ff(v["mass_ratio"])
        time_scale, length_scale = np.ones(e), np.ones(e)
        tau = fe(v["tau"])
    else:
        rho, mu, c, s = fe(v["rho"]), fe(v["mu"]), fe(v["chord"]), fe(v["span"])
        M, A, F = ff(v["mass"]), ff(v["amplitude"]), ff(v["frequency"])
        A1, f1, M1 = A[:, 0], F[:, 0], M[:, 0]
        m_star = M1 / (rho * c**2 * s)
        re_f = rho * A1 * f1 * c / mu
        a_star = A1 / c
        kA, kf, mr = A / A1[:, None], F / f1[:, None], M / M1[:, None]
        time_scale, length_scale = 1.0 / f1, A1.copy()
        tau = fe(v["tau"]) * f1
    c_t, c_d = fe(v["c_t"]), fe(v["c_d"])
    thrust = c_t * math.pi**2 * a_star / (2.0 * m_star)
    drag = c_d * a_star / (2.0 * m_star * np.sqrt(re_f))
    # Isolated leader's equilibrium speed (paper Eq. Ueqm): a <V^2> = b U^{3/2}.
    u_star = (thrust * (kA[:, 0] * kf[:, 0]) ** 2 / (2.0 * drag)) ** (2.0 / 3.0)
    u0 = u_star if v["speed"] is None else fe(v["speed"]) / (length_scale / time_scale)
    return Groups(m_star, re_f, a_star, c_t, c_d, tau, kA, kf, mr, time_scale, length_scale, thrust, drag, u0)


def _initial_lattice(inputs, groups, geometry, e, n) -> Lattice:
    v, g = inputs.values, groups
    gaps_s = _to_flyers(v["spacing"], e, max(n - 1, 1))[:, : n - 1]
    # S0 is in units of the upstream wavelength U0 / f_{n-1}.
    gaps = gaps_s * g.u0[:, None] / g.kf[:, : n - 1] if n > 1 else np.zeros((e, 0))
    x0 = np.zeros((e, n))
    if n > 1:
        x0[:, 1:] = -np.cumsum(gaps, axis=1)
    length_d = np.zeros(e)
    if geometry == "cyclic":
        length_d = _to_ensemble(v["length"], e) / g.length_scale
        extent = -x0[:, -1]
        bad = length_d <= extent
        if np.any(bad):
            i = int(np.argmax(bad))
            _fail("length", v["length"], f"the cyclic domain must be longer than the formation "
                  f"(formation {i} spans {extent[i] * g.length_scale[i]:.6g} in the call's length unit)")
    return Lattice(x0=x0, gaps_s=gaps_s, phi=_to_flyers(v["phase"], e, n), length_d=length_d)


def _event_table(inputs, groups, lattice, timing, choices, e, n) -> tuple:
    """The per-formation table (E, len(FORMATION_COLUMNS)), per-flyer table (E, N, len(FLYER_COLUMNS)) and the event thresholds."""
    v, g, dt = inputs.values, groups, timing.dt
    fe = lambda a: _to_ensemble(a, e)  # noqa: E731
    coll_gap = (1.0 / g.a_star) if inputs.gap_in_chords else np.zeros(e)  # one chord, in units of A_1
    sep_e, coll_e = fe(v["separation_spacing"]), fe(v["collision_spacing"])
    if np.any(sep_e <= coll_e):
        _fail("separation_spacing", v["separation_spacing"], "it must exceed collision_spacing")
    if v["separation_dwell"] is None:
        dwell_e = _bond_period(g.m_star, g.re_f, g.a_star, g.c_t, g.c_d, g.tau)
    else:
        dwell_e = fe(v["separation_dwell"]) / g.time_scale
    dt_e = dt / g.time_scale
    form = np.zeros((e, len(FORMATION_COLUMNS)))
    form[:, FORMATION_COLUMNS["dt"]] = dt_e
    form[:, FORMATION_COLUMNS["thrust"]] = g.thrust
    form[:, FORMATION_COLUMNS["drag"]] = g.drag
    form[:, FORMATION_COLUMNS["inv_tau"]] = np.where(np.isinf(g.tau), 0.0, 1.0 / g.tau)
    form[:, FORMATION_COLUMNS["length"]] = lattice.length_d
    form[:, FORMATION_COLUMNS["cyclic"]] = 1.0 if choices.geometry == "cyclic" else 0.0
    form[:, FORMATION_COLUMNS["collision_spacing"]] = coll_e
    form[:, FORMATION_COLUMNS["collision_gap"]] = coll_gap
    form[:, FORMATION_COLUMNS["separation_spacing"]] = sep_e
    form[:, FORMATION_COLUMNS["separation_dwell"]] = dwell_e
    form[:, FORMATION_COLUMNS["stall_speed"]] = fe(v["stall_speed"]) / (g.length_scale / g.time_scale)  # -inf: never
    form[:, FORMATION_COLUMNS["reference_speed"]] = g.u0   # event spacings use the initial wavelength
    reaction_steps = fe(v["reaction_delay"]) / dt
    if np.any(np.abs(reaction_steps - np.round(reaction_steps)) > 1e-9 * np.maximum(1.0, reaction_steps)):
        _fail("reaction_delay", v["reaction_delay"], f"it must be a whole multiple of dt={dt!r}")
    form[:, FORMATION_COLUMNS["reaction_steps"]] = np.round(reaction_steps)
    # A controller's averaging window (a Physics attribute, in leader periods): whole steps, at least one.
    window = inputs.sensing_window
    form[:, FORMATION_COLUMNS["window_steps"]] = np.maximum(1.0, np.round(window / dt_e)) if window > 0 else 0.0
    # The forcing table has at least one (empty) row; the kernel loops over the real ones only.
    form[:, FORMATION_COLUMNS["forcing_terms"]] = len(inputs.forcing)
    flyer = np.zeros((e, n, len(FLYER_COLUMNS)))
    flyer[..., FLYER_COLUMNS["inv_mass"]] = 1.0 / g.mass_ratio
    flyer[..., FLYER_COLUMNS["amplitude"]] = g.kA
    omega = 2.0 * math.pi * g.kf
    flyer[..., FLYER_COLUMNS["omega"]] = omega
    flyer[..., FLYER_COLUMNS["period_steps"]] = np.maximum(1.0, np.floor(1.0 / (g.kf * dt_e[:, None]) + 0.5))
    phase_step = omega * dt_e[:, None]
    flyer[..., FLYER_COLUMNS["phase_step"]] = phase_step
    flyer[..., FLYER_COLUMNS["cos_step"]] = np.cos(phase_step)
    flyer[..., FLYER_COLUMNS["sin_step"]] = np.sin(phase_step)
    return form, flyer, sep_e, coll_e, dwell_e


def _history_length(inputs, groups, lattice, form, sep_e, geometry, n) -> int:
    """Knots per flyer: the longest delay the buffer must hold, with margins."""
    g, history, e = groups, inputs.values["history"], form.shape[0]
    dt_e = form[:, FORMATION_COLUMNS["dt"]]
    upstream_kf = g.kf[:, : n - 1] if n > 1 else np.ones((e, 1))
    # Separation is judged on the upstream flyer's mean speed over its last period.
    period_knots = int(np.max(np.round(1.0 / (upstream_kf * dt_e[:, None])))) + 1
    if history is not None:
        max_delay = history / g.time_scale
        if geometry == "open" and n > 1:
            # Shorter than the threshold's delay, the buffer would end bonds
            # before any physical criterion could.
            need = np.max(sep_e[:, None] / upstream_kf, axis=1) * g.time_scale
            need = need[np.isfinite(need)]     # an infinite threshold never separates
            if np.any(history < need):
                _fail("history", history, f"it must cover the delay at separation_spacing, at least "
                      f"{float(np.max(need)):.6g} in the call's time unit (or leave it None)")
    elif geometry == "open" and n > 1 and np.any(np.isinf(sep_e)):
        _fail("history", history, "give it (a duration in the call's time unit) when separation_spacing is inf")
    elif geometry == "cyclic":
        # A lap at a quarter of the initial speed: the ring's delays are C / U.
        max_delay = 4.0 * lattice.length_d / g.u0
    else:
        s_max = np.maximum(sep_e[:, None], lattice.gaps_s if n > 1 else 0.0)
        max_delay = np.max(s_max / upstream_kf, axis=1)
    steps_needed = np.max(np.asarray(max_delay) / dt_e) if n > 1 or geometry == "cyclic" else 1.0
    # A controller senses (and may look for the wake felt) reaction_delay back.
    return max(int(math.ceil(HISTORY_MARGIN * steps_needed)), period_knots) + HISTORY_EXTRA_KNOTS \
        + int((form[:, FORMATION_COLUMNS["reaction_steps"]] + form[:, FORMATION_COLUMNS["window_steps"]]).max())


def _stages(kw: dict) -> tuple:
    """Choices, timing and validated inputs of ``simulate``'s keywords (nothing per flyer built)."""
    kw = dict(kw)

    def take(name):
        return kw.pop(name, DEFAULTS[name])

    choices = _choices(take, kw)
    timing = _timing(take)
    return choices, timing, _inputs(take, kw, choices, timing)


def build_problem(kw: dict, check_memory: bool = True) -> Problem:
    """Validate ``simulate()``'s keywords and return the dimensionless problem.

    Raises
    ------
    ValueError
        One line naming the parameter, its value and what is allowed; or the
        memory the call would need, when it exceeds the machine's (checked
        from the shapes before anything per flyer is built, and again once
        the history length is known).
    """
    choices, timing, inputs = _stages(kw)
    e, n = inputs.e, timing.n
    if check_memory:
        _refuse_memory(_memory_parts(inputs, timing, choices, _history_lower_bound(inputs, timing, choices)),
                       inputs, timing)
    groups = _unit_groups(inputs, choices.units, e, n)
    lattice = _initial_lattice(inputs, groups, choices.geometry, e, n)
    form, flyer, sep_e, coll_e, dwell_e = _event_table(inputs, groups, lattice, timing, choices, e, n)
    history_length = _history_length(inputs, groups, lattice, form, sep_e, choices.geometry, n)
    if check_memory:
        _refuse_memory(_memory_parts(inputs, timing, choices, history_length), inputs, timing, history_length)
    control = np.zeros((e, 4))
    for i, c in enumerate(inputs.controls):
        control[:, i] = _to_ensemble(c, e)
    g, v = groups, inputs.values
    per_formation = {
        "m_star": g.m_star, "re_f": g.re_f, "a_star": g.a_star, "c_t": g.c_t, "c_d": g.c_d,
        "tau": _to_ensemble(v["tau"], e), "amplitude_ratio": g.kA, "frequency_ratio": g.kf,
        "mass_ratio": g.mass_ratio, "phase": lattice.phi, "speed": g.u0 * g.length_scale / g.time_scale,
        "spacing": lattice.gaps_s, "length": lattice.length_d * g.length_scale,
        "collision_spacing": coll_e, "separation_spacing": sep_e, "separation_dwell": dwell_e * g.time_scale,
        "seed": np.broadcast_to(v["seed"], (e,)).copy(),
    }
    score = np.full((e, 2), np.nan)     # the stopping level (NaN: not tracked) and S*
    if v["stop_at_score"] is not None:
        score[:, 0] = _to_ensemble(v["stop_at_score"], e)
        score[:, 1] = _stable_spacing(g.tau, lattice.gaps_s)
    return Problem(
        n_formations=e, n_flyers=n, n_steps=timing.n_steps, save_stride=timing.save_stride,
        stats_stride=timing.stats_stride, history_length=history_length, form=form, flyer=flyer,
        forcing=_forcing_table(inputs.forcing, e, g.time_scale, timing.dt), control=control, x0=lattice.x0,
        u0=np.broadcast_to(g.u0[:, None], (e, n)).copy(), theta0=-lattice.phi,
        time_scale=g.time_scale, length_scale=g.length_scale, dt=timing.dt, units=choices.units,
        geometry=choices.geometry, truncate=(choices.on_collision == "truncate"), method=choices.method,
        config=dict(kw), per_formation=per_formation, seed=per_formation["seed"], score=score,
    )


def _stable_spacing(f_tau, spacings):
    """(E,) the score's S*: the stable equilibrium spacing of identical flyers (fl.theory, each formation's
    f tau) nearest the formation's mean initial spacing, the state it starts in (7/6 where there is none)."""
    from . import theory
    start = np.mean(spacings, axis=1) if spacings.size else np.full(np.shape(f_tau), 7.0 / 6.0)
    out = np.full(np.shape(f_tau), 7.0 / 6.0)
    for value, s0 in set(zip(np.asarray(f_tau).tolist(), start.tolist())):
        stable, _ = theory.equilibrium_spacings(value, max(3.0, s0 + 2.0))
        if stable.size:
            out[(f_tau == value) & (start == s0)] = stable[np.argmin(np.abs(stable - s0))]
    return out


def _bond_period(m_star, re_f, a_star, c_t, c_d, f_tau):
    """Default separation dwell, in leader periods: one period of the pair's bond mode, at least one flap.

    The bond's natural frequency (fl.theory) at the first stable equilibrium
    spacing of identical flyers with the formation's f tau (7/6 if it has
    none): a bond that is stretched past the threshold and comes back does so
    within about one such period.
    """
    from . import theory
    periods = np.ones(np.shape(m_star))
    for value in np.unique(f_tau):
        mask = f_tau == value
        stable, _ = theory.equilibrium_spacings(value, 3.0)
        s_star = stable[0] if stable.size else 7.0 / 6.0
        rate = np.asarray(theory.resonant_frequency_dimensionless(
            m_star[mask], re_f[mask], a_star[mask], s_star, value, c_t=c_t[mask], c_d=c_d[mask]))
        periods[mask] = np.maximum(1.0, 1.0 / rate)
    return periods


def _forcing_table(terms, e, time_scale, dt):
    """(E, K, 6) rows: kind, flyer (0-based; -1: every flyer, -2: every follower), and four kind-specific numbers.

    DC: force, t_on.  AC: amplitude, angular frequency, phase, t_on.
    Impulse: peak coefficient, t0, half duration, 1 / (2 sigma^2).
    Gust: rho = exp(-dt / correlation), intensity sqrt(1 - rho^2), intensity, t_on.
    Times are converted to periods; an impulse's magnitude (force x time) too.
    """
    table = np.zeros((e, max(len(terms), 1), 6))
    for k, (term, args) in enumerate(terms):
        b = {name: np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (e,)).astype(float)
             for name, arr in args.items()}
        table[:, k, 0] = term.kind
        table[:, k, 1] = b[term.fields[0]] - 1
        if term.kind == KIND_GUST:
            ratio = dt / b["correlation"]          # both in the call's time unit (0 for inf)
            table[:, k, 2] = np.exp(-ratio)
            table[:, k, 3] = b["intensity"] * np.sqrt(-np.expm1(-2.0 * ratio))
            table[:, k, 4] = b["intensity"]
            table[:, k, 5] = b["t_on"] / time_scale
        elif term.kind == KIND_DC:
            table[:, k, 2] = b["force"]
            table[:, k, 3] = b["t_on"] / time_scale
        elif term.kind == KIND_AC:
            table[:, k, 2] = b["amplitude"]
            table[:, k, 3] = 2.0 * math.pi * b["frequency"] * time_scale
            table[:, k, 4] = b["phase"]
            table[:, k, 5] = b["t_on"] / time_scale
        else:
            sigma = b["sigma"] / time_scale
            half = 0.5 * b["duration"] / time_scale
            mass_inside = ndtr(half / sigma) - ndtr(-half / sigma)
            magnitude = b["magnitude"] / time_scale
            table[:, k, 2] = magnitude / (math.sqrt(2.0 * math.pi) * sigma * mass_inside)
            table[:, k, 3] = b["t0"] / time_scale
            table[:, k, 4] = half
            table[:, k, 5] = 1.0 / (2.0 * sigma**2)
    return table


# ----------------------------------------------------------------- memory, from the shapes alone

MAX_STEPS = 2**53           # step counts beyond this are not exact in a float64 time
_STATS = 8                  # window statistics per flyer (S and U: mean, std, min, max)
_STATS_ACC = 11             # their running accumulators per flyer
_HDF5_CACHE = 64 << 20      # the writer's chunk cache (store._CACHE_BYTES)
_MEMORY_FRACTION = 0.8      # of the machine's memory a call may plan to use


def machine_memory() -> int | None:
    """Physical memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _history_lower_bound(inputs, timing, choices) -> int:
    """Knots per flyer at least, from the unbroadcast inputs (no per-flyer array built).

    The delay in steps is S / (f dt) with f the upstream flyer's frequency in
    the call's unit, so the widest spacing over the fastest flyer bounds it
    from below in either unit system.
    """
    v, dt, n = inputs.values, timing.dt, timing.n
    f = v["frequency_ratio"] if choices.units == "dimensionless" else v["frequency"]
    f_max = float(np.max(f)) if np.size(f) else 1.0
    knots = 1.0 / (f_max * dt)                    # one period of the upstream flyer
    if v["history"] is not None:
        knots = max(knots, v["history"] / dt)
    elif choices.geometry == "open" and n > 1:
        sep = np.asarray(v["separation_spacing"], dtype=float)
        finite = sep[np.isfinite(sep)]
        widest = max(float(np.max(v["spacing"])), float(np.max(finite)) if finite.size else 0.0)
        knots = max(knots, HISTORY_MARGIN * widest / (f_max * dt))
    return int(min(knots, 1e300)) + HISTORY_EXTRA_KNOTS


def _memory_parts(inputs, timing, choices, history_length) -> dict:
    """Bytes of every allocation of one call: device buffers, saves, statistics, host copies, the write."""
    e, n, k = inputs.e, timing.n, max(len(inputs.forcing), 1)
    flyers = float(e) * n
    saves = flyers * timing.n_saves * 2 * 8                       # X and U, float64
    stats = flyers * max(timing.n_windows, 1) * _STATS * 8
    knot = KNOT_BYTES + (8 if inputs.varies_amplitude else 0)
    # (Accelerations: 24 B, 72 for ABM6, or the lockstep kernel's ring of 64.)
    state = 24 + 24 + {"abm6": 48, "ab4": 40}.get(choices.method, 0) + 8 + 32 + _STATS_ACC * 8 + 4 + 8 + 8
    if any(term.kind == KIND_GUST for term, _ in inputs.forcing):
        state += 8 * k                        # the held force of each term (stepper.gust_row)
    parts = {
        "history": flyers * knot * float(history_length),
        "state": flyers * state + e * (len(FORMATION_COLUMNS) + 4 + 4 + 6 * k + 2) * 8.0,
        # Saves and statistics: on the device, and on the host the initial fill,
        # the copy back and the Result's arrays in the call's units.
        "saves": 4.0 * saves,
        "statistics": 4.0 * stats,
        "host_copies": flyers * 8 * 6,           # the final state and outcomes
        "inputs": flyers * 8 * 24 + e * 8.0 * 40,             # build_problem's per-flyer tables
        "hdf5_write": float(_HDF5_CACHE) + 2.0 * (1 << 20) * (20 + k),
    }
    parts["total"] = sum(parts.values())
    params = flyers * 8 * 8 + e * 8.0 * 14
    parts["file"] = saves + (stats if timing.n_windows else 0.0) + flyers * 8 * 4 + e * 8.0 * 4 + params
    return parts


_ADVICE = {
    "saves": "raise save_every (None keeps only the last state), shorten t_end, or split the ensemble",
    "statistics": "raise stats_every (None: no statistics) or split the ensemble",
    "history": "lower separation_spacing or spacing (the history covers the widest bond), set history, "
               "raise dt, or split the ensemble",
}


def _refuse_memory(parts, inputs=None, timing=None, history_length=None) -> None:
    from .resources import memory_limit
    limit = memory_limit()       # available now, the cgroup's and the batch job's limit: the smallest
    if limit is None or parts["total"] <= _MEMORY_FRACTION * limit.bytes:
        return
    biggest = max((k for k in parts if k not in ("total", "file")), key=parts.get)
    advice = _ADVICE.get(biggest, "split the ensemble (fewer formations per call)")
    culprit = _culprit(biggest, inputs, timing, history_length)
    if "reaction_delay=" in culprit:
        advice = "lower reaction_delay (the history covers it), or split the ensemble"
    elif inputs is not None and timing is not None and timing.n > max(inputs.e, timing.n_saves, 10_000):
        advice = f"lower n_flyers (={timing.n}), or {advice}"
    raise ValueError(f"this call needs about {_gib(parts['total'])} of memory ({biggest} "
                     f"{_gib(parts[biggest])}{': ' + culprit if culprit else ''}) but this machine has "
                     f"{_gib(limit.bytes)} {limit.source}: {advice}")


def _culprit(part, inputs, timing, history_length) -> str:
    """The arguments that make ``part`` big, with their values (for the refusal's message)."""
    if inputs is None or timing is None:
        return ""
    e, n = inputs.e, timing.n
    ensemble = next((name for name, value in inputs.values.items()
                     if value is not None and np.ndim(value) and np.shape(value)[0] == e), None) if e > 1 else None
    factors = [f"{e} formations" + (f" (the ensemble axis of {ensemble})" if ensemble else ""),
               f"n_flyers={n}"]
    if part == "saves":
        factors.append(f"{timing.n_saves} saves (t_end / save_every)")
    elif part == "statistics":
        factors.append(f"{timing.n_windows} windows (t_end / stats_every)")
    elif part == "history":
        v = inputs.values
        delay = float(np.max(v["reaction_delay"])) if v.get("reaction_delay") is not None else 0.0
        knots = f"{history_length} knots a flyer" if history_length else "knots a flyer"
        if delay / timing.dt > 0.5 * (history_length or 0):
            factors.append(f"{knots} (reaction_delay={delay:g} / dt={timing.dt:g})")
        elif v.get("history") is not None:
            factors.append(f"{knots} (history={float(np.max(v['history'])):g} / dt={timing.dt:g})")
        else:
            factors.append(f"{knots} (the widest spacing or separation_spacing over f dt)")
    return " x ".join(factors)


def _gib(n) -> str:
    return f"{n / 2**30:.3g} GiB"


def estimate_memory(**simulate_keywords) -> dict:
    """What :func:`flonon_ti.simulate` with these keywords would allocate, in bytes; nothing runs.

    The inputs are validated as ``simulate`` validates them (the same
    ``ValueError``).  Keys: ``history``, ``state`` (device buffers),
    ``saves``, ``statistics`` (on the device), ``host_copies``, ``inputs``,
    ``hdf5_write``, ``total``, ``file`` (the HDF5 file, uncompressed),
    ``machine`` (physical memory, or None), ``history_length`` (knots per
    flyer) and ``exact`` (False when the history length is a lower bound:
    the call would be refused from its shapes alone).  ``simulate`` refuses
    a call whose ``total`` exceeds 80 % of ``machine``.
    """
    choices, timing, inputs = _stages({k: v for k, v in simulate_keywords.items()})
    lower = _history_lower_bound(inputs, timing, choices)
    parts = _memory_parts(inputs, timing, choices, lower)
    have = machine_memory()
    exact = have is None or parts["total"] <= _MEMORY_FRACTION * have
    length = build_problem(simulate_keywords, check_memory=False).history_length if exact else lower
    if exact:
        parts = _memory_parts(inputs, timing, choices, length)
    out = {k: int(min(v, 2**63 - 1)) for k, v in parts.items()}
    out.update(machine=have, history_length=int(length), exact=bool(exact))
    return out


# ----------------------------------------------------------------- the parameter table
#
# The one list of simulate()'s keywords: its signature (checked by the tests),
# its docstring, the config checker's key lists, the sweep's flyer defaults
# and the table in docs/parameters.md are all read from here.

_TIME = "leader periods (dimensionless) or s (cgs)"
_SPEED = "A f (dimensionless) or cm/s (cgs)"
_SHAPES = {
    "global": "scalar",
    "formation": "scalar or (E,)",
    "flyer": "scalar, (N,), (E, 1) or (E, N)",
    "bond": "scalar, (N-1,), (E, 1) or (E, N-1)",
    "forcing": "sequence of terms, each argument a scalar or (E,)",
    "control": "up to four scalars or (E,) arrays",
    "physics": "one instance",
}


@dataclass(frozen=True)
class Parameter:
    """One keyword of :func:`flonon_ti.simulate`.

    ``kind`` says how it broadcasts and whether a sweep may vary it: "global"
    (one value per call), "formation" (scalar or (E,)), "flyer" (against
    (E, N)), "bond" (against (E, N-1)), or "forcing", "control", "physics".
    ``system`` is "both", "dimensionless" or "cgs"; a name of the other
    system is refused.  ``none_ok``: None (TOML "none") is a valid value.
    ``in_config``: a TOML config may set it (else ``not_in_config`` says why).
    """

    name: str
    default: object
    kind: str
    type: str
    units: str
    doc: str
    group: str
    system: str = "both"
    none_ok: bool = False
    not_in_config: str = ""

    @property
    def shape(self) -> str:
        return _SHAPES.get(self.kind, "scalar")

    @property
    def in_config(self) -> bool:
        return not self.not_in_config


_P = Parameter
PARAMETERS = (
    _P("n_flyers", 2, "global", "int", "-", "flyers per formation N (>= 1)", "size and time"),
    _P("t_end", 60.0, "global", "float", _TIME, "duration; a whole multiple of dt", "size and time"),
    _P("dt", 0.01, "global", "float", _TIME, "time step", "size and time"),
    _P("save_every", 0.01, "global", "float or None", _TIME,
       "interval between saved states, a multiple of dt; None keeps only the last state", "size and time",
       none_ok=True),
    _P("stats_every", None, "global", "float or None", _TIME,
       "window of the running statistics (mean, std, min, max of S_n and U_n), a multiple of dt; "
       "None: no statistics", "size and time", none_ok=True),
    _P("units", "dimensionless", "global", "str", "-",
       '"dimensionless" (m_star, re_f, a_star and the ratios) or "cgs" (rho, mu, chord, span, mass, '
       "amplitude, frequency)", "unit system"),
    _P("m_star", 0.16, "formation", "float", "-", "mass number M* = M / (rho c^2 s) of the leader",
       "dimensionless system", system="dimensionless"),
    _P("re_f", 1500.0, "formation", "float", "-", "flapping Reynolds number Re_f = rho A f c / mu",
       "dimensionless system", system="dimensionless"),
    _P("a_star", 0.375, "formation", "float", "-", "amplitude over chord A* = A / c",
       "dimensionless system", system="dimensionless"),
    _P("amplitude_ratio", 1.0, "flyer", "float", "-", "kappa_A = A_n / A_1", "dimensionless system",
       system="dimensionless"),
    _P("frequency_ratio", 1.0, "flyer", "float", "-", "kappa_f = f_n / f_1", "dimensionless system",
       system="dimensionless"),
    _P("mass_ratio", 1.0, "flyer", "float", "-", "M_n / M_1", "dimensionless system", system="dimensionless"),
    _P("rho", 1.0, "formation", "float", "g/cm^3", "fluid density", "cgs system", system="cgs"),
    _P("mu", 0.01, "formation", "float", "g/(cm s)", "dynamic viscosity", "cgs system", system="cgs"),
    _P("chord", 3.8, "formation", "float", "cm", "chord c", "cgs system", system="cgs"),
    _P("span", 29.0 / 3.8, "formation", "float", "cm", "span s", "cgs system", system="cgs"),
    _P("mass", None, "flyer", "float", "g", "flyer masses M_n (required with units='cgs')", "cgs system",
       system="cgs"),
    _P("amplitude", None, "flyer", "float", "cm, peak-to-peak",
       "heave amplitudes A_n (required with units='cgs')", "cgs system", system="cgs"),
    _P("frequency", None, "flyer", "float", "Hz", "flapping frequencies f_n (required with units='cgs')",
       "cgs system", system="cgs"),
    _P("phase", 0.0, "flyer", "float", "rad", "flapping phase phi_n in V_n = pi A_n f_n cos(2 pi f_n t - phi_n)",
       "both systems"),
    _P("tau", math.inf, "formation", "float", _TIME, "wake decay time (inf: no decay)", "both systems"),
    _P("c_t", 1.0, "formation", "float", "-", "thrust coefficient C_T", "both systems"),
    _P("c_d", 10.0, "formation", "float", "-", "drag coefficient C_D", "both systems"),
    _P("geometry", "open", "global", "str", "-", '"open" or "cyclic" (needs length)', "geometry and start"),
    _P("length", None, "formation", "float or None", "A (dimensionless) or cm (cgs)",
       "circumference of the cyclic domain; only with geometry='cyclic'", "geometry and start", none_ok=True),
    _P("spacing", 1.25, "bond", "float", "upstream wavelengths U0 / f_{n-1}",
       "initial spacings S0 of the bonds (a 1-D array: one per bond)", "geometry and start"),
    _P("speed", None, "formation", "float or None", _SPEED,
       "initial speed U0 of every flyer; None: the leader's isolated equilibrium U*", "geometry and start",
       none_ok=True),
    _P("forcing", (), "forcing", "sequence of fl.DC, fl.AC, fl.Impulse, fl.Gust", "F0 = rho C_T c s (pi A f)^2 / 2",
       "external forces; positive pushes forward; flyers 1-based", "forcing"),
    _P("seed", 0, "formation", "int", "-",
       "key of each formation's random stream (Philox4x64-10), from which fl.Gust draws: an integer in "
       "[0, 2**64); one value gives every formation the same gusts, an (E,) array (e.g. numpy.arange(E)) "
       "independent ones", "forcing"),
    _P("collision_spacing", DEFAULT_COLLISION_SPACING, "formation", 'float or "chord"',
       "upstream wavelengths",
       "S below which a bond collides (the paper's 'slightly above zero'), or 'chord': a gap below one "
       "chord; near contact a follower can bounce back from S ~ 0.02, so the choice matters", "events"),
    _P("separation_spacing", DEFAULT_SEPARATION_SPACING, "formation", "float", "upstream wavelengths",
       "physical spacing S (upstream flyer's period-mean speed) above which an open-chain bond separates "
       "once it has stayed there for separation_dwell (inf: never); it also sizes the wake history",
       "events"),
    _P("separation_dwell", None, "formation", "float or None", _TIME,
       "how long S must stay above separation_spacing for a separation; None: one period of the bond mode "
       "(fl.theory), at least one flap", "events", none_ok=True),
    _P("stall_speed", 0.0, "formation", "float", _SPEED, "speed at or below which a flyer stalls (-inf: never)",
       "events"),
    _P("on_collision", "stop", "global", "str", "-",
       '"stop" freezes a formation at its first event; "truncate" drops the failing flyer and all behind '
       "it and carries on", "events"),
    _P("method", "ab4", "global", "str", "-", '"ab4", "abm6" or "rk4"', "numerics"),
    _P("history", None, "global", "float or None", _TIME,
       "length of the wake history; None: sized from separation_spacing (or the ring)", "numerics",
       none_ok=True),
    _P("physics", None, "physics", "fl.Physics or None", "-",
       "the force, wake and flapping laws; None: the paper's (fl.Physics())", "numerics"),
    _P("control", (), "control", "tuple", "-", "per-formation numbers handed to a Physics controller",
       "numerics"),
    _P("reaction_delay", 0.0, "formation", "float", _TIME,
       "how long before each step a controller senses, a multiple of dt", "numerics"),
    _P("progress", False, "option", "bool", "-", "show a progress bar", "numerics",
       not_in_config="progress bars are the command line's business (--quiet turns them off)"),
    _P("stop_at_score", None, "formation", "float or None", "-",
       "stop a formation (status 'stopped', not a failure, its state kept) the first time its score, the "
       "largest over bonds of its progress from the stable spacing S* to a failure threshold (1 at collision "
       "or separation spacing), reaches this; None: no score is tracked; needs on_collision='stop'",
       "restart", none_ok=True, not_in_config="a splitting level: flonon_ti.rare sets it"),
    _P("keep_state", False, "option", "bool", "-",
       "return the final state of every formation as res.state (fl.State), to continue with start=",
       "restart", not_in_config="a state lives in memory or its own HDF5 file (State.to_hdf5)"),
    _P("start", None, "option", "fl.State or None", "-",
       "continue these formations from their state (res.state of a run with keep_state=True) with the "
       "same physical arguments and their own seeds; t_end stays absolute; None: start at t = 0",
       "restart", none_ok=True, not_in_config="a state is an object, not a config value"),
)
del _P
PARAMETER = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}
DIMENSIONLESS_ONLY = tuple(p.name for p in PARAMETERS if p.system == "dimensionless")
CGS_ONLY = tuple(p.name for p in PARAMETERS if p.system == "cgs")
FLYER_ARGS = tuple(p.name for p in PARAMETERS if p.kind == "flyer")
_KNOWN = tuple(p.name for p in PARAMETERS)


def keys_of(kind: str) -> tuple:
    """Names of the parameters of one ``kind`` ("global", "formation", "flyer", ...), in table order."""
    return tuple(p.name for p in PARAMETERS if p.kind == kind)


def _show_default(value) -> str:
    return "inf" if value == math.inf else repr(value)


def numpydoc_parameters() -> str:
    """The ``Parameters`` section of ``simulate``'s docstring, one entry per parameter."""
    lines = ["Parameters", "----------"]
    for p in PARAMETERS:
        lines.append(f"{p.name} : {p.type}, default {_show_default(p.default)}")
        extra = "" if p.system == "both" else f" Only with units={p.system!r}."
        units = "" if p.units == "-" else f" Units: {p.units}."
        body = f"{p.doc}.{extra}{units} Shape: {p.shape}."
        lines.extend("    " + line for line in textwrap.wrap(body, 76))
    return "\n".join(lines)


def readme_table() -> str:
    """The table of ``simulate`` keywords in ``docs/parameters.md`` (between its markers)."""
    rows = ["| group | keyword | default | units | shape | meaning |", "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        doc = p.doc.replace("|", "/")
        rows.append(f"| {p.group} | `{p.name}` | `{_show_default(p.default)}` | {p.units} | {p.shape} | {doc} |")
    return "\n".join(rows)
