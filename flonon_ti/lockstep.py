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
any event and takes the formation to the launch's end.  Formations beyond the
last whole group take the scalar code throughout.

The stores come last in a flyer-step: a lane off the path keeps the entry
it had (a select), so each store is the group's whole vector, and no two
groups' stores share a cache line.  Taichi stores a vector as its eight
numbers, reloading the array's address after each (its arrays may alias), so
every store a step saves counts: a step stores five knot entries (not the
phase rate, which the knot holds already), one acceleration and the root
interval.
"""

from .backend import ti
from .history import (
    LANES, NEWTON_ITERATIONS, RESYNC_STEPS, ROTATION_LIMIT, halley_step, lane_f64, lane_i32, lane_row,
    newton_after_halley, ring_base, rotation_series, turn_by_step,
)
from .forcing import EVERY_FLYER, EVERY_FOLLOWER
from .params import FLYER_COLUMNS, FORMATION_COLUMNS
from .rng import STREAM_GUST, ti_block_normals
from .schemes import AB4, ABM6
from .stepper import (
    COL_ALIVE, COL_FROZEN, METHOD_AB4, METHOD_ABM6, ND_F64_1, ND_F64_2, ND_F64_3, ND_F64_4, ND_FLYERS, ND_I32_1, ND_I32_2,
    ND_U64_1, ND_VEC3, NOT_PENDING, RUNAWAY_SPEED, TWO_PI, ab6_sum, advance_formation, am6_known_sum, kernel_arrays,
    SLOPE_RING, SLOPES_KEPT, rk4_steps_first, write_state,
)

__all__ = ["LANES", "advance_lockstep", "items_of"]

ND_LANES_F64 = ti.types.ndarray(dtype=lane_f64, ndim=1)
ND_LANES_I32 = ti.types.ndarray(dtype=lane_i32, ndim=1)
# The schemes it runs.
SCHEME = {METHOD_AB4: AB4, METHOD_ABM6: ABM6}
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
def step_group(arrays: ti.template(), g, first_step, n_steps, save_stride, method: ti.template(),
               physics: ti.template(), gusty: ti.template()):
    """Advance group g's formations by ``n_steps`` steps from ``first_step`` while they stay on the path.

    Returns (on the path to the end, the step and flyer where each other
    lane left it): the scalar code takes those on from there.
    """
    length = arrays.hist.length
    n_flyers = arrays.hist.flyers
    knots = ti.static(arrays.hist.knots)
    e = lane_i32([g * LANES + m for m in ti.static(range(LANES))])
    h = per_lane(arrays.form, e, "dt")
    a = per_lane(arrays.form, e, "thrust")
    b = per_lane(arrays.form, e, "drag")
    collision_product = per_lane(arrays.form, e, "collision_spacing") * (TWO_PI * per_lane(arrays.form, e, "reference_speed"))
    collision_gap = per_lane(arrays.form, e, "collision_gap")
    separation_factor = per_lane(arrays.form, e, "separation_spacing") * TWO_PI
    stall_speed = per_lane(arrays.form, e, "stall_speed")
    w = h / SCHEME[method].denominator
    # A Gust (the one forcing term this kernel covers): its numbers per lane (stepper.update_gusts).
    gust_who = lane_i32([ti.cast(arrays.forcing[e[m], 0, 1], ti.i32) for m in ti.static(range(LANES))])
    gust_rho = lane_f64([arrays.forcing[e[m], 0, 2] for m in ti.static(range(LANES))])
    gust_kick = lane_f64([arrays.forcing[e[m], 0, 3] for m in ti.static(range(LANES))])
    gust_sigma = lane_f64([arrays.forcing[e[m], 0, 4] for m in ti.static(range(LANES))])
    gust_on = lane_f64([arrays.forcing[e[m], 0, 5] for m in ti.static(range(LANES))])
    seeds = ti.Vector([arrays.seed[e[m]] for m in ti.static(range(LANES))], dt=ti.u64)
    z0 = lane_f64(0.0)       # the normals of flyers 4q .. 4q + 3 (rng.block_normals), drawn at flyer 4q
    z1 = lane_f64(0.0)
    z2 = lane_f64(0.0)
    z3 = lane_f64(0.0)
    # A lane steps here while its formation is whole and running; left_step and
    # left_flyer say where the scalar code takes over.
    active = lane_i32([ti.select((arrays.status[e[m], COL_FROZEN] == 0) & (arrays.status[e[m], COL_ALIVE] == n_flyers)
                                 & (first_step >= ti.static(start_of(method))), 1, 0) for m in ti.static(range(LANES))])
    # A pending separation is the scalar code's to time.  Only the scalar code
    # starts one (a lane crossing the threshold leaves the path), so a lane
    # without one at the start has none to the end.
    for n in range(1, n_flyers):
        for m in ti.static(range(LANES)):
            if arrays.sep_since[e[m], n] != NOT_PENDING:
                active[m] = 0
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
            # The steady phase one step on (stepper.turn_by_step).
            phase_step = gather(arrays.flyer, row, P_PHASE_STEP)
            theta_new = theta + phase_step
            cos_step, sin_step = gather(arrays.flyer, row, P_COS_STEP), gather(arrays.flyer, row, P_SIN_STEP)
            cos_new, sin_new = turn_by_step(cos_own, sin_own, theta, theta_new, phase_step, cos_step, sin_step)
            # Where the scheme evaluates: AB4 at the step's start, ABM6 at its AB6 prediction.
            # The past accelerations, the root's interval and the uncertified knots are in lanes too.
            flyer_at = g * n_flyers + n
            slopes_row = flyer_at * SLOPE_RING           # (stepper.past_accelerations)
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
                up = row - 1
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
                # The upstream heave at the passage (stepper.wake_from_passage: steady phase, no decay).
                offset = sigma * (theta1 - theta0)
                ok &= ti.abs(offset) <= ROTATION_LIMIT
                rotated, _ = rotation_series(c0, s0, offset)
                cos_up = ti.select(offset == 0.0, c0, rotated)
                # (Physics.wake with no decay is the heave itself.)
                wake = physics.heave_speed(gather(arrays.flyer, up, P_AMP), rate0, cos_up)
            # The Gust's force held over the step (stepper.update_gusts, applied_force).
            force = lane_f64(0.0)
            gust_row = g * n_flyers + n
            held = lane_f64(0.0)
            if ti.static(gusty):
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
                acts = (gust_who == n) | (gust_who == EVERY_FLYER) | ((gust_who == EVERY_FOLLOWER) & (n >= 1))
                t_k = ti.cast(k, ti.f64) * h
                going = ti.cast(k - 1, ti.f64) * h >= gust_on
                old = arrays.gusts[gust_row]
                drawn = ti.select(going, gust_rho * old + gust_kick * xi, gust_sigma * xi)
                held = ti.select(acts & (t_k >= gust_on), drawn, old)
                force = (0.0 + ti.select(acts, held, 0.0)) + 0.0
            # stepper.flyer_rates with Physics' laws, then the scheme's sums.
            own_heave = physics.heave_speed(amp, omega, cos_eval)
            accel = physics.acceleration(a, b, own_heave - wake, u_eval, force, inv_mass)
            x_new, u_new = x, u
            if ti.static(method == METHOD_AB4):
                c = AB4.predictor
                x_new = (x + w * (c[1] * speeds[0] + c[2] * speeds[1] + c[3] * speeds[2])) + (w * c[0]) * u
                u_new = (u + w * (c[1] * f[0] + c[2] * f[1] + c[3] * f[2])) + (w * c[0]) * accel
            else:
                x_new = (x + w * am6_known_sum(speeds)) + (w * AM6[0]) * u_eval
                u_new = (u + w * am6_known_sum(f)) + (w * AM6[0]) * accel
            if ((k + 1) & (RESYNC_STEPS - 1)) == 0:
                for m in ti.static(range(LANES)):
                    cos_new[m], sin_new[m] = ti.cos(theta_new[m]), ti.sin(theta_new[m])
            ok &= (ti.abs(x_new) <= 1e300) & (ti.abs(u_new) <= RUNAWAY_SPEED)
            # This flyer's step-end checks (stepper.check_events): a threshold crossed leaves the path.
            ok &= u_new > stall_speed
            if n > 0:
                gap = up_x_new - x_new
                ok &= (gap * up_rate_new >= collision_product) & (gap >= collision_gap)
                period = lane_i32([ti.cast(arrays.flyer[row[m] - 1][P_PERIOD_STEPS], ti.i32) for m in ti.static(range(LANES))])
                a_period_ago = lane_row(arrays.hist, g, n - 1, slot_of(j_now + 1 - period, base, length), length)
                flown = up_x_new - knot_entries(knots, a_period_ago, all_same(period), ti.static((0,)))[0]
                ok &= (flown > 0.0) & (gap * up_rate_new * (ti.cast(period, ti.f64) * h) <= separation_factor * flown)
            moved = x_new - x
            certified = (moved > 0.0) & (u >= 0.0) & (u_new >= 0.0) & ((h * u) ** 2 + (h * u_new) ** 2 <= 9.0 * moved * moved)
            # The new knot: a lane off the path keeps the one there (a vector store, not a lane's own).
            new_row = lane_row(arrays.hist, g, n, j_now + 1 - base, length)
            # (Not the phase rate: the prescribed one, which every knot holds already.)
            new_knot = ti.static([(0, x_new), (1, u_new), (2, theta_new), (4, cos_new), (5, sin_new)])
            for c, value in ti.static(new_knot):
                knots[new_row + c] = ti.select(ok, value, knots[new_row + c])
            if ti.static(gusty):
                arrays.gusts[gust_row] = ti.select(ok, held, arrays.gusts[gust_row])
            new_slope = slopes_row + ((k + 1) & (SLOPE_RING - 1))
            arrays.slopes[new_slope] = ti.select(ok, accel, arrays.slopes[new_slope])
            if n > 0:
                # The next walk starts there.
                arrays.root_interval[flyer_at] = ti.select(ok, j + 1, arrays.root_interval[flyer_at])
            if any_on(ok & (certified == 0)):
                arrays.last_uncertified[flyer_at] = ti.select(ok & (certified == 0), j_now, arrays.last_uncertified[flyer_at])
            leaving = active & (ok == 0)
            left_step = ti.select(leaving, k, left_step)
            left_flyer = ti.select(leaving, n, left_flyer)
            active = ok
            up_x_new = x_new
            up_rate_new = omega
            n += 1
        if save_stride > 0 and ti.raw_mod(k + 1, save_stride) == 0:
            slot = ti.raw_div(k + 1, save_stride)
            for f_n in range(n_flyers):
                newest_row = lane_row(arrays.hist, g, f_n, j_now + 1 - base, length)
                x_saved, u_saved = knots[newest_row], knots[newest_row + 1]
                for m in ti.static(range(LANES)):
                    if active[m]:
                        arrays.saves[e[m], slot, f_n, 0] = x_saved[m]
                        arrays.saves[e[m], slot, f_n, 1] = u_saved[m]
        i += 1
    return active, left_step, left_flyer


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

    Its items are the whole groups of ``LANES`` formations, then the
    formations left over (scalar code throughout); the workers take them one
    at a time as ``advance`` takes formations (:func:`items_of`).  ``gusty``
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
        n_groups = state.shape[0] // LANES
        n_items = n_groups + state.shape[0] % LANES
        j_last = first_step + n_steps + history_length - 1
        item = worker
        while item < n_items:
            # A group: its formations step in lockstep while they stay on the path.
            first = n_groups * LANES + item - n_groups
            count = 1
            on_path = lane_i32(0)
            left_step = lane_i32(first_step)
            left_flyer = lane_i32(0)
            if item < n_groups:
                first = item * LANES
                count = LANES
                on_path, left_step, left_flyer = step_group(arrays, item, first_step, n_steps, save_stride,
                                                            method, physics, gusty)
            # One call site of the scalar code, for every formation off the path (a left-over one: all of it).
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


def items_of(n_formations: int) -> int:
    """The lockstep kernel's work items: the whole groups of ``LANES`` formations and the formations left over."""
    return n_formations // LANES + n_formations % LANES
