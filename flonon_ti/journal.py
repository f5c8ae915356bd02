"""Who may write an output, and the journal of a sweep in progress.

:class:`OutputLock` is the one lock of an output file ``OUT.h5``: every writer
(``flonon run``, ``flonon sweep``, ``flonon reproduce``, ``Result.to_hdf5``
with ``overwrite=False``) holds it, with ``flock`` on ``OUT.h5.lock``, for its
whole life; the kernel drops it when the holder dies, even by SIGKILL, so a
stale lock file never blocks anyone.  A second writer is refused with
:class:`LockedError`.

:class:`Journal` is the sidecar folder ``OUT.h5.parts/`` of a sweep: its
``plan.json`` (the sweep's fingerprint, version and code fingerprint) and one
file per finished chunk.  Every file appears atomically (temporary name,
fsync, rename), so the set of chunk files is exactly the set of finished
chunks.  See :mod:`flonon_ti.store` for why no HDF5 file is modified in place.

:func:`check_output` says, before any compute, whether an output can be
created at all (its folder exists and is writable, it is not a folder, the
disk has room for it); :class:`OutputError` is what a failed write becomes.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil

import numpy as np

from .result import Result
from .store import EnsembleWriter, atomic_text

__all__ = ["OutputLock", "LockedError", "OutputError", "Journal", "check_output", "write_failure"]


class LockedError(RuntimeError):
    """Another process is writing the same output."""


class OutputError(RuntimeError):
    """An output cannot be created or written (missing folder, no permission, disk full)."""


class OutputLock:
    """``flock`` on ``OUT.h5.lock``, held by whoever writes ``OUT.h5``.

    The lock file is removed on release; a writer that opened a file another
    one has just removed notices (its inode is no longer the path's) and
    tries again, so two writers never hold locks on different files.
    """

    def __init__(self, out_path):
        self.out_path = os.fspath(out_path)
        self.path = self.out_path + ".lock"
        self._fd = None

    def acquire(self) -> "OutputLock":
        import fcntl
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise LockedError(f"another process is writing {self.out_path!r} (it holds {self.path!r}); "
                                  "wait for it to finish or write another output") from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._fd = fd
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return self
            os.close(fd)                # removed by its last holder meanwhile: take the new one
        raise LockedError(f"cannot take the lock {self.path!r}")

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(FileNotFoundError):
                os.remove(self.path)
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False


def check_output(out, n_bytes: int = 0, force: bool = False) -> None:
    """Refuse an output that cannot be created, before anything is computed.

    Raises
    ------
    OutputError
        The folder is missing or not writable, ``out`` is a folder, or the
        disk has less free space than ``n_bytes`` (the estimated file).
    """
    out = os.fspath(out)
    folder = os.path.dirname(os.path.abspath(out))
    if os.path.isdir(out):
        raise OutputError(f"output {out!r} is a folder, not a file" + (" (--force does not remove folders)"
                                                                      if force else ""))
    if not os.path.isdir(folder):
        raise OutputError(f"output folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {folder!r} is not writable")
    free = shutil.disk_usage(folder).free
    if n_bytes > free:
        raise OutputError(f"output {out!r} needs about {n_bytes / 2**20:.1f} MiB but {folder!r} has "
                          f"{free / 2**20:.1f} MiB free: free some space or write elsewhere")


def write_failure(out, exc: OSError, kept: str = "") -> OutputError:
    """An :class:`OutputError` for a failed write (the temporary file is already gone)."""
    text = f"{exc.strerror or exc}" if isinstance(exc, OSError) else str(exc)
    return OutputError(f"writing {out!r} failed: {text}; nothing partial was left" + (f"; {kept}" if kept else ""))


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
        self.create()
        atomic_text(self.plan_path, json.dumps(plan, indent=1))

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
        path = self.chunk_path(index)
        tmp = f"{path}.tmp-{os.getpid()}"
        meta = {"units": result.units, "geometry": result.geometry, "config": result.config, **attrs}
        arrays = {"t": result.t, "stats/t": result.t_stats, "meta": np.array(json.dumps(meta, default=float))}
        arrays.update(EnsembleWriter._rows(result))
        try:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.remove(tmp)

    def read_chunk(self, index: int) -> tuple[Result, dict]:
        """The chunk's result and its attributes (``start``, ``stop``, ``worker_*`` ...)."""
        with np.load(self.chunk_path(index), allow_pickle=False) as z:
            a = {name: z[name] for name in z.files}
        meta = json.loads(str(a.pop("meta")))
        stats = {k[6:]: v for k, v in a.items() if k.startswith("stats/") and k != "stats/t"}
        params = {k[11:]: v for k, v in a.items() if k.startswith("parameters/")}
        result = Result(t=a["t"], X=a["X"], U=a["U"], status=np.char.decode(a["status"], "ascii").astype(str),
                        event_time=a["event_time"], event_flyer=a["event_flyer"], n_alive=a["n_alive"],
                        flyer_status=np.char.decode(a["flyer_status"], "ascii").astype(str),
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


def clean_output_temporaries(out) -> None:
    """Remove ``OUT.h5.tmp-*`` left by a killed writer (call only while holding the output's lock)."""
    out = os.fspath(out)
    folder = os.path.dirname(os.path.abspath(out))
    prefix = os.path.basename(out) + ".tmp-"
    for name in os.listdir(folder):
        if name.startswith(prefix):
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(folder, name))
