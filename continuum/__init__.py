"""A density-field continuum for long formations, beside the discrete chain.

See ``DERIVATION.md`` in this folder.  One job a module: ``model`` (the pointwise
laws: averaged thrust with wake memory, drag, the leader, the lattice and its
fundamental diagram), ``grid`` (the label domain and its ends), ``scheme`` (the
finite-volume scheme's constants, orders and flux weights), ``numpy_scheme`` and
``taichi_scheme`` (one stage of that scheme in each kernel language),
``solver`` (the run loop, :func:`solve`), ``result`` (what a run returns and its
HDF5 writer), ``linear`` (dispersion, long-wave coefficients and the
alternatives, against ``flonon_ti.theory``).

Taichi is initialised lazily, only when a Taichi-backed solve runs; only then is
``taichi_scheme`` imported.
"""

from .linear import long_wave
from .model import Lattice, Model
from .grid import Grid
from .result import ContinuumResult
from .solver import solve

__all__ = ["Model", "Lattice", "Grid", "ContinuumResult", "solve", "long_wave"]
