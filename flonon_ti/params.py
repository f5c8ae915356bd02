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

import math
import os
import textwrap
from dataclasses import dataclass, field
from numbers import Integral

import numpy as np
from scipy.special import ndtr

from .forcing import FORCING_KINDS, KIND_AC, KIND_DC, KIND_IMPULSE, forcing_arrays

__all__ = ["Problem", "build_problem", "FORMATION_COLUMNS", "FLYER_COLUMNS", "DIMENSIONLESS_ONLY", "CGS_ONLY", "FLYER_ARGS",
           "Parameter", "PARAMETERS", "PARAMETER", "DEFAULTS", "keys_of", "numpydoc_parameters", "readme_table"]

# Columns of the per-formation parameter table (E, len(FORMATION_COLUMNS)).
FORMATION_COLUMNS = {name: i for i, name in enumerate((
    "dt", "thrust", "drag", "inv_tau", "length", "cyclic",
    "collision_spacing", "collision_gap", "separation_spacing", "separation_dwell", "stall_speed",
    "reference_speed",
    "reaction_steps", "window_steps",
))}
# Columns of the per-flyer parameter table (E, N, 4): 1/mass ratio, kappa_A,
# flapping angular frequency 2 pi kappa_f, phase.
FLYER_COLUMNS = {name: i for i, name in enumerate(("inv_mass", "amplitude", "omega", "phase"))}

# Paper's "gap slightly above zero" (Sec. V.A), as a spacing S = g f / U.
DEFAULT_COLLISION_SPACING = 0.01
DEFAULT_SEPARATION_SPACING = 4.0
# The buffer covers the longest delay this much over its steady estimate,
# because the speed (hence the delay) oscillates within a period.
HISTORY_MARGIN = 1.15
HISTORY_EXTRA_KNOTS = 8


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
    flyer: np.ndarray           # (E, N, 4)
    forcing: np.ndarray         # (E, K, 6): kind, flyer (0-based), 4 parameters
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

    @property
    def speed_scale(self) -> np.ndarray:
        return self.length_scale / self.time_scale

    def memory_bytes(self) -> int:
        """Device memory of state, history and bookkeeping (outputs excluded).

        Per flyer: 48 B per history knot (X, U, theta, rate, cos and sin of
        theta), plus state (24), Adams-Bashforth
        accelerations (24, and 48 more for ABM6), root bookkeeping (8),
        parameters (32), window sums (88).
        """
        flyers = self.n_formations * self.n_flyers
        per_flyer = 176 + (48 if self.method == "abm6" else 0)
        return flyers * (48 * self.history_length + per_flyer) + self.form.nbytes + self.forcing.nbytes


def _fail(name, value, allowed):
    raise ValueError(f"{name}={_show(value)} is not allowed: {allowed}")


def _show(value):
    if isinstance(value, np.ndarray) and value.size > 4:
        return f"<array of shape {value.shape}>"
    if isinstance(value, np.ndarray):
        return np.array2string(value, separator=", ")
    return repr(value)


def _as_float_array(name, value):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, value, "it must be a number or an array of numbers")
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


def build_problem(kw: dict) -> Problem:
    """Validate ``simulate()``'s keywords and return the dimensionless problem."""
    kw = dict(kw)
    config = dict(kw)

    def take(name):
        return kw.pop(name, DEFAULTS[name])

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

    n = take("n_flyers")
    if isinstance(n, bool) or not isinstance(n, Integral) or n < 1:
        _fail("n_flyers", n, "it must be an integer >= 1")
    n = int(n)

    t_end = float(_check_values("t_end", _as_float_array("t_end", take("t_end")), positive=True))
    dt = float(_check_values("dt", _as_float_array("dt", take("dt")), positive=True))
    ratio = t_end / dt
    n_steps = int(round(ratio))
    if n_steps < 1 or abs(ratio - n_steps) > 1e-9 * max(1.0, ratio):
        _fail("t_end", t_end, f"it must be a whole multiple of dt={dt!r}")
    save_stride = _stride("save_every", take("save_every"), dt, t_end)
    stats_stride = _stride("stats_every", take("stats_every"), dt, t_end)

    shapes = _Shapes()
    c_t = _formation_arg("c_t", take("c_t"), shapes, positive=True)
    c_d = _formation_arg("c_d", take("c_d"), shapes, positive=True)
    tau = _formation_arg("tau", take("tau"), shapes, positive=True, allow_inf=True)
    phase = _flyer_arg("phase", take("phase"), n, shapes)

    if units == "dimensionless":
        m_star = _formation_arg("m_star", take("m_star"), shapes, positive=True)
        re_f = _formation_arg("re_f", take("re_f"), shapes, positive=True)
        a_star = _formation_arg("a_star", take("a_star"), shapes, positive=True)
        kappa_a = _flyer_arg("amplitude_ratio", take("amplitude_ratio"), n, shapes, positive=True)
        kappa_f = _flyer_arg("frequency_ratio", take("frequency_ratio"), n, shapes, positive=True)
        mass_ratio = _flyer_arg("mass_ratio", take("mass_ratio"), n, shapes, positive=True)
    else:
        rho = _formation_arg("rho", take("rho"), shapes, positive=True)
        mu = _formation_arg("mu", take("mu"), shapes, positive=True)
        chord = _formation_arg("chord", take("chord"), shapes, positive=True)
        span = _formation_arg("span", take("span"), shapes, positive=True)
        for name in ("mass", "amplitude", "frequency"):
            if kw.get(name) is None:
                raise ValueError(f"{name} is required with units='cgs' ({'g' if name == 'mass' else 'cm, peak-to-peak' if name == 'amplitude' else 'Hz'})")
        mass = _flyer_arg("mass", kw.pop("mass"), n, shapes, positive=True)
        amplitude = _flyer_arg("amplitude", kw.pop("amplitude"), n, shapes, positive=True)
        frequency = _flyer_arg("frequency", kw.pop("frequency"), n, shapes, positive=True)

    length_arg = take("length")
    if geometry == "cyclic":
        if length_arg is None:
            raise ValueError("length is required with geometry='cyclic' (the domain's circumference)")
        length = _formation_arg("length", length_arg, shapes, positive=True)
    elif length_arg is not None:
        _fail("length", length_arg, "it is only used with geometry='cyclic'; leave it None for 'open'")

    spacing_arg = take("spacing")
    spacing = _bond_arg("spacing", spacing_arg, n, shapes, positive=True)

    speed_arg = take("speed")
    speed = None if speed_arg is None else _formation_arg("speed", speed_arg, shapes, positive=True)

    coll_arg = take("collision_spacing")
    gap_in_chords = isinstance(coll_arg, str)
    if gap_in_chords:
        if coll_arg != "chord":
            _fail("collision_spacing", coll_arg, "a spacing >= 0 or the string 'chord' (gap below one chord)")
        coll_spacing = np.asarray(0.0)
    else:
        coll_spacing = _formation_arg("collision_spacing", coll_arg, shapes, nonnegative=True)
    sep_spacing = _formation_arg("separation_spacing", take("separation_spacing"),
                                 shapes, positive=True, allow_inf=True)
    dwell_arg = take("separation_dwell")
    dwell = None if dwell_arg is None else _formation_arg("separation_dwell", dwell_arg, shapes, nonnegative=True)
    stall_arg = take("stall_speed")
    stall = _formation_arg("stall_speed", stall_arg, shapes, allow_inf=True)
    if np.any(stall == np.inf):
        _fail("stall_speed", stall_arg, "it must be finite or -inf (never stall)")

    forcing = take("forcing")
    if not isinstance(forcing, (list, tuple)):
        forcing = (forcing,)
    forcing_terms = []
    for i, term in enumerate(forcing):
        if not isinstance(term, FORCING_KINDS):
            _fail(f"forcing[{i}]", term, "use fl.DC, fl.AC or fl.Impulse")
        args = forcing_arrays(term)
        for name, arr in args.items():
            label = f"forcing[{i}].{name}"
            if arr.ndim > 1:
                _fail(label, arr, "a scalar or an (E,) array")
            _check_values(label, arr)
            if arr.ndim == 1:
                shapes.claim(label, arr.shape[0])
        flyer_idx = args["flyer"]
        if np.any(flyer_idx != np.round(flyer_idx)) or np.any(flyer_idx < 1) or np.any(flyer_idx > n):
            _fail(f"forcing[{i}].flyer", term.flyer, f"flyers are numbered 1..{n}")
        if term.kind == KIND_IMPULSE:
            _check_values(f"forcing[{i}].duration", args["duration"], positive=True)
            _check_values(f"forcing[{i}].sigma", args["sigma"], positive=True)
            if np.any(args["duration"] < 2 * dt):
                _fail(f"forcing[{i}].duration", term.duration,
                      f"it must be at least 2 dt = {2 * dt!r}, or the kick falls between steps")
        if term.kind == KIND_AC:
            _check_values(f"forcing[{i}].frequency", args["frequency"], nonnegative=True)
        forcing_terms.append((term, args))

    control_arg = take("control")
    if not isinstance(control_arg, (list, tuple)) or len(control_arg) > 4:
        _fail("control", control_arg, "a tuple of at most four formation arguments (scalars or (E,) arrays)")
    controls = [_formation_arg(f"control[{i}]", c, shapes) for i, c in enumerate(control_arg)]
    reaction = _formation_arg("reaction_delay", take("reaction_delay"), shapes, nonnegative=True)
    history_arg = take("history")
    progress = take("progress")
    sensing_window = float(getattr(take("physics"), "sensing_window", 0.0) or 0.0)
    if kw:
        name = sorted(kw)[0]
        allowed = sorted(set(_KNOWN) - set(foreign))
        raise ValueError(f"{name}={_show(kw[name])} is not a parameter of simulate(); known names: {', '.join(allowed)}")
    del progress

    e = shapes.size
    fe = lambda a: _to_ensemble(a, e)  # noqa: E731
    ff = lambda a: _to_flyers(a, e, n)  # noqa: E731

    # --- unit systems -> dimensionless groups and per-flyer ratios ---------------
    if units == "dimensionless":
        m_star_e, re_f_e, a_star_e = fe(m_star), fe(re_f), fe(a_star)
        kA, kf, mr = ff(kappa_a), ff(kappa_f), ff(mass_ratio)
        time_scale = np.ones(e)
        length_scale = np.ones(e)
        tau_dimless = fe(tau)
    else:
        rho_e, mu_e, c_e, s_e = fe(rho), fe(mu), fe(chord), fe(span)
        M, A, F = ff(mass), ff(amplitude), ff(frequency)
        A1, f1, M1 = A[:, 0], F[:, 0], M[:, 0]
        m_star_e = M1 / (rho_e * c_e**2 * s_e)
        re_f_e = rho_e * A1 * f1 * c_e / mu_e
        a_star_e = A1 / c_e
        kA, kf, mr = A / A1[:, None], F / f1[:, None], M / M1[:, None]
        time_scale = 1.0 / f1
        length_scale = A1.copy()
        tau_dimless = fe(tau) * f1
    c_t_e, c_d_e = fe(c_t), fe(c_d)
    speed_scale = length_scale / time_scale

    thrust = c_t_e * math.pi**2 * a_star_e / (2.0 * m_star_e)
    drag = c_d_e * a_star_e / (2.0 * m_star_e * np.sqrt(re_f_e))
    # Isolated leader's equilibrium speed (paper Eq. Ueqm): a <V^2> = b U^{3/2}.
    u_star = (thrust * (kA[:, 0] * kf[:, 0]) ** 2 / (2.0 * drag)) ** (2.0 / 3.0)
    u0 = u_star if speed is None else fe(speed) / speed_scale

    # --- initial lattice ------------------------------------------------------
    gaps_s = _to_flyers(spacing, e, max(n - 1, 1))[:, : n - 1]
    # S0 is in units of the upstream wavelength U0 / f_{n-1}.
    gaps = gaps_s * u0[:, None] / kf[:, : n - 1] if n > 1 else np.zeros((e, 0))
    x0 = np.zeros((e, n))
    if n > 1:
        x0[:, 1:] = -np.cumsum(gaps, axis=1)
    omega = 2.0 * math.pi * kf
    phi = ff(phase)
    theta0 = -phi

    if geometry == "cyclic":
        length_d = fe(length) / length_scale
        extent = -x0[:, -1]
        bad = length_d <= extent
        if np.any(bad):
            i = int(np.argmax(bad))
            _fail("length", length_arg, f"the cyclic domain must be longer than the formation "
                  f"(formation {i} spans {extent[i] * length_scale[i]:.6g} in the call's length unit)")
    else:
        length_d = np.zeros(e)

    # --- events -----------------------------------------------------------------
    coll_gap = (1.0 / a_star_e) if gap_in_chords else np.zeros(e)  # one chord, in units of A_1
    sep_e = fe(sep_spacing)
    coll_e = fe(coll_spacing)
    if np.any(sep_e <= coll_e):
        _fail("separation_spacing", sep_spacing, "it must exceed collision_spacing")
    if dwell is None:
        dwell_e = _bond_period(m_star_e, re_f_e, a_star_e, c_t_e, c_d_e, tau_dimless)
    else:
        dwell_e = fe(dwell) / time_scale
    stall_e = fe(stall) / speed_scale  # -inf stays -inf: never stall

    dt_e = dt / time_scale
    form = np.zeros((e, len(FORMATION_COLUMNS)))
    form[:, FORMATION_COLUMNS["dt"]] = dt_e
    form[:, FORMATION_COLUMNS["thrust"]] = thrust
    form[:, FORMATION_COLUMNS["drag"]] = drag
    form[:, FORMATION_COLUMNS["inv_tau"]] = np.where(np.isinf(tau_dimless), 0.0, 1.0 / tau_dimless)
    form[:, FORMATION_COLUMNS["length"]] = length_d
    form[:, FORMATION_COLUMNS["cyclic"]] = 1.0 if geometry == "cyclic" else 0.0
    form[:, FORMATION_COLUMNS["collision_spacing"]] = coll_e
    form[:, FORMATION_COLUMNS["collision_gap"]] = coll_gap
    form[:, FORMATION_COLUMNS["separation_spacing"]] = sep_e
    form[:, FORMATION_COLUMNS["separation_dwell"]] = dwell_e
    form[:, FORMATION_COLUMNS["stall_speed"]] = stall_e
    form[:, FORMATION_COLUMNS["reference_speed"]] = u0   # event spacings use the initial wavelength

    flyer = np.zeros((e, n, 4))
    flyer[..., FLYER_COLUMNS["inv_mass"]] = 1.0 / mr
    flyer[..., FLYER_COLUMNS["amplitude"]] = kA
    flyer[..., FLYER_COLUMNS["omega"]] = omega
    flyer[..., FLYER_COLUMNS["phase"]] = phi

    table = _forcing_table(forcing_terms, e, time_scale)
    control = np.zeros((e, 4))
    for i, c in enumerate(controls):
        control[:, i] = fe(c)
    reaction_steps = fe(reaction) / dt
    if np.any(np.abs(reaction_steps - np.round(reaction_steps)) > 1e-9 * np.maximum(1.0, reaction_steps)):
        _fail("reaction_delay", reaction, f"it must be a whole multiple of dt={dt!r}")
    form[:, FORMATION_COLUMNS["reaction_steps"]] = np.round(reaction_steps)
    # A controller's averaging window (a Physics attribute, in leader periods): whole steps, at least one.
    form[:, FORMATION_COLUMNS["window_steps"]] = np.maximum(1.0, np.round(sensing_window / dt_e)) if sensing_window > 0 else 0.0

    # --- history length: the longest delay the buffer must hold ----------------
    upstream_kf = kf[:, : n - 1] if n > 1 else np.ones((e, 1))
    # Separation is judged on the upstream flyer's mean speed over its last period.
    period_knots = int(np.max(np.round(1.0 / (upstream_kf * dt_e[:, None])))) + 1
    if history_arg is not None:
        hist = _check_values("history", _as_float_array("history", history_arg), positive=True)
        if hist.ndim != 0:
            _fail("history", history_arg, "a single duration in the call's time unit")
        max_delay = float(hist) / time_scale
        if geometry == "open" and n > 1:
            # Shorter than the threshold's delay, the buffer would end bonds
            # before any physical criterion could.
            need = np.max(sep_e[:, None] / upstream_kf, axis=1) * time_scale
            need = need[np.isfinite(need)]     # an infinite threshold never separates
            if np.any(hist < need):
                _fail("history", history_arg, f"it must cover the delay at separation_spacing, at least "
                      f"{float(np.max(need)):.6g} in the call's time unit (or leave it None)")
    elif geometry == "open" and n > 1 and np.any(np.isinf(sep_e)):
        _fail("history", history_arg, "give it (a duration in the call's time unit) when separation_spacing is inf")
    elif geometry == "cyclic":
        # A lap at a quarter of the initial speed: the ring's delays are C / U.
        max_delay = 4.0 * length_d / u0
    else:
        s_max = np.maximum(sep_e[:, None], gaps_s if n > 1 else 0.0)
        max_delay = np.max(s_max / upstream_kf, axis=1)
    steps_needed = np.max(np.asarray(max_delay) / dt_e) if n > 1 or geometry == "cyclic" else 1.0
    # A controller senses (and may look for the wake felt) reaction_delay back.
    history_length = max(int(math.ceil(HISTORY_MARGIN * steps_needed)), period_knots) + HISTORY_EXTRA_KNOTS \
        + int((form[:, FORMATION_COLUMNS["reaction_steps"]] + form[:, FORMATION_COLUMNS["window_steps"]]).max())

    problem = Problem(
        n_formations=e, n_flyers=n, n_steps=n_steps, save_stride=save_stride,
        stats_stride=stats_stride, history_length=history_length, form=form, flyer=flyer,
        forcing=table, control=control, x0=x0, u0=np.broadcast_to(u0[:, None], (e, n)).copy(), theta0=theta0,
        time_scale=time_scale, length_scale=length_scale, dt=dt, units=units, geometry=geometry,
        truncate=(on_collision == "truncate"), method=method, config=config,
    )
    problem.per_formation = {
        "m_star": m_star_e, "re_f": re_f_e, "a_star": a_star_e, "c_t": c_t_e, "c_d": c_d_e,
        "tau": fe(tau), "amplitude_ratio": kA, "frequency_ratio": kf, "mass_ratio": mr, "phase": phi,
        "speed": u0 * speed_scale, "spacing": gaps_s, "length": length_d * length_scale,
        "collision_spacing": coll_e, "separation_spacing": sep_e, "separation_dwell": dwell_e * time_scale,
    }
    _check_memory(problem)
    return problem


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


def _forcing_table(terms, e, time_scale):
    """(E, K, 6) rows: kind, flyer (0-based), and four kind-specific numbers.

    DC: force, t_on.  AC: amplitude, angular frequency, phase, t_on.
    Impulse: peak coefficient, t0, half duration, 1 / (2 sigma^2).
    Times are converted to periods; an impulse's magnitude (force x time) too.
    """
    table = np.zeros((e, max(len(terms), 1), 6))
    for k, (term, args) in enumerate(terms):
        b = {name: np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (e,)).astype(float)
             for name, arr in args.items()}
        table[:, k, 0] = term.kind
        table[:, k, 1] = b["flyer"] - 1
        if term.kind == KIND_DC:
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


def _check_memory(problem):
    need = problem.memory_bytes()
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * have:
        raise ValueError(
            f"the ensemble needs {need / 2**30:.1f} GiB of history buffers "
            f"({problem.history_length} knots x 48 B per flyer) but the machine has {have / 2**30:.1f} GiB: "
            "lower separation_spacing, raise dt, or split the ensemble")


# ----------------------------------------------------------------- the parameter table
#
# The one list of simulate()'s keywords: its signature (checked by the tests),
# its docstring, the config checker's key lists, the sweep's flyer defaults
# and the README's table are all read from here.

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
    _P("forcing", (), "forcing", "sequence of fl.DC, fl.AC, fl.Impulse", "F0 = rho C_T c s (pi A f)^2 / 2",
       "external forces; positive pushes forward; flyers 1-based", "forcing"),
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
    """The README's table of ``simulate`` keywords (between its markers)."""
    rows = ["| group | keyword | default | units | shape | meaning |", "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        doc = p.doc.replace("|", "/")
        rows.append(f"| {p.group} | `{p.name}` | `{_show_default(p.default)}` | {p.units} | {p.shape} | {doc} |")
    return "\n".join(rows)
