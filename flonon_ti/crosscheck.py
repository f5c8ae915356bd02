"""Independent reference solver for in-line flying formations, built on JiTCDDE.

This module exists to cross-check the package's own (Taichi/RK4) solver.  It is
written directly from the model equations of the paper (Sec. II) and shares no
code with the rest of :mod:`flonon_ti`.  It keeps the paper's formulation: the
delay time ``t_n`` is an extra state variable obeying

    dt_n/dt = U_n(t) / U_{n-1}(t_n(t)),

a differential equation with a *state-dependent* delay, which JiTCDDE integrates
with the Bogacki-Shampine 3(2) pair and cubic-Hermite dense output
(Shampine-Thompson method).

The dimensional (cgs) and the dimensionless equations share one algebraic form,

    dX_n/dt = U_n
    dU_n/dt = (1/M_n) { K_T [V_n(t) - V_u(t_n) e^{-(t-t_n)/tau}]^2
                        - K_D |U_n|^{1/2} U_n + K_F F_n(t) }
    dt_n/dt = U_n(t) / U_u(t_n)

with ``u`` the upstream neighbour and ``V_n(t) = w_n cos(2 pi f_n t - phi_n)``.
Only the coefficients differ and they are computed separately for each unit
system from its own definitions (cgs: ``K_T = rho C_T c s / 2``,
``K_D = C_D s sqrt(rho mu c) / 2``, ``w_n = pi A_n f_n``, ``K_F = F0``;
dimensionless: ``K_T = a = C_T pi^2 A*/(2 M*)``,
``K_D = b = C_D A* / (2 M* sqrt(Re_f))``, ``w_n = kA_n kf_n``, ``K_F = a``), so a
cgs call integrates the dimensional equations in cgs variables and checks the
package's unit conversion independently.  Because the form is shared, one
compiled module serves both unit systems.

Compilation: one C module per structure (N, geometry, finite/infinite tau,
forcing kinds and targets); every number is a JiTCDDE control parameter, so
new parameter values never recompile.  Modules are kept for the process; if
the environment variable ``FLONON_TI_JITCDDE_CACHE`` names a directory, they
are also stored there (named by a hash of the equations) and loaded through
``module_location`` by later processes.  OpenMP (``compile_C(omp=True)``) is
not used: one right-hand side costs far less than a thread start, and the
step loop runs in Python anyway.

jitcdde is a test-only dependency and is imported lazily.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import time as _time
import warnings

import numpy as np

__all__ = ["jitcdde_solve"]

# Compiled integrators, one per model structure, reused for the whole process.
# key -> (jitcdde instance, list of control-parameter names, compile seconds)
_MODELS: dict = {}

_DIMLESS_KEYS = ("m_star", "re_f", "a_star", "amplitude_ratio",
                 "frequency_ratio", "phase", "mass_ratio")
_CGS_KEYS = ("rho", "mu", "chord", "span", "mass", "amplitude", "frequency",
             "phase")
_FORCING_KINDS = ("DC", "AC", "IMPULSE")


# ---------------------------------------------------------------------------
# input handling
# ---------------------------------------------------------------------------

def _per_flyer(value, n, name, default=None):
    """Broadcast a scalar or length-``n`` sequence to a float array of shape (n,)."""
    if value is None:
        if default is None:
            raise TypeError(f"missing required argument {name!r}")
        value = default
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have length {n}, "
                         f"got shape {arr.shape}")
    return arr.copy()


def _scalar(value, name):
    if value is None:
        raise TypeError(f"missing required argument {name!r}")
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 0:
        raise ValueError(f"{name} must be a scalar")
    return float(arr)


def _coefficients(n, units, c_t, c_d, system):
    """Coefficients of the shared equation form, in the call's units.

    Returns a dict with scalars ``kT``, ``kD``, ``kF`` and per-flyer arrays
    ``w`` (flapping-speed amplitude), ``freq``, ``phase``, ``inv_m``; plus
    ``period`` (the leader's flapping period in the call's time unit).
    """
    if units == "dimensionless":
        allowed, required = _DIMLESS_KEYS, ("m_star", "re_f", "a_star")
    elif units == "cgs":
        allowed = _CGS_KEYS
        required = ("rho", "mu", "chord", "span", "mass", "amplitude",
                    "frequency")
    else:
        raise ValueError(f"units must be 'dimensionless' or 'cgs', got {units!r}")
    unknown = set(system) - set(allowed)
    if unknown:
        raise TypeError(f"unexpected arguments for units={units!r}: "
                        f"{sorted(unknown)}")
    for key in required:
        if system.get(key) is None:
            raise TypeError(f"missing required argument {key!r} for units={units!r}")

    phase = _per_flyer(system.get("phase"), n, "phase", 0.0)
    if units == "dimensionless":
        m_star = _scalar(system["m_star"], "m_star")
        re_f = _scalar(system["re_f"], "re_f")
        a_star = _scalar(system["a_star"], "a_star")
        k_a = _per_flyer(system.get("amplitude_ratio"), n, "amplitude_ratio", 1.0)
        k_f = _per_flyer(system.get("frequency_ratio"), n, "frequency_ratio", 1.0)
        m = _per_flyer(system.get("mass_ratio"), n, "mass_ratio", 1.0)
        a = c_t * math.pi ** 2 * a_star / (2.0 * m_star)          # thrust group
        b = c_d * a_star / (2.0 * m_star * math.sqrt(re_f))        # drag group
        # time unit = one leader period, so the leader's period is 1/kf_1
        return dict(kT=a, kD=b, kF=a, w=k_a * k_f, freq=k_f, phase=phase,
                    inv_m=1.0 / m, period=1.0 / k_f[0])
    rho = _scalar(system["rho"], "rho")
    mu = _scalar(system["mu"], "mu")
    chord = _scalar(system["chord"], "chord")
    span = _scalar(system["span"], "span")
    mass = _per_flyer(system["mass"], n, "mass")
    amp = _per_flyer(system["amplitude"], n, "amplitude")
    freq = _per_flyer(system["frequency"], n, "frequency")
    k_t = rho * c_t * chord * span / 2.0                           # thrust, Eq. (UndotDimensional)
    k_d = c_d * span * math.sqrt(rho * mu * chord) / 2.0           # Blasius drag
    w = math.pi * amp * freq                                       # V_n amplitude
    f0 = k_t * w[0] ** 2                                           # F0 = rho C_T c s (pi A_1 f_1)^2 / 2
    return dict(kT=k_t, kD=k_d, kF=f0, w=w, freq=freq, phase=phase,
                inv_m=1.0 / mass, period=1.0 / freq[0])


def _parse_forcing(forcing, n):
    """Normalise the forcing specification.

    Returns a list of dicts sorted by (flyer, kind) with keys ``kind``,
    ``flyer`` (0-based), ``amp`` (prefactor in units of F0), ``omega``,
    ``phase``, ``t0``, ``hs`` (1/(2 sigma^2)), ``on`` and ``off`` (gate times).
    """
    if isinstance(forcing, dict):
        forcing = (forcing,)
    terms = []
    for spec in forcing:
        spec = dict(spec)
        kind = str(spec.pop("kind")).upper()
        if kind not in _FORCING_KINDS:
            raise ValueError(f"unknown forcing kind {kind!r}")
        flyer = int(spec.pop("flyer"))
        if not 1 <= flyer <= n:
            raise ValueError(f"forcing flyer {flyer} outside 1..{n}")
        term = dict(kind=kind, flyer=flyer - 1, amp=0.0, omega=0.0, phase=0.0,
                    t0=0.0, hs=0.0, on=-math.inf, off=math.inf)
        if kind == "DC":
            term["amp"] = float(spec.pop("force"))
            term["on"] = float(spec.pop("t_on", 0.0))
        elif kind == "AC":
            term["amp"] = float(spec.pop("amplitude"))
            term["omega"] = 2.0 * math.pi * float(spec.pop("frequency"))
            term["phase"] = float(spec.pop("phase", 0.0))
            term["on"] = float(spec.pop("t_on", 0.0))
        else:
            # truncated Gaussian: F1 / sqrt(2 pi sigma^2) e^{-(t-t0)^2/(2 sigma^2)}
            # / (Phi(delta/2sigma) - Phi(-delta/2sigma)) on |t - t0| <= delta/2
            f1 = float(spec.pop("magnitude"))
            t0 = float(spec.pop("t0"))
            delta = float(spec.pop("duration"))
            sigma = float(spec.pop("sigma"))
            if sigma <= 0 or delta <= 0:
                raise ValueError("impulse sigma and duration must be positive")
            mass = math.erf(delta / (2.0 * sigma * math.sqrt(2.0)))  # Phi(x)-Phi(-x)
            term["amp"] = f1 / (math.sqrt(2.0 * math.pi) * sigma * mass)
            term["t0"] = t0
            term["hs"] = 1.0 / (2.0 * sigma ** 2)
            term["on"] = t0 - delta / 2.0
            term["off"] = t0 + delta / 2.0
        if spec:
            raise TypeError(f"unexpected keys in {kind} forcing: {sorted(spec)}")
        terms.append(term)
    terms.sort(key=lambda term: (term["flyer"], term["kind"]))
    return terms


# ---------------------------------------------------------------------------
# model construction (symbolic, compiled once per structure)
# ---------------------------------------------------------------------------

def _layout(n, cyclic):
    """State indices: X_1..X_N, U_1..U_N, then one t_n per flyer that sees a wake.

    Returns ``(size, tn_index)`` where ``tn_index[k]`` is the state index of
    t_{k+1} or None (open leader).
    """
    followers = range(n) if cyclic else range(1, n)
    tn_index = [None] * n
    for j, k in enumerate(followers):
        tn_index[k] = 2 * n + j
    return 2 * n + len(followers), tn_index


def _build_model(key):
    """Generate the symbolic right-hand side for one structure and compile it."""
    import symengine
    from jitcdde import jitcdde, t, y

    n, cyclic, finite_tau, fsig = key
    size, tn_index = _layout(n, cyclic)

    def par(name):
        return symengine.Symbol(name)

    names = ["kT", "kD", "kF"] + (["inv_tau"] if finite_tau else [])
    for k in range(n):
        names += [f"w_{k}", f"om_{k}", f"ph_{k}", f"im_{k}"]
    for j, (kind, _) in enumerate(fsig):
        names += [f"gate_{j}", f"famp_{j}"]
        if kind == "AC":
            names += [f"fom_{j}", f"fph_{j}"]
        elif kind == "IMPULSE":
            names += [f"ft0_{j}", f"fhs_{j}"]
    p = {name: par(name) for name in names}

    def flap(k, time):
        # V_k(time) in the call's units (dimensionless: divided by pi A_1 f_1)
        return p[f"w_{k}"] * symengine.cos(p[f"om_{k}"] * time - p[f"ph_{k}"])

    force = [symengine.Integer(0)] * n
    for j, (kind, k) in enumerate(fsig):
        if kind == "DC":
            shape = symengine.Integer(1)
        elif kind == "AC":
            shape = symengine.sin(p[f"fom_{j}"] * t - p[f"fph_{j}"])
        else:
            shape = symengine.exp(-p[f"fhs_{j}"] * (t - p[f"ft0_{j}"]) ** 2)
        # the gate (0 or 1) is switched between integration segments
        force[k] = force[k] + p[f"gate_{j}"] * p[f"famp_{j}"] * shape

    rhs = [None] * size
    for k in range(n):
        rhs[k] = y(n + k)
        u_k = y(n + k)
        bracket = flap(k, t)
        if tn_index[k] is not None:
            up = (k - 1) % n                  # cyclic leader: flyer N, one lap ahead
            t_k = y(tn_index[k])
            wake = flap(up, t_k)
            if finite_tau:
                wake = wake * symengine.exp(-(t - t_k) * p["inv_tau"])
            bracket = bracket - wake
            # X_up(t_k) (+C) = X_k(t)  =>  dt_k/dt = U_k(t) / U_up(t_k): state-dependent delay
            rhs[tn_index[k]] = u_k / y(n + up, t_k)
        rhs[n + k] = p[f"im_{k}"] * (
            p["kT"] * bracket ** 2
            - p["kD"] * symengine.sqrt(symengine.Abs(u_k)) * u_k
            + p["kF"] * force[k])

    control_pars = [p[name] for name in names]
    kwargs = dict(n=size, control_pars=control_pars, verbose=False,
                  max_delay=1.0)   # real max_delay is set per run

    cache_dir = os.environ.get("FLONON_TI_JITCDDE_CACHE")
    start = _time.perf_counter()
    with warnings.catch_warnings():
        # an open single flyer has no delay term at all; jitcdde warns about it
        warnings.simplefilter("ignore")
        if cache_dir:
            import jitcdde as _jd
            tag = hashlib.sha1(
                (repr(key) + repr(rhs) + repr(names) + _jd.__version__)
                .encode()).hexdigest()[:16]
            path = os.path.join(cache_dir, f"flonon_xc_{tag}.so")
            if os.path.isfile(path):
                dde = jitcdde(rhs, module_location=path, **kwargs)
            else:
                dde = jitcdde(rhs, **kwargs)
                dde.compile_C(simplify=False, do_cse=False,
                              modulename=f"flonon_xc_{tag}")
                # save_compiled() would recompile (with default simplification),
                # so copy the loaded extension; the file name fixes the module name
                os.makedirs(cache_dir, exist_ok=True)
                scratch = f"{path}.{os.getpid()}.tmp"
                shutil.copy(dde.jitced.__file__, scratch)
                os.replace(scratch, path)
        else:
            dde = jitcdde(rhs, **kwargs)
            dde.compile_C(simplify=False, do_cse=False)
    return dde, names, _time.perf_counter() - start


def _get_model(key):
    if key not in _MODELS:
        _MODELS[key] = _build_model(key)
        return _MODELS[key], True
    return _MODELS[key], False


# ---------------------------------------------------------------------------
# integration
# ---------------------------------------------------------------------------

def _check_order(core, tn_index):
    """Raise if some flyer caught up with its upstream neighbour (t_n >= t)."""
    state = core.get_current_state()
    now = core.get_t()
    for k, idx in enumerate(tn_index):
        if idx is not None and not state[idx] < now:
            raise RuntimeError(
                f"flyer {k + 1} reached its upstream neighbour at t = {now:.6g} "
                "(t_n >= t); the wake model is undefined beyond a collision")


def _advance(dde, target, stop, eps, tn_index, tiny_step):
    """Step adaptively until ``dde.t >= target`` without ever stepping past ``stop``.

    This is ``jitcdde.integrate``'s loop with the step clamped at ``stop`` (a
    forcing switch), so that the switch falls exactly on a step boundary; the
    last two steps before ``stop`` share the remainder so that neither is tiny.
    A collapsing step size usually means a collision; then the order is checked.

    Returns the length of the last accepted step, or None if none was taken.
    """
    core = dde.DDE
    last = None
    while core.get_t() < target - eps:
        rest = stop - core.get_t()
        if rest <= eps:
            break
        h = dde.dt
        if rest <= h:
            h = rest
        elif rest < 2.0 * h:
            h = 0.5 * rest
        if dde.try_single_step(h):
            core.accept_step()
            last = h
        if dde.dt < tiny_step:
            _check_order(core, tn_index)
    return last


def jitcdde_solve(n_flyers, times, *, units="dimensionless", geometry="open",
                  length=None, spacing=1.25, speed=None, tau=float("inf"),
                  c_t=1.0, c_d=10.0, forcing=(), atol=1e-10, rtol=1e-10,
                  max_step=None, diagnostics=False, **system):
    """Integrate the follower-wake model with JiTCDDE (reference solution).

    Parameters
    ----------
    n_flyers : int
        Number of flyers N (flyer 1 is the leader, at the front).
    times : array_like, shape (nt,)
        Non-decreasing output times >= 0, in leader periods
        (``units="dimensionless"``) or seconds (``units="cgs"``).
    units : {"dimensionless", "cgs"}
        Unit system of all inputs and outputs.  Dimensionless: t~ = f_1 t,
        X~ = X/A_1, U~ = U/(A_1 f_1).
    geometry : {"open", "cyclic"}
        Open: the leader flies in quiescent fluid.  Cyclic: domain of length
        ``length``; the leader meets flyer N's wake one lap ahead
        (X_N(t_1) + C = X_1(t); for N = 1 its own wake).
    length : float, optional
        Cyclic domain length C (in A_1, or cm).  Required for ``"cyclic"``.
    spacing : float or array_like, shape (N-1,)
        Initial spacings S0_n, n = 2..N, in units of the upstream wavelength
        U0/f_{n-1}: g_n = S0_n U0 / f_{n-1}.
    speed : float, optional
        Initial (and past) speed U0 of every flyer.  Default: the leader's
        isolated equilibrium speed U* (where K_D U*^{3/2} = K_T <V_1^2>).
    tau : float
        Wake decay time (leader periods, or s); ``inf`` disables decay.
    c_t, c_d : float
        Thrust and skin-friction coefficients.
    forcing : sequence of dict
        External forces, each a dict with ``"kind"`` and 1-based ``"flyer"``,
        magnitudes in units of F0 = rho C_T c s (pi A_1 f_1)^2 / 2 (positive
        pushes towards +x), times and frequencies in the call's units:

        * ``{"kind": "DC", "flyer", "force", "t_on"=0}``: F for t >= t_on;
        * ``{"kind": "AC", "flyer", "amplitude", "frequency", "phase"=0,
          "t_on"=0}``: amplitude sin(2 pi frequency t - phase) for t >= t_on;
        * ``{"kind": "Impulse", "flyer", "magnitude", "t0", "duration",
          "sigma"}``: truncated Gaussian of total impulse ``magnitude``
          (F0 x time unit) on |t - t0| <= duration/2.

        Switches are not smoothed: the integration lands exactly on each
        switching time, the force is turned on or off there, and the
        resulting derivative discontinuity is treated like the initial one.
    atol, rtol : float
        JiTCDDE's per-component error tolerance atol + rtol |y| (call's units).
    max_step : float, optional
        Largest step (call's time unit); default 0.1 leader period.
    diagnostics : bool
        If True, also return ``"gap_residual"``: the violation of the
        implicit definition of t_n, X_up(t_n(t)) (+C) - X_n(t), shape (nt, N)
        (NaN for the open leader, or where that past was discarded).
    **system
        Dimensionless: ``m_star``, ``re_f``, ``a_star`` (scalars) and per-flyer
        ``amplitude_ratio`` (A_n/A_1), ``frequency_ratio`` (f_n/f_1),
        ``phase`` (rad), ``mass_ratio`` (M_n/M_1), each a scalar or shape (N,),
        defaults 1, 1, 0, 1.
        cgs: ``rho`` (g/cm^3), ``mu`` (g/(cm s)), ``chord``, ``span`` (cm)
        scalars, per-flyer ``mass`` (g), ``amplitude`` (peak-to-peak, cm),
        ``frequency`` (Hz), ``phase`` (rad, default 0).

    Returns
    -------
    dict
        ``"t"`` (nt,), ``"X"`` (nt, N) positions, ``"U"`` (nt, N) speeds,
        ``"tn"`` (nt, N) delay times t_n (NaN for the open leader), all in the
        call's units; ``"wall_time"`` integration seconds (compile excluded);
        ``"compile_time"`` seconds spent compiling the model (0.0 if it was
        cached in this process).

    Notes
    -----
    The past (t < 0) is steady cruise: X_n(t) = X_n(0) + U0 t, U_n = U0,
    t_n(t) = t - g_n/U0 (cyclic leader: gap C - (X_1(0) - X_N(0)); N = 1:
    gap C).  It is linear in t, so two Hermite anchors represent it exactly.
    At t = 0 the derivative of U jumps from 0 to its model value; this is
    handled with ``adjust_diff``, which makes the derivative at the last
    anchor consistent with the model by bending U over a tiny interval
    [-eps, 0] (eps = 1e-9 leader periods) of the past.  The followers read
    U_{n-1} in that interval only for a time ~eps, so the dent changes t_n
    by O(eps^2).  The kink of U_{n-1} at t_n = 0 that the followers meet
    later, and its descendants, sit at state-dependent times and are left to
    the adaptive step control (``step_on_discontinuities`` needs fixed delays).
    """
    n = int(n_flyers)
    cyclic = _check_geometry_and_times(n, geometry, times)
    times = np.asarray(times, dtype=float)
    co = _coefficients(n, units, float(c_t), float(c_d), system)
    tau = float(tau)
    if not tau > 0:
        raise ValueError("tau must be positive (or inf)")
    finite_tau = math.isfinite(tau) and (cyclic or n > 1)
    terms = _parse_forcing(forcing, n)
    past = _steady_past(n, co, spacing, speed, cyclic, length)

    (dde, names, compile_seconds), fresh = _get_model((n, cyclic, finite_tau,
                                                       tuple((term["kind"], term["flyer"]) for term in terms)))
    t_end = float(times[-1])
    values, switches = _parameter_values(n, co, tau if finite_tau else None, terms, t_end)
    # keep (almost) the whole history: delays may grow in transients and the
    # diagnostics read it; the bound only matters for very long runs
    period = co["period"]
    max_delay = max(min(t_end + past["t_past"], max(50.0 * past["max_delay0"], 200.0 * period)), past["t_past"])
    start = _time.perf_counter()
    out = _integrate(dde, names, values, switches, times, past, max_delay, period,
                     dict(atol=atol, rtol=rtol, max_step=0.1 * period if max_step is None else float(max_step)))
    wall = _time.perf_counter() - start
    result, residual = _outputs(dde, times, out, n, past["tn_index"], max_delay, diagnostics,
                                float(length) if cyclic else 0.0)
    result.update(wall_time=wall, compile_time=compile_seconds if fresh else 0.0)
    if diagnostics:
        result["gap_residual"] = residual
    return result


def _check_geometry_and_times(n, geometry, times):
    """Validate the call's size, geometry and output times; True for the cyclic geometry."""
    if n < 1:
        raise ValueError("n_flyers must be >= 1")
    if geometry not in ("open", "cyclic"):
        raise ValueError(f"geometry must be 'open' or 'cyclic', got {geometry!r}")
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise ValueError("times must be a non-empty 1-D array")
    if times[0] < 0 or np.any(np.diff(times) < 0):
        raise ValueError("times must be non-negative and non-decreasing")
    return geometry == "cyclic"


def _steady_past(n, co, spacing, speed, cyclic, length):
    """The past (t <= 0): steady cruise at U0 from the initial lattice.

    Returns a dict: ``points`` (two Hermite anchors (t, state, derivative),
    exact for this linear past), ``t_past`` (how far back they reach),
    ``max_delay0`` (the longest initial delay), ``size`` (the state's length)
    and ``tn_index`` (where each flyer's t_n sits in it, None for the open leader).
    """
    # initial speed: isolated leader balance K_T w_1^2 / 2 = K_D U^{3/2}
    if speed is None:
        if not co["kD"] > 0:
            raise ValueError("speed must be given when the drag coefficient is 0")
        u0 = (co["kT"] * co["w"][0] ** 2 / (2.0 * co["kD"])) ** (2.0 / 3.0)
    else:
        u0 = float(speed)
    if not u0 > 0:
        raise ValueError("initial speed must be positive")

    s0 = _per_flyer(spacing, n - 1, "spacing") if n > 1 else np.zeros(0)
    gaps = s0 * u0 / co["freq"][:-1]                # g_n = S0_n U0 / f_{n-1}
    x0 = -np.concatenate(([0.0], np.cumsum(gaps)))
    size, tn_index = _layout(n, cyclic)
    delay0 = np.full(n, np.nan)                     # t - t_n in the past
    delay0[1:] = gaps / u0
    if cyclic:
        if length is None:
            raise TypeError("geometry='cyclic' needs length")
        lead_gap = float(length) - (x0[0] - x0[-1])
        if not lead_gap > 0:
            raise ValueError("cyclic length too small for the initial spacings")
        delay0[0] = lead_gap / u0

    # linear in t, exact with two anchors; extra margin below -max delay
    max_delay0 = np.nanmax(delay0) if np.any(np.isfinite(delay0)) else co["period"]
    t_past = 1.5 * max_delay0 + co["period"]

    def past_state(tp):
        state = np.empty(size)
        state[:n] = x0 + u0 * tp
        state[n:2 * n] = u0
        for k, idx in enumerate(tn_index):
            if idx is not None:
                state[idx] = tp - delay0[k]
        return state

    past_diff = np.zeros(size)
    past_diff[:n] = u0
    for idx in tn_index:
        if idx is not None:
            past_diff[idx] = 1.0
    return {"points": [(tp, past_state(tp), past_diff) for tp in (-t_past, 0.0)], "t_past": t_past,
            "max_delay0": max_delay0, "tn_index": tn_index, "size": size}


def _parameter_values(n, co, tau, terms, t_end):
    """The model's control parameters by name, and the forcing switches (time, term, gate) before t_end.

    ``tau`` is None where the wake does not decay (the model has no inv_tau).
    """
    values = {"kT": co["kT"], "kD": co["kD"], "kF": co["kF"]}
    if tau is not None:
        values["inv_tau"] = 1.0 / tau
    for k in range(n):
        values[f"w_{k}"] = co["w"][k]
        values[f"om_{k}"] = 2.0 * math.pi * co["freq"][k]
        values[f"ph_{k}"] = co["phase"][k]
        values[f"im_{k}"] = co["inv_m"][k]
    switches = []                                   # (time, term index, gate)
    for j, term in enumerate(terms):
        on0 = term["on"] <= 0.0 < term["off"]
        values[f"gate_{j}"] = 1.0 if on0 else 0.0
        values[f"famp_{j}"] = term["amp"]
        if term["kind"] == "AC":
            values[f"fom_{j}"] = term["omega"]
            values[f"fph_{j}"] = term["phase"]
        elif term["kind"] == "IMPULSE":
            values[f"ft0_{j}"] = term["t0"]
            values[f"fhs_{j}"] = term["hs"]
        for when, gate in ((term["on"], 1.0), (term["off"], 0.0)):
            if 0.0 < when < t_end:
                switches.append((when, j, gate))
    switches.sort()
    return values, switches


def _integrate(dde, names, values, switches, times, past, max_delay, period, steps):
    """Integrate from the past to every output time, landing exactly on each forcing switch.

    ``steps``: atol, rtol, max_step.  Returns the states at ``times``, shape (nt, size).
    """
    t_end = float(times[-1])
    tn_index = past["tn_index"]
    eps_t = 1e-12 * period * max(1.0, t_end / period)
    eps_dent = 1e-9 * period
    tiny_step = 1e-7 * period
    dde.purge_past()
    dde.max_delay = max_delay
    dde.add_past_points(past["points"])
    dde.set_integration_parameters(first_step=1e-3 * period, min_step=1e-13 * period, **steps)
    dde.set_parameters([values[name] for name in names])
    dde.adjust_diff(shift_ratio=eps_dent / past["t_past"])

    out = np.empty((times.size, past["size"]))
    k_switch = 0
    last_step = eps_dent            # distance between the two newest anchors
    for i, target in enumerate(times):
        # apply every switch at or before this output time, landing on it exactly
        while k_switch < len(switches) and switches[k_switch][0] <= target:
            when = switches[k_switch][0]
            last_step = _advance(dde, when, when, eps_t, tn_index,
                                 tiny_step) or last_step
            while k_switch < len(switches) and switches[k_switch][0] == when:
                _, j, gate = switches[k_switch]
                values[f"gate_{j}"] = gate
                k_switch += 1
            # the force jumps: make the newest anchor's derivative consistent
            # again, bending the history over a tiny interval as at t = 0
            dde.set_parameters([values[name] for name in names])
            width = min(eps_dent, 1e-2 * last_step)
            dde.adjust_diff(shift_ratio=width / last_step)
            last_step = width
        stop = switches[k_switch][0] if k_switch < len(switches) else math.inf
        last_step = _advance(dde, target, stop, 0.0, tn_index,
                             tiny_step) or last_step
        _check_order(dde.DDE, tn_index)
        out[i] = dde.DDE.get_recent_state(target)
        dde.DDE.forget(dde.max_delay)
    return out


def _outputs(dde, times, out, n, tn_index, max_delay, diagnostics, shift):
    """The result dict from the states at ``times`` (t, X, U, tn), and the gap residual (or None).

    ``shift`` is the cyclic length C (0 for the open geometry).
    """
    tn = np.full((times.size, n), np.nan)
    for k, idx in enumerate(tn_index):
        if idx is not None:
            tn[:, k] = out[:, idx]
    lag = times[:, None] - tn
    if np.any(np.isfinite(lag)) and np.nanmax(lag) >= max_delay:
        raise RuntimeError("a delay exceeded the stored history; "
                           "the solution is invalid")

    result = {"t": times.copy(), "X": out[:, :n].copy(), "U": out[:, n:2 * n].copy(), "tn": tn}
    resid = None
    if diagnostics:
        spline = dde.get_state()
        t_first = spline[0][0]
        resid = np.full((times.size, n), np.nan)
        for k, idx in enumerate(tn_index):
            if idx is None:
                continue
            up = (k - 1) % n
            for i in range(times.size):
                if tn[i, k] >= t_first:
                    x_up = spline.get_state(tn[i, k])[up]
                    resid[i, k] = x_up + (shift if k == 0 else 0.0) - out[i, k]
    return result, resid
