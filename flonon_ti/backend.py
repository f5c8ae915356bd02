"""The one module that imports Taichi.

Every other module takes ``ti`` from here, so that swapping upstream Taichi for
its maintained fork (``quadrants``) is a one-line change.  ``ti.init`` is never
called at import: :func:`init` does it once per process, from an entry point or
a test fixture, and :func:`ensure_initialized` calls it lazily with defaults.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")   # no banner in every command's output

import taichi as ti  # noqa: E402

__all__ = ["ti", "init", "ensure_initialized", "current_arch", "thread_limit"]

_ARCHS = {"cpu": "cpu", "cuda": "cuda", "gpu": "gpu", "vulkan": "vulkan", "metal": "metal"}
_state: dict = {"arch": None, "threads": None, "generation": 0}


def _free_vector_ndarrays() -> None:
    """Make Taichi free vector and matrix ndarrays when they are garbage-collected.

    Taichi 1.7's ScalarNdarray frees its memory in ``__del__`` but VectorNdarray
    and MatrixNdarray do not, so every ``simulate`` call would leak its vec3 and
    vec6 buffers (the wake history: E x N x L x 48 bytes).  Give them the same
    ``__del__``; nothing happens where Taichi already defines one.
    """
    from taichi.lang import matrix
    from taichi.lang._ndarray import ScalarNdarray
    for cls in (matrix.VectorNdarray, matrix.MatrixNdarray):
        if "__del__" not in cls.__dict__:
            cls.__del__ = ScalarNdarray.__del__


def init(arch: str = "cpu", threads: int | None = None, debug: bool = False) -> None:
    """Initialise Taichi for this process (f64, no fast-math).

    Parameters
    ----------
    arch : {"cpu", "cuda", "gpu", "vulkan", "metal"}
        Backend.  The kernels assume nothing about the CPU; the tests run on it.
    threads : int, optional
        CPU threads the stepping kernel uses at most (default: all cores).
        Results do not depend on it: each formation is advanced by exactly
        one thread.  It is a launch argument, not a compile option, so every
        thread count shares one compiled kernel and one offline-cache entry.
    debug : bool
        Taichi's bounds-checking debug mode.

    Calling it again with the same arch and debug only changes the thread
    limit; with another arch or debug it re-initialises Taichi (kernels are
    recompiled, earlier arrays are lost).
    """
    if arch not in _ARCHS:
        raise ValueError(f"arch={arch!r} is not allowed; use one of {sorted(_ARCHS)}")
    if threads is not None and (int(threads) != threads or threads < 1):
        raise ValueError(f"threads={threads!r} is not allowed; use a positive integer or None")
    key = (arch, debug)
    _state["threads"] = None if threads is None else int(threads)
    if _state["arch"] == key:
        return
    kwargs = dict(
        arch=getattr(ti, _ARCHS[arch]),
        default_fp=ti.f64,
        default_ip=ti.i32,
        # fast-math would let LLVM reorder floating-point work; results must be
        # reproducible to the bit and accurate to round-off.
        fast_math=False,
        debug=debug,
        log_level=ti.WARN,
        offline_cache=True,
        # Taichi's CHI-IR optimiser takes ~28 of the ~30 s a cold kernel
        # compile costs and buys no speed here (LLVM still optimises):
        # 2.2 s instead of 29.8 s for the first simulate, same results.
        advanced_optimization=False,
    )
    if arch == "cpu":
        # Taichi bakes the pool size into every compiled parallel loop and
        # keys its offline cache on it: a one-thread sweep worker would miss
        # the kernels a full-machine run compiled.  The pool is always the
        # machine's; thread_limit() caps the threads a launch uses.
        kwargs["cpu_max_num_threads"] = core_count()
    # Taichi prints "[Taichi] Starting on arch=..." to stdout, which a library
    # (and a CLI whose stdout is data) must not.
    with contextlib.redirect_stdout(io.StringIO()):
        ti.init(**kwargs)
    _free_vector_ndarrays()
    _state["arch"] = key
    _state["generation"] += 1


def maps_own_threads(kernel):
    """``kernel``, compiled with Taichi's splitting of CPU loops into blocks off: it maps its work to threads itself.

    The stepping kernels' parallel loop has one iteration a worker
    (:func:`flonon_ti.stepper.advance`); Taichi's pass would hand each thread
    a block of at least 512 iterations, so that a loop over two workers ran
    on one thread.  Other kernels (the continuum's loops over cells) keep the
    pass, which makes them about 25 % faster.  The option is read when a
    kernel compiles, so it is set around every call; Taichi's offline cache
    key leaves it out, which is safe because a kernel always compiles under
    the same setting.
    """
    @functools.wraps(kernel)
    def launch(*args, **kwargs):
        config = ti.lang.impl.get_runtime().prog.config()
        before = config.make_cpu_multithreading_loop
        config.make_cpu_multithreading_loop = False
        try:
            return kernel(*args, **kwargs)
        finally:
            config.make_cpu_multithreading_loop = before
    return launch


def generation() -> int:
    """How many times Taichi was initialised: arrays made under another generation are gone."""
    return _state["generation"]


def core_count() -> int:
    """The CPU cores of this machine: the size of the Taichi thread pool."""
    return int(os.cpu_count() or 1)


def thread_limit() -> int:
    """Threads a stepping launch may use: ``init``'s ``threads``, else all cores."""
    return _state["threads"] or core_count()


def ensure_initialized() -> None:
    """Initialise with defaults (CPU, all cores) unless :func:`init` ran already."""
    if _state["arch"] is None:
        init(os.environ.get("FLONON_ARCH", "cpu"))


def current_arch() -> str | None:
    """The arch name passed to :func:`init`, or None before initialisation."""
    return None if _state["arch"] is None else _state["arch"][0]
