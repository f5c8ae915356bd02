"""The registry behind ``flonon reproduce``: one module per figure.

Every experiment module defines, at its top, a parameter block (plain
constants, with a quick size) and three functions:

    run(path, quick=False) -> None      # simulate and write NAME.h5 (HDF5 only)
                                        # (run(path, quick, smoke=False) where the
                                        # module has a smoke size of its own)
    plot(h5_path, png_path) -> None     # read ONLY the HDF5 file, write the figure
    headline(h5_path) -> dict           # flat {key: number} from the HDF5 file

and is registered by an entry in ``EXPERIMENTS`` below (module, one-line
description, typical quick and full runtimes, which ``flonon reproduce
--list`` prints, and the smoke size's where the module has one).
:func:`reproduce` runs all three and writes DIR/NAME.h5, DIR/NAME.png and
DIR/NAME.json.

Sizes: "full" (the headline numbers), "quick" (well under a minute) and
"smoke" (a few seconds; CI runs every registered experiment at it,
``tests/test_experiments_smoke.py``).  An experiment whose quick size already
takes a few seconds has no smoke size of its own (``smoke_s`` None): its smoke
run is the quick run.  These runtimes are the one source the galleries and
the README quote (``tests/test_experiments_smoke.py`` checks them).
"""

from __future__ import annotations

import importlib
import json
import os
import time
from dataclasses import dataclass

__all__ = ["EXPERIMENTS", "Experiment", "SIZES", "names", "describe_line", "reproduce", "smoke_runtime"]

SIZES = ("full", "quick", "smoke")
SMOKE_LIMIT_S = 15.0    # a smoke run takes at most this long (typical, warm kernel cache)

@dataclass(frozen=True)
class Experiment:
    """One registered figure: its module, a one-line description and typical runtimes.

    Runtimes are wall times on the project's 2-core machine with a warm
    kernel cache (see experiments/GALLERY.md and GALLERY_LARGE.md); they are
    guides for planning, not measurements of this machine.
    """

    module: str
    description: str
    quick_s: float
    full_s: float
    smoke_s: float | None = None     # None: the quick size is the smoke size


_E = Experiment
# name -> experiment (modules are imported lazily, so listing names is instant)
EXPERIMENTS: dict[str, Experiment] = {
    "continuum_ac": _E("flonon_ti.experiments.continuum_ac",
                       "continuum vs chain: response of a long school to an AC force on the leader", 80, 760,
                       smoke_s=8),
    "continuum_dispersion": _E("flonon_ti.experiments.continuum_dispersion",
                               "continuum vs chain: dispersion of longitudinal waves on a ring", 19, 55,
                               smoke_s=12),
    "continuum_kick": _E("flonon_ti.experiments.continuum_kick",
                         "continuum vs chain: the front a kick on the leader sends down a long chain", 56, 300,
                         smoke_s=10),
    "continuum_lattice": _E("flonon_ti.experiments.continuum_lattice",
                            "continuum vs chain: the settled density of a long formation", 10, 30,
                            smoke_s=4),
    "continuum_school": _E("flonon_ti.experiments.continuum_school",
                           "continuum vs chain: a dense school spreading into its lattice", 87, 610,
                           smoke_s=10),
    "control": _E("flonon_ti.experiments.control",
                  "beyond the paper: amplitude feedback (GapDamper) keeps 100+ flyers together", 4, 33),
    "design": _E("flonon_ti.experiments.design",
                 "beyond the paper: CMA-ES designs phases and amplitudes of 16 flyers for cohesion under gusts",
                 12, 5500, smoke_s=7),
    "disorder": _E("flonon_ti.experiments.disorder",
                   "beyond the paper: N_max and failure with mass, amplitude, frequency disorder", 4, 175),
    "failure": _E("flonon_ti.experiments.failure",
                  "Fig. 15: failure percentage against size N and the forcing on the leader", 1, 3),
    "failure_large": _E("flonon_ti.experiments.failure_large",
                        "Fig. 15 at 10^5 realisations per map, with Wilson intervals", 5, 1800),
    "five": _E("flonon_ti.experiments.five",
               "Figs. 9-10: five flyers in a 92 cm ring and open, DC and AC forcing, resonance", 3, 3),
    "gain": _E("flonon_ti.experiments.gain", "Fig. 11: the bond's gain factor against the classical curve", 3, 7),
    "gusts": _E("flonon_ti.experiments.gusts",
                "beyond the paper: lifetimes of open groups N = 2..8 under random gusts (Kaplan-Meier)", 13, 280,
                smoke_s=4),
    "instability": _E("flonon_ti.experiments.instability",
                      "Fig. 14a: instability time of a long chain over the (M*, Re_f) map", 2, 5),
    "nmax": _E("flonon_ti.experiments.nmax", "Fig. 13: maximal cohesive group size N_max over (M*, Re_f)", 3, 21),
    "nmax_fine": _E("flonon_ti.experiments.nmax_fine",
                    "Fig. 13 on a 64 x 64 grid, with the distribution at small M*", 3, 400),
    "pair": _E("flonon_ti.experiments.pair", "Fig. 5: the equilibrium spacings of an identical pair", 2, 2),
    "pair_force": _E("flonon_ti.experiments.pair_force",
                     "Fig. 6: a pair under a steady force, strains and spring constant", 2, 3),
    "pair_kinematics": _E("flonon_ti.experiments.pair_kinematics",
                          "Figs. 7-8: pairs with distinct phases and amplitudes", 2, 5),
    "propagation": _E("flonon_ti.experiments.propagation",
                      "Fig. 14b: how fast a disturbance travels down the chain", 1, 3),
    "rare_failure": _E("flonon_ti.experiments.rare_failure",
                       "beyond brute force: P(an open group of N = 2, 4, 6 fails within 20 periods) under gusts, "
                       "a pair by importance sampling of its gusts, N = 4 and 6 by resampling", 15, 1600, smoke_s=5),
    "self_interacting": _E("flonon_ti.experiments.self_interacting",
                           "Fig. 4: a flyer meeting its own wake in a ring, hysteresis loops", 4, 75),
    "solo": _E("flonon_ti.experiments.solo", "Fig. 3: the isolated flyer's speed and Strouhal number", 2, 4),
}


def describe_line(name: str) -> str:
    """``name<TAB>description (quick ~Q s, full ~F s)``: the name first, for scripts."""
    exp = EXPERIMENTS[name]
    return f"{name}\t{exp.description} (quick ~{exp.quick_s:g} s, full ~{exp.full_s:g} s)"


def names() -> list[str]:
    """Registered experiment names, sorted."""
    return sorted(EXPERIMENTS)


def smoke_runtime(name: str) -> float:
    """Typical seconds of the smoke run of ``name`` (its quick run where it has no smoke size)."""
    exp = EXPERIMENTS[name]
    return exp.quick_s if exp.smoke_s is None else exp.smoke_s


def load_module(name: str):
    if name not in EXPERIMENTS:
        raise ValueError(f"experiment {name!r} is not registered; known: {', '.join(names())}")
    return importlib.import_module(EXPERIMENTS[name].module)


def _size(quick, size):
    if size is None:
        return "quick" if quick else "full"
    if size not in SIZES:
        raise ValueError(f"size={size!r} is not allowed: it must be one of {', '.join(map(repr, SIZES))}")
    return size


def reproduce(name: str, out_dir, quick: bool = False, size: str | None = None, reuse: bool = False) -> dict:
    """Run experiment ``name``; write DIR/NAME.{h5,png,json}; return the headline numbers.

    ``size`` ("full", "quick" or "smoke") overrides ``quick``; an experiment
    without a smoke size of its own runs its quick size for "smoke".  With
    ``reuse``, a NAME.h5 already there (always complete: it is renamed into
    place) is drawn from instead of recomputed, so a run killed before its
    figure and JSON completes.  The figure and the JSON appear atomically.
    """
    from flonon_ti.files import atomic_text

    size = _size(quick, size)
    module = load_module(name)
    os.makedirs(out_dir, exist_ok=True)
    h5 = os.path.join(out_dir, f"{name}.h5")
    started = time.perf_counter()
    if not (reuse and os.path.exists(h5)):
        if size == "smoke" and EXPERIMENTS[name].smoke_s is not None:
            module.run(h5, quick=True, smoke=True)
        else:
            module.run(h5, quick=size != "full")
    png = os.path.join(out_dir, f"{name}.png")
    tmp = f"{png}.tmp-{os.getpid()}.png"          # the extension tells matplotlib the format
    try:
        module.plot(h5, tmp)
        os.replace(tmp, png)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    # Numbers, or a list of numbers (rare_failure's intensities).
    numbers = {k: [float(x) for x in v] if isinstance(v, (list, tuple)) else float(v)
               for k, v in module.headline(h5).items()}
    numbers["runtime_s"] = time.perf_counter() - started
    atomic_text(os.path.join(out_dir, f"{name}.json"), json.dumps(numbers, indent=2, sort_keys=True))
    return numbers
