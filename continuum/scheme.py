"""The continuum's finite-volume scheme as data, shared by both kernel languages.

:mod:`.numpy_scheme` (the reference) and :mod:`.taichi_scheme` (the fast one)
implement the same stage from the constants and weights here; tests compare them.

Label.  Cells of width ``dn`` carry averages ``g_i, U_i, X_i``.  The gap obeys the
conservation law ``d_t g + d_n Phi = 0`` whose flux ``Phi`` (the mean speed of a
member and its upstream neighbour) solves the label ODE ``d_n Phi = 2 (U - Phi)``
from the leader downstream.  The interface flux is that ODE integrated exactly
across each cell over a MUSCL (MC-limited) linear reconstruction of ``U``:

    Phi_{i+1/2} = e^{-2 dn} Phi_{i-1/2} + (1 - e^{-2 dn}) U_i + J(dn) sigma_i,

an upwind flux (it depends only on cells ahead, as the wake coupling does) and
second order in ``dn``.  ``dg_i/dt = -(Phi_{i+1/2} - Phi_{i-1/2})/dn`` telescopes:
the formation's length changes only through its ends (on a ring it is constant).
The operator ``U -> d_n Phi`` is bounded (norm 2), so the time step is set by
the flyers' dynamics, not by a CFL condition on ``dn``.

Wake memory.  Each cell keeps knots ``(Y, dY/dt)`` of the upstream neighbour's
trajectory ``Y = X + g`` at every step (a ring buffer), and the wake age ``h``
solves ``Y(t - h) = X(t)`` by Newton's method on the cubic Hermite interpolant
(round-off on the interpolant).  A root inside the current step uses the piece
from the last knot to the stage's own state, which is known before ``h``.

Time.  Shu-Osher SSP-RK3 (third order, strong-stability preserving).

Orders: 2 in ``dn``, 3 in ``dt`` (Hermite past: 4).

Events are checked once a step (stage 1, on the state at ``t_n``); the DDE's
breaking point (the steady past meets the initial state with a jump in
``d^2 Y/dt^2``) costs one order of ``dt`` once the wake window reaches ``t = 0``.
"""

import math

from flonon_ti.outcomes import KINDS

__all__ = ["ORDER_LABEL", "ORDER_TIME", "SSP_RK3", "STAGE_OUTPUT", "STATUS", "COLLISION",
           "SEPARATION", "STALL", "DIVERGED", "NEWTON_ITERATIONS", "NEWTON_TOL",
           "flux_decay", "flux_slope_weight"]

ORDER_LABEL = 2
ORDER_TIME = 3
# SSP-RK3 (Shu-Osher): y_{k+1} = alpha y_n + beta (y_k + dt f(t_n + c dt, y_k)).
SSP_RK3 = ((0.0, 1.0, 0.0), (0.75, 0.25, 1.0), (1.0 / 3.0, 2.0 / 3.0, 0.5))
# Three state buffers: stage k reads buffer k (buffer 0 holds y_n) and writes
# buffer STAGE_OUTPUT[k]; after stage 2 buffers 0 and 1 swap, so y_{n+1} is buffer 0.
STAGE_OUTPUT = (1, 2, 1)
# The outcome kinds the continuum reports, from the package's one declaration;
# a code is the kind's index here (the same as the chain's kernel code).
STATUS = tuple(k.name for k in KINDS if k.continuum)
COLLISION, SEPARATION, STALL, DIVERGED = (STATUS.index(n) for n in ("collision", "separation", "stall", "diverged"))
NEWTON_ITERATIONS = 30
NEWTON_TOL = 1e-13


def flux_decay(dn):
    """``e^{-2 dn}``: decay of the flux ODE across one cell."""
    return math.exp(-2.0 * dn)


def flux_slope_weight(dn):
    """``J(dn) = int_0^dn 2 e^{-2 z} (dn/2 - z) dz``, weight of the MUSCL slope.

    ``J = dn/2 - 1/2 + (dn/2 + 1/2) e^{-2 dn}``; for small ``dn`` that cancels, so
    the series ``sum_k (-2)^k (-k) dn^{k+2} / (k! (k+1) (k+2)) = dn^3/3 - ...`` is used.
    """
    d = float(dn)
    if d > 0.1:
        return 0.5 * d - 0.5 + (0.5 * d + 0.5) * math.exp(-2.0 * d)
    total, fact = 0.0, 1.0
    for k in range(1, 30):
        fact *= k
        total += (-2.0) ** k * (-k) * d ** (k + 2) / (fact * (k + 1) * (k + 2))
    return total
