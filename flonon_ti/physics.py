"""What the flyers obey: the force, wake and kinematics laws the kernel calls.

All quantities are in the kernel's dimensionless units (paper Sec. II.C),
scaled with the leader's amplitude A and frequency f: time in flapping periods
1/f, length in A, speed in A f, heave speed in pi A f, force in F0 =
rho C_T c s (pi A f)^2 / 2.  The Newton law the stepping kernel integrates for
flyer n is

    dU/dt = acceleration(a, b, V_n - W, U, F_ext(t) + external(...), 1 / m_n)
          = [ thrust(a, V_n - W) - drag(b, U) + a (F_ext(t) + external(...)) ] / m_n

with a = C_T pi^2 A* / (2 M*), b = C_D A* / (2 M* sqrt(Re_f)), m_n the mass
ratio, V_n = heave_speed(A_n, dtheta/dt, cos theta) = A_n (dtheta/dt / 2 pi)
cos(theta) the flyer's own heave speed
(A_n = amplitude(...), kappa_A by default), and W = wake(V_{n-1}(t_n), t - t_n,
1/tau) the upstream wake met at the flyer's position.  The flapping phase
obeys dtheta/dt = phase_rate(...).

Extending it
------------
Subclass :class:`Physics`, override any of the ``@ti.func`` methods below with
the *same parameters* (names and order; checked before compiling), and pass
an instance: ``fl.simulate(..., physics=MyPhysics())``.  Constants a law needs
are plain attributes of the instance, read as compile-time constants; numbers
that vary per formation go in ``simulate(control=(c0, c1, ...))`` (up to four,
each a scalar or (E,) array) and reach ``phase_rate`` as ``control[0..3]``.

A controller overrides ``phase_rate`` and/or ``amplitude`` and sets
``senses = True``; the kernel then samples, once per step and
``reaction_delay`` earlier (a simulate argument), the flyer's gap to its
upstream neighbour and their speed difference U_{n-1} - U_n, read from the
recorded knots.  ``sensing_window = w`` (periods) makes the relative speed
the mean over the w before the sample.  With ``senses_wake = True`` it also senses the wake it felt
then, W above (one more delay root a step).  The open leader senses zeros.

Overriding ``amplitude`` makes the kernel record every flyer's amplitude in
its history (8 bytes a knot more), so that the wake carries the amplitude the
upstream flyer had when it passed.  A controlled amplitude scales the heave
*speed*: V = A(t) (dtheta/dt / 2 pi) cos(theta).  Each distinct Physics
instance compiles its own kernel.
"""

import ast
import functools
import inspect
import math
import textwrap

from .backend import ti

TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI   # a product, not a division, on the critical path

__all__ = ["Physics", "check_physics"]


@ti.data_oriented
class Physics:
    """The paper's follower-wake model (the extension point for user laws)."""

    #: set True in a controller: the kernel then samples gap and relative speed
    senses = False
    #: set True to sense the felt wake as well (implies ``senses``)
    senses_wake = False
    #: > 0: the sensed relative speed is its mean over this many leader
    #: periods before the sample (a whole period removes the flapping ripple)
    sensing_window = 0.0

    @property
    def varies_amplitude(self) -> bool:
        """True when ``amplitude`` is overridden (the history then records it)."""
        return type(self).amplitude is not Physics.amplitude

    @property
    def steady_phase(self) -> bool:
        """True when ``phase_rate`` is the default law: this class's, or one whose statements are its.

        The phase then turns by the same angle omega dt every step, and the
        kernel rotates the newest knot's cosine and sine by that angle's,
        kept in the flyer table, instead of integrating the phase and
        rotating by a series.  A copied default law takes the same path, so
        it changes nothing, bit for bit.
        """
        return _same_statements(type(self).phase_rate, Physics.phase_rate)

    @property
    def samples(self) -> bool:
        """True when the kernel must sample the sensed quantities each step."""
        return bool(self.senses or self.senses_wake)

    @ti.func
    def heave_speed(self, amplitude, phase_rate, cos_phase):
        """Heave speed V = A (dtheta/dt / 2 pi) cos(theta), in pi A f (own and upstream alike)."""
        return amplitude * phase_rate * INV_TWO_PI * cos_phase

    @ti.func
    def acceleration(self, thrust_coeff, drag_coeff, relative_heave_speed, speed, force, inv_mass):
        """dU/dt: (thrust - drag + a force) / mass ratio; ``force`` in F0, forcing and external summed."""
        return (self.thrust(thrust_coeff, relative_heave_speed) - self.drag(drag_coeff, speed)
                + thrust_coeff * force) * inv_mass

    @ti.func
    def thrust(self, thrust_coeff, relative_heave_speed):
        """Thrust from the heave speed relative to the ambient wake: a (V - W)^2."""
        return thrust_coeff * relative_heave_speed * relative_heave_speed

    @ti.func
    def drag(self, drag_coeff, speed):
        """Blasius skin friction, ``b |U|^{1/2} U`` (signed, so it opposes motion)."""
        return drag_coeff * ti.sqrt(ti.abs(speed)) * speed

    @ti.func
    def wake(self, upstream_heave_speed, delay, inv_tau):
        """Wake met ``delay`` after the upstream flyer left it: exponential decay."""
        decayed = upstream_heave_speed
        if inv_tau > 0.0:
            decayed = upstream_heave_speed * ti.exp(-delay * inv_tau)
        return decayed

    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        """Flapping phase rate d(theta)/dt; the prescribed 2 pi f_n by default.

        ``flyer`` is 0-based; ``gap`` (in A), ``relative_speed`` (in A f) and
        ``felt_wake`` (in pi A f) are the sensed values (zeros unless
        ``senses`` / ``senses_wake``); ``control`` is a 4-vector of the
        formation's control numbers.
        """
        return prescribed_rate

    @ti.func
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        """Heave amplitude in units of the leader's A; the prescribed kappa_A by default.

        Same inputs as ``phase_rate``.
        """
        return prescribed_amplitude

    @ti.func
    def external(self, t, flyer, position, speed):
        """An extra force in units of F0 (like ``fl.DC``); none in the paper's model."""
        return 0.0


@functools.lru_cache(maxsize=None)
def _same_statements(law, default) -> bool:
    """True when two laws' bodies are the same statements, docstrings aside (their parameters are checked apart)."""
    if law is default:
        return True
    try:
        bodies = [ast.parse(textwrap.dedent(inspect.getsource(f))).body[0].body for f in (law, default)]
    except (OSError, TypeError, SyntaxError, IndexError, AttributeError):
        return False      # no source to compare: treat it as a law of its own
    def statements(body):
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            body = body[1:]
        return [ast.dump(statement) for statement in body]
    return statements(bodies[0]) == statements(bodies[1])


LAWS = ("heave_speed", "acceleration", "thrust", "drag", "wake", "phase_rate", "amplitude", "external")


_CHECKED: set = set()   # (class, its laws) that passed: reading signatures costs ~1 ms a call


def check_physics(physics) -> None:
    """Raise ValueError unless ``physics`` is a Physics whose laws keep their signatures."""
    if not isinstance(physics, Physics):
        raise ValueError(f"physics={physics!r} is not allowed: pass an instance of fl.Physics or a subclass")
    key = (type(physics),) + tuple(getattr(type(physics), name) for name in LAWS)
    if key in _CHECKED:
        return
    for name in LAWS:
        mine = getattr(type(physics), name)
        if not getattr(mine, "_is_taichi_function", False):
            raise ValueError(f"physics.{name} must be decorated with @ti.func (it is called inside the kernel)")
        expected = list(inspect.signature(getattr(Physics, name)).parameters)
        got = list(inspect.signature(mine).parameters)
        if got != expected:
            raise ValueError(f"physics.{name} has parameters ({', '.join(got)}); "
                             f"it must take ({', '.join(expected)})")
    _CHECKED.add(key)
