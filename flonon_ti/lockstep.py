"""The AB4 and ABM6 kernel for the paper's model: eight formations side by side in one thread.

The stepping kernel (:mod:`flonon_ti.stepper`) advances one formation per
thread in scalar code.  This kernel advances groups of ``LANES`` formations
in lockstep, each flyer-step written without branches (a select where the
scalar step branches), so that the compiler makes vector instructions of the
eight lanes.  It does the scalar step's arithmetic in the same order, so its
results are the same to the bit (``tests/test_lockstep.py``).

Its runs keep the knots, past accelerations, root intervals and uncertified
knots in lanes (:class:`~flonon_ti.history.Past`, layout ``LANES``; the
accelerations as a ring, :func:`~flonon_ti.stepper.past_accelerations`): a
group's entry is one vector of its eight formations', so the group's own
knots and accelerations are vector loads.  Only the upstream knots at each
lane's own delay root, and the flyer table, are read lane by lane.

It covers the common path only: the default :class:`~flonon_ti.physics.Physics`,
an open chain, no forcing but one Gust term (its force held over the step, as
:func:`~flonon_ti.stepper.update_gusts` has it, with the block of normals of
every four flyers drawn once for the group, lane by lane), no wake decay,
AB4 or ABM6 past its start (see
:func:`start_of`), no window statistics (``ensemble.lockstep_applies``; the
scalar kernel otherwise).  Within
it, a flyer-step stays on the path when the delay root's walk moves at most a
knot either way, the rotation is within its series, and no step-end threshold
is crossed (where Halley's root is not accurate enough, the Newton step
after it, and where that fails too the safeguarded Newton, are done masked;
how often each is needed is measured in ``docs/performance_history.md``).  A formation whose step leaves the path
is handed to the scalar code at that flyer, which finishes the step, records
any event and takes the formation to the launch's end.  A last, partial group's
lanes past the ensemble are off the path from the start.

The stores come last in a flyer-step: a lane off the path keeps the entry
it had (a select), so each store is the group's whole vector, and no two
groups' stores share a cache line.  Taichi stores a vector as its eight
numbers, reloading the array's address after each (its arrays may alias), so
every store a step saves counts: a step stores five knot entries (not the
phase rate, which the knot holds already), one acceleration and the root
interval.
"""

from .backend import maps_own_threads, ti
from .history import (
    LANES, NEWTON_ITERATIONS, RESYNC_STEPS, ROTATION_LIMIT, halley_step, lane_f64, lane_i32, lane_row,
    newton_after_halley, ring_base, rotation_series, turn_by_step,
)
from .forcing import EVERY_FLYER, EVERY_FOLLOWER, Gust
from .params import FLYER_COLUMNS, FORMATION_COLUMNS
from .rng import STREAM_GUST, ti_block_normals
from .schemes import AB4, ABM6, SCHEMES
from .stepper import (
    COL_ALIVE, COL_FROZEN, METHOD_AB4, METHOD_ABM6, ND_F64_1, ND_F64_2, ND_F64_3, ND_F64_4, ND_FLYERS, ND_I32_1, ND_I32_2,
    ND_U64_1, ND_VEC3, NOT_PENDING, RUNAWAY_SPEED, TWO_PI, ab6_sum, advance_formation, am6_known_sum, kernel_arrays,
    SLOPE_RING, SLOPES_KEPT, rk4_steps_first, write_state,
)

__all__ = ["LANES", "advance_lockstep", "items_of"]

ND_LANES_F64 = ti.types.ndarray(dtype=lane_f64, ndim=1)
ND_LANES_I32 = ti.types.ndarray(dtype=lane_i32, ndim=1)
# The schemes it runs, by code (schemes.Scheme.lockstep).
SCHEME = {scheme.code: scheme for scheme in SCHEMES.values() if scheme.lockstep}
AM6 = ABM6.corrector


def start_of(method) -> int:
    """The first step it takes: the RK4 start is the scalar code's, and so is ABM6's first step after it."""
    return rk4_steps_first(method) + (1 if method == METHOD_ABM6 else 0)


P_INV_MASS, P_AMP, P_OMEGA = FLYER_COLUMNS["inv_mass"], FLYER_COLUMNS["amplitude"], FLYER_COLUMNS["omega"]
P_PERIOD_STEPS, P_PHASE_STEP = FLYER_COLUMNS["period_steps"], FLYER_COLUMNS["phase_step"]
P_COS_STEP, P_SIN_STEP = FLYER_COLUMNS["cos_step"], FLYER_COLUMNS["sin_step"]


@ti.func
def gather(array: ti.template(), rows, column: ti.template()):
    """The lanes' entry ``column`` of a vector ndarray's rows."""
    return lane_f64([array[rows[m]][column] for m in ti.static(range(LANES))])


@ti.func
def knot_gather(knots: ti.template(), rows, column: ti.template()):
    """The lanes' entry ``column`` of knots at their own rows (history.lane_row): the lanes' knots differ."""
    return lane_f64([knots[rows[m] + column][m] for m in ti.static(range(LANES))])


@ti.func
def all_same(values):
    """True if every lane holds lane 0's value."""
    same = 1
    for m in ti.static(range(1, LANES)):
        same &= ti.select(values[m] == values[0], 1, 0)
    return same != 0


@ti.func
def knot_entries(knots: ti.template(), rows, shared, columns: ti.template()):
    """The lanes' entries ``columns`` of knots at their own rows: where the rows are ``shared``, one vector load each."""
    values = [lane_f64(0.0) for _ in ti.static(columns)]
    if shared:
        for c in ti.static(range(len(columns))):
            values[c] = knots[rows[0] + columns[c]]
    else:
        for c in ti.static(range(len(columns))):
            values[c] = knot_gather(knots, rows, columns[c])
    return values


@ti.func
def any_off(flags):
    """True if some lane's flag is 0."""
    off = 0
    for m in ti.static(range(LANES)):
        off |= 1 - flags[m]
    return off != 0


@ti.func
def any_on(flags):
    """True if some lane's flag is 1."""
    on = 0
    for m in ti.static(range(LANES)):
        on |= flags[m]
    return on != 0


@ti.func
def lane_value(values, m):
    """Lane m of ``values``, m known only at run time."""
    value = values[0]
    for mm in ti.static(range(1, LANES)):
        if m == mm:
            value = values[mm]
    return value


@ti.func
def per_lane(form: ti.template(), e, column: ti.template()):
    """The lanes' formation-table column."""
    return lane_f64([form[e[m], FORMATION_COLUMNS[column]] for m in ti.static(range(LANES))])


@ti.func
def slot_of(j, base, length):
    """history.ring_slot for the lanes' knots j."""
    slot = j - base
    return slot + ti.select(slot < 0, length, 0)


@ti.func
def delay_root(ok, x, x0, v0, x1, v1, h):
    """history.monotone_root for the lanes: Halley's root, else a Newton step from it, else the safeguarded Newton."""
    a1, a2, a3, c0, inv_d, tol, t, r, sigma, valid, accepted = halley_step(x0, v0, x1, v1, h, x)
    done = accepted | (ok == 0)
    if any_off(done):
        s_newton, newton_accepted = newton_after_halley(a1, a2, a3, c0, tol, sigma, valid)
        taken = (done == 0) & newton_accepted
        sigma = ti.select(taken, s_newton, sigma)
        accepted |= taken
        done |= taken
    if any_off(done):
        s = ti.min(ti.max(t - r * inv_d, 0.0), 1.0)
        lo = lane_f64(0.0)
        hi = lane_f64(1.0)
        it = 0
        while it < NEWTON_ITERATIONS and any_off(done):
            res = c0 + s * (a1 + s * (a2 + s * a3))
            done |= res == 0.0
            below = res < 0.0
            lo = ti.select((done == 0) & below, s, lo)
            hi = ti.select((done == 0) & (below == 0), s, hi)
            slope = a1 + s * (2.0 * a2 + 3.0 * s * a3)
            trial = s - res / slope
            newton = (slope > 0.0) & (trial >= lo) & (trial <= hi)
            s_new = ti.select(newton, trial, 0.5 * (lo + hi))
            moved = ti.abs(s_new - s)
            converged = (moved <= tol) | (newton & (ti.abs(a2 + 3.0 * a3 * s) * moved * moved <= tol * slope))
            s = ti.select(done, s, s_new)
            done |= converged
            it += 1
        sigma = ti.select(accepted, sigma, s)
    return sigma


@ti.func
def group_constants(arrays: ti.template(), e, method: ti.template()):
    """The lanes' step, laws and event thresholds (the formation table), in the forms the step uses."""
    h = per_lane(arrays.form, e, "dt")
    a = per_lane(arrays.form, e, "thrust")
    b = per_lane(arrays.form, e, "drag")
    collision_product = per_lane(arrays.form, e, "collision_spacing") * (TWO_PI * per_lane(arrays.form, e, "reference_speed"))
    collision_gap = per_lane(arrays.form, e, "collision_gap")
    separation_factor = per_lane(arrays.form, e, "separation_spacing") * TWO_PI
    stall_speed = per_lane(arrays.form, e, "stall_speed")
    w = h / SCHEME[method].denominator
    return h, a, b, collision_product, collision_gap, separation_factor, stall_speed, w


@ti.func
def gust_column(forcing: ti.template(), e, column: ti.template()):
    """The lanes' entry ``column`` of their first forcing term's row."""
    return lane_f64([forcing[e[m], 0, column] for m in ti.static(range(LANES))])


@ti.func
def gust_constants(arrays: ti.template(), e):
    """The lanes' Gust (the one forcing term this kernel covers): who, rho, kick, sigma, onset (stepper.update_gusts) and seeds."""
    who = lane_i32([ti.cast(arrays.forcing[e[m], 0, 1], ti.i32) for m in ti.static(range(LANES))])
    rho = gust_column(arrays.forcing, e, ti.static(Gust.column("rho")))
    kick = gust_column(arrays.forcing, e, ti.static(Gust.column("kick")))
    sigma = gust_column(arrays.forcing, e, ti.static(Gust.column("intensity")))
    on = gust_column(arrays.forcing, e, ti.static(Gust.column("t_on")))
    seeds = ti.Vector([arrays.seed[e[m]] for m in ti.static(range(LANES))], dt=ti.u64)
    return who, rho, kick, sigma, on, seeds


@ti.func
def lanes_on_path(arrays: ti.template(), e, first_step, method: ti.template()):
    """1 for each lane whose formation is whole, running and past the scalar start; 0 for the scalar code's."""
    n_flyers = arrays.hist.flyers
    active = lane_i32([ti.select((arrays.status[e[m], COL_FROZEN] == 0) & (arrays.status[e[m], COL_ALIVE] == n_flyers)
                                 & (first_step >= ti.static(start_of(method))), 1, 0) for m in ti.static(range(LANES))])
    # A pending separation is the scalar code's to time.  Only the scalar code
    # starts one (a lane crossing the threshold leaves the path), so a lane
    # without one at the start has none to the end.
    for n in range(1, n_flyers):
        for m in ti.static(range(LANES)):
            if arrays.sep_since[e[m], n] != NOT_PENDING:
                active[m] = 0
    return active


@ti.func
def own_phase_step(arrays: ti.template(), row, theta, cos_own, sin_own):
    """The steady phase one step on (stepper.turn_by_step): theta, cos and sin at t_{k+1}."""
    phase_step = gather(arrays.flyer, row, P_PHASE_STEP)
    theta_new = theta + phase_step
    cos_step, sin_step = gather(arrays.flyer, row, P_COS_STEP), gather(arrays.flyer, row, P_SIN_STEP)
    cos_new, sin_new = turn_by_step(cos_own, sin_own, theta, theta_new, phase_step, cos_step, sin_step)
    return theta_new, cos_new, sin_new


@ti.func
def upstream_wake(arrays: ti.template(), physics: ti.template(), g, n, row, ok, x_eval, j_now, base, h):
    """The wake flyer n meets at ``x_eval``: the upstream heave at the delay root (stepper.wake_from_passage).

    Returns (the wake, the root's interval j, ``ok`` with the lanes whose
    walk, bracket or rotation leaves the path cleared).
    """
    length = arrays.hist.length
    knots = ti.static(arrays.hist.knots)
    flyer_at = g * arrays.hist.flyers + n
    newest = j_now + 1
    lo = ti.max(newest - length + 1, arrays.last_uncertified[flyer_at - 1] + 1)
    j = ti.min(ti.max(arrays.root_interval[flyer_at], lo), newest - 1)
    # The scalar walk, where the passage moved at most a knot: one move either way.
    # Formations flying nearly in step share the knot row (all lanes one j): vector loads.
    at_j = lane_row(arrays.hist, g, n - 1, slot_of(j, base, length), length)
    after = lane_row(arrays.hist, g, n - 1, slot_of(j + 1, base, length), length)
    walk_shared = all_same(j)
    x_at_j = knot_entries(knots, at_j, walk_shared, ti.static((0,)))[0]
    x_after = knot_entries(knots, after, walk_shared, ti.static((0,)))[0]
    j += ti.select(x_after < x_eval, 1, 0) - ti.select(x_at_j > x_eval, 1, 0)
    k0 = lane_row(arrays.hist, g, n - 1, slot_of(j, base, length), length)
    k1 = lane_row(arrays.hist, g, n - 1, slot_of(j + 1, base, length), length)
    shared = all_same(j)
    x0, v0, theta0, rate0, c0, s0 = knot_entries(knots, k0, shared, ti.static((0, 1, 2, 3, 4, 5)))
    x1, v1, theta1 = knot_entries(knots, k1, shared, ti.static((0, 1, 2)))
    ok &= (lo < newest) & (j >= lo) & (j + 1 <= newest) & (x0 <= x_eval) & (x1 >= x_eval)
    sigma = delay_root(ok, x_eval, x0, v0, x1, v1, h)
    # The upstream heave at the passage (steady phase, no decay).
    offset = sigma * (theta1 - theta0)
    ok &= ti.abs(offset) <= ROTATION_LIMIT
    rotated, _ = rotation_series(c0, s0, offset)
    cos_up = ti.select(offset == 0.0, c0, rotated)
    # (Physics.wake with no decay is the heave itself.)
    wake = physics.heave_speed(gather(arrays.flyer, row - 1, P_AMP), rate0, cos_up)
    return wake, j, ok


@ti.func
def gust_force(arrays: ti.template(), gust, z0, z1, z2, z3, g, n, k, h):
    """The Gust's force on flyer n held over the step from t_k (stepper.update_gusts, applied_force).

    ``z0`` .. ``z3`` are the normals of flyers 4q .. 4q + 3 (rng.block_normals),
    drawn at flyer 4q.  Returns (the force, the held value to store, z0 .. z3).
    """
    who, rho, kick, sigma, on, seeds = gust
    if (n & 3) == 0:
        # Lane by lane: as lane vectors Philox's 64-bit products ran 2x slower here.
        for m in ti.static(range(LANES)):
            z0[m], z1[m], z2[m], z3[m] = ti_block_normals(seeds[m], k, n >> 2, 0, STREAM_GUST)
    which = n & 3
    xi = z3
    if which == 0:
        xi = z0
    elif which == 1:
        xi = z1
    elif which == 2:
        xi = z2
    acts = (who == n) | (who == EVERY_FLYER) | ((who == EVERY_FOLLOWER) & (n >= 1))
    t_k = ti.cast(k, ti.f64) * h
    going = ti.cast(k - 1, ti.f64) * h >= on
    old = arrays.gusts[g * arrays.hist.flyers + n]
    drawn = ti.select(going, rho * old + kick * xi, sigma * xi)
    held = ti.select(acts & (t_k >= on), drawn, old)
    force = (0.0 + ti.select(acts, held, 0.0)) + 0.0
    return force, held, z0, z1, z2, z3


@ti.func
def scheme_update(method: ti.template(), x, u, x_eval, u_eval, speeds, f, accel, w):
    """The scheme's new position and speed: AB4's sums, or AM6's corrector on the AB6 prediction (PEC)."""
    x_new, u_new = x, u
    if ti.static(method == METHOD_AB4):
        c = AB4.predictor
        x_new = (x + w * (c[1] * speeds[0] + c[2] * speeds[1] + c[3] * speeds[2])) + (w * c[0]) * u
        u_new = (u + w * (c[1] * f[0] + c[2] * f[1] + c[3] * f[2])) + (w * c[0]) * accel
    else:
        x_new = (x + w * am6_known_sum(speeds)) + (w * AM6[0]) * u_eval
        u_new = (u + w * am6_known_sum(f)) + (w * AM6[0]) * accel
    return x_new, u_new


@ti.func
def bond_holds(arrays: ti.template(), g, n, row, x_new, up_x_new, up_rate_new, j_now, base, h, collision_product,
               collision_gap, separation_factor):
    """Flyer n's bond at t_{k+1} is neither a collision nor a separation (stepper.check_events' thresholds)."""
    length = arrays.hist.length
    gap = up_x_new - x_new
    holds = (gap * up_rate_new >= collision_product) & (gap >= collision_gap)
    period = lane_i32([ti.cast(arrays.flyer[row[m] - 1][P_PERIOD_STEPS], ti.i32) for m in ti.static(range(LANES))])
    a_period_ago = lane_row(arrays.hist, g, n - 1, slot_of(j_now + 1 - period, base, length), length)
    flown = up_x_new - knot_entries(arrays.hist.knots, a_period_ago, all_same(period), ti.static((0,)))[0]
    holds &= (flown > 0.0) & (gap * up_rate_new * (ti.cast(period, ti.f64) * h) <= separation_factor * flown)
    return holds


@ti.func
def store_flyer_step(arrays: ti.template(), gusty: ti.template(), g, n, k, ok, certified, j, j_now, base,
                     x_new, u_new, theta_new, cos_new, sin_new, held, accel):
    """Flyer n's new knot, held gust, acceleration, root interval and uncertified knot.

    A lane off the path keeps the entry it had (a select), so each store is
    the group's whole vector, and no two groups' stores share a cache line.
    """
    length = arrays.hist.length
    knots = ti.static(arrays.hist.knots)
    flyer_at = g * arrays.hist.flyers + n
    new_row = lane_row(arrays.hist, g, n, j_now + 1 - base, length)
    # (Not the phase rate: the prescribed one, which every knot holds already.)
    for c, value in ti.static(((0, x_new), (1, u_new), (2, theta_new), (4, cos_new), (5, sin_new))):
        knots[new_row + c] = ti.select(ok, value, knots[new_row + c])
    if ti.static(gusty):
        arrays.gusts[flyer_at] = ti.select(ok, held, arrays.gusts[flyer_at])
    new_slope = flyer_at * SLOPE_RING + ((k + 1) & (SLOPE_RING - 1))
    arrays.slopes[new_slope] = ti.select(ok, accel, arrays.slopes[new_slope])
    if n > 0:
        # The next walk starts there.
        arrays.root_interval[flyer_at] = ti.select(ok, j + 1, arrays.root_interval[flyer_at])
    if any_on(ok & (certified == 0)):
        arrays.last_uncertified[flyer_at] = ti.select(ok & (certified == 0), j_now, arrays.last_uncertified[flyer_at])


@ti.func
def save_positions(arrays: ti.template(), g, e, active, k, save_stride, j_now, base):
    """The saved X and U of the lanes still on the path, at a save step."""
    length = arrays.hist.length
    knots = ti.static(arrays.hist.knots)
    slot = ti.raw_div(k + 1, save_stride)
    for f_n in range(arrays.hist.flyers):
        newest_row = lane_row(arrays.hist, g, f_n, j_now + 1 - base, length)
        x_saved, u_saved = knots[newest_row], knots[newest_row + 1]
        for m in ti.static(range(LANES)):
            if active[m]:
                arrays.saves[e[m], slot, f_n, 0] = x_saved[m]
                arrays.saves[e[m], slot, f_n, 1] = u_saved[m]


@ti.func
def step_group(arrays: ti.template(), g, first_step, n_steps, save_stride, method: ti.template(),
               physics: ti.template(), gusty: ti.template()):
    """Advance group g's formations by ``n_steps`` steps from ``first_step`` while they stay on the path.

    Returns (on the path to the end, the step and flyer where each other
    lane left it): the scalar code takes those on from there.  A flyer-step's
    stages: its own phase, the scheme's evaluation point, the upstream wake,
    the gust, the acceleration and the scheme's sums, the step-end checks,
    the stores.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    knots = ti.static(arrays.hist.knots)
    # The last group may be partial: its lanes past the ensemble read the last formation's tables and
    # stay off the path from the start (their knots are the layout's padding; nothing else is written).
    n_formations = arrays.state.shape[0]
    e = lane_i32([ti.min(g * LANES + m, n_formations - 1) for m in ti.static(range(LANES))])
    h, a, b, collision_product, collision_gap, separation_factor, stall_speed, w = group_constants(arrays, e, method)
    gust = gust_constants(arrays, e)
    z0, z1, z2, z3 = lane_f64(0.0), lane_f64(0.0), lane_f64(0.0), lane_f64(0.0)   # gust_force's normals
    # A lane steps here while its formation is whole and running; left_step and
    # left_flyer say where the scalar code takes over.
    active = lanes_on_path(arrays, e, first_step, method) & lane_i32([ti.select(g * LANES + m < n_formations, 1, 0)
                                                                      for m in ti.static(range(LANES))])
    left_step = lane_i32(first_step)
    left_flyer = lane_i32(0)
    i = 0
    while i < n_steps and any_on(active):
        k = first_step + i
        j_now = k + length - 1
        base = ring_base(j_now + 1, length)
        up_x_new = lane_f64(0.0)       # the upstream flyer's new position and rate, for the bond checks
        up_rate_new = lane_f64(0.0)
        n = 0
        while n < n_flyers:
            row = e * n_flyers + n
            # The group's knots of this flyer are vectors (history.Past, layout LANES).
            own = lane_row(arrays.hist, g, n, slot_of(j_now, base, length), length)
            x, u, theta, cos_own, sin_own = knots[own], knots[own + 1], knots[own + 2], knots[own + 4], knots[own + 5]
            inv_mass, amp, omega = gather(arrays.flyer, row, P_INV_MASS), gather(arrays.flyer, row, P_AMP), gather(arrays.flyer, row, P_OMEGA)
            ok = active
            theta_new, cos_new, sin_new = own_phase_step(arrays, row, theta, cos_own, sin_own)
            # Where the scheme evaluates: AB4 at the step's start, ABM6 at its AB6 prediction.
            # The past accelerations are a ring in lanes (stepper.past_accelerations).
            slopes_row = (g * n_flyers + n) * SLOPE_RING
            f = [arrays.slopes[slopes_row + ((k - m) & (SLOPE_RING - 1))] for m in ti.static(range(SLOPES_KEPT[method]))]
            x_eval, u_eval, cos_eval = x, u, cos_own
            speeds = [knots[lane_row(arrays.hist, g, n, slot_of(j_now - m, base, length), length) + 1]
                      for m in ti.static(range(1 if method == METHOD_AB4 else 0, SLOPES_KEPT[method] + (1 if method == METHOD_AB4 else 0)))]
            if ti.static(method == METHOD_ABM6):
                x_eval = x + w * ab6_sum(speeds)
                u_eval = u + w * ab6_sum(f)
                cos_eval = cos_new
            wake = lane_f64(0.0)
            j = lane_i32(0)     # the passage's interval
            if n > 0:
                wake, j, ok = upstream_wake(arrays, physics, g, n, row, ok, x_eval, j_now, base, h)
            force = lane_f64(0.0)
            held = lane_f64(0.0)
            if ti.static(gusty):
                force, held, z0, z1, z2, z3 = gust_force(arrays, gust, z0, z1, z2, z3, g, n, k, h)
            # stepper.flyer_rates with Physics' laws, then the scheme's sums.
            own_heave = physics.heave_speed(amp, omega, cos_eval)
            accel = physics.acceleration(a, b, own_heave - wake, u_eval, force, inv_mass)
            x_new, u_new = scheme_update(method, x, u, x_eval, u_eval, speeds, f, accel, w)
            if ((k + 1) & (RESYNC_STEPS - 1)) == 0:
                for m in ti.static(range(LANES)):
                    cos_new[m], sin_new[m] = ti.cos(theta_new[m]), ti.sin(theta_new[m])
            # This flyer's step-end checks (stepper.check_events): a threshold crossed leaves the path.
            ok &= (ti.abs(x_new) <= 1e300) & (ti.abs(u_new) <= RUNAWAY_SPEED)
            ok &= u_new > stall_speed
            if n > 0:
                ok &= bond_holds(arrays, g, n, row, x_new, up_x_new, up_rate_new, j_now, base, h, collision_product,
                                 collision_gap, separation_factor)
            moved = x_new - x
            certified = (moved > 0.0) & (u >= 0.0) & (u_new >= 0.0) & ((h * u) ** 2 + (h * u_new) ** 2 <= 9.0 * moved * moved)
            store_flyer_step(arrays, gusty, g, n, k, ok, certified, j, j_now, base,
                             x_new, u_new, theta_new, cos_new, sin_new, held, accel)
            leaving = active & (ok == 0)
            left_step = ti.select(leaving, k, left_step)
            left_flyer = ti.select(leaving, n, left_flyer)
            active = ok
            up_x_new = x_new
            up_rate_new = omega
            n += 1
        if save_stride > 0 and ti.raw_mod(k + 1, save_stride) == 0:
            save_positions(arrays, g, e, active, k, save_stride, j_now, base)
        i += 1
    return active, left_step, left_flyer


@maps_own_threads
@ti.kernel
def advance_lockstep(state: ND_VEC3, hist: ND_LANES_F64, amp_hist: ND_F64_3, root_interval: ND_LANES_I32,
                     last_uncertified: ND_LANES_I32, slopes: ND_LANES_F64, form: ND_F64_2,
                     flyer: ND_FLYERS, forcing: ND_F64_3, seed: ND_U64_1, gusts: ND_LANES_F64, status: ND_I32_2,
                     event_time: ND_F64_1,
                     flyer_kind: ND_I32_2, flyer_time: ND_F64_2, sep_since: ND_F64_2, control: ND_F64_2,
                     saves: ND_F64_4, stats_acc: ND_F64_3, stats_out: ND_F64_4, score: ND_F64_2,
                     next_item: ND_I32_1,
                     first_step: ti.i32, n_steps: ti.i32, save_stride: ti.i32, stats_stride: ti.i32,
                     truncate: ti.i32, n_workers: ti.i32, history_length: ti.i32, method: ti.template(),
                     physics: ti.template(), worker_block: ti.template(), gusty: ti.template()):
    """:func:`flonon_ti.stepper.advance` for the common path: the same arguments, the same results.

    Its items are the groups of ``LANES`` formations (:func:`items_of`); the
    workers take them one at a time as ``advance`` takes formations.  ``gusty``
    (compile time): the run's one forcing term is a Gust; without one the
    kernel holds no gust code at all (it cost the unforced runs 7 %).
    """
    arrays = ti.static(kernel_arrays(
        state=state, hist=hist, amp_hist=amp_hist, root_interval=root_interval, last_uncertified=last_uncertified,
        slopes=slopes, form=form, flyer=flyer, forcing=forcing, seed=seed, gusts=gusts, status=status,
        event_time=event_time,
        flyer_kind=flyer_kind, flyer_time=flyer_time, sep_since=sep_since, control=control, saves=saves,
        stats_acc=stats_acc, stats_out=stats_out, score=score, next_item=next_item,
        history_length=history_length, knot_lanes=LANES))
    ti.loop_config(block_dim=worker_block)
    for worker in range(n_workers):
        n_items = (state.shape[0] + LANES - 1) // LANES      # (items_of)
        j_last = first_step + n_steps + history_length - 1
        item = worker
        while item < n_items:
            # A group: its formations step in lockstep while they stay on the path.
            first = item * LANES
            count = ti.min(LANES, state.shape[0] - first)
            on_path, left_step, left_flyer = step_group(arrays, item, first_step, n_steps, save_stride,
                                                        method, physics, gusty)
            # One call site of the scalar code, for every formation off the path.
            for m in range(count):
                if lane_value(on_path, m) != 0:
                    write_state(arrays, first + m, 0, j_last, history_length, ring_base(j_last, history_length))
                else:
                    at = lane_value(left_step, m)
                    advance_formation(arrays, first + m, at, lane_value(left_flyer, m), first_step + n_steps - at,
                                      save_stride, 0, truncate, method, physics)
            item = n_items
            if n_workers < n_items:
                item = ti.atomic_add(next_item[0], 1)


def items_of(n_formations):
    """The lockstep kernel's work items: its groups of ``LANES`` formations, the last one partial where E is not a multiple."""
    return (n_formations + LANES - 1) // LANES
