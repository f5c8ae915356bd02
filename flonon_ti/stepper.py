"""The stepping kernel: Adams-Bashforth 4 (or ABM6, or RK4) for every flyer of every formation.

One launch advances ``n_steps`` steps.  The outer loop runs formations in
parallel (one thread each, so results are bitwise independent of the batch and
of the thread count); inside, flyers are stepped in order 1..N.  Because the
coupling is one-way, flyer n-1 has finished the step before flyer n starts it,
so the follower's evaluations (at t for AB4, at t + dt for ABM6, up to t + dt
for the RK4 stages) read an upstream past that already reaches t + dt: a delay
shorter than a step (near contact) is resolved on the same Hermite
interpolant, exactly.
Only the cyclic leader reads flyer N's past up to t; needing more means
contact, and ends the formation.

State per flyer: (X, U, theta), theta the flapping phase; the knot appended to
the history after each step also records d(theta)/dt (and, in ``amp_hist``,
the amplitude, when a Physics law varies it).  Events (collision,
separation, stall, diverged) are checked at step ends; the crossing time of a
threshold is interpolated linearly within the step.

For the paper's model ``lockstep.py`` steps eight formations side by side in
one thread instead, with the same results, and hands this code a formation
that leaves its common path.
"""

import math
from typing import NamedTuple

import numpy as np

from . import outcomes
from .backend import maps_own_threads, ti
from .forcing import EVERY_FLYER, EVERY_FOLLOWER, FORCING_KINDS, KIND_GUST
from .history import (
    PASSAGE_AHEAD, PASSAGE_FOUND, PASSAGE_TOO_OLD, RESYNC_STEPS, certified_monotone, cos_sin_near, find_passage,
    Past, flyer_entries, flyer_row, knot, lane_place, phase_offset_at, put_flyer_entries, put_knot, ring_base,
    ring_entry, rotate_by, turn_by_step,
)
from .params import FLYER_COLUMNS, FORMATION_COLUMNS
from .rng import STREAM_GUST, ti_gauss
from .schemes import AB4, ABM6, CODES, RK4, RK4_TABLEAU, SCHEMES

__all__ = ["advance", "KernelArrays", "STATUS_NAMES", "STATUS_OK", "STATUS_COLLISION", "STATUS_SEPARATION",
           "STATUS_STALL", "STATUS_DIVERGED", "STATUS_HISTORY", "NOT_PENDING", "STATUS_COLUMNS", "STATS_NAMES", "ORDER", "METHODS"]

# The schemes (coefficients, start-up, order) are data in flonon_ti.schemes.
METHODS = {name: scheme.code for name, scheme in SCHEMES.items()}
METHOD_AB4, METHOD_RK4, METHOD_ABM6 = AB4.code, RK4.code, ABM6.code
ORDER = {name: scheme.observed_order for name, scheme in SCHEMES.items()}
AB4_W = AB4.predictor
AB6 = ABM6.predictor
AM6 = ABM6.corrector
RK4_B = RK4_TABLEAU["b"]
# Past accelerations each flyer keeps, newest first, by scheme code (schemes.Scheme.slopes_kept).
SLOPES_KEPT = {scheme.code: scheme.slopes_kept for scheme in SCHEMES.values()}
# In layout LANES (history.Past) they are a ring of their own: step k's
# acceleration at slot (k + 1) mod SLOPE_RING, so a step stores one vector,
# not all of them moved by one (a lane vector's store costs eight).
SLOPE_RING = 8
assert SLOPE_RING & (SLOPE_RING - 1) == 0 and SLOPE_RING > max(SLOPES_KEPT.values())


def slopes_in_ring(slopes, next_step):
    """NumPy: past accelerations (E, N, D), newest first, before step ``next_step``, as the ring (E, N, SLOPE_RING)."""
    ring = np.zeros(slopes.shape[:-1] + (SLOPE_RING,))
    for m in range(slopes.shape[-1]):
        ring[..., (next_step - m) % SLOPE_RING] = slopes[..., m]
    return ring


def slopes_from_ring(ring, next_step, depth):
    """The inverse of :func:`slopes_in_ring`: (E, N, depth)."""
    return np.stack([ring[..., (next_step - m) % SLOPE_RING] for m in range(depth)], axis=-1)


@ti.func
def past_accelerations(arrays: ti.template(), e, n, k, depth: ti.template()):
    """Flyer (e, n)'s past accelerations before step k, newest first."""
    if ti.static(arrays.hist.lanes == 1):
        return arrays.slopes[flyer_row(arrays.hist, e, n)]
    else:
        row, lane = lane_place(arrays.hist, e, n, SLOPE_RING)
        return ti.Vector([arrays.slopes[row + ((k - m) & (SLOPE_RING - 1))][lane] for m in ti.static(range(depth))])


@ti.func
def keep_accelerations(arrays: ti.template(), e, n, k, accelerations, all_new):
    """Store the past accelerations after step k (``accelerations``, newest first: step k's and those before).

    In the ring only the newest is new, but for ``all_new``: ABM6's first
    step after the RK4 start, whose accelerations are one step on from the
    start's (see :func:`abm6_flyer`).
    """
    if ti.static(arrays.hist.lanes == 1):
        arrays.slopes[flyer_row(arrays.hist, e, n)] = accelerations
    else:
        row, lane = lane_place(arrays.hist, e, n, SLOPE_RING)
        for m in ti.static(range(accelerations.n)):
            if ti.static(m == 0) or all_new:
                arrays.slopes[row + ((k + 1 - m) & (SLOPE_RING - 1))][lane] = accelerations[m]


def rk4_steps_first(method):
    """Steps taken by RK4 before the multistep scheme takes over (RK4: all)."""
    return CODES[method].startup_steps


# The physical kinds, then one that is not physical: the wake delay outgrew the
# history buffer (only a bond below the separation threshold can meet it).
# The kinds and their codes are declared once, in flonon_ti.outcomes; "stopped" is
# no event of the physics: stop_at_score froze the formation at a splitting level.
STATUS_NAMES = outcomes.NAMES
STATUS_OK, STATUS_COLLISION, STATUS_SEPARATION, STATUS_STALL, STATUS_DIVERGED, STATUS_HISTORY, STATUS_STOPPED = (
    outcomes.CODES[name] for name in ("ok", "collision", "separation", "stall", "diverged", "history_exceeded",
                                      "stopped"))
# The score table per formation (f64): the running maximum of the score, the level that stops the
# formation (NaN: the score is not tracked), the stable spacing S* it is measured from, and the step
# the formation resumes at (a formation stopped at a level is behind the others: it waits for it).
SCORE_COLUMNS = ("max", "level", "stable_spacing", "resume_step")
SC_MAX, SC_LEVEL, SC_STABLE, SC_RESUME = range(len(SCORE_COLUMNS))
# A non-finite (or blown-up) position to find the wake at: worse than every
# passage code, so that the worst stage code of a step names it.
CODE_NONFINITE = 3
NOT_PENDING = -1.0   # no separation under way (times are >= 0)
# A speed (units of A f; U* is of order 1-10) that no flyer reaches but a blown-up
# step does long before it overflows: it counts as diverged.
RUNAWAY_SPEED = 1e12
# Integer table per formation: event kind, event flyer (1-based), flyers alive, frozen.
STATUS_COLUMNS = ("kind", "flyer", "n_alive", "frozen")
COL_KIND, COL_FLYER, COL_ALIVE, COL_FROZEN = range(len(STATUS_COLUMNS))
STATS_NAMES = ("S_mean", "S_std", "S_min", "S_max", "U_mean", "U_std", "U_min", "U_max")
N_ACC = 11  # count, then (shift, sum, sum of squares, min, max) for S and for U
ACC_COUNT, ACC_S, ACC_U = 0, 1, 6                      # where each block starts
SHIFT, SUM, SUM_SQ, LOW, HIGH = range(5)              # offsets inside a block

TWO_PI = 2.0 * math.pi
BIG = 1e300
vec3 = ti.types.vector(3, ti.f64)
flyer_vec = ti.types.vector(len(FLYER_COLUMNS), ti.f64)   # a row of the flyer table
vec6 = ti.types.vector(6, ti.f64)   # ABM6's six past accelerations

F_DT, F_THRUST, F_DRAG, F_INV_TAU, F_LENGTH, F_CYCLIC = (
    FORMATION_COLUMNS["dt"], FORMATION_COLUMNS["thrust"], FORMATION_COLUMNS["drag"], FORMATION_COLUMNS["inv_tau"], FORMATION_COLUMNS["length"], FORMATION_COLUMNS["cyclic"])
F_COLLISION_SPACING, F_COLLISION_GAP, F_SEPARATION_SPACING, F_SEPARATION_DWELL, F_STALL_SPEED, F_REFERENCE_SPEED = (
    FORMATION_COLUMNS["collision_spacing"], FORMATION_COLUMNS["collision_gap"], FORMATION_COLUMNS["separation_spacing"], FORMATION_COLUMNS["separation_dwell"],
    FORMATION_COLUMNS["stall_speed"], FORMATION_COLUMNS["reference_speed"])
F_REACTION_STEPS, F_WINDOW_STEPS = FORMATION_COLUMNS["reaction_steps"], FORMATION_COLUMNS["window_steps"]
F_FORCING_TERMS = FORMATION_COLUMNS["forcing_terms"]
N_FORMATION_COLUMNS = len(FORMATION_COLUMNS)
P_INV_MASS, P_AMP, P_OMEGA = FLYER_COLUMNS["inv_mass"], FLYER_COLUMNS["amplitude"], FLYER_COLUMNS["omega"]
P_PERIOD_STEPS = FLYER_COLUMNS["period_steps"]
P_PHASE_STEP, P_COS_STEP, P_SIN_STEP = FLYER_COLUMNS["phase_step"], FLYER_COLUMNS["cos_step"], FLYER_COLUMNS["sin_step"]

ND_VEC3 = ti.types.ndarray(dtype=vec3, ndim=2)
ND_KNOTS = ti.types.ndarray(dtype=vec6, ndim=1)   # (X, U, theta, rate, cos theta, sin theta), flat
ND_FLYERS = ti.types.ndarray(dtype=flyer_vec, ndim=1)
ND_F64_1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
ND_I32_1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
ND_F64_2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
ND_F64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
ND_F64_4 = ti.types.ndarray(dtype=ti.f64, ndim=4)
ND_I32_2 = ti.types.ndarray(dtype=ti.i32, ndim=2)
ND_U64_1 = ti.types.ndarray(dtype=ti.u64, ndim=1)


@ti.func
def is_bad(x):
    """NaN or infinite (NaN fails every comparison)."""
    return not (ti.abs(x) <= BIG)


@ti.func
def gust_row(arrays: ti.template(), e, n, term):
    """Row of flyer (e, n)'s held force of forcing term ``term`` in the flat ``gusts`` array (layout 1)."""
    return (e * arrays.hist.flyers + n) * arrays.forcing.shape[1] + term


@ti.func
def held_gust(arrays: ti.template(), e, n, term):
    """Flyer (e, n)'s held force of forcing term ``term``: by row, or in lanes as the knots (history.Past)."""
    value = 0.0
    if ti.static(arrays.hist.lanes == 1):
        value = arrays.gusts[gust_row(arrays, e, n, term)]
    else:
        row, lane = lane_place(arrays.hist, e, n, arrays.forcing.shape[1])
        value = arrays.gusts[row + term][lane]
    return value


@ti.func
def put_held_gust(arrays: ti.template(), e, n, term, value):
    """Store :func:`held_gust`."""
    if ti.static(arrays.hist.lanes == 1):
        arrays.gusts[gust_row(arrays, e, n, term)] = value
    else:
        row, lane = lane_place(arrays.hist, e, n, arrays.forcing.shape[1])
        arrays.gusts[row + term][lane] = value


@ti.func
def acts_on(forcing: ti.template(), e, term, n):
    """True if forcing term ``term`` of formation e acts on flyer n (a Gust may name every flyer or follower)."""
    who = ti.cast(forcing[e, term, 1], ti.i32)
    return ti.cast(forcing[e, term, 0], ti.i32) != 0 and (who == n or who == EVERY_FLYER
                                                          or (who == EVERY_FOLLOWER and n >= 1))


@ti.func
def update_gusts(arrays: ti.template(), consts, e, n, k):
    """Flyer n's Gust forces for the step from t_k: drawn afresh at t_on, then the exact OU update.

    F <- rho F + intensity sqrt(1 - rho^2) xi, with rho = exp(-dt / correlation)
    and xi the formation's normal of counter (k, n, term); at the first step
    at or after t_on F = intensity xi, its stationary law.  The force is then
    held over the step (:func:`applied_force`).
    """
    h = consts[F_DT]
    t = k * h
    for term in range(ti.cast(consts[F_FORCING_TERMS], ti.i32)):
        if ti.cast(arrays.forcing[e, term, 0], ti.i32) == KIND_GUST and acts_on(arrays.forcing, e, term, n):
            t_on = arrays.forcing[e, term, 5]
            if t >= t_on:
                xi = ti_gauss(arrays.seed[e], k, n, term, STREAM_GUST)
                held = arrays.forcing[e, term, 4] * xi
                if k > 0 and (k - 1) * h >= t_on:
                    held = arrays.forcing[e, term, 2] * held_gust(arrays, e, n, term) + arrays.forcing[e, term, 3] * xi
                put_held_gust(arrays, e, n, term, held)


@ti.func
def applied_force(arrays: ti.template(), terms, e, n, t):
    """Sum of the forcing terms acting on flyer n at time t (units of F0); ``terms`` rows of the table.

    Each kind's value is its record's ``ti_value`` (:mod:`flonon_ti.forcing`), zero
    where it does not act (the sum starts at +0.0, so adding a zero changes no
    bit).  A Gust's force is the one :func:`update_gusts` holds for the step
    (0 before t_on).
    """
    forcing = ti.static(arrays.forcing)
    total = 0.0
    for k in range(terms):
        code = ti.cast(forcing[e, k, 0], ti.i32)
        if acts_on(forcing, e, k, n):
            for kind in ti.static(FORCING_KINDS):
                if code == kind.kind:
                    if ti.static(kind.held):
                        total += held_gust(arrays, e, n, k)
                    else:
                        total += kind.ti_value(forcing, e, k, t)
    return total


@ti.func
def upstream_of(n, n_flyers, cyclic):
    """Index of the flyer whose wake flyer n meets (-1: none, the open leader)."""
    up = n - 1
    if n == 0:
        up = -1
        if cyclic:
            up = n_flyers - 1
    return up


@ti.func
def flapping(physics: ti.template(), t, n, flyer_params, sensed):
    """Flyer n's phase rate and heave amplitude from its laws.

    ``sensed`` = (gap, relative speed, felt wake, control 0..3), sampled once a step.
    """
    ctrl = ti.math.vec4(sensed[3], sensed[4], sensed[5], sensed[6])
    rate = physics.phase_rate(t, n, flyer_params[P_OMEGA], sensed[0], sensed[1], sensed[2], ctrl)
    amp = flyer_params[P_AMP]
    if ti.static(physics.varies_amplitude):
        amp = physics.amplitude(t, n, flyer_params[P_AMP], sensed[0], sensed[1], sensed[2], ctrl)
    return rate, amp


@ti.func
def wake_from_passage(arrays: ti.template(), consts, physics: ti.template(), e, up, t, j, sigma, k0, k1, amp_up,
                      length, base):
    """The wake W met at time t from the upstream passage at t_j + sigma h (knots k0, k1).

    The upstream heave speed is the one it had when it passed, from its
    recorded phase, rate and (if it varies) amplitude.
    """
    h = consts[F_DT]
    offset_up = 0.0
    rate_up = k0[3]
    if ti.static(physics.steady_phase):
        # Linear between the knots: the Hermite piece of a steady phase differs
        # from it by a part of the knot phases' rounding (1e-14), and costs more.
        offset_up = sigma * (k1[2] - k0[2])
    else:
        offset_up, rate_up = phase_offset_at(k0, k1, sigma, h)
    amp = amp_up
    if ti.static(physics.varies_amplitude):
        a0 = ring_entry(arrays.amp_hist, e, up, j, length, base)
        amp = a0 + sigma * (ring_entry(arrays.amp_hist, e, up, j + 1, length, base) - a0)
    cos_up, _ = rotate_by(k0[4], k0[5], k0[2], offset_up)
    heave_up = physics.heave_speed(amp, rate_up, cos_up)
    passed = (ti.cast(j - (length - 1), ti.f64) + sigma) * h
    return physics.wake(heave_up, t - passed, consts[F_INV_TAU])


@ti.func
def flyer_rates(arrays: ti.template(), consts, flyer_params, amp_up, physics: ti.template(), e, n, up, newest_up, t,
                x, u, cos_own, sensed, base):
    """Right-hand side for flyer n at a stage: (code, dX/dt, dU/dt, dtheta/dt).

    ``cos_own`` is the cosine of the flyer's phase there (see :func:`cos_at`).
    """
    length = arrays.hist.length
    rate, amp = flapping(physics, t, n, flyer_params, sensed)
    wake = 0.0
    code = PASSAGE_FOUND
    if up >= 0 and is_bad(x):
        code = CODE_NONFINITE     # a blown-up stage: diverged, not a passage problem
    elif up >= 0:
        target = x
        if n == 0:
            target = x - consts[F_LENGTH]  # the ring's leader follows flyer N one lap on
        code, j, sigma, k0, k1 = find_passage(arrays.hist, e, up, target, newest_up, newest_up - length + 1,
                                              flyer_entries(arrays.hist, arrays.root_interval, e, n, 0),
                                              flyer_entries(arrays.hist, arrays.last_uncertified, e, up, 0), length, base,
                                              consts[F_DT])
        if code == PASSAGE_TOO_OLD:
            # A stage a whole buffer's span behind the oldest knot fell back that
            # far within one step: it has blown up, the buffer is not the issue.
            oldest = knot(arrays.hist, e, up, newest_up - length + 1, length, base)[0]
            if oldest - target > knot(arrays.hist, e, up, newest_up, length, base)[0] - oldest:
                code = CODE_NONFINITE
        if code == PASSAGE_FOUND:
            # The passage moves about one knot a step: the next walk starts there.
            put_flyer_entries(arrays.hist, arrays.root_interval, e, n, 0, j + 1)
            wake = wake_from_passage(arrays, consts, physics, e, up, t, j, sigma, k0, k1, amp_up, length, base)
    own_heave = physics.heave_speed(amp, rate, cos_own)
    force = applied_force(arrays, ti.cast(consts[F_FORCING_TERMS], ti.i32), e, n, t) + physics.external(t, n, x, u)
    accel = physics.acceleration(consts[F_THRUST], consts[F_DRAG], own_heave - wake, u, force, flyer_params[P_INV_MASS])
    return code, u, accel, rate


@ti.func
def cos_at(own, theta):
    """cos theta, by rotating from ``own``, the knot of the step's start (its phase is near theta)."""
    c, _ = cos_sin_near(own[4], own[5], own[2], theta)
    return c


@ti.func
def rk4_flyer(arrays: ti.template(), consts, flyer_params, amp_up, physics: ti.template(), e, n, up, newest_up, t,
              sensed, base, own):
    """One classical RK4 step of flyer n from t; returns (worst passage code, new state)."""
    h = consts[F_DT]
    y = vec3(own[0], own[1], own[2])   # the newest knot is the state (one array read fewer)
    c1, x1, u1, r1 = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t, y[0], y[1],
                                 own[4], sensed, base)
    c2, x2, u2, r2 = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t + 0.5 * h,
                                 y[0] + 0.5 * h * x1, y[1] + 0.5 * h * u1, cos_at(own, y[2] + 0.5 * h * r1), sensed, base)
    c3, x3, u3, r3 = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t + 0.5 * h,
                                 y[0] + 0.5 * h * x2, y[1] + 0.5 * h * u2, cos_at(own, y[2] + 0.5 * h * r2), sensed, base)
    c4, x4, u4, r4 = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t + h,
                                 y[0] + h * x3, y[1] + h * u3, cos_at(own, y[2] + h * r3), sensed, base)
    b = RK4_B
    w = h / RK4_TABLEAU["b_denominator"]
    new = vec3(
        y[0] + w * (b[0] * x1 + b[1] * x2 + b[2] * x3 + b[3] * x4),
        y[1] + w * (b[0] * u1 + b[1] * u2 + b[2] * u3 + b[3] * u4),
        y[2] + w * (b[0] * r1 + b[1] * r2 + b[2] * r3 + b[3] * r4),
    )
    return ti.max(ti.max(c1, c2), ti.max(c3, c4)), new, u1


@ti.func
def ab4_flyer(arrays: ti.template(), f, consts, flyer_params, amp_up, physics: ti.template(), e, n, up, newest_up, t,
              j_now, sensed, base, own):
    """One fourth-order Adams-Bashforth step of flyer n from t: one evaluation.

    The slopes of X and theta at the three previous steps are U and
    d(theta)/dt, read from the flyer's own knots; those of U (accelerations)
    are ``f`` = (f_{k-1}, f_{k-2}, ...).
    """
    h = consts[F_DT]
    length = arrays.hist.length
    y = vec3(own[0], own[1], own[2])   # the newest knot is the state (one array read fewer)
    code, xd, ud, rd = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t, y[0], y[1],
                                   own[4], sensed, base)
    k1 = knot(arrays.hist, e, n, j_now - 1, length, base)
    k2 = knot(arrays.hist, e, n, j_now - 2, length, base)
    k3 = knot(arrays.hist, e, n, j_now - 3, length, base)
    w = h / AB4.denominator
    c = AB4_W
    # The terms known before the evaluation first; only the last product waits on
    # it (the acceleration is on the step's critical path).
    known = vec3(
        y[0] + w * (c[1] * k1[1] + c[2] * k2[1] + c[3] * k3[1]),
        y[1] + w * (c[1] * f[0] + c[2] * f[1] + c[3] * f[2]),
        y[2] + w * (c[1] * k1[3] + c[2] * k2[3] + c[3] * k3[3]),
    )
    new = known + (w * c[0]) * vec3(xd, ud, rd)
    return code, new, ud


@ti.func
def ab6_sum(v):
    """sum AB6[m] v[m], added pairwise: a short dependency chain on the step's critical path."""
    return ((AB6[0] * v[0] + AB6[1] * v[1]) + (AB6[2] * v[2] + AB6[3] * v[3])) + (AB6[4] * v[4] + AB6[5] * v[5])


@ti.func
def am6_known_sum(v):
    """sum AM6[m + 1] v[m]: the corrector's terms known before the evaluation."""
    return ((AM6[1] * v[0] + AM6[2] * v[1]) + (AM6[3] * v[2] + AM6[4] * v[3])) + AM6[5] * v[4]


@ti.func
def abm6_flyer(arrays: ti.template(), f, consts, flyer_params, amp_up, physics: ti.template(), e, n, up, newest_up,
               t, j_now, first, sensed, base, own, turned):
    """One sixth-order Adams-Bashforth-Moulton step of flyer n from t, PEC mode.

    Predict with AB6, evaluate once at t + h, correct with AM6; the
    acceleration at the prediction then stands for f_{k+1} in the later
    steps (PEC: no second evaluation).  The slopes of X and theta are U and
    d(theta)/dt from the flyer's own knots.  ``f`` holds (f_k, f_{k-1}, ...),
    except on the first step after the RK4 start (``first``): (f_{k-1}, ...),
    and f_k is evaluated here.  ``turned`` is (cos, sin) of a steady phase
    one step on (see :func:`step_formation`).  Returns (code, new state, the
    accelerations (f_{k+1}, f_k, ..., f_{k-4})).
    """
    h = consts[F_DT]
    length = arrays.hist.length
    y = vec3(own[0], own[1], own[2])   # the newest knot is the state (one array read fewer)
    past = f
    if first:
        past = vec6(0.0, f[0], f[1], f[2], f[3], f[4])
    # Knots of t_k, t_{k-1}, ..., t_{k-5}: their U and rates are the slopes of X and theta.
    kn = [knot(arrays.hist, e, n, j_now - m, length, base) for m in ti.static(range(6))]
    speeds = vec6([kn[m][1] for m in ti.static(range(6))])
    rates_past = vec6([kn[m][3] for m in ti.static(range(6))])
    w = h / ABM6.denominator
    code = PASSAGE_FOUND
    at_prediction = vec3(0.0, 0.0, 0.0)   # dX/dt, dU/dt, dtheta/dt there
    predicted = y
    # One inlined evaluation serves both points: (t, y) on the first step
    # only (for f_k), then (t + h, prediction).
    stage = 1
    if first:
        stage = 0
    while stage < 2:
        at = t
        cos_own = own[4]
        if stage == 1:
            predicted = y + w * vec3(ab6_sum(speeds), ab6_sum(past), ab6_sum(rates_past))
            at = t + h
            if ti.static(physics.steady_phase):
                cos_own = turned[0]
            else:
                cos_own = cos_at(own, predicted[2])
        c, xd, ud, rd = flyer_rates(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, at,
                                    predicted[0], predicted[1], cos_own, sensed, base)
        code = ti.max(code, c)
        if stage == 0:
            past[0] = ud
        else:
            at_prediction = vec3(xd, ud, rd)
        stage += 1
    # The corrector on t_{k+1} (the prediction's slopes), t_k, ..., t_{k-4}:
    # only its first term waits on the evaluation.
    known = y + w * vec3(am6_known_sum(speeds), am6_known_sum(past), am6_known_sum(rates_past))
    new = known + (w * AM6[0]) * at_prediction
    return code, new, vec6(at_prediction[1], past[0], past[1], past[2], past[3], past[4])


@ti.func
def record_event(arrays: ti.template(), e, kind, n, time, truncate):
    """Keep the formation's first event and every flyer's own; drop flyer n and those behind it, or freeze.

    A dropped flyer carries the kind and time of the event that dropped it.
    """
    if arrays.status[e, COL_KIND] == STATUS_OK:
        arrays.status[e, COL_KIND] = kind
        arrays.status[e, COL_FLYER] = n + 1
        arrays.event_time[e] = time
    if truncate != 0 and n >= 1:
        for m in range(n, arrays.status[e, COL_ALIVE]):
            arrays.flyer_kind[e, m] = kind
            arrays.flyer_time[e, m] = time
        arrays.status[e, COL_ALIVE] = ti.min(arrays.status[e, COL_ALIVE], n)
    else:
        arrays.flyer_kind[e, n] = kind
        arrays.flyer_time[e, n] = time
        arrays.status[e, COL_FROZEN] = 1


@ti.func
def bond(hist: ti.template(), consts, e, n, up, j, length, base, speed):
    """Gap to the upstream flyer at knot j, and g f_up / speed.

    The events use speed = U0, the initial wavelength U0 / f_up, so that a
    momentary slow-down of the upstream flyer (which makes the instantaneous
    S blow up) is not read as a separation; the window statistics use 1 and
    divide by the window's mean upstream speed later.
    """
    kn = knot(hist, e, n, j, length, base)
    ku = knot(hist, e, up, j, length, base)
    gap = ku[0] - kn[0]
    if n == 0:
        gap += consts[F_LENGTH]
    return gap, gap * (ku[3] / TWO_PI) / speed


@ti.func
def period_flown(hist: ti.template(), flyer: ti.template(), e, up, j, length, base):
    """(distance the upstream flyer flew in its last prescribed period of whole steps, those steps)."""
    return period_flown_to(knot(hist, e, up, j, length, base)[0], hist, flyer, e, up, j, length, base)


@ti.func
def period_flown_to(x_up, hist: ti.template(), flyer: ti.template(), e, up, j, length, base):
    """:func:`period_flown` with the upstream position at knot j, ``x_up``, already read."""
    period_steps = ti.cast(flyer[flyer_row(hist, e, up)][P_PERIOD_STEPS], ti.i32)
    flown = x_up - knot(hist, e, up, j - period_steps, length, base)[0]
    return flown, ti.cast(period_steps, ti.f64)


@ti.func
def physical_spacing(hist: ti.template(), consts, flyer: ti.template(), e, n, up, j, length, base):
    """The paper's S = g f_up / U_up at knot j, U_up the upstream flyer's mean over its last period.

    The period mean (its distance flown in the last whole number of steps
    nearest one prescribed period) removes the flapping ripple of U_up, so a
    momentary slow-down within a flap does not read as a stretched bond.
    """
    gap, _ = bond(hist, consts, e, n, up, j, length, base, 1.0)
    rate_up = knot(hist, e, up, j, length, base)[3]
    flown, period_steps = period_flown(hist, flyer, e, up, j, length, base)
    s = BIG
    if flown > 0.0:
        s = gap * (rate_up / TWO_PI) * (period_steps * consts[F_DT]) / flown
    return s


@ti.func
def contact_time(hist: ti.template(), consts, e, n, up, j, length, base):
    """When, within the step from knot j, a follower that overtakes its upstream flyer crossed the
    collision threshold: the gap closed at the knot's speeds (the follower's step could not be made)."""
    h = consts[F_DT]
    gap, s = bond(hist, consts, e, n, up, j, length, base, consts[F_REFERENCE_SPEED])
    kn = knot(hist, e, n, j, length, base)
    ku = knot(hist, e, up, j, length, base)
    # The larger of the two thresholds, as a gap: it is met first.
    threshold = ti.max(consts[F_COLLISION_GAP], consts[F_COLLISION_SPACING] * consts[F_REFERENCE_SPEED] / (ku[3] / TWO_PI))
    closing = (kn[1] - ku[1]) * h
    frac = 1.0
    if closing > 0.0:
        frac = ti.min(ti.max((gap - threshold) / closing, 0.0), 1.0)
    t = ti.cast(j - (length - 1), ti.f64) * h
    return t + frac * h


@ti.func
def crossing_time(t, h, before, after, threshold):
    """Linear estimate of when a quantity crossed ``threshold`` within the step."""
    frac = 1.0
    if before != after:
        frac = ti.min(ti.max((before - threshold) / (before - after), 0.0), 1.0)
    return t + frac * h


@ti.func
def check_events(arrays: ti.template(), consts, e, k, truncate, base):
    """Thresholds on spacing, gap and speed after the step from t_k (first flyer wins); True if one froze it.

    Collision: the event spacing (initial wavelength) or the gap below its
    threshold.  Separation: the physical spacing above ``separation_spacing``
    for a whole ``separation_dwell`` without coming back; its time is when it
    crossed the threshold for the last time.  Non-finite states were caught in
    the step.  Every step runs this for every bond, so the tests compare
    products and divide nothing; the spacings themselves are computed only
    when a threshold is crossed, for the crossing time.
    """
    length = arrays.hist.length
    h = consts[F_DT]
    t = k * h
    j_new = k + length       # knot of t_{k+1}
    j_old = j_new - 1
    n_flyers = arrays.hist.flyers
    cyclic = consts[F_CYCLIC] > 0.5
    # s = gap (rate / 2 pi) / U0 is below collision_spacing when gap * rate is below this.
    collision_product = consts[F_COLLISION_SPACING] * (TWO_PI * consts[F_REFERENCE_SPEED])
    # S = gap (rate / 2 pi) (P h) / flown is above separation_spacing when gap * rate * P h is above this * flown.
    separation_factor = consts[F_SEPARATION_SPACING] * TWO_PI
    # The status table is read again only after an event writes it (every
    # read after a store to any array is a fresh load).
    alive = arrays.status[e, COL_ALIVE]
    frozen = False
    n = 0
    ahead = vec6(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # the knot of flyer n - 1, read by the last pass
    while n < alive:
        kind = STATUS_OK
        time = t + h
        now = knot(arrays.hist, e, n, j_new, length, base)
        up = upstream_of(n, n_flyers, cyclic)
        if up >= 0 and up != n:
            ku = ahead
            if n == 0:
                ku = knot(arrays.hist, e, up, j_new, length, base)   # the ring's leader: flyer N
            gap = ku[0] - now[0]
            if n == 0:
                gap += consts[F_LENGTH]
            if gap * ku[3] < collision_product:
                kind = STATUS_COLLISION
                _, s0 = bond(arrays.hist, consts, e, n, up, j_old, length, base, consts[F_REFERENCE_SPEED])
                _, s = bond(arrays.hist, consts, e, n, up, j_new, length, base, consts[F_REFERENCE_SPEED])
                time = crossing_time(t, h, s0, s, consts[F_COLLISION_SPACING])
            elif gap < consts[F_COLLISION_GAP]:
                kind = STATUS_COLLISION
                gap0, _ = bond(arrays.hist, consts, e, n, up, j_old, length, base, 1.0)
                time = crossing_time(t, h, gap0, gap, consts[F_COLLISION_GAP])
            elif not cyclic:
                flown, period_steps = period_flown_to(ku[0], arrays.hist, arrays.flyer, e, up, j_new, length, base)
                beyond = BIG > consts[F_SEPARATION_SPACING]
                if flown > 0.0:
                    beyond = gap * ku[3] * (period_steps * h) > separation_factor * flown
                if beyond:
                    if arrays.sep_since[e, n] == NOT_PENDING:
                        s_before = physical_spacing(arrays.hist, consts, arrays.flyer, e, n, up, j_old, length, base)
                        s_phys = physical_spacing(arrays.hist, consts, arrays.flyer, e, n, up, j_new, length, base)
                        arrays.sep_since[e, n] = crossing_time(t, h, s_before, s_phys, consts[F_SEPARATION_SPACING])
                    if t + h - arrays.sep_since[e, n] >= consts[F_SEPARATION_DWELL]:
                        kind = STATUS_SEPARATION
                        time = arrays.sep_since[e, n]
                elif arrays.sep_since[e, n] != NOT_PENDING:
                    arrays.sep_since[e, n] = NOT_PENDING   # (a store only when it changes)
        if kind == STATUS_OK and now[1] <= consts[F_STALL_SPEED]:
            kind = STATUS_STALL
            before = knot(arrays.hist, e, n, j_old, length, base)
            time = crossing_time(t, h, before[1], now[1], consts[F_STALL_SPEED])
        if kind != STATUS_OK:
            record_event(arrays, e, kind, n, time, truncate)
            alive = arrays.status[e, COL_ALIVE]
            if arrays.status[e, COL_FROZEN] != 0:
                write_state(arrays, e, n_flyers, j_old, length, base)
                alive = 0
                frozen = True
        ahead = now
        n += 1
    return frozen


@ti.func
def sense(arrays: ti.template(), consts, ctrl, physics: ti.template(), amp_up, e, n, up, j, delay_steps, length,
          base):
    """What flyer n's controller senses at knot j: gap, speed difference, felt wake, controls.

    The felt wake is found as in the step from t_j (same newest upstream
    knot), so it is the wake the flyer actually met then.
    """
    gap = 0.0
    relative = 0.0
    felt = 0.0
    if up >= 0:
        kn = knot(arrays.hist, e, n, j, length, base)
        ku = knot(arrays.hist, e, up, j, length, base)
        gap = ku[0] - kn[0]
        target = kn[0]
        newest = j + 1
        if n == 0:
            gap += consts[F_LENGTH]
            target -= consts[F_LENGTH]
            newest = j
        relative = ku[1] - kn[1]
        if ti.static(physics.sensing_window > 0.0):
            # The mean speed difference over the window: the gap's change across
            # it (the flapping ripple averages out over whole periods).  Its
            # half-window lag also filters: a lag-free backward difference
            # amplified the light flyers' bond mode and broke more chains.
            w = ti.cast(consts[F_WINDOW_STEPS], ti.i32)
            before = knot(arrays.hist, e, up, j - w, length, base)[0] - knot(arrays.hist, e, n, j - w, length, base)[0]
            relative = (ku[0] - kn[0] - before) / (ti.cast(w, ti.f64) * consts[F_DT])
        if ti.static(physics.senses_wake):
            # The ring holds the upstream flyer's last `length` knots up to the
            # step's (up to t_k for the ring leader's flyer N), not up to `newest`.
            oldest = j + delay_steps + 2 - length
            if n == 0:
                oldest -= 1
            code, jw, sigma, k0, k1 = find_passage(arrays.hist, e, up, target, newest, oldest,
                                                   flyer_entries(arrays.hist, arrays.root_interval, e, n, 0) - 1 - delay_steps,
                                                   flyer_entries(arrays.hist, arrays.last_uncertified, e, up, 0), length, base,
                                                   consts[F_DT])
            if code == PASSAGE_FOUND:
                t_j = ti.cast(j - (length - 1), ti.f64) * consts[F_DT]
                felt = wake_from_passage(arrays, consts, physics, e, up, t_j, jw, sigma, k0, k1, amp_up, length, base)
    return ti.Vector([gap, relative, felt, ctrl[0], ctrl[1], ctrl[2], ctrl[3]])


@ti.func
def passage_event(arrays: ti.template(), consts, e, n, up, code, j_now, length, base, cyclic):
    """The event (kind, time) that ends flyer n's step from knot j_now because its wake could not be found."""
    h = consts[F_DT]
    t = ti.cast(j_now - (length - 1), ti.f64) * h
    kind = STATUS_HISTORY
    time = t + h
    if code == CODE_NONFINITE:
        kind = STATUS_DIVERGED
    elif code == PASSAGE_AHEAD:
        kind = STATUS_COLLISION   # upstream flyer not yet past: contact within a step
        time = contact_time(arrays.hist, consts, e, n, up, j_now, length, base)
    elif cyclic:
        kind = STATUS_STALL       # a lap slower than the buffer allows
    elif physical_spacing(arrays.hist, consts, arrays.flyer, e, n, up, j_now, length, base) > consts[F_SEPARATION_SPACING]:
        # The bond is past the threshold and its delay past the buffer, which
        # holds 15 % more than the threshold's: it has left its well.
        kind = STATUS_SEPARATION
        if arrays.sep_since[e, n] != NOT_PENDING:
            time = arrays.sep_since[e, n]
    return kind, time


@ti.func
def write_state(arrays: ti.template(), e, n_stepped, j_old, length, base):
    """Copy each live flyer's newest knot into ``state``: knot j_old + 1 for the first ``n_stepped``, j_old after.

    The stepping keeps the state in the newest knots; ``state`` is written
    only where a launch ends or the formation freezes (three stores a
    flyer-step fewer).
    """
    for m in range(arrays.status[e, COL_ALIVE]):
        j = j_old
        if m < n_stepped:
            j = j_old + 1
        newest = knot(arrays.hist, e, m, j, length, base)
        arrays.state[e, m] = vec3(newest[0], newest[1], newest[2])


@ti.func
def flyer_inputs(arrays: ti.template(), consts, ctrl, physics: ti.template(), e, n, k, j_now, base, cyclic):
    """What flyer n's step from t_k reads besides its own knots.

    Returns (the upstream flyer or -1, the newest knot of it to search, the
    flyer's table row, the upstream amplitude, what the controller senses);
    the Gust forces held over the step are updated here.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    up = upstream_of(n, n_flyers, cyclic)
    newest_up = j_now + 1         # the upstream flyer has finished this step ...
    if n == 0:
        newest_up = j_now         # ... except the ring leader's (flyer N, or itself)
    flyer_params = arrays.flyer[flyer_row(arrays.hist, e, n)]
    amp_up = 0.0
    if up >= 0:
        amp_up = arrays.flyer[flyer_row(arrays.hist, e, up)][P_AMP]
    update_gusts(arrays, consts, e, n, k)
    sensed = ti.Vector([0.0, 0.0, 0.0, ctrl[0], ctrl[1], ctrl[2], ctrl[3]])
    if ti.static(physics.samples):
        # Sampled-data sensing: the knot reaction_delay before t_k.
        delay_steps = ti.cast(consts[F_REACTION_STEPS], ti.i32)
        sensed = sense(arrays, consts, ctrl, physics, amp_up, e, n, up, j_now - delay_steps, delay_steps, length,
                       base)
    return up, newest_up, flyer_params, amp_up, sensed


@ti.func
def steady_turn(physics: ti.template(), own, flyer_params):
    """The phase at t_{k+1} and its (cos, sin), where the phase law is steady.

    A steady phase (the default law) turns by the same angle every step,
    whose cosine and sine the flyer table holds: the next knot's phase needs
    neither the scheme's sum nor a series.
    """
    theta_next = own[2]
    turned = ti.math.vec2(own[4], own[5])
    if ti.static(physics.steady_phase):
        theta_next = own[2] + flyer_params[P_PHASE_STEP]
        c_next, s_next = turn_by_step(own[4], own[5], own[2], theta_next, flyer_params[P_PHASE_STEP],
                                      flyer_params[P_COS_STEP], flyer_params[P_SIN_STEP])
        turned = ti.math.vec2(c_next, s_next)
    return theta_next, turned


@ti.func
def scheme_step(arrays: ti.template(), consts, flyer_params, amp_up, physics: ti.template(), e, n, up, newest_up, k,
                j_now, sensed, base, own, turned, method: ti.template()):
    """Flyer n's new (X, U, theta) by the run's scheme, its accelerations kept; (passage code, new state).

    The scheme is fixed at compile time: each kernel holds only its own.
    """
    t = k * consts[F_DT]
    code = PASSAGE_FOUND
    new = vec3(0.0, 0.0, 0.0)
    accel = 0.0
    start = ti.static(rk4_steps_first(method))
    depth = ti.static(SLOPES_KEPT[method])
    f = past_accelerations(arrays, e, n, k, depth)   # newest first
    if k < start:
        code, new, accel = rk4_flyer(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t,
                                     sensed, base, own)
    elif ti.static(method == METHOD_AB4):
        code, new, accel = ab4_flyer(arrays, f, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t,
                                     j_now, sensed, base, own)
    if ti.static(method == METHOD_ABM6):
        slopes = vec6(accel, f[0], f[1], f[2], f[3], f[4])
        if k >= start:
            code, new, slopes = abm6_flyer(arrays, f, consts, flyer_params, amp_up, physics, e, n, up, newest_up, t,
                                           j_now, k == start, sensed, base, own, turned)
        keep_accelerations(arrays, e, n, k, slopes, k == start)
    else:
        keep_accelerations(arrays, e, n, k, vec3(accel, f[0], f[1]), False)
    return code, new


@ti.func
def store_flyer_knot(arrays: ti.template(), consts, physics: ti.template(), e, n, k, j_now, base, own, new, turned,
                     flyer_params, sensed):
    """Flyer n's knot at t_{k+1} (its flapping there, the phase's cos and sin) and its certification."""
    length = arrays.hist.length
    h = consts[F_DT]
    rate, amp = flapping(physics, k * h + h, n, flyer_params, sensed)
    slot = j_now + 1 - base
    c, s = turned[0], turned[1]
    if ti.static(not physics.steady_phase):
        c, s = cos_sin_near(own[4], own[5], own[2], new[2])
    if ((k + 1) & (RESYNC_STEPS - 1)) == 0:   # (a power of two: the remainder)
        c = ti.cos(new[2])
        s = ti.sin(new[2])
    put_knot(arrays.hist, e, n, slot, length, vec6(new[0], new[1], new[2], rate, c, s))
    if ti.static(physics.varies_amplitude):
        arrays.amp_hist[e, n, slot] = amp
    if certified_monotone(own[0], own[1], new[0], new[1], h) == 0:
        put_flyer_entries(arrays.hist, arrays.last_uncertified, e, n, 0, j_now)


@ti.func
def step_formation(arrays: ti.template(), consts, ctrl, physics: ti.template(), e, k, truncate, base, first_flyer,
                   method: ti.template()):
    """Advance every live flyer of formation e from t_k to t_{k+1}, leader first; True if it froze.

    ``base`` is :func:`ring_base` of the knot the step writes, t_{k+1}'s.
    Flyers before ``first_flyer`` have taken this step already (the
    lockstep kernel hands a formation over within a step).  A flyer's
    stages: its inputs, its phase, the scheme's step, the divergence check,
    then an event (which ends the loop) or its new knot.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    j_now = k + length - 1    # knot index of t_k
    cyclic = consts[F_CYCLIC] > 0.5
    # Only an event changes the flyers alive, and it ends this loop: read them once.
    alive = arrays.status[e, COL_ALIVE]
    frozen = False
    n = first_flyer
    while n < alive:
        up, newest_up, flyer_params, amp_up, sensed = flyer_inputs(arrays, consts, ctrl, physics, e, n, k, j_now, base,
                                                                   cyclic)
        own = knot(arrays.hist, e, n, j_now, length, base)
        theta_next, turned = steady_turn(physics, own, flyer_params)
        code, new = scheme_step(arrays, consts, flyer_params, amp_up, physics, e, n, up, newest_up, k, j_now, sensed,
                                base, own, turned, method)
        if ti.static(physics.steady_phase):
            new[2] = theta_next   # (the scheme's sum for it is then dead code)
        # (A speed that is not below the runaway one is also NaN or infinite; a steady phase is finite.)
        bad = is_bad(new[0]) or not ti.abs(new[1]) <= RUNAWAY_SPEED
        if ti.static(not physics.steady_phase):
            bad = bad or is_bad(new[2])
        if code == PASSAGE_FOUND and bad:
            code = CODE_NONFINITE     # caught before a follower reads it: diverged wins
        if code != PASSAGE_FOUND:
            kind, time = passage_event(arrays, consts, e, n, up, code, j_now, length, base, cyclic)
            record_event(arrays, e, kind, n, time, truncate)
            if arrays.status[e, COL_FROZEN] != 0:
                write_state(arrays, e, n, j_now, length, base)
                frozen = True
            n = n_flyers
        else:
            store_flyer_knot(arrays, consts, physics, e, n, k, j_now, base, own, new, turned, flyer_params, sensed)
            n += 1
    if not frozen:
        frozen = check_events(arrays, consts, e, k, truncate, base)
    return frozen


@ti.func
def accumulate_stats(arrays: ti.template(), consts, e, k, base):
    """Add gaps and speeds at t_{k+1} to the running window sums.

    The spacing is accumulated as q = g f_up (a gap in units of the upstream
    period's distance); the window's S statistics divide it by the window's
    mean upstream speed, since reported averages of S use the time-averaged
    speed, not the speed's ripple within each flap.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    j_new = k + length
    cyclic = consts[F_CYCLIC] > 0.5
    for n in range(arrays.status[e, COL_ALIVE]):
        u = knot(arrays.hist, e, n, j_new, length, base)[1]
        up = upstream_of(n, n_flyers, cyclic)
        q = 0.0
        if up >= 0:  # a lone ring flyer's S = f C / U, the paper's self-spacing
            gap, q = bond(arrays.hist, consts, e, n, up, j_new, length, base, 1.0)
        if arrays.stats_acc[e, n, ACC_COUNT] == 0.0:
            # Shift by the window's first sample: sums of squares stay accurate.
            for block in ti.static((ACC_S, ACC_U)):
                value = q if ti.static(block == ACC_S) else u
                arrays.stats_acc[e, n, block + SHIFT] = value
                arrays.stats_acc[e, n, block + SUM] = 0.0
                arrays.stats_acc[e, n, block + SUM_SQ] = 0.0
                arrays.stats_acc[e, n, block + LOW] = value
                arrays.stats_acc[e, n, block + HIGH] = value
        arrays.stats_acc[e, n, ACC_COUNT] += 1.0
        for block in ti.static((ACC_S, ACC_U)):
            value = q if ti.static(block == ACC_S) else u
            dv = value - arrays.stats_acc[e, n, block + SHIFT]
            arrays.stats_acc[e, n, block + SUM] += dv
            arrays.stats_acc[e, n, block + SUM_SQ] += dv * dv
            arrays.stats_acc[e, n, block + LOW] = ti.min(arrays.stats_acc[e, n, block + LOW], value)
            arrays.stats_acc[e, n, block + HIGH] = ti.max(arrays.stats_acc[e, n, block + HIGH], value)


@ti.func
def window_moments(stats_acc: ti.template(), e, n, first):
    """Mean, std, min, max of one accumulated quantity (columns from ``first``)."""
    count = stats_acc[e, n, ACC_COUNT]
    mean_shifted = stats_acc[e, n, first + SUM] / count
    var = ti.max(stats_acc[e, n, first + SUM_SQ] / count - mean_shifted * mean_shifted, 0.0)
    return ti.Vector([stats_acc[e, n, first + SHIFT] + mean_shifted, ti.sqrt(var),
                      stats_acc[e, n, first + LOW], stats_acc[e, n, first + HIGH]])


@ti.func
def close_window(arrays: ti.template(), consts, e, w):
    """Write window w's mean, std, min and max of S_n and U_n; reset the sums."""
    n_flyers = arrays.stats_acc.shape[1]
    cyclic = consts[F_CYCLIC] > 0.5
    live = arrays.status[e, COL_FROZEN] == 0
    for n in range(n_flyers):
        if live and n < arrays.status[e, COL_ALIVE] and arrays.stats_acc[e, n, ACC_COUNT] > 0.0:
            u = window_moments(arrays.stats_acc, e, n, ACC_U)
            for c in ti.static(range(4)):
                arrays.stats_out[e, w, n, 4 + c] = u[c]
    for n in range(n_flyers):
        up = upstream_of(n, n_flyers, cyclic)
        if live and n < arrays.status[e, COL_ALIVE] and arrays.stats_acc[e, n, ACC_COUNT] > 0.0 and up >= 0:
            g = window_moments(arrays.stats_acc, e, n, ACC_S) / arrays.stats_out[e, w, up, 4]
            for c in ti.static(range(4)):
                arrays.stats_out[e, w, n, c] = g[c]
    for n in range(n_flyers):
        arrays.stats_acc[e, n, ACC_COUNT] = 0.0


@ti.func
def score_after_step(arrays: ti.template(), consts, e, k, base):
    """The formation's score after the step from t_k, its running maximum updated; True if that froze it.

    A bond's score is its progress from the stable spacing S* towards a
    failure threshold, on the event spacing s = g f_up / U0 (the collision's
    measure): (S* - s) / (S* - collision_spacing) towards collision and
    (s - S*) / (separation_spacing - S*) towards separation, whichever is
    larger; the formation's is the largest over its live bonds, 1 at a
    threshold (a separation also needs its dwell).  Reaching the level
    ``score[e, SC_LEVEL]`` stops the formation ("stopped", not a failure;
    its event flyer the follower of the bond that scores highest now) with
    its state kept, to be continued from this step.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    j_new = k + length
    cyclic = consts[F_CYCLIC] > 0.5
    stable = arrays.score[e, SC_STABLE]
    wavelength_rate = TWO_PI * consts[F_REFERENCE_SPEED]
    to_collision = stable - consts[F_COLLISION_SPACING]
    to_separation = consts[F_SEPARATION_SPACING] - stable
    worst = -BIG
    who = 0
    for n in range(arrays.status[e, COL_ALIVE]):
        up = upstream_of(n, n_flyers, cyclic)
        if up >= 0 and up != n:
            now = knot(arrays.hist, e, n, j_new, length, base)
            ku = knot(arrays.hist, e, up, j_new, length, base)
            gap = ku[0] - now[0]
            if n == 0:
                gap += consts[F_LENGTH]
            spacing = (gap * ku[3]) / wavelength_rate
            bond_score = ti.max((stable - spacing) / to_collision, (spacing - stable) / to_separation)
            if bond_score > worst:
                worst = bond_score
                who = n
    best = ti.max(arrays.score[e, SC_MAX], worst)
    arrays.score[e, SC_MAX] = best
    stopped = False
    if best >= arrays.score[e, SC_LEVEL] and arrays.status[e, COL_KIND] == STATUS_OK:
        # The event flyer: the follower of the bond that scores highest now.
        arrays.status[e, COL_KIND] = STATUS_STOPPED
        arrays.status[e, COL_FLYER] = who + 1
        arrays.status[e, COL_FROZEN] = 1
        arrays.event_time[e] = (k + 1) * consts[F_DT]
        arrays.score[e, SC_RESUME] = ti.cast(k + 1, ti.f64)
        write_state(arrays, e, n_flyers, j_new - 1, length, base)
        stopped = True
    return stopped


@ti.func
def advance_formation(given: ti.template(), e, launch_step, first_flyer, launch_steps, save_stride, stats_stride,
                      truncate, method: ti.template(), physics: ti.template()):
    """Advance formation e from step ``launch_step`` by ``launch_steps`` steps (one thread).

    In the first step, flyers before ``first_flyer`` have taken it already.
    A formation that resumes later (``score[e, SC_RESUME]``) starts there and
    ends with the others.
    """
    resume = ti.cast(given.score[e, SC_RESUME], ti.i32)
    first_step = ti.max(launch_step, resume)
    n_steps = launch_step + launch_steps - first_step
    # The formation's constants, read once into registers: the ndarrays
    # may alias as far as the compiler knows, so reads after stores repeat.
    # So would the history's sizes (a kernel argument, an array's shape): they
    # become locals, and the record the functions see carries those (AB4 25
    # instructions a flyer-step fewer, RK4 10; ABM6 took 23 more, the locals
    # crowding its registers, so it keeps the reads).
    flyers = given.hist.flyers
    length = given.hist.length
    arrays = ti.static(given._replace(hist=given.hist._replace(flyers=flyers, length=length))
                       if method != METHOD_ABM6 else given)
    consts = ti.Vector([arrays.form[e, c] for c in ti.static(range(N_FORMATION_COLUMNS))])
    ctrl = ti.Vector([arrays.control[e, c] for c in ti.static(range(4))])
    running = arrays.status[e, COL_FROZEN] == 0 and n_steps > 0
    frozen = not running
    # The score is tracked where a level is set (NaN: not tracked).
    tracking = arrays.score[e, SC_LEVEL] == arrays.score[e, SC_LEVEL]
    # The ring's base moves a lap every `length` steps: kept here, not divided out each step.
    base = ring_base(first_step + length, length)
    i = 0
    while i < n_steps and not frozen:
        k = first_step + i
        if k + length - base >= length:
            base += length
        frozen = step_formation(arrays, consts, ctrl, physics, e, k, truncate, base, first_flyer if i == 0 else 0,
                                method)
        if tracking and not frozen:
            frozen = score_after_step(arrays, consts, e, k, base)
        if not frozen:
            if save_stride > 0 and ti.raw_mod(k + 1, save_stride) == 0:   # (k >= 0: C's remainder)
                slot = ti.raw_div(k + 1, save_stride)
                for n in range(arrays.status[e, COL_ALIVE]):
                    newest = knot(arrays.hist, e, n, k + length, length, base)
                    arrays.saves[e, slot, n, 0] = newest[0]
                    arrays.saves[e, slot, n, 1] = newest[1]
            if stats_stride > 0:
                accumulate_stats(arrays, consts, e, k, base)
                if ti.raw_mod(k + 1, stats_stride) == 0:
                    close_window(arrays, consts, e, ti.raw_div(k + 1, stats_stride) - 1)
        i += 1
    if running and not frozen:
        # Not frozen: every live flyer's newest knot is the launch's last (a frozen one wrote its own).
        j_last = first_step + n_steps + length - 1
        write_state(arrays, e, 0, j_last, length, ring_base(j_last, length))


class KernelArrays(NamedTuple):
    """The device arrays of one run, by name: built by ``ensemble.run``, passed to :func:`advance`
    by keyword, and carried through the ``ti.func``s as one compile-time record.

    Shapes: E formations, N flyers, L knots, K forcing terms, S saves, W windows.
    """

    state: object             # (E, N) vec3: X, U, theta now
    hist: object              # Past: the knots (X, U, theta, dtheta/dt, cos theta, sin theta), N, L, their layout
    amp_hist: object          # (E, N, L) amplitude at each knot, or (1, 1, 1) when no law varies it
    root_interval: object     # (E N,) i32, or in lanes: the knot where the next delay root is looked for first
    last_uncertified: object  # (E N,) i32, or in lanes: newest knot whose piece is not certified monotone
    slopes: object            # (E N,) vec3 or vec6: past accelerations, newest first (flat, as below), or their ring in lanes
    form: object              # (E, FORMATION_COLUMNS)
    flyer: object             # (E N,) flyer_vec: FLYER_COLUMNS (flat, rows as history.flyer_row)
    forcing: object           # (E, K, 6): forcing terms
    seed: object              # (E,) u64: each formation's key of its random stream (flonon_ti.rng)
    gusts: object             # (E N K,) the held force of each forcing term on each flyer (row stepper.gust_row), or (1,) without a Gust
    status: object            # (E, STATUS_COLUMNS) i32
    event_time: object        # (E,)
    flyer_kind: object        # (E, N) i32: each flyer's status
    flyer_time: object        # (E, N)
    sep_since: object         # (E, N): when a pending separation crossed its threshold, or NOT_PENDING
    control: object           # (E, 4)
    saves: object             # (E, S, N, 2): X, U
    stats_acc: object         # (E, N, N_ACC): running window sums
    stats_out: object         # (E, W, N, STATS_NAMES)
    score: object             # (E, SCORE_COLUMNS): running maximum score, stopping level, S*, resume step
    next_item: object         # (1,) i32: the next item (formation, or group of them) a free worker takes


def kernel_arrays(hist, history_length, knot_lanes=1, **named) -> KernelArrays:
    """The record a kernel builds from its array arguments: by keyword, so no order can slip.

    ``knot_lanes`` is the knots' layout (:class:`~flonon_ti.history.Past`).
    """
    return KernelArrays(hist=Past(knots=hist, flyers=named["state"].shape[1], length=history_length, lanes=knot_lanes),
                        **named)


@maps_own_threads
@ti.kernel
def advance(state: ND_VEC3, hist: ND_KNOTS, amp_hist: ND_F64_3, root_interval: ND_I32_1, last_uncertified: ND_I32_1,
            slopes: ti.types.ndarray(ndim=1), form: ND_F64_2, flyer: ND_FLYERS,
            forcing: ND_F64_3, seed: ND_U64_1, gusts: ND_F64_1, status: ND_I32_2, event_time: ND_F64_1,
            flyer_kind: ND_I32_2, flyer_time: ND_F64_2, sep_since: ND_F64_2, control: ND_F64_2, saves: ND_F64_4,
            stats_acc: ND_F64_3, stats_out: ND_F64_4, score: ND_F64_2, next_item: ND_I32_1,
            first_step: ti.i32, n_steps: ti.i32, save_stride: ti.i32, stats_stride: ti.i32,
            truncate: ti.i32, n_workers: ti.i32, history_length: ti.i32, method: ti.template(),
            physics: ti.template(), worker_block: ti.template()):
    """Advance all formations from step ``first_step`` by ``n_steps`` steps.

    Call it with the arrays by keyword: ``advance(**arrays._asdict(), first_step=...)``.
    ``n_workers`` workers share the formations: worker w takes formation w,
    then the next one not taken (``next_item`` holds it, starting at
    ``n_workers``).  On the CPU a worker is a thread (``worker_block`` = 1:
    one loop iteration a task; ``backend.maps_own_threads`` turns off Taichi's splitting
    of a loop into 512-iteration blocks), so that any ensemble of at least
    ``n_workers`` formations uses every thread; on a GPU every formation is a
    worker of its own.
    """
    arrays = ti.static(kernel_arrays(
        state=state, hist=hist, amp_hist=amp_hist, root_interval=root_interval, last_uncertified=last_uncertified,
        slopes=slopes, form=form, flyer=flyer, forcing=forcing, seed=seed, gusts=gusts, status=status, event_time=event_time,
        flyer_kind=flyer_kind, flyer_time=flyer_time, sep_since=sep_since, control=control, saves=saves,
        stats_acc=stats_acc, stats_out=stats_out, score=score, next_item=next_item,
        history_length=history_length))
    ti.loop_config(block_dim=worker_block)
    for worker in range(n_workers):
        e = worker
        while e < state.shape[0]:
            advance_formation(arrays, e, first_step, 0, n_steps, save_stride, stats_stride, truncate, method, physics)
            e = state.shape[0]
            if n_workers < state.shape[0]:
                e = ti.atomic_add(next_item[0], 1)

