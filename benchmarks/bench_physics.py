"""Benchmark: what user-written laws cost, against the built-in ``fl.Physics``.

Problem (issue 2, as benchmarks/bench_solver.py): 1,000 open formations x 5
flyers x 100 periods at dt = 0.01 period, dimensionless, M* = 0.16,
Re_f = 1500, A* = 0.375, S0 = 7/6 (jittered by up to 1 % per formation).

Three laws, each compiled before any timing:

* built-in: ``fl.Physics()``;
* copied: a subclass whose heave_speed, acceleration, thrust, drag, wake,
  phase_rate and external are
  the default bodies written out again as user ``@ti.func`` methods; it must
  cost the same (target: at most 1.10x) and give bitwise the same results;
* controller: a genuinely different law, the phase-rate spacing controller
  of tests/test_physics.py (``senses = True``: the kernel also samples each
  follower's gap and speed difference every step), for information.

The runs alternate (the order rotates each round) and each law keeps its
fastest of ``--repeats`` rounds, on one Taichi thread by default, because
the machine is shared and noisy.  Usage:

    python benchmarks/bench_physics.py [--formations 1000] [--periods 100] [--repeats 5] [--threads 1]

Measured on the 2-core development machine, 2026-12-13, one thread, default
sizes, ``python benchmarks/bench_physics.py``, twice (load average 2.0-2.9
from other work on the machine: the medians are noisier than the minima):
    built-in   3.888 s / 3.912 s (medians 3.99 / 4.04 s), 1.29e7 flyer-steps/s
    copied     3.878 s / 3.916 s: ratio 0.997 / 1.001 (target <= 1.10); results bitwise equal
    controller 4.052 s / 4.057 s: ratio 1.042 / 1.037 (senses = True; all 1000 formations ok)
Again on the final tree, quiet (load 0.2):
    built-in 3.133 s (1.6e7 flyer-steps/s), copied 3.134 s: ratio 1.000 (bitwise equal);
    controller 3.430 s: ratio 1.095.
On 2026-12-18, after the default law's steady phase (load 1.4, once):
    built-in 2.764 s (1.81e7 flyer-steps/s), copied 2.699 s: ratio 0.977
    (bitwise equal: the copy's phase law has the default's statements, so it
    takes the steady path too); controller 3.284 s: ratio 1.188 (a phase law
    of its own integrates the phase and rotates by a series, as before).
The copy costs nothing: Taichi inlines the laws, so the copied kernel is the
built-in one (on a fresh process it came out of Taichi's offline cache in
under a second, where the controller's kernel compiled for 25 s).
Overriding ``amplitude`` as well would not be the same arithmetic: it
switches on the recorded amplitude history.
"""

import argparse
import math
import os
import time

import numpy as np

import flonon_ti as fl
from flonon_ti.backend import ti

DT = 0.01
N_FLYERS = 5
SYSTEM = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
TARGET = 1.10


@ti.data_oriented
class CopiedLaws(fl.Physics):
    """The built-in laws written out again: the same arithmetic, as user functions."""

    @ti.func
    def heave_speed(self, amplitude, phase_rate, cos_phase):
        return amplitude * phase_rate * (1.0 / (2.0 * math.pi)) * cos_phase

    @ti.func
    def acceleration(self, thrust_coeff, drag_coeff, relative_heave_speed, speed, force, inv_mass):
        return (self.thrust(thrust_coeff, relative_heave_speed) - self.drag(drag_coeff, speed)
                + thrust_coeff * force) * inv_mass

    @ti.func
    def thrust(self, thrust_coeff, relative_heave_speed):
        return thrust_coeff * relative_heave_speed * relative_heave_speed

    @ti.func
    def drag(self, drag_coeff, speed):
        return drag_coeff * ti.sqrt(ti.abs(speed)) * speed

    @ti.func
    def wake(self, upstream_heave_speed, delay, inv_tau):
        decayed = upstream_heave_speed
        if inv_tau > 0.0:
            decayed = upstream_heave_speed * ti.exp(-delay * inv_tau)
        return decayed

    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        return prescribed_rate

    @ti.func
    def external(self, t, flyer, position, speed):
        return 0.0


@ti.data_oriented
class SpacingController(fl.Physics):
    """Integral control of the phase: a follower lags its flapping until its sensed
    gap is control[0] upstream wavelengths (control[1] = U0)."""

    senses = True

    def __init__(self, gain):
        self.gain = gain

    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        rate = prescribed_rate
        if flyer > 0:
            rate = prescribed_rate - self.gain * (control[0] - gap / control[1])
        return rate


def main():
    parser = argparse.ArgumentParser(description="cost of user-written Physics laws")
    parser.add_argument("--formations", type=int, default=1000)
    parser.add_argument("--periods", type=float, default=100.0)
    parser.add_argument("--repeats", type=int, default=5, help="rounds; each law keeps its fastest")
    parser.add_argument("--threads", type=int, default=1, help="Taichi CPU threads (default 1: less noise)")
    args = parser.parse_args()

    fl.init("cpu", threads=args.threads)
    rng = np.random.default_rng(2024)
    s0 = 7 / 6 * (1 + 0.01 * rng.uniform(-1, 1, args.formations))
    kw = dict(n_flyers=N_FLYERS, t_end=args.periods, dt=DT, save_every=1.0, spacing=s0[:, None], **SYSTEM)
    u0 = fl.theory.equilibrium_speed_dimensionless(SYSTEM["re_f"])
    laws = {
        "built-in": (fl.Physics(), {}),
        "copied": (CopiedLaws(), {}),
        "controller": (SpacingController(0.5), dict(control=(1.25, u0), reaction_delay=0.5)),
    }
    flyer_steps = args.formations * N_FLYERS * int(round(args.periods / DT))
    print(f"problem: {args.formations} formations x {N_FLYERS} flyers x {args.periods:g} periods, dt = {DT}; "
          f"{args.threads} thread(s); load average {os.getloadavg()[0]:.2f}")

    for name, (physics, extra) in laws.items():                # compile each kernel first
        started = time.perf_counter()
        fl.simulate(**{**kw, "t_end": 0.05, "save_every": 0.05}, physics=physics, **extra)
        print(f"  compiled {name} in {time.perf_counter() - started:.1f} s")

    times = {name: [] for name in laws}
    results = {}
    names = list(laws)
    for r in range(args.repeats):
        for name in names[r % len(names):] + names[:r % len(names)]:
            physics, extra = laws[name]
            started = time.perf_counter()
            results[name] = fl.simulate(**kw, physics=physics, **extra)
            times[name].append(time.perf_counter() - started)
    load = os.getloadavg()[0]

    base, ref = min(times["built-in"]), results["built-in"]
    print(f"built-in   {base:.3f} s (median {np.median(times['built-in']):.3f} s), "
          f"{flyer_steps / base:.3g} flyer-steps/s")
    same = all(np.array_equal(getattr(ref, k), getattr(results["copied"], k), equal_nan=True)
               for k in ("X", "U", "event_time")) and list(ref.status) == list(results["copied"].status)
    for name, note in (("copied", f"target <= {TARGET:.2f}; results bitwise "
                                  f"{'equal' if same else 'DIFFERENT'}"),
                       ("controller", "senses = True, for information; statuses "
                                      + ", ".join(f"{k} {v}" for k, v in zip(
                                          *np.unique(results['controller'].status, return_counts=True))))):
        best = min(times[name])
        print(f"{name:10s} {best:.3f} s (median {np.median(times[name]):.3f} s): ratio {best / base:.3f} ({note})")
    ratio = min(times["copied"]) / base
    print(f"custom/built-in = {ratio:.3f}: {'meets' if ratio <= TARGET else 'MISSES'} the {TARGET:.2f} target; "
          f"load average at the end {load:.2f}")


if __name__ == "__main__":
    main()
