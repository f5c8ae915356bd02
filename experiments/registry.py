"""The registry behind ``flonon reproduce``: one module per figure.

Every experiment module defines, at its top, a parameter block (plain
constants, with a quick size) and three functions:

    run(path, quick=False) -> None      # simulate and write NAME.h5 (HDF5 only)
    plot(h5_path, png_path) -> None     # read ONLY the HDF5 file, write the figure
    headline(h5_path) -> dict           # flat {key: number} from the HDF5 file

and registers itself with ``@register("name")`` on a module-level object, or
by listing the module in ``MODULES`` below.  :func:`reproduce` runs all three
and writes DIR/NAME.h5, DIR/NAME.png and DIR/NAME.json.
"""

from __future__ import annotations

import importlib
import json
import os
import time

__all__ = ["MODULES", "names", "reproduce"]

# name -> module path (imported lazily, so listing names is instant)
MODULES: dict[str, str] = {
    "continuum_ac": "flonon_ti.experiments.continuum_ac",
    "continuum_dispersion": "flonon_ti.experiments.continuum_dispersion",
    "continuum_kick": "flonon_ti.experiments.continuum_kick",
    "continuum_lattice": "flonon_ti.experiments.continuum_lattice",
    "continuum_school": "flonon_ti.experiments.continuum_school",
    "control": "flonon_ti.experiments.control",
    "disorder": "flonon_ti.experiments.disorder",
    "failure": "flonon_ti.experiments.failure",
    "failure_large": "flonon_ti.experiments.failure_large",
    "five": "flonon_ti.experiments.five",
    "gain": "flonon_ti.experiments.gain",
    "instability": "flonon_ti.experiments.instability",
    "nmax": "flonon_ti.experiments.nmax",
    "nmax_fine": "flonon_ti.experiments.nmax_fine",
    "pair": "flonon_ti.experiments.pair",
    "pair_force": "flonon_ti.experiments.pair_force",
    "pair_kinematics": "flonon_ti.experiments.pair_kinematics",
    "propagation": "flonon_ti.experiments.propagation",
    "self_interacting": "flonon_ti.experiments.self_interacting",
    "solo": "flonon_ti.experiments.solo",
}


def names() -> list[str]:
    """Registered experiment names, sorted."""
    return sorted(MODULES)


def load_module(name: str):
    if name not in MODULES:
        raise ValueError(f"experiment {name!r} is not registered; known: {', '.join(names())}")
    return importlib.import_module(MODULES[name])


def reproduce(name: str, out_dir, quick: bool = False) -> dict:
    """Run experiment ``name``; write DIR/NAME.{h5,png,json}; return the headline numbers."""
    module = load_module(name)
    os.makedirs(out_dir, exist_ok=True)
    h5 = os.path.join(out_dir, f"{name}.h5")
    started = time.perf_counter()
    module.run(h5, quick=quick)
    module.plot(h5, os.path.join(out_dir, f"{name}.png"))
    numbers = {k: float(v) for k, v in module.headline(h5).items()}
    numbers["runtime_s"] = time.perf_counter() - started
    with open(os.path.join(out_dir, f"{name}.json"), "w") as f:
        json.dump(numbers, f, indent=2, sort_keys=True)
    return numbers
