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
    /status               (E,) first event, as the code of its kind (uint8:
                          the index in flonon_ti.outcomes.NAMES: 0 ok,
                          1 collision, 2 separation, 3 stall, 4 diverged,
                          5 history_exceeded, 6 stopped (stop_at_score);
                          255 not computed), named by
                          the CF attributes flag_values and flag_meanings
    /failed, /invalid     (E,) 1 where status is a physical failure (collision,
                          separation, stall), 1 where it is invalid (diverged,
                          history_exceeded: never an outcome); else 0
    /event_time, /event_flyer, /n_alive   (E,)
    /flyer_status, /flyer_event_time      (E, N) what ended each flyer (codes as
                          status), and when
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
tools read the file as it is.  Every dataset but a scalar is Fletcher-32
checksummed; per-formation datasets are chunked along the formation axis and
compressed (gzip + shuffle); floats missing for any reason are NaN.  Every
group (the root included) carries attrs_sha256, the SHA-256 of a canonical
form of its attributes, its datasets' attributes and the names of its
members, so that no attribute, dataset or group changes unnoticed.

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

Reading (:func:`read`, behind ``fl.load``, ``flonon info`` and ``flonon
plot``) verifies every dataset it returns (Fletcher-32), every group's
attribute digest, every outcome code against the known kinds, and the shapes
against each other (``parameters/*`` and ``/sweep/*`` included), and refuses
external or virtual storage; any malformed file is one ``ValueError`` naming
the file and the dataset, attribute or group.  Files of format 3 (flonon_ti
before the digest) are read with a one-line :class:`OlderFormatWarning`;
other formats are refused, naming the format.  Every file records ``code_sha256`` (:func:`code_fingerprint`), the package code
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

import h5py
import numpy as np

from . import outcomes
from .files import WRITE_ERRORS, LockedError, OutputError, atomic_text, fsync  # noqa: F401 (atomic_text)

__all__ = ["write_result", "UNIT_NAMES", "EnsembleWriter", "open_flonon_file", "FORMAT_VERSION",
           "read_strings", "variable_attrs", "code_fingerprint", "verify_datasets", "atomic_text",
           "attach_dimension_scales", "ResultGroupWriter", "write_result_group", "root_attrs",
           "result_groups", "write_array", "read_kinds", "encode_kinds", "decode_kinds", "seal", "read",
           "OlderFormatWarning", "check_sweep", "NOT_COMPUTED", "discard_file"]

# 3: dimension scales, CF units and long_name, UTF-8 strings, Fletcher-32;
# 4: outcome kinds as checksummed codes, every group's attributes under a digest.
FORMAT_VERSION = 4
READABLE_FORMATS = (3, 4)
DIGEST_ATTR = "attrs_sha256"
# The categorical datasets: code = index in outcomes.NAMES; NOT_COMPUTED for a sweep's missing formation.
CATEGORICAL = ("status", "flyer_status")
NOT_COMPUTED = 255
KIND_CODES = np.arange(len(outcomes.NAMES), dtype=np.uint8)
_FLAGS = {
    "status": (np.append(KIND_CODES, np.uint8(NOT_COMPUTED)), " ".join(outcomes.NAMES + ("not_computed",))),
    "failed": (np.array([0, 1], np.uint8), "not_failed failed"),
    "invalid": (np.array([0, 1], np.uint8), "valid invalid"),
}
_FLAGS["flyer_status"] = _FLAGS["status"]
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
    "status": ("first event (flag_meanings name the codes; not_computed: a formation not computed)", "",
               "formation"),
    "flyer_status": ("what ended each flyer: ok (flying at the end) or the event's kind (codes as status)",
                     "", "formation, flyer"),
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
STATUS_DTYPE = "S16"            # the longest kind, "history_exceeded" (format 3 stored strings)


class OlderFormatWarning(UserWarning):
    """A file of an older format that carries no attribute digest (read all the same)."""


def encode_kinds(names) -> np.ndarray:
    """Outcome names (str array, "" for not computed) as uint8 codes (the index in ``outcomes.NAMES``)."""
    names = np.asarray(names).astype(str)
    codes = np.full(names.shape, NOT_COMPUTED, np.uint8)
    for code, name in enumerate(outcomes.NAMES):
        codes[names == name] = code
    unknown = ~np.isin(names, outcomes.NAMES + ("",))
    if unknown.any():
        raise ValueError(f"status {names[unknown].flat[0]!r} is not one of the outcome kinds "
                         f"{', '.join(outcomes.NAMES)}")
    return codes


def decode_kinds(codes) -> np.ndarray:
    """uint8 codes as outcome names (str array; "" for not computed).  Unknown codes: ValueError."""
    codes = np.asarray(codes)
    table = np.array(outcomes.NAMES + ("",) * (NOT_COMPUTED + 1 - len(outcomes.NAMES)), dtype="<U16")
    known = np.isin(codes, _FLAGS["status"][0])
    if not known.all():
        raise ValueError(f"holds code {int(codes[~known].flat[0])}, not one of the known kinds "
                         f"({', '.join(f'{v} {m}' for v, m in zip(_FLAGS['status'][0], _FLAGS['status'][1].split()))})")
    return table[codes.astype(np.intp)]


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


_fsync = fsync


# ----------------------------------------------------------------- the attribute digest

# Attributes HDF5's dimension scales keep (object references, rewritten by
# attach_scale); the digest covers what they mean through the members' names.
_SCALE_ATTRS = ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME", "_Netcdf4Dimid", "_Netcdf4Coordinates")


def _canonical_value(value) -> bytes:
    if isinstance(value, bytes):
        return b"t" + value
    if isinstance(value, str):
        return b"t" + value.encode("utf-8", "surrogatepass")
    arr = np.asarray(value)
    if arr.dtype.kind in "OSU":
        items = [v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v) for v in arr.ravel().tolist()]
        return b"T" + json.dumps([list(arr.shape), items]).encode()
    return b"n" + arr.dtype.str.encode() + json.dumps(list(arr.shape)).encode() + arr.tobytes()


def _attrs_items(obj):
    for key in sorted(obj.attrs):
        if key in _SCALE_ATTRS or key == DIGEST_ATTR:
            continue
        yield key, obj.attrs[key]


def attrs_digest(group) -> str:
    """SHA-256 of group ``group``'s canonical attributes, its datasets' attributes and its members' names."""
    digest = hashlib.sha256()

    def put(*parts):
        for part in parts:
            part = part if isinstance(part, bytes) else str(part).encode("utf-8", "surrogatepass")
            digest.update(len(part).to_bytes(8, "little") + part)

    for key, value in _attrs_items(group):
        put("attr", key, _canonical_value(value))
    for name in sorted(group):
        obj = group.get(name, getlink=True)
        if not isinstance(obj, h5py.HardLink):
            put("link", name, type(obj).__name__)
            continue
        obj = group[name]
        put("member", name, "dataset" if isinstance(obj, h5py.Dataset) else "group")
        if isinstance(obj, h5py.Dataset):
            put("dtype", obj.dtype.str, "shape", json.dumps(list(obj.shape)))
            for key, value in _attrs_items(obj):
                put("attr", key, _canonical_value(value))
    return digest.hexdigest()


def seal(f) -> None:
    """Store every group's ``attrs_digest`` (the root included) as its ``attrs_sha256``.

    Called by every writer as the last step before closing a file; a file
    edited on purpose (with h5py) reads again only after ``seal`` of it.
    """
    groups = [f]
    f.visititems(lambda name, obj: groups.append(obj) if isinstance(obj, h5py.Group) else None)
    for g in groups:
        g.attrs[DIGEST_ATTR] = attrs_digest(g)


def check_digests(f, path) -> None:
    """Every group's stored digest matches its attributes (format 4); one ValueError naming the group."""
    groups = [f]
    f.visititems(lambda name, obj: groups.append(obj) if isinstance(obj, h5py.Group) else None)
    for g in groups:
        where = "root attributes" if g.name == "/" else f"group {g.name}"
        stored = g.attrs.get(DIGEST_ATTR)
        if stored is None:
            raise _bad(path, where, f"no {DIGEST_ATTR} (every group of a format-{FORMAT_VERSION} file has one: "
                                    "a damaged or edited file)")
        if str(stored) != attrs_digest(g):
            raise _bad(path, where, f"the attributes, datasets or members do not match the stored {DIGEST_ATTR} "
                                    "(a damaged or edited file)")


def file_format(f, path) -> int:
    """The file's ``format_version`` if this package reads it; else one ValueError naming the version that does."""
    raw = f.attrs.get("format_version")
    try:
        version = int(raw)
    except (TypeError, ValueError):
        raise _bad(path, "attribute 'format_version'", f"{raw!r} is not a format number") from None
    if version in READABLE_FORMATS:
        return version
    if version > FORMAT_VERSION:
        raise _bad(path, "attribute 'format_version'", f"format {version} is newer than this flonon_ti "
                   f"({_package_version()}) reads (formats {READABLE_FORMATS[0]}-{FORMAT_VERSION}): upgrade flonon_ti")
    raise _bad(path, "attribute 'format_version'", f"format {version} is older than this flonon_ti "
               f"({_package_version()}) reads (formats {READABLE_FORMATS[0]}-{FORMAT_VERSION}); read it with "
               f"the flonon_ti that wrote it ({f.attrs.get('version', 'unknown version')})")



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


def read_kinds(ds, rows=slice(None)) -> np.ndarray:
    """A ``status`` or ``flyer_status`` dataset as outcome names (str array; "" for not computed)."""
    return _read_kinds(ds, ds.file.filename, rows)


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
        leaf = name.rpartition("/")[2]
        if leaf in CATEGORICAL and per_formation:
            fill = NOT_COMPUTED                     # rows no chunk wrote: not computed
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
        if leaf in _FLAGS and per_formation:
            ds.attrs["flag_values"], ds.attrs["flag_meanings"] = _FLAGS[leaf]
        return ds

    def _create(self, result):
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
    def _rows(result):
        """(dataset name, (E_slice, ...) array) of everything stored per formation."""
        yield "X", np.asarray(result.X, dtype="f8")
        yield "U", np.asarray(result.U, dtype="f8")
        yield "status", encode_kinds(result.status)
        yield "failed", np.asarray(result.failed, dtype="u1")
        yield "invalid", np.asarray(result.invalid, dtype="u1")
        yield "event_time", np.asarray(result.event_time, dtype="f8")
        yield "event_flyer", np.asarray(result.event_flyer, dtype="i8")
        yield "n_alive", np.asarray(result.n_alive, dtype="i8")
        yield "flyer_status", encode_kinds(result.flyer_status)
        yield "flyer_event_time", np.asarray(result.flyer_event_time, dtype="f8")
        for name, value in result.stats.items():
            yield f"stats/{name}", np.asarray(value, dtype="f8")
        for name, value in result.parameters.items():
            value = np.asarray(value)
            # Integers (seeds: 64 bits) keep their type; a float64 would round them.
            yield f"parameters/{name}", value.astype("f8") if value.dtype.kind in "fb" else value

    def write(self, start: int, result) -> None:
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
            self._fd = self.file.id.get_vfd_handle()        # for discard_file after a failed write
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
        """Attach the dimension scales, seal the attributes; close, fsync and rename to ``path``."""
        # Flush while the datasets are open: a full disk is an exception here,
        # not an error that releasing a dataset would print and swallow.
        self.file.flush()
        self.attach()
        seal(self.file)
        self.file.flush()           # a full disk shows here, where the file can still be closed cleanly
        self.file.close()
        fsync(self.tmp)
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        """Close and delete the temporary file (quietly: HDF5 cannot flush to a full disk)."""
        discard_file(self.file, self._fd, self._handles)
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


def discard_file(f, fd=None, handles=None) -> None:
    """Close h5py file ``f`` whose writes fail (disk full) for good, without a word from HDF5.

    Closing flushes HDF5's caches; on a full disk that fails, and the library
    tries again whenever an object of the file is released (printing its
    error stack each time, and on some paths crashing the process).  So the
    file's descriptor ``fd`` (:meth:`h5py.h5f.FileID.get_vfd_handle`, taken
    when the file was opened) is first pointed at ``/dev/null``: the last
    writes succeed into nothing, every object closes, and the caller removes
    the temporary file.  ``handles`` (a dict of open datasets) is emptied
    only then, since releasing a dataset flushes its chunk cache.
    """
    try:
        if not f.id.valid:
            return
        if fd is None:
            fd = f.id.get_vfd_handle()
    except Exception:
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, int(fd))
    except OSError:
        pass
    finally:
        os.close(null)
    with _hdf5_errors_silenced():
        if handles is not None:
            handles.clear()
        with contextlib.suppress(Exception):
            f.close()


@contextlib.contextmanager
def _hdf5_errors_silenced():
    """HDF5's own error printing off in this thread (h5py's default, which h5py turns into exceptions).

    It is left off afterwards: turning it on again would make every later
    HDF5 error in the process print its stack besides raising.
    """
    from h5py import _errors
    silence = getattr(_errors, "silence_errors", None)
    if silence is not None:
        silence()
    yield


def root_attrs(f, kind: str) -> None:
    """The self-description every file the package writes starts with (kind: result, sweep, experiment)."""
    a = f.attrs
    a["package"] = "flonon_ti"
    a["version"] = _package_version()
    a["code_sha256"] = code_fingerprint()
    a["format_version"] = FORMAT_VERSION
    a["created"] = _now()
    a["kind"] = kind


def write_result_group(group, result, *, trajectories: bool = True, attrs: dict | None = None) -> None:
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


def write_result(result, path, attrs: dict | None = None, overwrite: bool = True) -> None:
    """Write ``result`` to ``path`` atomically (temporary file, fsync, rename).

    The output's lock is held while writing (see :mod:`flonon_ti.journal`):
    :class:`~flonon_ti.journal.LockedError` while another writer (``flonon run``,
    ``flonon sweep``) has it.  With ``overwrite=False`` an existing file is a
    ``FileExistsError``.  A missing folder, or a write that fails (disk full),
    is one :class:`~flonon_ti.journal.OutputError` line; nothing partial is left.
    """
    from .files import OutputLock, check_output, clean_output_temporaries, write_failure
    path = os.fspath(path)
    data = sum(np.asarray(v).nbytes for v in (result.X, result.U, *result.stats.values(), *result.parameters.values()))
    check_output(path, data)               # one line for a missing or unwritable folder, or too little room
    with OutputLock(path):                 # never replaced under a sweep or run writing the same path
        if not overwrite and os.path.exists(path):
            raise FileExistsError(f"{path!r} exists; pass overwrite=True to replace it")
        clean_output_temporaries(path)     # what a killed writer of this output left behind
        try:
            with EnsembleWriter(path, result.n_formations, attrs=attrs) as writer:
                writer.write(0, result)
        except (OutputError, LockedError):
            raise
        except WRITE_ERRORS as exc:
            # h5py reports a full disk at flush or close as RuntimeError; the writer removed its file.
            raise write_failure(path, exc) from None


# ----------------------------------------------------------------- reading (every byte checked)

_REQUIRED_ATTRS = ("units", "geometry")
# Format 4: what every root (and, first five, every Result group) must carry.
_GROUP_ATTRS = ("units", "geometry", "n_formations", "n_flyers", "config")
_ROOT_ATTRS = _GROUP_ATTRS + ("package", "version", "code_sha256", "format_version", "created", "kind",
                              "time_unit", "length_unit", "speed_unit", "layout")
_KINDS_OF_FILE = ("result", "sweep", "experiment")
_GEOMETRIES = ("open", "cyclic")
_PER_FORMATION = ("status", "event_time", "event_flyer", "n_alive")
_PER_FLYER = ("flyer_status", "flyer_event_time")
_STRINGS = ("status", "flyer_status")
# parameters/<name>: (E, N) for flyer arguments, (E, N - 1) for bonds, (E,) for the rest.
_FLYER_PARAMETERS = ("amplitude_ratio", "frequency_ratio", "mass_ratio", "phase", "mass", "amplitude", "frequency")
_BOND_PARAMETERS = ("spacing",)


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


def _format_of(g) -> int:
    try:
        return int(g.file.attrs.get("format_version", FORMAT_VERSION))
    except (TypeError, ValueError):
        return FORMAT_VERSION


def _read_kinds(ds, path, rows):
    """A categorical dataset as outcome names: uint8 codes (format 4) or strings (format 3)."""
    if _format_of(ds) >= 4:
        if ds.dtype != np.uint8:
            raise _bad(path, ds.name, f"expected outcome codes (uint8), found {ds.dtype}")
        try:
            return decode_kinds(ds[rows])
        except ValueError as exc:
            if str(exc).startswith("holds code"):
                raise _bad(path, ds.name, f"{exc} (a damaged file)") from None
            raise
    if h5py.check_string_dtype(ds.dtype) is None and ds.dtype.kind != "S":
        raise _bad(path, ds.name, f"expected strings, found {ds.dtype}")
    return read_strings(ds, rows)


def _read(f, name, path, rows=slice(None)):
    """Dataset ``name`` read in full (every Fletcher-32 checksum verified), or one ValueError naming it."""
    ds = f.get(name)
    if not isinstance(ds, h5py.Dataset):
        raise _bad(path, _where(f, name), "missing")
    _storage_check(ds, path)
    try:
        if name.rpartition("/")[2] in _STRINGS and name.count("/") == 0:
            return _read_kinds(ds, path, rows)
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


def _attr_where(g, key):
    return f"attribute {key!r}" + ("" if g.name == "/" else f" of {g.name}")


def _check_attrs(g, path, e, n) -> None:
    """The attributes a reader relies on: present, of known values, agreeing with the data's shapes."""
    fmt = _format_of(g)
    required = (_ROOT_ATTRS if g.name == "/" else _GROUP_ATTRS) if fmt >= 4 else _REQUIRED_ATTRS
    for key in required:
        if key not in g.attrs:
            raise _bad(path, _attr_where(g, key), "missing")
    units = str(g.attrs["units"])
    if units not in UNIT_NAMES:
        raise _bad(path, _attr_where(g, "units"), f"{g.attrs['units']!r} is not one of {sorted(UNIT_NAMES)}")
    geometry = str(g.attrs["geometry"])
    if geometry not in _GEOMETRIES:
        raise _bad(path, _attr_where(g, "geometry"), f"{geometry!r} is not one of {', '.join(_GEOMETRIES)}")
    if fmt < 4:
        return
    for key, size in (("n_formations", e), ("n_flyers", n)):
        value = g.attrs[key]
        if np.ndim(value) or np.asarray(value).dtype.kind not in "iu" or int(value) != size:
            raise _bad(path, _attr_where(g, key), f"{value!r} does not fit X's shape (expected {size})")
    text = str(g.attrs["config"])
    if text:                                  # "": a Result made by hand records no call
        try:
            json.loads(text)
        except ValueError:
            raise _bad(path, _attr_where(g, "config"), "not JSON") from None
    if g.name == "/":
        kind = str(g.attrs["kind"])
        if kind not in _KINDS_OF_FILE:
            raise _bad(path, _attr_where(g, "kind"), f"{kind!r} is not one of {', '.join(_KINDS_OF_FILE)}")
        for key in ("time", "length", "speed"):
            if str(g.attrs[f"{key}_unit"]) != UNIT_NAMES[units][key]:
                raise _bad(path, _attr_where(g, f"{key}_unit"),
                           f"{str(g.attrs[f'{key}_unit'])!r} is not the {units} unit {UNIT_NAMES[units][key]!r}")


def _parameter_shape(name, e, n):
    if name in _FLYER_PARAMETERS:
        return ((e, n),)
    if name in _BOND_PARAMETERS:
        return ((e, max(n - 1, 0)),)
    if name in PARAMETERS or name == "seed":
        return ((e,),)                     # a formation argument
    return ((e,), (e, n), (e, max(n - 1, 0)))


def check_layout(g, path) -> None:
    """The Result layout of file or group ``g``: attributes and shapes agree (no data read)."""
    w = functools.partial(_where, g)
    if g.name == "/" and "package" not in g.attrs:
        raise _bad(path, "attribute 'package'", "missing")
    for key in _REQUIRED_ATTRS:
        if key not in g.attrs:
            raise _bad(path, _attr_where(g, key), "missing")
    names = ("t", "X", "U", "stats/t") + _PER_FORMATION + _PER_FLYER
    if _format_of(g) >= 4:
        names += ("failed", "invalid")
    shapes = {}
    for name in names + tuple(k for k in ("failed", "invalid") if k not in names):
        ds = g.get(name)
        if not isinstance(ds, h5py.Dataset):
            if name in names:
                raise _bad(path, w(name), "missing")
            continue
        shapes[name] = ds.shape
    x = shapes["X"]
    if len(x) != 3:
        raise _bad(path, w("X"), f"shape {x}: expected (formations, saves, flyers)")
    e, nt, n = x
    _check_attrs(g, path, e, n)
    _expect(path, w("t"), shapes["t"], (nt,), "X's saves")
    _expect(path, w("U"), shapes["U"], x, "X")
    for name in _PER_FORMATION + tuple(k for k in ("failed", "invalid") if k in shapes):
        _expect(path, w(name), shapes[name], (e,), "X's formations")
    for name in _PER_FLYER:
        _expect(path, w(name), shapes[name], (e, n), "X's formations and flyers")
    nw = shapes["stats/t"][0] if len(shapes["stats/t"]) == 1 else -1
    _expect(path, w("stats/t"), shapes["stats/t"], (max(nw, 0),), "a list of window times")
    stats = g["stats"]
    names = [name for name in stats if name != "t" and not stats[name].is_scale]
    for name in names:
        _expect(path, w(f"stats/{name}"), stats[name].shape, (e, nw, n), "X and stats/t")
    if not names and nw > 0:
        raise _bad(path, w("stats/t"), f"{nw} window times but no window statistics")
    parameters = g.get("parameters", {})
    for name in parameters:
        shape = parameters[name].shape
        allowed = _parameter_shape(name, e, n)
        if tuple(shape) not in allowed:
            raise _bad(path, w(f"parameters/{name}"), f"shape {shape} does not fit X's {e} formations and "
                                                     f"{n} flyers (expected {' or '.join(map(str, allowed))})")


def _json_attr(g, key, path):
    if key not in g.attrs:
        raise _bad(path, _attr_where(g, key), "missing")
    try:
        return json.loads(str(g.attrs[key]))
    except ValueError:
        raise _bad(path, _attr_where(g, key), "not JSON") from None


def _int_attr(g, key, path, low):
    value = g.attrs.get(key)
    if value is None:
        raise _bad(path, _attr_where(g, key), "missing")
    if np.ndim(value) or np.asarray(value).dtype.kind not in "iu" or int(value) < low:
        raise _bad(path, _attr_where(g, key), f"{value!r} is not an integer >= {low}")
    return int(value)


def check_sweep(f, path, e, n) -> dict:
    """The ``/sweep`` group of a file of ``e`` formations and ``n`` flyers: attributes, shapes, values.

    Every dataset of the group is read (checksums verified).  Returns the
    grid keys, grid shape, repeats and axes for the reader.
    """
    s = f["sweep"]
    where = functools.partial(_where, s)
    keys, shape = _json_attr(s, "grid_keys", path), _json_attr(s, "grid_shape", path)
    if not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise _bad(path, _attr_where(s, "grid_keys"), f"{keys!r} is not a list of names")
    if not (isinstance(shape, list) and len(shape) == len(keys)
            and all(isinstance(m, int) and not isinstance(m, bool) and m >= 1 for m in shape)):
        raise _bad(path, _attr_where(s, "grid_shape"), f"{shape!r} does not give a length >= 1 for each of "
                                                       f"the {len(keys)} grid keys")
    random = _json_attr(s, "random", path)
    if not isinstance(random, dict):
        raise _bad(path, _attr_where(s, "random"), "not a JSON object of draws")
    repeats = _int_attr(s, "repeats", path, 1)
    n_chunks = _int_attr(s, "n_chunks", path, 1)
    chunk_size = _int_attr(s, "chunk_size", path, 1)
    if "seed" not in s.attrs:
        raise _bad(path, _attr_where(s, "seed"), "missing")
    points = int(np.prod(shape, dtype=np.int64)) if keys else 1
    if points * repeats != e:
        raise _bad(path, _attr_where(s, "grid_shape"), f"{shape} x {repeats} repeats is not the file's {e} formations")
    axes = {}
    for key, m in zip(keys, shape):
        name = f"axes/{key}"
        if name not in s:
            raise _bad(path, where(name), "missing")
        if s[name].ndim not in (1, 2) or s[name].shape[0] != m:
            raise _bad(path, where(name), f"shape {s[name].shape} does not fit grid_shape's {m} values")
        axes[key] = _read(s, name, path)
        if f"grid/{key}" in s and s[f"grid/{key}"].shape != (e,) + s[name].shape[1:]:
            _expect(path, where(f"grid/{key}"), s[f"grid/{key}"].shape, (e,) + s[name].shape[1:],
                    f"{e} formations and axes/{key}")
    for name in s.get("axes", {}):
        if name not in keys and not s["axes"][name].is_scale:
            raise _bad(path, where(f"axes/{name}"), "not one of the grid keys")
    for name in s.get("grid", {}):
        if name not in keys:
            raise _bad(path, where(f"grid/{name}"), "not one of the grid keys")
    for name in s.get("random", {}):
        if name not in random:
            raise _bad(path, where(f"random/{name}"), "not one of the draws of attribute 'random'")
        allowed = _parameter_shape(name, e, n) if "[" not in name else ((e,),)
        if tuple(s["random"][name].shape) not in allowed + ((e,),):
            raise _bad(path, where(f"random/{name}"), f"shape {s['random'][name].shape} does not fit "
                                                      f"{e} formations (expected {' or '.join(map(str, allowed))})")
    for name, wanted in (("point", (e,)), ("repeat", (e,)), ("chunk_start", (n_chunks + 1,)),
                         ("done", (n_chunks,)), ("chunk_pid", (n_chunks,)), ("chunk_rss_bytes", (n_chunks,)),
                         ("chunk_snode_trees", (n_chunks,)), ("chunk_seconds", (n_chunks,))):
        if name not in s:
            raise _bad(path, where(name), "missing")
        _expect(path, where(name), s[name].shape, wanted, f"the sweep's {e} formations in {n_chunks} chunks")
    point, repeat = _read(s, "point", path), _read(s, "repeat", path)
    index = np.arange(e)
    if not (np.array_equal(point, index // repeats) and np.array_equal(repeat, index % repeats)):
        raise _bad(path, where("point"), "point and repeat are not formation // repeats and % repeats")
    start = _read(s, "chunk_start", path)
    if start[0] != 0 or start[-1] != e or np.any(np.diff(start) <= 0) or np.any(np.diff(start) > chunk_size):
        raise _bad(path, where("chunk_start"), f"not increasing chunk boundaries from 0 to {e} "
                                               f"(chunks of at most {chunk_size})")
    done = _read(s, "done", path)
    if not np.isin(done, (0, 1)).all():
        raise _bad(path, where("done"), "holds values other than 0 and 1")
    verify_datasets(s, path)
    return {"keys": keys, "shape": shape, "repeats": repeats, "axes": axes, "point": point}


def _check_outcomes(g, path, fields, rows) -> None:
    """Every status is a known kind; stored ``failed``/``invalid`` must be what ``status`` says."""
    known = set(outcomes.NAMES) | {""}      # "": a formation not computed (a sweep's missing chunk)
    for name in ("status", "flyer_status"):
        unknown = sorted(set(np.unique(fields[name]).tolist()) - known)
        if unknown:
            raise _bad(path, _where(g, name), f"holds {unknown[0]!r}, not one of the known kinds "
                                              f"{', '.join(outcomes.NAMES)} (a damaged file)")
    # What the outcomes mean, row by row (formations not computed left out):
    # n_alive counts the flyers still "ok"; event_flyer is 0 exactly when status is "ok".
    status, flyers = np.asarray(fields["status"]), np.asarray(fields["flyer_status"])
    computed = status != ""
    alive = np.sum(flyers == "ok", axis=1) if flyers.ndim == 2 else np.zeros(status.shape, int)
    n_alive, event_flyer = np.asarray(fields["n_alive"]), np.asarray(fields["event_flyer"])
    bad = computed & (n_alive != alive)
    if bad.any():
        i = int(np.argmax(bad))
        raise _bad(path, _where(g, "n_alive"), f"formation {i}: {int(n_alive[i])} does not count the flyers "
                                               f"flyer_status holds as ok ({int(alive[i])}) (a damaged file)")
    n = flyers.shape[1] if flyers.ndim == 2 else 0
    bad = computed & ((event_flyer < 0) | (event_flyer > n) | ((status == "ok") != (event_flyer == 0)))
    if bad.any():
        i = int(np.argmax(bad))
        raise _bad(path, _where(g, "event_flyer"), f"formation {i}: {int(event_flyer[i])} does not fit status "
                                                   f"{status[i]!r} (0 exactly when ok, else 1..{n}) (a damaged file)")
    for name in ("failed", "invalid"):
        if name not in g:
            continue                  # a format-3 file: derived from status
        stored = _read(g, name, path, rows)
        if np.shape(stored) != np.shape(fields["status"]):
            raise _bad(path, _where(g, name), f"shape {np.shape(stored)} does not fit status")
        derived = (outcomes.is_failed if name == "failed" else outcomes.is_invalid)(fields["status"])
        if not np.array_equal(np.asarray(stored) != 0, derived):
            raise _bad(path, _where(g, name), "disagrees with status (a damaged file)")


def _fields_from(g, path, rows=slice(None)) -> dict:
    """The keyword arguments of :class:`~flonon_ti.result.Result` stored in group ``g``, every one checked."""
    check_layout(g, path)
    stats = {name: _read(g, f"stats/{name}", path, rows) for name in g["stats"] if name != "t"}
    fields = dict(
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
    _check_outcomes(g, path, fields, rows)
    return fields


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
    is not HDF5, has no ``package="flonon_ti"`` attribute or has a format
    this version does not read (the message names the version that does).
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path}: not an HDF5 file ({' '.join(str(exc).split())})") from None
    try:
        try:
            package = f.attrs.get("package")
        except (OSError, RuntimeError) as exc:
            raise _bad(path, "root attributes", f"cannot be read ({' '.join(str(exc).split())})") from None
        if package != "flonon_ti":
            raise ValueError(f"{path}: not a flonon_ti file (no package='flonon_ti' attribute)")
        file_format(f, path)
    except BaseException:
        f.close()
        raise
    return f


def older_format_note(path) -> str:
    """The one-line note a format-3 file gets (no attribute digest)."""
    return (f"{path}: format 3 (written before format {FORMAT_VERSION}) carries no attribute digest and stores "
            "outcomes as strings: its attributes are not verified")


def check_file(f, path) -> None:
    """What holds for the whole file: every group's digest (format 4), else the one-line note (a warning)."""
    if file_format(f, path) >= 4:
        check_digests(f, path)
    else:
        import warnings
        warnings.warn(older_format_note(path), OlderFormatWarning, stacklevel=3)


def _load(f, path, group):
    kind = f.attrs.get("kind")
    sweep = None
    if kind == "experiment":
        name = pick_result_group(f, path, group)
        result = _fields_from(f[name], path)
    else:
        if group not in (None, "", "/"):
            raise ValueError(f"{path}: a {kind or 'result'} file holds one Result at its root; "
                             f"it has no group {group!r}")
        name, result = "", _fields_from(f, path)
        if kind == "sweep" or "sweep" in f:
            if "sweep" not in f or not isinstance(f["sweep"], h5py.Group):
                raise _bad(path, "/sweep", "missing (the file's kind is sweep)")
            e, _, n = np.shape(result["X"])
            sweep = check_sweep(f, path, e, n)
    try:
        check_file(f, path)
    except (OSError, RuntimeError) as exc:
        raise _bad(path, "attributes", f"cannot be read ({' '.join(str(exc).split())})") from None
    return name, result, sweep


def read(path, group: str | None = None, every_dataset: bool = False):
    """The one validated reader of the package's files: ``(group name or "", fields, sweep)``.

    ``fields`` are the keyword arguments of :class:`~flonon_ti.result.Result`
    (:func:`flonon_ti.result.load` makes the Result), every one checked:
    Fletcher-32, outcome codes against the known kinds, shapes against each
    other (``parameters/*`` and ``/sweep/*`` too), every group's attribute
    digest; external storage refused.  ``sweep`` is the checked ``/sweep``
    summary (``check_sweep``) or None.  ``every_dataset`` reads every
    other dataset of the file too (``flonon info``, ``flonon plot``).  An
    experiment file with several Results and no ``group`` is checked group
    by group and gives ``(None, None, None)``.  A format-3 file (no digest)
    is read with an :class:`OlderFormatWarning`.

    Raises
    ------
    ValueError
        One line naming the file and the dataset, attribute or group.
    FileNotFoundError
        If ``path`` does not exist.
    """
    path = os.fspath(path)
    with open_flonon_file(path) as f:
        if every_dataset and f.attrs.get("kind") == "experiment" and group is None and len(result_groups(f)) != 1:
            for name in result_groups(f):
                _load(f, path, name)
            check_file(f, path)               # the digests, with or without Result groups
            found = (None, None, None)
        else:
            found = _load(f, path, group)
        if every_dataset:
            verify_datasets(f, path)
    return found


code_fingerprint()      # at import: the fingerprint of the code this process actually loaded
