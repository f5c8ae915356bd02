"""The journal of a sweep in progress.

The output's lock (:class:`~flonon_ti.files.OutputLock`,
:class:`~flonon_ti.files.LockedError`), :func:`~flonon_ti.files.check_output`,
:class:`~flonon_ti.files.OutputError` and :func:`~flonon_ti.files.write_failure`
live in :mod:`flonon_ti.files` and are importable from here as before.

:class:`Journal` is the sidecar folder ``OUT.h5.parts/`` of a sweep: its
``plan.json`` (the sweep's fingerprint, version and code fingerprint) and one
file per finished chunk.  Every file appears atomically (temporary name,
fsync, rename), so the set of chunk files is exactly the set of finished
chunks.  See :mod:`flonon_ti.store` for why no HDF5 file is modified in place.

"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil

import numpy as np

from .files import (LockedError, OutputError, OutputLock, atomic_file, atomic_text, check_output,  # noqa: F401 (the
                    clean_output_temporaries, write_failure)                # names' old home)
from .result import Result
from .store import EnsembleWriter, decode_kinds

__all__ = ["OutputLock", "LockedError", "OutputError", "Journal", "check_output", "write_failure"]


class Journal:
    """The sidecar folder ``OUT.h5.parts/`` of a sweep in progress.

    It holds ``plan.json`` (the sweep's fingerprint, size, version and code
    fingerprint) and one file ``chunk-NNNNNNN.npz`` per finished chunk (the
    per-formation arrays under their HDF5 names, and ``meta``: JSON of the
    chunk's rows and worker diagnostics).  :meth:`lock` takes the output's
    :class:`OutputLock`.
    """

    _CHUNK = re.compile(r"^chunk-(\d+)\.npz$")

    def __init__(self, out_path):
        self.out_path = os.fspath(out_path)
        self.folder = self.out_path + ".parts"
        self._lock = OutputLock(self.out_path)

    def exists(self) -> bool:
        return os.path.isdir(self.folder)

    def create(self) -> None:
        os.makedirs(self.folder, exist_ok=True)

    @property
    def plan_path(self) -> str:
        return os.path.join(self.folder, "plan.json")

    def read_plan(self) -> dict | None:
        """The stored plan, or None if the sweep was killed before writing it."""
        try:
            with open(self.plan_path) as f:
                return json.load(f)
        except (FileNotFoundError, NotADirectoryError):
            return None

    def write_plan(self, plan: dict) -> None:
        """Store the plan atomically; a failed write (disk full) is one :class:`OutputError` line."""
        try:
            self.create()
            atomic_text(self.plan_path, json.dumps(plan, indent=1))
        except OSError as exc:
            raise write_failure(self.plan_path, exc) from None

    def chunk_path(self, index: int) -> str:
        return os.path.join(self.folder, f"chunk-{index:07d}.npz")

    def done(self) -> set[int]:
        """Indices of the chunks whose files are present."""
        if not self.exists():
            return set()
        found = (self._CHUNK.match(name) for name in os.listdir(self.folder))
        return {int(m.group(1)) for m in found if m}

    def write_chunk(self, index: int, result: Result, attrs: dict) -> None:
        """Journal chunk ``index`` (atomically; its presence marks it done).

        A lean, uncompressed ``.npz`` (numpy's zip of arrays): it lives only
        until the merge, and the single writer must keep up with many workers
        (it writes in ~1 ms what HDF5 writes in ~10).  A failed write leaves
        no temporary file behind.
        """
        meta = {"units": result.units, "geometry": result.geometry, "config": result.config, **attrs}
        arrays = {"t": result.t, "stats/t": result.t_stats, "meta": np.array(json.dumps(meta, default=float))}
        arrays.update(EnsembleWriter._rows(result))
        with atomic_file(self.chunk_path(index)) as f:
            np.savez(f, **arrays)

    def read_chunk(self, index: int) -> tuple[Result, dict]:
        """The chunk's result and its attributes (``start``, ``stop``, ``worker_*`` ...)."""
        with np.load(self.chunk_path(index), allow_pickle=False) as z:
            a = {name: z[name] for name in z.files}
        meta = json.loads(str(a.pop("meta")))
        stats = {k[6:]: v for k, v in a.items() if k.startswith("stats/") and k != "stats/t"}
        params = {k[11:]: v for k, v in a.items() if k.startswith("parameters/")}
        result = Result(t=a["t"], X=a["X"], U=a["U"], status=decode_kinds(a["status"]),
                        event_time=a["event_time"], event_flyer=a["event_flyer"], n_alive=a["n_alive"],
                        flyer_status=decode_kinds(a["flyer_status"]),
                        flyer_event_time=a["flyer_event_time"], units=meta["units"], geometry=meta["geometry"],
                        stats=stats, t_stats=a["stats/t"],
                        parameters=params, config=meta["config"])
        return result, meta

    def drop_chunk(self, index: int) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.remove(self.chunk_path(index))

    def clean_temporaries(self) -> None:
        """Remove temporary files left by a killed writer (call only while holding the lock)."""
        clean_output_temporaries(self.out_path)
        if self.exists():
            for name in os.listdir(self.folder):
                if ".tmp-" in name:
                    with contextlib.suppress(FileNotFoundError):
                        os.remove(os.path.join(self.folder, name))

    def lock(self) -> None:
        """Take the output's lock, or raise :class:`LockedError` if another process has it."""
        self._lock.acquire()

    def unlock(self) -> None:
        self._lock.release()

    def remove(self) -> None:
        """Delete the folder (after a successful merge, or for --force); the lock stays held."""
        shutil.rmtree(self.folder, ignore_errors=True)

