"""Validation, broadcasting and unit conversion: keyword arguments -> :class:`Problem`.

This module validates and builds; its neighbours do the other jobs, and their
public names are importable from here as before: :mod:`flonon_ti.tables` (the
tables' columns and their encoding), :mod:`flonon_ti.memory` (the memory
estimate and the refusal), :mod:`flonon_ti.parameters` (the parameter table
and the docs made from it), :mod:`flonon_ti.checks` (the one-line errors).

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
from dataclasses import dataclass, field
from numbers import Integral

import numpy as np

from .checks import as_float_array as _as_float_array, check_values as _check_values, fail as _fail
from .checks import not_real as _not_real, show as _show
from .forcing import FORCING_KINDS, spelled as _forcing_spelled
from .memory import (  # noqa: F401  (HISTORY_*, KNOT_BYTES, machine_memory: names of this module too)
    HISTORY_EXTRA_KNOTS, HISTORY_MARGIN, KNOT_BYTES, MEMORY_FRACTION as _MEMORY_FRACTION, device_bytes,
    history_lower_bound as _history_lower_bound, machine_memory, memory_parts as _memory_parts,
    refuse_memory as _refuse_memory,
)
from .parameters import (  # noqa: F401  (the parameter table's names, importable from here as before)
    CGS_ONLY, DEFAULT_COLLISION_SPACING, DEFAULT_SEPARATION_SPACING, DEFAULTS, DIMENSIONLESS_ONLY, FLYER_ARGS,
    PARAMETER, PARAMETERS, Parameter, _KNOWN, keys_of, numpydoc_parameters, readme_table,
)
from .schemes import METHOD_NAMES
from .tables import (  # noqa: F401  (the columns, importable from here as before)
    FLYER_COLUMNS, FORCING_WIDTH, FORMATION_COLUMNS, forcing_table, formation_tables, to_ensemble as _to_ensemble,
    to_flyers as _to_flyers,
)

__all__ = ["Problem", "build_problem", "FORMATION_COLUMNS", "FLYER_COLUMNS", "DIMENSIONLESS_ONLY", "CGS_ONLY", "FLYER_ARGS",
           "Parameter", "PARAMETERS", "PARAMETER", "DEFAULTS", "keys_of", "numpydoc_parameters", "readme_table",
           "config_text", "estimate_memory"]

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
    forcing: np.ndarray         # (E, K, FORCING_WIDTH): kind, flyer (0-based; -1: every flyer, -2: every follower), its numbers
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
        return bool(np.isin(self.forcing[..., 0], [kind.kind for kind in FORCING_KINDS if kind.held]).any())

    @property
    def speed_scale(self) -> np.ndarray:
        return self.length_scale / self.time_scale

    def memory_bytes(self) -> int:
        """Device memory of state, history and bookkeeping (outputs excluded): :func:`flonon_ti.memory.device_bytes`."""
        return device_bytes(self)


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
    method = _scalar_choice("method", take("method"), METHOD_NAMES)
    if on_collision == "truncate" and geometry == "cyclic":
        raise ValueError("on_collision='truncate' is not allowed with geometry='cyclic': "
                         "dropping the tail of a ring changes the leader's upstream neighbour")
    foreign = CGS_ONLY if units == "dimensionless" else DIMENSIONLESS_ONLY
    for name in foreign:
        if name in kw:
            raise ValueError(f"{name}={_show(kw[name])} is not allowed with units={units!r}: "
                             f"it belongs to the other unit system")
    return Choices(units, geometry, on_collision, method, foreign)


MAX_STEPS = 2**53           # step counts beyond this are not exact in a float64 time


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
    """Each term's arguments validated (its kind's record adds its own checks): ((term, name -> array), ...)."""
    if not isinstance(forcing, (list, tuple)):
        forcing = (forcing,)
    terms = []
    for i, term in enumerate(forcing):
        if not isinstance(term, FORCING_KINDS):
            _fail(f"forcing[{i}]", term, f"use {_forcing_spelled()}")
        who = term.fields[0]          # "flyer", or a Gust's "flyers"
        given = getattr(term, who)
        groups = {name: number + 1.0 for name, number in term.groups.items()}   # as 1-based numbers
        every = isinstance(given, str) and given in groups
        named = (", " + " or ".join(repr(name) for name in groups)) if groups else ""
        if isinstance(given, str) and not every:
            _fail(f"forcing[{i}].{who}", given, f"a flyer 1..{n}{named}")
        args = {name: np.asarray(groups[given]) if (every and name == who)
                else _as_float_array(f"forcing[{i}].{name}", getattr(term, name)) for name in term.fields}
        for name, arr in args.items():
            label = f"forcing[{i}].{name}"
            if arr.ndim > 1:
                _fail(label, arr, "a scalar or an (E,) array")
            _check_values(label, arr, allow_inf=name in term.unbounded)
            if arr.ndim == 1:
                shapes.claim(label, arr.shape[0])
        flyer_idx = args[who]
        if not every and (np.any(flyer_idx != np.round(flyer_idx)) or np.any(flyer_idx < 1) or np.any(flyer_idx > n)):
            _fail(f"forcing[{i}].{who}", given, f"flyers are numbered 1..{n}{named}")
        term.check(f"forcing[{i}]", args, dt)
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
    form, flyer, sep_e, coll_e, dwell_e = formation_tables(inputs, groups, lattice, timing, choices, e, n)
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
        forcing=forcing_table(inputs.forcing, e, g.time_scale, timing.dt), control=control, x0=lattice.x0,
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

