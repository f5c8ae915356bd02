"""The continuum's stage in NumPy: the reference kernel language (vectorised over cells).

:class:`NumpyScheme` advances the state (``xi, g, U`` per cell, see
:mod:`.solver`) through one SSP-RK3 stage at a time and keeps the wake history
(knots of ``Y = X + g`` in a ring of ``L`` slots); the scheme itself is
described in :mod:`.scheme`.  :class:`.taichi_scheme.TaichiScheme` does the same
arithmetic and is tested against this one.
"""

import numpy as np
from scipy.signal import lfilter

from .scheme import (COLLISION, DIVERGED, NEWTON_ITERATIONS, NEWTON_TOL, SEPARATION, SSP_RK3,
                     STAGE_OUTPUT, STALL, flux_decay, flux_slope_weight)

__all__ = ["NumpyScheme", "interface_flux", "mc_slopes", "hermite"]


def mc_slopes(u, left, periodic):
    """MC-limited differences per cell (units of U per cell).

    ``left`` is the open leader's speed at the left face, half a cell from cell 0.
    """
    if periodic:
        dl = u - np.roll(u, 1)
        dr = np.roll(u, -1) - u
    else:
        dl = np.empty_like(u)
        dl[0] = 2.0 * (u[0] - left)
        dl[1:] = u[1:] - u[:-1]
        dr = np.empty_like(u)
        dr[:-1] = u[1:] - u[:-1]
        dr[-1] = dl[-1]
    c = 0.5 * (dl + dr)
    lim = np.minimum(np.abs(c), 2.0 * np.minimum(np.abs(dl), np.abs(dr)))
    return np.where(dl * dr > 0.0, np.sign(c) * lim, 0.0)


def interface_flux(u, left, periodic, dn, muscl):
    """(M+1,) fluxes ``Phi`` at the cell interfaces, from the label ODE (NumPy)."""
    e = flux_decay(dn)
    w = (1.0 - e) * u
    if muscl:
        w = w + flux_slope_weight(dn) * mc_slopes(u, left, periodic) / dn
    m = u.size
    phi = np.empty(m + 1)
    if periodic:
        y = lfilter([1.0], [1.0, -e], w)
        start = y[-1] / (1.0 - e ** m)
        phi[0] = start
        phi[1:] = y + start * e ** np.arange(1, m + 1)
    else:
        phi[0] = left
        phi[1:] = lfilter([1.0], [1.0, -e], w, zi=[e * left])[0]
    return phi


def hermite(p0, v0, p1, v1, step, s):
    """Cubic Hermite value and time derivative at fraction ``s`` of a piece ``step`` long."""
    s2 = s * s
    s3 = s2 * s
    value = ((2.0 * s3 - 3.0 * s2 + 1.0) * p0 + (s3 - 2.0 * s2 + s) * step * v0
             + (-2.0 * s3 + 3.0 * s2) * p1 + (s3 - s2) * step * v1)
    slope = ((6.0 * s2 - 6.0 * s) * (p0 - p1) / step + (3.0 * s2 - 4.0 * s + 1.0) * v0
             + (3.0 * s2 - 2.0 * s) * v1)
    return value, slope


class NumpyScheme:
    """The reference implementation of one stage (vectorised over cells).

    The contract both kernel languages keep: built from ``(model, grid, dt,
    length, y0, eta0, deta0, h0, muscl, limits)`` with ``y0`` the (3, M) state
    ``xi, g, U`` at ``t = 0``, ``eta0, deta0`` (M,) the steady past's knot
    ``Y - u_ref t`` and its rate, ``h0`` (M,) the initial wake age and
    ``limits`` the event thresholds; ``stage(k, n, t_n, u_left, push)`` runs
    stage ``k`` of step ``n``, ``state()`` is the (3, M) state at ``t_n``, and
    ``h_at_step, uup_at_step`` (M,) the wake age and upstream speed there.
    """

    name = "numpy"

    def __init__(self, model, grid, dt, length, y0, eta0, deta0, h0, muscl, limits):
        self.model, self.grid, self.dt, self.length = model, grid, dt, length
        self.muscl = muscl
        self.limits = limits
        m = grid.n_cells
        self.m = m
        self.cols = np.arange(m)
        self.y = [y0.copy(), y0.copy(), y0.copy()]   # y_n, stage buffers
        self.eta = np.empty((length, m))
        self.deta = np.empty((length, m))
        # Steady past: knots j = -(L-1) .. 0 (slot j mod L).
        for j in range(-(length - 1), 1):
            self.eta[j % length] = eta0 + deta0 * (j * dt)
            self.deta[j % length] = deta0
        self.h = h0.copy()
        self.h_at_step = h0.copy()
        self.uup_at_step = np.zeros(m)

    def state(self):
        return self.y[0]

    def stage(self, k, n, t_n, u_left, push):
        """Stage ``k`` (0, 1, 2) of step ``n``; returns the event code per cell if ``push``."""
        alpha, beta, c = SSP_RK3[k]
        dt = self.dt
        y0 = self.y[0]
        ys = self.y[k]
        out_index = STAGE_OUTPUT[k]
        xi, g, u = ys
        m = self.model
        u_ref = m.leader_speed
        phi = interface_flux(u, u_left, self.grid.periodic, self.grid.dn, self.muscl)
        gdot = -(phi[1:] - phi[:-1]) / self.grid.dn
        uup = u + gdot
        eta_s = xi + g
        deta_s = uup - u_ref
        events = None
        if push:
            slot = n % self.length
            self.eta[slot] = eta_s
            self.deta[slot] = deta_s
            self.uup_at_step = uup.copy()
            events = self._events(g, u, uup)
        h = self._wake_age(n, t_n, c * dt, xi, eta_s, deta_s)
        if push:
            self.h_at_step = h.copy()
            too_old = h > self.limits["max_wake_age"]
            events = np.where((events == 0) & too_old, SEPARATION, events)
        self.h = h
        rate_xi = u - u_ref
        rate_u = m.acceleration(h, u)
        new = np.stack([xi + dt * rate_xi, g + dt * gdot, u + dt * rate_u])
        self.y[out_index] = alpha * y0 + beta * new if alpha else beta * new
        if k == 2:
            self.y[0], self.y[1] = self.y[1], self.y[0]
        return events

    def _events(self, g, u, uup):
        # Thresholds on S = g / U* (the lattice wavelength), as the discrete solver's
        # reference speed: a momentary slow-down upstream is not a separation.
        lim = self.limits
        s = g / self.model.leader_speed
        code = np.zeros(self.m, dtype=np.int64)
        bad = ~(np.isfinite(g) & np.isfinite(u) & np.isfinite(uup))
        code[bad] = DIVERGED
        ok = code == 0
        code[ok & ((g <= 0.0) | (s < lim["collision_spacing"]))] = COLLISION
        ok = code == 0
        code[ok & (uup <= lim["stall_speed"])] = STALL
        ok = code == 0
        if not self.grid.periodic:
            code[ok & (s > lim["separation_spacing"])] = SEPARATION
        return code

    def _wake_age(self, n, t_n, offset, xi, eta_s, deta_s):
        """Newton's method for ``Y(t_s - h) = X(t_s)`` on the Hermite past, per cell."""
        dt, length = self.dt, self.length
        u_ref = self.model.leader_speed
        t_s = t_n + offset
        h = self.h.copy()
        slot_n = n % length
        p_n, v_n = self.eta[slot_n], self.deta[slot_n]
        oldest = (n - length + 1) * dt
        for _ in range(NEWTON_ITERATIONS):
            tau = np.clip(t_s - h, oldest, t_s)
            recent = tau >= t_n
            if offset <= 0.0:
                recent[:] = False
                tau = np.minimum(tau, t_n)
            k = np.minimum(np.floor(tau / dt + 1e-12).astype(np.int64), n - 1)
            k = np.maximum(k, n - length + 1)
            s = (tau - k * dt) / dt
            a0 = self.eta[k % length, self.cols]
            b0 = self.deta[k % length, self.cols]
            a1 = self.eta[(k + 1) % length, self.cols]
            b1 = self.deta[(k + 1) % length, self.cols]
            step = np.full(self.m, dt)
            if offset > 0.0 and np.any(recent):
                a0 = np.where(recent, p_n, a0)
                b0 = np.where(recent, v_n, b0)
                a1 = np.where(recent, eta_s, a1)
                b1 = np.where(recent, deta_s, b1)
                step = np.where(recent, offset, step)
                s = np.where(recent, (tau - t_n) / offset, s)
            value, slope = hermite(a0, b0, a1, b1, step, s)
            resid = value - u_ref * (t_s - tau) - xi
            speed = slope + u_ref
            dh = resid / np.where(speed > 0.0, speed, np.inf)
            h = (t_s - tau) + dh
            if np.all(np.abs(dh) <= NEWTON_TOL * (1.0 + np.abs(h))):
                break
        return h
