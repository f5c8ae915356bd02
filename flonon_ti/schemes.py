"""The time-stepping schemes as data: coefficients, start-up and order, read by kernel and twin.

Each scheme is a :class:`Scheme`.  The multistep ones keep the past slopes
newest first; their weights are integers over a common denominator, so that
kernel and twin add the same exact numbers.

* ``ab4``: Adams-Bashforth 4 on f_k .. f_{k-3}, one evaluation a step, started
  by three RK4 steps (the steady past is not on the solution's branch: dU/dt
  jumps at t = 0).
* ``abm6``: Adams-Bashforth 6 predictor on f_k .. f_{k-5} and the five-step
  Adams-Moulton corrector of order 6 on f_{k+1} .. f_{k-4}, in PEC mode (one
  evaluation a step), started by five RK4 steps.
* ``rk4``: classical Runge-Kutta (four evaluations a step).

``order`` is the formula's own order; ``observed_order`` what a run shows as
dt -> 0: all use the cubic Hermite past, whose error (h^4 / 384) caps every
scheme at four.

A scheme also declares what its callers would otherwise spell out: the past
accelerations a flyer keeps, their bytes per flyer (the memory estimate),
whether the lockstep kernel runs it, and a line for the docs.  Validation,
error text, the memory estimate, the allocation and the twin read
:data:`SCHEMES`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Scheme", "SCHEMES", "AB4", "ABM6", "RK4", "RK4_TABLEAU", "CODES", "PAST_ORDER", "METHOD_NAMES", "spelled"]

PAST_ORDER = 4   # cubic Hermite interpolation of the recorded past


@dataclass(frozen=True)
class Scheme:
    """One stepping scheme.

    name : the ``method`` string.
    code : the integer the kernel is compiled for.
    order : order of the formula itself.
    startup_steps : steps taken by RK4 before the formula takes over.
    denominator : common denominator of the weights.
    predictor : weights of f_k, f_{k-1}, ... (explicit formula).
    corrector : weights of f_{k+1}, f_k, ... (implicit formula, PEC), or ().
    slopes_kept : past accelerations each flyer keeps, newest first.
    slope_bytes : their bytes per flyer in the larger of the two kernels' layouts
        (the lockstep kernel's ring of eight is 64).
    lockstep : the lockstep kernel (``flonon_ti.lockstep``) runs it.
    description : one line for the docs.
    """

    name: str
    code: int
    order: int
    startup_steps: int
    denominator: float = 1.0
    predictor: tuple = ()
    corrector: tuple = ()
    slopes_kept: int = 3
    slope_bytes: int = 24
    lockstep: bool = False
    description: str = ""

    @property
    def observed_order(self) -> int:
        return min(self.order, PAST_ORDER)


# Butcher tableau of classical RK4: nodes c, stage matrix a (lower rows), weights b (x 6).
RK4_TABLEAU = dict(c=(0.0, 0.5, 0.5, 1.0), a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), b=(1.0, 2.0, 2.0, 1.0),
                   b_denominator=6.0)

AB4 = Scheme("ab4", 0, 4, 3, 24.0, (55.0, -59.0, 37.0, -9.0),
             slopes_kept=3, slope_bytes=64, lockstep=True, description="Adams-Bashforth 4, started by RK4")
# RK4 keeps AB4's three accelerations, unread.
RK4 = Scheme("rk4", 1, 4, 2**31 - 1, slopes_kept=3, slope_bytes=24, description="classical Runge-Kutta 4")
# ABM6: 72 B a flyer in the scalar kernel (24, and 48 more), above the lockstep ring's 64.
ABM6 = Scheme("abm6", 2, 6, 5, 1440.0, (4277.0, -7923.0, 9982.0, -7298.0, 2877.0, -475.0),
              (475.0, 1427.0, -798.0, 482.0, -173.0, 27.0),
              slopes_kept=6, slope_bytes=72, lockstep=True,
              description="Adams-Bashforth 6 predicting, Adams-Moulton 6 correcting (PEC), started by RK4")

# In the order the docs and error text name them.
SCHEMES = {s.name: s for s in (AB4, ABM6, RK4)}
CODES = {s.code: s for s in SCHEMES.values()}
METHOD_NAMES = tuple(SCHEMES)


def spelled() -> str:
    """The ``method`` strings for docs: ``'"ab4", "abm6" or "rk4"'``."""
    names = [f'"{name}"' for name in METHOD_NAMES]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]
