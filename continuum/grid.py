"""The label domain of the continuum: :class:`Grid` (PyClaw's geometry).

The leader is label 1 and member ``k`` sits at label ``k``; the grid divides the
labels into ``M`` cells of width ``dn`` and says how the ends behave (an open
chain behind its leader, or a ring).  It knows nothing of the state or scheme.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Grid"]


@dataclass(frozen=True)
class Grid:
    """The label domain.  The leader is label 1; member ``k`` sits at label ``k``.

    ``"open"``: the leader is the boundary at label 1 and the followers fill
    ``(1, N + 1/2]`` (the half label past the last member lets it be interpolated,
    not extrapolated).  ``"cyclic"``: labels ``[1, N + 1)`` with period ``N``; the
    leader is a member like any other and its upstream neighbour is member ``N``
    one lap ahead (the ring's circumference is the integral of ``g``).

    Parameters
    ----------
    n_members : int
        ``N`` (>= 2 open, >= 1 cyclic).
    geometry : {"open", "cyclic"}
    cells_per_member : float
        Resolution ``1/dn`` (> 0; below 1 the cells coarse-grain several members).
    """

    n_members: int
    geometry: str = "open"
    cells_per_member: float = 4.0

    def __post_init__(self):
        if self.geometry not in ("open", "cyclic"):
            raise ValueError(f"geometry={self.geometry!r} is not allowed: use 'open' or 'cyclic'")
        n = self.n_members
        if isinstance(n, bool) or int(n) != n or n < (2 if self.geometry == "open" else 1):
            raise ValueError(f"n_members={n!r} is not allowed: an integer >= "
                             f"{2 if self.geometry == 'open' else 1} for geometry={self.geometry!r}")
        if not (float(self.cells_per_member) > 0 and math.isfinite(self.cells_per_member)):
            raise ValueError(f"cells_per_member={self.cells_per_member!r} is not allowed: "
                             "a positive finite number")

    @property
    def periodic(self) -> bool:
        return self.geometry == "cyclic"

    @property
    def extent(self) -> float:
        """Length of the label domain."""
        return float(self.n_members) if self.periodic else self.n_members - 0.5

    @property
    def n_cells(self) -> int:
        return max(1, int(round(self.extent * float(self.cells_per_member))))

    @property
    def dn(self) -> float:
        return self.extent / self.n_cells

    @property
    def labels(self) -> np.ndarray:
        """(M,) cell centres."""
        return 1.0 + (np.arange(self.n_cells) + 0.5) * self.dn
