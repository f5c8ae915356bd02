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
    size (quick or full), units and the parameter block (JSON); groups hold
    the simulations (:func:`put_result`) and the derived arrays
    (:func:`put`), every dataset with ``unit``, ``description`` and ``dims``
    attributes, so a reader needs nothing but h5py.  ``plot`` and ``headline``
    read only that file.

Analysis
    Small NumPy helpers shared by several figures (clustering of spacings,
    runs of a boolean mask, period-averaged spacings).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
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
    "read_group", "read_parameters", "cluster", "true_runs", "figure", "save_figure",
    "COLORS", "parabolic_peak",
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


@contextlib.contextmanager
def output_file(path, *, experiment, figure, quick, parameters, description, units=CGS_UNITS,
                runtime_s=None):
    """Open a new experiment file; it appears under ``path`` only when complete.

    The file is written under ``path.tmp-PID`` and renamed on success, so an
    interrupted run never leaves a half-written file under the final name.

    Parameters
    ----------
    path : str or os.PathLike
    experiment : str
        Registered name (``flonon reproduce NAME``).
    figure : str
        The paper's figure(s), e.g. ``"Fig. 3"``.
    quick : bool
        Reduced size for tests.
    parameters : dict
        The experiment's parameter block as used (stored as JSON).
    description : str
        What the file holds, in a sentence or two.
    """
    from flonon_ti import __version__

    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["package"] = "flonon_ti"
            f.attrs["version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
            f.attrs["kind"] = "experiment"
            f.attrs["experiment"] = experiment
            f.attrs["figure"] = figure
            f.attrs["paper"] = "Mavroyiakoumou, Wu, Ristroph: Modeling flying formations as flow-mediated matter"
            f.attrs["quick"] = bool(quick)
            f.attrs["units"] = units
            f.attrs["parameters"] = json.dumps(_jsonable(parameters), sort_keys=True)
            f.attrs["description"] = description
            if runtime_s is not None:
                f.attrs["runtime_s"] = float(runtime_s)
            yield f
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def put(group, name, data, unit="", description="", dims=""):
    """Write one dataset with its ``unit``, ``description`` and ``dims`` attributes."""
    data = np.asarray(data)
    if data.dtype.kind == "U":
        data = data.astype("S")
    if data.ndim >= 1 and data.size > 256 and data.dtype.kind in "fiub":
        ds = group.create_dataset(name, data=data, compression="gzip", compression_opts=4, shuffle=True)
    else:
        ds = group.create_dataset(name, data=data)
    ds.attrs["unit"] = unit
    ds.attrs["description"] = description
    ds.attrs["dims"] = dims
    return ds


def put_result(group, res, *, trajectories=True, description=""):
    """Store a :class:`flonon_ti.Result` in ``group`` (the package's file layout, in a group).

    ``trajectories=False`` keeps the events, window statistics and parameters
    but drops ``t``, ``X``, ``U`` (large ensembles need only the statistics).
    """
    time_unit = "s" if res.units == "cgs" else "leader periods"
    length_unit = "cm" if res.units == "cgs" else "A"
    speed_unit = "cm/s" if res.units == "cgs" else "A f"
    group.attrs["kind"] = "result"
    group.attrs["description"] = description
    group.attrs["units"] = res.units
    group.attrs["geometry"] = res.geometry
    group.attrs["time_unit"] = time_unit
    group.attrs["length_unit"] = length_unit
    group.attrs["config"] = res.config
    group.attrs["n_formations"] = res.n_formations
    group.attrs["n_flyers"] = res.n_flyers
    if trajectories:
        put(group, "t", res.t, time_unit, "save times", "save")
        put(group, "X", res.X, length_unit, "positions X_n; NaN after an event", "formation, save, flyer")
        put(group, "U", res.U, speed_unit, "speeds U_n; NaN after an event", "formation, save, flyer")
    put(group, "status", np.asarray(res.status).astype("S10"), "",
        "first event: ok, collision, separation, stall, diverged", "formation")
    put(group, "event_time", res.event_time, time_unit, "time of the first event (NaN: none)", "formation")
    put(group, "event_flyer", res.event_flyer, "", "1-based flyer of the first event (0: none)", "formation")
    put(group, "n_alive", res.n_alive, "", "flyers left at the end", "formation")
    stats = group.create_group("stats")
    put(stats, "t", res.t_stats, time_unit, "end time of each statistics window", "window")
    for name, value in res.stats.items():
        unit = speed_unit if name.startswith("U") else "upstream wavelengths U/f"
        put(stats, name, value, unit, f"window statistic {name} of S_n or U_n", "formation, window, flyer")
    params = group.create_group("parameters")
    for name, value in res.parameters.items():
        put(params, name, value, "", f"per-formation input {name} after broadcasting", "formation[, flyer]")


def get(group, name):
    """A dataset as a NumPy array (byte strings decoded)."""
    data = group[name][()]
    if isinstance(data, bytes):
        return data.decode()
    if isinstance(data, np.ndarray) and data.dtype.kind == "S":
        return np.char.decode(data, "ascii")
    return data


def read_group(group):
    """All datasets of a group (not recursive) as a dict of arrays."""
    return {k: get(group, k) for k, v in group.items() if isinstance(v, h5py.Dataset)}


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
