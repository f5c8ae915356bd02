"""A pure-Python twin of the stepping kernel, for small problems and tests.

It implements the same schemes as :mod:`flonon_ti.stepper` (Adams-Bashforth 4
or Adams-Bashforth-Moulton 6 in PEC mode, started by RK4, or RK4 throughout;
the steady past, cubic Hermite knots, the latest-passage root on them, the same
events), written plainly with Python floats and lists so that it can be read
against the paper.  The kernel must agree with it to round-off.  It knows only
the default :class:`~flonon_ti.physics.Physics`.
"""

from __future__ import annotations

import math

import numpy as np

from .forcing import KIND_AC, KIND_DC, KIND_IMPULSE
from .history import COS_SERIES, RESYNC_STEPS, ROTATION_LIMIT, SIN_SERIES
from .params import FLYER_COLUMNS, FORMATION_COLUMNS, Problem

__all__ = ["reference_run"]

from .schemes import AB4, ABM6, RK4_TABLEAU, SCHEMES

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
    d = theta - theta0
    if abs(d) > ROTATION_LIMIT:
        return math.cos(theta), math.sin(theta)
    d2 = d * d
    sin_d = SIN_SERIES[6]
    for m in range(5, -1, -1):
        sin_d = SIN_SERIES[m] + d2 * sin_d
    sin_d *= d
    cos_d = COS_SERIES[7]
    for m in range(6, -1, -1):
        cos_d = COS_SERIES[m] + d2 * cos_d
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
    tol = 4.0 * 2.220446049250313e-16 * (1.0 + (abs(x) + abs(x0)) / d)
    # One Halley step from the secant root t (its residual in closed form) ...
    t = -c0 * inv_d
    r = t * (t - 1.0) * (c2 + c3 * (t + 1.0))
    dr = c1 + t * (2.0 * c2 + 3.0 * c3 * t)
    ddr = 2.0 * c2 + 6.0 * c3 * t
    den = 2.0 * dr * dr - r * ddr
    step = 2.0 * r * dr / den if den != 0 else math.inf
    s = t - step
    size = abs(step)
    if den > 0 and dr > 0 and 0 <= s <= 1 and (0.25 * ddr * ddr / dr + abs(c3)) * size * size * size <= tol * dr:
        return s
    # ... where its error (p''^2/4p'^2 - p'''/6p') step^3 is below round-off, else Newton.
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


def _applied_force(table, n, t):
    total = 0.0
    for kind, flyer, p0, p1, p2, p3 in table:
        if int(kind) == 0 or int(flyer) != n:
            continue
        if kind == KIND_DC and t >= p1:
            total += p0
        elif kind == KIND_AC and t >= p3:
            total += p0 * math.sin(p1 * t - p2)
        elif kind == KIND_IMPULSE and abs(t - p1) <= p2:
            total += p0 * math.exp(-(t - p1) ** 2 * p3)
    return total


def reference_run(problem: Problem, formation: int = 0) -> dict:
    """Run one formation of ``problem`` with the twin; dimensionless outputs.

    Returns a dict with "X", "U" (n_saves, N) at the problem's save times
    (NaN after an event), "status" (str), "event_time", "event_flyer", "n_alive",
    "flyer_status" (list of str), "flyer_event_time" (list).
    """
    e = formation
    form = problem.form[e]
    fl = problem.flyer[e]
    table = [tuple(row) for row in problem.forcing[e]]
    n = problem.n_flyers
    h = form[FORMATION_COLUMNS["dt"]]
    a, b = form[FORMATION_COLUMNS["thrust"]], form[FORMATION_COLUMNS["drag"]]
    inv_tau = form[FORMATION_COLUMNS["inv_tau"]]
    cyclic = form[FORMATION_COLUMNS["cyclic"]] > 0.5
    length = form[FORMATION_COLUMNS["length"]]
    cap = problem.history_length
    j0 = cap - 1
    x = list(problem.x0[e])
    u = list(problem.u0[e])
    th = list(problem.theta0[e])
    omega = [fl[i, FLYER_COLUMNS["omega"]] for i in range(n)]
    amp = [fl[i, FLYER_COLUMNS["amplitude"]] for i in range(n)]
    inv_m = [fl[i, FLYER_COLUMNS["inv_mass"]] for i in range(n)]
    past = [_Past(x[i], u[i], th[i], omega[i], h, cap) for i in range(n)]
    accel_history = [[0.0] * 6 for _ in range(n)]   # newest first
    start = SCHEMES[problem.method].startup_steps

    stride = problem.save_stride
    n_saves = problem.n_steps // stride + 1 if stride else 1
    xs = np.full((n_saves, n), np.nan)
    us = np.full((n_saves, n), np.nan)
    if stride:
        xs[0], us[0] = x, u
    status, event_time, event_flyer, alive = "ok", math.nan, 0, n
    flyer_status, flyer_event_time = ["ok"] * n, [math.nan] * n
    sep_since = [None] * n          # when a pending separation crossed its threshold
    frozen = False

    def upstream(i):
        if i > 0:
            return i - 1
        return n - 1 if cyclic else -1

    def rates(i, t, xi, ui, thi, newest_up):
        mine = past[i].get(j_now)     # the flyer's knot at t_k (the loop's current step)
        own = amp[i] * omega[i] / (2 * math.pi) * _cos_sin_near(mine[4], mine[5], mine[2], thi)[0]
        wake, code = 0.0, "found"
        up = upstream(i)
        if up >= 0 and not abs(xi) <= 1e300:
            code = "nonfinite"
        elif up >= 0:
            target = xi - length if i == 0 else xi
            code, j, sigma = _latest_passage(past[up], target, newest_up)
            oldest = past[up].get(newest_up - cap + 1)[0]
            if code == "too_old" and oldest - target > past[up].get(newest_up)[0] - oldest:
                code = "nonfinite"        # a whole buffer's span behind in one step: blown up
            if code == "found":
                k0, k1 = past[up].get(j), past[up].get(j + 1)
                theta_up, _ = _hermite(k0[2], k0[3], k1[2], k1[3], h, sigma)
                rate_up = k0[3] + sigma * (k1[3] - k0[3])
                heave_up = amp[up] * rate_up / (2 * math.pi) * _cos_sin_near(k0[4], k0[5], k0[2], theta_up)[0]
                delay = t - ((j - j0) + sigma) * h
                wake = heave_up * math.exp(-delay * inv_tau) if inv_tau > 0 else heave_up
        rel = own - wake
        acc = (a * rel * rel - b * math.sqrt(abs(ui)) * ui + a * _applied_force(table, i, t)) * inv_m[i]
        return code, ui, acc, omega[i]

    def spacing(i, up, knot_index):
        # Event spacing: gap in units of the initial wavelength U0 / f_up.
        kn, ku = past[i].get(knot_index), past[up].get(knot_index)
        gap = ku[0] - kn[0] + (length if i == 0 else 0.0)
        return gap, gap * (ku[3] / (2 * math.pi)) / form[FORMATION_COLUMNS["reference_speed"]]

    def physical_spacing(i, up, knot_index):
        # The paper's S with the upstream flyer's mean speed over its last period.
        kn, ku = past[i].get(knot_index), past[up].get(knot_index)
        gap = ku[0] - kn[0] + (length if i == 0 else 0.0)
        m = max(1, math.floor(2 * math.pi / (omega[up] * h) + 0.5))
        flown = ku[0] - past[up].get(knot_index - m)[0]
        return gap * (ku[3] / (2 * math.pi)) * (m * h) / flown if flown > 0 else 1e300

    def crossing(t, before, after, thr):
        frac = 1.0 if before == after else min(max((before - thr) / (before - after), 0.0), 1.0)
        return t + frac * h

    def contact_time(i, up, j):
        # Overtaking within a step: the gap closed at the knot's speeds.
        gap, _ = spacing(i, up, j)
        kn, ku = past[i].get(j), past[up].get(j)
        thr = max(form[FORMATION_COLUMNS["collision_gap"]],
                  form[FORMATION_COLUMNS["collision_spacing"]] * form[FORMATION_COLUMNS["reference_speed"]] / (ku[3] / (2 * math.pi)))
        closing = (kn[1] - ku[1]) * h
        frac = min(max((gap - thr) / closing, 0.0), 1.0) if closing > 0 else 1.0
        return (j - j0) * h + frac * h

    def passage_event(i, code, j_now):
        up, t = upstream(i), (j_now - j0) * h
        if code == "nonfinite":
            return "diverged", t + h
        if code == "ahead":
            return "collision", contact_time(i, up, j_now)
        if cyclic:
            return "stall", t + h
        if physical_spacing(i, up, j_now) > form[FORMATION_COLUMNS["separation_spacing"]]:
            return "separation", t + h if sep_since[i] is None else sep_since[i]
        return "history_exceeded", t + h

    def event(kind, i, time):
        nonlocal status, event_time, event_flyer, alive, frozen
        if status == "ok":
            status, event_time, event_flyer = kind, time, i + 1
        if problem.truncate and i >= 1:
            for m in range(i, alive):
                flyer_status[m], flyer_event_time[m] = kind, time
            alive = min(alive, i)
        else:
            flyer_status[i], flyer_event_time[i] = kind, time
            frozen = True

    for k in range(problem.n_steps):
        if frozen:
            break
        t = k * h
        j_now = k + j0
        i = 0
        while i < alive and not frozen:
            up = upstream(i)
            newest_up = j_now if i == 0 else j_now + 1
            y = (x[i], u[i], th[i])
            if problem.method == "rk4" or k < start:
                c1, *k1 = rates(i, t, *y, newest_up)
                c2, *k2 = rates(i, t + h / 2, *(y[m] + h / 2 * k1[m] for m in range(3)), newest_up)
                c3, *k3 = rates(i, t + h / 2, *(y[m] + h / 2 * k2[m] for m in range(3)), newest_up)
                c4, *k4 = rates(i, t + h, *(y[m] + h * k3[m] for m in range(3)), newest_up)
                codes = {c1, c2, c3, c4}
                wt, w = RK4_TABLEAU["b"], h / RK4_TABLEAU["b_denominator"]
                new = [y[m] + w * (wt[0] * k1[m] + wt[1] * k2[m] + wt[2] * k3[m] + wt[3] * k4[m]) for m in range(3)]
                newest_accel, older = k1[1], accel_history[i]
            elif problem.method == "ab4":
                # Adams-Bashforth 4: slopes of X and theta from the knots, of U kept.
                c1, *k1 = rates(i, t, *y, newest_up)
                codes = {c1}
                p1, p2, p3 = (past[i].get(j_now - d) for d in (1, 2, 3))
                f1, f2, f3 = accel_history[i][:3]
                c, w = AB4.predictor, h / AB4.denominator
                new = [y[0] + w * (c[0] * k1[0] + c[1] * p1[1] + c[2] * p2[1] + c[3] * p3[1]),
                       y[1] + w * (c[0] * k1[1] + c[1] * f1 + c[2] * f2 + c[3] * f3),
                       y[2] + w * (c[0] * k1[2] + c[1] * p1[3] + c[2] * p2[3] + c[3] * p3[3])]
                newest_accel, older = k1[1], accel_history[i]
            else:
                # ABM6, PEC: predict (AB6), evaluate at t + h, correct (AM6); the
                # acceleration at the prediction is kept as the next step's f_k.
                codes = set()
                acc = accel_history[i]
                if k == start:
                    c0, _, f_now, _ = rates(i, t, *y, newest_up)
                    codes.add(c0)
                    acc = [f_now] + acc[:5]
                knots = [past[i].get(j_now - d) for d in range(6)]
                slopes = ([kn[1] for kn in knots], acc, [kn[3] for kn in knots])   # of X, U, theta
                w = h / ABM6.denominator
                guess = [y[m] + w * _ab6_sum(slopes[m]) for m in range(3)]
                c1, *kp = rates(i, t + h, *guess, newest_up)
                codes.add(c1)
                new = [(y[m] + w * _am6_known_sum(slopes[m])) + (w * _AM6[0]) * kp[m] for m in range(3)]
                newest_accel, older = kp[1], acc
            accel_history[i] = [newest_accel] + older[:5]
            if codes == {"found"} and not (all(abs(v) <= 1e300 for v in new) and abs(new[1]) <= 1e12):
                codes = {"nonfinite"}
            if codes != {"found"}:
                worst = next(c for c in ("nonfinite", "too_old", "ahead") if c in codes)
                kind, time = passage_event(i, worst, j_now)
                event(kind, i, time)
                break
            x[i], u[i], th[i] = new
            old = past[i].get(j_now)
            if (k + 1) % RESYNC_STEPS == 0:
                c, s = math.cos(new[2]), math.sin(new[2])
            else:
                c, s = _cos_sin_near(old[4], old[5], old[2], new[2])
            past[i].append((new[0], new[1], new[2], omega[i], c, s))
            i += 1
        if not frozen:
            j_new = j_now + 1
            for i in range(alive):
                if frozen:
                    break
                kn, kb = past[i].get(j_new), past[i].get(j_new - 1)
                up = upstream(i)
                kind, time = None, t + h
                if up >= 0 and up != i:
                    gap, s = spacing(i, up, j_new)
                    gap0, s0 = spacing(i, up, j_new - 1)
                    threshold = form[FORMATION_COLUMNS["separation_spacing"]]
                    if s < form[FORMATION_COLUMNS["collision_spacing"]]:
                        kind, time = "collision", crossing(t, s0, s, form[FORMATION_COLUMNS["collision_spacing"]])
                    elif gap < form[FORMATION_COLUMNS["collision_gap"]]:
                        kind, time = "collision", crossing(t, gap0, gap, form[FORMATION_COLUMNS["collision_gap"]])
                    elif not cyclic and physical_spacing(i, up, j_new) > threshold:
                        # Beyond the threshold: a separation once it has stayed there a whole dwell.
                        if sep_since[i] is None:
                            sep_since[i] = crossing(t, physical_spacing(i, up, j_new - 1),
                                                    physical_spacing(i, up, j_new), threshold)
                        if t + h - sep_since[i] >= form[FORMATION_COLUMNS["separation_dwell"]]:
                            kind, time = "separation", sep_since[i]
                    elif not cyclic:
                        sep_since[i] = None
                if kind is None and kn[1] <= form[FORMATION_COLUMNS["stall_speed"]]:
                    kind, time = "stall", crossing(t, kb[1], kn[1], form[FORMATION_COLUMNS["stall_speed"]])
                if kind is not None:
                    event(kind, i, time)
        if not frozen and stride and (k + 1) % stride == 0:
            slot = (k + 1) // stride
            xs[slot, :alive] = x[:alive]
            us[slot, :alive] = u[:alive]
    if not stride:
        xs[0, :alive], us[0, :alive] = x[:alive], u[:alive]
    return {"X": xs, "U": us, "status": status, "event_time": event_time,
            "event_flyer": event_flyer, "n_alive": flyer_status.count("ok"),
            "flyer_status": flyer_status, "flyer_event_time": flyer_event_time}
