"""``fl.sweep``: the command line's sweep engine from Python, and its result.

:func:`sweep` writes its arguments as the TOML configuration that ``flonon
sweep`` would read (stored in the output file as ``config_toml``), parses it
with the same checker and runs it with the same engine
(:func:`flonon_ti.sweep_engine.run_sweep`): the same plan, chunk files, journal and
resume, and the same fingerprint, so either face can resume the other's
interrupted sweep.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from .forcing import FORCING_KINDS, spelled
from .physics import Physics

__all__ = ["sweep", "SweepResult", "load_sweep", "sweep_toml"]


def _key(name) -> str:
    return name if name.replace("_", "").isalnum() else json.dumps(name)


def _value(name, value) -> str:
    """One TOML value; ValueError naming ``name`` for anything TOML cannot hold."""
    if value is None:
        return '"none"'
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(f'{name}.{k}', v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_value(name, v) for v in list(np.asarray(value, dtype=object)
                                                              if isinstance(value, np.ndarray) else value)) + "]"
    raise ValueError(f"{name}={value!r} is not allowed: fl.sweep takes numbers, strings, lists, "
                     f"fl.{'/'.join(kind.__name__ for kind in FORCING_KINDS)} terms and a physics named as 'FILE.py:CLASS'")


def sweep_toml(*, grid=None, random=None, repeats=1, seed=None, chunk_size=None, physics_args=None,
               **keywords) -> str:
    """The TOML configuration ``flonon sweep`` reads for these :func:`sweep` arguments."""
    physics = keywords.get("physics")
    if isinstance(physics, Physics):
        raise ValueError(f"physics={physics!r} is not allowed in fl.sweep: the workers build the laws from "
                         "a name; pass physics='FILE.py:CLASS' or 'MODULE:CLASS' and physics_args={...}")
    if "progress" in keywords:
        raise ValueError("progress is not a keyword of each chunk's simulate() in fl.sweep: "
                         "use fl.sweep(progress=...) for the sweep's bar")
    lines = [f"{_key(k)} = {_value(k, v)}" for k, v in keywords.items() if k != "forcing"]
    forcing = keywords.get("forcing", ())
    for i, term in enumerate(forcing if isinstance(forcing, (list, tuple)) else (forcing,)):
        if not isinstance(term, FORCING_KINDS):
            raise ValueError(f"forcing[{i}]={term!r} is not allowed: use {spelled()}")
        lines += ["", "[[forcing]]", f'type = "{type(term).__name__}"']
        lines += [f"{k} = {_value(f'forcing[{i}].{k}', getattr(term, k))}" for k in term.fields]
    if physics_args:
        lines += ["", "[physics_args]"] + [f"{_key(k)} = {_value(k, v)}" for k, v in physics_args.items()]
    lines += ["", "[sweep]", f"repeats = {_value('repeats', repeats)}"]
    lines += [] if seed is None else [f"seed = {_value('seed', seed)}"]
    lines += [] if chunk_size is None else [f"chunk_size = {_value('chunk_size', chunk_size)}"]
    for table, entries in (("grid", grid), ("random", random)):
        if entries:
            lines += ["", f"[sweep.{table}]"]
            lines += [f"{_key(k)} = {_value(f'{table}.{k}', v)}" for k, v in entries.items()]
    return "\n".join(lines) + "\n"


def sweep(*, grid=None, random=None, repeats=1, seed=None, out, chunk_size=None, workers=None,
          scheduler=None, resume=False, force=False, arch="cpu", progress=True, physics_args=None,
          **simulate_keywords) -> "SweepResult":
    """Run a sweep of :func:`flonon_ti.simulate` calls in chunks, on Dask, into the HDF5 file ``out``.

    Parameters
    ----------
    grid : dict, optional
        Key -> list of values: a full-factorial grid, the first key varying
        slowest.  Keys are simulate keywords (formation, flyer or bond
        arguments) or forcing arguments such as ``"forcing[0].magnitude"``;
        a value is what simulate accepts for one formation.
    random : dict, optional
        Key -> distribution, e.g. ``{"phase": {"uniform": [0, 6.28], "flyers": [2, 3]}}``
        (see docs/running_at_scale.md); drawn per formation from ``seed``.
    repeats : int, default 1
        Formations per grid point (the ``repeat`` coordinate).
    seed : int, optional
        Root seed of the random draws (required with ``random``).
    out : path
        The output file; its journal lives in ``out + ".parts"`` while running.
    chunk_size : int, optional
        Formations per task (default: sized by work, about a second of
        stepping per chunk; a smaller sweep is one chunk, run in this process).
    workers : int, optional
        Local worker processes (default: one per core; 0: in this process).
        The local cluster is kept for the next ``fl.sweep`` call of this
        process (only the first pays its start-up) and closed at exit or by
        ``fl.sweep.close()``.  Worker processes are spawned and re-import the
        calling script: in a script, call ``fl.sweep`` under
        ``if __name__ == "__main__":`` (an unguarded call stops with a
        one-line message saying so).
    scheduler : str, optional
        Address or scheduler file of an existing Dask cluster (instead of workers).
    resume : bool, default False
        Finish an interrupted sweep (from either face), computing only missing chunks.
    force : bool, default False
        Discard an existing output or journal.
    arch : str, default "cpu"
        Taichi backend of the workers.
    progress : bool, default True
        A progress bar (``tqdm.auto``: a widget in a notebook).
    physics_args : dict, optional
        Keyword arguments of a Physics named by ``physics="FILE.py:CLASS"``.
    **simulate_keywords
        The :func:`flonon_ti.simulate` keywords shared by every formation.

    Returns
    -------
    SweepResult
        The file's data; ``.to_xarray()`` has the grid keys and ``repeat`` as dimensions.
    """
    from .config import parse_config
    from .sweep_engine import run_sweep
    if not scheduler and workers != 0:
        _require_main_guard()
    text = sweep_toml(grid=grid, random=random, repeats=repeats, seed=seed, chunk_size=chunk_size,
                      physics_args=physics_args, **simulate_keywords)
    config = parse_config(text, source="fl.sweep", folder=os.getcwd())
    if not isinstance(progress, (bool, np.bool_)):
        raise ValueError(f"progress={progress!r} is not allowed: it must be True or False")
    report = run_sweep(config, out, resume=resume, force=force, workers=workers, scheduler=scheduler,
                       arch=arch, quiet=not progress, keep_cluster=True)
    result = load_sweep(out)
    result.report = report
    return result


def _close():
    """Close the local cluster that fl.sweep keeps between calls (also done at exit)."""
    from .sweep_engine import close_local_cluster
    close_local_cluster()


sweep.close = _close


def _require_main_guard() -> None:
    """Stop, in one line, a script that would start worker processes from unguarded top-level code.

    Spawned workers import the main script again; its top-level fl.sweep
    call would then run once more in every worker (Dask reports "Nanny failed
    to start").  A script read from standard input cannot be imported by the
    workers at all.
    """
    import inspect
    import multiprocessing
    import sys
    main = sys.modules.get("__main__")
    if multiprocessing.parent_process() is not None and getattr(main, "__name__", "") == "__mp_main__":
        raise SystemExit("fl.sweep was called while a worker process imported the script: "
                         'put the fl.sweep call under `if __name__ == "__main__":`')
    if main is None or hasattr(sys, "ps1") or sys.flags.interactive or "IPython" in sys.modules:
        return                                   # an interactive session or a notebook
    path = getattr(main, "__file__", None)
    spec = getattr(main, "__spec__", None)
    if path is None:
        return                                   # python -c: the workers have nothing to import
    if not os.path.isfile(path):                 # "<stdin>": the workers would try to run it again
        raise SystemExit("fl.sweep starts worker processes, which cannot import a script read from "
                         "standard input: save it as a file and call fl.sweep under "
                         '`if __name__ == "__main__":` (or pass workers=0)')
    if spec is not None:
        return                                   # run as `python -m module`: importable as itself
    for frame in inspect.stack(context=0):
        if frame.frame.f_globals is vars(main):
            if frame.function == "<module>" and not _under_main_guard(path, frame.lineno):
                raise SystemExit(f"{path}:{frame.lineno}: fl.sweep starts worker processes that import "
                                 'this script again: put the call under `if __name__ == "__main__":`')
            return


def _under_main_guard(path, lineno) -> bool:
    """Line ``lineno`` of the script at ``path`` lies inside an ``if __name__ == "__main__":`` block."""
    import ast
    try:
        with open(path) as f:
            tree = ast.parse(f.read())
    except (OSError, SyntaxError, ValueError):
        return True                              # cannot tell: do not stand in the way
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "__name__" in ast.unparse(node.test) and "__main__" in ast.unparse(node.test):
            if node.body[0].lineno <= lineno <= max(getattr(n, "end_lineno", n.lineno) for n in node.body):
                return True
    return False


@dataclass
class SweepResult:
    """A sweep file's data: the :class:`~flonon_ti.Result` of every formation and the grid.

    Attributes
    ----------
    result : all formations, in the file's order (grid point slowest, repeat innermost).
    axes : grid key -> values, (n_key,) or (n_key, m), in grid order.
    repeats : formations per grid point.
    draws : random key -> (E,) or (E, m) drawn values.
    path : the file.
    report : what the run did (chunks computed, seconds, status counts); None when loaded.
    """

    result: object
    axes: dict
    repeats: int
    draws: dict
    path: str
    report: dict | None = None

    @property
    def grid_shape(self) -> tuple:
        return tuple(len(v) for v in self.axes.values())

    def to_xarray(self):
        """An :class:`xarray.Dataset` with the grid keys and ``repeat`` as dimensions instead of formation.

        ``failed`` and ``invalid`` are the one definition of failure (see
        :class:`~flonon_ti.Result`); :meth:`failure_fraction` gives the fraction
        on the grid with its interval.  A grid key with a list per value (a
        flyer or bond argument) gets a dimension ``<key>_index``.  Plain
        ``xarray.open_dataset`` on a sweep file sees the flat ``formation``
        axis; this view is the one with ``repeat`` and the grid keys.
        """
        import xarray as xr
        flat = self.result.to_xarray().drop_vars("formation")
        # A grid key's per-formation input is its axis, broadcast: the axis replaces it.
        flat = flat.drop_vars([key for key in self.axes if key in flat.variables])
        for key, values in self.draws.items():
            flat[f"draw_{key}"] = (("formation",) + (("flyer",) if np.ndim(values) == 2 else ()), values)
        coords = {"repeat": np.arange(self.repeats)}
        lead = []
        for key, values in self.axes.items():
            values = np.asarray(values)
            dim = key if values.ndim == 1 else f"{key}_index"
            lead.append(dim)
            coords[key] = (dim,) if values.ndim == 1 else (dim, "bond" if key == "spacing" else "flyer"), values
        shape, dims = self.grid_shape + (self.repeats,), tuple(lead) + ("repeat",)
        data = {}
        for name, var in flat.variables.items():
            entry = (var.dims, var.values, var.attrs)
            if var.dims[:1] == ("formation",):      # formation i = (grid point, repeat), repeat innermost
                entry = (dims + var.dims[1:], var.values.reshape(shape + var.shape[1:]), var.attrs)
            (data if name in flat.data_vars else coords)[name] = entry
        return xr.Dataset(data, coords=coords, attrs=flat.attrs)


    def failure_fraction(self, over="repeat", level: float = 0.95):
        """Failure fraction with its Wilson interval, reduced over the dimensions ``over``.

        Parameters
        ----------
        over : str or sequence of str
            Dimensions of :meth:`to_xarray` to pool (default: the repeats of
            each grid point); the result keeps the others.
        level : float
            Confidence level of the interval.

        Returns
        -------
        xarray.Dataset
            ``p`` (failed / valid), ``lower``, ``upper`` (Wilson score
            interval, :func:`flonon_ti.stats.wilson_interval`), ``k`` (failed),
            ``n`` (valid formations) and ``n_invalid`` (diverged or
            history_exceeded, excluded) on the remaining grid.
        """
        import xarray as xr

        from .stats import wilson_interval
        ds = self.to_xarray()
        dims = (over,) if isinstance(over, str) else tuple(over)
        for dim in dims:
            if dim not in ds.dims:
                raise ValueError(f"over={over!r} is not allowed: {dim!r} is not a dimension of this sweep "
                                 f"(its dimensions: {', '.join(map(str, ds.failed.dims))})")
        valid = ~ds.invalid.astype(bool)
        k = (ds.failed.astype(bool) & valid).sum(dims)
        n = valid.sum(dims)
        n_invalid = (~valid).sum(dims)
        p, lower, upper = wilson_interval(k.values, n.values, level)
        out = xr.Dataset({"p": (k.dims, p), "lower": (k.dims, lower), "upper": (k.dims, upper),
                          "k": k, "n": n, "n_invalid": n_invalid}, coords=k.coords)
        out["p"].attrs["long_name"] = "fraction of valid formations that failed (collision, separation, stall)"
        out["lower"].attrs["long_name"] = f"lower end of the {level:.0%} Wilson score interval"
        out["upper"].attrs["long_name"] = f"upper end of the {level:.0%} Wilson score interval"
        out.attrs["level"] = level
        return out


    def survival(self, level: float = 0.95, method: str = "log-log"):
        """Kaplan-Meier lifetimes on the grid: one curve per grid point, pooled over its repeats.

        Returns
        -------
        xarray.Dataset
            On the grid keys: ``median_lifetime``, ``median_lower``, ``median_upper``
            (periods, or s in cgs; inf where the curve stays above 1/2),
            ``hazard_rate`` with ``hazard_lower``/``hazard_upper``, ``n`` (valid
            formations), ``n_failed`` and ``n_invalid``; the curves themselves
            (:class:`flonon_ti.stats.Survival`) in ``.attrs["curves"]``, keyed by
            the grid point's flat index.
        """
        import xarray as xr

        from .stats import survival
        n_points = int(np.prod(self.grid_shape)) if self.axes else 1
        point = np.arange(self.result.n_formations) // self.repeats
        curves = survival(self.result, level=level, method=method, groups=point)
        names = ("median", "median_lower", "median_upper", "hazard_rate", "hazard_lower", "hazard_upper",
                 "n", "n_failed", "n_invalid")
        shape = self.grid_shape
        dims = tuple(k if np.ndim(v) == 1 else f"{k}_index" for k, v in self.axes.items())
        data = {}
        for name in names:
            values = np.array([getattr(curves[i], name) if i in curves else np.nan for i in range(n_points)])
            # "median" would hide Dataset.median(): the variable is median_lifetime
            data["median_lifetime" if name == "median" else name] = (dims, values.reshape(shape))
        coords = {k: (d, np.asarray(v)) if np.ndim(v) == 1 else ((d, "bond" if k == "spacing" else "flyer"), v)
                  for (k, v), d in zip(self.axes.items(), dims)}
        out = xr.Dataset(data, coords=coords)
        out.attrs["level"] = level
        out.attrs["curves"] = curves
        return out


def load_sweep(path) -> SweepResult:
    """Read a sweep file (from ``flonon sweep`` or :func:`sweep`) into a :class:`SweepResult`."""
    import h5py

    from .result import load
    path = os.fspath(path)
    result = load(path)
    with h5py.File(path, "r") as f:
        if "sweep" not in f:
            raise ValueError(f"path={path!r} is not a sweep file (it has no /sweep group)")
        s = f["sweep"]
        keys = json.loads(s.attrs["grid_keys"])
        axes = {k: s["axes"][k][()] for k in keys}
        draws = {k: s["random"][k][()] for k in s["random"]} if "random" in s else {}
        repeats = int(s.attrs["repeats"])
    return SweepResult(result=result, axes=axes, repeats=repeats, draws=draws, path=path)
