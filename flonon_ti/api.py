"""The public face: :func:`simulate` and :func:`load`."""

from __future__ import annotations

import math

import numpy as np

from .ensemble import DEFAULT_PHYSICS, run
from .params import DEFAULT_COLLISION_SPACING, DEFAULT_SEPARATION_SPACING, build_problem, numpydoc_parameters
from .physics import check_physics
from .result import Result
from .result import load
from .state import State

__all__ = ["simulate", "load"]


def simulate(
    *,
    n_flyers=2, t_end=60.0, dt=0.01, save_every=0.01, stats_every=None,
    units="dimensionless",
    m_star=0.16, re_f=1500.0, a_star=0.375, amplitude_ratio=1.0, frequency_ratio=1.0, mass_ratio=1.0,
    rho=1.0, mu=0.01, chord=3.8, span=29.0 / 3.8, mass=None, amplitude=None, frequency=None,
    phase=0.0, tau=math.inf, c_t=1.0, c_d=10.0,
    geometry="open", length=None, spacing=1.25, speed=None,
    forcing=(), seed=0,
    collision_spacing=DEFAULT_COLLISION_SPACING, separation_spacing=DEFAULT_SEPARATION_SPACING,
    separation_dwell=None, stall_speed=0.0, on_collision="stop",
    method="ab4", history=None, physics=None, control=(), reaction_delay=0.0,
    progress=False, stop_at_score=None, keep_state=False, start=None,
) -> Result:
    # The docstring is written from the parameter table (params.PARAMETERS), below.
    given = {name: value for name, value in locals().items() if value is not _DEFAULTS[name]}
    if physics is None:
        physics = DEFAULT_PHYSICS
    check_physics(physics)
    if start is not None and "seed" in given:
        raise ValueError(f"seed={given['seed']!r} is not allowed with start=: a state keeps its formations' "
                         "seeds; give new ones with state.reseed(seeds)")
    # Checked here, and kept out of the result's config: a continuation's config is its physical arguments.
    if not isinstance(keep_state, (bool, np.bool_)):
        raise ValueError(f"keep_state={keep_state!r} is not allowed: it must be True or False")
    if start is not None and not isinstance(start, State):
        raise ValueError(f"start={type(start).__name__} is not allowed: a fl.State (res.state of a run with "
                         "keep_state=True) or None")
    problem = build_problem({k: v for k, v in given.items() if k not in ("keep_state", "start")})
    if start is not None:
        start.check_continues(problem, physics)
    return run(problem, physics, progress=bool(progress), start=start, keep_state=bool(keep_state))


# A keyword left at its default is not passed on: the call's config records what
# was given, and a name of the other unit system is refused only when given.
_DEFAULTS = dict(simulate.__kwdefaults__)

simulate.__doc__ = f"""Simulate an ensemble of in-line formations of flapping flyers.

All parameters are keyword-only.  Times and lengths are in the call's units:
leader periods and leader amplitudes A when ``units="dimensionless"``, s and
cm in cgs.  E is the ensemble size (the broadcast of every array argument),
N the number of flyers.  Flyer arguments broadcast against (E, N) as numpy
does (a 1-D array is per flyer, (E, 1) per formation); ``spacing`` against
(E, N-1) (a 1-D array is per bond); formation arguments are a scalar or (E,).
Invalid input raises ``ValueError`` naming the parameter before anything is
compiled.

{numpydoc_parameters()}

Returns
-------
Result
    ``t`` (nt,), ``X``, ``U`` (E, nt, N), ``status`` (E,) ...; see
    :class:`flonon_ti.Result`.
"""
