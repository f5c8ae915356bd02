"""The ``flonon`` command line::

    flonon run CONFIG.toml -o OUT.h5 [--force] [--threads N]
    flonon sweep CONFIG.toml -o OUT.h5 [--resume | --force] [--workers N | --scheduler ADDRESS]
    flonon reproduce NAME... [--quick] [--force] -o DIR        flonon reproduce --list
    flonon info OUT.h5
    flonon plot OUT.h5 [-o FIGURE.png] [--formation I] [--group NAME]

Every command takes ``--quiet`` (no progress bars, for CI).  Every error is
one line on stderr, ``flonon: error: <message naming the key>``, with exit
status 2 for bad input (configuration, arguments, files, an output that
cannot be written or that another process is writing) and 1 for a run that
failed; no traceback.  Ctrl-C exits with 130 and, for a sweep, prints the
``--resume`` command.  No existing file is replaced without ``--force``.  See
docs/running_at_scale.md.
"""

from __future__ import annotations

import argparse
import os
import sys

from .outcomes import COLOURS, is_failed, is_invalid

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    """Bad command-line input; exit status 2."""


class _Parser(argparse.ArgumentParser):
    # argparse prints the usage and exits; we want one line and the caller's handling.
    def error(self, message):
        raise UsageError(message)


def _positive_int(text, allow_zero=False):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
    if value < (0 if allow_zero else 1):
        raise argparse.ArgumentTypeError(f"{value} is out of range: it must be >= {0 if allow_zero else 1}")
    return value


def _workers(text):
    return _positive_int(text, allow_zero=True)


def _parser() -> argparse.ArgumentParser:
    from .version import __version__
    p = _Parser(prog="flonon", description="Flying formations: simulations, sweeps and the paper's figures.")
    p.add_argument("--version", action="version", version=f"flonon_ti {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def common(q):
        q.add_argument("--quiet", "-q", action="store_true", help="no progress bars")

    r = sub.add_parser("run", help="one simulate() call from a TOML config")
    r.add_argument("config", metavar="CONFIG.toml")
    r.add_argument("-o", "--output", required=True, metavar="OUT.h5")
    r.add_argument("--force", action="store_true", help="overwrite an existing output")
    r.add_argument("--threads", type=_positive_int, default=None, help="CPU threads (default: all)")
    r.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "gpu", "vulkan", "metal"))
    common(r)
    r.set_defaults(func=_cmd_run)

    s = sub.add_parser("sweep", help="a config's [sweep] ensemble, in chunks, on Dask")
    s.add_argument("config", metavar="CONFIG.toml")
    s.add_argument("-o", "--output", required=True, metavar="OUT.h5")
    again = s.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="finish an interrupted sweep")
    again.add_argument("--force", action="store_true", help="discard an existing output and start over")
    where = s.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_workers, default=None, metavar="N",
                       help="local worker processes (default: one per core; 0: in this process)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="join an existing Dask cluster (address or scheduler file)")
    s.add_argument("--arch", default="cpu", choices=("cpu", "cuda", "gpu", "vulkan", "metal"))
    common(s)
    s.set_defaults(func=_cmd_sweep)

    x = sub.add_parser("reproduce", help="run registered experiments (the paper's figures)")
    x.add_argument("names", nargs="*", metavar="NAME")
    x.add_argument("--list", action="store_true",
                   help="print the registered names, one a line, each with a description and runtimes")
    x.add_argument("--quick", action="store_true", help="a reduced version (well under a minute)")
    x.add_argument("-o", "--output", metavar="DIR")
    x.add_argument("--force", action="store_true", help="replace existing DIR/NAME.h5 files")
    common(x)
    x.set_defaults(func=_cmd_reproduce)

    i = sub.add_parser("info", help="what is inside a flonon HDF5 file")
    i.add_argument("path", metavar="OUT.h5")
    i.set_defaults(func=_cmd_info)

    g = sub.add_parser("plot", help="a quick figure: X and S against t, or a sweep's status map")
    g.add_argument("path", metavar="OUT.h5")
    g.add_argument("-o", "--output", metavar="FIGURE.png", help="default: OUT.png beside OUT.h5")
    g.add_argument("--formation", type=_workers, default=None, metavar="I",
                   help="plot formation I's trajectories (0-based) instead of a status map")
    g.add_argument("--group", metavar="NAME", default=None,
                   help="the Result group of an experiment file (flonon reproduce) to plot")
    g.set_defaults(func=_cmd_plot)
    return p


def main(argv=None) -> int:
    """Entry point of ``flonon``; returns the exit status (141 when the reader of stdout went away)."""
    try:
        try:
            return _main(argv)
        finally:
            sys.stdout.flush()      # a closed pipe (flonon ... | head) shows here, not as a traceback at exit
    except BrokenPipeError:
        # stdout to devnull, so that the interpreter's own flush at exit is quiet too.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + 13             # what a shell reports for a command ended by SIGPIPE


def _main(argv):
    from .config import ConfigError
    from .files import LockedError, OutputError
    from .sweep_engine import SweepError, SweepInterrupted
    try:
        args = _parser().parse_args(argv)
        if args.command is None:
            raise UsageError("name a command: run, sweep, reproduce, info or plot (see flonon --help)")
        return args.func(args) or EXIT_OK
    except (UsageError, ConfigError, OutputError, LockedError) as exc:
        return _fail(exc, EXIT_USAGE)
    except SweepError as exc:
        return _fail(exc, EXIT_FAILED)
    except SweepInterrupted as exc:
        return _fail(exc, EXIT_INTERRUPTED)
    except KeyboardInterrupt:
        return _fail("interrupted", EXIT_INTERRUPTED)


def _fail(message, status) -> int:
    line = " ".join(str(message).split())        # one line, whatever the message
    print(f"flonon: error: {line}", file=sys.stderr)
    return status


def _say(args, text):
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr)


def _status_text(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


# ----------------------------------------------------------------- commands

_PROBE = """
import sys
import taichi as ti
wanted = getattr(ti, sys.argv[1])
ti.init(arch=wanted)
sys.exit(0 if ti.lang.impl.current_cfg().arch not in (ti.x64, ti.arm64) else 3)
"""


def _check_arch(arch):
    """Refuse a GPU backend this machine lacks, before this process initialises Taichi.

    Taichi can crash the process (SIGSEGV) when asked for CUDA without a
    driver, so the question is put to a throw-away child process.
    """
    if arch == "cpu":
        return
    import subprocess
    env = {**os.environ, "ENABLE_TAICHI_HEADER_PRINT": "0"}
    try:
        probe = subprocess.run([sys.executable, "-c", _PROBE, arch], capture_output=True, env=env, timeout=300)
        usable = probe.returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        usable = False
    if not usable:
        raise UsageError(f"--arch {arch}: this machine has no usable {arch} backend for Taichi "
                         "(no driver or device); use --arch cpu")


def _cmd_run(args):
    import numpy as np

    from .config import load_config
    from .runs import run_config
    config = load_config(args.config)
    _check_arch(args.arch)
    result = run_config(config, args.output, force=args.force, arch=args.arch, threads=args.threads,
                        quiet=args.quiet)
    kinds, counts = np.unique(result.status, return_counts=True)
    _say(args, f"wrote {args.output}: {result.n_formations} formation(s); "
               f"{_status_text(dict(zip(kinds.tolist(), counts.tolist())))}")


def _cmd_sweep(args):
    from .config import load_config
    from .sweep_engine import run_sweep
    config = load_config(args.config)
    _check_arch(args.arch)
    report = run_sweep(config, args.output, resume=args.resume, force=args.force, workers=args.workers,
                       scheduler=args.scheduler, arch=args.arch, quiet=args.quiet)
    skipped = report["n_chunks"] - report["computed"]
    _say(args, f"wrote {args.output}: {report['n_formations']} formations in {report['n_chunks']} chunks "
               f"({report['computed']} computed now, {skipped} from before) in {report['seconds']:.1f} s; "
               f"{_status_text(report['status'])}")


def _cmd_reproduce(args):
    try:
        from flonon_ti.experiments import registry
    except ImportError as exc:
        raise UsageError(f"the experiments package cannot be imported: {exc}") from None
    known = registry.names()
    if args.list:
        for name in known:
            print(registry.describe_line(name))
        return
    if not args.names:
        raise UsageError("reproduce: name at least one experiment, or pass --list")
    for name in args.names:
        if name not in known:
            raise UsageError(f"reproduce: experiment {name!r} is not registered; "
                             f"known: {', '.join(known) or 'none'}")
    if not args.output:
        raise UsageError("reproduce: -o DIR is required")
    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise UsageError(f"reproduce: -o {args.output!r} is a file, not a folder")
    from .files import OutputLock, check_output
    os.makedirs(args.output, exist_ok=True)
    outputs = {name: os.path.join(args.output, f"{name}.h5") for name in args.names}
    reuse = {}
    for name, path in outputs.items():
        check_output(path)
        reuse[name] = os.path.exists(path) and not args.force and _can_complete(name, path, args.quick)
        if os.path.exists(path) and not (args.force or reuse[name]):
            raise UsageError(f"reproduce: {path!r} exists; pass --force to replace it")
    from . import backend
    backend.ensure_initialized()
    for name, path in outputs.items():
        with OutputLock(path):          # held while the experiment writes NAME.h5, .png and .json
            _reproduce_one(registry, name, path, args, reuse[name])
        done = "drew the figure and headline of the existing" if reuse[name] else "wrote"
        _say(args, f"{name}: {done} {os.path.join(args.output, name)}.h5/.png/.json "
                   f"in {_numbers_runtime(args.output, name):.1f} s")


def _can_complete(name, path, quick) -> bool:
    """An existing NAME.h5 of this experiment and size whose figure or JSON is missing (a killed run)."""
    stem = os.path.splitext(path)[0]
    if os.path.exists(stem + ".png") and os.path.exists(stem + ".json"):
        return False
    import h5py
    try:
        with h5py.File(path, "r") as f:
            made_by = f.attrs.get("experiment", name)
            size = f.attrs.get("size", None)
    except OSError:
        return False
    wanted = ("quick", "smoke") if quick else ("full",)
    return str(made_by) == name and (size is None or str(size) in wanted)


def _reproduce_one(registry, name, path, args, reuse):
    from .files import WRITE_ERRORS, LockedError, OutputError, clean_output_temporaries, write_failure
    from .sweep_engine import SweepError
    stem = os.path.splitext(path)[0]
    for leftover in (path, stem + ".png", stem + ".json"):
        clean_output_temporaries(leftover)           # what a killed writer of this output left
    try:
        registry.reproduce(name, args.output, quick=args.quick, reuse=reuse)
    except (LockedError, OutputError, SweepError):
        raise                     # the package's own errors (RuntimeError too): already one line
    except WRITE_ERRORS as exc:
        text = " ".join(str(exc).split())
        if isinstance(exc, RuntimeError) and not any(w in text for w in ("No space", "errno", "write failed")):
            raise
        kept = ("NAME.h5 is kept; run the same command again to draw its figure and JSON"
                if os.path.exists(path) else "run the same command again once there is room").replace("NAME", name)
        raise write_failure(path if not os.path.exists(path) else stem + ".png/.json", exc, kept) from None


def _numbers_runtime(folder, name) -> float:
    import json
    try:
        with open(os.path.join(folder, f"{name}.json")) as f:
            return float(json.load(f).get("runtime_s", float("nan")))
    except (OSError, ValueError):
        return float("nan")


def _cmd_info(args):
    from .describe import describe
    try:
        text = describe(args.path)
    except FileNotFoundError:
        raise UsageError(f"file {args.path!r} does not exist") from None
    except ValueError as exc:                  # names the file and the dataset (what fl.load refuses)
        raise UsageError(str(exc)) from None
    except (OSError, RuntimeError, KeyError, TypeError) as exc:
        raise UsageError(f"{args.path!r} is not a readable flonon_ti HDF5 file ({_one_line(exc)})") from None
    print(text)


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _cmd_plot(args):
    out = args.output or os.path.splitext(args.path)[0] + ".png"
    if not os.path.exists(args.path):
        raise UsageError(f"file {args.path!r} does not exist")
    try:
        written = plot_file(args.path, out, formation=args.formation, group=args.group)
    except (FormationError, GroupError) as exc:
        raise UsageError(str(exc)) from None
    except ValueError as exc:                  # what fl.load refuses, in its words
        raise UsageError(str(exc)) from None
    except (OSError, RuntimeError, KeyError, TypeError) as exc:
        raise UsageError(f"{args.path!r}: cannot be plotted ({_one_line(exc)})") from None
    print(written)


# ----------------------------------------------------------------- plots

class FormationError(ValueError):
    """``plot --formation`` names a formation the file does not have."""


class GroupError(ValueError):
    """``plot`` of an experiment file without a (known) ``--group``, or ``--group`` on a file without groups."""


STATUS_COLORS = {**COLOURS, "": "#ffffff"}        # "": a formation not computed


def plot_file(path, out, formation=None, group=None) -> str:
    """Write a quick figure of file ``path`` to ``out``; return ``out``.

    A sweep over one or two numeric grid keys gives its status map (the
    first event per grid point; with repeats, the fraction of formations
    that failed); otherwise formation ``formation`` (default 0) gives
    X_n and S_n against t.  In an experiment file the Result group
    ``group`` is drawn (needed when the file holds several).
    """
    import h5py
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from . import store
    with store.open_flonon_file(path) as root:
        kind = root.attrs.get("kind")
        if kind == "experiment":
            try:
                group = store.pick_result_group(root, path, group)
            except ValueError as exc:
                raise GroupError(f"plot: {exc}" + ("; pass --group NAME" if group is None else "")) from None
        elif group is not None:
            raise GroupError(f"plot: {path} is a {kind or 'result'} file, which has no "
                             f"Result groups; drop --group {group}")
    # The reader of fl.load: what it refuses is refused here, in the same line.
    from .result import validate
    _, result, sweep = validate(path, group)
    keys = sweep["keys"] if sweep else []
    scalar_axes = keys and all(np.ndim(sweep["axes"][k]) == 1 for k in keys)
    if formation is None and sweep and 1 <= len(keys) <= 2 and scalar_axes:
        with h5py.File(path, "r") as f:
            units = {k: str(f[f"sweep/axes/{k}"].attrs.get("units", "")) for k in keys}
        fig = _status_map(result, sweep, units, plt, np)
    else:
        i = _pick_formation(result, formation, path, np)
        note = f" (formations 0..{i - 1} ended at once)" if i > 0 and formation is None else ""
        fig = _trajectories(result, i, plt, np, note)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _status_map(result, sweep, units, plt, np):
    keys, shape, repeats = sweep["keys"], sweep["shape"], sweep["repeats"]
    status = result.status
    point = sweep["point"]
    # The one definition of failure; invalid formations are no outcome and leave the fraction.
    cells = int(np.prod(shape))
    failures, valid = np.zeros(cells), np.zeros(cells)
    np.add.at(failures, point, is_failed(status))
    np.add.at(valid, point, ~is_invalid(status))
    with np.errstate(invalid="ignore", divide="ignore"):
        failed = (failures / valid).reshape(shape)
    n_invalid = int(np.sum(is_invalid(status)))
    invalid_note = f"; {n_invalid} invalid formation(s) excluded" if n_invalid else ""
    axes = [sweep["axes"][k] for k in keys]
    labels = [_axis_label(k, units[k]) for k in keys]
    fig, ax = plt.subplots(figsize=(6, 4.5), constrained_layout=True)
    if repeats == 1:
        first = np.empty(int(np.prod(shape)), dtype=object)
        first[point] = status
        kinds = [k for k in STATUS_COLORS if k in set(status)]
        if len(keys) == 1:
            for kind in kinds:
                sel = first == kind
                ax.scatter(axes[0][sel], np.zeros(sel.sum()), color=STATUS_COLORS[kind], label=kind, s=40)
            ax.set_yticks([])
        else:
            grid = first.reshape(shape)
            for kind in kinds:
                i, j = np.nonzero(grid == kind)
                ax.scatter(axes[0][i], axes[1][j], color=STATUS_COLORS[kind], label=kind, marker="s", s=60)
            ax.set_ylabel(labels[1])
        ax.legend(loc="best", fontsize="small")
        ax.set_title("first event per formation" + invalid_note)
    elif len(keys) == 1:
        ax.plot(axes[0], failed, "o-")
        ax.set_ylabel(f"fraction failed (of {repeats} a point)")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title("collision, separation or stall" + invalid_note, fontsize="medium")
    else:
        mesh = ax.pcolormesh(axes[0], axes[1], failed.T, shading="nearest", vmin=0, vmax=1, cmap="magma")
        fig.colorbar(mesh, ax=ax, label=f"fraction failed (of {repeats} a point)")
        ax.set_ylabel(labels[1])
        ax.set_title("collision, separation or stall" + invalid_note, fontsize="medium")
    ax.set_xlabel(labels[0])
    for values, set_scale in zip(axes, (ax.set_xscale, ax.set_yscale)):
        if _log_spaced(values, np):
            set_scale("log")
    return fig


def _axis_label(key, units):
    units = str(units)
    return key if units in ("", "1") else f"{key} [{units}]"


def _log_spaced(values, np):
    """Positive values spanning a decade or more with (nearly) constant ratios: a log axis."""
    v = np.sort(np.asarray(values, dtype=float))
    if v.size < 3 or v[0] <= 0 or v[-1] / v[0] < 10:
        return False
    ratios = v[1:] / v[:-1]
    return bool(np.ptp(np.log(ratios)) < 0.05 * np.mean(np.log(ratios)))


def _pick_formation(result, formation, path, np):
    """The formation to draw: the one asked for (checked), else the first with more than one save."""
    e = result.n_formations
    if formation is not None:
        if not 0 <= formation < e:
            raise FormationError(f"plot: --formation {formation} is out of range: {path} has formations "
                                 f"0..{e - 1}")
        return formation
    saved = np.sum(np.isfinite(result.X[:, :, 0]), axis=1)      # saves before each formation's event
    with_data = np.nonzero(saved > 1)[0]
    if with_data.size == 0:
        raise FormationError(f"plot: no formation of {path} has trajectory data to draw "
                             "(every one ended at its first save)")
    return int(with_data[0])


def _trajectories(result, i, plt, np, note=""):
    from .store import UNIT_NAMES
    t, x = result.t, result.X[i]
    s = result.spacing[i] if {"frequency_ratio", "leader_frequency"} <= set(result.parameters) \
        else np.full_like(x, np.nan)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.5, 5.5), constrained_layout=True)
    for n in range(x.shape[1]):
        a1.plot(t, x[:, n], label=f"flyer {n + 1}")
        if not np.all(np.isnan(s[:, n])):
            a2.plot(t, s[:, n], label=f"S{n + 1}")
    a1.set_ylabel(f"X [{UNIT_NAMES[result.units]['length']}]")
    a2.set_ylabel("S [upstream wavelengths]")
    a2.set_xlabel(f"t [{UNIT_NAMES[result.units]['time']}]")
    a1.set_title(f"formation {i}: {result.status[i] or 'not computed'}" + note)
    if x.shape[1] <= 8:
        a1.legend(fontsize="small")
    return fig


if __name__ == "__main__":
    sys.exit(main())
