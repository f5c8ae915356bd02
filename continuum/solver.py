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
from .scheme import ORDER_LABEL, ORDER_TIME, STATUS, flux_decay, flux_slope_weight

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
    if backend == "taichi":
        from .taichi_scheme import TaichiScheme as scheme_cls   # Taichi only when asked for
    else:
        scheme_cls = NumpyScheme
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
