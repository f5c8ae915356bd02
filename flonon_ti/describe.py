"""``flonon info``: a readable summary of a flonon_ti file, or of a sweep in progress.

Used by the command line only.  The file goes through the reader of
``fl.load`` (:func:`flonon_ti.store.validate`: every dataset read with its
Fletcher-32 checksum, every outcome code, shape and attribute digest checked),
so a file reported on is a file that ``fl.load`` reads, and a file that
``fl.load`` refuses is refused here with the same one line.
"""

from __future__ import annotations

import json
import os

import h5py
import numpy as np

from .journal import Journal
from .result import validate
from .store import NOT_A_VARIABLE, OlderFormatWarning, file_format, older_format_note, open_flonon_file, \
    result_groups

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


def _sweep_lines(s, checked):
    keys, shape = checked["keys"], checked["shape"]
    grid = " x ".join(f"{k}[{m}]" for k, m in zip(keys, shape)) or "none"
    random = json.loads(s.attrs.get("random", "{}"))
    draws = ", ".join(_draw_text(k, v) for k, v in random.items()) or "none"
    done = s["done"][()]
    from .sweep_engine import SEED_RULE
    return [f"  sweep: grid {grid}; repeats {s.attrs['repeats']}; seed {s.attrs['seed']}; random: {draws}",
            f"  seeds: {SEED_RULE}",
            f"  chunks: {int(done.sum())}/{done.size} done, {s.attrs['chunk_size']} formations each"]


def _status_text(status) -> str:
    kinds, counts = np.unique(status, return_counts=True)
    return ", ".join(f"{k or 'not computed'} {c}" for k, c in zip(kinds, counts)) or "no formations"


def _failure_line(result) -> str:
    """Failures among valid formations with their interval."""
    from .stats import failure_counts, wilson_interval
    k, n, n_invalid = failure_counts(result.failed, result.invalid)
    p, lower, upper = wilson_interval(k, n)
    share = (f"{float(p):.4g}, 95 % Wilson interval [{float(lower):.4g}, {float(upper):.4g}]" if n
             else "no valid formation")
    return (f"  failed (collision, separation or stall): {int(k)} of {int(n)} valid formations ({share}); "
            f"invalid (diverged, history_exceeded; excluded): {int(n_invalid)}")


def _experiment_lines(f, path):
    """``flonon info`` of an experiment file: what made it, its parameters, each Result group."""
    from .result import load
    a = f.attrs
    groups = result_groups(f)
    results = {name: load(path, group=name) for name in groups}     # each checked as fl.load checks it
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
    for name, r in results.items():
        out.append(f"    /{name}: formations: {r.n_formations}, flyers: {r.n_flyers}, saves: {r.t.size}, "
                   f"units: {r.units}; status: {_status_text(r.status)}")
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
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OlderFormatWarning)      # said below, as one line of the summary
        _, result, sweep = validate(path)                         # refuses what fl.load refuses
    with open_flonon_file(path) as f:
        a = f.attrs
        note = [f"  note: {older_format_note(path)}"] if file_format(f, path) < 4 else []
        if a.get("kind") == "experiment":
            return "\n".join(_experiment_lines(f, path) + note)
        units = str(a.get("units", "?"))
        e, nt, n = result.X.shape
        t = result.t
        out = [
            f"{path}: flonon_ti {a.get('version', '?')} {a.get('kind', 'result')} file "
            f"(format {a.get('format_version', 1)}), created {a.get('created', '?')}",
            f"  code: {str(a.get('code_sha256', 'not recorded'))[:16]}",
            f"  units: {units} (time: {a.get('time_unit', '?')}, length: {a.get('length_unit', '?')}, "
            f"speed: {a.get('speed_unit', '?')}); geometry: {a.get('geometry', '?')}",
            physics_line(a),
            f"  formations: {e}, flyers: {n}, saves: {nt}"
            + (f" (t = {t[0]:g} .. {t[-1]:g})" if t.size else "")
            + f", statistics windows: {result.t_stats.size}",
            "  status: " + _status_text(result.status),
            _failure_line(result),
        ] + note
        if sweep is not None:
            out.extend(_sweep_lines(f["sweep"], sweep))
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
