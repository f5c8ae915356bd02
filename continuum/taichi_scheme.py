"""The continuum's stage in Taichi: the fast kernel language.

:class:`TaichiScheme` keeps the contract of :class:`.numpy_scheme.NumpyScheme`
(the same arithmetic, one kernel launch per stage); the scheme is described in
:mod:`.scheme`.  This is the only continuum module that touches Taichi; it takes
``ti`` from :mod:`flonon_ti.backend`, and :mod:`.solver` imports it only when a
Taichi-backed solve runs, so importing ``flonon_ti.continuum`` compiles nothing
and ``ti.init`` happens at the first such solve (``backend.ensure_initialized``)
or earlier in an entry point.
"""

import math

import numpy as np

from flonon_ti import backend as _backend
from flonon_ti.backend import ti

from .scheme import (COLLISION, DIVERGED, NEWTON_ITERATIONS, NEWTON_TOL, SEPARATION, SSP_RK3,
                     STAGE_OUTPUT, STALL, flux_decay, flux_slope_weight)

__all__ = ["TaichiScheme"]

_VEC2 = ti.types.vector(2, ti.f64)
_VEC3 = ti.types.vector(3, ti.f64)
_ND1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
_NDV2 = ti.types.ndarray(dtype=_VEC2, ndim=2)
_NDV3 = ti.types.ndarray(dtype=_VEC3, ndim=1)
_NDI = ti.types.ndarray(dtype=ti.i32, ndim=1)
# Columns of the kernel's parameter vector.
PARAMETER_COLUMNS = {name: i for i, name in enumerate((
    "dt", "dn", "decay", "slope_weight", "a", "b", "inv_f_tau", "u_ref", "max_wake_age",
    "collision_spacing", "separation_spacing", "stall_speed", "decay_ring"))}


@ti.func
def mc_limiter(dl, dr):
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
def cos_two_pi(h):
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


@ti.func
def flux_source(ys: ti.template(), i, m, u_left, periodic, muscl, decay, jw_dn):
    """``w_i = (1 - e) U_i + J sigma_i``: cell ``i``'s source in the flux recurrence."""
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
        w += jw_dn * mc_limiter(dl, dr)
    return w


@ti.func
def wake_age(hist: ti.template(), i, h_start, knot_n, knot_s, xi, n, t_n, offset, inv_offset, dt, inv_dt, u_ref,
             oldest, first, oldest_slot):
    """Newton's method for ``Y(t_s - h) = X(t_s)`` on cell ``i``'s Hermite past, from ``h``.

    ``knot_n`` is the knot of ``t_n``, ``knot_s`` the stage's own state at
    ``t_s = t_n + offset`` (the piece for a root inside the current step).
    """
    length = hist.shape[0]
    t_s = t_n + offset
    h = h_start
    for _it in range(NEWTON_ITERATIONS):
        tau = ti.min(ti.max(t_s - h, oldest), t_s)
        if offset <= 0.0:
            tau = ti.min(tau, t_n)
        k0v = knot_n
        k1v = knot_s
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
    return h


@ti.func
def speed_rate(h, u, a_thr, b_drag, inv_ft):
    """``dU/dt``: averaged thrust with wake memory at age ``h``, minus drag."""
    e = 1.0
    if inv_ft != 0.0:
        e = ti.exp(-h * inv_ft)
    thrust = 0.5 + 0.5 * e * e - e * cos_two_pi(h)
    return a_thr * thrust - b_drag * ti.sqrt(ti.abs(u)) * u


@ti.func
def event_code(g, u, uup, h, prm: ti.template(), periodic):
    """Cell's event code (0: none), in the order of ``NumpyScheme._events``."""
    code = 0
    s_ref = g / prm[7]
    if not (ti.abs(g) <= 1e300 and ti.abs(u) <= 1e300 and ti.abs(uup) <= 1e300):
        code = DIVERGED
    elif g <= 0.0 or s_ref < prm[9]:
        code = COLLISION
    elif uup <= prm[11]:
        code = STALL
    elif (periodic == 0 and s_ref > prm[10]) or h > prm[8]:
        code = SEPARATION
    return code


@ti.kernel
def stage_kernel(y0: _NDV3, ys: _NDV3, yout: _NDV3, phi: _ND1, wsrc: _ND1, hist: _NDV2, hcell: _ND1,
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
    for i in range(m):
        wsrc[i] = flux_source(ys, i, m, u_left, periodic, muscl, decay, jw_dn)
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
    length = hist.shape[0]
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
        knot_s = _VEC2(xi + g, uup - u_ref)
        knot_n = knot_s
        if push != 0:
            hist[slot_n, i] = knot_n
        else:
            knot_n = hist[slot_n, i]
        h = wake_age(hist, i, hcell[i], knot_n, knot_s, xi, n, t_n, offset, inv_offset, dt, inv_dt,
                     u_ref, oldest, first, oldest_slot)
        rate_u = speed_rate(h, u, a_thr, b_drag, inv_ft)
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
            code = event_code(g, u, uup, h, prm, periodic)
            if code != 0:
                ti.atomic_min(events[code], i)


@ti.kernel
def fill_past_kernel(hist: _NDV2, eta0: _ND1, deta0: _ND1, dt: ti.f64):
    """Steady past: knots j = -(L-1) .. 0 in slots j mod L."""
    length = hist.shape[0]
    for j, i in ti.ndrange(length, hist.shape[1]):
        jj = j - length
        if j == 0:
            jj = 0
        hist[j, i] = _VEC2(eta0[i] + deta0[i] * (ti.cast(jj, ti.f64) * dt), deta0[i])


class TaichiScheme:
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
        fill_past_kernel(self.hist, e0, d0, dt)
        self.hcell = ti.ndarray(ti.f64, shape=(m,))
        self.hcell.from_numpy(np.ascontiguousarray(h0, dtype=float))
        self.h_step = ti.ndarray(ti.f64, shape=(m,))
        self.uup_step = ti.ndarray(ti.f64, shape=(m,))
        self.events = ti.ndarray(ti.i32, shape=(5,))
        self._no_events = np.full(5, m, dtype=np.int32)
        values = dict(dt=dt, dn=grid.dn, decay=flux_decay(grid.dn), slope_weight=flux_slope_weight(grid.dn),
                      a=model.thrust_coefficient, b=model.drag_coefficient, inv_f_tau=model.inv_f_tau,
                      u_ref=model.leader_speed, decay_ring=flux_decay(grid.dn) ** m, **limits)
        self.prm = ti.ndarray(ti.f64, shape=(len(PARAMETER_COLUMNS),))
        self.prm.from_numpy(np.array([values[k] for k in PARAMETER_COLUMNS], dtype=float))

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
        ys = self.bufs[k]
        out_index = STAGE_OUTPUT[k]
        if push:
            self.events.from_numpy(self._no_events)
        stage_kernel(self.bufs[0], ys, self.bufs[out_index], self.phi, self.wsrc, self.hist, self.hcell,
                  self.h_step, self.uup_step, self.events, self.prm, n, t_n, c * self.dt, alpha, beta,
                  u_left, int(self.grid.periodic), self.muscl, int(push), (n + 1) % self.length)
        if k == 2:
            self.bufs[0], self.bufs[1] = self.bufs[1], self.bufs[0]
        if not push:
            return None
        first = self.events.to_numpy()
        code = np.zeros(self.m, dtype=np.int64)
        for kind in (SEPARATION, STALL, COLLISION, DIVERGED):  # as NumPy's order of checks
            if first[kind] < self.m:
                code[first[kind]] = kind
        return code
