"""The outcome of a continuum run: :class:`ContinuumResult` and its HDF5 writer.

Saved cell values over time plus the derived fields a reader wants (spacing,
displacement from the lattice, local spacing, density) and interpolation to
member numbers.  ``to_hdf5`` writes the arrays and ``write_attributes`` the
model, grid and outcome into an open h5py group; opening the file is the
caller's job (``experiments/continuum_common.py`` writes its own datasets with
units and takes only ``write_attributes``).
"""

from dataclasses import dataclass, field

import numpy as np

from .grid import Grid
from .model import Model

__all__ = ["ContinuumResult"]


@dataclass
class ContinuumResult:
    """A continuum run (dimensionless units: periods, A, A f).

    Attributes
    ----------
    t : (nt,) save times.
    labels : (Ms,) labels of the saved cells.
    gap, speed, position, wake_age, upstream_speed : (nt, Ms) cell values of
        ``g`` [A], ``U`` [A f], ``X`` [A], ``h`` [periods] and ``U_up = U + dg/dt``.
    leader_position, leader_speed : (nt,) the open leader (NaN on a ring).
    status : "ok", "collision", "separation", "stall" or "diverged" (first event).
    event_time : time of the event (NaN if none); the run stops there.
    event_label : label of the first cell in the event (NaN if none).
    wall_time : seconds spent stepping.
    """

    t: np.ndarray
    labels: np.ndarray
    gap: np.ndarray
    speed: np.ndarray
    position: np.ndarray
    wake_age: np.ndarray
    upstream_speed: np.ndarray
    leader_position: np.ndarray
    leader_speed: np.ndarray
    status: str
    event_time: float
    event_label: float
    model: Model
    grid: Grid
    dt: float
    backend: str
    wall_time: float = 0.0
    config: dict = field(default_factory=dict)

    @property
    def spacing(self) -> np.ndarray:
        """``S = g / U_up``: the gap in the upstream member's wavelengths (as the discrete)."""
        return self.gap / self.upstream_speed

    @property
    def displacement(self) -> np.ndarray:
        """``X - X*``: position minus the lattice's, ``X*(n, t) = U* t - (n - 1) g*`` [A].

        Meaningful for runs that start on the lattice (a kick, AC forcing).
        """
        lat = self.model.lattice()
        return self.position - (lat.speed * self.t[:, None] - (self.labels[None, :] - 1.0) * lat.gap)

    @property
    def local_spacing(self) -> np.ndarray:
        """``l = g + (1/2) d_n g`` [A per member]; ``d_t l + d_n U = 0`` (centred differences)."""
        return self.gap + 0.5 * np.gradient(self.gap, self.labels, axis=-1)

    @property
    def density(self) -> np.ndarray:
        """Members per unit length ``1 / l`` [1/A]."""
        return 1.0 / self.local_spacing

    def at_members(self, values, members) -> np.ndarray:
        """Interpolate ``values`` (nt, Ms) linearly in label to member numbers (nt, k).

        Member ``k`` sits at label ``k``; on a ring labels wrap with period ``N``.
        """
        members = np.asarray(members, float)
        lab = self.labels
        if self.grid.periodic:
            n = self.grid.n_members
            lab = np.concatenate([lab[-1:] - n, lab, lab[:1] + n])
            values = np.concatenate([values[:, -1:], values, values[:, :1]], axis=1)
            members = 1.0 + np.mod(members - 1.0, n)
        out = np.empty((values.shape[0], members.size))
        for j in range(values.shape[0]):
            out[j] = np.interp(members, lab, values[j])
        return out

    def to_hdf5(self, group) -> None:
        """Write into an open h5py group (arrays plus model and grid as attributes).

        Every array is Fletcher-32 checksummed, as in the package's files.  The
        file itself is the caller's: open it through
        ``flonon_ti.experiments._common.output_file`` (or write it under a
        temporary name and rename it), so that a full disk or a kill leaves no
        partial file under the final name.
        """
        for name in ("t", "labels", "gap", "speed", "position", "wake_age", "upstream_speed",
                     "leader_position", "leader_speed", "spacing"):
            data = np.asarray(getattr(self, name))
            group.create_dataset(name, data=data, compression="gzip", shuffle=True, fletcher32=True,
                                 chunks=True if data.size else None)
        self.write_attributes(group)
        group.attrs["units"] = "dimensionless: time 1/f, length A, speed A f"

    def write_attributes(self, group) -> None:
        """The model, grid and outcome as attributes of an open h5py group."""
        for k in ("m_star", "re_f", "a_star", "c_t", "c_d", "f_tau"):
            group.attrs[k] = float(getattr(self.model, k))
        group.attrs["n_members"] = self.grid.n_members
        group.attrs["geometry"] = self.grid.geometry
        group.attrs["cells_per_member"] = float(self.grid.cells_per_member)
        group.attrs["dn"] = self.grid.dn
        group.attrs["dt"] = self.dt
        group.attrs["status"] = self.status
        group.attrs["event_time"] = self.event_time
        group.attrs["event_label"] = self.event_label
        group.attrs["backend"] = self.backend
        group.attrs["wall_time_s"] = self.wall_time
