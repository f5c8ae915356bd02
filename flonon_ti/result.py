"""The outcome of a run: trajectories, events, window statistics, parameters; and reading it back.

:func:`load` reads a file the package wrote back into a :class:`Result`
through the file layer's validated reader (:func:`flonon_ti.store.read`);
the imports run one way, this module above :mod:`flonon_ti.store`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .outcomes import is_failed, is_invalid

__all__ = ["Result", "load", "validate"]


@dataclass
class Result:
    """Result of :func:`flonon_ti.simulate` (all in the call's units).

    Attributes
    ----------
    t : (nt,) save times (leader periods, or seconds in cgs).
    X, U : (E, nt, N) positions and speeds; NaN after a formation's event, and
        for flyers dropped by ``on_collision="truncate"`` after they were dropped.
    status : (E,) str, one of "ok", "collision", "separation", "stall", "diverged",
        or "history_exceeded" (not physical: the wake delay outgrew the history
        buffer); the first event; with truncate the formation may have run on.
    failed : (E,) bool (property), True where the formation ended by a physical
        failure: collision, separation or stall.  The one definition of failure
        that every fraction, map and experiment uses.
    invalid : (E,) bool (property), True for "diverged" and "history_exceeded":
        a numerical or buffer problem, never counted as an outcome (exclude these
        formations from a fraction and report how many there were).
    event_time : (E,) time of the first event, NaN if none.
    event_flyer : (E,) 1-based flyer of the first event, 0 if none.
    n_alive : (E,) flyers whose ``flyer_status`` is "ok" at the end.
    flyer_status : (E, N) str, "ok" for a flyer still flying at the end, else the
        kind of the event that ended it (in truncate mode a dropped flyer carries
        the kind of the drop; in stop mode only the event flyer does).
    flyer_event_time : (E, N) time of the event that ended each flyer, NaN if none.
    stats : dict of (E, nw, N) window statistics "S_mean", "S_std", "S_min",
        "S_max", "U_mean", "U_std", "U_min", "U_max" (empty without stats_every);
        within a window S_n = g_n f_{n-1} / <U_{n-1}>, the gap over the window's
        mean upstream wavelength (NaN for the open leader).
    t_stats : (nw,) end time of each statistics window.
    state : the final :class:`flonon_ti.State` with ``keep_state=True`` (else None): continue it with
        ``simulate(..., start=res.state)``.
    max_score : (E,) the largest score each formation reached (NaN where ``stop_at_score`` is None; over
        the continuation and the run it continues); see ``simulate``'s ``stop_at_score``.
    parameters : per-formation inputs after broadcasting ((E,) or (E, N) arrays).
    """

    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    status: np.ndarray
    event_time: np.ndarray
    event_flyer: np.ndarray
    n_alive: np.ndarray
    units: str
    geometry: str
    stats: dict = field(default_factory=dict)
    t_stats: np.ndarray = field(default_factory=lambda: np.zeros(0))
    parameters: dict = field(default_factory=dict)
    config: str = ""
    flyer_status: np.ndarray | None = None
    flyer_event_time: np.ndarray | None = None
    state: object = None        # the final flonon_ti.State with simulate(keep_state=True), else None
    max_score: np.ndarray | None = None   # (E,) running maximum score with stop_at_score, else NaN

    @property
    def n_formations(self) -> int:
        return self.X.shape[0]

    @property
    def n_flyers(self) -> int:
        return self.X.shape[2]

    @property
    def failed(self) -> np.ndarray:
        """(E,) bool: the formation ended by a physical failure (collision, separation, stall)."""
        return is_failed(self.status)

    @property
    def invalid(self) -> np.ndarray:
        """(E,) bool: the formation ended "diverged" or "history_exceeded" (not an outcome)."""
        return is_invalid(self.status)

    @property
    def flyer_failed(self) -> np.ndarray:
        """(E, N) bool: each flyer was ended by a physical failure (the per-flyer ``failed``)."""
        return is_failed(self.flyer_status)

    @property
    def flyer_invalid(self) -> np.ndarray:
        """(E, N) bool: each flyer was ended by an invalid (non-physical) event."""
        return is_invalid(self.flyer_status)

    def failure_fraction(self, level: float = 0.95) -> dict:
        """Fraction of valid formations that failed, with its Wilson interval.

        Returns a dict with ``p``, ``lower``, ``upper``, ``n`` (valid formations),
        ``k`` (failed ones) and ``n_invalid`` (excluded).
        """
        from .stats import failure_counts, wilson_interval
        k, n, n_invalid = failure_counts(self.failed, self.invalid)
        p, lower, upper = wilson_interval(k, n, level)
        return {"p": float(p), "lower": float(lower), "upper": float(upper), "n": int(n), "k": int(k),
                "n_invalid": int(n_invalid)}

    @property
    def spacing(self) -> np.ndarray:
        """(E, nt, N) S_n = g_n f_{n-1} / U_{n-1}; NaN for the open leader.

        In the cyclic geometry the leader's spacing is measured to flyer N one
        lap ahead, and a lone flyer's is the paper's f C / U.
        """
        kf = np.asarray(self.parameters["frequency_ratio"])          # (E, N)
        f1 = np.asarray(self.parameters["leader_frequency"])[:, None, None]
        x, u = self.X, self.U
        s = np.full_like(x, np.nan)
        s[:, :, 1:] = (x[:, :, :-1] - x[:, :, 1:]) * kf[:, None, :-1] * f1 / u[:, :, :-1]
        if self.geometry == "cyclic":
            length = np.asarray(self.parameters["length"])[:, None]
            gap = x[:, :, -1] + length - x[:, :, 0]
            s[:, :, 0] = gap * kf[:, None, -1] * f1[:, :, 0] / u[:, :, -1]
        return s

    def to_hdf5(self, path, overwrite: bool = True) -> None:
        """Write a self-describing HDF5 file (see :mod:`flonon_ti.store`), atomically.

        The output's lock is held while writing, so another writer of the
        same file (``flonon run``, ``flonon sweep``) is refused, or refuses this
        one (:class:`flonon_ti.files.LockedError`); with ``overwrite=False``
        an existing ``path`` is a ``FileExistsError``.  A missing folder or a
        failed write (disk full) is one :class:`flonon_ti.files.OutputError`
        line, and nothing partial is left.
        """
        from .store import write_result
        write_result(self, path, overwrite=overwrite)

    def to_xarray(self):
        """The result as an :class:`xarray.Dataset` (needs ``pip install "flonon_ti[xarray]"``).

        Dimensions formation (E), time (nt), flyer (N), window (nw) and bond
        (N - 1); coordinates ``t`` (time), ``t_stats`` (window), ``formation``
        (0-based), ``flyer`` (1-based) and the per-formation inputs
        (``parameters``); CF ``units`` and ``long_name`` as in the HDF5 file.
        """
        try:
            import xarray as xr
        except ImportError:
            raise ImportError('Result.to_xarray() needs xarray: pip install "flonon_ti[xarray]"') from None
        from .store import variable_attrs

        def var(path, dims, value):
            value = np.asarray(value)
            if value.dtype.kind in "SU":
                value = value.astype(str).astype(object)
            return dims, value, variable_attrs(path, self.units, value.dtype)

        per_flyer = ("formation", "time", "flyer")
        data = {"X": var("X", per_flyer, self.X), "U": var("U", per_flyer, self.U),
                **{name: var(name, ("formation",), getattr(self, name))
                   for name in ("status", "event_time", "event_flyer", "n_alive", "failed", "invalid")}}
        for name in ("flyer_status", "flyer_event_time"):      # per-flyer outcomes, where the result has them
            if getattr(self, name, None) is not None:
                data[name] = var(name, ("formation", "flyer"), getattr(self, name))
        for name, value in self.stats.items():
            data[name] = var(f"stats/{name}", ("formation", "window", "flyer"), value)
        coords = {"t": var("t", ("time",), self.t), "t_stats": var("stats/t", ("window",), self.t_stats),
                  "formation": np.arange(self.n_formations), "flyer": np.arange(1, self.n_flyers + 1)}
        for name, value in self.parameters.items():
            dims = ("formation",) if np.ndim(value) == 1 else ("formation", "bond" if name == "spacing" else "flyer")
            coords[name] = var(f"parameters/{name}", dims, value)
        attrs = {"package": "flonon_ti", "units": self.units, "geometry": self.geometry, "config": self.config}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def __repr__(self) -> str:
        counts = {k: int(np.sum(self.status == k)) for k in np.unique(self.status)}
        return (f"Result(formations={self.n_formations}, flyers={self.n_flyers}, saves={self.t.size}, "
                f"units={self.units!r}, status={counts})")


def load(path, group: str | None = None) -> Result:
    """Read a result, sweep or experiment file back into a :class:`Result` (all formations).

    An experiment file (``flonon reproduce``) holds named Results as groups:
    with one, it is returned; with several, name it with ``group`` (e.g.
    ``"ensemble"`` or ``"dc/result"``).  Every dataset read is checked
    (Fletcher-32), every outcome code against the known kinds, the shapes
    against each other (``parameters/*`` and a sweep's ``/sweep/*`` too) and
    every group's attributes against their digest (``attrs_sha256``);
    external storage is refused.  A format-3 file (written before the
    digest) is read with a one-line :class:`flonon_ti.store.OlderFormatWarning`.

    Raises
    ------
    ValueError
        One line naming the file and the dataset, attribute or group, for
        any malformed, corrupted or foreign file, or naming the Result groups
        when ``group`` is missing or unknown.
    FileNotFoundError
        If ``path`` does not exist.
    """
    from .store import read
    return Result(**read(path, group)[1])


def validate(path, group: str | None = None):
    """:func:`load`'s checks plus every other dataset of the file read: ``(group, Result, sweep)``.

    The reader of ``flonon info`` and ``flonon plot``; ``sweep`` is the checked
    ``/sweep`` summary (``flonon_ti.store.check_sweep``) or None.  An
    experiment file with several Results and no ``group`` is checked group by
    group and gives ``(None, None, None)``.
    """
    from .store import read
    name, fields, sweep = read(path, group, every_dataset=True)
    return name, (Result(**fields) if fields is not None else None), sweep
