"""fl.Physics: user laws plugged into the kernel, checked against known answers."""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.backend import ti

BASE = dict(t_end=40.0, dt=0.01, save_every=0.01, m_star=0.16, re_f=1500.0, a_star=0.375)


@ti.data_oriented
class CopiedDefaults(fl.Physics):
    """The default laws, written out again: must change nothing, bit for bit."""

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
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        return prescribed_amplitude  # overriding it also switches the amplitude history on

    @ti.func
    def external(self, t, flyer, position, speed):
        return 0.0


@ti.data_oriented
class FollowerAmplitude(fl.Physics):
    """Flyer 2 flaps with amplitude ``value`` (through the law, not the ratio)."""

    def __init__(self, value):
        self.value = value

    @ti.func
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        amp = prescribed_amplitude
        if flyer == 1:
            amp = self.value
        return amp


@ti.data_oriented
class LeaderStops(fl.Physics):
    """The leader's amplitude drops to zero at t = control[0]."""

    @ti.func
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        amp = prescribed_amplitude
        if flyer == 0 and t >= control[0]:
            amp = 0.0
        return amp


@ti.data_oriented
class HalvesWhenWakeGone(LeaderStops):
    """Also: the follower halves its amplitude once the wake it senses is exactly zero."""

    senses_wake = True

    @ti.func
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        amp = prescribed_amplitude
        if flyer == 0 and t >= control[0]:
            amp = 0.0
        if flyer == 1 and felt_wake == 0.0:
            amp = 0.5 * prescribed_amplitude
        return amp


@ti.data_oriented
class QuadraticDrag(fl.Physics):
    """Pressure drag c U|U| (the older models), with its own coefficient."""

    def __init__(self, coefficient):
        self.coefficient = coefficient

    @ti.func
    def drag(self, drag_coeff, speed):
        return self.coefficient * speed * ti.abs(speed)


@ti.data_oriented
class OwnWakeDecay(fl.Physics):
    """Exponential wake decay with its own f tau, ignoring simulate(tau=...)."""

    def __init__(self, f_tau):
        self.rate = 1.0 / f_tau

    @ti.func
    def wake(self, upstream_heave_speed, delay, inv_tau):
        return upstream_heave_speed * ti.exp(-delay * self.rate)


@ti.data_oriented
class NoInteraction(fl.Physics):
    @ti.func
    def wake(self, upstream_heave_speed, delay, inv_tau):
        return 0.0


@ti.data_oriented
class SpacingController(fl.Physics):
    """Integral control of the phase: the follower lags its flapping until the
    sensed gap equals control[0] upstream wavelengths (control[1] = U0)."""

    senses = True

    def __init__(self, gain):
        self.gain = gain

    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        rate = prescribed_rate
        if flyer > 0:
            rate = prescribed_rate - self.gain * (control[0] - gap / control[1])
        return rate


@ti.data_oriented
class WrongSignature(fl.Physics):
    @ti.func
    def drag(self, speed):
        return speed


@ti.data_oriented
class DocumentedSteadyPhase(fl.Physics):
    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        """The prescribed rate, said again: still the default law."""
        return prescribed_rate   # a comment changes nothing either


@ti.data_oriented
class DoubledPhase(fl.Physics):
    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        return 2.0 * prescribed_rate


def test_only_the_default_phase_law_is_steady():
    # The steady path turns the phase by a tabulated omega dt: it must be taken
    # by the default law and its copies, and by no other law.
    assert fl.Physics().steady_phase and NoInteraction().steady_phase
    assert CopiedDefaults().steady_phase and DocumentedSteadyPhase().steady_phase
    assert not SpacingController(0.5).steady_phase and not DoubledPhase().steady_phase


def test_a_phase_law_of_its_own_flaps_at_its_own_rate():
    # A one-flyer run whose law doubles the rate: its heave (through its speed)
    # must oscillate at twice the frequency of the default's.
    kw = dict(BASE, n_flyers=1, t_end=20.0, save_every=0.01)
    spectra = []
    for physics in (fl.Physics(), DoubledPhase()):
        u = fl.simulate(physics=physics, **kw).U[0, 1000:, 0]
        spectra.append(np.abs(np.fft.rfft(u - u.mean())))
    freqs = np.fft.rfftfreq(1001, d=0.01)
    peak_default, peak_doubled = (freqs[np.argmax(spec)] for spec in spectra)
    # Thrust goes with the square of the heave speed: its ripple is at twice the flapping frequency.
    assert abs(peak_default - 2.0) < 0.1 and abs(peak_doubled - 4.0) < 0.1


def test_copied_default_laws_are_bitwise_identical():
    kw = dict(BASE, n_flyers=3, spacing=1.2, tau=2.0, forcing=(fl.AC(1, 0.05, 0.3),))
    default = fl.simulate(**kw)
    copied = fl.simulate(physics=CopiedDefaults(), **kw)
    assert np.array_equal(default.X, copied.X) and np.array_equal(default.U, copied.U)


def test_amplitude_law_equals_the_amplitude_ratio_bitwise():
    # The past flaps with the prescribed amplitude, so both runs prescribe 0.8;
    # flyer 3 meets flyer 2's wake through the recorded amplitudes.
    kw = dict(BASE, n_flyers=3, spacing=1.2, amplitude_ratio=[1.0, 0.8, 1.0])
    by_ratio = fl.simulate(**kw)
    by_law = fl.simulate(physics=FollowerAmplitude(0.8), **kw)
    assert np.array_equal(by_ratio.X, by_law.X) and np.array_equal(by_ratio.U, by_law.U)


def test_wake_carries_the_amplitude_the_leader_had_when_it_passed():
    # The leader stops flapping at T.  The follower keeps meeting the old,
    # flapped wake until it reaches the leader's position at T; from then on
    # it must accelerate exactly as an isolated flyer (closed-form law).
    stop = 20.0
    res = fl.simulate(n_flyers=2, spacing=1.2, physics=LeaderStops(), control=(stop,), method="rk4",
                      **{**BASE, "t_end": stop + 2.0})
    t, x, u = res.t, res.X[0], res.U[0]
    passage = np.interp(np.interp(stop, t, x[:, 0]), x[:, 1], t)
    assert stop + 0.5 < passage < stop + 1.5          # about one delay later
    h = t[1] - t[0]
    accel = (u[:-4, 1] - 8 * u[1:-3, 1] + 8 * u[3:-1, 1] - u[4:, 1]) / (12 * h)
    tc, uc = t[2:-2], u[2:-2, 1]
    a = math.pi**2 * 0.375 / (2 * 0.16)
    b = 10.0 * 0.375 / (2 * 0.16 * math.sqrt(1500.0))
    isolated = a * np.cos(2 * math.pi * tc) ** 2 - b * np.sqrt(uc) * uc
    before = (tc > stop + 0.05) & (tc < passage - 0.05)
    after = (tc > passage + 0.05) & (tc < stop + 1.9) & np.isfinite(accel)
    assert after.sum() > 20
    assert np.max(np.abs(accel[before] - isolated[before])) > 1.0
    assert np.max(np.abs(accel[after] - isolated[after])) < 1e-4


def test_sensed_wake_vanishes_where_the_leader_stopped_flapping():
    # The follower meets a dead wake from its passage of the leader's position
    # at T on (as above), senses it reaction_delay later, and only then halves
    # its amplitude: isolated-flyer law with A = 1 in between, A = 1/2 after.
    stop, delay = 20.0, 0.5
    res = fl.simulate(n_flyers=2, spacing=1.2, physics=HalvesWhenWakeGone(), control=(stop,), method="rk4",
                      reaction_delay=delay, **{**BASE, "t_end": stop + 2.5})
    t, x, u = res.t, res.X[0], res.U[0]
    passage = np.interp(np.interp(stop, t, x[:, 0]), x[:, 1], t)
    h = t[1] - t[0]
    accel = (u[:-4, 1] - 8 * u[1:-3, 1] + 8 * u[3:-1, 1] - u[4:, 1]) / (12 * h)
    tc, uc = t[2:-2], u[2:-2, 1]
    a = math.pi**2 * 0.375 / (2 * 0.16)
    b = 10.0 * 0.375 / (2 * 0.16 * math.sqrt(1500.0))
    drag = b * np.sqrt(uc) * uc
    flapping = np.cos(2 * math.pi * tc) ** 2
    full = (tc > passage + 0.05) & (tc < passage + delay - 0.05)
    halved = (tc > passage + delay + 0.05) & (tc < stop + 2.4)
    assert full.sum() > 20 and halved.sum() > 20
    assert np.max(np.abs(accel[full] - (a * flapping[full] - drag[full]))) < 1e-4
    assert np.max(np.abs(accel[halved] - (0.25 * a * flapping[halved] - drag[halved]))) < 1e-4


def test_quadratic_drag_gives_its_closed_form_speed():
    c = 0.25
    res = fl.simulate(n_flyers=1, physics=QuadraticDrag(c), **BASE)
    a = math.pi**2 * 0.375 / (2 * 0.16)          # C_T pi^2 A* / (2 M*)
    u_star = math.sqrt(a * 0.5 / c)              # a <V^2> = c U^2
    tail = res.t >= 20.0
    assert abs(np.mean(res.U[0, tail, 0][:-1]) / u_star - 1) < 0.005


def test_own_exponential_wake_matches_finite_tau_theory():
    f_tau = 2.0
    res = fl.simulate(n_flyers=2, spacing=1.2, physics=OwnWakeDecay(f_tau), stats_every=20.0,
                      **{**BASE, "t_end": 60.0})
    stable, _ = fl.theory.equilibrium_spacings(f_tau, 2.0)
    root = stable[np.argmin(np.abs(stable - 1.2))]   # the j = 1 state
    assert abs(root - 7 / 6) > 0.03                  # differs from the infinite-tau 1 + 1/6
    s_mean = res.stats["S_mean"][0, -1, 1]
    assert abs(s_mean / root - 1) < 0.01


def test_law_without_interaction_makes_followers_isolated():
    res = fl.simulate(n_flyers=3, spacing=1.2, physics=NoInteraction(), **BASE)
    assert np.array_equal(res.U[0, :, 1], res.U[0, :, 0])
    assert np.array_equal(res.U[0, :, 2], res.U[0, :, 0])


def test_controller_holds_the_commanded_spacing():
    # Uncontrolled, the pair settles at 1 + 1/6; the controller lags the
    # follower's phase until the gap is 1.3 wavelengths (S* = 1/6 + j + phi/2pi).
    u0 = fl.theory.equilibrium_speed_dimensionless(1500.0)
    target = 1.3
    res = fl.simulate(n_flyers=2, spacing=7 / 6, physics=SpacingController(0.5), control=(target, u0),
                      reaction_delay=0.5, stats_every=10.0, **{**BASE, "t_end": 120.0})
    assert res.status[0] == "ok"
    gap_in_wavelengths = (res.X[0, -2000:, 0] - res.X[0, -2000:, 1]).mean() / u0
    assert abs(gap_in_wavelengths - target) < 0.005


def test_wrong_signature_is_a_clear_error():
    with pytest.raises(ValueError, match="physics.drag"):
        fl.simulate(n_flyers=2, physics=WrongSignature(), **BASE)


def test_not_a_physics_is_rejected():
    with pytest.raises(ValueError, match="physics"):
        fl.simulate(n_flyers=2, physics=object(), **BASE)
