"""Running an ensemble: allocate device arrays, launch the kernel in chunks, gather.

Arrays are Taichi ndarrays, not fields: they create no SNode trees, so a long
sweep that calls :func:`run` thousands of times never meets Taichi's limit of
512 trees, and the kernel is compiled once per Physics class, whatever the
ensemble's shape.

Memory per formation (device): N x (48 L + 176) bytes for state, history and
bookkeeping (48 more for ABM6's accelerations), L knots per flyer
(``Problem.history_length``; 8 L more when a Physics law varies the
amplitude), as ``Problem.memory_bytes`` counts, plus the saved trajectories,
E x nt x N x 16 bytes, and window statistics, E x nw x N x 64 bytes; with a
Gust, 8 K bytes a flyer more (the held force of each of K forcing terms).  (The
lockstep kernel's layout rounds E up to a multiple of 8 for the per-flyer
arrays, at most 7 formations' worth more, and keeps 8 accelerations a flyer,
64 bytes, for AB4's 24 or ABM6's 48.)
"""


import contextlib
import dataclasses
import sys
import threading

import numpy as np

from . import backend
from .backend import ti
from .forcing import KIND_GUST
from .history import KNOT_SIZE, LANES, Past, by_formation, in_lanes, lane_f64, lane_i32, put_knot
from .lockstep import advance_lockstep, items_of, start_of
from .params import FLYER_COLUMNS, FORMATION_COLUMNS, Problem, config_text
from .physics import Physics
from .result import Result
from .schemes import SCHEMES
from .stepper import (
    METHODS, N_ACC, NOT_PENDING, STATS_NAMES, STATUS_COLUMNS, STATUS_NAMES, STATUS_OK, KernelArrays, advance,
    SC_LEVEL, SC_MAX, SC_RESUME, SC_STABLE, SCORE_COLUMNS, STATUS_STOPPED, flyer_vec, slopes_from_ring, slopes_in_ring,
    vec3, vec6,
)
from .state import FINGERPRINT, State, _physics_name

__all__ = ["run", "DeviceEnsemble", "initial_state", "DEFAULT_PHYSICS", "FLYER_STEPS_PER_LAUNCH"]

DEFAULT_PHYSICS = Physics()
# Work per kernel launch: long enough to hide the launch, short enough for a
# responsive progress bar and Ctrl-C (a few tenths of a second).  The lockstep
# kernel runs several times faster, and a launch as long as that reuses each
# group's rings from its core's cache over more steps: 2,000 x 5 flyers over
# 10,000 steps ran 1.15x (one thread) and 1.22x (two) faster in whole-run
# launches than in launches of 400 steps.
FLYER_STEPS_PER_LAUNCH = 4_000_000
LOCKSTEP_LAUNCH_FACTOR = 8
# The arrays read back after the last launch, in _gather's order.
GATHERED = ("state", "status", "event_time", "flyer_kind", "flyer_time", "saves", "stats_out")


@ti.func
def steady_past(hist: ti.template(), state: ti.template(), flyer: ti.template(), form: ti.template(), length,
                lanes: ti.template()):
    """Default past: steady cruise at the initial speed, flapping continued backwards."""
    past = ti.static(Past(knots=hist, flyers=state.shape[1], length=length, lanes=lanes))
    for e, n in ti.ndrange(state.shape[0], state.shape[1]):
        h = form[e, FORMATION_COLUMNS["dt"]]
        omega = flyer[e * state.shape[1] + n][FLYER_COLUMNS["omega"]]
        y = state[e, n]
        for j in range(length):
            t = ti.cast(j - (length - 1), ti.f64) * h
            theta = y[2] + omega * t
            put_knot(past, e, n, j, length, vec6(y[0] + y[1] * t, y[1], theta, omega, ti.cos(theta), ti.sin(theta)))


# One kernel a layout: the knots' element type is part of the array's annotation.
@ti.kernel
def fill_steady_past(hist: ti.types.ndarray(dtype=vec6, ndim=1), state: ti.types.ndarray(dtype=vec3, ndim=2),
                     flyer: ti.types.ndarray(dtype=flyer_vec, ndim=1), form: ti.types.ndarray(dtype=ti.f64, ndim=2),
                     length: ti.i32):
    steady_past(hist, state, flyer, form, length, 1)


@ti.kernel
def fill_steady_past_in_lanes(hist: ti.types.ndarray(dtype=lane_f64, ndim=1),
                              state: ti.types.ndarray(dtype=vec3, ndim=2),
                              flyer: ti.types.ndarray(dtype=flyer_vec, ndim=1),
                              form: ti.types.ndarray(dtype=ti.f64, ndim=2), length: ti.i32):
    steady_past(hist, state, flyer, form, length, LANES)


# Off the CPU, small runs in a Python loop spent most of their time making device
# arrays (Taichi records a Python traceback for each): the arrays of the last run of at
# most POOL_BYTES are kept and handed to the next run of the same shapes, which
# overwrites every element.  A run takes its arrays out of the pool, so runs in
# two threads never share one; a re-initialised Taichi starts from an empty pool.
POOL_BYTES = 64 * 2**20
_pool: dict = {"generation": None, "free": {}}
_pool_lock = threading.Lock()


class _HostArray(np.ndarray):
    """A NumPy array that the kernels read and write in place, on the CPU.

    Taichi passes a NumPy array to a kernel by its address on the CPU, so the
    run's arrays live in NumPy there: no upload or download launches (a call
    on 16 formations spent about 5 ms in 30 of them).  The three methods of a
    device array make both kinds serve the same code.
    """

    def to_numpy(self) -> np.ndarray:
        return np.array(self)       # a plain copy

    def from_numpy(self, values) -> None:
        self[...] = values


_NUMPY_TYPES = {ti.f64: np.float64, ti.i32: np.int32, ti.u64: np.uint64}


class _Allocation:
    """The arrays of one run: NumPy on the CPU; elsewhere device arrays, from the pool where the shape matches."""

    def __init__(self):
        self.taken = []      # (key, array, bytes)

    def empty(self, dtype, shape, device=False):
        """``device``: a device array even on the CPU, for an argument whose annotation leaves the
        element type open (NumPy's trailing axis could be a vector or a dimension)."""
        if backend.current_arch() == "cpu" and not device:
            vector = getattr(dtype, "n", 0)
            scalar = _NUMPY_TYPES[getattr(dtype, "dtype", dtype) if vector else dtype]
            return np.zeros(tuple(shape) + ((vector,) if vector else ()), dtype=scalar).view(_HostArray)
        key = (id(dtype), tuple(shape))
        with _pool_lock:
            same = _pool["generation"] == backend.generation()
            free = _pool["free"].get(key) if same else None
            arr = free.pop() if free else None
        if arr is None:
            arr = ti.ndarray(dtype, shape=shape)
        size = (4 if getattr(dtype, "dtype", dtype) == ti.i32 else 8) * getattr(dtype, "n", 1)
        self.taken.append((key, arr, size * int(np.prod(shape))))
        return arr

    def filled(self, dtype, values, vector_length=0, device=False):
        """An array holding ``values`` (the last axis is the vector for vector dtypes)."""
        arr = self.empty(dtype, values.shape[:-1] if vector_length else values.shape, device)
        arr.from_numpy(np.ascontiguousarray(values))
        return arr

    def give_back(self):
        """Make these arrays the pool, if they are small enough to keep."""
        if not self.taken or sum(size for _, _, size in self.taken) > POOL_BYTES:
            return
        free: dict = {}
        for key, arr, _ in self.taken:
            free.setdefault(key, []).append(arr)
        with _pool_lock:
            _pool["generation"] = backend.generation()
            _pool["free"] = free


def _device_arrays(problem: Problem, physics: Physics, alloc: _Allocation, knot_lanes: int = 1) -> KernelArrays:
    """The kernel's arrays for ``problem``: initial state, steady past, empty event and output tables.

    ``knot_lanes``: the layout (history.Past) of the knots and the other per-flyer
    arrays the stepping writes, LANES for the lockstep kernel.
    """
    e, n, length = problem.n_formations, problem.n_flyers, problem.history_length
    state_np = np.stack([problem.x0, problem.u0, problem.theta0], axis=-1)
    state = alloc.filled(vec3, state_np, 3)
    columns = len(FLYER_COLUMNS)
    flyer = alloc.filled(flyer_vec, problem.flyer.reshape(e * n, columns), columns)   # flat, rows as history.flyer_row
    form = alloc.filled(ti.f64, problem.form)
    forcing = alloc.filled(ti.f64, problem.forcing)
    seed = alloc.filled(ti.u64, np.ascontiguousarray(problem.seed, dtype=np.uint64))
    # A Gust's held force per flyer and forcing term, 0 until its t_on (stepper.held_gust), in the
    # knots' layout; a placeholder without a Gust.
    held = np.zeros((e, n * problem.forcing.shape[1]) if problem.gusty else (1, 1))
    if knot_lanes == 1:
        gusts = alloc.filled(ti.f64, held.reshape(-1))
    else:
        gusts = alloc.filled(lane_f64, in_lanes(held), LANES)
    control = alloc.filled(ti.f64, problem.control)
    if knot_lanes == 1:
        hist = alloc.empty(vec6, (e * n * length,))   # flat: see history.Past
    else:
        hist = alloc.empty(lane_f64, (-(-e // LANES) * n * length * KNOT_SIZE,))
    (fill_steady_past if knot_lanes == 1 else fill_steady_past_in_lanes)(hist, state, flyer, form, length)
    # A recorded amplitude (the past: the prescribed one) only when a law varies
    # it; otherwise a placeholder the kernel never reads.
    if physics.varies_amplitude:
        amp_past = np.broadcast_to(problem.flyer[:, :, FLYER_COLUMNS["amplitude"], None], (e, n, length))
    else:
        amp_past = np.zeros((1, 1, 1))
    amp_hist = alloc.filled(ti.f64, amp_past)

    # Start each follower's root walk near its initial delay.
    delay_steps = np.zeros((e, n))
    if n > 1:
        gaps = problem.x0[:, :-1] - problem.x0[:, 1:]
        delay_steps[:, 1:] = gaps / problem.u0[:, 1:] / problem.form[:, [FORMATION_COLUMNS["dt"]]]
    guess = np.clip(length - 2 - np.ceil(delay_steps), 0, length - 2).astype(np.int32)
    uncertified = np.full((e, n), -1, dtype=np.int32)
    slopes_np = np.zeros((e, n, SCHEMES[problem.method].slopes_kept))     # past accelerations kept
    if knot_lanes == 1:
        # Flat, (E N,): rows as in history.flyer_row.
        root_interval = alloc.filled(ti.i32, guess.reshape(-1))
        last_uncertified = alloc.filled(ti.i32, uncertified.reshape(-1))
        slopes_type = vec6 if slopes_np.shape[-1] == vec6.n else vec3
        # (The scalar kernel's annotation leaves the vector's length to the scheme.)
        slopes = alloc.filled(slopes_type, slopes_np.reshape(e * n, -1), slopes_type.n, device=True)
    else:
        # In lanes, as the knots (history.flyer_entries).
        root_interval = alloc.filled(lane_i32, in_lanes(guess), LANES)
        last_uncertified = alloc.filled(lane_i32, in_lanes(uncertified), LANES)
        slopes = alloc.filled(lane_f64, in_lanes(slopes_in_ring(slopes_np, 0)), LANES)
    status_np = np.zeros((e, 4), dtype=np.int32)
    status_np[:, STATUS_COLUMNS.index("n_alive")] = n
    status = alloc.filled(ti.i32, status_np)
    event_time = alloc.filled(ti.f64, np.full(e, np.nan))
    flyer_kind = alloc.filled(ti.i32, np.full((e, n), STATUS_OK, dtype=np.int32))
    flyer_time = alloc.filled(ti.f64, np.full((e, n), np.nan))
    sep_since = alloc.filled(ti.f64, np.full((e, n), NOT_PENDING))

    n_saves = problem.n_steps // problem.save_stride + 1 if problem.save_stride else 1
    saves_np = np.full((e, n_saves, n, 2), np.nan)
    if problem.save_stride:
        saves_np[:, 0, :, 0] = problem.x0
        saves_np[:, 0, :, 1] = problem.u0
    saves = alloc.filled(ti.f64, saves_np)
    n_windows = problem.n_steps // problem.stats_stride if problem.stats_stride else 0
    stats_acc = alloc.filled(ti.f64, np.zeros((e, n, N_ACC)))
    stats_out = alloc.filled(ti.f64, np.full((e, max(n_windows, 1), n, len(STATS_NAMES)), np.nan))

    score_np = np.zeros((e, len(SCORE_COLUMNS)))
    score_np[:, SC_MAX] = -np.inf
    score_np[:, SC_LEVEL] = problem.score[:, 0]
    score_np[:, SC_STABLE] = problem.score[:, 1]
    score = alloc.filled(ti.f64, score_np)

    return KernelArrays(
        state=state, hist=hist, amp_hist=amp_hist, root_interval=root_interval, last_uncertified=last_uncertified,
        slopes=slopes, form=form, flyer=flyer, forcing=forcing, seed=seed, gusts=gusts, status=status,
        event_time=event_time,
        flyer_kind=flyer_kind, flyer_time=flyer_time, sep_since=sep_since, control=control, saves=saves,
        stats_acc=stats_acc, stats_out=stats_out, score=score, next_item=alloc.empty(ti.i32, (1,)))


# The lockstep kernel serves the runs it covers (flonon_ti.lockstep); False
# makes every run take the scalar kernel (the tests compare the two).
LOCKSTEP = True


def lockstep_applies(problem: Problem, physics: Physics) -> bool:
    """True when the lockstep kernel covers the run: the paper's laws, AB4 or ABM6, an open chain, no decay,
    and no forcing but one Gust term."""
    kinds = problem.forcing[..., 0]
    forcing_covered = not np.any(kinds != 0) or (kinds.shape[1] == 1 and np.all(kinds == KIND_GUST))
    return bool(LOCKSTEP and backend.current_arch() == "cpu" and type(physics) is Physics
                and SCHEMES[problem.method].lockstep and problem.geometry == "open" and not problem.stats_stride
                and problem.n_formations >= LANES and forcing_covered
                and not np.any(problem.form[:, FORMATION_COLUMNS["inv_tau"]] != 0.0))


def run(problem: Problem, physics: "Physics | None" = None, progress: bool = False,
        start: "State | None" = None, keep_state: bool = False) -> Result:
    """Advance ``problem`` to its end and return the :class:`Result`.

    ``start``: a :class:`~flonon_ti.state.State` of this problem (checked by the
    caller) to continue from its step; the result then covers the saves after
    it.  ``keep_state``: the result carries the final State as ``state``.
    """
    ensemble = DeviceEnsemble(problem, physics, start)
    ensemble.advance(ensemble.problem.n_steps, progress)
    result = ensemble.result()
    if keep_state:
        result.state = ensemble.capture()
    ensemble.close()
    return result


class DeviceEnsemble:
    """E formations held in the kernel's arrays between launches (NumPy's on the CPU, device arrays
    elsewhere): advanced piece by piece, copied onto each other in place, given new random streams.

    :func:`run` makes one and advances it to the problem's end.  A method that
    resamples the ensemble as it goes (``flonon_ti.rare.resampling``) advances
    it an interval at a time and copies formations between intervals
    (:meth:`copy_formations`): only the copied formations' arrays move, and
    nothing goes through the host but what it reads (:meth:`read`).
    """

    def __init__(self, problem: Problem, physics: "Physics | None" = None, start: "State | None" = None):
        backend.ensure_initialized()
        physics = DEFAULT_PHYSICS if physics is None else physics
        if start is not None and problem.n_formations != start.n_formations:
            problem = _take_rows(problem, np.zeros(start.n_formations, dtype=np.intp))
        if start is not None:
            # The streams are the state's: the result records its seeds.
            seeds = np.array(start.arrays["seed"], dtype=np.uint64)
            problem = dataclasses.replace(problem, seed=seeds, per_formation={**problem.per_formation, "seed": seeds})
        self.problem, self.physics = problem, physics
        e = problem.n_formations
        self._alloc = _Allocation()
        # The score (stop_at_score) and formations resuming at steps of their own are the scalar kernel's.
        together = start is None or np.all(start.steps == start.steps[0])
        plain = together and bool(np.all(np.isnan(problem.score[:, 0])))
        self._kernel = advance_lockstep if plain and lockstep_applies(problem, physics) else advance
        self.lanes = LANES if self._kernel is advance_lockstep else 1
        self.arrays = _device_arrays(problem, physics, self._alloc, self.lanes)
        self.first_step = 0
        if start is not None:
            self.first_step = int(start.steps.min())
            _restore(self.arrays, start, problem, self.lanes)
        self.step = self.first_step        # every launch so far ended here
        # Workers (stepper.advance): on the CPU one a thread, each taking items
        # (formations, or the lockstep kernel's groups) from a shared counter, so
        # every thread works while items remain; on a GPU one an item.
        n_items = items_of(e) if self._kernel is advance_lockstep else e
        on_cpu = backend.current_arch() == "cpu"
        self._n_workers = max(1, min(backend.thread_limit(), n_items)) if on_cpu else n_items
        self._worker_block = 1 if on_cpu else 0
        self._launched = False
        self._own_tables = False

    def _launch(self, first, steps):
        problem = self.problem
        # The lockstep kernel compiles its gust code only for a gusty run.
        variant = dict(gusty=problem.gusty) if self._kernel is advance_lockstep else {}
        self.arrays.next_item.fill(self._n_workers)
        self._kernel(**self.arrays._asdict(), first_step=first, n_steps=steps, save_stride=problem.save_stride,
                     stats_stride=problem.stats_stride, truncate=int(problem.truncate), n_workers=self._n_workers,
                     history_length=problem.history_length, method=METHODS[problem.method], physics=self.physics,
                     worker_block=self._worker_block, **variant)

    def advance(self, to_step: int, progress: bool = False) -> None:
        """Launch the kernel from the current step to ``to_step`` (at most the problem's end)."""
        problem = self.problem
        to_step = min(int(to_step), problem.n_steps)
        first = self.step
        if first >= to_step:
            return
        if not self._launched:
            # The first launch is one step: it is the one that may compile, so the
            # notice covers it and the bar's rate and ETA start after it.
            with _compile_notice(progress, (problem.method, id(self.physics), self._kernel)):
                self._launch(first, 1)
            self._launched = True
            first += 1
        lockstep = self._kernel is advance_lockstep
        per_launch = FLYER_STEPS_PER_LAUNCH * (LOCKSTEP_LAUNCH_FACTOR if lockstep else 1)
        chunk = max(1, min(problem.n_steps, per_launch // max(1, problem.n_formations * problem.n_flyers)))
        starts = list(range(first, to_step, chunk))
        lockstep_start = start_of(METHODS[problem.method])
        if lockstep and to_step > lockstep_start:
            # The start is scalar code: a launch of its own, so the next one runs in lockstep.
            starts = sorted({s for s in starts if s > lockstep_start}
                            | {first} | ({lockstep_start} if lockstep_start > first else set()))
        starts = [s for s in starts if s < to_step]
        bar = _progress_bar(problem, progress, to_step - self.step, first - self.step)
        for begin, end in zip(starts, starts[1:] + [to_step]):
            self._launch(begin, end - begin)
            if bar is not None:
                bar.update(end - begin)
        if bar is not None:
            bar.close()
        self.step = to_step

    def read(self, name: str) -> np.ndarray:
        """One of the formations-first arrays (``state``, ``status``, ``event_time``, ...) as NumPy, or
        ``gusts``: each formation's held gust forces, (E, N x terms), from either layout."""
        e = self.problem.n_formations
        if name == "gusts" and self.problem.gusty:
            return _formations_first(self.arrays.gusts, e, self.lanes, (e, -1))
        if name not in _FORMATIONS_FIRST:
            raise ValueError(f"name={name!r} is not allowed: one of {', '.join(_FORMATIONS_FIRST)}"
                             + (", gusts" if self.problem.gusty else ""))
        return getattr(self.arrays, name).to_numpy()

    def reseed(self, seeds) -> None:
        """New random streams from the current step on (``State.reseed`` for formations on the device)."""
        seeds = np.array(seeds, dtype=np.uint64)    # a copy: later copies of formations change it in place
        if seeds.shape != (self.problem.n_formations,):
            raise ValueError(f"seeds of shape {seeds.shape} is not allowed: ({self.problem.n_formations},)")
        self.arrays.seed.from_numpy(seeds)
        self.problem = dataclasses.replace(self.problem, seed=seeds,
                                           per_formation={**self.problem.per_formation, "seed": seeds})

    def copy_formations(self, into, source) -> None:
        """Make formation ``into[k]`` a copy of formation ``source[k]``, for every k, in place.

        No formation may be both copied and overwritten: ``into`` holds distinct formations, none in
        ``source``.  The saves and window statistics are the run's outputs, not its state: an ensemble
        that saves or keeps windows is not copied.
        """
        problem = self.problem
        into = np.ascontiguousarray(into, dtype=np.int32)
        source = np.ascontiguousarray(source, dtype=np.int32)
        e = problem.n_formations
        if into.shape != source.shape or into.ndim != 1 or (into.size and (
                min(into.min(), source.min()) < 0 or max(into.max(), source.max()) >= e)):
            raise ValueError(f"into and source are not allowed: two equal-length 1-D arrays of formations in [0, {e})")
        if np.unique(into).size != into.size or np.intersect1d(into, source).size:
            raise ValueError("into is not allowed: distinct formations, none of them a source")
        if problem.save_stride or problem.stats_stride:
            raise ValueError("copy_formations is not allowed on an ensemble that saves trajectories or windows")
        if not into.size:
            return
        a = self.arrays
        per_flyer = ["hist", "root_interval", "last_uncertified", "slopes"] + (["gusts"] if problem.gusty else [])
        in_lanes_layout = set(per_flyer) if self.lanes != 1 else set()
        names = per_flyer + ["flyer", "seed", "event_time", "state", "status", "flyer_kind", "flyer_time",
                             "sep_since", "score", "form", "control", "stats_acc", "forcing"]
        if self.physics.varies_amplitude:
            names.append("amp_hist")
        for name in names:
            arr = getattr(a, name)
            host = arr if isinstance(arr, np.ndarray) else arr.to_numpy()
            if name in in_lanes_layout:
                # Formation f is lane f % LANES of its group's rows (history.in_lanes).
                _copy_lanes(host.reshape(-(-e // LANES), -1, LANES), into, source)
            else:
                _copy_rows(host.reshape(e, -1), into, source)
            if not isinstance(arr, np.ndarray):
                arr.from_numpy(host)
        if not self._own_tables:
            # The tables become this ensemble's own, so that later copies change them in place.
            self.problem = _take_rows(problem, np.arange(e))
            self._own_tables = True
        _copy_table_rows(self.problem, into, source)

    def result(self) -> Result:
        """The formations now, as :func:`run` returns them (saves and windows after the start)."""
        problem, arrays = self.problem, self.arrays
        n_windows = problem.n_steps // problem.stats_stride if problem.stats_stride else 0
        result = _gather(problem, *(getattr(arrays, name).to_numpy() for name in GATHERED), n_windows,
                         self.first_step)
        tracked = ~np.isnan(problem.score[:, 0])
        result.max_score = np.where(tracked, arrays.score.to_numpy()[:, SC_MAX], np.nan)
        return result

    def capture(self) -> State:
        """The formations now, as a :class:`State`."""
        return _capture(self.arrays, self.problem, self.physics, self.lanes, step=self.step)

    def close(self) -> None:
        """Give the device arrays back to the pool."""
        self._alloc.give_back()


# The arrays with formations first (E, ...) on either layout: what DeviceEnsemble.read offers.
_FORMATIONS_FIRST = ("state", "status", "event_time", "flyer_kind", "flyer_time", "sep_since", "stats_acc", "seed",
                     "score", "form", "control", "forcing")


@ti.kernel
def _copy_rows(arr: ti.types.ndarray(ndim=2), into: ti.types.ndarray(dtype=ti.i32, ndim=1),
               source: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    """Row into[k] := row source[k] of a formations-first array, flattened to (E, entries)."""
    for k in range(into.shape[0]):
        i, s = into[k], source[k]
        for c in range(arr.shape[1]):
            arr[i, c] = arr[s, c]


@ti.kernel
def _copy_lanes(arr: ti.types.ndarray(ndim=3), into: ti.types.ndarray(dtype=ti.i32, ndim=1),
                source: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    """The same in the lockstep layout, (groups, rows, LANES)."""
    for k in range(into.shape[0]):
        gi, li, gs, ls = into[k] // LANES, into[k] % LANES, source[k] // LANES, source[k] % LANES
        for r in range(arr.shape[1]):
            arr[gi, r, li] = arr[gs, r, ls]


# A Problem's fields with formations first (besides ``per_formation``'s tables).
_PER_FORMATION_FIELDS = ("form", "flyer", "forcing", "control", "x0", "u0", "theta0", "time_scale", "length_scale",
                         "seed", "score")


def _take_rows(problem: Problem, rows: np.ndarray) -> Problem:
    """``problem``'s formations ``rows`` (a one-formation problem repeated, or an ensemble's copies)."""
    e0 = problem.n_formations
    take = lambda a: a[rows] if isinstance(a, np.ndarray) and a.ndim and a.shape[0] == e0 else a  # noqa: E731
    fields = {name: take(getattr(problem, name)) for name in _PER_FORMATION_FIELDS}
    return dataclasses.replace(problem, n_formations=len(rows),
                               per_formation={k: take(v) for k, v in problem.per_formation.items()}, **fields)


def _copy_table_rows(problem: Problem, into, source) -> None:
    """Formations ``into`` of ``problem``'s per-formation tables made copies of ``source``, in place."""
    e = problem.n_formations
    tables = [getattr(problem, name) for name in _PER_FORMATION_FIELDS]
    for table in tables + list(problem.per_formation.values()):
        if isinstance(table, np.ndarray) and table.ndim and table.shape[0] == e:
            table[into] = table[source]


def _restore(arrays: KernelArrays, state: State, problem: Problem, lanes: int) -> None:
    """Overwrite the fresh arrays with ``state``'s, in the kernel's layout (history.in_lanes for lanes)."""
    e, n = problem.n_formations, problem.n_flyers
    a = state.arrays

    def put(device, values, flat_shape):
        if lanes == 1:
            device.from_numpy(np.ascontiguousarray(values.reshape(flat_shape)))
        else:
            device.from_numpy(in_lanes(values))

    put(arrays.hist, a["hist"], (-1, KNOT_SIZE))
    put(arrays.root_interval, a["root_interval"].astype(np.int32), (-1,))
    put(arrays.last_uncertified, a["last_uncertified"].astype(np.int32), (-1,))
    if lanes == 1:
        arrays.slopes.from_numpy(np.ascontiguousarray(a["slopes"].reshape(e * n, -1)))
    else:
        arrays.slopes.from_numpy(in_lanes(slopes_in_ring(a["slopes"], state.step)))
    if "gusts" in a:
        put(arrays.gusts, a["gusts"], (-1,))
    if "amp_hist" in a:
        arrays.amp_hist.from_numpy(np.ascontiguousarray(a["amp_hist"]))
    status, event_time = a["status"].copy(), a["event_time"].copy()
    # A formation stopped at a level goes on from it: running again, no event.
    stopped = status[:, 0] == STATUS_STOPPED
    status[stopped, 0] = STATUS_OK
    status[stopped, 1] = 0
    status[stopped, 3] = 0
    event_time[stopped] = np.nan
    arrays.status.from_numpy(status)
    arrays.event_time.from_numpy(event_time)
    for name in ("state", "flyer_kind", "flyer_time", "sep_since", "stats_acc", "seed"):
        getattr(arrays, name).from_numpy(np.ascontiguousarray(a[name]))
    score = arrays.score.to_numpy()
    score[:, SC_MAX] = a["score"][:, SC_MAX]
    score[:, SC_RESUME] = a["score"][:, SC_RESUME]
    arrays.score.from_numpy(score)
    if problem.save_stride:
        # The save at each formation's own step, as the run that reached it wrote it: live flyers of running
        # formations.
        saves = arrays.saves.to_numpy()
        saves[:, 0] = np.nan
        live = (status[:, 3] == 0)[:, None] & (np.arange(n)[None, :] < status[:, 2][:, None])
        for f, step in enumerate(state.steps):
            if step % problem.save_stride == 0:
                saves[f, step // problem.save_stride] = np.where(live[f, :, None], a["state"][f, :, :2], np.nan)
        arrays.saves.from_numpy(saves)


def initial_state(problem: Problem, physics: "Physics | None" = None) -> State:
    """The formations of ``problem`` at t = 0 (steady past), as a :class:`State`, without a launch."""
    backend.ensure_initialized()
    physics = DEFAULT_PHYSICS if physics is None else physics
    alloc = _Allocation()
    state = _capture(_device_arrays(problem, physics, alloc, 1), problem, physics, 1, step=0)
    alloc.give_back()
    return state


def _formations_first(device, e: int, lanes: int, shape) -> np.ndarray:
    """A per-flyer device array as NumPy, formation by formation (the lanes layout undone)."""
    values = device.to_numpy()
    return (values if lanes == 1 else by_formation(values, e)).reshape(shape)


def _capture(arrays: KernelArrays, problem: Problem, physics: Physics, lanes: int, step=None) -> State:
    """The arrays after the last launch (at ``step``, default the problem's end) as a :class:`State`."""
    step = problem.n_steps if step is None else step
    e, n, length = problem.n_formations, problem.n_flyers, problem.history_length

    def get(device, shape):
        return _formations_first(device, e, lanes, shape)

    depth = SCHEMES[problem.method].slopes_kept
    out = {"hist": get(arrays.hist, (e, n, length, KNOT_SIZE)),
           "root_interval": get(arrays.root_interval, (e, n)),
           "last_uncertified": get(arrays.last_uncertified, (e, n))}
    if lanes == 1:
        out["slopes"] = arrays.slopes.to_numpy().reshape(e, n, depth)
    else:
        out["slopes"] = slopes_from_ring(get(arrays.slopes, (e, n, -1)), step, depth)
    if problem.gusty:
        out["gusts"] = get(arrays.gusts, (e, -1))
    if physics.varies_amplitude:
        out["amp_hist"] = arrays.amp_hist.to_numpy()
    for name in ("state", "status", "event_time", "flyer_kind", "flyer_time", "sep_since", "stats_acc", "seed",
                 "score"):
        out[name] = getattr(arrays, name).to_numpy()
    # Every formation not stopped at a level is at the launches' end.
    out["score"][out["status"][:, 0] != STATUS_STOPPED, SC_RESUME] = step
    settings = dict(n_flyers=n, history_length=length, method=problem.method, geometry=problem.geometry,
                    truncate=bool(problem.truncate), units=problem.units, dt=float(problem.dt),
                    physics=_physics_name(physics))
    tables = {name: np.array(getattr(problem, name), copy=True) for name in FINGERPRINT}
    return State(step=step, arrays=out, problem=tables, settings=settings)


COMPILE_NOTICE = "compiling the kernel (first run of this configuration; cached for later runs)"
# A launch of one step from Taichi's offline cache returns in well under this.
COMPILE_NOTICE_AFTER_S = 1.0
_noticed: set = set()


@contextlib.contextmanager
def _compile_notice(progress, key):
    """Say once on stderr that the kernel compiles, when the launch inside is still busy after a second.

    Taichi compiles in the launch and says nothing; a frozen bar looks like a
    hang.  Nothing is printed for a kernel already compiled or loaded.
    """
    if not progress or key in _noticed:
        yield
        return

    def say():
        _noticed.add(key)
        print(COMPILE_NOTICE, file=sys.stderr, flush=True)

    timer = threading.Timer(COMPILE_NOTICE_AFTER_S, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


def _progress_bar(problem, progress, total, done):
    if not progress:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=done, unit="step",
                desc=f"{problem.n_formations} formations", unit_scale=True, leave=False)


def _gather(problem, state, status, event_time, flyer_kind, flyer_time, saves, stats_out, n_windows,
            first_step=0) -> Result:
    """Convert device outputs to the call's units (saves and windows after ``first_step``, a continuation's start)."""
    n = problem.n_flyers
    if problem.save_stride and first_step:
        first_slot = -(-first_step // problem.save_stride)
        saves = saves[:, first_slot:]
    else:
        first_slot = 0
    first_window = first_step // problem.stats_stride if problem.stats_stride else 0
    length_scale = problem.length_scale[:, None, None]
    speed_scale = problem.speed_scale[:, None, None]
    if problem.save_stride:
        t = (first_slot + np.arange(saves.shape[1])) * problem.save_stride * problem.dt
        x, u = saves[..., 0], saves[..., 1]
    else:
        # Only the last state reached (the state at the event for frozen formations).
        t = np.array([problem.n_steps * problem.dt])
        x, u = state[:, None, :, 0].copy(), state[:, None, :, 1].copy()
        dropped = np.arange(n)[None, :] >= status[:, 2][:, None]
        x[dropped[:, None, :]] = np.nan
        u[dropped[:, None, :]] = np.nan
    stats, t_stats = {}, np.zeros(0)
    if n_windows:
        t_stats = np.arange(first_window + 1, n_windows + 1) * problem.stats_stride * problem.dt
        for i, name in enumerate(STATS_NAMES):
            scale = speed_scale if name.startswith("U") else 1.0
            stats[name] = stats_out[:, first_window:, :, i] * scale
    params = dict(problem.per_formation)
    params["leader_frequency"] = 1.0 / problem.time_scale
    params["leader_amplitude"] = problem.length_scale.copy()
    names = np.array(STATUS_NAMES)
    return Result(
        t=t, X=x * length_scale, U=u * speed_scale,
        status=names[status[:, 0]],
        event_time=event_time * problem.time_scale,
        event_flyer=status[:, 1].astype(np.int64),
        n_alive=np.sum(flyer_kind == STATUS_OK, axis=1).astype(np.int64),
        flyer_status=names[flyer_kind],
        flyer_event_time=flyer_time * problem.time_scale[:, None],
        units=problem.units, geometry=problem.geometry, stats=stats, t_stats=t_stats,
        parameters=params, config=config_text(problem.config),
    )
