"""``flonon info``: a readable summary of a flonon_ti file, or of a sweep in progress.

Used by the command line only.  Every dataset listed is read (its Fletcher-32
checksum verified) and the shapes are checked, so a file reported on is a file
that reads; a malformed one is a ``ValueError`` naming the file and dataset.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from .journal import Journal
from .store import NOT_A_VARIABLE, check_layout, open_flonon_file, read_strings, result_groups, verify_datasets

__all__ = ["describe"]


def _dataset_lines(f):
    lines = []

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            comp = obj.compression or "-"
            if NOT_A_VARIABLE in str(obj.attrs.get("NAME", b"")):
                return                      # a dimension without a variable
            unit = obj.attrs.get("units", obj.attrs.get("unit", ""))
            lines.append(f"  /{name:<32} {str(obj.shape):<16} {str(obj.dtype):<8} {comp:<5} {unit}")
    f.visititems(visit)
    return lines


def _draw_text(key, d):
    args = ", ".join(f"{a:g}" for a in d["args"])
    flyers = f" (flyers {', '.join(map(str, d['flyers']))})" if d.get("flyers") else ""
    return f"{key} ~ {d['distribution']}({args}) per {d['per']}{flyers}"


def physics_line(attrs) -> str:
    """Which laws made the file: a config's named Physics, a Python class, or the built-in ones."""
    if "physics" in attrs:
        try:
            p = json.loads(str(attrs["physics"]))
            where = p.get("path") or p.get("module")
            args = ", ".join(f"{k}={v!r}" for k, v in (p.get("args") or {}).items())
            return (f"  physics: {p.get('physics')} (class {p.get('class')}({args}) from {where}, "
                    f"sha256 {str(p.get('sha256', ''))[:16]}...)")
        except (ValueError, AttributeError):
            return f"  physics: {attrs['physics']}"
    try:
        named = json.loads(str(attrs.get("config", "{}"))).get("physics")
    except (ValueError, AttributeError):
        named = None
    return f"  physics: {named}" if named else "  physics: the built-in laws (fl.Physics)"


def _in_progress(path, journal):
    plan = journal.read_plan() or {}
    n = plan.get("n_chunks", "?")
    done = len(journal.done())
    return (f"{path}: not written yet; a sweep is in progress or was interrupted: "
            f"{done}/{n} chunks done in {journal.folder}\n"
            f"  finish it with: flonon sweep CONFIG.toml -o {path} --resume")


def _sweep_lines(s):
    keys = json.loads(s.attrs["grid_keys"])
    shape = json.loads(s.attrs["grid_shape"])
    grid = " x ".join(f"{k}[{m}]" for k, m in zip(keys, shape)) or "none"
    random = json.loads(s.attrs.get("random", "{}"))
    draws = ", ".join(_draw_text(k, v) for k, v in random.items()) or "none"
    done = s["done"][()]
    from .sweep_engine import SEED_RULE
    return [f"  sweep: grid {grid}; repeats {s.attrs['repeats']}; seed {s.attrs['seed']}; random: {draws}",
            f"  seeds: {SEED_RULE}",
            f"  chunks: {int(done.sum())}/{done.size} done, {s.attrs['chunk_size']} formations each"]


def _status_text(g) -> str:
    kinds, counts = np.unique(read_strings(g["status"]), return_counts=True)
    return ", ".join(f"{k or 'not computed'} {c}" for k, c in zip(kinds, counts)) or "no formations"


def _failure_line(path) -> str:
    """Failures among valid formations with their interval, read through the checked reader."""
    from .stats import failure_counts, wilson_interval
    from .store import load
    result = load(path)                  # refuses in one line whatever fl.load refuses
    k, n, n_invalid = failure_counts(result.failed, result.invalid)
    p, lower, upper = wilson_interval(k, n)
    share = f"{float(p):.4g}, 95 % Wilson interval [{float(lower):.4g}, {float(upper):.4g}]" if n else "no valid formation"
    return (f"  failed (collision, separation or stall): {int(k)} of {int(n)} valid formations ({share}); "
            f"invalid (diverged, history_exceeded; excluded): {int(n_invalid)}")


def _experiment_lines(f, path):
    """``flonon info`` of an experiment file: what made it, its parameters, each Result group."""
    a = f.attrs
    groups = result_groups(f)
    for name in groups:
        check_layout(f[name], path)
    verify_datasets(f, path)
    runtime = f", {float(a['runtime_s']):.1f} s" if "runtime_s" in a else ""
    out = [f"{path}: flonon_ti {a.get('version', '?')} experiment file (format {a.get('format_version', 1)}), "
           f"created {a.get('created', '?')}",
           f"  code: {str(a.get('code_sha256', 'not recorded'))[:16]}",
           f"  experiment: {a.get('experiment', '?')} ({a.get('figure', '?')}), "
           f"{'quick' if a.get('quick') else 'full'} size{runtime}",
           f"  description: {a.get('description', '')}",
           f"  units: {a.get('units', '?')}",
           "  parameters:"]
    try:
        params = json.loads(str(a.get("parameters", "{}")))
    except ValueError:
        raise ValueError(f"{path}: attribute 'parameters': not JSON") from None
    out.extend(f"    {key} = {json.dumps(value)}" for key, value in params.items())
    out.append(f"  results ({len(groups)}; read one with fl.load(path, group=NAME)):")
    for name in groups:
        g = f[name]
        e, nt, n = g["X"].shape
        out.append(f"    /{name}: formations: {e}, flyers: {n}, saves: {nt}, units: {g.attrs['units']}; "
                   f"status: {_status_text(g)}")
    out.append("  datasets:")
    out.extend(_dataset_lines(f))
    return out


def describe(path) -> str:
    """A readable summary of a flonon_ti file, or of a sweep in progress (``flonon info``).

    Raises
    ------
    FileNotFoundError
        Neither the file nor a journal of it exists.
    ValueError
        One line naming the file and the dataset, for a malformed or corrupted file.
    """
    path = os.fspath(path)
    journal = Journal(path)
    if not os.path.exists(path):
        if journal.exists():
            return _in_progress(path, journal)
        raise FileNotFoundError(path)
    with open_flonon_file(path) as f:
        a = f.attrs
        if a.get("kind") == "experiment":
            return "\n".join(_experiment_lines(f, path))
        check_layout(f, path)
        verify_datasets(f, path)
        units = str(a.get("units", "?"))
        e, nt, n = f["X"].shape
        t = f["t"][()]
        kinds, counts = np.unique(read_strings(f["status"]), return_counts=True)
        out = [
            f"{path}: flonon_ti {a.get('version', '?')} {a.get('kind', 'result')} file "
            f"(format {a.get('format_version', 1)}), created {a.get('created', '?')}",
            f"  code: {str(a.get('code_sha256', 'not recorded'))[:16]}",
            f"  units: {units} (time: {a.get('time_unit', '?')}, length: {a.get('length_unit', '?')}, "
            f"speed: {a.get('speed_unit', '?')}); geometry: {a.get('geometry', '?')}",
            physics_line(a),
            f"  formations: {e}, flyers: {n}, saves: {nt}"
            + (f" (t = {t[0]:g} .. {t[-1]:g})" if t.size else "")
            + f", statistics windows: {f['stats']['t'].shape[0]}",
            "  status: " + ", ".join(f"{k or 'not computed'} {c}" for k, c in zip(kinds, counts)),
            _failure_line(path),
        ]
        if "sweep" in f:
            out.extend(_sweep_lines(f["sweep"]))
            out.append("  as xarray with repeat and the grid keys as dimensions: "
                       f"fl.load_sweep({path!r}).to_xarray(); failure map with intervals: "
                       f"fl.load_sweep({path!r}).failure_fraction()")
        out.append("  datasets:")
        out.extend(_dataset_lines(f))
        text = str(a.get("config_toml", "")) or str(a.get("config", ""))
        if text:
            out.append("  config:")
            out.extend("    " + line for line in text.rstrip().splitlines())
    return "\n".join(out)
