"""HDF5 files of results and sweeps, readable with plain h5py, written crash-safely.

Layout (one file per run or sweep; E formations, N flyers; an experiment
file of ``flonon reproduce`` holds Results as groups in this same layout,
each group with attrs kind "result", units, geometry, n_flyers, config)::

    /                     attrs: package ("flonon_ti"), version, format_version,
                          created (UTC, ISO 8601), kind ("result" or "sweep"),
                          units, geometry, time_unit, length_unit, speed_unit,
                          n_formations, n_flyers, config (the call's keywords
                          as JSON), config_toml (the config file's text, when
                          written by the command line), physics (JSON naming
                          the config's Physics class: spec, path or module,
                          arguments, the file's SHA-256; only when one is
                          named), code_sha256 (the package code that
                          wrote it), layout (this text)
    /t                    (nt,) save times
    /X, /U                (E, nt, N) positions and speeds
    /status               (E,) first event (ASCII: ok, collision, separation,
                          stall, diverged, history_exceeded; empty for a
                          formation not computed)
    /failed, /invalid     (E,) 1 where status is a physical failure (collision,
                          separation, stall), 1 where it is invalid (diverged,
                          history_exceeded: never an outcome); else 0
    /event_time, /event_flyer, /n_alive   (E,)
    /flyer_status, /flyer_event_time      (E, N) what ended each flyer, and when
    /stats/t              (nw,) end time of each statistics window
    /stats/<name>         (E, nw, N) window statistics (S_mean ... U_max)
    /parameters/<name>    per-formation inputs after broadcasting, (E,) or (E, N)
    /sweep                only in sweep files; attrs: n_chunks, chunk_size,
                          repeats, seed (-1: none), grid_keys, grid_shape (JSON),
                          random (JSON), fingerprint
    /sweep/axes/<key>     the grid's values of each swept key, (n_key,) or (n_key, m)
    /sweep/point, /sweep/repeat   (E,) flat grid point (C order, first key
                          slowest) and repeat number of each formation
    /sweep/grid/<key>, /sweep/random/<key>   (E,) or (E, m) per-formation values
    /sweep/chunk_start    (n_chunks + 1,) formation boundaries of the chunks
    /sweep/done           (n_chunks,) 1 where the chunk's results are in the file
    /sweep/chunk_pid, chunk_rss_bytes, chunk_snode_trees, chunk_seconds
                          per-chunk diagnostics of the worker that computed it

Every dataset carries CF ``units`` ("1": a pure number; none on strings) and
``long_name`` attributes, and HDF5 dimension scales name its axes (the same
names in every group: formation, time, flyer, bond, window; in /sweep chunk
and chunk_boundary; in /sweep/axes each grid key, whose values are its
coordinate variable); ``t`` and ``stats/t`` are named as coordinates of the
data (``coordinates`` attribute), so xarray (``engine="h5netcdf"``) and netCDF
tools read the file as it is.  Strings are variable-length UTF-8.  Every
other dataset is Fletcher-32 checksummed (HDF5 cannot checksum variable-length
data); per-formation datasets are chunked along
the formation axis and compressed (gzip + shuffle); floats missing for any
reason are NaN.

Crash safety.  HDF5 without SWMR is not safe against SIGKILL: the library
caches metadata (chunk indices, heaps, the superblock's end-of-file) and may
write any of it at any moment, so a process killed mid-write can leave a file
that no longer opens, including the parts written long before.  Therefore no
file is ever modified in place:

* every file is written under a temporary name in its final folder
  (``NAME.tmp-PID``), flushed, fsync'ed and renamed; a rename is atomic, so
  a name either holds a complete file or nothing;
* a sweep journals each finished chunk as its own small file in a sidecar
  folder ``OUT.h5.parts/`` (:class:`Journal`), next to ``plan.json``, the
  sweep's fingerprint; a chunk file's presence is its "done" flag;
* when every chunk is in, the single writer merges them into ``OUT.h5``
  (again through a temporary name) and removes the sidecar folder.

A sweep killed at any moment thus loses at most the chunks in flight; a file
named ``OUT.h5`` is always complete.  Every writer of ``OUT.h5`` holds its
lock ``OUT.h5.lock`` (``flock``, released by the kernel when its holder
dies, even by SIGKILL): two writers never share an output.  The journal and
the lock live in :mod:`flonon_ti.journal`.

Reading (:func:`load`) verifies every dataset it returns (Fletcher-32), checks
the shapes against each other and refuses external or virtual storage; any
malformed file is one ``ValueError`` naming the file and the dataset.  Every
file records ``code_sha256`` (:func:`code_fingerprint`), the package code
that wrote it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import functools
import hashlib
import json
import os
import re
import shutil

import h5py
import numpy as np

from .result import Result

__all__ = ["write_result", "load", "UNIT_NAMES", "EnsembleWriter", "open_flonon_file", "FORMAT_VERSION",
           "read_strings", "variable_attrs", "code_fingerprint", "verify_datasets", "atomic_text",
           "attach_dimension_scales", "ResultGroupWriter", "write_result_group", "root_attrs",
           "result_groups", "write_array"]

FORMAT_VERSION = 3          # 3: dimension scales, CF units and long_name, UTF-8 strings, Fletcher-32
UNIT_NAMES = {
    "dimensionless": {"time": "leader flapping periods", "length": "leader amplitudes A",
                      "speed": "A f", "frequency": "leader frequencies f"},
    "cgs": {"time": "s", "length": "cm", "speed": "cm/s", "frequency": "Hz"},
}
WAVELENGTHS = "upstream wavelengths U/f"
# name -> (description, unit kind or literal unit, dims after the formation axis)
DESCRIPTIONS = {
    "t": ("save times", "time", "time"),
    "X": ("positions X_n (flyer 1 leads); NaN after a formation's event or a flyer's drop", "length",
          "formation, time, flyer"),
    "U": ("speeds U_n", "speed", "formation, time, flyer"),
    "status": ("first event: ok, collision, separation, stall, diverged, history_exceeded "
               "(empty: not computed)", "", "formation"),
    "flyer_status": ("what ended each flyer: ok (flying at the end) or the event's kind", "",
                     "formation, flyer"),
    "flyer_event_time": ("time of the event that ended each flyer, NaN if none", "time", "formation, flyer"),
    "failed": ("1 where the formation ended by a physical failure (collision, separation, stall)", "",
               "formation"),
    "invalid": ("1 where the formation ended diverged or history_exceeded (not an outcome: "
                "excluded from failure fractions)", "", "formation"),
    "event_time": ("time of the first event, NaN if none", "time", "formation"),
    "event_flyer": ("1-based flyer of the first event, 0 if none, -1 if not computed", "", "formation"),
    "n_alive": ("flyers whose flyer_status is ok at the end (-1: not computed)", "", "formation"),
    "stats/t": ("end time of each statistics window", "time", "window"),
    "S": ("window statistic of the spacing S_n = g_n f_{n-1} / U_{n-1}", WAVELENGTHS,
          "formation, window, flyer"),
    "Ustat": ("window statistic of the speed U_n", "speed", "formation, window, flyer"),
}
PARAMETERS = {
    "m_star": ("mass number M* = M / (rho c^2 s)", ""), "re_f": ("flapping Reynolds number", ""),
    "a_star": ("amplitude over chord A / c", ""), "c_t": ("thrust coefficient", ""),
    "c_d": ("drag coefficient", ""), "tau": ("wake decay time", "time"),
    "amplitude_ratio": ("A_n / A_1", ""), "frequency_ratio": ("f_n / f_1", ""),
    "mass_ratio": ("M_n / M_1", ""), "phase": ("flapping phase", "rad"),
    "speed": ("initial speed U0", "speed"), "spacing": ("initial spacing S0 per bond", WAVELENGTHS),
    "length": ("cyclic domain's circumference (0: open)", "length"),
    "collision_spacing": ("collision threshold on S", WAVELENGTHS),
    "separation_spacing": ("separation threshold on S", WAVELENGTHS),
    "separation_dwell": ("time S must stay beyond the separation threshold", "time"),
    "leader_frequency": ("leader's flapping frequency", "frequency"),
    "leader_amplitude": ("leader's peak-to-peak amplitude", "length"),
}
_CHUNK_BYTES = 1 << 20          # target size of one HDF5 chunk
# gzip level 1: after the shuffle filter, trajectories compress as well as at
# level 4 (3.54 against 3.47 MB for 300 pairs x 10^4 saves) in two thirds of the time.
GZIP_LEVEL = 1
_CACHE_BYTES = 64 << 20         # chunk cache: partial HDF5 chunks stay in memory while merging
_FILL = {"f": np.nan, "i": -1, "u": 0, "S": b""}
STATUS_DTYPE = "S16"            # the longest kind, "history_exceeded"


# The layout block of this docstring, stored in every file so that it describes itself.
LAYOUT = (__doc__ or "").split("Crash safety.")[0].split("\n\n", 1)[-1].strip()


def _package_version() -> str:
    from .version import __version__
    return __version__


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the package's own code: every ``.py`` file of the ``flonon_ti`` folder, by name.

    Computed once per process.  Stored in every file (``code_sha256``) and in a
    sweep's journal, so that a sweep is never resumed, nor a chunk computed,
    by code other than the code that started it.  The subpackages
    (``continuum``, ``experiments``) compute nothing a sweep stores and are
    left out, so a checkout and an install of the same code agree.
    """
    folder = os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    for name in sorted(os.listdir(folder)):
        if name.endswith(".py"):
            with open(os.path.join(folder, name), "rb") as f:
                data = f.read()
            digest.update(f"{name}\0{len(data)}\0".encode())
            digest.update(data)
    return digest.hexdigest()


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat()


def _unit(kind, units):
    return UNIT_NAMES[units].get(kind, kind)


def _describe(name, units):
    """(description, unit, dims) of a dataset path such as "stats/S_min"."""
    if name.startswith("stats/") and name != "stats/t":
        stat = name.split("/", 1)[1]
        key = "S" if stat.startswith("S_") else "Ustat"
        text, unit, dims = DESCRIPTIONS[key]
        return f"{text}: {stat.split('_', 1)[1]}", _unit(unit, units), dims
    if name.startswith(("parameters/", "sweep/axes/", "sweep/grid/", "sweep/random/")):
        pname = name.rsplit("/", 1)[1]
        text, unit = PARAMETERS.get(pname, ("input parameter", ""))
        return text, _unit(unit, units), "formation[, flyer or bond]"
    text, unit, dims = DESCRIPTIONS.get(name, ("", "", ""))
    return text, _unit(unit, units), dims


def _fsync(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_text(path, text):
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)



# ----------------------------------------------------------------- dimension names (netCDF, xarray)

# netCDF-4's mark of a dimension scale that is not a variable (h5netcdf and
# netCDF-C read it so): a dimension with no coordinate values of its own.
NOT_A_VARIABLE = "This is a netCDF dimension but not a netCDF variable."
# Where a dimension's scale lives: the root, unless named here.
_DIMENSION_GROUP = {"chunk": "sweep", "chunk_boundary": "sweep"}
_SWEEP_DIMS = {"point": ("formation",), "repeat": ("formation",), "chunk_start": ("chunk_boundary",)}
_BOND_KEYS = ("spacing",)


def _second_axis(key):
    return "bond" if key in _BOND_KEYS else "flyer"


def _dims_of(name, shape, described, n_flyers=None):
    """Dimension names of dataset ``name`` of ``shape`` (its described dims, else by group and shape)."""
    group, _, key = name.rpartition("/")
    if group == "sweep":
        dims = _SWEEP_DIMS.get(key, ("chunk",))
    elif group == "sweep/axes":
        dims = (key,) if len(shape) == 1 else (f"{key}_index", _second_axis(key))
    elif group in ("sweep/grid", "sweep/random", "parameters"):
        dims = ("formation", _second_axis(key))
    elif described and "[" not in described:
        dims = tuple("time" if d == "save" else d for d in described.split(", "))
    else:
        guess = {n_flyers: "flyer", None if n_flyers is None else n_flyers - 1: "bond"}
        dims = ("formation",) + tuple(guess.get(m, f"{key}_axis{i}") for i, m in enumerate(shape[1:], 1))
    return tuple(dims[: len(shape)])


def _cf_attrs(text, unit, dtype) -> dict:
    """CF attributes: ``long_name`` and ``units`` ("1" for a pure number; none on strings)."""
    attrs = {"long_name": text or ""}
    if np.dtype(dtype).kind in "fiubc":
        attrs["units"] = unit or "1"
    return attrs


def variable_attrs(name: str, units: str, dtype="f8") -> dict:
    """The ``long_name`` and ``units`` a dataset ``name`` gets in a file of ``units`` (also for xarray)."""
    text, unit, _ = _describe(name, units)
    return _cf_attrs(text, unit, dtype)


def _small_chunks(shape) -> dict:
    # Fletcher-32 needs a chunked layout; an empty axis needs room to grow for one.
    if 0 in shape:
        return {"chunks": tuple(max(1, m) for m in shape), "maxshape": (None,) * len(shape)}
    return {"chunks": tuple(shape) if shape else None}


def _as_stored(value):
    """Text as Python str objects (written as UTF-8); anything else as it is."""
    value = np.asarray(value)
    if value.dtype.kind == "S":
        return np.char.decode(value, "utf-8").astype(object)
    if value.dtype.kind == "U":
        return value.astype(object)
    return value


def read_strings(ds, rows=slice(None)) -> np.ndarray:
    """A string dataset (UTF-8 or, in older files, ASCII) as a numpy str array."""
    return np.asarray(ds.asstr()[rows], dtype=str)


def write_array(group, name, data, units="", long_name="", compress=None):
    """One array with CF ``units`` and ``long_name``; Fletcher-32 unless HDF5 cannot; strings as UTF-8.

    ``compress`` (gzip + shuffle) defaults to numeric arrays of more than 256
    values.  Scalars cannot be chunked, so HDF5 cannot checksum them either.
    """
    data = _as_stored(data)
    text = data.dtype.kind == "O"
    kwargs = {}
    if text:
        kwargs["dtype"] = h5py.string_dtype("utf-8")
    if data.ndim:
        big = data.size > 256 and 0 not in data.shape
        kwargs.update({"chunks": True} if big else _small_chunks(data.shape))
        kwargs["fletcher32"] = not text
        if (big and not text) if compress is None else compress:
            kwargs.update(compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True)
    ds = group.create_dataset(name, data=data, **kwargs)
    for key, value in _cf_attrs(long_name, units, ds.dtype if not text else "O").items():
        ds.attrs[key] = value
    return ds


def attach_dimension_scales(f, dims: dict) -> None:
    """Name every dataset's axes with HDF5 dimension scales, the same names in every group.

    ``dims`` maps dataset paths to their dimension names.  A 1-D dataset whose
    name is its dimension's (a grid axis) becomes that dimension's scale, its
    coordinate variable; other dimensions get a scale of their own.
    """
    sizes = {}
    for name, names in dims.items():
        for d, m in zip(names, f[name].shape):
            if sizes.setdefault(d, m) != m:
                raise ValueError(f"dimension {d!r} has length {sizes[d]} and {m} ({name})")
    scales = {}
    for name, names in dims.items():
        if len(names) == 1 and name.rpartition("/")[2] == names[0]:
            f[name].make_scale(names[0])
            scales[names[0]] = f[name]
    for d, m in sizes.items():
        if d not in scales:
            group = "sweep/axes" if d.endswith("_index") else _DIMENSION_GROUP.get(d)
            path = f"{group}/{d}" if group else d
            if path in f and f[path].is_scale and f[path].shape == (m,):
                scales[d] = f[path]          # the group's scale already exists (written earlier)
                continue
            ds = f.create_dataset(path, shape=(m,), dtype="f4", fletcher32=True, **_small_chunks((m,)))
            ds.make_scale(f"{NOT_A_VARIABLE}{m:10d}")
            scales[d] = ds
    for name, names in dims.items():
        ds = f[name]
        if ds in scales.values():
            continue
        for axis, d in enumerate(names):
            ds.dims[axis].attach_scale(scales[d])
            ds.dims[axis].label = d
        if ("time" in names or "window" in names) and ds.name.rpartition("/")[2] != "t" and "t" in ds.parent:
            ds.attrs["coordinates"] = "t"          # the group's own t (/t, or /stats/t in /stats)


# ----------------------------------------------------------------- writing

class ResultGroupWriter:
    """Write the datasets of one Result (``n_formations`` rows) into an open h5py group.

    The group gets the file root's layout (``t``, ``X``, ..., ``stats/``,
    ``parameters/``) and attributes (units, geometry, n_flyers, config);
    :meth:`attach` names the axes with dimension scales kept in the group.
    :class:`EnsembleWriter` is this writer at the root of a new file.
    """

    def __init__(self, group, n_formations: int, rows: int | None = None, compress: bool = True):
        self.root = group
        self.n_formations = int(n_formations)
        self.rows = rows
        self.compress = compress
        self._units = None
        self._handles = {}
        self._n_flyers = None
        self._dims = {}          # dataset path -> dimension names, attached as scales on commit
        self.root.attrs["n_formations"] = self.n_formations

    # -- datasets
    def _dataset(self, name, shape, dtype, per_formation=True):
        dtype = np.dtype(dtype)
        kwargs = {"fletcher32": bool(shape)}          # every dataset checksummed (a scalar cannot be)
        if per_formation and 0 not in shape:
            row_bytes = max(1, int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize)
            rows = max(1, min(shape[0], self.rows or shape[0], _CHUNK_BYTES // row_bytes))
            kwargs["chunks"] = (rows,) + tuple(shape[1:])
            if self.compress:
                kwargs.update(compression="gzip", compression_opts=GZIP_LEVEL, shuffle=True)
        else:
            kwargs.update(_small_chunks(shape))
        fill = _FILL.get(dtype.kind)
        if dtype.kind in "SU":
            # Variable-length UTF-8; HDF5 cannot checksum variable-length data.
            dtype, fill = h5py.string_dtype("utf-8"), None
            kwargs["fletcher32"] = False
        if fill is not None:
            kwargs["fillvalue"] = fill
        ds = self.root.create_dataset(name, shape=shape, dtype=dtype, **kwargs)
        # Keep the handle: HDF5's chunk cache lives with it, and reopening the
        # dataset for every slice would recompress its partial chunk each time.
        self._handles[name] = ds
        text, unit, dims = _describe(name, self._units)
        self._dims[name] = _dims_of(name, shape, dims, self._n_flyers)
        for key, value in _cf_attrs(text, unit, dtype).items():
            ds.attrs[key] = value
        return ds

    def _create(self, result: Result):
        e = self.n_formations
        self._units = result.units
        a = self.root.attrs
        a["units"] = result.units
        a["geometry"] = result.geometry
        for kind in ("time", "length", "speed"):
            a[f"{kind}_unit"] = UNIT_NAMES[result.units][kind]
        a["n_flyers"] = result.n_flyers
        if "config" not in a:
            a["config"] = result.config
        self._n_flyers = result.n_flyers
        self._t = np.asarray(result.t).copy()
        self._dataset("t", result.t.shape, "f8", per_formation=False)[...] = result.t
        self._dataset("stats/t", np.shape(result.t_stats), "f8", per_formation=False)[...] = result.t_stats
        for name, value in self._rows(result):
            self._dataset(name, (e,) + value.shape[1:], value.dtype)
        self.root.require_group("parameters")

    @staticmethod
    def _rows(result: Result):
        """(dataset name, (E_slice, ...) array) of everything stored per formation."""
        yield "X", np.asarray(result.X, dtype="f8")
        yield "U", np.asarray(result.U, dtype="f8")
        yield "status", np.asarray(result.status).astype(STATUS_DTYPE)
        yield "failed", np.asarray(result.failed, dtype="u1")
        yield "invalid", np.asarray(result.invalid, dtype="u1")
        yield "event_time", np.asarray(result.event_time, dtype="f8")
        yield "event_flyer", np.asarray(result.event_flyer, dtype="i8")
        yield "n_alive", np.asarray(result.n_alive, dtype="i8")
        yield "flyer_status", np.asarray(result.flyer_status).astype(STATUS_DTYPE)
        yield "flyer_event_time", np.asarray(result.flyer_event_time, dtype="f8")
        for name, value in result.stats.items():
            yield f"stats/{name}", np.asarray(value, dtype="f8")
        for name, value in result.parameters.items():
            value = np.asarray(value)
            yield f"parameters/{name}", value.astype("f8") if value.dtype.kind in "fiub" else value

    def write(self, start: int, result: Result) -> None:
        """Store ``result`` (a slice of E_slice formations) in rows ``start:start + E_slice``."""
        if self._units is None:
            self._create(result)
        elif not np.array_equal(self._t, result.t):
            raise ValueError("results of one ensemble must share their save times")
        stop = start + result.n_formations
        if start < 0 or stop > self.n_formations:
            raise ValueError(f"rows {start}:{stop} fall outside the ensemble of {self.n_formations}")
        for name, value in self._rows(result):
            if name not in self._handles:
                raise ValueError(f"dataset {name!r} is not in the ensemble's first result")
            self._handles[name][start:stop] = _as_stored(value)

    def add_group(self, name: str, attrs: dict, arrays: dict) -> None:
        """A group of plain arrays and attributes (e.g. ``/sweep``)."""
        group = self.root.require_group(name)
        for key, value in attrs.items():
            group.attrs[key] = value
        for key, value in arrays.items():
            value = np.asarray(value)
            per_formation = value.ndim >= 1 and value.shape[0] == self.n_formations
            ds = self._dataset(f"{name}/{key}", value.shape, value.dtype, per_formation=per_formation)
            ds[...] = _as_stored(value)

    def attach(self) -> None:
        """Name every axis with the group's dimension scales (once, after the last write)."""
        attach_dimension_scales(self.root, self._dims)
        self._handles.clear()


class EnsembleWriter(ResultGroupWriter):
    """Write one file of ``n_formations`` formations, slice by slice, atomically.

    Datasets of the full ensemble size are created (NaN-filled) from the first
    slice's shapes; :meth:`write` fills rows ``start:start + E_slice``.  The
    file appears under ``path`` only on :meth:`commit`; use it as a context
    manager to commit on success and discard the temporary file otherwise.

    Parameters
    ----------
    path : final file name.
    n_formations : E, rows of every per-formation dataset.
    attrs : extra root attributes (e.g. ``config_toml``, ``kind``).
    rows : HDF5 chunk rows along the formation axis (default: ~1 MiB chunks);
        aligning them with a sweep's chunk size avoids partial HDF5 chunks.
    compress : gzip + shuffle (off for short-lived journal files).
    """

    def __init__(self, path, n_formations: int, attrs: dict | None = None, rows: int | None = None,
                 compress: bool = True):
        self.path = os.fspath(path)
        self.tmp = f"{self.path}.tmp-{os.getpid()}"
        try:
            self.file = h5py.File(self.tmp, "w", rdcc_nbytes=_CACHE_BYTES, rdcc_w0=1.0)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.remove(self.tmp)
            raise
        super().__init__(self.file, n_formations, rows=rows, compress=compress)
        root_attrs(self.file, "result")
        self.file.attrs["layout"] = LAYOUT
        for key, value in (attrs or {}).items():
            self.file.attrs[key] = value

    def commit(self) -> None:
        """Attach the dimension scales; close, fsync and rename the temporary file to ``path``."""
        self.attach()
        self.file.close()
        _fsync(self.tmp)
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        """Close and delete the temporary file."""
        with contextlib.suppress(Exception):
            self.file.close()
        with contextlib.suppress(FileNotFoundError):
            os.remove(self.tmp)

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            try:
                self.commit()
            except BaseException:
                self.abort()          # a failed close or rename (disk full) leaves no temporary file
                raise
        else:
            self.abort()
        return False


def root_attrs(f, kind: str) -> None:
    """The self-description every file the package writes starts with (kind: result, sweep, experiment)."""
    a = f.attrs
    a["package"] = "flonon_ti"
    a["version"] = _package_version()
    a["code_sha256"] = code_fingerprint()
    a["format_version"] = FORMAT_VERSION
    a["created"] = _now()
    a["kind"] = kind


def write_result_group(group, result: Result, *, trajectories: bool = True, attrs: dict | None = None) -> None:
    """Store ``result`` in an open h5py ``group`` in the layout a result file has at its root.

    ``trajectories=False`` keeps events, statistics and parameters and stores
    ``t``, ``X``, ``U`` with no saves (shapes (0,) and (E, 0, N)), so the
    group still reads as a Result.
    """
    if not trajectories:
        result = dataclasses.replace(result, t=np.zeros(0), X=np.zeros((result.n_formations, 0, result.n_flyers)),
                                     U=np.zeros((result.n_formations, 0, result.n_flyers)))
    writer = ResultGroupWriter(group, result.n_formations)
    writer.write(0, result)
    group.attrs["kind"] = "result"
    for key, value in (attrs or {}).items():
        group.attrs[key] = value
    writer.attach()


def write_result(result: Result, path, attrs: dict | None = None, overwrite: bool = True) -> None:
    """Write ``result`` to ``path`` atomically (temporary file, fsync, rename).

    The output's lock is held while writing (see :mod:`flonon_ti.journal`):
    :class:`~flonon_ti.journal.LockedError` while another writer (``flonon run``,
    ``flonon sweep``) has it.  With ``overwrite=False`` an existing file is a
    ``FileExistsError``.  A missing folder, or a write that fails (disk full),
    is one :class:`~flonon_ti.journal.OutputError` line; nothing partial is left.
    """
    from .journal import OutputLock, check_output, clean_output_temporaries, write_failure
    path = os.fspath(path)
    check_output(path)                     # one line for a missing or unwritable folder
    with OutputLock(path):                 # never replaced under a sweep or run writing the same path
        if not overwrite and os.path.exists(path):
            raise FileExistsError(f"{path!r} exists; pass overwrite=True to replace it")
        clean_output_temporaries(path)     # what a killed writer of this output left behind
        try:
            with EnsembleWriter(path, result.n_formations, attrs=attrs) as writer:
                writer.write(0, result)
        except (OSError, RuntimeError) as exc:
            # h5py reports a full disk at flush or close as RuntimeError; the writer removed its file.
            raise write_failure(path, exc) from None


# ----------------------------------------------------------------- reading (every byte checked)

_REQUIRED_ATTRS = ("units", "geometry")
_PER_FORMATION = ("status", "event_time", "event_flyer", "n_alive")
_PER_FLYER = ("flyer_status", "flyer_event_time")
_STRINGS = ("status", "flyer_status")


def _bad(path, where, why):
    return ValueError(f"{path}: {where}: {why}")


def _storage_check(ds, path):
    """Refuse data stored outside the file (external raw files, virtual datasets)."""
    if ds.external:
        raise _bad(path, ds.name, "the data is stored in external files, which flonon_ti does not read")
    if ds.is_virtual:
        raise _bad(path, ds.name, "a virtual dataset (data in other files), which flonon_ti does not read")


def _where(g, name):
    """The absolute path of ``name`` in group ``g`` (for messages)."""
    return f"{g.name.rstrip('/')}/{name}"


def _read(f, name, path, rows=slice(None)):
    """Dataset ``name`` read in full (every Fletcher-32 checksum verified), or one ValueError naming it."""
    if name not in f or not isinstance(f[name], h5py.Dataset):
        raise _bad(path, _where(f, name), "missing")
    ds = f[name]
    _storage_check(ds, path)
    try:
        if name.rpartition("/")[2] in _STRINGS:
            if h5py.check_string_dtype(ds.dtype) is None and ds.dtype.kind != "S":
                raise _bad(path, ds.name, f"expected strings, found {ds.dtype}")
            return read_strings(ds, rows)
        if ds.dtype.kind not in "fiub":
            raise _bad(path, ds.name, f"expected numbers, found {ds.dtype}")
        return ds[rows] if ds.ndim else ds[()]
    except ValueError as exc:
        if str(exc).startswith(path):
            raise
        raise _bad(path, ds.name, f"cannot be read ({exc})") from None
    except (OSError, RuntimeError, KeyError, UnicodeDecodeError) as exc:
        raise _bad(path, ds.name, f"cannot be read: checksum or storage error ({' '.join(str(exc).split())})") \
            from None


def verify_datasets(f, path) -> None:
    """Read every dataset of an open file block by block (checksums verified, memory bounded)."""
    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset):
            return
        _storage_check(obj, path)
        if obj.size == 0:
            return
        try:
            if obj.chunks is None or obj.ndim == 0:
                obj[()]
            else:
                for block in obj.iter_chunks():
                    obj[block]
        except (OSError, RuntimeError, ValueError, UnicodeDecodeError) as exc:
            raise _bad(path, obj.name, f"cannot be read: checksum or storage error "
                                       f"({' '.join(str(exc).split())})") from None
    f.visititems(visit)


def _expect(path, name, shape, wanted, against):
    if tuple(shape) != tuple(wanted):
        raise _bad(path, name, f"shape {tuple(shape)} does not fit {against} (expected {tuple(wanted)})")


def check_layout(g, path) -> None:
    """The Result layout of file or group ``g``: attributes and shapes agree (no data read)."""
    w = functools.partial(_where, g)
    if g.name == "/" and "package" not in g.attrs:
        raise _bad(path, "attribute 'package'", "missing")
    for key in _REQUIRED_ATTRS:
        if key not in g.attrs:
            raise _bad(path, f"attribute {key!r}" + ("" if g.name == "/" else f" of {g.name}"), "missing")
    if str(g.attrs["units"]) not in UNIT_NAMES:
        raise _bad(path, f"attribute 'units' of {g.name}", f"{g.attrs['units']!r} is not one of {sorted(UNIT_NAMES)}")
    for name in ("t", "X", "U", "stats/t") + _PER_FORMATION + _PER_FLYER:
        if name not in g or not isinstance(g[name], h5py.Dataset):
            raise _bad(path, w(name), "missing")
    x = g["X"].shape
    if len(x) != 3:
        raise _bad(path, w("X"), f"shape {x}: expected (formations, saves, flyers)")
    e, nt, n = x
    _expect(path, w("t"), g["t"].shape, (nt,), "X's saves")
    _expect(path, w("U"), g["U"].shape, x, "X")
    for name in _PER_FORMATION:
        _expect(path, w(name), g[name].shape, (e,), "X's formations")
    for name in _PER_FLYER:
        _expect(path, w(name), g[name].shape, (e, n), "X's formations and flyers")
    nw = g["stats/t"].shape[0] if g["stats/t"].ndim == 1 else -1
    _expect(path, w("stats/t"), g["stats/t"].shape, (max(nw, 0),), "a list of window times")
    for name in g["stats"]:
        if name != "t":
            _expect(path, w(f"stats/{name}"), g["stats"][name].shape, (e, nw, n), "X and stats/t")
    for name in g.get("parameters", {}):
        shape = g["parameters"][name].shape
        if not shape or shape[0] != e:
            raise _bad(path, w(f"parameters/{name}"), f"shape {shape} does not have X's {e} formations first")


def _check_outcomes(g, path, result, rows) -> None:
    """Every status is a known kind; stored ``failed``/``invalid`` must be what ``status`` says."""
    from .outcomes import NAMES
    known = set(NAMES) | {""}              # "": a formation not computed (a sweep's missing chunk)
    for name in ("status", "flyer_status"):
        unknown = sorted(set(np.unique(getattr(result, name)).tolist()) - known)
        if unknown:
            raise _bad(path, _where(g, name), f"holds {unknown[0]!r}, not one of the known kinds "
                                              f"{', '.join(NAMES)} (a damaged file)")
    for name in ("failed", "invalid"):
        if name not in g:
            continue                  # an older file: derived from status
        stored = _read(g, name, path, rows)
        if np.shape(stored) != np.shape(result.status):
            raise _bad(path, _where(g, name), f"shape {np.shape(stored)} does not fit status")
        if not np.array_equal(np.asarray(stored) != 0, getattr(result, name)):
            raise _bad(path, _where(g, name), "disagrees with status (a damaged file)")


def _result_from(g, path, rows=slice(None)) -> Result:
    check_layout(g, path)
    stats = {name: _read(g, f"stats/{name}", path, rows) for name in g["stats"] if name != "t"}
    result = Result(
        t=_read(g, "t", path), X=_read(g, "X", path, rows), U=_read(g, "U", path, rows),
        status=_read(g, "status", path, rows),
        event_time=_read(g, "event_time", path, rows), event_flyer=_read(g, "event_flyer", path, rows),
        n_alive=_read(g, "n_alive", path, rows), units=str(g.attrs["units"]), geometry=str(g.attrs["geometry"]),
        flyer_status=_read(g, "flyer_status", path, rows),
        flyer_event_time=_read(g, "flyer_event_time", path, rows),
        stats=stats, t_stats=_read(g, "stats/t", path),
        parameters={name: _read(g, f"parameters/{name}", path, rows) for name in g.get("parameters", {})},
        config=str(g.attrs.get("config", "")),
    )
    _check_outcomes(g, path, result, rows)
    return result


def result_groups(f) -> list[str]:
    """Paths (no leading slash) of the groups that hold a Result (``kind`` = "result"), in file order."""
    found = []
    f.visititems(lambda name, obj: found.append(name)
                 if isinstance(obj, h5py.Group) and obj.attrs.get("kind") == "result" else None)
    return found


def pick_result_group(f, path, group=None) -> str:
    """The Result group of an experiment file to read: ``group``, or the only one there is."""
    names = result_groups(f)
    if group is None:
        if len(names) == 1:
            return names[0]
        if not names:
            raise ValueError(f"{path}: an experiment file with no Result groups")
        raise ValueError(f"{path}: holds {len(names)} Results; name one with group=: {', '.join(names)}")
    group = str(group).strip("/")
    if group not in names:
        raise ValueError(f"{path}: no Result group {group!r}; its Result groups: {', '.join(names) or 'none'}")
    return group


def open_flonon_file(path) -> h5py.File:
    """Open ``path`` read-only as a file this package wrote, or raise one line saying why not.

    Raises FileNotFoundError for a missing path and ValueError for a file that
    is not HDF5 or has no ``package="flonon_ti"`` attribute.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: not an HDF5 file ({' '.join(str(exc).split())})") from None
    if f.attrs.get("package") != "flonon_ti":
        f.close()
        raise ValueError(f"{path}: not a flonon_ti file (no package='flonon_ti' attribute)")
    return f


def load(path, group: str | None = None) -> Result:
    """Read a result, sweep or experiment file back into a :class:`Result` (all formations).

    An experiment file (``flonon reproduce``) holds named Results as groups:
    with one, it is returned; with several, name it with ``group`` (e.g.
    ``"ensemble"`` or ``"dc/result"``).  Every dataset read is checked
    (Fletcher-32 where stored), shapes are checked against each other and
    external storage is refused.

    Raises
    ------
    ValueError
        One line naming the file and the dataset or attribute, for any
        malformed, corrupted or foreign file, or naming the Result groups
        when ``group`` is missing or unknown.
    FileNotFoundError
        If ``path`` does not exist.
    """
    path = os.fspath(path)
    with open_flonon_file(path) as f:
        if f.attrs.get("kind") == "experiment":
            return _result_from(f[pick_result_group(f, path, group)], path)
        if group not in (None, "", "/"):
            raise ValueError(f"{path}: a {f.attrs.get('kind', 'result')} file holds one Result at its root; "
                             f"it has no group {group!r}")
        return _result_from(f, path)


code_fingerprint()      # at import: the fingerprint of the code this process actually loaded
