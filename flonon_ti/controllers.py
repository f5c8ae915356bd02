"""Feedback controllers built on :class:`fl.Physics`: followers that damp their bond.

Why passive formations break: a bond is a spring (the wake's phase sets the
thrust) with little damping (the drag's, damping ratio ~0.1-0.2), driven by
the upstream flyer's motion.  Near resonance it passes the motion on amplified
(gain ~2.5 at M* = 0.16), so a disturbance grows down the chain: the flonon.
A transfer gain at most 1 needs more damping than the drag gives.

:class:`GapDamper` adds it.  Each follower (not the leader) senses its gap to
the upstream neighbour and the gap's mean rate over the last flapping period
(the window removes the flap-by-flap ripple of the speeds), both a reaction
time ``reaction_delay`` old, and sets its heave amplitude

    A_n = kappa_A [1 + k_v <dg/dt> / lambda + k_p (g / lambda - S_target)],

clipped to [0, ``max_amplitude`` kappa_A]: a gap opening up (dg/dt > 0) means
more thrust.  With ``lambda = U0 / f`` the lattice wavelength, ``k_v`` is
chosen from the bond's natural frequency omega_0 (``fl.theory``) so that the
bond's total damping ratio is ``damping_ratio`` (the drag gives zeta_D):
``k_v = 2 (zeta - zeta_D) omega_0 lambda / (a (1 - cos psi*))``, where ``a (1 - cos psi*)``
is dT/dA at the lattice site (cos psi* = 1/2 for identical flyers, infinite tau).

A damping force only works when it is in time: the sensed rate lags the
truth by ``reaction_delay`` plus half the window, and once that lag is a
sizeable part of the bond period 2 pi / omega_0 the "damping" pumps energy in.
``experiments/control.py`` measures how short the reaction must be.
"""

import numpy as np

from .backend import ti
from .physics import Physics
from . import theory

__all__ = ["GapDamper"]


@ti.data_oriented
class GapDamper(Physics):
    """Amplitude feedback on the gap's mean rate (and optionally the gap error).

    Per-formation numbers, in ``simulate(control=...)`` (build them with
    :meth:`control_for`): ``(target spacing, wavelength lambda, k_v, k_p)``.
    """

    senses = True

    def __init__(self, sensing_window=1.0, max_amplitude=3.0):
        if not sensing_window > 0.0:
            raise ValueError(f"sensing_window={sensing_window!r} is not allowed: it must be > 0 periods")
        if not max_amplitude > 1.0:
            raise ValueError(f"max_amplitude={max_amplitude!r} is not allowed: it must be > 1 (times kappa_A)")
        self.sensing_window = float(sensing_window)
        self.max_amplitude = float(max_amplitude)

    @staticmethod
    def control_for(m_star, re_f, a_star, *, damping_ratio=0.42, stiffness_gain=0.0,
                    spacing=1.0 + 1.0 / 6.0, c_t=1.0, c_d=10.0):
        """``control`` numbers for identical flyers on the lattice ``spacing`` (infinite tau).

        ``damping_ratio`` is the bond's total damping ratio to reach: the
        controller adds what the drag's (``fl.theory.damping_ratio_dimensionless``)
        lacks, nothing where the drag gives enough.  ``stiffness_gain`` is k_p
        (amplitude per wavelength of gap error).  Arguments broadcast to (E,)
        like ``simulate``'s formation arguments.
        """
        m_star, re_f, a_star, target = np.broadcast_arrays(*(np.asarray(v, float) for v in
                                                             (m_star, re_f, a_star, damping_ratio)))
        passive = np.asarray(theory.damping_ratio_dimensionless(m_star, re_f, a_star, spacing, np.inf,
                                                                c_t=c_t, c_d=c_d), float)
        ratio = np.maximum(target - passive, 0.0)
        a, _ = theory.model_coefficients(m_star, re_f, a_star, c_t, c_d)
        wavelength = np.asarray(theory.equilibrium_speed_dimensionless(re_f, c_t, c_d), float)
        omega0 = 2.0 * np.pi * np.asarray(theory.resonant_frequency_dimensionless(
            m_star, re_f, a_star, spacing, np.inf, c_t=c_t, c_d=c_d), float)
        thrust_per_amplitude = np.asarray(a, float) * (1.0 - np.cos(2.0 * np.pi * spacing))
        k_v = 2.0 * ratio * omega0 * wavelength / thrust_per_amplitude
        return (np.broadcast_to(float(spacing), k_v.shape).copy(), wavelength, k_v,
                np.broadcast_to(float(stiffness_gain), k_v.shape).copy())

    @ti.func
    def amplitude(self, t, flyer, prescribed_amplitude, gap, relative_speed, felt_wake, control):
        amp = prescribed_amplitude
        if flyer > 0:
            wavelength = control[1]
            change = control[2] * relative_speed / wavelength + control[3] * (gap / wavelength - control[0])
            amp = prescribed_amplitude * ti.min(ti.max(1.0 + change, 0.0), self.max_amplitude)
        return amp
