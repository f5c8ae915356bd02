"""File primitives every writer of the package shares: the output's lock, atomic writes, errors.

The lowest layer of the file side (it imports nothing of the package), so that
:mod:`flonon_ti.store`, :mod:`flonon_ti.journal`, ``flonon_ti.runs`` and
``flonon_ti.sweep_engine`` all import it and never each other in a circle.

* :class:`OutputLock` is the one lock of an output ``OUT.h5``: every writer
  (``flonon run``, ``flonon sweep``, ``flonon reproduce``, ``Result.to_hdf5``)
  holds it, with ``flock`` on ``OUT.h5.lock``, for its whole life; the kernel
  drops it when the holder dies, even by SIGKILL.  A second writer gets
  :class:`LockedError`.
* :func:`atomic_text`, :func:`atomic_bytes` and :func:`fsync` write a file
  under a temporary name ``NAME.tmp-PID``, fsync it and rename it, so a name
  holds a complete file or nothing; :func:`clean_output_temporaries` removes
  what a killed writer of an output left (call it while holding the lock).
* :func:`check_output` refuses, before any compute, an output that cannot be
  created (missing or unwritable folder, a folder, too little free space);
  :func:`write_failure` turns a failed write (``OSError``, or h5py's
  ``RuntimeError`` at flush and close) into one :class:`OutputError` line.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil

__all__ = ["OutputLock", "LockedError", "OutputError", "atomic_file", "atomic_text", "atomic_bytes", "fsync",
           "clean_output_temporaries", "check_output", "write_failure", "size_text", "WRITE_ERRORS",
           "HDF5_OVERHEAD_BYTES"]

# What a write can raise when the disk fails it: the OS's error, or h5py's
# RuntimeError ("No space left" at a flush or close of the HDF5 library).
WRITE_ERRORS = (OSError, RuntimeError)

# A new HDF5 file's fixed cost beyond its data (superblock, object headers of
# ~40 datasets with their attributes and dimension scales, the layout text,
# B-trees of chunks): examples/pair.toml writes 175 KB for 39.5 KB of data.
HDF5_OVERHEAD_BYTES = 256 * 1024


class LockedError(RuntimeError):
    """Another process is writing the same output."""


class OutputError(RuntimeError):
    """An output cannot be created or written (missing folder, no permission, disk full)."""


def size_text(n_bytes: float) -> str:
    """A size in the unit that shows it: ``812 B``, ``39.5 KB``, ``175 KB``, ``3.2 MB``, ``1.4 GB``."""
    n = float(n_bytes)
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if n >= scale:
            value = n / scale
            return f"{value:.3g} {unit}" if value < 100 else f"{value:.0f} {unit}"
    return f"{n:.0f} B"


def fsync(path) -> None:
    """Flush a closed file's data to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path):
    """An open binary file that appears under ``path`` only when the block ends without error.

    Written under a temporary name in the same folder, flushed, fsync'ed and
    renamed (atomic); on any error the temporary file is removed.
    """
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)


def atomic_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_file`)."""
    with atomic_file(path) as f:
        f.write(data)


def atomic_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_bytes(path, text.encode("utf-8"))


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
                with contextlib.suppress(OSError):      # a full disk: the lock holds without the pid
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


def clean_output_temporaries(out) -> None:
    """Remove ``OUT.tmp-*`` left by a killed writer (call only while holding the output's lock)."""
    out = os.fspath(out)
    folder = os.path.dirname(os.path.abspath(out))
    prefix = os.path.basename(out) + ".tmp-"
    for name in os.listdir(folder):
        if name.startswith(prefix):
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(folder, name))


def check_output(out, n_bytes: int = 0, force: bool = False) -> None:
    """Refuse an output that cannot be created, before anything is computed.

    ``n_bytes`` is the estimated data; HDF5's fixed overhead
    (:data:`HDF5_OVERHEAD_BYTES`) is added to it.

    Raises
    ------
    OutputError
        The folder is missing or not writable, ``out`` is a folder, or the
        disk has less free space than the file will take.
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
    need = int(n_bytes) + HDF5_OVERHEAD_BYTES
    if need > free:
        raise OutputError(f"output {out!r} needs about {size_text(need)} but {folder!r} has "
                          f"{size_text(free)} free: free some space or write elsewhere")


def write_failure(out, exc: BaseException, kept: str = "") -> OutputError:
    """One :class:`OutputError` line for a failed write (the temporary file is already gone).

    ``exc`` is an ``OSError`` or h5py's ``RuntimeError``; ``kept`` says what
    survives and how to finish (a resume hint).
    """
    text = " ".join(str(exc).split()) or type(exc).__name__
    if getattr(exc, "errno", None) == errno.ENOSPC or "No space left" in text or "errno = 28" in text:
        text = os.strerror(errno.ENOSPC)        # h5py's own words bury the cause in a long line
    elif isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    return OutputError(f"writing {out!r} failed: {text}; nothing partial was left" + (f"; {kept}" if kept else ""))
