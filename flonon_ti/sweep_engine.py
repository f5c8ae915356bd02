"""The sweep engine behind ``flonon sweep`` and ``fl.sweep``: a configuration's grid, repeats and random draws, cut into chunks, run on Dask.

A sweep's ensemble is the full-factorial grid of ``[sweep.grid]`` (first key
slowest) times ``repeats``: formation ``i`` sits at grid point ``i // repeats``
and is repeat ``i % repeats``.  Random draws (``[sweep.random]``) come from a
generator seeded per formation and per key,
``numpy.random.SeedSequence(seed, spawn_key=(i, crc32(key)))``, so a
formation's draws depend neither on the chunking nor on the other keys.

The ensemble is cut into chunks of consecutive formations; each chunk is one
``simulate`` call, one Dask task.  The solver advances every formation on one
thread, independently of its batch, so a chunked sweep's data equal those of a
single ``simulate`` call over the whole ensemble, bit for bit.

Running (:func:`run_sweep`): the client process validates every chunk (before
any kernel runs), then submits the chunks to Dask: an embedded
``LocalCluster`` of ``workers`` single-threaded processes (spawned, never
forked, Taichi initialised in each by the first task), or an existing
cluster at ``scheduler``.  Finished chunks stream back to the client, the
single writer, which journals each in ``OUT.h5.parts/`` (see
:mod:`flonon_ti.journal`) while holding the output's lock; when all are in it
merges them into ``OUT.h5``.  The journal records the code fingerprint
(:func:`flonon_ti.store.code_fingerprint`): a sweep is resumed, and its
chunks computed by workers, only with the code that started it.  The
output's folder and free space are checked before anything is computed.
``flonon run``'s single-call writer is :mod:`flonon_ti.runs`.
A killed worker's chunk is rescheduled by Dask (an exception is retried
twice); a killed client loses only the chunks in flight, and ``resume=True``
computes only the chunks that have no journal file.

A config's ``physics`` travels to the workers as its :class:`PhysicsSpec`
(file or module, class name, arguments: plain data), never as the Taichi
object: each worker process imports the class and builds the instance once
(so its kernel compiles once per worker), and refuses if the file changed
since the client read the config.  The fingerprint includes the file's
digest, so a sweep cannot be resumed with edited laws.  On an existing
cluster (``scheduler``) the file must be at the same absolute path on every
worker (a shared file system), and a module importable there.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import math
import os
import signal
import threading
import time
import zipfile
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from . import backend
from .config import FLYER_KEYS, FORMATION_KEYS, Config, ConfigError, PhysicsSpec, SweepSpec
from .params import PARAMETERS, build_problem, keys_of
from .files import WRITE_ERRORS, LockedError, OutputError, check_output, write_failure
from .journal import Journal
from .diagnostics import physics_attrs, rss_bytes, snode_trees
from .store import EnsembleWriter, code_fingerprint, read_kinds

__all__ = ["Plan", "plan_sweep", "run_sweep", "run_chunk", "SweepError", "SweepInterrupted",
           "default_chunk_size", "close_local_cluster", "formation_seeds", "SEED_RULE"]

_FORCING_PREFIX = "forcing["
BOND_KEYS = keys_of("bond")
# Defaults of the flyer arguments that have one (for draws limited to some flyers).
_FLYER_DEFAULTS = {p.name: p.default for p in PARAMETERS if p.kind == "flyer" and p.default is not None}
# Tasks submitted ahead of the writer per worker thread: enough to keep every
# worker busy, few enough to bound the memory of finished, unwritten chunks.
_IN_FLIGHT_PER_THREAD = 3


class SweepError(RuntimeError):
    """A sweep could not finish (a chunk failed, the scheduler went away, ...)."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep; the message says how to finish it."""


# A chunk carries about a second of one worker thread's stepping (the fast kernel
# does 2-5e7 flyer-steps a second, the general one about 1e7), so that a task's
# fixed cost (tens of ms: scheduling, transfer, journal) is a small fraction of it.
CHUNK_FLYER_STEPS = 4e7
# ... and at most this many bytes of results, which a worker holds and ships.
CHUNK_RESULT_BYTES = 128 << 20


def default_chunk_size(n_formations: int, flyer_steps: float = 0.0, result_bytes: float = 0.0) -> int:
    """Formations per chunk when the config gives none: sized by work, not by count.

    Parameters
    ----------
    n_formations : E, the sweep's formations.
    flyer_steps : flyer-steps of one formation (flyers x steps).
    result_bytes : bytes of one formation's stored results.

    A chunk holds about :data:`CHUNK_FLYER_STEPS` flyer-steps (a second of
    stepping) and at most :data:`CHUNK_RESULT_BYTES` of results; a sweep
    smaller than that is one chunk.  The size depends on the configuration
    only (never on the workers), so any cluster resumes any sweep.
    """
    by_work = math.ceil(CHUNK_FLYER_STEPS / flyer_steps) if flyer_steps > 0 else n_formations
    by_memory = int(CHUNK_RESULT_BYTES // result_bytes) if result_bytes > 0 else n_formations
    return int(max(1, min(n_formations, by_work, by_memory)))


# ----------------------------------------------------------------- the plan

SEED_RULE = ("formation i's random stream (gusts) is keyed by seed_i = splitmix64(splitmix64(root) + i), "
             "root = [sweep] seed (0 if none), unless seed is set at the top level, on the grid or drawn")


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser on uint64 arrays (wrapping arithmetic): a bijection that mixes every bit."""
    x = np.asarray(x, dtype=np.uint64)
    with np.errstate(over="ignore"):
        x = (x + np.uint64(0x9E3779B97F4A7C15))
        x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return x ^ (x >> np.uint64(31))


def formation_seeds(root, start: int, stop: int) -> np.ndarray:
    """(stop - start,) uint64 seeds of formations ``start:stop`` of a sweep with root seed ``root``.

    A formation's seed depends only on the root and its index in the plan
    (:data:`SEED_RULE`), so repeats differ, reruns are equal, and neither the
    chunking nor the workers change it.
    """
    base = _splitmix64(np.uint64(0 if root is None else int(root)))
    with np.errstate(over="ignore"):
        return _splitmix64(base + np.arange(start, stop, dtype=np.uint64))


def _forcing_key(key):
    """("forcing[2].magnitude") -> (2, "magnitude"), else None."""
    if not key.startswith(_FORCING_PREFIX):
        return None
    index, name = key[len(_FORCING_PREFIX):].split("].", 1)
    return int(index), name


def _set(kwargs: dict, key: str, values: np.ndarray, n_flyers: int) -> None:
    """Put per-formation ``values`` ((M,) or (M, m)) of ``key`` into simulate keywords."""
    fk = _forcing_key(key)
    if fk is not None:
        i, name = fk
        terms = list(kwargs["forcing"])
        terms[i] = replace(terms[i], **{name: values})
        kwargs["forcing"] = terms
    elif (key in FLYER_KEYS or key in BOND_KEYS) and values.ndim == 1:
        kwargs[key] = values[:, None]          # (M, 1): one value for all flyers (bonds) of a formation
    else:
        kwargs[key] = values


def _check_single_formation(base: dict, source: str) -> None:
    """In a sweep the top-level values describe one formation; the grid adds the ensemble axis."""
    hint = "in a sweep the top-level values describe one formation; list values to vary under [sweep.grid]"
    for key, value in base.items():
        if key == "physics":
            continue
        if key == "control":
            for i, c in enumerate(value):
                if np.size(c) > 1:
                    raise ConfigError(f"{source}: control[{i}]: {hint}")
            continue
        if key == "forcing":
            for i, term in enumerate(value):
                for name in term.fields:
                    if np.size(getattr(term, name)) > 1:
                        raise ConfigError(f"{source}: forcing[{i}].{name}: {hint}")
            continue
        nd = np.ndim(value) if not isinstance(value, str) and value is not None else 0
        if key in FORMATION_KEYS and nd >= 1 and np.size(value) > 1:
            raise ConfigError(f"{source}: {key}: {hint}")
        if (key in FLYER_KEYS or key in BOND_KEYS) and nd == 2 and np.shape(value)[0] > 1:
            raise ConfigError(f"{source}: {key}: {hint}")


@dataclass
class Plan:
    """A sweep's ensemble: which formation gets which values, and its chunks.

    Attributes
    ----------
    config : the parsed configuration.
    base : ``simulate`` keywords shared by all formations.
    axes : grid key -> values, (n_key,) or (n_key, m), in document order.
    grid_shape : lengths of the axes.
    repeats : formations per grid point.
    point, repeat : (E,) grid point (flat, C order) and repeat of each formation.
    draws : random key -> (E,) or (E, m) drawn values.
    n_formations : E.
    chunk_size : formations per chunk (the last chunk may be shorter).
    fingerprint : hex digest of the configuration and chunking; a resumed
        sweep must have the same.
    """

    config: Config
    base: dict
    axes: dict
    grid_shape: tuple
    repeats: int
    point: np.ndarray
    repeat: np.ndarray
    draws: dict
    n_formations: int
    chunk_size: int
    fingerprint: str
    spec: SweepSpec = field(default_factory=SweepSpec)

    @property
    def n_flyers(self) -> int:
        return int(self.base.get("n_flyers", 2))

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.n_formations / self.chunk_size)

    def chunk(self, index: int) -> tuple[int, int]:
        """Formations ``start:stop`` of chunk ``index``."""
        start = index * self.chunk_size
        return start, min(start + self.chunk_size, self.n_formations)

    def grid_values(self, key: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Per-formation values of grid ``key`` for formations ``start:stop``."""
        position = list(self.axes).index(key)
        idx = np.unravel_index(self.point[start:stop], self.grid_shape)[position]
        return self.axes[key][idx]

    def kwargs_for(self, start: int, stop: int) -> dict:
        """``simulate`` keywords of formations ``start:stop`` (an (stop - start)-formation call)."""
        kwargs = dict(self.base)
        if "forcing" in kwargs:
            kwargs["forcing"] = list(kwargs["forcing"])
        for key in self.axes:
            _set(kwargs, key, self.grid_values(key, start, stop), self.n_flyers)
        for key, values in self.draws.items():
            _set(kwargs, key, values[start:stop], self.n_flyers)
        if "seed" not in kwargs:
            kwargs["seed"] = formation_seeds(self.spec.seed, start, stop)
        if not self.axes and not self.draws and stop - start > 1:
            # Repeats only: give the ensemble its size through a formation argument.
            kwargs["c_t"] = np.full(stop - start, np.asarray(kwargs.get("c_t", 1.0), dtype=float).reshape(-1)[0])
        return kwargs

    def task_kwargs(self, start: int, stop: int) -> dict:
        """:meth:`kwargs_for` as plain data for another process: the physics as its spec."""
        kwargs = self.kwargs_for(start, stop)
        if self.config.physics is not None:
            kwargs["physics"] = self.config.physics
        return kwargs

    def validate(self) -> None:
        """Run ``simulate``'s own validation on every axis and every chunk (no kernel runs).

        Raises
        ------
        ConfigError
            Naming the key (and the formations) of the first bad value.
        """
        source = self.config.source
        for key, values in self.axes.items():
            kwargs = dict(self.base)
            if "forcing" in kwargs:
                kwargs["forcing"] = list(kwargs["forcing"])
            _set(kwargs, key, values, self.n_flyers)
            try:
                build_problem(kwargs)
            except ValueError as exc:
                raise ConfigError(f"{source}: sweep.grid.{key}: {exc}") from None
        for index in range(self.n_chunks):
            start, stop = self.chunk(index)
            try:
                build_problem(self.kwargs_for(start, stop))
            except ValueError as exc:
                where = f"formation {start}" if stop - start == 1 else f"formations {start}..{stop - 1}"
                raise ConfigError(f"{source}: {where}: {exc}") from None

    def record(self) -> dict:
        """What ``plan.json`` stores."""
        from .version import __version__
        return {"format": 1, "fingerprint": self.fingerprint, "version": __version__, "code": code_fingerprint(),
                "n_formations": self.n_formations, "chunk_size": self.chunk_size,
                "n_chunks": self.n_chunks, "config_source": self.config.source,
                "config_toml": self.config.text}

    def sweep_group(self) -> tuple[dict, dict]:
        """Attributes and arrays of the ``/sweep`` group (diagnostics excluded)."""
        random = {k: {"distribution": d.distribution, "args": list(d.args), "per": d.per,
                      "flyers": list(d.flyers)} for k, d in self.spec.random.items()}
        attrs = {
            "n_chunks": self.n_chunks, "chunk_size": self.chunk_size, "repeats": self.repeats,
            "seed": -1 if self.spec.seed is None else self.spec.seed,
            "grid_keys": json.dumps(list(self.axes)), "grid_shape": json.dumps(list(self.grid_shape)),
            "random": json.dumps(random), "fingerprint": self.fingerprint,
        }
        arrays = {"point": self.point, "repeat": self.repeat,
                  "chunk_start": np.array([self.chunk(i)[0] for i in range(self.n_chunks)]
                                          + [self.n_formations], dtype=np.int64)}
        for key, values in self.axes.items():
            arrays[f"axes/{key}"] = values
            arrays[f"grid/{key}"] = self.grid_values(key)
        for key, values in self.draws.items():
            arrays[f"random/{key}"] = values
        return attrs, arrays


def _draws(spec: SweepSpec, n_formations: int, n_flyers: int, base: dict, source: str) -> dict:
    """key -> (E,) or (E, m) values, formation i drawing from its own seeded generator."""
    out = {}
    for key in sorted(spec.random):
        d = spec.random[key]
        width = {"flyer": len(d.flyers) or n_flyers, "bond": n_flyers - 1, "formation": 1}[d.per]
        salt = zlib.crc32(key.encode())
        values = np.empty((n_formations, width))
        for i in range(n_formations):
            rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, salt)))
            if d.distribution == "uniform":
                values[i] = rng.uniform(d.args[0], d.args[1], width)
            elif d.distribution == "normal":
                values[i] = rng.normal(d.args[0], d.args[1], width)
            elif d.distribution == "loguniform":
                values[i] = np.exp(rng.uniform(math.log(d.args[0]), math.log(d.args[1]), width))
            else:
                values[i] = rng.choice(np.asarray(d.args), width)
        if d.flyers:
            if key in base:
                row = np.asarray(base[key], dtype=float).reshape(-1)
            elif key in _FLYER_DEFAULTS:
                row = np.array([_FLYER_DEFAULTS[key]])
            else:
                raise ConfigError(f"{source}: sweep.random.{key}.flyers: the other flyers need a top-level "
                                  f"{key} value")
            if row.size not in (1, n_flyers):
                raise ConfigError(f"{source}: {key}: a flyer argument has one value per flyer ({n_flyers})")
            full = np.broadcast_to(row, (n_formations, n_flyers)).copy()
            full[:, [i - 1 for i in d.flyers]] = values
            values = full
        out[key] = values[:, 0] if d.per == "formation" else values
    return out


def _work_of_one(base: dict, source: str) -> tuple[float, float]:
    """(flyer-steps, stored bytes) of one formation of the sweep (its top-level values)."""
    from .params import estimate_memory
    kwargs = dict(base)
    kwargs.pop("physics", None)              # the laws do not change the amount of work
    try:
        memory = estimate_memory(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    dt = float(kwargs.get("dt", _parameter_default("dt")))
    t_end = float(kwargs.get("t_end", _parameter_default("t_end")))
    n_flyers = int(kwargs.get("n_flyers", _parameter_default("n_flyers")))
    return n_flyers * max(1.0, t_end / dt), float(memory["file"])


def _parameter_default(name):
    return next(p.default for p in PARAMETERS if p.name == name)


def plan_sweep(config: Config) -> Plan:
    """The ensemble and chunks of ``config`` (a config without ``[sweep]`` is one formation).

    Raises
    ------
    ConfigError
        If a top-level value carries an ensemble axis (vary values through
        ``[sweep.grid]`` instead).
    """
    spec = config.sweep or SweepSpec()
    base = dict(config.simulate)
    _check_single_formation(base, config.source)
    axes = dict(spec.grid)
    grid_shape = tuple(len(v) for v in axes.values())
    n_points = int(np.prod(grid_shape, dtype=np.int64)) if axes else 1
    e = n_points * spec.repeats
    n_flyers = int(base.get("n_flyers", 2))
    index = np.arange(e, dtype=np.int64)
    draws = _draws(spec, e, n_flyers, base, config.source)
    for key in spec.random:
        if spec.random[key].flyers:
            base.pop(key, None)           # the draw carries the other flyers' top-level value
    chunk_size = spec.chunk_size or default_chunk_size(e, *_work_of_one(base, config.source))
    # Key order does not matter (Python and TOML write it differently), except the grid's.
    identity = {"document": config.document, "grid_order": list(axes), "n_formations": e,
                "chunk_size": chunk_size}
    if config.physics is not None:
        identity["physics_sha256"] = config.physics.digest      # edited laws: another sweep
    digest = hashlib.sha256(json.dumps(identity, default=str, sort_keys=True).encode()).hexdigest()
    return Plan(config=config, base=base, axes=axes, grid_shape=grid_shape, repeats=spec.repeats,
                point=index // spec.repeats, repeat=index % spec.repeats, draws=draws, n_formations=e,
                chunk_size=chunk_size, fingerprint=digest, spec=spec)


# ----------------------------------------------------------------- one chunk (runs on a worker)

_CHUNK_LOCK = threading.Lock()


def run_chunk(kwargs: dict, arch: str = "cpu", version: str | None = None, threads: int | None = 1,
              code: str | None = None):
    """Simulate one chunk; return ``(Result, diagnostics)``.

    The first call in a process initialises Taichi (``threads`` CPU threads;
    one on a Dask worker).  A lock runs the chunks of one process one at a
    time, so a worker with several threads stays correct.

    Parameters
    ----------
    kwargs : ``simulate`` keywords (from :meth:`Plan.task_kwargs`); a
        :class:`PhysicsSpec` as ``physics`` is turned into its instance here.
    arch : Taichi backend for a fresh process.
    version, code : the client's flonon_ti version and code fingerprint
        (:func:`~flonon_ti.store.code_fingerprint`); a worker with other
        ones refuses, because its results could differ.
    """
    from .version import __version__
    from .api import simulate
    if version is not None and version != __version__:
        raise RuntimeError(f"this worker has flonon_ti {__version__} but the sweep needs {version}")
    if code is not None and code != code_fingerprint():
        raise RuntimeError(f"this worker's flonon_ti code ({code_fingerprint()[:12]}) differs from the "
                           f"client's ({code[:12]}): install the same code on every worker")
    with _CHUNK_LOCK:
        if backend.current_arch() is None:      # keep an existing initialisation (a test's, the CLI's)
            backend.init(arch, threads)
        if isinstance(kwargs.get("physics"), PhysicsSpec):
            kwargs = {**kwargs, "physics": kwargs["physics"].create()}
        started = time.perf_counter()
        result = simulate(**kwargs)
        seconds = time.perf_counter() - started
        info = {"pid": os.getpid(), "rss_bytes": rss_bytes(), "snode_trees": snode_trees(),
                "seconds": seconds}
    return result, info


# ----------------------------------------------------------------- running a sweep

def _bar(total, initial, quiet, desc, unit):
    from tqdm.auto import tqdm               # a widget in a notebook, text in a terminal
    return tqdm(total=total, initial=initial, disable=quiet, desc=desc, unit=unit, dynamic_ncols=True,
                smoothing=0.1)


def _is_this_sweep(path, fingerprint) -> bool:
    import h5py
    try:
        with h5py.File(path, "r") as f:
            return (f.attrs.get("kind") == "sweep" and "sweep" in f
                    and f["sweep"].attrs.get("fingerprint") == fingerprint
                    and bool(np.all(f["sweep/done"][()])))
    except OSError:
        return False


# The local cluster kept between fl.sweep calls of one process: (workers, arch) -> (cluster, client).
_KEPT: dict = {}


def close_local_cluster() -> None:
    """Close the local cluster that :func:`flonon_ti.sweep` keeps for its next call (if any).

    Also run at the interpreter's exit; ``fl.sweep.close()`` is this function.
    """
    while _KEPT:
        _, (cluster, client) = _KEPT.popitem()
        _silence_dask()
        with contextlib.suppress(Exception):
            client.close()
        with contextlib.suppress(Exception):
            cluster.close()


atexit.register(close_local_cluster)


def _start_local_cluster(workers):
    import logging

    import dask
    from distributed import Client, LocalCluster
    # Spawned (never forked) single-threaded workers: forking after ti.init
    # hangs, and Taichi runs one kernel at a time per process.
    # Taichi's import banner would repeat once per worker (set before spawning,
    # because the spawned process imports the main module, hence Taichi, first).
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    environ["ENABLE_TAICHI_HEADER_PRINT"] = "0"
    preload = list(dask.config.get("distributed.worker.preload", default=[]) or [])
    preload.append("flonon_ti._worker_setup")      # workers leave Ctrl-C to the client
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                          "distributed.nanny.pre-spawn-environ": environ,
                          "distributed.worker.preload": preload}):
        # No dashboard unless asked for (FLONON_DASK_DASHBOARD=ADDRESS): Dask's HTTP server (health
        # routes) still starts, on a free port of this machine only, so no "port 8787 is in use".
        dashboard = os.environ.get("FLONON_DASK_DASHBOARD")
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard or "127.0.0.1:0",
                               scheduler_kwargs={"dashboard": bool(dashboard)},
                               silence_logs=False if _dask_logs_asked() else logging.CRITICAL)
    return cluster, Client(cluster)


def _dask_logs_asked() -> bool:
    """FLONON_DASK_LOGS=1 keeps Dask's own log lines (for debugging a cluster); else they are silenced."""
    return os.environ.get("FLONON_DASK_LOGS", "") not in ("", "0")


@contextlib.contextmanager
def _client(workers, scheduler, quiet, keep=False, arch="cpu"):
    """A Dask client: joined to ``scheduler`` or to a LocalCluster started here.

    With ``keep`` the local cluster outlives the call (for the next fl.sweep
    of this process; :func:`close_local_cluster` ends it); a cluster that saw
    an error or Ctrl-C is closed all the same, since its workers may be lost.
    """
    from distributed import Client
    if scheduler:
        try:
            if os.path.isfile(scheduler):
                client = Client(scheduler_file=scheduler, timeout="20s")
            else:
                client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {scheduler!r}: cannot connect: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    key = (int(workers), arch)
    if keep and key in _KEPT and _KEPT[key][1].status == "running" and \
            len(_KEPT[key][1].scheduler_info().get("workers", {})) == workers:
        cluster, client = _KEPT.pop(key)
    else:
        close_local_cluster()         # one kept cluster at a time (another size, or a lost worker)
        try:
            cluster, client = _start_local_cluster(workers)
        except Exception as exc:      # e.g. "Nanny failed to start": a worker process died while starting
            _silence_dask()
            cause = exc.__cause__ or exc.__context__
            detail = f"{type(exc).__name__}: {exc}" + (f" ({type(cause).__name__}: {cause})" if cause else "")
            raise SweepError(f"the local cluster of {workers} worker process(es) could not start "
                             f"({' '.join(detail.split())}): a worker died while starting (out of memory, "
                             "a broken environment?)") from None
    ok = False
    try:
        with _quiet_interrupt():
            yield client
        ok = True
    except BaseException:
        _silence_dask()               # closing on Ctrl-C or an error: no CommClosedError tracebacks
        raise
    finally:
        if keep and ok:
            _KEPT[key] = (cluster, client)
        else:
            with contextlib.suppress(Exception):
                client.close()
            with contextlib.suppress(Exception):
                cluster.close()


def _silence_dask() -> None:
    """Quieten Dask's loggers and their children (Dask's config sets some children, e.g. tornado.application)."""
    import logging
    if _dask_logs_asked():
        return
    prefixes = ("distributed", "tornado", "asyncio")
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in prefixes]
    for name in (*prefixes, *names):
        logging.getLogger(name).setLevel(logging.CRITICAL)


@contextlib.contextmanager
def _quiet_interrupt():
    """On Ctrl-C, silence Dask before the KeyboardInterrupt is raised.

    Dask's event loop thread reacts to the interrupt at once (cancelling the
    wait it was in) and can log a traceback of its own before the main thread
    reaches any ``except``; silencing first leaves only the resume hint.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def interrupted(signum, frame):
        _silence_dask()
        if callable(previous):
            previous(signum, frame)     # Python's own handler raises KeyboardInterrupt
        elif previous != signal.SIG_IGN:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupted)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _compute(plan, pending, journal, *, workers, scheduler, arch, bar, quiet, keep_cluster=False):
    """Run the ``pending`` chunks and journal each as it arrives (the single writer).

    A sweep of one chunk, with no scheduler named, runs in this process: a
    local cluster would only add its start-up to a task no worker can share.
    """
    from .version import __version__

    def journal_chunk(index, result, info):
        start, stop = plan.chunk(index)
        attrs = {"chunk": index, "start": start, "stop": stop, "fingerprint": plan.fingerprint,
                 **{f"worker_{k}": v for k, v in info.items()}}
        journal.write_chunk(index, result, attrs)
        bar.update(stop - start)

    if (workers == 0 or plan.n_chunks == 1) and not scheduler:
        # In this process, no Dask (debugging, tests); same chunks, same writer.
        for index in pending:
            result, info = run_chunk(plan.kwargs_for(*plan.chunk(index)), arch, None, threads=None)
            journal_chunk(index, result, info)
        return

    from distributed import as_completed
    with _client(workers, scheduler, quiet, keep=keep_cluster, arch=arch) as client:
        todo = list(pending)
        todo.reverse()                  # pop() from the end takes the chunks in order
        keys = {}
        sized = [0.0, 0]                # when the window was sized, and the size

        def window():
            # Re-read the cluster's size now and then: an adaptive cluster grows.
            if time.monotonic() - sized[0] > 5.0:
                threads = sum(client.nthreads().values())
                sized[:] = [time.monotonic(), max(4, _IN_FLIGHT_PER_THREAD * threads)]
            return sized[1]

        def submit(index):
            future = client.submit(run_chunk, plan.task_kwargs(*plan.chunk(index)), arch, __version__,
                                   code=code_fingerprint(), key=f"flonon-chunk-{plan.fingerprint[:12]}-{index}",
                                   retries=2, pure=False)
            keys[future.key] = index
            return future

        queue = as_completed()
        while todo and len(keys) < window():
            queue.add(submit(todo.pop()))
        for future in queue:
            index = keys.pop(future.key)
            if future.status != "finished":
                exc = future.exception() if future.status == "error" else future.status
                _silence_dask()           # cancelling the rest: no log lines of Dask's after this one
                for other in list(queue.futures):
                    other.cancel()
                start, stop = plan.chunk(index)
                lost = type(exc).__name__ == "KilledWorker"
                raise SweepError(f"chunk {index} (formations {start}..{stop - 1}) failed: "
                                 + ("every worker that ran it died (KilledWorker: out of memory, killed by the "
                                    "batch system?)" if lost else f"{type(exc).__name__}: {' '.join(str(exc).split())}"))
            result, info = future.result()
            future.release()
            journal_chunk(index, result, info)
            while todo and len(keys) < window():
                queue.add(submit(todo.pop()))


def _merge(plan, journal, out, quiet):
    """Merge the journal's chunks into ``out`` (through a temporary file)."""
    n = plan.n_chunks
    diag = {"pid": np.zeros(n, np.int64), "rss_bytes": np.zeros(n, np.int64),
            "snode_trees": np.zeros(n, np.int64), "seconds": np.zeros(n)}
    attrs = {"kind": "sweep", "config": plan.config.document_json(), "config_toml": plan.config.text,
             "config_source": plan.config.source, **physics_attrs(plan.config)}
    bar = _bar(n, 0, quiet or n < 20, "merging", "chunk")
    try:
        _write_merged(plan, journal, out, attrs, diag, bar)
    except (SweepError, OutputError, LockedError):
        raise                     # the package's own errors (RuntimeError too): already one line
    except WRITE_ERRORS as exc:   # disk full (h5py: RuntimeError at flush or close): the writer removed its file
        raise write_failure(out, exc, _resume_hint(plan, journal, "")) from None
    finally:
        bar.close()


def _write_merged(plan, journal, out, attrs, diag, bar):
    n = plan.n_chunks
    with EnsembleWriter(out, plan.n_formations, attrs=attrs) as writer:
        for index in range(n):
            try:
                result, a = journal.read_chunk(index)
            except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
                journal.drop_chunk(index)
                raise SweepError(f"journal file of chunk {index} was unreadable ({exc}); it was removed: "
                                 "run again with --resume to recompute it") from None
            writer.write(plan.chunk(index)[0], result)
            for key in diag:
                diag[key][index] = a.get(f"worker_{key}", -1)
            bar.update(1)
        group_attrs, arrays = plan.sweep_group()
        arrays["done"] = np.ones(n, np.uint8)
        arrays.update({f"chunk_{k}": v for k, v in diag.items()})
        writer.add_group("sweep", group_attrs, arrays)


def run_sweep(config: Config, out, *, resume: bool = False, force: bool = False, workers: int | None = None,
              scheduler: str | None = None, arch: str = "cpu", quiet: bool = False,
              keep_cluster: bool = False) -> dict:
    """Run ``config``'s sweep into the HDF5 file ``out``.

    Parameters
    ----------
    config : a parsed configuration (its ``[sweep]`` table may be absent:
        one formation).
    out : output file; its journal lives in ``out + ".parts"`` while running,
        its lock in ``out + ".lock"``.
    resume : finish an interrupted sweep (or start one if there is none).
    force : discard an existing output or journal and start over.
    workers : local worker processes (default: one per core); 0 runs the
        chunks in this process without Dask.
    scheduler : address (or scheduler-file path) of an existing Dask cluster.
    arch : Taichi backend of the workers.
    quiet : no progress bars.
    keep_cluster : keep the local cluster for the next call of this process
        (``fl.sweep`` does; :func:`close_local_cluster` closes it).

    Returns
    -------
    dict with ``n_formations``, ``n_chunks``, ``computed`` (chunks run now),
    ``seconds`` and ``status`` (counts per event kind).

    Raises
    ------
    ConfigError
        A bad configuration, an existing output without resume or force, a
        journal started by another configuration or other code, a locked
        output.
    OutputError
        The output cannot be created, or writing failed (disk full ...);
        finished chunks are kept.
    SweepError
        A chunk failed after its retries.
    SweepInterrupted
        Ctrl-C; its message says how to resume.
    """
    started = time.perf_counter()
    out = os.fspath(out)
    plan = plan_sweep(config)
    plan.validate()
    journal = Journal(out)
    # Before anything runs: the output can be created, the journal and the file fit on the disk.
    check_output(out, 2 * _file_bytes(plan), force=force)
    try:
        journal.lock()
    except LockedError as exc:
        raise ConfigError(str(exc)) from None
    try:
        if not (resume or force):
            _refuse_existing(out, journal)
        journal.clean_temporaries()
        if force:
            _start_over(out, journal)
        elif os.path.exists(out):
            if not _is_this_sweep(out, plan.fingerprint):
                raise ConfigError(f"output {out!r} exists but is not this configuration's finished sweep; "
                                  "pass --force to overwrite it")
            journal.remove()
            return {"n_formations": plan.n_formations, "n_chunks": plan.n_chunks, "computed": 0,
                    "seconds": time.perf_counter() - started, "status": _status_counts(out)}
        _check_journal(plan, journal)
        pending = _run_pending(plan, journal, workers=workers, scheduler=scheduler, arch=arch, quiet=quiet,
                               keep_cluster=keep_cluster)
        _merge(plan, journal, out, quiet)
        journal.remove()
    finally:
        journal.unlock()
    return {"n_formations": plan.n_formations, "n_chunks": plan.n_chunks, "computed": len(pending),
            "seconds": time.perf_counter() - started, "status": _status_counts(out)}


def _file_bytes(plan) -> int:
    """Uncompressed bytes of the sweep's output (its journal needs as much again)."""
    from .params import estimate_memory
    start, stop = plan.chunk(0)
    one = estimate_memory(**plan.kwargs_for(start, stop))["file"]
    return int(one * math.ceil(plan.n_formations / (stop - start)))


def _refuse_existing(out, journal):
    if os.path.exists(out):
        raise ConfigError(f"output {out!r} exists; pass --resume to finish it or --force to start over")
    if journal.done():
        raise ConfigError(f"an interrupted sweep of {out!r} exists ({journal.folder}); "
                          "pass --resume to finish it or --force to start over")
    journal.remove()            # a journal without a finished chunk holds nothing to keep


def _start_over(out, journal):
    with contextlib.suppress(FileNotFoundError):
        os.remove(out)
    journal.remove()


def _check_journal(plan, journal):
    """Write the plan, or check that the stored one is this sweep's, made by this code."""
    stored = journal.read_plan()
    if stored is None:
        journal.write_plan(plan.record())
        return
    if stored.get("fingerprint") != plan.fingerprint:
        raise ConfigError(f"the interrupted sweep in {journal.folder} was started from another "
                          "configuration (or chunk size); pass --force to start over")
    if stored.get("version") != plan.record()["version"]:
        raise ConfigError(f"the interrupted sweep in {journal.folder} was started by flonon_ti "
                          f"{stored.get('version')}; results could differ: pass --force to start over")
    if stored.get("code") != code_fingerprint():
        then = str(stored.get("code") or "not recorded")[:12]
        raise ConfigError(f"the interrupted sweep in {journal.folder} was computed by other flonon_ti code "
                          f"(code fingerprint {then}, now {code_fingerprint()[:12]}: the package's files changed "
                          "since); resuming would mix results of two codes: pass --force to start over, "
                          "or restore that code and --resume")


def _run_pending(plan, journal, *, workers, scheduler, arch, quiet, keep_cluster=False):
    """Compute the chunks that have no journal file; return their indices."""
    done = {i for i in journal.done() if i < plan.n_chunks}
    pending = [i for i in range(plan.n_chunks) if i not in done]
    initial = sum(plan.chunk(i)[1] - plan.chunk(i)[0] for i in done)
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    bar = _bar(plan.n_formations, initial, quiet, os.path.basename(journal.out_path), "formation")
    try:
        if pending:
            _compute(plan, pending, journal, workers=n_workers, scheduler=scheduler, arch=arch,
                     bar=bar, quiet=quiet, keep_cluster=keep_cluster)
    except KeyboardInterrupt:
        raise SweepInterrupted(_resume_hint(plan, journal, "interrupted")) from None
    except SweepError as exc:
        if not journal.done():
            journal.remove()     # nothing finished, so nothing blocks the next run
        raise SweepError(f"{exc}; {_resume_hint(plan, journal, '')}") from None
    except OSError as exc:
        raise OutputError(f"writing the journal of {journal.out_path!r} failed: "
                          f"{exc.strerror or ' '.join(str(exc).split())}; " + _resume_hint(plan, journal, "")) from None
    except BaseException:
        if not journal.done():
            journal.remove()     # e.g. no scheduler: nothing finished, so nothing blocks the next run
        raise
    finally:
        bar.close()
    return pending


def _resume_hint(plan, journal, what):
    n = len(journal.done())
    command = (f"flonon sweep {plan.config.source} -o {journal.out_path} --resume"
               if plan.config.source.endswith(".toml") else "the same fl.sweep(...) call with resume=True")
    kept = f"{n}/{plan.n_chunks} chunks are kept in {journal.folder}" if n else "no chunk had finished"
    return f"{what + ': ' if what else ''}{kept}; finish with: {command}"


def _status_counts(path) -> dict:
    import h5py
    with h5py.File(path, "r") as f:
        kinds, counts = np.unique(read_kinds(f["status"]), return_counts=True)
    return {str(k): int(c) for k, c in zip(kinds, counts)}
