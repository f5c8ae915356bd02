"""flonon_ti: flying formations as flow-mediated matter, on Taichi.

Layers (each a module): physics (``physics``, ``controllers``, ``params``,
``forcing``, ``theory``), stepping (``history``, ``stepper``, ``reference``), running
(``ensemble``, ``result``, ``store`` for files, ``journal`` for output locks and a
sweep's journal, ``plugins`` for a config's named Physics, ``config``,
``sweep_engine``, ``runs``, ``describe`` and ``cli``), and the face (``api``,
``sweep_api``).  The repository's
``continuum/`` and ``experiments/`` are installed as ``flonon_ti.continuum`` and
``flonon_ti.experiments``.
"""

from .version import __version__

from . import _source_tree

_source_tree.install(__name__, __file__)   # a checkout serves continuum/ and experiments/ as installed

from . import controllers, rare, stats, theory
from .api import load, simulate
from .params import estimate_memory
from .backend import init
from . import forcing as _forcing
from .forcing import *  # noqa: F401,F403  (the forcing kinds: forcing.__all__)
from .physics import Physics
from .result import Result
from .state import State, load_state
from .sweep_api import SweepResult, load_sweep, sweep

__all__ = ["simulate", "estimate_memory", "sweep", "load", "load_sweep", "SweepResult", "init", *_forcing.__all__, "Physics",
           "Result", "State", "load_state", "theory", "controllers", "stats", "rare", "__version__"]
