"""The past of every flyer: ring buffers of knots and the delay root on them.

Each flyer keeps, at every step time t_j, a knot (X, U, theta, dtheta/dt,
cos theta, sin theta).  The cosine and sine let every phase within a step of a
knot be had by a rotation through the small angle from it (a short
polynomial) instead of a cosine call: the heave speeds need one per flyer and
evaluation, and they were the costliest part of a flyer-step.  A steady
phase (the default law) turns by the same angle every step, so the new knot's
cosine and sine come from that angle's, tabulated, with no series
(:func:`turn_by_step`).  The past between knots is the cubic Hermite interpolant of X (with U as its slope)
and of the flapping phase theta (with its rate; a steady phase's is linear to
its knots' rounding, and the kernel takes it linear), so the wake a follower meets
is taken from the upstream flyer's *recorded* kinematics, whatever they were.

The follower meets the wake where the upstream flyer passed its current
position x: the latest s with X_up(s) = x ("erase and replace").  That root is
solved on the interpolant to round-off.  Knots are indexed by an absolute
integer j (time t_j = (j - j0) dt); knot j lives in ring slot j mod L.

Latest-passage logic: every flyer records the newest interval whose Hermite
piece is not certified monotone (Fritsch-Carlson test).  After it, X_up is
strictly increasing, so a root found there by walking from the last root is
the only one and hence the latest.  Older roots (the upstream flyer moved
backwards) are searched interval by interval from the newest, splitting each
cubic at its turning points.

Codes: PASSAGE_FOUND; PASSAGE_AHEAD when the upstream flyer has not yet reached
x in the known past (a delay shorter than the newest knot: contact);
PASSAGE_TOO_OLD when x lies before the oldest knot kept (the buffer is too
short for this delay).  The kernel turns the last two into events.
"""

from typing import NamedTuple

import numpy as np

from .backend import ti

__all__ = ["PASSAGE_FOUND", "PASSAGE_AHEAD", "PASSAGE_TOO_OLD", "NEWTON_ITERATIONS", "BISECTIONS",
           "Past", "LANES", "KNOT_SIZE", "lane_f64", "lane_i32", "lane_row", "lane_place", "flyer_entries", "put_flyer_entries", "in_lanes", "by_formation", "halley_step", "newton_after_halley", "rotation_series", "flyer_row", "ring_base", "ring_slot", "knot", "ring_entry", "put_knot", "find_passage", "phase_offset_at", "certified_monotone",
           "ROTATION_LIMIT", "RESYNC_STEPS", "cos_sin_near", "rotate_by", "turn_by_step"]

PASSAGE_FOUND, PASSAGE_AHEAD, PASSAGE_TOO_OLD = 0, 1, 2
NEWTON_ITERATIONS = 12   # safeguarded Newton, where one Halley step does not suffice
BISECTIONS = 64          # rare non-monotone path: bisection to the last bit
EPS = 2.220446049250313e-16
KNOT_SIZE = 6            # X, U, theta, dtheta/dt, cos theta, sin theta
# Formations stepped side by side by the lockstep kernel, and the knot layout
# of its runs (Past.lanes): 8 doubles, one AVX-512 register.
LANES = 8
lane_f64 = ti.types.vector(LANES, ti.f64)
lane_i32 = ti.types.vector(LANES, ti.i32)
# Rotations by at most this angle use the Taylor series below (error under
# 1e-17); a larger one (a huge step or phase rate) calls cos and sin.
ROTATION_LIMIT = 0.5
# Every this many steps a knot's cosine and sine are computed afresh, so that
# rounding does not accumulate from rotation to rotation.  A power of two, so
# the kernel tests it with a mask.
RESYNC_STEPS = 64
assert RESYNC_STEPS & (RESYNC_STEPS - 1) == 0
# Taylor coefficients of sin(d)/d and cos(d) in d^2, to d^13 and d^14.
SIN_SERIES = (1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0, -1.0 / 39916800.0,
              1.0 / 6227020800.0)
COS_SERIES = (1.0, -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0,
              -1.0 / 87178291200.0)


@ti.func
def hermite_coefficients(p0, v0, p1, v1, h):
    """Power-form coefficients of the cubic Hermite piece on sigma in [0, 1]."""
    d = p1 - p0
    c1 = h * v0
    c2 = 3.0 * d - 2.0 * c1 - h * v1
    c3 = -2.0 * d + c1 + h * v1
    return p0, c1, c2, c3


@ti.func
def hermite_value(p0, v0, p1, v1, h, s):
    """Cubic Hermite interpolant at sigma = s (values p, slopes v, step h)."""
    a0, a1, a2, a3 = hermite_coefficients(p0, v0, p1, v1, h)
    return a0 + s * (a1 + s * (a2 + s * a3))


@ti.func
def certified_monotone(x0, u0, x1, u1, h):
    """Fritsch-Carlson: the Hermite piece is strictly increasing."""
    d = x1 - x0
    ok = 0
    if d > 0.0 and u0 >= 0.0 and u1 >= 0.0:
        if (h * u0) ** 2 + (h * u1) ** 2 <= 9.0 * d * d:
            ok = 1
    return ok


@ti.func
def halley_step(x0, u0, x1, u1, h, x):
    """The delay root's first try on a piece: one Halley step from the secant root.

    Returns (a1, a2, a3, c0, inv_d, tol, t, r, sigma, valid, accepted): the
    piece's coefficients (c0 = a0 - x), 1 / (x1 - x0), the tolerance, the
    secant root t and its residual r, the Halley root sigma, 1 where it is a
    Halley root within the piece, and 1 where it is also accurate to what the
    data's rounding allows.  Free of branches, so that the lockstep kernel
    runs it for eight formations at once.
    """
    a0, a1, a2, a3 = hermite_coefficients(x0, u0, x1, u1, h)
    c0 = a0 - x
    d = x1 - x0
    inv_d = 1.0 / d
    tol = 4.0 * EPS * (1.0 + (ti.abs(x) + ti.abs(x0)) * inv_d)
    # The secant root t leaves the residual r = t (t - 1) (a2 + a3 (t + 1)).
    # The root is on the kernel's critical path: a gently curved piece (the
    # common case) needs just one Halley step from t.
    t = -c0 * inv_d
    r = t * (t - 1.0) * (a2 + a3 * (t + 1.0))
    dr = a1 + t * (2.0 * a2 + 3.0 * a3 * t)
    ddr = 2.0 * a2 + 6.0 * a3 * t
    den = 2.0 * dr * dr - r * ddr
    step = 2.0 * r * dr / den
    sigma = t - step
    # Halley's error is about (p''^2 / 4 p'^2 - p''' / 6 p') step^3 (dr > 0: no division).
    size = ti.abs(step)
    valid = (den > 0.0) & (dr > 0.0) & (sigma >= 0.0) & (sigma <= 1.0)
    accepted = valid & ((0.25 * ddr * ddr + ti.abs(a3) * dr) * size * size * size <= tol * dr * dr)
    return a1, a2, a3, c0, inv_d, tol, t, r, sigma, valid, accepted


@ti.func
def newton_after_halley(a1, a2, a3, c0, tol, sigma, valid):
    """The delay root's second try: one Newton step from a Halley root not accurate enough.

    On a strongly curved piece (a long step, a hard flap) Halley's cubic
    error from the secant root can exceed round-off; one Newton step from its
    root then squares it.  Returns (sigma, accepted): accepted where the
    step stays in the piece and its error, about (p''/2p') step^2, is below
    ``tol``.  Free of branches, as :func:`halley_step`.
    """
    residual = c0 + sigma * (a1 + sigma * (a2 + sigma * a3))
    slope = a1 + sigma * (2.0 * a2 + 3.0 * sigma * a3)
    s = sigma - residual / slope
    moved = ti.abs(s - sigma)
    accepted = valid & (slope > 0.0) & (s >= 0.0) & (s <= 1.0) \
        & (ti.abs(a2 + 3.0 * a3 * sigma) * moved * moved <= tol * slope)
    return s, accepted


@ti.func
def monotone_root(x0, u0, x1, u1, h, x):
    """sigma in [0, 1] with Hermite(sigma) = x on a certified increasing piece.

    One Halley step from the secant root where that is accurate to what the
    data's rounding allows (round-off on the interpolant), else one Newton
    step from it (:func:`newton_after_halley`), else safeguarded Newton
    from the secant root, which stops when its step is below that.
    """
    a1, a2, a3, c0, inv_d, tol, t, r, s, valid, accepted = halley_step(x0, u0, x1, u1, h, x)
    if not accepted:
        s_newton, accepted = newton_after_halley(a1, a2, a3, c0, tol, s, valid)
        if accepted:
            s = s_newton
    iterations = NEWTON_ITERATIONS
    if accepted:
        iterations = 0
    if iterations > 0:
        s = ti.min(ti.max(t - r * inv_d, 0.0), 1.0)   # one chord step on the secant root
    lo = 0.0
    hi = 1.0
    for _ in range(iterations):
        r = c0 + s * (a1 + s * (a2 + s * a3))
        if r == 0.0:
            break
        if r < 0.0:
            lo = s
        else:
            hi = s
        dr = a1 + s * (2.0 * a2 + 3.0 * s * a3)
        s_new = 0.5 * (lo + hi)
        newton = 0
        if dr > 0.0:
            trial = s - r / dr
            if trial >= lo and trial <= hi:
                s_new = trial
                newton = 1
        step = ti.abs(s_new - s)
        # After a Newton step the error is about (p''/2p') step^2: stop once
        # that is below round-off, without paying for one more iteration.
        converged = step <= tol
        if newton == 1 and ti.abs(a2 + 3.0 * a3 * s) * step * step <= tol * dr:
            converged = True
        s = s_new
        if converged:
            break
    return s


@ti.func
def latest_root_in_piece(x0, u0, x1, u1, h, x):
    """Latest sigma in [0, 1] with Hermite(sigma) = x on any piece, or -1.

    The cubic is split at its turning points into monotone parts, taken from
    the last; the root is bracketed and bisected to the last bit.
    """
    a0, a1, a2, a3 = hermite_coefficients(x0, u0, x1, u1, h)
    c0 = a0 - x
    # Turning points: roots of a1 + 2 a2 s + 3 a3 s^2 inside (0, 1).
    t1 = 2.0
    t2 = 2.0
    qa = 3.0 * a3
    qb = 2.0 * a2
    if ti.abs(qa) > 1e-300:
        disc = qb * qb - 4.0 * qa * a1
        if disc > 0.0:
            sq = ti.sqrt(disc)
            ra = (-qb - sq) / (2.0 * qa)
            rb = (-qb + sq) / (2.0 * qa)
            t1 = ti.min(ra, rb)
            t2 = ti.max(ra, rb)
    elif ti.abs(qb) > 1e-300:
        t1 = -a1 / qb
    found = -1.0
    # Breakpoints 0 <= b0 < b1 < b2 < b3 = 1 (turning points outside (0,1) collapse).
    b1 = ti.min(ti.max(t1, 0.0), 1.0)
    b2 = ti.min(ti.max(t2, 0.0), 1.0)
    for part in range(3):
        if found < 0.0:
            lo = b2
            hi = 1.0
            if part == 1:
                lo = b1
                hi = b2
            elif part == 2:
                lo = 0.0
                hi = b1
            if hi > lo:
                flo = c0 + lo * (a1 + lo * (a2 + lo * a3))
                fhi = c0 + hi * (a1 + hi * (a2 + hi * a3))
                if fhi == 0.0:
                    found = hi
                elif flo * fhi <= 0.0:
                    for _ in range(BISECTIONS):
                        mid = 0.5 * (lo + hi)
                        fm = c0 + mid * (a1 + mid * (a2 + mid * a3))
                        if (fm > 0.0) == (fhi > 0.0):
                            hi = mid
                            fhi = fm
                        else:
                            lo = mid
                    found = hi
    return found


@ti.func
def ring_base(j_newest, length):
    """Absolute index of ring slot 0 in the lap holding the newest knot, j_newest.

    Every knot kept is at most a buffer length older than j_newest, so it
    lies within one lap before this base: see :func:`ring_slot`.
    """
    return j_newest - ti.raw_mod(j_newest, length)   # (j >= 0: C's remainder is Python's)


class Past(NamedTuple):
    """Every flyer's ring of knots, as the kernel sees it (a compile-time record).

    ``knots`` is one flat array in one of two layouts (``lanes``):

    * 1: vec6 knots, flyer (e, n)'s ring at rows (e N + n) L ...: a
      one-dimensional array's address needs no shape, so a knot's six
      stores share one address instead of reloading the shapes after each
      store (the compiler cannot rule out that a store changed them).
    * LANES (the lockstep kernel's runs): formations in groups of LANES, and
      each of a knot's six numbers one vector of the group's LANES formations,
      at rows ((g N + n) L + slot) 6 + c for formation g LANES + m, lane m.
      The lockstep kernel reads a group's knot as six vector loads, where
      the first layout needs six gathers.
    """

    knots: object      # the knots (X, U, theta, dtheta/dt, cos theta, sin theta), laid out as ``lanes`` says
    flyers: object     # N
    length: object     # L
    lanes: int = 1     # 1 or LANES


def in_lanes(values):
    """A NumPy array with formations first, (E, ...), in layout LANES: (ceil(E / LANES) R, LANES).

    Row g R + r holds entry r of the rest, flattened, for formations g LANES ...
    (g + 1) LANES - 1 (zeros past the last one): for the knots, (E N L, 6)
    as (E, N L 6), row ((g N + n) L + slot) 6 + c, as :func:`lane_row` has it.
    """
    n_formations = values.shape[0]
    groups = -(-n_formations // LANES)
    flat = values.reshape(n_formations, -1)
    padded = np.zeros((groups * LANES, flat.shape[1]), dtype=flat.dtype)
    padded[:n_formations] = flat
    return np.ascontiguousarray(padded.reshape(groups, LANES, -1).transpose(0, 2, 1)).reshape(-1, LANES)


def by_formation(lanes, n_formations):
    """The inverse of :func:`in_lanes`: (E, R)."""
    rows = lanes.shape[0] * LANES // (-(-n_formations // LANES) * LANES)
    grouped = lanes.reshape(-1, rows, LANES).transpose(0, 2, 1).reshape(-1, rows)
    return np.ascontiguousarray(grouped[:n_formations])


@ti.func
def flyer_row(hist: ti.template(), e, who):
    """Flyer (e, who)'s row in the flat per-flyer arrays (flyers of formation e at rows e N ...)."""
    return e * hist.flyers + who


@ti.func
def ring_row(hist: ti.template(), e, who, slot, length):
    """Row of flyer (e, who)'s ring slot in the flat knot array (layout 1)."""
    return flyer_row(hist, e, who) * length + slot


@ti.func
def lane_row(hist: ti.template(), group, who, slot, length):
    """Row of the X vector of the knot in ring slot ``slot`` of flyer ``who`` of group ``group``'s formations (layout LANES)."""
    return ((group * hist.flyers + who) * length + slot) * KNOT_SIZE


@ti.func
def ring_slot(j, length, base):
    """The ring slot of knot j (absolute index): j - base, wrapped once.

    ``base`` is :func:`ring_base` of the newest knot, so every knot kept
    (from a buffer length before the newest) lies in the lap before it or
    in its own: one test, and free of integer division.
    """
    slot = j - base
    if slot < 0:
        slot += length
    return slot


@ti.func
def lane_place(hist: ti.template(), e, who, rows):
    """(first row, lane) of flyer (e, who)'s ``rows`` rows in a per-flyer array in layout LANES (e >= 0)."""
    return (ti.raw_div(e, LANES) * hist.flyers + who) * rows, ti.raw_mod(e, LANES)


@ti.func
def flyer_entries(hist: ti.template(), array: ti.template(), e, who, size: ti.template()):
    """Flyer (e, who)'s ``size`` numbers in a per-flyer array laid out as the knots (:class:`Past`).

    Layout 1: a vector (or, size 0, a number) at row e N + who.  Layout
    LANES: lane e mod LANES of the vectors at rows ((e div LANES) N + who) size ...
    """
    if ti.static(hist.lanes == 1):
        return array[flyer_row(hist, e, who)]
    else:
        row, lane = lane_place(hist, e, who, ti.static(max(size, 1)))
        if ti.static(size == 0):
            return array[row][lane]
        else:
            return ti.Vector([array[row + c][lane] for c in ti.static(range(size))])


@ti.func
def put_flyer_entries(hist: ti.template(), array: ti.template(), e, who, size: ti.template(), value):
    """Store ``value`` as flyer (e, who)'s ``size`` numbers (:func:`flyer_entries`)."""
    if ti.static(hist.lanes == 1):
        array[flyer_row(hist, e, who)] = value
    else:
        row, lane = lane_place(hist, e, who, ti.static(max(size, 1)))
        if ti.static(size == 0):
            array[row][lane] = value
        else:
            for c in ti.static(range(size)):
                array[row + c][lane] = value[c]


@ti.func
def knot(hist: ti.template(), e, who, j, length, base):
    """Knot j (absolute index) of flyer ``who``: (X, U, theta, theta_rate, cos theta, sin theta)."""
    slot = ring_slot(j, length, base)
    if ti.static(hist.lanes == 1):
        return hist.knots[ring_row(hist, e, who, slot, length)]
    else:
        row, lane = lane_place(hist, e, who, length * KNOT_SIZE)
        return ti.Vector([hist.knots[row + slot * KNOT_SIZE + c][lane] for c in ti.static(range(KNOT_SIZE))])


@ti.func
def ring_entry(array: ti.template(), e, who, j, length, base):
    """Entry j (absolute index) of an (E, N, L) ring array such as the amplitudes."""
    return array[e, who, ring_slot(j, length, base)]


@ti.func
def put_knot(hist: ti.template(), e, who, slot, length, value):
    """Store ``value`` in flyer (e, who)'s ring slot."""
    if ti.static(hist.lanes == 1):
        hist.knots[ring_row(hist, e, who, slot, length)] = value
    else:
        row, lane = lane_place(hist, e, who, length * KNOT_SIZE)
        for c in ti.static(range(KNOT_SIZE)):
            hist.knots[row + slot * KNOT_SIZE + c][lane] = value[c]


@ti.func
def find_passage(hist: ti.template(), e, up, x, newest, oldest, guess, last_uncertified, length, base, h):
    """Latest passage of flyer ``up`` through position x, between knots ``oldest`` and ``newest``.

    Returns (code, j, sigma, k0, k1): the root is at t_j + sigma h in the
    interval [j, j+1], whose knots are k0 and k1.  ``guess`` is the interval
    of the previous root, where the walk starts (it moves a knot or so).
    ``oldest`` is the oldest knot the ring still holds, or a later one.
    """
    code = PASSAGE_FOUND
    lo = ti.max(oldest, last_uncertified + 1)
    j = ti.min(ti.max(guess, lo), newest - 1)
    sigma = 0.0
    k0 = knot(hist, e, up, j, length, base)
    k1 = knot(hist, e, up, j + 1, length, base)
    if lo < newest:
        # Monotone tail: walk to the bracketing interval, then Newton.
        while k1[0] < x and j + 1 < newest:
            j += 1
            k0 = k1
            k1 = knot(hist, e, up, j + 1, length, base)
        if k1[0] < x:
            code = PASSAGE_AHEAD
        else:
            while k0[0] > x and j > lo:
                j -= 1
                k1 = k0
                k0 = knot(hist, e, up, j, length, base)
            if k0[0] > x:
                code = PASSAGE_TOO_OLD
            else:
                sigma = monotone_root(k0[0], k0[1], k1[0], k1[1], h, x)
    else:
        code = PASSAGE_TOO_OLD
    if code == PASSAGE_TOO_OLD:
        if knot(hist, e, up, newest, length, base)[0] < x:
            code = PASSAGE_AHEAD
        else:
            # Before the certified tail: the upstream flyer moved backwards (or
            # the delay exceeds the buffer).  Search older pieces from the newest.
            jj = ti.min(lo, newest) - 1
            while jj >= oldest and code == PASSAGE_TOO_OLD:
                a = knot(hist, e, up, jj, length, base)
                b = knot(hist, e, up, jj + 1, length, base)
                s = latest_root_in_piece(a[0], a[1], b[0], b[1], h, x)
                if s >= 0.0:
                    code = PASSAGE_FOUND
                    j = jj
                    sigma = s
                    k0 = a
                    k1 = b
                jj -= 1
    return code, j, sigma, k0, k1


@ti.func
def cos_sin_near(c0, s0, theta0, theta):
    """(cos theta, sin theta) from (cos theta0, sin theta0) by rotating through theta - theta0."""
    return rotate_by(c0, s0, theta0, theta - theta0)


@ti.func
def rotation_series(c0, s0, d):
    """(cos, sin) of an angle d past one whose are (c0, s0), by the series (|d| <= ROTATION_LIMIT).

    Estrin's scheme in x = d^2: the rotation is on the critical path, and
    pairs of terms evaluated side by side halve Horner's chain of products.
    Free of branches, so that the lockstep kernel runs it for eight lanes.
    """
    x = d * d
    x2 = x * x
    x4 = x2 * x2
    S, C = SIN_SERIES, COS_SERIES
    sin_d = ((S[0] + S[1] * x) + x2 * (S[2] + S[3] * x) + x4 * ((S[4] + S[5] * x) + x2 * S[6])) * d
    cos_d = (C[0] + C[1] * x) + x2 * (C[2] + C[3] * x) + x4 * ((C[4] + C[5] * x) + x2 * (C[6] + C[7] * x))
    return c0 * cos_d - s0 * sin_d, s0 * cos_d + c0 * sin_d


@ti.func
def rotate_by(c0, s0, theta0, d):
    """(cos, sin) of theta0 + d from (cos theta0, sin theta0): a rotation through the small angle d."""
    c = c0
    s = s0
    if d == 0.0:
        pass    # the knot's own phase (AB4's one evaluation, the first RK4 stage): nothing to rotate
    elif ti.abs(d) <= ROTATION_LIMIT:
        c, s = rotation_series(c0, s0, d)
    else:
        c = ti.cos(theta0 + d)
        s = ti.sin(theta0 + d)
    return c, s


@ti.func
def turn_by_step(c0, s0, theta0, theta1, step, cos_step, sin_step):
    """(cos, sin) of theta1 = theta0 + step as rounded, from those of theta0 and of ``step``.

    A steady phase turns by the same ``step`` every step, so its cosine and
    sine are tabulated and no series is needed.  The rounding of theta0 +
    step is exact to undo (theta1 - theta0 and its difference from step are
    both exact): a first-order turn by it keeps the cosine and sine those of
    the stored phase (its square, below 1e-26, is far below round-off).
    """
    c = c0 * cos_step - s0 * sin_step
    s = s0 * cos_step + c0 * sin_step
    rounding = (theta1 - theta0) - step
    return c - s * rounding, s + c * rounding


@ti.func
def phase_offset_at(k0, k1, sigma, h):
    """Flapping phase past knot k0's, and phase rate, at t_j + sigma h between knots k0, k1.

    The phase is Hermite-interpolated with its rate as slope (exact for any
    constant frequency); the rate is linear between knots (exact for linear
    frequency sweeps), since it only sets the wake's amplitude.  The offset
    from k0's phase is the interpolant without its constant term: it is what
    the rotation needs, one addition sooner and without the cancellation of
    two large phases.
    """
    _, a1, a2, a3 = hermite_coefficients(k0[2], k0[3], k1[2], k1[3], h)
    offset = sigma * (a1 + sigma * (a2 + sigma * a3))
    rate = k0[3] + sigma * (k1[3] - k0[3])
    return offset, rate
