"""Physics of the continuum: averaged thrust with wake memory, drag, the leader.

The continuum (see ``DERIVATION.md`` beside this file) lives over the member
label ``n`` (Lagrangian) and time ``t``, in the paper's dimensionless units
(Sec. II.C): time in leader periods ``1/f``, length in amplitudes ``A``, speed in
``A f``, force in ``F0 = rho C_T c s (pi A f)^2 / 2``.  Its fields are the gap
``g(n, t)`` to the upstream neighbour (the local spacing, ``1/density``) and the
speed ``U(n, t)``; the wake age ``h(n, t)`` follows from their history.

    (1 + 1/2 d_n) d_t g + d_n U = 0             members are conserved (box closure)
    d_t U = a [T(h) + F] - b |U|^{1/2} U        averaged thrust, drag
    X(n, t) - X(n, t - h) = g(n, t - h)         wake memory: h is the wake's age

with ``T(h) = 1/2 + E^2/2 - E cos(2 pi h)``, ``E = exp(-h / f_tau)`` (the paper's
steady-theory bracket, Eq. onlyThrust), ``a = C_T pi^2 A*/(2 M*)`` and
``b = C_D A*/(2 M* sqrt(Re_f))``.  The leader (label 1) is the boundary: it feels
no wake, ``dU_1/dt = a [1/2 + F_1(t)] - b |U_1|^{1/2} U_1``.

This module holds the pointwise laws (no grid, no stepping): :class:`Model`, the
lattice state, the equilibrium "fundamental diagram" ``U_e(g)`` of the traffic
analogy, and the leader's forcing.  Pure NumPy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flonon_ti import theory
from flonon_ti.forcing import FORCING_KINDS, spelled

__all__ = ["Model", "Lattice", "FundamentalDiagram", "leader_force", "check_forcing"]

TWO_PI = 2.0 * math.pi
# The forcing kinds the continuum takes on its leader (a Gust's random force it does not).
CONTINUUM_KINDS = tuple(kind for kind in FORCING_KINDS if kind.continuum)


class Lattice(NamedTuple):
    """The uniform lattice state (dimensionless units).

    Attributes
    ----------
    spacing : ``S* = h*``, the gap in wavelengths ``U*/f`` (also the wake age).
    speed : ``U*`` [A f], the isolated leader's speed.
    gap : ``g* = S* U*`` [A].
    density : ``1/g*`` members per ``A``.
    """

    spacing: float
    speed: float
    gap: float
    density: float


class FundamentalDiagram(NamedTuple):
    """Steady states of a uniform chain with wake age ``h`` (1-D arrays).

    ``a T(h) = b U^{3/2}`` gives ``U = U* (2 T(h))^{2/3}``; the gap is ``g = h U``.
    ``wave_speed = dU/dg`` is the label-space speed of the reduced (equilibrium)
    conservation law ``d_t g + d_n U_e(g) = 0`` [members per period].
    """

    wake_age: np.ndarray
    gap: np.ndarray
    speed: np.ndarray
    wave_speed: np.ndarray


@dataclass(frozen=True)
class Model:
    """Dimensionless groups of a chain of identical flyers (paper Sec. II.C).

    Parameters
    ----------
    m_star, re_f, a_star : float
        ``M*``, ``Re_f``, ``A*`` (defaults: the paper's baseline 0.16, 1500, 0.375).
    c_t, c_d : float
        Thrust and drag coefficients.
    f_tau : float
        Wake decay ``f tau`` in periods; ``inf`` (the paper's Sec. V) allowed.
    """

    m_star: float = 0.16
    re_f: float = 1500.0
    a_star: float = 0.375
    c_t: float = 1.0
    c_d: float = 10.0
    f_tau: float = math.inf

    def __post_init__(self):
        for name in ("m_star", "re_f", "a_star", "c_t", "c_d"):
            v = float(getattr(self, name))
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f"{name}={getattr(self, name)!r} is not allowed: "
                                 "it must be a positive finite number")
        if not float(self.f_tau) > 0.0:
            raise ValueError(f"f_tau={self.f_tau!r} is not allowed: it must be > 0 (inf allowed)")

    # ---------------------------------------------------------------- coefficients
    @property
    def thrust_coefficient(self) -> float:
        """``a = C_T pi^2 A* / (2 M*)``: ``F0`` as an acceleration [A f^2]."""
        return float(theory.model_coefficients(self.m_star, self.re_f, self.a_star,
                                               self.c_t, self.c_d)[0])

    @property
    def drag_coefficient(self) -> float:
        """``b = C_D A* / (2 M* sqrt(Re_f))`` [A f^2 per (A f)^{3/2}]."""
        return float(theory.model_coefficients(self.m_star, self.re_f, self.a_star,
                                               self.c_t, self.c_d)[1])

    @property
    def leader_speed(self) -> float:
        """Isolated flyer's speed ``U* = (a / (2 b))^{2/3}`` [A f] (paper Eq. Ueqm)."""
        return float(theory.equilibrium_speed_dimensionless(self.re_f, self.c_t, self.c_d))

    @property
    def inv_f_tau(self) -> float:
        return 0.0 if math.isinf(self.f_tau) else 1.0 / float(self.f_tau)

    # ---------------------------------------------------------------- pointwise laws
    def wake_thrust(self, wake_age):
        """Period-averaged thrust ``T(h)`` [F0] on a member whose wake is ``h`` old.

        ``<[cos 2 pi t - E cos 2 pi (t - h)]^2> = 1/2 + E^2/2 - E cos(2 pi h)``,
        ``E = exp(-h / f_tau)`` (:func:`flonon_ti.theory.mean_thrust`).
        """
        h = np.asarray(wake_age, float)
        e = np.exp(-h * self.inv_f_tau)
        return 0.5 + 0.5 * e * e - e * np.cos(TWO_PI * h)

    def wake_thrust_slope(self, wake_age):
        """``dT/dh`` [F0 per period]."""
        h = np.asarray(wake_age, float)
        e = np.exp(-h * self.inv_f_tau)
        k = self.inv_f_tau
        return -k * e * e + e * (TWO_PI * np.sin(TWO_PI * h) + k * np.cos(TWO_PI * h))

    def drag(self, speed):
        """Drag per unit mass ``b |U|^{1/2} U`` [A f^2] (odd in ``U``)."""
        u = np.asarray(speed, float)
        return self.drag_coefficient * np.sqrt(np.abs(u)) * u

    def acceleration(self, wake_age, speed, force=0.0):
        """``dU/dt = a [T(h) + F] - b |U|^{1/2} U`` of a follower; ``force`` in F0."""
        return self.thrust_coefficient * (self.wake_thrust(wake_age) + force) - self.drag(speed)

    def leader_acceleration(self, speed, force=0.0):
        """The open leader feels no wake: ``a [1/2 + F] - b |U|^{1/2} U``."""
        return self.thrust_coefficient * (0.5 + force) - self.drag(speed)

    # ---------------------------------------------------------------- steady states
    def lattice(self, near=7.0 / 6.0) -> Lattice:
        """The stable lattice spacing nearest ``near`` and its speed, gap and density."""
        stable, _ = theory.equilibrium_spacings(self.f_tau, float(near) + 1.0)
        if stable.size == 0:
            raise ValueError(f"no stable lattice spacing below {float(near) + 1.0} for f_tau={self.f_tau}")
        s = float(stable[np.argmin(np.abs(stable - near))])
        u = self.leader_speed
        return Lattice(spacing=s, speed=u, gap=s * u, density=1.0 / (s * u))

    def linear_chain(self, near=7.0 / 6.0) -> theory.LinearChain:
        """The discrete chain linearised about :meth:`lattice` (``fl.theory.linear_chain``)."""
        return theory.linear_chain(self.m_star, self.re_f, self.a_star, self.lattice(near).spacing,
                                   self.f_tau, c_t=self.c_t, c_d=self.c_d)

    def fundamental_diagram(self, wake_age) -> FundamentalDiagram:
        """Uniform steady states ``(g, U)`` parametrised by the wake age ``h``.

        Balancing ``a T(h) = b U^{3/2}`` gives ``U = U* (2 T(h))^{2/3}``; in a steady
        chain the upstream member passed ``h`` ago at speed ``U``, so ``g = h U``.
        The slope ``dU/dg = U'(h) / (U + h U'(h))`` with ``U'(h) = (2/3) U (T'/T)``.
        At the lattice it equals ``c_1 = K / (gamma + K S*)`` (see
        :func:`continuum.linear.long_wave`).
        """
        h = np.asarray(wake_age, float)
        t = self.wake_thrust(h)
        u = self.leader_speed * np.cbrt(2.0 * t) ** 2
        du = (2.0 / 3.0) * u * self.wake_thrust_slope(h) / t
        return FundamentalDiagram(wake_age=h, gap=h * u, speed=u, wave_speed=du / (u + h * du))


# ------------------------------------------------------------------ forcing of the leader

def check_forcing(forcing):
    """Validate ``forcing`` (the kinds the continuum takes, on flyer 1); return a tuple.

    The continuum's leader is its boundary, the only member with its own ODE, so
    forcing must act on flyer 1 and every argument must be a scalar; each kind
    adds its own checks (:mod:`flonon_ti.forcing`).
    """
    if not isinstance(forcing, (list, tuple)):
        forcing = (forcing,)
    out = []
    for i, term in enumerate(tuple(forcing)):
        if not isinstance(term, CONTINUUM_KINDS):
            raise ValueError(f"forcing[{i}]={term!r} is not allowed: use {spelled(CONTINUUM_KINDS)}")
        for name in term.fields:
            v = np.asarray(getattr(term, name), float)
            if v.ndim != 0 or not np.isfinite(v):
                raise ValueError(f"forcing[{i}].{name}={getattr(term, name)!r} is not allowed: "
                                 "the continuum takes one finite scalar per argument")
        who = term.fields[0]
        if int(getattr(term, who)) != 1:
            raise ValueError(f"forcing[{i}].{who}={getattr(term, who)!r} is not allowed: the continuum "
                             "forces only its leader (flyer 1), its boundary")
        term.check(f"forcing[{i}]", {name: np.asarray(getattr(term, name), float) for name in term.fields}, None)
        out.append(term)
    return tuple(out)


def leader_force(forcing, t):
    """Force on the leader at time ``t`` [periods], in units of ``F0``.

    Each term's ``force_at`` (the conventions of ``flonon_ti.forcing``): DC
    ``force`` from ``t_on``; AC ``amplitude sin(2 pi frequency t - phase)``
    from ``t_on``; Impulse the truncated Gaussian whose time integral is
    ``magnitude``.
    """
    total = 0.0
    for term in forcing:
        total += term.force_at(t)
    return total
