"""The tables the kernels read: the formation table, the flyer table and the forcing table.

:func:`flonon_ti.params.build_problem` validates and broadcasts; this module
lays the result out in the columns the kernel, the lockstep kernel and the
twin read by name (``FORMATION_COLUMNS``, ``FLYER_COLUMNS``; the forcing
table's columns come from the forcing kinds' records).
"""

from __future__ import annotations

import math

import numpy as np

from .checks import fail
from .forcing import CODE_COLUMN, FIRST_NUMBER, FLYER_COLUMN, FORCING_WIDTH

__all__ = ["FORMATION_COLUMNS", "FLYER_COLUMNS", "FORCING_WIDTH", "to_ensemble", "to_flyers", "formation_tables",
           "bond_period", "forcing_table"]

# Columns of the per-formation parameter table (E, len(FORMATION_COLUMNS)).
FORMATION_COLUMNS = {name: i for i, name in enumerate((
    "dt", "thrust", "drag", "inv_tau", "length", "cyclic",
    "collision_spacing", "collision_gap", "separation_spacing", "separation_dwell", "stall_speed",
    "reference_speed",
    "reaction_steps", "window_steps",
    "forcing_terms",
))}
# Columns of the per-flyer parameter table (E, N, 7): 1/mass ratio, kappa_A,
# flapping angular frequency 2 pi kappa_f; period_steps: the flyer's prescribed
# period in whole steps (the separation check's window); phase_step = omega dt,
# and its cosine and sine: a steady phase turns by it every step (the kernel
# rotates the newest knot's cosine and sine by it, no series).
FLYER_COLUMNS = {name: i for i, name in enumerate(("inv_mass", "amplitude", "omega", "period_steps",
                                                   "phase_step", "cos_step", "sin_step"))}


def to_ensemble(arr, e):
    """Broadcast a validated formation argument to (E,)."""
    return np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (e,)).astype(float).copy()


def to_flyers(arr, e, n):
    """Broadcast a validated flyer argument to (E, N)."""
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    return np.broadcast_to(arr, (e, n)).astype(float).copy()


def formation_tables(inputs, groups, lattice, timing, choices, e, n) -> tuple:
    """The per-formation table (E, len(FORMATION_COLUMNS)), per-flyer table (E, N, len(FLYER_COLUMNS)) and the event thresholds."""
    v, g, dt = inputs.values, groups, timing.dt
    fe = lambda a: to_ensemble(a, e)  # noqa: E731
    coll_gap = (1.0 / g.a_star) if inputs.gap_in_chords else np.zeros(e)  # one chord, in units of A_1
    sep_e, coll_e = fe(v["separation_spacing"]), fe(v["collision_spacing"])
    if np.any(sep_e <= coll_e):
        fail("separation_spacing", v["separation_spacing"], "it must exceed collision_spacing")
    if v["separation_dwell"] is None:
        dwell_e = bond_period(g.m_star, g.re_f, g.a_star, g.c_t, g.c_d, g.tau)
    else:
        dwell_e = fe(v["separation_dwell"]) / g.time_scale
    dt_e = dt / g.time_scale
    form = np.zeros((e, len(FORMATION_COLUMNS)))
    form[:, FORMATION_COLUMNS["dt"]] = dt_e
    form[:, FORMATION_COLUMNS["thrust"]] = g.thrust
    form[:, FORMATION_COLUMNS["drag"]] = g.drag
    form[:, FORMATION_COLUMNS["inv_tau"]] = np.where(np.isinf(g.tau), 0.0, 1.0 / g.tau)
    form[:, FORMATION_COLUMNS["length"]] = lattice.length_d
    form[:, FORMATION_COLUMNS["cyclic"]] = 1.0 if choices.geometry == "cyclic" else 0.0
    form[:, FORMATION_COLUMNS["collision_spacing"]] = coll_e
    form[:, FORMATION_COLUMNS["collision_gap"]] = coll_gap
    form[:, FORMATION_COLUMNS["separation_spacing"]] = sep_e
    form[:, FORMATION_COLUMNS["separation_dwell"]] = dwell_e
    form[:, FORMATION_COLUMNS["stall_speed"]] = fe(v["stall_speed"]) / (g.length_scale / g.time_scale)  # -inf: never
    form[:, FORMATION_COLUMNS["reference_speed"]] = g.u0   # event spacings use the initial wavelength
    reaction_steps = fe(v["reaction_delay"]) / dt
    if np.any(np.abs(reaction_steps - np.round(reaction_steps)) > 1e-9 * np.maximum(1.0, reaction_steps)):
        fail("reaction_delay", v["reaction_delay"], f"it must be a whole multiple of dt={dt!r}")
    form[:, FORMATION_COLUMNS["reaction_steps"]] = np.round(reaction_steps)
    # A controller's averaging window (a Physics attribute, in leader periods): whole steps, at least one.
    window = inputs.sensing_window
    form[:, FORMATION_COLUMNS["window_steps"]] = np.maximum(1.0, np.round(window / dt_e)) if window > 0 else 0.0
    # The forcing table has at least one (empty) row; the kernel loops over the real ones only.
    form[:, FORMATION_COLUMNS["forcing_terms"]] = len(inputs.forcing)
    flyer = np.zeros((e, n, len(FLYER_COLUMNS)))
    flyer[..., FLYER_COLUMNS["inv_mass"]] = 1.0 / g.mass_ratio
    flyer[..., FLYER_COLUMNS["amplitude"]] = g.kA
    omega = 2.0 * math.pi * g.kf
    flyer[..., FLYER_COLUMNS["omega"]] = omega
    flyer[..., FLYER_COLUMNS["period_steps"]] = np.maximum(1.0, np.floor(1.0 / (g.kf * dt_e[:, None]) + 0.5))
    phase_step = omega * dt_e[:, None]
    flyer[..., FLYER_COLUMNS["phase_step"]] = phase_step
    flyer[..., FLYER_COLUMNS["cos_step"]] = np.cos(phase_step)
    flyer[..., FLYER_COLUMNS["sin_step"]] = np.sin(phase_step)
    return form, flyer, sep_e, coll_e, dwell_e


def bond_period(m_star, re_f, a_star, c_t, c_d, f_tau):
    """Default separation dwell, in leader periods: one period of the pair's bond mode, at least one flap.

    The bond's natural frequency (fl.theory) at the first stable equilibrium
    spacing of identical flyers with the formation's f tau (7/6 if it has
    none): a bond that is stretched past the threshold and comes back does so
    within about one such period.
    """
    from . import theory
    periods = np.ones(np.shape(m_star))
    for value in np.unique(f_tau):
        mask = f_tau == value
        stable, _ = theory.equilibrium_spacings(value, 3.0)
        s_star = stable[0] if stable.size else 7.0 / 6.0
        rate = np.asarray(theory.resonant_frequency_dimensionless(
            m_star[mask], re_f[mask], a_star[mask], s_star, value, c_t=c_t[mask], c_d=c_d[mask]))
        periods[mask] = np.maximum(1.0, 1.0 / rate)
    return periods


def forcing_table(terms, e, time_scale, dt):
    """(E, K, FORCING_WIDTH) rows: kind code, flyer (0-based; -1: every flyer, -2: every follower), the kind's numbers.

    Each kind encodes its own numbers (``encode`` of its record in
    :mod:`flonon_ti.forcing`, times converted to periods), from column
    ``FIRST_NUMBER`` on; a kind with fewer numbers than the widest leaves
    zeros after them.
    """
    table = np.zeros((e, max(len(terms), 1), FORCING_WIDTH))
    for k, (term, args) in enumerate(terms):
        b = {name: np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (e,)).astype(float)
             for name, arr in args.items()}
        table[:, k, CODE_COLUMN] = term.kind
        table[:, k, FLYER_COLUMN] = b[term.fields[0]] - 1
        for c, numbers in enumerate(term.encode(b, time_scale, dt)):
            table[:, k, FIRST_NUMBER + c] = numbers
    return table
