"""flonon_ti: flying formations as flow-mediated matter, on Taichi.

Layers (each a module): physics (``physics``, ``controllers``, ``params``,
``forcing``, ``theory``), stepping (``history``, ``stepper``, ``reference``), running
(``ensemble``, ``store``, ``result``), and the face (``api``).
"""

__version__ = "0.1.0"

from . import controllers, theory
from .api import load, simulate
from .backend import init
from .forcing import AC, DC, Impulse
from .physics import Physics
from .result import Result

__all__ = ["simulate", "load", "init", "DC", "AC", "Impulse", "Physics", "Result", "theory", "controllers", "__version__"]
