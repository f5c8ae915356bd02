"""A formation's complete state between two launches: what ``simulate(start=...)`` continues.

The kernels count steps from t = 0 and key every random number by (seed,
step, flyer, term), so a formation continues bit for bit when every array the
stepping reads and writes is restored and the next launch starts at the saved
step.  A :class:`State` holds those arrays in the per-formation layout
(formations first), whichever kernel wrote them, so that ``state[idx]`` can
select and repeat formations.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["State", "load_state", "ARRAYS", "FINGERPRINT"]

# The stepping's arrays, per formation (E first).  Shapes: N flyers, L knots, K forcing terms, D past accelerations.
ARRAYS = {
    "state": "(E, N, 3) X, U, theta now",
    "hist": "(E, N, L, 6) the knots X, U, theta, dtheta/dt, cos theta, sin theta (ring slots)",
    "amp_hist": "(E, N, L) amplitude at each knot, or absent when no law varies it",
    "root_interval": "(E, N) i32: where each delay root is looked for first",
    "last_uncertified": "(E, N) i32: newest knot whose piece is not certified monotone",
    "slopes": "(E, N, D) past accelerations, newest first",
    "gusts": "(E, N K) the held force of each forcing term on each flyer, or absent without a Gust",
    "status": "(E, 4) i32: kind, flyer, n_alive, frozen",
    "event_time": "(E,) dimensionless time of the first event, NaN if none",
    "flyer_kind": "(E, N) i32: each flyer's status code",
    "flyer_time": "(E, N) dimensionless time of each flyer's event",
    "sep_since": "(E, N) when a pending separation crossed its threshold",
    "stats_acc": "(E, N, A) running window sums",
    "seed": "(E,) uint64 key of each formation's random stream",
    "score": "(E, 4) the score's running maximum, level, S*, and the step each formation is at",
}
# The problem the state belongs to, per formation: a continuation's arguments must give these again.
FINGERPRINT = ("form", "flyer", "forcing", "control", "time_scale", "length_scale")
# ... and for the whole state.
SETTINGS = ("n_flyers", "history_length", "method", "geometry", "truncate", "units", "dt", "physics")


@dataclass(frozen=True)
class State:
    """Everything E formations need to go on, at step ``step`` (time ``t``).

    ``arrays`` holds the stepping's arrays (``flonon_ti.state.ARRAYS`` names
    them with their shapes), ``problem`` the per-formation tables of the
    problem (``FINGERPRINT``: form, flyer, forcing, control and the unit
    scales), ``settings`` the run's settings (``SETTINGS``).  Make one with
    ``simulate(..., keep_state=True).state``; continue it with
    ``simulate(..., start=state)`` and the same physical arguments.
    """

    step: int            # the last launch's end: the latest step of any formation
    arrays: dict
    problem: dict
    settings: dict

    @property
    def n_formations(self) -> int:
        return int(self.arrays["state"].shape[0])

    def __len__(self) -> int:
        return self.n_formations

    @property
    def steps(self) -> np.ndarray:
        """(E,) int: the step each formation is at (a formation stopped at a level is behind ``step``)."""
        return self.arrays["score"][:, 3].astype(np.int64)

    @property
    def t(self) -> np.ndarray:
        """(E,) each formation's time in the call's units."""
        return self.steps * self.settings["dt"]

    @property
    def seed(self) -> np.ndarray:
        return self.arrays["seed"].copy()

    def __getitem__(self, idx) -> "State":
        """The formations ``idx`` (integers, repeats allowed, or an (E,) bool mask), as a new State."""
        e = self.n_formations
        arr = np.asarray(idx)
        if arr.dtype == bool:
            if arr.shape != (e,):
                raise ValueError(f"idx of shape {arr.shape} is not allowed: a boolean mask must have shape ({e},)")
            arr = np.flatnonzero(arr)
        if arr.ndim == 0:
            arr = arr[None]
        if arr.dtype.kind not in "iu" or arr.ndim != 1:
            raise ValueError(f"idx={idx!r} is not allowed: a 1-D array of formation indices or an ({e},) bool mask")
        if arr.size and (arr.min() < -e or arr.max() >= e):
            raise ValueError(f"idx={idx!r} is not allowed: indices must lie in [-{e}, {e})")
        return State(step=self.step, arrays={k: v[arr].copy() for k, v in self.arrays.items()},
                     problem={k: v[arr].copy() for k, v in self.problem.items()}, settings=dict(self.settings))

    def reseed(self, seeds) -> "State":
        """The same formations with new random streams: ``seeds`` an (E,) array of integers in [0, 2**64).

        Gust forces already held stay; every number drawn from the state's step on comes from the new key.
        """
        e = self.n_formations
        arr = np.asarray(seeds)
        if arr.shape != (e,) or arr.dtype.kind not in "iu" or (arr.dtype.kind == "i" and np.any(arr < 0)):
            raise ValueError(f"seeds of shape {arr.shape} and dtype {arr.dtype} is not allowed: "
                             f"an ({e},) array of integers in [0, 2**64)")
        arrays = dict(self.arrays)
        arrays["seed"] = arr.astype(np.uint64)
        return replace(self, arrays=arrays)

    def check_continues(self, problem, physics) -> None:
        """Raise ValueError (one line) unless ``problem`` has this state's physical arguments."""
        e = self.n_formations
        if problem.n_formations not in (1, e):
            raise ValueError(f"start has {e} formations but the arguments give {problem.n_formations}: pass "
                             f"scalars or per-formation arrays of the state's size")
        now = dict(n_flyers=problem.n_flyers, history_length=problem.history_length, method=problem.method,
                   geometry=problem.geometry, truncate=bool(problem.truncate), units=problem.units,
                   dt=float(problem.dt), physics=_physics_name(physics))
        for name in SETTINGS:
            if now[name] != self.settings[name]:
                raise ValueError(f"start: the state was made with {name}={self.settings[name]!r}, not "
                                 f"{now[name]!r}; continue it with the arguments it was made with")
        for name in FINGERPRINT:
            given = np.asarray(getattr(problem, name))
            if given.shape[1:] != self.problem[name].shape[1:] or not np.array_equal(
                    np.broadcast_to(given, self.problem[name].shape), self.problem[name], equal_nan=True):
                raise ValueError(f"start: the state was made with other physical arguments (its {name} table "
                                 f"differs); continue it with the arguments it was made with")
        if problem.n_steps < self.step:
            raise ValueError(f"t_end={problem.n_steps * problem.dt!r} is not allowed: the state is at "
                             f"t={self.step * problem.dt!r} already (t_end is absolute)")

    def to_hdf5(self, path) -> None:
        """Write the state to ``path`` (HDF5), with the code's fingerprint."""
        import h5py

        from .store import code_fingerprint
        with h5py.File(path, "w") as f:
            f.attrs["package"] = "flonon_ti"
            f.attrs["kind"] = "state"
            f.attrs["code_sha256"] = code_fingerprint()
            f.attrs["step"] = self.step
            for name, value in self.settings.items():
                f.attrs[f"setting_{name}"] = value
            for group, table in (("arrays", self.arrays), ("problem", self.problem)):
                g = f.create_group(group)
                for name, value in table.items():
                    g.create_dataset(name, data=value)

    @staticmethod
    def load(path) -> "State":
        """Read a state written by :meth:`to_hdf5` with this code; a state from other code is refused."""
        return load_state(path)


def load_state(path) -> State:
    """Read a :class:`State` from ``path``; ValueError if another version of the code wrote it."""
    import h5py

    from .store import code_fingerprint
    with h5py.File(path, "r") as f:
        if f.attrs.get("kind") != "state":
            raise ValueError(f"path={str(path)!r} is not allowed: it holds no flonon_ti State")
        if f.attrs.get("code_sha256") != code_fingerprint():
            raise ValueError(f"path={str(path)!r} is not allowed: the state was written by other code "
                             f"(code_sha256 {str(f.attrs.get('code_sha256'))[:12]}...); rerun it with this code")
        settings = {}
        for key, value in f.attrs.items():
            if key.startswith("setting_"):
                settings[key[len("setting_"):]] = value.item() if hasattr(value, "item") else value
        settings["truncate"] = bool(settings["truncate"])
        settings = {k: (str(v) if isinstance(v, (bytes, str)) else v) for k, v in settings.items()}
        return State(step=int(f.attrs["step"]),
                     arrays={k: f["arrays"][k][()] for k in f["arrays"]},
                     problem={k: f["problem"][k][()] for k in f["problem"]}, settings=settings)


def _physics_name(physics) -> str:
    cls = type(physics)
    return f"{cls.__module__}.{cls.__qualname__}"
