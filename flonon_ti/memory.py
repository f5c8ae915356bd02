"""How much memory a call needs, from the shapes alone, and the refusal when it is too much.

:func:`flonon_ti.params.build_problem` asks twice: from the unbroadcast
inputs before anything per flyer exists (with a lower bound of the history
length), and once the history length is known.
:func:`flonon_ti.params.estimate_memory` reports the same parts.
"""

from __future__ import annotations

import os

import numpy as np

from .schemes import SCHEMES
from .tables import FORCING_WIDTH, FORMATION_COLUMNS

__all__ = ["KNOT_BYTES", "HISTORY_MARGIN", "HISTORY_EXTRA_KNOTS", "MEMORY_FRACTION", "machine_memory",
           "history_lower_bound", "memory_parts", "refuse_memory", "device_bytes"]

# The buffer covers the longest delay this much over its steady estimate,
# because the speed (hence the delay) oscillates within a period.
HISTORY_MARGIN = 1.15
HISTORY_EXTRA_KNOTS = 8
KNOT_BYTES = 48          # a history knot: X, U, theta, its rate, cos and sin of theta (f64)
_STATS = 8                  # window statistics per flyer (S and U: mean, std, min, max)
_STATS_ACC = 11             # their running accumulators per flyer
_HDF5_CACHE = 64 << 20      # the writer's chunk cache (store._CACHE_BYTES)
MEMORY_FRACTION = 0.8      # of the machine's memory a call may plan to use


def machine_memory() -> int | None:
    """Physical memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def history_lower_bound(inputs, timing, choices) -> int:
    """Knots per flyer at least, from the unbroadcast inputs (no per-flyer array built).

    The delay in steps is S / (f dt) with f the upstream flyer's frequency in
    the call's unit, so the widest spacing over the fastest flyer bounds it
    from below in either unit system.
    """
    v, dt, n = inputs.values, timing.dt, timing.n
    f = v["frequency_ratio"] if choices.units == "dimensionless" else v["frequency"]
    f_max = float(np.max(f)) if np.size(f) else 1.0
    knots = 1.0 / (f_max * dt)                    # one period of the upstream flyer
    if v["history"] is not None:
        knots = max(knots, v["history"] / dt)
    elif choices.geometry == "open" and n > 1:
        sep = np.asarray(v["separation_spacing"], dtype=float)
        finite = sep[np.isfinite(sep)]
        widest = max(float(np.max(v["spacing"])), float(np.max(finite)) if finite.size else 0.0)
        knots = max(knots, HISTORY_MARGIN * widest / (f_max * dt))
    return int(min(knots, 1e300)) + HISTORY_EXTRA_KNOTS


def memory_parts(inputs, timing, choices, history_length) -> dict:
    """Bytes of every allocation of one call: device buffers, saves, statistics, host copies, the write."""
    e, n, k = inputs.e, timing.n, max(len(inputs.forcing), 1)
    flyers = float(e) * n
    saves = flyers * timing.n_saves * 2 * 8                       # X and U, float64
    stats = flyers * max(timing.n_windows, 1) * _STATS * 8
    knot = KNOT_BYTES + (8 if inputs.varies_amplitude else 0)
    # Accelerations: the scheme's bytes (the larger of the two kernels' layouts).
    state = 24 + SCHEMES[choices.method].slope_bytes + 8 + 32 + _STATS_ACC * 8 + 4 + 8 + 8
    if any(term.held for term, _ in inputs.forcing):
        state += 8 * k                        # the held force of each term (stepper.gust_row)
    parts = {
        "history": flyers * knot * float(history_length),
        "state": flyers * state + e * (len(FORMATION_COLUMNS) + 4 + 4 + FORCING_WIDTH * k + 2) * 8.0,
        # Saves and statistics: on the device, and on the host the initial fill,
        # the copy back and the Result's arrays in the call's units.
        "saves": 4.0 * saves,
        "statistics": 4.0 * stats,
        "host_copies": flyers * 8 * 6,           # the final state and outcomes
        "inputs": flyers * 8 * 24 + e * 8.0 * 40,             # build_problem's per-flyer tables
        "hdf5_write": float(_HDF5_CACHE) + 2.0 * (1 << 20) * (20 + k),
    }
    parts["total"] = sum(parts.values())
    params = flyers * 8 * 8 + e * 8.0 * 14
    parts["file"] = saves + (stats if timing.n_windows else 0.0) + flyers * 8 * 4 + e * 8.0 * 4 + params
    return parts


ADVICE = {
    "saves": "raise save_every (None keeps only the last state), shorten t_end, or split the ensemble",
    "statistics": "raise stats_every (None: no statistics) or split the ensemble",
    "history": "lower separation_spacing or spacing (the history covers the widest bond), set history, "
               "raise dt, or split the ensemble",
}


def refuse_memory(parts, inputs=None, timing=None, history_length=None) -> None:
    """Raise the one-line ValueError when ``parts["total"]`` exceeds 80 % of the memory this process may use."""
    from .resources import memory_limit
    limit = memory_limit()       # available now, the cgroup's and the batch job's limit: the smallest
    if limit is None or parts["total"] <= MEMORY_FRACTION * limit.bytes:
        return
    biggest = max((k for k in parts if k not in ("total", "file")), key=parts.get)
    advice = ADVICE.get(biggest, "split the ensemble (fewer formations per call)")
    culprit = _culprit(biggest, inputs, timing, history_length)
    if "reaction_delay=" in culprit:
        advice = "lower reaction_delay (the history covers it), or split the ensemble"
    elif inputs is not None and timing is not None and timing.n > max(inputs.e, timing.n_saves, 10_000):
        advice = f"lower n_flyers (={timing.n}), or {advice}"
    raise ValueError(f"this call needs about {_gib(parts['total'])} of memory ({biggest} "
                     f"{_gib(parts[biggest])}{': ' + culprit if culprit else ''}) but this machine has "
                     f"{_gib(limit.bytes)} {limit.source}: {advice}")


def _culprit(part, inputs, timing, history_length) -> str:
    """The arguments that make ``part`` big, with their values (for the refusal's message)."""
    if inputs is None or timing is None:
        return ""
    e, n = inputs.e, timing.n
    ensemble = next((name for name, value in inputs.values.items()
                     if value is not None and np.ndim(value) and np.shape(value)[0] == e), None) if e > 1 else None
    factors = [f"{e} formations" + (f" (the ensemble axis of {ensemble})" if ensemble else ""),
               f"n_flyers={n}"]
    if part == "saves":
        factors.append(f"{timing.n_saves} saves (t_end / save_every)")
    elif part == "statistics":
        factors.append(f"{timing.n_windows} windows (t_end / stats_every)")
    elif part == "history":
        v = inputs.values
        delay = float(np.max(v["reaction_delay"])) if v.get("reaction_delay") is not None else 0.0
        knots = f"{history_length} knots a flyer" if history_length else "knots a flyer"
        if delay / timing.dt > 0.5 * (history_length or 0):
            factors.append(f"{knots} (reaction_delay={delay:g} / dt={timing.dt:g})")
        elif v.get("history") is not None:
            factors.append(f"{knots} (history={float(np.max(v['history'])):g} / dt={timing.dt:g})")
        else:
            factors.append(f"{knots} (the widest spacing or separation_spacing over f dt)")
    return " x ".join(factors)


def _gib(n) -> str:
    return f"{n / 2**30:.3g} GiB"


def device_bytes(problem) -> int:
    """Device memory of a :class:`~flonon_ti.params.Problem`'s state, history and bookkeeping (outputs excluded).

    Per flyer: 48 B per history knot (X, U, theta, rate, cos and sin of
    theta), plus state (24), past accelerations (the scheme's
    ``slope_bytes``: 24 for RK4, 64 for AB4's ring in the lockstep kernel,
    72 for ABM6), root bookkeeping (8), parameters (56), window sums (88);
    with a Gust, the held force of each forcing term (8 K), and the seed
    (8 per formation).
    """
    flyers = problem.n_formations * problem.n_flyers
    per_flyer = 176 + SCHEMES[problem.method].slope_bytes + (8 * problem.forcing.shape[1] if problem.gusty else 0)
    return (flyers * (KNOT_BYTES * problem.history_length + per_flyer) + problem.form.nbytes + problem.forcing.nbytes
            + 8 * problem.n_formations)
