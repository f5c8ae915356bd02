"""What the runners record beside results: the worker's memory and SNode trees, a config's physics.

Shared by the single-call runner (:mod:`flonon_ti.runs`) and the sweep engine
(:mod:`flonon_ti.sweep_engine`).
"""

from __future__ import annotations

from . import backend

__all__ = ["rss_bytes", "snode_trees", "physics_attrs", "innermost_frame"]


def rss_bytes() -> int:
    """This process's resident memory in bytes (-1 where psutil is missing or restricted)."""
    try:
        import psutil
        return int(psutil.Process().memory_info().rss)
    except Exception:     # report nothing rather than fail a chunk
        return -1


def snode_trees() -> int:
    """SNode trees of this process's Taichi program (Taichi allows at most 512; -1 if unknown)."""
    try:
        return int(backend.ti.lang.impl.get_runtime().prog.get_snode_tree_size())
    except Exception:
        return -1


def physics_attrs(config) -> dict:
    """Root attributes naming a config's physics: ``physics`` (JSON of its spec), if any."""
    return {} if config.physics is None else {"physics": config.physics.record()}


def innermost_frame(message: str) -> str:
    """The last frame of a Taichi compilation message (the user's line), without the carets."""
    tail = message[message.rfind('File "'):] if 'File "' in message else message
    return " ".join(line.strip() for line in tail.splitlines() if line.strip().strip("^"))
