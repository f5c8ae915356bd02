"""``flonon run``: one configuration as one ``simulate`` call, written to one file.

The writer holds the output's lock (:class:`~flonon_ti.files.OutputLock`) from
before the first check to after the rename, so a ``flonon run`` and a
``flonon sweep`` (or a second run) never write the same output; an existing
file is replaced only with ``force``.  The output's folder, permissions and
free space are checked before anything is computed; a write that fails all
the same (the disk filled meanwhile: ``OSError``, or h5py's ``RuntimeError``
at flush or close) is one :class:`~flonon_ti.files.OutputError` line and
leaves no partial file.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import replace

import numpy as np

from . import backend
from .config import Config, ConfigError
from .files import (WRITE_ERRORS, LockedError, OutputError, OutputLock, check_output, clean_output_temporaries,
                    write_failure)
from .params import build_problem, estimate_memory
from .result import Result
from .store import EnsembleWriter
from .diagnostics import innermost_frame, physics_attrs, rss_bytes, snode_trees
from .sweep_engine import plan_sweep

__all__ = ["run_config"]


def run_config(config: Config, out, *, force: bool = False, arch: str = "cpu", threads: int | None = None,
               quiet: bool = False) -> Result:
    """Run ``config`` as one ``simulate`` call (a ``[sweep]`` ensemble too) and write ``out``.

    The file has the sweep layout when the config has a ``[sweep]`` table
    (one chunk holding every formation), so it can be compared with, and
    plotted like, the output of :func:`flonon_ti.sweep_engine.run_sweep`.

    Raises
    ------
    ConfigError
        A bad configuration, an existing output without ``force``, or an
        output another process is writing.
    OutputError
        The output cannot be created or written (nothing partial is left).
    """
    out = os.fspath(out)
    plan = plan_sweep(config) if config.sweep is not None else None
    kwargs = plan.kwargs_for(0, plan.n_formations) if plan else dict(config.simulate)
    if plan:
        plan.validate()             # messages that name the grid key
    try:
        build_problem(kwargs)
        file_bytes = estimate_memory(**kwargs)["file"]
    except ValueError as exc:
        raise ConfigError(f"{config.source}: {exc}") from None
    check_output(out, file_bytes, force=force)
    lock = OutputLock(out)
    try:
        lock.acquire()
    except LockedError as exc:
        raise ConfigError(str(exc)) from None
    try:
        if os.path.exists(out) and not force:
            raise ConfigError(f"output {out!r} exists; pass --force to overwrite it")
        clean_output_temporaries(out)
        result, seconds = _simulate(config, kwargs, arch, threads, quiet)
        try:
            _write(config, plan, result, seconds, out)
        except (LockedError, OutputError):
            raise
        except WRITE_ERRORS as exc:       # the writer removed its temporary file
            raise write_failure(out, exc, "run it again once there is room") from None
    finally:
        lock.release()
    return result


def _simulate(config, kwargs, arch, threads, quiet):
    from .api import simulate
    if backend.current_arch() is None:
        backend.init(arch, threads)
    started = time.perf_counter()
    try:
        result = simulate(**kwargs, progress=not quiet)
    except backend.ti.TaichiCompilationError as exc:
        if config.physics is None:
            raise
        raise ConfigError(f"{config.source}: physics: the laws of {config.physics.text!r} do not compile: "
                          f"{type(exc).__name__}: {innermost_frame(str(exc))}") from None
    return result, time.perf_counter() - started


def _write(config, plan, result, seconds, out):
    attrs = {"config_toml": config.text, "config_source": config.source, **physics_attrs(config)}
    if plan:
        attrs.update(kind="sweep", config=config.document_json())
    elif config.physics is not None:
        # The call's keywords, with the physics named as in the file rather than by its module.
        keywords = json.loads(result.config)
        keywords["physics"] = config.physics.text
        keywords["physics_args"] = config.physics.args
        attrs["config"] = json.dumps(keywords, sort_keys=True, default=str)
    with EnsembleWriter(out, result.n_formations, attrs=attrs) as writer:
        writer.write(0, result)
        if plan:
            one = replace(plan, chunk_size=plan.n_formations)
            group_attrs, arrays = one.sweep_group()
            group_attrs["fingerprint"] = plan.fingerprint
            arrays.update(done=np.ones(1, np.uint8), chunk_pid=np.array([os.getpid()]),
                          chunk_rss_bytes=np.array([rss_bytes()]), chunk_snode_trees=np.array([snode_trees()]),
                          chunk_seconds=np.array([seconds]))
            writer.add_group("sweep", group_attrs, arrays)
