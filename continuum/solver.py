"""Finite-volume solver of the continuum over the member label (see ``DERIVATION.md``).

Pieces, as in PyClaw: :class:`Grid` (the label domain and its ends), the state
(cell averages of the gap ``g``, the speed ``U`` and the position ``X``, plus the
wake history), the scheme (this module's stage functions) and the run loop
(:func:`solve`), which returns a :class:`ContinuumResult`.

Scheme
------
Label.  Cells of width ``dn`` carry averages ``g_i, U_i, X_i``.  The gap obeys the
conservation law ``d_t g + d_n Phi = 0`` whose flux ``Phi`` (the mean speed of a
member and its upstream neighbour) solves the label ODE ``d_n Phi = 2 (U - Phi)``
from the leader downstream.  The interface flux is that ODE integrated exactly
across each cell over a MUSCL (MC-limited) linear reconstruction of ``U``:

    Phi_{i+1/2} = e^{-2 dn} Phi_{i-1/2} + (1 - e^{-2 dn}) U_i + J(dn) sigma_i,

an upwind flux (it depends only on cells ahead, as the wake coupling does) and
second order in ``dn``.  ``dg_i/dt = -(Phi_{i+1/2} - Phi_{i-1/2})/dn`` telescopes:
the formation's length changes only through its ends (on a ring it is constant).
The operator ``U -> d_n Phi`` is bounded (norm 2), so the time step is set by
the flyers' dynamics, not by a CFL condition on ``dn``.

Wake memory.  Each cell keeps knots ``(Y, dY/dt)`` of the upstream neighbour's
trajectory ``Y = X + g`` at every step (a ring buffer), and the wake age ``h``
solves ``Y(t - h) = X(t)`` by Newton's method on the cubic Hermite interpolant
(round-off on the interpolant).  A root inside the current step uses the piece
from the last knot to the stage's own state, which is known before ``h``.

Time.  Shu-Osher SSP-RK3 (third order, strong-stability preserving).

Orders: 2 in ``dn``, 3 in ``dt`` (Hermite past: 4).  Two kernel languages share
this scheme: NumPy (the reference) and Taichi (the fast one); tests compare them.

Memory: ``M`` cells x ``L`` knots x 16 B of history, ``L = max_wake_age/dt + 4``,
plus ~112 B per cell of state and stage buffers; 10^5 cells with the default
``max_wake_age = 2.5``: about 220 MB at ``dt = 0.02``, 100 MB at ``dt = 0.05``.

Events are checked once a step (stage 1, on the state at ``t_n``); the DDE's
breaking point (the steady past meets the initial state with a jump in
``d^2 Y/dt^2``) costs one order of ``dt`` once the wake window reaches ``t = 0``.
"""

import math
import time as _time

import numpy as np

from .grid import Grid
from .result import ContinuumResult
from .model import Model, check_forcing, leader_force
from .numpy_scheme import NumpyScheme, interface_flux
from .scheme import (COLLISION as _COLLISION, DIVERGED as _DIVERGED, NEWTON_ITERATIONS, NEWTON_TOL,
                     ORDER_LABEL, ORDER_TIME, SEPARATION as _SEPARATION, SSP_RK3, STALL as _STALL,
                     STATUS, flux_decay, flux_slope_weight)

__all__ = ["Grid", "ContinuumResult", "solve", "BACKENDS", "ORDER_LABEL", "ORDER_TIME",
           "flux_decay", "flux_slope_weight"]

BACKENDS = ("numpy", "taichi", "auto")
# Above this many cells the Taichi kernels beat NumPy (measured, 2 cores).
AUTO_TAICHI_CELLS = 2000


# ------------------------------------------------------------------- shared set-up

def _cell_values(name, value, default, labels):
    if value is None:
        value = default
    if callable(value):
        value = value(labels)
    arr = np.broadcast_to(np.asarray(value, float), labels.shape).astype(float).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} is not allowed: every cell value must be finite")
    return arr


# ------------------------------------------------------------------------ Taichi scheme

from flonon_ti import backend as _backend  # noqa: E402  (the one place Taichi comes from)
from flonon_ti.backend import ti  # noqa: E402

_VEC2 = ti.types.vector(2, ti.f64)
_VEC3 = ti.types.vector(3, ti.f64)
_ND1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
_NDV2 = ti.types.ndarray(dtype=_VEC2, ndim=2)
_NDV3 = ti.types.ndarray(dtype=_VEC3, ndim=1)
_NDI = ti.types.ndarray(dtype=ti.i32, ndim=1)
# Columns of the kernel's parameter vector.
_P = {name: i for i, name in enumerate((
    "dt", "dn", "decay", "slope_weight", "a", "b", "inv_f_tau", "u_ref", "max_wake_age",
    "collision_spacing", "separation_spacing", "stall_speed", "decay_ring"))}


@ti.func
def _tk_mc(dl, dr):
    """MC limiter of two one-sided differences."""
    c = 0.5 * (dl + dr)
    out = 0.0
    if dl * dr > 0.0:
        lim = ti.min(ti.abs(c), 2.0 * ti.min(ti.abs(dl), ti.abs(dr)))
        out = lim
        if c < 0.0:
            out = -lim
    return out


@ti.func
def _tk_cos_two_pi(h):
    """``cos(2 pi h)`` to ~1e-16: ``2 cos^2(pi r) - 1``, ``r = h - round(h)``, Taylor in ``(pi r)^2``.

    Several times cheaper than the library cosine in the hot loop; the terms to
    ``x^20/20!`` leave ``(pi/2)^22/22! ~ 2e-17``.
    """
    r = h - ti.floor(h + 0.5)
    x2 = (math.pi * r) ** 2
    c = 1.0
    for j in ti.static(range(10, 0, -1)):
        # multiply by the reciprocal: without fast-math a division stays a division
        c = 1.0 - c * x2 * ti.static(1.0 / ((2.0 * j) * (2.0 * j - 1.0)))
    return 2.0 * c * c - 1.0


@ti.kernel
def _tk_stage(y0: _NDV3, ys: _NDV3, yout: _NDV3, phi: _ND1, wsrc: _ND1, hist: _NDV2, hcell: _ND1,
              h_step: _ND1, uup_step: _ND1, events: _NDI, prm: _ND1,
              n: ti.i32, t_n: ti.f64, offset: ti.f64, alpha: ti.f64, beta: ti.f64, u_left: ti.f64,
              periodic: ti.i32, muscl: ti.i32, push: ti.i32, oldest_slot: ti.i32):
    """One SSP-RK3 stage of every cell; the same arithmetic as :class:`.numpy_scheme.NumpyScheme`.

    Three passes: the flux sources per cell (parallel), the flux recurrence down
    the chain (serial: the coupling is one-way), the cells (parallel).
    ``events[c]`` receives the smallest cell index with event code ``c``.
    """
    m = ys.shape[0]
    dt = prm[0]
    dn = prm[1]
    decay = prm[2]
    jw_dn = prm[3] / dn
    inv_dn = 1.0 / dn
    # --- flux sources w_i = (1 - e) U_i + J sigma_i
    for i in range(m):
        u = ys[i][2]
        w = (1.0 - decay) * u
        if muscl != 0:
            dl = 0.0
            dr = 0.0
            if periodic != 0:
                dl = u - ys[(i - 1 + m) % m][2]
                dr = ys[(i + 1) % m][2] - u
            else:
                if i == 0:
                    dl = 2.0 * (u - u_left)
                else:
                    dl = u - ys[i - 1][2]
                if i == m - 1:
                    dr = dl
                else:
                    dr = ys[i + 1][2] - u
            w += jw_dn * _tk_mc(dl, dr)
        wsrc[i] = w
    # --- Phi_{i+1/2} = e Phi_{i-1/2} + w_i from the leader down (a ring: two sweeps,
    # the first finds the start value that closes the loop, Phi_0 = Phi_M)
    ti.loop_config(serialize=True)
    for _ in range(1):
        start = u_left
        if periodic != 0:
            acc0 = 0.0
            for i in range(m):
                acc0 = decay * acc0 + wsrc[i]
            start = acc0 / (1.0 - prm[12])
        acc = start
        phi[0] = acc
        for i in range(m):
            acc = decay * acc + wsrc[i]
            phi[i + 1] = acc
    # --- cells
    a_thr = prm[4]
    b_drag = prm[5]
    inv_ft = prm[6]
    u_ref = prm[7]
    max_age = prm[8]
    length = hist.shape[0]
    t_s = t_n + offset
    first = n - length + 1
    oldest = ti.cast(first, ti.f64) * dt
    slot_n = n % length
    inv_dt = 1.0 / dt
    inv_offset = 0.0
    if offset > 0.0:
        inv_offset = 1.0 / offset
    for i in range(m):
        y = ys[i]
        xi = y[0]
        g = y[1]
        u = y[2]
        gdot = -(phi[i + 1] - phi[i]) * inv_dn
        uup = u + gdot
        eta_s = xi + g
        deta_s = uup - u_ref
        knot_n = _VEC2(eta_s, deta_s)
        if push != 0:
            hist[slot_n, i] = knot_n
        else:
            knot_n = hist[slot_n, i]
        # --- wake age: Newton on the Hermite past
        h = hcell[i]
        for _it in range(NEWTON_ITERATIONS):
            tau = ti.min(ti.max(t_s - h, oldest), t_s)
            if offset <= 0.0:
                tau = ti.min(tau, t_n)
            k0v = knot_n
            k1v = _VEC2(eta_s, deta_s)
            step = offset
            inv_step = inv_offset
            s = 0.0
            if offset > 0.0 and tau >= t_n:
                s = (tau - t_n) * inv_offset
            else:
                k = ti.cast(ti.floor(tau * inv_dt + 1e-12), ti.i32)
                k = ti.max(ti.min(k, n - 1), first)
                s = (tau - ti.cast(k, ti.f64) * dt) * inv_dt
                # ring slots without an integer division (the hot loop's costliest op)
                sl = oldest_slot + (k - first)
                if sl >= length:
                    sl -= length
                sl1 = sl + 1
                if sl1 == length:
                    sl1 = 0
                k0v = hist[sl, i]
                k1v = hist[sl1, i]
                step = dt
                inv_step = inv_dt
            s2 = s * s
            s3 = s2 * s
            value = ((2.0 * s3 - 3.0 * s2 + 1.0) * k0v[0] + (s3 - 2.0 * s2 + s) * step * k0v[1]
                     + (-2.0 * s3 + 3.0 * s2) * k1v[0] + (s3 - s2) * step * k1v[1])
            slope = ((6.0 * s2 - 6.0 * s) * (k0v[0] - k1v[0]) * inv_step
                     + (3.0 * s2 - 4.0 * s + 1.0) * k0v[1] + (3.0 * s2 - 2.0 * s) * k1v[1])
            resid = value - u_ref * (t_s - tau) - xi
            speed = slope + u_ref
            dh = 0.0
            if speed > 0.0:
                dh = resid / speed
            h = (t_s - tau) + dh
            if ti.abs(dh) <= NEWTON_TOL * (1.0 + ti.abs(h)):
                break
        e = 1.0
        if inv_ft != 0.0:
            e = ti.exp(-h * inv_ft)
        thrust = 0.5 + 0.5 * e * e - e * _tk_cos_two_pi(h)
        rate_u = a_thr * thrust - b_drag * ti.sqrt(ti.abs(u)) * u
        new = _VEC3(xi + dt * (u - u_ref), g + dt * gdot, u + dt * rate_u)
        if alpha != 0.0:
            new = alpha * y0[i] + beta * new
        else:
            new = beta * new
        yout[i] = new
        hcell[i] = h
        if push != 0:
            h_step[i] = h
            uup_step[i] = uup
            code = 0
            s_ref = g / u_ref
            if not (ti.abs(g) <= 1e300 and ti.abs(u) <= 1e300 and ti.abs(uup) <= 1e300):
                code = _DIVERGED
            elif g <= 0.0 or s_ref < prm[9]:
                code = _COLLISION
            elif uup <= prm[11]:
                code = _STALL
            elif (periodic == 0 and s_ref > prm[10]) or h > max_age:
                code = _SEPARATION
            if code != 0:
                ti.atomic_min(events[code], i)


@ti.kernel
def _tk_fill_past(hist: _NDV2, eta0: _ND1, deta0: _ND1, dt: ti.f64):
    """Steady past: knots j = -(L-1) .. 0 in slots j mod L."""
    length = hist.shape[0]
    for j, i in ti.ndrange(length, hist.shape[1]):
        jj = j - length
        if j == 0:
            jj = 0
        hist[j, i] = _VEC2(eta0[i] + deta0[i] * (ti.cast(jj, ti.f64) * dt), deta0[i])


class _TaichiScheme:
    """The same stage as :class:`.numpy_scheme.NumpyScheme`, one Taichi kernel per stage."""

    name = "taichi"

    def __init__(self, model, grid, dt, length, y0, eta0, deta0, h0, muscl, limits):
        _backend.ensure_initialized()
        self.model, self.grid, self.dt, self.length = model, grid, dt, length
        self.muscl = int(bool(muscl))
        m = grid.n_cells
        self.m = m
        yt = np.ascontiguousarray(y0.T)  # (M, 3): one cell's state in one cache line
        self.bufs = []
        for _ in range(3):
            b = ti.ndarray(_VEC3, shape=(m,))
            b.from_numpy(yt)
            self.bufs.append(b)
        self.phi = ti.ndarray(ti.f64, shape=(m + 1,))
        self.wsrc = ti.ndarray(ti.f64, shape=(m,))
        # Knots (Y, dY/dt) side by side: one load serves both.
        self.hist = ti.ndarray(_VEC2, shape=(length, m))
        e0 = ti.ndarray(ti.f64, shape=(m,))
        e0.from_numpy(np.ascontiguousarray(eta0, dtype=float))
        d0 = ti.ndarray(ti.f64, shape=(m,))
        d0.from_numpy(np.ascontiguousarray(deta0, dtype=float))
        _tk_fill_past(self.hist, e0, d0, dt)
        self.hcell = ti.ndarray(ti.f64, shape=(m,))
        self.hcell.from_numpy(np.ascontiguousarray(h0, dtype=float))
        self.h_step = ti.ndarray(ti.f64, shape=(m,))
        self.uup_step = ti.ndarray(ti.f64, shape=(m,))
        self.events = ti.ndarray(ti.i32, shape=(5,))
        self._no_events = np.full(5, m, dtype=np.int32)
        values = dict(dt=dt, dn=grid.dn, decay=flux_decay(grid.dn), slope_weight=flux_slope_weight(grid.dn),
                      a=model.thrust_coefficient, b=model.drag_coefficient, inv_f_tau=model.inv_f_tau,
                      u_ref=model.leader_speed, decay_ring=flux_decay(grid.dn) ** m, **limits)
        self.prm = ti.ndarray(ti.f64, shape=(len(_P),))
        self.prm.from_numpy(np.array([values[k] for k in _P], dtype=float))

    def state(self):
        return self.bufs[0].to_numpy().T

    @property
    def h_at_step(self):
        return self.h_step.to_numpy()

    @property
    def uup_at_step(self):
        return self.uup_step.to_numpy()

    def stage(self, k, n, t_n, u_left, push):
        alpha, beta, c = SSP_RK3[k]
        ys = self.bufs[0] if k == 0 else self.bufs[k]
        out_index = 1 if k == 0 else (2 if k == 1 else 1)
        if push:
            self.events.from_numpy(self._no_events)
        _tk_stage(self.bufs[0], ys, self.bufs[out_index], self.phi, self.wsrc, self.hist, self.hcell,
                  self.h_step, self.uup_step, self.events, self.prm, n, t_n, c * self.dt, alpha, beta,
                  u_left, int(self.grid.periodic), self.muscl, int(push), (n + 1) % self.length)
        if k == 2:
            self.bufs[0], self.bufs[1] = self.bufs[1], self.bufs[0]
        if not push:
            return None
        first = self.events.to_numpy()
        code = np.zeros(self.m, dtype=np.int64)
        for kind in (_SEPARATION, _STALL, _COLLISION, _DIVERGED):  # as NumPy's order of checks
            if first[kind] < self.m:
                code[first[kind]] = kind
        return code


# ---------------------------------------------------------------------------- run loop

def solve(model: Model, grid: Grid, t_end: float, dt: float = 0.02, *, save_every=None,
          initial_gap=None, initial_speed=None, leader_speed=None, forcing=(),
          backend: str = "auto", reconstruction: str = "muscl", save_cells=None,
          collision_spacing: float = 0.01, separation_spacing: float = 4.0,
          stall_speed: float = 0.0, max_wake_age=None, progress: bool = False) -> ContinuumResult:
    """Integrate the continuum from the steady past to ``t_end``.

    Parameters
    ----------
    model : Model
    grid : Grid
    t_end, dt : float
        Periods; ``t_end`` a whole multiple of ``dt``.
    save_every : float, optional
        Save interval (a multiple of ``dt``); default: only ``t = 0`` and ``t_end``.
    initial_gap, initial_speed : float, (M,) array or callable(labels) -> array
        ``g`` [A] and ``U`` [A f] at ``t = 0``; default the lattice ``g* = S* U*``, ``U*``.
        The past (``t < 0``) is steady cruise at these values, as in the discrete
        solver.
    leader_speed : float, optional
        Open leader's initial speed (default ``U*``).
    forcing : fl.DC, fl.AC, fl.Impulse or a sequence of them, on flyer 1.
    backend : {"numpy", "taichi", "auto"}
        ``"auto"``: Taichi above ``AUTO_TAICHI_CELLS`` cells.
    reconstruction : {"muscl", "constant"}
        Of ``U`` inside a cell for the flux (both second order; MUSCL smaller error).
    save_cells : slice or index array, optional
        Cells to save (default all).
    collision_spacing, separation_spacing, stall_speed : float
        Events, checked at every step on ``S = g/U*`` (the gap in lattice
        wavelengths, like the discrete solver's reference-speed thresholds, so
        that a momentary slow-down upstream is not a separation): collision
        ``S < collision_spacing`` (or ``g <= 0``: members would cross); separation
        ``S > separation_spacing`` (open chains) or a wake older than
        ``max_wake_age``; stall ``U_up <= stall_speed``; diverged: non-finite.
        The run stops at the first event (``status``, ``event_time``,
        ``event_label`` of the first cell).
    max_wake_age : float, optional
        Longest wake age the history holds [periods]; default ``max(2.5, 2 h0)``.
    progress : bool
        Show a progress bar.

    Returns
    -------
    ContinuumResult
    """
    if not isinstance(model, Model):
        raise ValueError(f"model={model!r} is not allowed: pass a flonon_ti.continuum.model.Model")
    if not isinstance(grid, Grid):
        raise ValueError(f"grid={grid!r} is not allowed: pass a flonon_ti.continuum.solver.Grid")
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not allowed: use one of {BACKENDS}")
    if reconstruction not in ("muscl", "constant"):
        raise ValueError(f"reconstruction={reconstruction!r} is not allowed: use 'muscl' or 'constant'")
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt={dt!r} is not allowed: a positive finite number of periods")
    n_steps = int(round(float(t_end) / dt))
    if n_steps < 1 or abs(n_steps * dt - float(t_end)) > 1e-9 * max(1.0, float(t_end)):
        raise ValueError(f"t_end={t_end!r} is not allowed: a positive whole multiple of dt={dt!r}")
    if save_every is None:
        stride = n_steps
    else:
        stride = int(round(float(save_every) / dt))
        if stride < 1 or abs(stride * dt - float(save_every)) > 1e-9 * max(1.0, float(save_every)):
            raise ValueError(f"save_every={save_every!r} is not allowed: a positive whole multiple of dt")
    forcing = check_forcing(forcing)
    if grid.periodic and forcing:
        raise ValueError("forcing is not allowed with geometry='cyclic': the ring has no leader boundary")

    labels = grid.labels
    lattice = model.lattice()
    u_ref = model.leader_speed
    g0 = _cell_values("initial_gap", initial_gap, lattice.gap, labels)
    u0 = _cell_values("initial_speed", initial_speed, u_ref, labels)
    ul = u_ref if leader_speed is None else float(leader_speed)
    if np.any(g0 <= 0) or np.any(u0 <= 0) or not ul > 0:
        raise ValueError("initial_gap, initial_speed and leader_speed must be positive")
    muscl = reconstruction == "muscl"
    # Initial positions X = -int_1^n l dn with l = g + (1/2) d_n g (leader at 0).
    dn = grid.dn
    x0 = -(np.cumsum(g0) - 0.5 * g0) * dn - 0.5 * (g0 - g0[0])
    # Each cell steps its displacement from its own start, xi = X - X(0) - u_ref t: the
    # wake condition involves only a cell's own history, and small numbers keep the
    # Newton residual at round-off far down a long chain.
    xi0 = np.zeros_like(x0)
    phi0 = interface_flux(u0, ul, grid.periodic, dn, muscl)
    uup0 = u0 - (phi0[1:] - phi0[:-1]) / dn
    if np.any(uup0 <= 0):
        raise ValueError("the initial speeds give a non-positive upstream speed somewhere")
    h0 = g0 / uup0
    if max_wake_age is None:
        max_wake_age = max(2.5, 2.0 * float(np.max(h0)))
    max_wake_age = float(max_wake_age)
    if not max_wake_age > np.max(h0):
        raise ValueError(f"max_wake_age={max_wake_age!r} is not allowed: it must exceed the "
                         f"initial wake age {np.max(h0):.6g}")
    length = int(math.ceil(max_wake_age / dt)) + 4
    limits = dict(max_wake_age=max_wake_age, collision_spacing=float(collision_spacing),
                  separation_spacing=float(separation_spacing), stall_speed=float(stall_speed))
    if backend == "auto":
        backend = "taichi" if grid.n_cells > AUTO_TAICHI_CELLS else "numpy"
    y0 = np.stack([xi0, g0, u0])
    scheme_cls = _TaichiScheme if backend == "taichi" else NumpyScheme
    scheme = scheme_cls(model, grid, dt, length, y0, xi0 + g0, uup0 - u_ref, h0, muscl, limits)

    cells = np.arange(grid.n_cells)[save_cells] if save_cells is not None else np.arange(grid.n_cells)
    n_saves = n_steps // stride + 1 + (1 if n_steps % stride else 0)
    out = {k: np.full((n_saves, cells.size), np.nan) for k in
           ("gap", "speed", "position", "wake_age", "upstream_speed")}
    t_out = np.full(n_saves, np.nan)
    lead_x = np.full(n_saves, np.nan)
    lead_u = np.full(n_saves, np.nan)

    # Leader: X_L (co-moving: xi_L = X_L - u_ref t) and U_L, SSP-RK3 on the same stages.
    lead = np.array([0.0, ul])

    def lead_rate(t, y):
        return np.array([y[1] - u_ref, model.leader_acceleration(y[1], leader_force(forcing, t))])

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_steps, unit="step", leave=False, desc=f"continuum {grid.n_cells} cells")
    status, event_time, event_label = "ok", math.nan, math.nan
    saved = 0
    started = _time.perf_counter()
    for n in range(n_steps + 1):
        t_n = n * dt
        # Stage 1 also pushes the knot of t_n and checks events on the state at t_n.
        lead_stages = [lead.copy()]
        code = scheme.stage(0, n, t_n, lead[1] if not grid.periodic else 0.0, True)
        if n % stride == 0 or n == n_steps or np.any(code):
            y = scheme.state()
            _record(out, t_out, lead_x, lead_u, saved, cells, y, scheme, t_n, u_ref, lead, grid, x0)
            saved += 1
        if np.any(code):
            first = int(np.argmax(code != 0))
            status, event_time, event_label = STATUS[int(code[first])], t_n, float(labels[first])
            break
        if n == n_steps:
            break
        # Leader stages alongside the cells'.
        l1 = lead + dt * lead_rate(t_n, lead)
        scheme.stage(1, n, t_n, l1[1] if not grid.periodic else 0.0, False)
        l2 = 0.75 * lead + 0.25 * (l1 + dt * lead_rate(t_n + dt, l1))
        scheme.stage(2, n, t_n, l2[1] if not grid.periodic else 0.0, False)
        lead = lead / 3.0 + 2.0 / 3.0 * (l2 + dt * lead_rate(t_n + 0.5 * dt, l2))
        if bar is not None:
            bar.update(1)
    wall = _time.perf_counter() - started
    if bar is not None:
        bar.close()
    keep = slice(0, saved)
    return ContinuumResult(
        t=t_out[keep], labels=labels[cells], leader_position=lead_x[keep], leader_speed=lead_u[keep],
        status=status, event_time=event_time, event_label=event_label, model=model, grid=grid, dt=dt,
        backend=scheme.name, wall_time=wall,
        config=dict(t_end=float(t_end), dt=dt, reconstruction=reconstruction,
                    max_wake_age=max_wake_age, history_knots=length),
        **{k: v[keep] for k, v in out.items()})


def _record(out, t_out, lead_x, lead_u, j, cells, y, scheme, t_n, u_ref, lead, grid, x0):
    out["gap"][j] = y[1][cells]
    out["speed"][j] = y[2][cells]
    out["position"][j] = x0[cells] + y[0][cells] + u_ref * t_n
    out["wake_age"][j] = np.asarray(scheme.h_at_step)[cells]
    out["upstream_speed"][j] = np.asarray(scheme.uup_at_step)[cells]
    t_out[j] = t_n
    if not grid.periodic:
        lead_x[j] = lead[0] + u_ref * t_n
        lead_u[j] = lead[1]
