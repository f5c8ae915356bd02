"""Shared pieces of the validation experiments (paper Sec. III, Figs. 3-11).

Constants
    The robophysical setups of the paper's Sec. III in cgs units: water
    (``rho = 1 g/cm^3``, ``mu = 0.01 g/(cm s)``), ``C_T = 1``, ``C_D = 10`` and
    the wake decay time ``tau = 0.5 s``.  Two foils:

    * the **baseline foil** (``BASELINE_*``, keywords ``BASELINE_CGS``): the one
      foil consistent with the paper's stated dimensionless baseline
      ``M* = 0.16``, ``Re_f = 1500``, ``A* = 0.375`` at ``f = 2.5 Hz`` (Secs. V.C
      and Fig. 11, "the baseline case used in experiments"):
      ``Re_f = rho A f c/mu`` with ``A = A* c`` gives
      ``c = sqrt(Re_f mu/(rho A* f)) = sqrt(1500 * 0.01/(0.375 * 2.5)) = 4.0 cm``
      and ``A = 1.5 cm`` (the paper's Fig. 11 caption states 1.5 cm; its Fig. 9
      caption quotes "A = 3 cm", twice that -- see ``experiments/PAPER.md``).
      Every cgs experiment at the baseline (Figs. 9, 11) uses it;
    * the **Ramananarivo foils** (``CHORD``, ``SPAN``, keywords ``CGS``): chord
      ``c = 3.8 cm`` (paper Sec. III.A) and planform ``c s = 29 cm^2`` (Fig. 6
      caption), for the experiments that reproduce those setups (Figs. 3-8);
      each says so in its parameter block.

    The span cancels from every dimensionless result (``M*`` is per ``c^2 s``,
    forces are per ``F0`` ``∝ c s``); the baseline foil keeps the planform
    ``29 cm^2`` (the paper gives no other).  The paper states one mass only,
    ``M* = 0.16``; experiments use it unless their docstring says otherwise.

Files
    Each experiment writes one HDF5 file through :func:`output_file`: root
    attributes name the package, version, creation time, experiment, figure,
    size (smoke, quick or full), units and the parameter block (JSON); groups hold
    the simulations (:func:`put_result`, each a Result in the layout of a
    result file, read by ``fl.load(path, group=...)``) and the derived arrays
    (:func:`put`), every dataset with CF ``units`` and ``long_name`` and its
    axes named by HDF5 dimension scales, so h5py, xarray and ``flonon info``
    read it as it is.  ``plot`` and ``headline`` read only that file.

Analysis
    Small NumPy helpers shared by several figures (clustering of spacings,
    runs of a boolean mask, period-averaged spacings).
"""

from __future__ import annotations

import contextlib
import json
import math
import os

import h5py
import numpy as np

__all__ = [
    "RHO", "MU", "CHORD", "SPAN", "C_T", "C_D", "TAU", "M_STAR_VALIDATION", "CGS",
    "BASELINE_M_STAR", "BASELINE_RE_F", "BASELINE_A_STAR", "BASELINE_FREQUENCY", "BASELINE_CHORD",
    "BASELINE_AMPLITUDE", "BASELINE_SPAN", "BASELINE_CGS",
    "mass_from_m_star", "m_star_from_mass", "output_file", "put", "put_result", "get",
    "read_group", "read_parameters", "described", "cluster", "true_runs", "figure", "save_figure",
    "COLORS", "parabolic_peak", "SIZES", "size_name", "size_index",
]

RHO = 1.0                 # g/cm^3, water
MU = 0.01                 # g/(cm s)
CHORD = 3.8               # cm (paper Sec. III.A)
SPAN = 29.0 / CHORD       # cm: planform area c s = 29 cm^2 (paper Fig. 6 caption)
C_T = 1.0
C_D = 10.0
TAU = 0.5                 # s, wake decay inferred in the experiments (paper Sec. II.A)
M_STAR_VALIDATION = 0.16  # the only validation mass the paper states (Fig. 11 caption)

# Keywords of a cgs simulation with the Ramananarivo foils (Figs. 3-8).
CGS = dict(units="cgs", rho=RHO, mu=MU, chord=CHORD, span=SPAN, c_t=C_T, c_d=C_D, tau=TAU)

# The paper's dimensionless baseline and the one foil that realises it in cgs.
BASELINE_M_STAR = 0.16
BASELINE_RE_F = 1500.0
BASELINE_A_STAR = 0.375
BASELINE_FREQUENCY = 2.5                                                  # Hz
BASELINE_CHORD = math.sqrt(BASELINE_RE_F * MU / (RHO * BASELINE_A_STAR * BASELINE_FREQUENCY))  # 4.0 cm
BASELINE_AMPLITUDE = BASELINE_A_STAR * BASELINE_CHORD                     # 1.5 cm
BASELINE_SPAN = 29.0 / BASELINE_CHORD                                     # cm: planform kept at 29 cm^2
BASELINE_CGS = dict(units="cgs", rho=RHO, mu=MU, chord=BASELINE_CHORD, span=BASELINE_SPAN, c_t=C_T, c_d=C_D,
                    tau=TAU)

# One colour per state / curve, readable in print.
COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666")


SIZES = ("full", "quick", "smoke")


def size_name(quick=False, smoke=False):
    """The size of a run: "smoke" (CI, seconds), "quick" (well under a minute) or "full"."""
    return "smoke" if smoke else ("quick" if quick else "full")


def size_index(quick=False, smoke=False):
    """Index of a parameter tuple ``(full, quick, smoke)`` for the run's size."""
    return SIZES.index(size_name(quick, smoke))


def mass_from_m_star(m_star, chord=CHORD, span=SPAN):
    """Mass [g] of a foil with ``M* = M/(rho c^2 s)`` (default: the Ramananarivo foil)."""
    return np.asarray(m_star, float) * RHO * chord**2 * span


def m_star_from_mass(mass, chord=CHORD, span=SPAN):
    """``M* = M/(rho c^2 s)`` of a mass in g (default: the Ramananarivo foil)."""
    return np.asarray(mass, float) / (RHO * chord**2 * span)


# --------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------

def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)   # strict JSON has no inf or NaN
    return value


CGS_UNITS = "cgs: cm, s, g, Hz; forces in F0 = rho C_T c s (pi A f)^2 / 2"

EXPERIMENT_LAYOUT = """An experiment file (flonon reproduce NAME writes NAME.h5).

    /                     attrs: package ("flonon_ti"), version, format_version,
                          created (UTC, ISO 8601), kind ("experiment"),
                          code_sha256, experiment, figure, paper, quick,
                          size ("full", "quick" or "smoke"; quick is true
                          for both reduced sizes),
                          units (text), parameters (the experiment's parameter
                          block as JSON), description, runtime_s, layout
    /<group>              a group with attrs kind = "result" holds one Result
                          in the layout of a result file's root (below), its
                          dimension scales inside the group; fl.load(path,
                          group="<group>") reads it
    /<group>/<name>       derived arrays of the figure

Every dataset carries CF ``units`` and ``long_name``; HDF5 dimension scales
name its axes (formation, time, flyer, bond, window, and the experiment's
own: cell, realisation, ...), each group holding the scales of its own
datasets.  Strings are variable-length UTF-8; every other array is
Fletcher-32 checksummed.

A Result group (as the root of a result file):

"""


# Open experiment files: the path of each temporary file -> {dataset path: dims}.
_PENDING: dict[str, dict[str, tuple]] = {}


@contextlib.contextmanager
def output_file(path, *, experiment, figure, quick, parameters, description, units=CGS_UNITS,
                runtime_s=None, smoke=False):
    """Open a new experiment file; it appears under ``path`` only when complete.

    The file is written under ``path.tmp-PID`` and renamed on success, so an
    interrupted run never leaves a half-written file under the final name.
    The root attributes are those of every file the package writes
    (:func:`flonon_ti.store.root_attrs`, kind "experiment"); the dimension
    scales of the datasets written with :func:`put` are attached on close.

    Parameters
    ----------
    path : str or os.PathLike
    experiment : str
        Registered name (``flonon reproduce NAME``).
    figure : str
        The paper's figure(s), e.g. ``"Fig. 3"``.
    quick : bool
        Reduced size for tests.
    smoke : bool
        The smallest size (a few seconds: CI runs every experiment at it);
        implies ``quick``.
    parameters : dict
        The experiment's parameter block as used (stored as JSON).
    description : str
        What the file holds, in a sentence or two.
    """
    from flonon_ti import store

    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    key = f = fd = None
    try:
        f = h5py.File(tmp, "w")
        fd = f.id.get_vfd_handle()              # for store.discard_file after a failed write
        key = f.filename
        _PENDING[key] = {}
        store.root_attrs(f, "experiment")
        f.attrs["layout"] = EXPERIMENT_LAYOUT + store.LAYOUT
        f.attrs["experiment"] = experiment
        f.attrs["figure"] = figure
        f.attrs["paper"] = "Mavroyiakoumou, Wu, Ristroph: Modeling flying formations as flow-mediated matter"
        f.attrs["quick"] = bool(quick or smoke)
        f.attrs["size"] = size_name(quick, smoke)
        f.attrs["units"] = units
        f.attrs["parameters"] = json.dumps(_jsonable(parameters), sort_keys=True)
        f.attrs["description"] = description
        if runtime_s is not None:
            f.attrs["runtime_s"] = float(runtime_s)
        yield f
        _attach_scales(f, _PENDING[key])
        store.seal(f)                      # every group's attributes under their digest
        f.flush()                          # a full disk raises here, while the file can still be discarded
        f.close()
        store.fsync(tmp)
        os.replace(tmp, path)
    except BaseException:
        if f is not None:
            store.discard_file(f, fd)      # no HDF5 error storm from a file that cannot be flushed
        raise
    finally:
        _PENDING.pop(key, None)
        if os.path.exists(tmp):
            os.remove(tmp)


def _dim_names(text, name, shape):
    """Dimension names of a dataset from its ``dims`` text ("save" is "time"); axes it leaves out by name."""
    given = [d.strip() for d in text.replace("[", "").replace("]", "").split(",") if d.strip()]
    given = ["time" if d == "save" else d for d in given]
    return tuple(given[i] if i < len(given) else f"{name}_axis{i}" for i in range(len(shape)))


def _attach_scales(f, dims):
    """Attach the scales of ``put``'s datasets, group by group (a group's dims are its own).

    A dimension whose name is taken by another dataset of its group, or that
    has two lengths there, gets a distinct name (``NAME_axis``, ``NAME_LENGTH``).
    """
    from flonon_ti import store

    by_group = {}
    for full, names in dims.items():
        parent, _, leaf = full.rpartition("/")
        by_group.setdefault(parent or "/", {})[leaf] = names
    for parent, entries in by_group.items():
        group = f[parent]
        coords = {leaf for leaf, names in entries.items() if names == (leaf,)}
        sizes = {}
        renamed = {leaf: tuple(_dim_in(group, d, m, coords, sizes) for d, m in zip(names, group[leaf].shape))
                   for leaf, names in entries.items()}
        store.attach_dimension_scales(group, renamed)


def _dim_in(group, d, m, coords, sizes):
    """The name dimension ``d`` of length ``m`` gets in ``group`` (see :func:`_attach_scales`)."""
    there = group.get(d)
    if there is not None and d not in coords and not (isinstance(there, h5py.Dataset) and there.is_scale):
        d = f"{d}_axis"                       # a dataset of another meaning has the name
    elif isinstance(there, h5py.Dataset) and there.is_scale and there.shape != (m,):
        d = f"{d}_{m}"                        # the group's Result already has the name at another length
    if sizes.setdefault(d, m) != m:
        d = f"{d}_{m}"
        sizes.setdefault(d, m)
    return d


def put(group, name, data, unit="", description="", dims=""):
    """Write one dataset with CF ``units`` and ``long_name``; ``dims`` names its axes.

    ``dims`` ("formation, save, flyer"; "save" is stored as the dimension
    ``time``) becomes HDF5 dimension scales when :func:`output_file` closes.
    """
    from flonon_ti import store

    ds = store.write_array(group, name, data, units=unit, long_name=description)
    names = _dim_names(dims, name, ds.shape)
    pending = _PENDING.get(group.file.filename)
    if pending is None:                      # a file not opened by output_file: attach at once
        _attach_scales(group.file, {ds.name: names})
    else:
        pending[ds.name] = names
    return ds


def put_result(group, res, *, trajectories=True, description=""):
    """Store a :class:`flonon_ti.Result` in ``group`` in the layout of a result file's root.

    ``trajectories=False`` keeps the events, window statistics and parameters
    and stores ``t``, ``X``, ``U`` without saves (large ensembles need only
    the statistics).  ``fl.load(path, group=NAME)`` reads the group back.
    """
    from flonon_ti import store

    store.write_result_group(group, res, trajectories=trajectories, attrs={"description": description})


def get(group, name):
    """A dataset as a NumPy array (strings as ``str``: a str array, or a str for a scalar)."""
    ds = group[name]
    if "flag_meanings" in ds.attrs and ds.name.rpartition("/")[2] in ("status", "flyer_status"):
        from flonon_ti.store import decode_kinds
        return decode_kinds(ds[()])           # outcome codes as their names
    if h5py.check_string_dtype(ds.dtype) is not None:
        data = ds.asstr()[()]
        return data if isinstance(data, str) else np.asarray(data, dtype=str)
    return ds[()]


def read_group(group):
    """All datasets of a group (not recursive; dimensions without values left out) as a dict of arrays."""
    from flonon_ti.store import NOT_A_VARIABLE

    return {k: get(group, k) for k, v in group.items()
            if isinstance(v, h5py.Dataset) and NOT_A_VARIABLE not in str(v.attrs.get("NAME", b""))}


def described(obj) -> bool:
    """True for a group, a dimension without values, or a dataset with ``long_name``,
    ``units`` (numbers) and a named dimension on every axis: what every dataset of a file carries."""
    from flonon_ti.store import NOT_A_VARIABLE

    if not isinstance(obj, h5py.Dataset) or NOT_A_VARIABLE in str(obj.attrs.get("NAME", b"")):
        return True
    numeric = h5py.check_string_dtype(obj.dtype) is None
    axes = obj.is_scale or all(len(obj.dims[i]) for i in range(obj.ndim))
    return "long_name" in obj.attrs and ("units" in obj.attrs or not numeric) and axes


def read_parameters(f):
    """The experiment's parameter block stored at the file's root."""
    return json.loads(f.attrs["parameters"])


# --------------------------------------------------------------------------------------
# Analysis
# --------------------------------------------------------------------------------------

def cluster(values, tol):
    """Group sorted 1-D values into clusters whose neighbours lie within ``tol``.

    Returns a list of index arrays into ``values`` (NaNs ignored), in
    increasing order of value.
    """
    values = np.asarray(values, float)
    idx = np.nonzero(np.isfinite(values))[0]
    if idx.size == 0:
        return []
    order = idx[np.argsort(values[idx])]
    groups = [[order[0]]]
    for i in order[1:]:
        if values[i] - values[groups[-1][-1]] > tol:
            groups.append([i])
        else:
            groups[-1].append(i)
    return [np.asarray(g) for g in groups]


def true_runs(mask):
    """(start, stop) index pairs of the maximal runs of True in a 1-D boolean mask."""
    mask = np.asarray(mask, bool)
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]))


def parabolic_peak(x, y):
    """Location and height of the maximum of sampled ``y(x)``, refined by a parabola.

    The parabola goes through the largest sample and its two neighbours; at an
    end of the range the sample itself is returned.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    i = int(np.nanargmax(y))
    if i == 0 or i == len(x) - 1 or not np.all(np.isfinite(y[i - 1:i + 2])):
        return float(x[i]), float(y[i])
    c = np.polyfit(x[i - 1:i + 2], y[i - 1:i + 2], 2)
    if c[0] >= 0:
        return float(x[i]), float(y[i])
    xp = -c[1] / (2 * c[0])
    return float(xp), float(np.polyval(c, xp))


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------

def figure(ncols, nrows=1, width=5.0, height=4.0):
    """A Matplotlib figure without pyplot's global state (safe in any process)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def save_figure(fig, path, title=None):
    if title:
        fig.suptitle(title, fontsize=11)
    fig.savefig(os.fspath(path), dpi=110)
