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
    "continuum_ac": "experiments.continuum_ac",
    "continuum_dispersion": "experiments.continuum_dispersion",
    "continuum_kick": "experiments.continuum_kick",
    "continuum_lattice": "experiments.continuum_lattice",
    "continuum_school": "experiments.continuum_school",
    "control": "experiments.control",
    "disorder": "experiments.disorder",
    "failure": "experiments.failure",
    "failure_large": "experiments.failure_large",
    "five": "experiments.five",
    "gain": "experiments.gain",
    "instability": "experiments.instability",
    "nmax": "experiments.nmax",
    "nmax_fine": "experiments.nmax_fine",
    "pair": "experiments.pair",
    "pair_force": "experiments.pair_force",
    "pair_kinematics": "experiments.pair_kinematics",
    "propagation": "experiments.propagation",
    "self_interacting": "experiments.self_interacting",
    "solo": "experiments.solo",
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
