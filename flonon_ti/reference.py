"""A pure-Python twin of the stepping kernel, for small problems and tests.

The class :class:`Twin` carries the kernel's function names (``flyer_rates``,
``rk4_flyer``, ``check_events``, ``step_formation``, ...) so the two read side
by side.  It implements the same schemes as :mod:`flonon_ti.stepper` (Adams-Bashforth 4
or Adams-Bashforth-Moulton 6 in PEC mode, started by RK4, or RK4 throughout;
the steady past, cubic Hermite knots, the latest-passage root on them, the same
events), written plainly with Python floats and lists so that it can be read
against the paper.  The kernel must agree with it to round-off.  It knows only
the default :class:`~flonon_ti.physics.Physics`.
"""

from __future__ import annotations

import math

import numpy as np

from .forcing import EVERY_FLYER, EVERY_FOLLOWER, KINDS_BY_CODE, KIND_GUST, Gust
from .history import COS_SERIES, RESYNC_STEPS, ROTATION_LIMIT, SIN_SERIES
from .params import FLYER_COLUMNS, FORMATION_COLUMNS, Problem
from .physics import INV_TWO_PI as _INV_TWO_PI
from .rng import STREAM_GUST, gauss

from .schemes import AB4, ABM6, RK4, RK4_TABLEAU, SCHEMES

__all__ = ["reference_run", "Twin"]

_AB6 = ABM6.predictor
_AM6 = ABM6.corrector


def _ab6_sum(v):
    """AB6 on v[0] (newest) .. v[5], added pairwise in the kernel's order."""
    c = _AB6
    return ((c[0] * v[0] + c[1] * v[1]) + (c[2] * v[2] + c[3] * v[3])) + (c[4] * v[4] + c[5] * v[5])


def _am6_known_sum(v):
    """AM6's terms on t_k .. t_{k-4} (v[0] .. v[4]), in the kernel's order."""
    c = _AM6
    return ((c[1] * v[0] + c[2] * v[1]) + (c[3] * v[2] + c[4] * v[3])) + c[5] * v[4]


def _hermite(p0, v0, p1, v1, h, s):
    d = p1 - p0
    c1 = h * v0
    c2 = 3.0 * d - 2.0 * c1 - h * v1
    c3 = -2.0 * d + c1 + h * v1
    return p0 + s * (c1 + s * (c2 + s * c3)), (c1, c2, c3)


def _cos_sin_near(c0, s0, theta0, theta):
    """(cos theta, sin theta) by rotating (cos theta0, sin theta0): the kernel's series, term by term."""
    return _rotate_by(c0, s0, theta0, theta - theta0)


def _rotate_by(c0, s0, theta0, d):
    if d == 0.0:
        return c0, s0
    if abs(d) > ROTATION_LIMIT:
        return math.cos(theta0 + d), math.sin(theta0 + d)
    x = d * d
    x2 = x * x
    x4 = x2 * x2
    S, C = SIN_SERIES, COS_SERIES
    sin_d = ((S[0] + S[1] * x) + x2 * (S[2] + S[3] * x) + x4 * ((S[4] + S[5] * x) + x2 * S[6])) * d
    cos_d = (C[0] + C[1] * x) + x2 * (C[2] + C[3] * x) + x4 * ((C[4] + C[5] * x) + x2 * (C[6] + C[7] * x))
    return c0 * cos_d - s0 * sin_d, s0 * cos_d + c0 * sin_d


def _steady_knot(x0, u0, theta0, omega, t):
    theta = theta0 + omega * t
    return (x0 + u0 * t, u0, theta, omega, math.cos(theta), math.sin(theta))


class _Past:
    """Knots (X, U, theta, theta_rate, cos theta, sin theta) of one flyer, oldest first."""

    def __init__(self, x0, u0, theta0, omega, h, n_knots):
        self.h = h
        self.first = 0                # absolute index of knots[0]
        self.knots = [_steady_knot(x0, u0, theta0, omega, t)
                      for t in ((j - (n_knots - 1)) * h for j in range(n_knots))]
        self.capacity = n_knots
        self.last_uncertified = -1

    def newest(self):
        return self.first + len(self.knots) - 1

    def get(self, j):
        return self.knots[j - self.first]

    def append(self, knot):
        old = self.knots[-1]
        if not _monotone(old[0], old[1], knot[0], knot[1], self.h):
            self.last_uncertified = self.newest()
        self.knots.append(knot)
        if len(self.knots) > self.capacity:
            self.knots.pop(0)
            self.first += 1


def _monotone(x0, u0, x1, u1, h):
    d = x1 - x0
    return d > 0 and u0 >= 0 and u1 >= 0 and (h * u0) ** 2 + (h * u1) ** 2 <= 9 * d * d


def _latest_passage(past, x, newest):
    """(found, j, sigma): latest s <= t_newest with X(s) = x, on the Hermite past."""
    oldest = newest - past.capacity + 1
    oldest = max(oldest, past.first)
    h = past.h
    if x > past.get(newest)[0]:
        return "ahead", 0, 0.0
    tail = max(oldest, past.last_uncertified + 1)
    if tail < newest and x >= past.get(tail)[0]:
        # Scan the increasing tail from the newest interval back.
        j = newest - 1
        while past.get(j)[0] > x:
            j -= 1
        k0, k1 = past.get(j), past.get(j + 1)
        return "found", j, _newton(k0[0], k0[1], k1[0], k1[1], h, x)
    for j in range(min(tail, newest) - 1, oldest - 1, -1):
        k0, k1 = past.get(j), past.get(j + 1)
        s = _latest_root(k0[0], k0[1], k1[0], k1[1], h, x)
        if s is not None:
            return "found", j, s
    return "too_old", 0, 0.0


def _newton(x0, u0, x1, u1, h, x):
    _, (c1, c2, c3) = _hermite(x0, u0, x1, u1, h, 0.0)
    c0 = x0 - x
    d = x1 - x0
    inv_d = 1.0 / d
    tol = 4.0 * 2.220446049250313e-16 * (1.0 + (abs(x) + abs(x0)) * inv_d)
    # One Halley step from the secant root t (its residual in closed form) ...
    t = -c0 * inv_d
    r = t * (t - 1.0) * (c2 + c3 * (t + 1.0))
    dr = c1 + t * (2.0 * c2 + 3.0 * c3 * t)
    ddr = 2.0 * c2 + 6.0 * c3 * t
    den = 2.0 * dr * dr - r * ddr
    step = 2.0 * r * dr / den if den != 0 else math.inf
    s = t - step
    size = abs(step)
    # ... accepted where its error (p''^2/4p'^2 - p'''/6p') step^3 is below round-off,
    valid = den > 0 and dr > 0 and 0 <= s <= 1
    if valid and (0.25 * ddr * ddr + abs(c3) * dr) * size * size * size <= tol * dr * dr:
        return s
    # else one Newton step from it, where that one's error (p''/2p') step^2 is,
    if valid:
        residual = c0 + s * (c1 + s * (c2 + s * c3))
        slope = c1 + s * (2.0 * c2 + 3.0 * s * c3)
        if slope > 0:
            s_newton = s - residual / slope
            moved = abs(s_newton - s)
            if 0 <= s_newton <= 1 and abs(c2 + 3.0 * c3 * s) * moved * moved <= tol * slope:
                return s_newton
    # else safeguarded Newton from the secant root.
    s = min(max(t - r * inv_d, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(12):
        r = c0 + s * (c1 + s * (c2 + s * c3))
        if r == 0:
            break
        if r < 0:
            lo = s
        else:
            hi = s
        dr = c1 + s * (2 * c2 + 3 * s * c3)
        s_new, newton = 0.5 * (lo + hi), False
        if dr > 0:
            trial = s - r / dr
            if lo <= trial <= hi:
                s_new, newton = trial, True
        step = abs(s_new - s)
        # Newton's next error is about (p''/2p') step^2: stop once below round-off.
        converged = step <= tol or (newton and abs(c2 + 3 * c3 * s) * step * step <= tol * dr)
        s = s_new
        if converged:
            break
    return s


def _latest_root(x0, u0, x1, u1, h, x):
    """Latest root of the Hermite piece in [0, 1] (numpy's cubic roots, polished)."""
    _, (c1, c2, c3) = _hermite(x0, u0, x1, u1, h, 0.0)
    roots = np.roots([c3, c2, c1, x0 - x]) if abs(c3) > 0 else np.roots([c2, c1, x0 - x])
    real = [r.real for r in roots if abs(r.imag) < 1e-9 and -1e-12 <= r.real <= 1 + 1e-12]
    return min(max(max(real), 0.0), 1.0) if real else None


def _acts_on(kind, flyer, n):
    return int(kind) != 0 and (int(flyer) in (n, EVERY_FLYER) or (int(flyer) == EVERY_FOLLOWER and n >= 1))


def _applied_force(table, n, t, held=None):
    """The forcing terms on flyer n at t (each kind's record's ``np_value``); ``held``: the Gusts' forces held
    for the step, by term."""
    total = 0.0
    for term, (code, flyer, *numbers) in enumerate(table):
        if not _acts_on(code, flyer, n):
            continue
        kind = KINDS_BY_CODE[int(code)]
        total += held[term] if kind.held else kind.np_value(numbers, t)
    return total


# A Gust's numbers in its row (forcing.Gust.columns).
_GUST_RHO, _GUST_KICK, _GUST_INTENSITY, _GUST_ON = (Gust.column(name) for name in Gust.columns)


# The passage codes (the kernel's PASSAGE_* and CODE_NONFINITE); of several in
# one step, the worst (first here) names the event.
PASSAGE_FOUND = "found"
WORST_FIRST = ("nonfinite", "too_old", "ahead")


class Twin:
    """One formation stepped in plain Python; each method is the kernel's function of the same name.

    State: ``x``, ``u``, ``theta`` (lists over flyers), one :class:`_Past` per
    flyer, the past accelerations (newest first), the event bookkeeping, and
    the saved positions and speeds (n_saves, N).
    """

    def __init__(self, problem: Problem, formation: int = 0):
        e = formation
        form = problem.form[e]
        fl = problem.flyer[e]
        n = problem.n_flyers
        self.problem, self.form, self.n_flyers = problem, form, n
        self.forcing = [tuple(row) for row in problem.forcing[e]]
        self.h = form[FORMATION_COLUMNS["dt"]]
        self.thrust, self.drag = form[FORMATION_COLUMNS["thrust"]], form[FORMATION_COLUMNS["drag"]]
        self.inv_tau = form[FORMATION_COLUMNS["inv_tau"]]
        self.cyclic = form[FORMATION_COLUMNS["cyclic"]] > 0.5
        self.length = form[FORMATION_COLUMNS["length"]]
        self.capacity = problem.history_length
        self.j0 = self.capacity - 1           # knot index of t = 0
        self.x, self.u, self.theta = list(problem.x0[e]), list(problem.u0[e]), list(problem.theta0[e])
        self.omega = [fl[i, FLYER_COLUMNS["omega"]] for i in range(n)]
        self.amp = [fl[i, FLYER_COLUMNS["amplitude"]] for i in range(n)]
        self.inv_mass = [fl[i, FLYER_COLUMNS["inv_mass"]] for i in range(n)]
        self.period_steps = [int(fl[i, FLYER_COLUMNS["period_steps"]]) for i in range(n)]
        # The default law's phase is steady: it turns by phase_step a step (cosine and sine tabulated).
        self.phase_step = [fl[i, FLYER_COLUMNS["phase_step"]] for i in range(n)]
        self.step_turn = [(fl[i, FLYER_COLUMNS["cos_step"]], fl[i, FLYER_COLUMNS["sin_step"]]) for i in range(n)]
        self.past = [_Past(self.x[i], self.u[i], self.theta[i], self.omega[i], self.h, self.capacity)
                     for i in range(n)]
        self.accel_history = [[0.0] * 6 for _ in range(n)]   # newest first
        self.scheme = SCHEMES[problem.method]
        self.start = self.scheme.startup_steps
        self.stride = problem.save_stride
        n_saves = problem.n_steps // self.stride + 1 if self.stride else 1
        self.xs, self.us = np.full((n_saves, n), np.nan), np.full((n_saves, n), np.nan)
        if self.stride:
            self.xs[0], self.us[0] = self.x, self.u
        self.status, self.event_time, self.event_flyer, self.alive = "ok", math.nan, 0, n
        self.flyer_status, self.flyer_event_time = ["ok"] * n, [math.nan] * n
        self.sep_since = [None] * n       # when a pending separation crossed its threshold
        self.seed = int(problem.seed[e])
        self.gusts = [[0.0] * len(self.forcing) for _ in range(n)]   # held force by flyer and term
        self.frozen = False
        # The score (stepper.score_after_step): stopping level (NaN: not tracked), S*, running maximum.
        self.level, self.stable = float(problem.score[e, 0]), float(problem.score[e, 1])
        self.max_score = -math.inf

    def column(self, name):
        """The formation table's entry ``name``."""
        return self.form[FORMATION_COLUMNS[name]]

    def upstream_of(self, i):
        if i > 0:
            return i - 1
        return self.n_flyers - 1 if self.cyclic else -1

    # The right-hand side.

    def wake_from_passage(self, up, t, j, sigma):
        """The wake met at time t from flyer up's passage at t_j + sigma h."""
        h = self.h
        k0, k1 = self.past[up].get(j), self.past[up].get(j + 1)
        offset_up = sigma * (k1[2] - k0[2])    # the steady phase past k0's, as the kernel has it
        rate_up = k0[3]
        heave_up = self.amp[up] * rate_up * _INV_TWO_PI * _rotate_by(k0[4], k0[5], k0[2], offset_up)[0]
        delay = t - ((j - self.j0) + sigma) * h
        return heave_up * math.exp(-delay * self.inv_tau) if self.inv_tau > 0 else heave_up

    def flyer_rates(self, i, t, xi, ui, cos_own, newest_up):
        """(code, dX/dt, dU/dt, dtheta/dt) of flyer i; ``cos_own`` the cosine of its phase there."""
        own_heave = self.amp[i] * self.omega[i] * _INV_TWO_PI * cos_own
        wake, code = 0.0, PASSAGE_FOUND
        up = self.upstream_of(i)
        if up >= 0 and not abs(xi) <= 1e300:
            code = "nonfinite"
        elif up >= 0:
            upstream = self.past[up]
            target = xi - self.length if i == 0 else xi
            code, j, sigma = _latest_passage(upstream, target, newest_up)
            oldest = upstream.get(newest_up - self.capacity + 1)[0]
            if code == "too_old" and oldest - target > upstream.get(newest_up)[0] - oldest:
                code = "nonfinite"        # a whole buffer's span behind in one step: blown up
            if code == PASSAGE_FOUND:
                wake = self.wake_from_passage(up, t, j, sigma)
        rel = own_heave - wake
        a, b = self.thrust, self.drag
        force = _applied_force(self.forcing, i, t, self.gusts[i])
        acc = (a * rel * rel - b * math.sqrt(abs(ui)) * ui + a * force) * self.inv_mass[i]
        return code, ui, acc, self.omega[i]

    # The schemes: each returns (codes, new state, newest acceleration, older ones).

    def rk4_flyer(self, i, t, y, newest_up, own):
        h = self.h
        def at(stage, slope):      # the state h stage on along slope, with its phase's cosine
            return (y[0] + stage * slope[0], y[1] + stage * slope[1],
                    _cos_sin_near(own[4], own[5], own[2], y[2] + stage * slope[2])[0])
        c1, *k1 = self.flyer_rates(i, t, y[0], y[1], own[4], newest_up)
        c2, *k2 = self.flyer_rates(i, t + h / 2, *at(h / 2, k1), newest_up)
        c3, *k3 = self.flyer_rates(i, t + h / 2, *at(h / 2, k2), newest_up)
        c4, *k4 = self.flyer_rates(i, t + h, *at(h, k3), newest_up)
        wt, w = RK4_TABLEAU["b"], h / RK4_TABLEAU["b_denominator"]
        new = [y[m] + w * (wt[0] * k1[m] + wt[1] * k2[m] + wt[2] * k3[m] + wt[3] * k4[m]) for m in range(3)]
        return {c1, c2, c3, c4}, new, k1[1], self.accel_history[i]

    def ab4_flyer(self, i, t, y, newest_up, own, j_now):
        """Adams-Bashforth 4: slopes of X and theta from the knots, of U kept."""
        c1, *k1 = self.flyer_rates(i, t, y[0], y[1], own[4], newest_up)
        p1, p2, p3 = (self.past[i].get(j_now - d) for d in (1, 2, 3))
        f1, f2, f3 = self.accel_history[i][:3]
        c, w = AB4.predictor, self.h / AB4.denominator
        known = [y[0] + w * (c[1] * p1[1] + c[2] * p2[1] + c[3] * p3[1]),
                 y[1] + w * (c[1] * f1 + c[2] * f2 + c[3] * f3),
                 y[2] + w * (c[1] * p1[3] + c[2] * p2[3] + c[3] * p3[3])]
        new = [known[m] + (w * c[0]) * k1[m] for m in range(3)]
        return {c1}, new, k1[1], self.accel_history[i]

    def abm6_flyer(self, i, t, y, newest_up, own, j_now, first, turned):
        """ABM6, PEC: predict (AB6), evaluate at t + h, correct (AM6).

        The acceleration at the prediction is kept as the next step's f_k; on
        the first step after the RK4 start (``first``) f_k is evaluated here.
        """
        h = self.h
        codes = set()
        acc = self.accel_history[i]
        if first:
            c0, _, f_now, _ = self.flyer_rates(i, t, y[0], y[1], own[4], newest_up)
            codes.add(c0)
            acc = [f_now] + acc[:5]
        knots = [self.past[i].get(j_now - d) for d in range(6)]
        slopes = ([kn[1] for kn in knots], acc, [kn[3] for kn in knots])   # of X, U, theta
        w = h / ABM6.denominator
        guess = [y[m] + w * _ab6_sum(slopes[m]) for m in range(3)]
        c1, *kp = self.flyer_rates(i, t + h, guess[0], guess[1], turned[0], newest_up)   # the phase one step on
        codes.add(c1)
        new = [(y[m] + w * _am6_known_sum(slopes[m])) + (w * _AM6[0]) * kp[m] for m in range(3)]
        return codes, new, kp[1], acc

    # Spacings and events.

    def bond(self, i, up, j):
        """Gap at knot j, and the event spacing: in units of the initial wavelength U0 / f_up."""
        kn, ku = self.past[i].get(j), self.past[up].get(j)
        gap = ku[0] - kn[0] + (self.length if i == 0 else 0.0)
        return gap, gap * (ku[3] / (2 * math.pi)) / self.column("reference_speed")

    def period_flown(self, up, j):
        """Distance flyer ``up`` flew in its last prescribed period of whole steps, and those steps."""
        m = self.period_steps[up]
        return self.past[up].get(j)[0] - self.past[up].get(j - m)[0], m

    def physical_spacing(self, i, up, j):
        """The paper's S with the upstream flyer's mean speed over its last period."""
        gap, _ = self.bond(i, up, j)
        flown, m = self.period_flown(up, j)
        return gap * (self.past[up].get(j)[3] / (2 * math.pi)) * (m * self.h) / flown if flown > 0 else 1e300

    def crossing_time(self, t, before, after, thr):
        frac = 1.0 if before == after else min(max((before - thr) / (before - after), 0.0), 1.0)
        return t + frac * self.h

    def contact_time(self, i, up, j):
        """Overtaking within a step: the gap closed at the knot's speeds."""
        h = self.h
        gap, _ = self.bond(i, up, j)
        kn, ku = self.past[i].get(j), self.past[up].get(j)
        thr = max(self.column("collision_gap"),
                  self.column("collision_spacing") * self.column("reference_speed") / (ku[3] / (2 * math.pi)))
        closing = (kn[1] - ku[1]) * h
        frac = min(max((gap - thr) / closing, 0.0), 1.0) if closing > 0 else 1.0
        return (j - self.j0) * h + frac * h

    def passage_event(self, i, code, j_now):
        up, t = self.upstream_of(i), (j_now - self.j0) * self.h
        if code == "nonfinite":
            return "diverged", t + self.h
        if code == "ahead":
            return "collision", self.contact_time(i, up, j_now)
        if self.cyclic:
            return "stall", t + self.h
        if self.physical_spacing(i, up, j_now) > self.column("separation_spacing"):
            return "separation", t + self.h if self.sep_since[i] is None else self.sep_since[i]
        return "history_exceeded", t + self.h

    def record_event(self, kind, i, time):
        if self.status == "ok":
            self.status, self.event_time, self.event_flyer = kind, time, i + 1
        if self.problem.truncate and i >= 1:
            for m in range(i, self.alive):
                self.flyer_status[m], self.flyer_event_time[m] = kind, time
            self.alive = min(self.alive, i)
        else:
            self.flyer_status[i], self.flyer_event_time[i] = kind, time
            self.frozen = True

    def bond_event(self, i, up, t, j_new):
        """Collision or separation of flyer i's bond after the step: (kind or None, time).

        The thresholds are tested as the kernel tests them, as products.
        """
        gap, s = self.bond(i, up, j_new)
        rate_up = self.past[up].get(j_new)[3]
        threshold = self.column("separation_spacing")
        if gap * rate_up < self.column("collision_spacing") * (2 * math.pi * self.column("reference_speed")):
            return "collision", self.crossing_time(t, self.bond(i, up, j_new - 1)[1], s, self.column("collision_spacing"))
        if gap < self.column("collision_gap"):
            return "collision", self.crossing_time(t, self.bond(i, up, j_new - 1)[0], gap, self.column("collision_gap"))
        if self.cyclic:
            return None, t + self.h
        flown, m = self.period_flown(up, j_new)
        beyond = gap * rate_up * (m * self.h) > threshold * (2 * math.pi) * flown if flown > 0 else 1e300 > threshold
        if beyond:
            # Beyond the threshold: a separation once it has stayed there a whole dwell.
            if self.sep_since[i] is None:
                self.sep_since[i] = self.crossing_time(t, self.physical_spacing(i, up, j_new - 1),
                                                       self.physical_spacing(i, up, j_new), threshold)
            if t + self.h - self.sep_since[i] >= self.column("separation_dwell"):
                return "separation", self.sep_since[i]
        else:
            self.sep_since[i] = None
        return None, t + self.h

    def check_events(self, k):
        """Thresholds on spacing, gap and speed after the step from t_k (first flyer wins)."""
        t = k * self.h
        j_new = k + self.j0 + 1
        for i in range(self.alive):
            if self.frozen:
                break
            kn, kb = self.past[i].get(j_new), self.past[i].get(j_new - 1)
            up = self.upstream_of(i)
            kind, time = None, t + self.h
            if up >= 0 and up != i:
                kind, time = self.bond_event(i, up, t, j_new)
            if kind is None and kn[1] <= self.column("stall_speed"):
                kind, time = "stall", self.crossing_time(t, kb[1], kn[1], self.column("stall_speed"))
            if kind is not None:
                self.record_event(kind, i, time)

    # The step.

    def update_gusts(self, i, k):
        """Flyer i's Gust forces for the step from t_k: stationary draw at t_on, then the exact OU update."""
        h = self.h
        t = k * h
        for term, row in enumerate(self.forcing):
            kind, flyer, rho, kick = row[0], row[1], row[_GUST_RHO], row[_GUST_KICK]
            intensity, t_on = row[_GUST_INTENSITY], row[_GUST_ON]
            if int(kind) == KIND_GUST and _acts_on(kind, flyer, i) and t >= t_on:
                xi = gauss(self.seed, k, i, term, STREAM_GUST)
                if k > 0 and (k - 1) * h >= t_on:
                    self.gusts[i][term] = rho * self.gusts[i][term] + kick * xi
                else:
                    self.gusts[i][term] = intensity * xi

    def step_flyer(self, i, k, j_now):
        """Flyer i's step with the problem's scheme: (codes, new state, (cos, sin) of the new phase)."""
        t = k * self.h
        self.update_gusts(i, k)
        newest_up = j_now if i == 0 else j_now + 1
        y = (self.x[i], self.u[i], self.theta[i])
        own = self.past[i].get(j_now)
        theta_next = own[2] + self.phase_step[i]      # the steady phase
        c_step, s_step = self.step_turn[i]
        c, s = own[4] * c_step - own[5] * s_step, own[5] * c_step + own[4] * s_step
        rounding = (theta_next - own[2]) - self.phase_step[i]   # undone, as the kernel does
        turned = (c - s * rounding, s + c * rounding)
        if self.scheme is RK4 or k < self.start:
            codes, new, newest_accel, older = self.rk4_flyer(i, t, y, newest_up, own)
        elif self.scheme is AB4:
            codes, new, newest_accel, older = self.ab4_flyer(i, t, y, newest_up, own, j_now)
        else:
            codes, new, newest_accel, older = self.abm6_flyer(i, t, y, newest_up, own, j_now, k == self.start, turned)
        self.accel_history[i] = [newest_accel] + older[:5]
        new[2] = theta_next
        if codes == {PASSAGE_FOUND} and not (all(abs(v) <= 1e300 for v in new) and abs(new[1]) <= 1e12):
            codes = {"nonfinite"}
        return codes, new, turned

    def append_knot(self, i, k, new, turned):
        self.x[i], self.u[i], self.theta[i] = new
        c, s = turned
        if (k + 1) % RESYNC_STEPS == 0:
            c, s = math.cos(new[2]), math.sin(new[2])
        self.past[i].append((new[0], new[1], new[2], self.omega[i], c, s))

    def step_formation(self, k):
        """Every live flyer from t_k to t_{k+1}, leader first, then the events."""
        j_now = k + self.j0
        i = 0
        while i < self.alive and not self.frozen:
            codes, new, turned = self.step_flyer(i, k, j_now)
            if codes != {PASSAGE_FOUND}:
                worst = next(c for c in WORST_FIRST if c in codes)
                kind, time = self.passage_event(i, worst, j_now)
                self.record_event(kind, i, time)
                break                     # flyers behind wait; a truncated formation still checks events
            self.append_knot(i, k, new, turned)
            i += 1
        if not self.frozen:
            self.check_events(k)

    def score_after_step(self, k):
        """The score after the step from t_k (as the kernel's score_after_step); stop at the level."""
        j_new = k + self.j0 + 1
        wavelength_rate = 2 * math.pi * self.column("reference_speed")
        to_collision = self.stable - self.column("collision_spacing")
        to_separation = self.column("separation_spacing") - self.stable
        worst, who = -1e300, 0
        for i in range(self.alive):
            up = self.upstream_of(i)
            if up >= 0 and up != i:
                now, ku = self.past[i].get(j_new), self.past[up].get(j_new)
                gap = ku[0] - now[0]
                if i == 0:
                    gap += self.length
                spacing = (gap * ku[3]) / wavelength_rate
                bond_score = max((self.stable - spacing) / to_collision, (spacing - self.stable) / to_separation)
                if bond_score > worst:
                    worst, who = bond_score, i
        self.max_score = max(self.max_score, worst)
        if self.max_score >= self.level and self.status == "ok":
            self.status, self.event_time, self.event_flyer = "stopped", (k + 1) * self.h, who + 1
            self.frozen = True

    def save(self, k):
        if not self.frozen and self.stride and (k + 1) % self.stride == 0:
            slot = (k + 1) // self.stride
            self.xs[slot, :self.alive] = self.x[:self.alive]
            self.us[slot, :self.alive] = self.u[:self.alive]

    def run(self) -> dict:
        for k in range(self.problem.n_steps):
            if self.frozen:
                break
            self.step_formation(k)
            if not math.isnan(self.level) and not self.frozen:
                self.score_after_step(k)
            self.save(k)
        if not self.stride:
            self.xs[0, :self.alive], self.us[0, :self.alive] = self.x[:self.alive], self.u[:self.alive]
        return {"X": self.xs, "U": self.us, "status": self.status, "event_time": self.event_time,
                "event_flyer": self.event_flyer, "n_alive": self.flyer_status.count("ok"),
                "flyer_status": self.flyer_status, "flyer_event_time": self.flyer_event_time,
                "max_score": self.max_score if not math.isnan(self.level) else math.nan}


def reference_run(problem: Problem, formation: int = 0) -> dict:
    """Run one formation of ``problem`` with the twin; dimensionless outputs.

    Returns a dict with "X", "U" (n_saves, N) at the problem's save times
    (NaN after an event), "status" (str), "event_time", "event_flyer", "n_alive",
    "flyer_status" (list of str), "flyer_event_time" (list), "max_score" (NaN unless
    stop_at_score is set).
    """
    return Twin(problem, formation).run()
