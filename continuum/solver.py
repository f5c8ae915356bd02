"""The continuum's driver: :func:`solve`, the run loop over the finite-volume scheme.

Pieces, as in PyClaw, one a module: :class:`.grid.Grid` (the label domain and its
ends), the state (cell averages of the gap ``g``, the speed ``U`` and the
co-moving displacement ``xi = X - X(0) - U* t``, plus the wake history, held by
the scheme), the scheme (:mod:`.scheme`: its constants and weights, with one
stage per kernel language in :mod:`.numpy_scheme` and :mod:`.taichi_scheme`),
this run loop, and :class:`.result.ContinuumResult`, what it returns.
:func:`solve` goes through named stages: checking the choices and the time
steps, the initial state and its steady past, the scheme for the backend, then
stepping the cells and the open leader together while saving.

Memory: ``M`` cells x ``L`` knots x 16 B of history, ``L = max_wake_age/dt + 4``,
plus ~112 B per cell of state and stage buffers; 10^5 cells with the default
``max_wake_age = 2.5``: about 220 MB at ``dt = 0.02``, 100 MB at ``dt = 0.05``.

``Grid``, ``ContinuumResult``, the orders and the flux weights are re-exported
here, where callers have always found them.
"""

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from .grid import Grid
from .model import Model, check_forcing, leader_force
from .numpy_scheme import NumpyScheme, interface_flux
from .result import ContinuumResult
from .scheme import ORDER_LABEL, ORDER_TIME, STATUS, flux_decay, flux_slope_weight

__all__ = ["Grid", "ContinuumResult", "solve", "BACKENDS", "ORDER_LABEL", "ORDER_TIME",
           "flux_decay", "flux_slope_weight"]

BACKENDS = ("numpy", "taichi", "auto")
# Above this many cells the Taichi kernels beat NumPy (measured, 2 cores).
AUTO_TAICHI_CELLS = 2000
_SAVED_FIELDS = ("gap", "speed", "position", "wake_age", "upstream_speed")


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
    _check_choices(model, grid, backend, reconstruction)
    steps = _time_steps(t_end, dt, save_every)
    forcing = check_forcing(forcing)
    if grid.periodic and forcing:
        raise ValueError("forcing is not allowed with geometry='cyclic': the ring has no leader boundary")
    muscl = reconstruction == "muscl"
    start = _initial_state(model, grid, steps.dt, initial_gap, initial_speed, leader_speed,
                           max_wake_age, muscl)
    limits = dict(max_wake_age=start.max_wake_age, collision_spacing=float(collision_spacing),
                  separation_spacing=float(separation_spacing), stall_speed=float(stall_speed))
    scheme = _make_scheme(backend, model, grid, steps.dt, start, muscl, limits)
    cells = np.arange(grid.n_cells)[save_cells] if save_cells is not None else np.arange(grid.n_cells)
    saves = _Saves(cells, steps, start.x0, model.leader_speed, grid.periodic)
    leader = _Leader(model, forcing, start.leader_speed)
    status, event_time, event_label, wall = _run(scheme, leader, saves, grid, steps, progress)
    return ContinuumResult(
        t=saves.t[saves.kept], labels=grid.labels[cells], leader_position=saves.leader_position[saves.kept],
        leader_speed=saves.leader_speed[saves.kept], status=status, event_time=event_time,
        event_label=event_label, model=model, grid=grid, dt=steps.dt, backend=scheme.name,
        wall_time=wall,
        config=dict(t_end=float(t_end), dt=steps.dt, reconstruction=reconstruction,
                    max_wake_age=start.max_wake_age, history_knots=start.history_knots),
        **{k: v[saves.kept] for k, v in saves.fields.items()})


# ------------------------------------------------------------------------ the stages

def _check_choices(model, grid, backend, reconstruction):
    if not isinstance(model, Model):
        raise ValueError(f"model={model!r} is not allowed: pass a flonon_ti.continuum.model.Model")
    if not isinstance(grid, Grid):
        raise ValueError(f"grid={grid!r} is not allowed: pass a flonon_ti.continuum.solver.Grid")
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not allowed: use one of {BACKENDS}")
    if reconstruction not in ("muscl", "constant"):
        raise ValueError(f"reconstruction={reconstruction!r} is not allowed: use 'muscl' or 'constant'")


@dataclass(frozen=True)
class _TimeSteps:
    dt: float
    n_steps: int
    stride: int       # steps between saves

    @property
    def n_saves(self) -> int:
        return self.n_steps // self.stride + 1 + (1 if self.n_steps % self.stride else 0)


def _time_steps(t_end, dt, save_every) -> _TimeSteps:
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
    return _TimeSteps(dt, n_steps, stride)


def _cell_values(name, value, default, labels):
    if value is None:
        value = default
    if callable(value):
        value = value(labels)
    arr = np.broadcast_to(np.asarray(value, float), labels.shape).astype(float).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} is not allowed: every cell value must be finite")
    return arr


@dataclass(frozen=True)
class _InitialState:
    """The state at ``t = 0`` per cell (M,) and what the steady past needs."""

    gap: np.ndarray
    speed: np.ndarray
    x0: np.ndarray              # positions X(0) [A], the leader at 0
    xi0: np.ndarray             # the stepped displacement xi = X - X(0) - U* t, zero at t = 0
    upstream_speed: np.ndarray
    wake_age: np.ndarray
    leader_speed: float
    max_wake_age: float
    history_knots: int          # L, knots per cell in the ring of the past


def _initial_state(model, grid, dt, initial_gap, initial_speed, leader_speed, max_wake_age,
                   muscl) -> _InitialState:
    labels = grid.labels
    u_ref = model.leader_speed
    g0 = _cell_values("initial_gap", initial_gap, model.lattice().gap, labels)
    u0 = _cell_values("initial_speed", initial_speed, u_ref, labels)
    ul = u_ref if leader_speed is None else float(leader_speed)
    if np.any(g0 <= 0) or np.any(u0 <= 0) or not ul > 0:
        raise ValueError("initial_gap, initial_speed and leader_speed must be positive")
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
    return _InitialState(g0, u0, x0, xi0, uup0, h0, ul, max_wake_age, length)


def _make_scheme(backend, model, grid, dt, start, muscl, limits):
    """The stage of the chosen kernel language, its past filled with steady cruise."""
    if backend == "auto":
        backend = "taichi" if grid.n_cells > AUTO_TAICHI_CELLS else "numpy"
    if backend == "taichi":
        from .taichi_scheme import TaichiScheme as scheme_cls   # Taichi only when asked for
    else:
        scheme_cls = NumpyScheme
    y0 = np.stack([start.xi0, start.gap, start.speed])
    return scheme_cls(model, grid, dt, start.history_knots, y0, start.xi0 + start.gap,
                      start.upstream_speed - model.leader_speed, start.wake_age, muscl, limits)


class _Leader:
    """The open leader: ``xi_L = X_L - U* t`` and ``U_L``, SSP-RK3 on the cells' stages."""

    def __init__(self, model, forcing, speed):
        self.model, self.forcing = model, forcing
        self.state = np.array([0.0, speed])

    def rate(self, t, y):
        return np.array([y[1] - self.model.leader_speed,
                         self.model.leader_acceleration(y[1], leader_force(self.forcing, t))])


class _Saves:
    """Saved cell values (n_saves, cells) and the leader's (n_saves,), filled row by row."""

    def __init__(self, cells, steps, x0, u_ref, periodic):
        self.cells, self.x0, self.u_ref, self.periodic = cells, x0, u_ref, periodic
        n_saves = steps.n_saves
        self.fields = {k: np.full((n_saves, cells.size), np.nan) for k in _SAVED_FIELDS}
        self.t = np.full(n_saves, np.nan)
        self.leader_position = np.full(n_saves, np.nan)
        self.leader_speed = np.full(n_saves, np.nan)
        self.count = 0

    @property
    def kept(self):
        return slice(0, self.count)

    def record(self, scheme, t_n, lead):
        j, cells, out = self.count, self.cells, self.fields
        y = scheme.state()
        out["gap"][j] = y[1][cells]
        out["speed"][j] = y[2][cells]
        out["position"][j] = self.x0[cells] + y[0][cells] + self.u_ref * t_n
        out["wake_age"][j] = np.asarray(scheme.h_at_step)[cells]
        out["upstream_speed"][j] = np.asarray(scheme.uup_at_step)[cells]
        self.t[j] = t_n
        if not self.periodic:
            self.leader_position[j] = lead[0] + self.u_ref * t_n
            self.leader_speed[j] = lead[1]
        self.count += 1


def _run(scheme, leader, saves, grid, steps, progress):
    """Step to the end or the first event; returns ``status, event_time, event_label, wall``."""
    dt, n_steps, stride = steps.dt, steps.n_steps, steps.stride
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_steps, unit="step", leave=False, desc=f"continuum {grid.n_cells} cells")
    status, event_time, event_label = "ok", math.nan, math.nan
    started = _time.perf_counter()
    for n in range(n_steps + 1):
        t_n = n * dt
        lead = leader.state
        # Stage 1 also pushes the knot of t_n and checks events on the state at t_n.
        code = scheme.stage(0, n, t_n, lead[1] if not grid.periodic else 0.0, True)
        if n % stride == 0 or n == n_steps or np.any(code):
            saves.record(scheme, t_n, lead)
        if np.any(code):
            first = int(np.argmax(code != 0))
            status, event_time, event_label = STATUS[int(code[first])], t_n, float(grid.labels[first])
            break
        if n == n_steps:
            break
        # Leader stages alongside the cells' (the SSP-RK3 weights written out).
        l1 = lead + dt * leader.rate(t_n, lead)
        scheme.stage(1, n, t_n, l1[1] if not grid.periodic else 0.0, False)
        l2 = 0.75 * lead + 0.25 * (l1 + dt * leader.rate(t_n + dt, l1))
        scheme.stage(2, n, t_n, l2[1] if not grid.periodic else 0.0, False)
        leader.state = lead / 3.0 + 2.0 / 3.0 * (l2 + dt * leader.rate(t_n + 0.5 * dt, l2))
        if bar is not None:
            bar.update(1)
    wall = _time.perf_counter() - started
    if bar is not None:
        bar.close()
    return status, event_time, event_label, wall
