"""Probe: the AB4 flyer-step of 8 formations side by side in one thread, against the stepping kernel.

This is the first form of ``flonon_ti/lockstep.py``, kept because it times the
common path alone (no hand-over, no saves) on the kernel's own arrays.

The stepping kernel advances one formation per thread in scalar code.  Eight
formations stepped in lockstep, their flyer-step written without branches
(a select where the kernel branches), let LLVM's SLP vectoriser turn the
eight lanes into 8-wide vector instructions (AVX-512 here; the knot reads
become gathers).  This probe measures what that buys, and checks that it
computes what the kernel computes, bit for bit.

It covers only the kernel's common path, for the default Physics of the
benchmark problem (open chain, steady phase, no forcing, no wake decay):
the root walk moves at most one knot either way, the Halley step is
accepted, rotations are below the series' limit, and no event threshold is
crossed.  A lane whose step leaves that path is counted as "left" and
stops; a stepping kernel built this way would hand such a formation to the
scalar kernel from that flyer and step on.  Saves and window statistics are
not done.

    python experiments/probe_lockstep.py [--formations 200] [--periods 30]

It runs the problem's first 100 steps with the kernel (its RK4 start
included), copies the arrays, then times the kernel and the lockstep
version over the same steps on one thread each and compares their
histories, past accelerations and root intervals.
"""

import argparse
import math
import time

import numpy as np

import flonon_ti as fl
from flonon_ti import ensemble
from flonon_ti.backend import ti
from flonon_ti.history import COS_SERIES as C, EPS, NEWTON_ITERATIONS, ROTATION_LIMIT, SIN_SERIES as S
from flonon_ti.params import FLYER_COLUMNS as FC, FORMATION_COLUMNS as FO, build_problem
from flonon_ti.physics import INV_TWO_PI
from flonon_ti.schemes import AB4
from flonon_ti.stepper import METHODS, NOT_PENDING, RUNAWAY_SPEED, TWO_PI, advance, vec3, vec6, flyer_vec

LANES = 8
FIRST = 100          # steps the kernel takes before the copy
vec8 = ti.types.vector(LANES, ti.f64)
ivec8 = ti.types.vector(LANES, ti.i32)
bvec8 = ti.types.vector(LANES, ti.i32)


@ti.func
def lanes(array: ti.template(), rows, column: ti.template()):
    """The 8 lanes' entry ``column`` of a vector ndarray's rows."""
    return vec8([array[rows[m]][column] for m in ti.static(range(LANES))])


@ti.func
def any_false(flags):
    """True if some lane's flag is 0."""
    missing = 0
    for m in ti.static(range(LANES)):
        missing |= 1 - flags[m]
    return missing != 0


@ti.func
def wrapped_slot(j, base, length):
    slot = j - base
    return slot + ti.select(slot < 0, length, 0)


@ti.kernel
def lockstep(hist: ti.types.ndarray(dtype=vec6, ndim=1), slopes: ti.types.ndarray(dtype=vec3, ndim=1),
             root_interval: ti.types.ndarray(dtype=ti.i32, ndim=1),
             last_uncertified: ti.types.ndarray(dtype=ti.i32, ndim=1),
             flyer: ti.types.ndarray(dtype=flyer_vec, ndim=1), form: ti.types.ndarray(dtype=ti.f64, ndim=2),
             sep_since: ti.types.ndarray(dtype=ti.f64, ndim=2), left: ti.types.ndarray(dtype=ti.i32, ndim=1),
             n_flyers: ti.i32, length: ti.i32, first_step: ti.i32, n_steps: ti.i32):
    for g in range(form.shape[0] // LANES):
        e = ivec8([g * LANES + m for m in ti.static(range(LANES))])
        h = vec8([form[e[m], FO["dt"]] for m in ti.static(range(LANES))])
        a = vec8([form[e[m], FO["thrust"]] for m in ti.static(range(LANES))])
        b = vec8([form[e[m], FO["drag"]] for m in ti.static(range(LANES))])
        collision_product = vec8([form[e[m], FO["collision_spacing"]] * (TWO_PI * form[e[m], FO["reference_speed"]])
                                  for m in ti.static(range(LANES))])
        collision_gap = vec8([form[e[m], FO["collision_gap"]] for m in ti.static(range(LANES))])
        separation_factor = vec8([form[e[m], FO["separation_spacing"]] * TWO_PI for m in ti.static(range(LANES))])
        stall_speed = vec8([form[e[m], FO["stall_speed"]] for m in ti.static(range(LANES))])
        w = h / AB4.denominator
        c = AB4.predictor
        active = bvec8(1)
        spare_knot = hist.shape[0] - 1
        spare_flyer = slopes.shape[0] - 1
        spare_formation = left.shape[0] - 1
        i = 0
        while i < n_steps:
            k = first_step + i
            j_now = k + length - 1
            base = (j_now + 1) - ti.raw_mod(j_now + 1, length)
            t = vec8([ti.cast(k, ti.f64) for m in ti.static(range(LANES))]) * h
            n = 0
            x_up_new = vec8(0.0)
            rate_up_new = vec8(0.0)
            while n < n_flyers:
                row = e * n_flyers + n
                ring = row * length
                own_rows = ring + wrapped_slot(j_now, base, length)
                x, u, th = lanes(hist, own_rows, 0), lanes(hist, own_rows, 1), lanes(hist, own_rows, 2)
                co, si = lanes(hist, own_rows, 4), lanes(hist, own_rows, 5)
                inv_mass, amp, omega = lanes(flyer, row, FC["inv_mass"]), lanes(flyer, row, FC["amplitude"]), lanes(flyer, row, FC["omega"])
                wake = vec8(0.0)
                ok = active
                if n > 0:
                    up = row - 1
                    up_ring = up * length
                    amp_up = lanes(flyer, up, FC["amplitude"])
                    newest = j_now + 1
                    oldest = newest - length + 1
                    j = ivec8([root_interval[row[m]] for m in ti.static(range(LANES))])
                    lu = ivec8([last_uncertified[up[m]] for m in ti.static(range(LANES))])
                    lo = ti.max(oldest, lu + 1)
                    j = ti.min(ti.max(j, lo), newest - 1)
                    # One move either way (the kernel's walk, when the passage moved at most a knot).
                    x_a = lanes(hist, up_ring + wrapped_slot(j, base, length), 0)
                    x_b = lanes(hist, up_ring + wrapped_slot(j + 1, base, length), 0)
                    j += ti.select(x_b < x, 1, 0) - ti.select(x_a > x, 1, 0)
                    r0 = up_ring + wrapped_slot(j, base, length)
                    r1 = up_ring + wrapped_slot(j + 1, base, length)
                    x0, v0, t0 = lanes(hist, r0, 0), lanes(hist, r0, 1), lanes(hist, r0, 2)
                    rate0, c0, s0 = lanes(hist, r0, 3), lanes(hist, r0, 4), lanes(hist, r0, 5)
                    x1, v1, t1 = lanes(hist, r1, 0), lanes(hist, r1, 1), lanes(hist, r1, 2)
                    ok &= (lo < newest) & (j >= lo) & (j + 1 <= newest) & (x0 <= x) & (x1 >= x)
                    # The delay root: the kernel's Halley step from the secant root (history.monotone_root).
                    d = x1 - x0
                    a1 = h * v0
                    a2 = 3.0 * d - 2.0 * a1 - h * v1
                    a3 = -2.0 * d + a1 + h * v1
                    c0r = x0 - x
                    inv_d = 1.0 / d
                    tol = 4.0 * EPS * (1.0 + (ti.abs(x) + ti.abs(x0)) * inv_d)
                    ts = -c0r * inv_d
                    r = ts * (ts - 1.0) * (a2 + a3 * (ts + 1.0))
                    dr = a1 + ts * (2.0 * a2 + 3.0 * a3 * ts)
                    ddr = 2.0 * a2 + 6.0 * a3 * ts
                    den = 2.0 * dr * dr - r * ddr
                    step = 2.0 * r * dr / den
                    sigma = ts - step
                    size = ti.abs(step)
                    accepted = (den > 0.0) & (dr > 0.0) & (sigma >= 0.0) & (sigma <= 1.0)
                    accepted &= (0.25 * ddr * ddr + ti.abs(a3) * dr) * size * size * size <= tol * dr * dr
                    # Where it is not (about once a period, at the same phase of every
                    # formation's flap), the kernel's safeguarded Newton, lane by lane masked.
                    done = accepted | (ok == 0)
                    if any_false(done):
                        s_n = ti.min(ti.max(ts - r * inv_d, 0.0), 1.0)
                        lo_s = vec8(0.0)
                        hi_s = vec8(1.0)
                        it = 0
                        while it < NEWTON_ITERATIONS and any_false(done):
                            rr = c0r + s_n * (a1 + s_n * (a2 + s_n * a3))
                            done |= rr == 0.0
                            below = rr < 0.0
                            lo_s = ti.select((done == 0) & below, s_n, lo_s)
                            hi_s = ti.select((done == 0) & (below == 0), s_n, hi_s)
                            drr = a1 + s_n * (2.0 * a2 + 3.0 * s_n * a3)
                            trial = s_n - rr / drr
                            newton = (drr > 0.0) & (trial >= lo_s) & (trial <= hi_s)
                            s_new = ti.select(newton, trial, 0.5 * (lo_s + hi_s))
                            moved = ti.abs(s_new - s_n)
                            converged = (moved <= tol) | (newton & (ti.abs(a2 + 3.0 * a3 * s_n) * moved * moved <= tol * drr))
                            s_n = ti.select(done, s_n, s_new)
                            done |= converged
                            it += 1
                        sigma = ti.select(accepted, sigma, s_n)
                    # The upstream heave at the passage (stepper.wake_from_passage, steady phase, no decay).
                    offset = sigma * (t1 - t0)
                    ok &= ti.abs(offset) <= ROTATION_LIMIT
                    q = offset * offset
                    q2 = q * q
                    q4 = q2 * q2
                    sin_d = ((S[0] + S[1] * q) + q2 * (S[2] + S[3] * q) + q4 * ((S[4] + S[5] * q) + q2 * S[6])) * offset
                    cos_d = (C[0] + C[1] * q) + q2 * (C[2] + C[3] * q) + q4 * ((C[4] + C[5] * q) + q2 * (C[6] + C[7] * q))
                    cos_up = ti.select(offset == 0.0, c0, c0 * cos_d - s0 * sin_d)
                    wake = amp_up * rate0 * INV_TWO_PI * cos_up
                    # Stores are unconditional, so the eight lanes stay one block: a lane
                    # off the path writes to the spare last row instead.
                    for m in ti.static(range(LANES)):
                        root_interval[ti.select(ok[m], row[m], spare_flyer)] = j[m] + 1
                own_heave = amp * omega * INV_TWO_PI * co
                rel = own_heave - wake
                accel = (a * rel * rel - b * ti.sqrt(ti.abs(u)) * u + a * 0.0) * inv_mass
                f = [lanes(slopes, row, m) for m in ti.static(range(3))]
                k1 = [lanes(hist, ring + wrapped_slot(j_now - m, base, length), 1) for m in ti.static(range(1, 4))]
                x_new = (x + w * (c[1] * k1[0] + c[2] * k1[1] + c[3] * k1[2])) + (w * c[0]) * u
                u_new = (u + w * (c[1] * f[0] + c[2] * f[1] + c[3] * f[2])) + (w * c[0]) * accel
                th_new = th + lanes(flyer, row, FC["phase_step"])
                cos_step, sin_step = lanes(flyer, row, FC["cos_step"]), lanes(flyer, row, FC["sin_step"])
                phase_step = lanes(flyer, row, FC["phase_step"])
                cn = co * cos_step - si * sin_step
                sn = si * cos_step + co * sin_step
                rounding = (th_new - th) - phase_step
                cn, sn = cn - sn * rounding, sn + cn * rounding
                ok &= (ti.abs(x_new) <= 1e300) & (ti.abs(u_new) <= RUNAWAY_SPEED)
                # The step-end checks of this flyer (stepper.check_events): any threshold crossed leaves.
                ok &= u_new > stall_speed
                if n > 0:
                    gap = x_up_new - x_new
                    ok &= (gap * rate_up_new >= collision_product) & (gap >= collision_gap)
                    period = ivec8([ti.cast(flyer[row[m] - 1][FC["period_steps"]], ti.i32) for m in ti.static(range(LANES))])
                    x_past = lanes(hist, (row - 1) * length + wrapped_slot(j_now + 1 - period, base, length), 0)
                    flown = x_up_new - x_past
                    ok &= (flown > 0.0) & (gap * rate_up_new * (ti.cast(period, ti.f64) * h) <= separation_factor * flown)
                    ok &= vec8([sep_since[e[m], n] for m in ti.static(range(LANES))]) == NOT_PENDING
                resync = ((k + 1) & 63) == 0
                d_new = x_new - x
                certified = (d_new > 0.0) & (u >= 0.0) & (u_new >= 0.0) & ((h * u) ** 2 + (h * u_new) ** 2 <= 9.0 * d_new * d_new)
                if resync:
                    for m in ti.static(range(LANES)):
                        cn[m], sn[m] = ti.cos(th_new[m]), ti.sin(th_new[m])
                new_rows = ti.select(ok, ring + (j_now + 1 - base), spare_knot)
                rows = ti.select(ok, row, spare_flyer)
                uncertified_rows = ti.select(ok & (certified == 0), row, spare_flyer)
                leaving = ti.select(active & (ok == 0), e, spare_formation)
                for m in ti.static(range(LANES)):
                    hist[new_rows[m]] = vec6(x_new[m], u_new[m], th_new[m], omega[m], cn[m], sn[m])
                    slopes[rows[m]] = vec3(accel[m], f[0][m], f[1][m])
                    last_uncertified[uncertified_rows[m]] = j_now
                    left[leaving[m]] = k
                active = ok
                x_up_new = x_new
                rate_up_new = omega
                n += 1
            i += 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--formations", type=int, default=200)
    parser.add_argument("--periods", type=float, default=30.0)
    args = parser.parse_args()
    e = args.formations - args.formations % LANES
    fl.init("cpu", threads=1)
    kw = dict(t_end=args.periods, n_flyers=5, dt=0.01, save_every=None, m_star=0.16, re_f=1500.0, a_star=0.375,
              method="ab4", spacing=(7 / 6 * (1 + 0.01 * np.random.default_rng(2024).uniform(-1, 1, e)))[:, None])
    problem = build_problem(kw)
    steps = problem.n_steps - FIRST
    arrays = ensemble._device_arrays(problem, ensemble.DEFAULT_PHYSICS, ensemble._Allocation())

    def kernel(first, n_steps):
        advance(**arrays._asdict(), first_step=first, n_steps=n_steps, save_stride=0, stats_stride=0, truncate=1,
                n_lanes=e, history_length=problem.history_length, method=METHODS["ab4"],
                physics=ensemble.DEFAULT_PHYSICS)

    kernel(0, FIRST)
    copied = {name: getattr(arrays, name).to_numpy() for name in ("hist", "slopes", "root_interval", "last_uncertified")}
    mine = {}
    for name, values in copied.items():
        dtype = {"hist": vec6, "slopes": vec3}.get(name, ti.i32)
        copied[name] = np.concatenate([values, values[-1:]])       # and a spare row
        mine[name] = ti.ndarray(dtype=dtype, shape=(values.shape[0] + 1,))
        mine[name].from_numpy(copied[name])
    left = ti.ndarray(ti.i32, e + 1)
    left.from_numpy(np.full(e + 1, -1, dtype=np.int32))

    def mine_step(first, n_steps):
        lockstep(mine["hist"], mine["slopes"], mine["root_interval"], mine["last_uncertified"], arrays.flyer,
                 arrays.form, arrays.sep_since, left, problem.n_flyers, problem.history_length, first, n_steps)

    # The kernel compiled in its first launch above; the lockstep compiles in a
    # one-step call, whose step is taken again from the copy.
    timings = {}
    started = time.perf_counter()
    kernel(FIRST, steps)
    ti.sync()
    timings["kernel"] = time.perf_counter() - started
    mine_step(FIRST, 1)          # compile (this step is done again below from the copy)
    for name, values in copied.items():
        mine[name].from_numpy(values)
    started = time.perf_counter()
    mine_step(FIRST, steps)
    ti.sync()
    timings["lockstep"] = time.perf_counter() - started
    flyer_steps = e * problem.n_flyers * steps
    for name, seconds in timings.items():
        print(f"{name:9s}: {seconds * 1e9 / flyer_steps:5.1f} ns a flyer-step ({e} formations x 5 flyers x {steps} steps, one thread)")
    print(f"lockstep / kernel time: {timings['lockstep'] / timings['kernel']:.3f}")
    n_left = int(np.sum(left.to_numpy()[:-1] >= 0))
    print(f"formations that left the common path: {n_left}")
    same = all(np.array_equal(getattr(arrays, name).to_numpy(), mine[name].to_numpy()[:-1]) for name in copied)
    print(f"histories, past accelerations, root intervals, last uncertified knots bitwise equal: {same}")


if __name__ == "__main__":
    main()
