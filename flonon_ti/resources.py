"""What this process may really use: memory available now, under its cgroup and its batch job.

:func:`memory_limit` is the smallest of

* ``MemAvailable`` in ``/proc/meminfo`` (what the kernel can give without
  swapping, now; physical memory where the system does not say),
* the cgroup's limit less what the cgroup already uses (v2:
  ``memory.max`` and ``memory.current`` of the process's cgroup under
  ``/sys/fs/cgroup``; v1: ``memory/memory.limit_in_bytes`` and
  ``memory.usage_in_bytes``),
* a batch system's limit: SLURM's ``SLURM_MEM_PER_NODE``, or
  ``SLURM_MEM_PER_CPU`` times ``SLURM_CPUS_ON_NODE`` (megabytes, as ``--mem``
  and ``--mem-per-cpu`` set them),

with the name of the one that binds, for messages.  Nothing here imports the
rest of the package.
"""

from __future__ import annotations

import os

__all__ = ["memory_limit", "MemoryLimit"]

_UNLIMITED = 1 << 60          # cgroup v1 writes "no limit" as a huge number


class MemoryLimit(tuple):
    """``(bytes, source)``: the smallest limit and the words that name it."""

    __slots__ = ()

    def __new__(cls, n_bytes: int, source: str):
        return super().__new__(cls, (int(n_bytes), source))

    @property
    def bytes(self) -> int:
        return self[0]

    @property
    def source(self) -> str:
        return self[1]


def _read_int(path):
    try:
        with open(path) as f:
            text = f.read().strip()
    except OSError:
        return None
    if not text or text == "max":
        return None
    try:
        value = int(text.split()[0])
    except ValueError:
        return None
    return value if value < _UNLIMITED else None


def _meminfo(root="/proc"):
    try:
        with open(os.path.join(root, "meminfo")) as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_dirs(root, proc):
    """Candidate cgroup folders of this process: its own (from /proc/self/cgroup), then the root."""
    own = []
    try:
        with open(os.path.join(proc, "self", "cgroup")) as f:
            for line in f:
                parts = line.rstrip("\n").split(":", 2)
                if len(parts) == 3 and (parts[0] == "0" or "memory" in parts[1].split(",")):
                    own.append((parts[0] == "0", parts[2].lstrip("/")))
    except OSError:
        pass
    for v2, rel in own:
        yield v2, os.path.join(root, rel) if v2 else os.path.join(root, "memory", rel)
    yield True, root
    yield False, os.path.join(root, "memory")


def _cgroup(root="/sys/fs/cgroup", proc="/proc"):
    """(bytes the cgroup may still use, file that says so), or None."""
    for v2, folder in _cgroup_dirs(root, proc):
        names = ("memory.max", "memory.current") if v2 else ("memory.limit_in_bytes", "memory.usage_in_bytes")
        limit = _read_int(os.path.join(folder, names[0]))
        if limit is not None:
            used = _read_int(os.path.join(folder, names[1])) or 0
            return max(limit - used, 0), os.path.join(folder, names[0])
    return None


def _slurm(environ):
    try:
        if environ.get("SLURM_MEM_PER_NODE"):
            return int(environ["SLURM_MEM_PER_NODE"]) * 2**20, "SLURM_MEM_PER_NODE"
        if environ.get("SLURM_MEM_PER_CPU"):
            cpus = int(environ.get("SLURM_CPUS_ON_NODE") or environ.get("SLURM_CPUS_PER_TASK") or 1)
            return int(environ["SLURM_MEM_PER_CPU"]) * 2**20 * cpus, "SLURM_MEM_PER_CPU x SLURM_CPUS_ON_NODE"
    except ValueError:
        pass
    return None


def _physical():
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def memory_limit(environ=None, cgroup_root="/sys/fs/cgroup", proc="/proc") -> MemoryLimit | None:
    """The memory this process may still use: the smallest known limit, named (None if none is known).

    ``environ``, ``cgroup_root`` and ``proc`` are for tests (defaults: this
    process's environment and the system's files).
    """
    environ = os.environ if environ is None else environ
    found = []
    available = _meminfo(proc)
    if available is not None:
        found.append((available, "available now (MemAvailable in /proc/meminfo)"))
    else:
        physical = _physical()
        if physical is not None:
            found.append((physical, "of physical memory"))
    cgroup = _cgroup(cgroup_root, proc)
    if cgroup is not None:
        found.append((cgroup[0], f"left under its cgroup's limit ({cgroup[1]})"))
    slurm = _slurm(environ)
    if slurm is not None:
        found.append((slurm[0], f"under the batch job's limit ({slurm[1]})"))
    if not found:
        return None
    return MemoryLimit(*min(found, key=lambda item: item[0]))
