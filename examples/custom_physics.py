"""Your own physics: a subclass of ``fl.Physics`` whose laws the kernel calls.

Here: pressure drag c U|U| (the older models) instead of the paper's skin
friction b |U|^{1/2} U, and a wake that decays with its own time constant.
Run it as a script,

    python examples/custom_physics.py

or name the class in a config file (``examples/custom_physics.toml``):

    physics = "custom_physics.py:PressureDrag"   # relative to the config's folder
    [physics_args]                               # the constructor's keywords
    coefficient = 0.25
    f_tau = 4.0

Rules (see ``flonon_ti/physics.py``): override any law with the *same
parameters* as the default (checked before compiling), decorate it with
``@ti.func`` and the class with ``@ti.data_oriented``, and keep the class in
a file (Taichi reads its source).  Constants are plain attributes set in
``__init__``; the kernel reads them as compile-time constants.  Every
quantity is dimensionless, scaled with the leader's amplitude A and
frequency f: time in periods 1/f, length in A, speed in A f, heave speed in
pi A f, force in F0 = rho C_T c s (pi A f)^2 / 2.  The kernel integrates

    m_n dU/dt = thrust(a, V - W) - drag(b, U) + a (forcing + external(...))

so thrust and drag return accelerations in A f^2 (before the division by
the mass ratio m_n), and external a force in F0 (the kernel multiplies it
by a, as it does fl.DC forcing).
"""

import math

import flonon_ti as fl
from flonon_ti.backend import ti


@ti.data_oriented
class PressureDrag(fl.Physics):
    """Drag c U|U| with its own coefficient c, and a wake decaying over f tau periods.

    Parameters
    ----------
    coefficient : c in 1/A (an acceleration in A f^2 per (A f)^2 of speed); > 0.
    f_tau : the wake's decay time in periods (inf: it never decays); > 0.
    """

    def __init__(self, coefficient=0.25, f_tau=math.inf):
        if not coefficient > 0 or not f_tau > 0:
            raise ValueError(f"coefficient and f_tau must be > 0, got {coefficient!r} and {f_tau!r}")
        self.coefficient = float(coefficient)
        self.rate = 0.0 if math.isinf(f_tau) else 1.0 / float(f_tau)     # 1/(f tau)

    @ti.func
    def drag(self, drag_coeff, speed):
        """drag_coeff: the model's b (unused here); speed: U in A f. Returns c U|U|."""
        return self.coefficient * speed * ti.abs(speed)

    @ti.func
    def wake(self, upstream_heave_speed, delay, inv_tau):
        """The upstream heave speed (pi A f) met ``delay`` periods after it was shed.

        ``inv_tau`` is simulate's 1/(f tau); this law uses its own rate instead.
        """
        return upstream_heave_speed * ti.exp(-delay * self.rate)


def main():
    system = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
    laws = PressureDrag(coefficient=0.25, f_tau=4.0)
    # One flyer: speed from the balance a <V^2> = c U^2, with <V^2> = 1/2.
    solo = fl.simulate(n_flyers=1, t_end=40.0, save_every=0.01, physics=laws, **system)
    a = math.pi**2 * system["a_star"] / (2 * system["m_star"])      # C_T pi^2 A* / (2 M*)
    u_star = math.sqrt(a * 0.5 / laws.coefficient)
    tail = solo.t >= 20.0
    print(f"solo: mean speed {solo.U[0, tail, 0][:-1].mean():.4f} A f, closed form {u_star:.4f} A f")
    # A pair under the same laws: where does the follower settle?
    pair = fl.simulate(n_flyers=2, t_end=60.0, spacing=1.25, stats_every=10.0, physics=laws, **system)
    print(f"pair: {pair.status[0]}, mean spacing over the last 10 periods "
          f"S = {pair.stats['S_mean'][0, -1, 1]:.4f} upstream wavelengths")


if __name__ == "__main__":
    main()
