"""The public face: :func:`simulate` and :func:`load`."""

from __future__ import annotations

from .ensemble import DEFAULT_PHYSICS, run
from .params import build_problem
from .physics import check_physics
from .result import Result
from .store import load

__all__ = ["simulate", "load"]


def simulate(**kwargs) -> Result:
    """Simulate an ensemble of in-line formations of flapping flyers.

    Parameters (keywords only; see the README for the full table)
    ----------
    n_flyers : int >= 1, default 2
    t_end, dt, save_every, stats_every : times in the call's units (leader
        periods when dimensionless, seconds in cgs); t_end, save_every and
        stats_every are whole multiples of dt.  ``save_every=None`` keeps only
        the last state; ``stats_every`` sets the window of the running
        statistics (mean, std, min, max of S_n and U_n).
    units : "dimensionless" (m_star, re_f, a_star, amplitude_ratio,
        frequency_ratio, mass_ratio) or "cgs" (rho, mu, chord, span, mass,
        amplitude [cm, peak-to-peak], frequency [Hz]).  ``phase``, ``tau``,
        ``c_t`` and ``c_d`` belong to both; ``tau`` is in periods or seconds.
    geometry : "open" or "cyclic" (needs ``length``, the circumference).
    spacing : initial S0 in units of the upstream wavelength U0 / f_{n-1}.
    speed : initial speed U0 (None: the leader's isolated equilibrium U*).
    forcing : sequence of :class:`DC`, :class:`AC`, :class:`Impulse`.
    on_collision : "stop" freezes a formation at its first event;
        "truncate" drops the failing flyer and all behind it and carries on.
    collision_spacing : S below which a bond counts as a collision (default
        0.01, the paper's "slightly above zero"), or "chord" for a gap below
        one chord.  Near contact the follower's thrust collapses and it can
        bounce back from S ~ 0.02, so the choice matters.
    separation_spacing : S above which an open-chain bond counts as broken
        (default 4; inf: never); it also sizes the wake history buffer.  S is
        measured with the upstream flyer's period-mean speed.
    separation_dwell : how long S must stay above ``separation_spacing`` before
        the bond counts as broken (call's time unit; default None: one period of
        the bond mode from fl.theory, at least one flap).
    stall_speed : speed at or below which a flyer stalls (default 0; -inf: never).
    history : optional length of the wake history (call's time unit).
    physics : a :class:`Physics` instance (default: the paper's laws).
    control : up to four numbers (scalars or (E,)) handed to ``Physics.phase_rate``.
    reaction_delay : how long before each step a controller senses (multiple of dt).
    progress : show a progress bar.

    Flyer arguments (amplitude, frequency, phase, mass and the ratios)
    broadcast against (E, N); formation arguments are scalars or (E,);
    ``spacing`` may also be (E, N-1).

    Returns
    -------
    Result
    """
    physics = kwargs.get("physics")
    if physics is None:
        physics = DEFAULT_PHYSICS
    check_physics(physics)
    progress = bool(kwargs.get("progress", False))
    problem = build_problem(kwargs)
    return run(problem, physics, progress=progress)
