"""TOML run configurations: ``simulate()`` keywords plus an optional ``[sweep]`` table.

A configuration file's top-level keys are :func:`flonon_ti.simulate`'s keyword
names, with TOML values::

    n_flyers = 3
    t_end = 60.0
    dt = 0.01
    save_every = 0.1          # "none": keep only the final state
    tau = inf                 # TOML has inf and -inf
    phase = [0.0, 1.0, 2.0]   # a flyer argument, one value per flyer

    [[forcing]]               # one table per term: fl.DC, fl.AC, fl.Impulse or fl.Gust
    type = "Impulse"
    flyer = 2
    magnitude = -0.5
    t0 = 10.0
    duration = 2.0
    sigma = 0.5

    [sweep]
    repeats = 4               # formations per grid point (default 1)
    seed = 1                  # root seed of the random draws
    chunk_size = 16           # formations per task (default: see sweep.default_chunk_size)

    [sweep.grid]              # full-factorial grid; the first key varies slowest
    spacing = [1.0, 1.25, 1.5]
    "forcing[0].magnitude" = [-0.25, -0.5]

    [sweep.random]            # drawn per formation, reproducibly from the seed
    phase = {uniform = [0.0, 6.283185307179586], flyers = [2, 3]}
    amplitude_ratio = {normal = [1.0, 0.05]}

A user :class:`~flonon_ti.Physics` class is named by ``physics``, with its
constructor's keyword arguments in an optional ``[physics_args]`` table::

    physics = "my_laws.py:SpacingController"    # a file, relative to this config's folder
    # physics = "mypackage.laws:SpacingController"   # or a module on the Python path
    control = [1.3, 3.12]                        # per-formation numbers, if it reads control

    [physics_args]                               # SpacingController(gain=0.5)
    gain = 0.5

The value is ``"FILE.py:CLASS"`` (a path ending in ``.py``; relative paths
are relative to the folder of the config file, or of the working directory
for a config given as text) or ``"MODULE:CLASS"`` (imported with the normal
``sys.path``, e.g. ``PYTHONPATH``).  The class must be a subclass of
``fl.Physics``; ``[physics_args]`` values are passed as they are in TOML
(numbers, strings, booleans, lists, tables).  The file or module is
imported, the class checked, its arguments bound and one instance built (and
its laws' signatures checked) while the config is parsed, so a bad name or
argument is reported before anything runs (the loader is
:mod:`flonon_ti.plugins`).  Naming a file runs it, when the config is read:
treat a config from elsewhere like a script.  The parsed :class:`Config`
keeps the name as a :class:`PhysicsSpec` (``Config.physics``: plain data) and
the instance in ``Config.simulate["physics"]``; sweep workers re-create the
instance from the spec (:meth:`PhysicsSpec.create`), once per process, and
refuse to run if the file changed since the config was parsed.  ``physics``
and its arguments are the same for every formation of a run (they cannot be
swept); numbers a law reads per formation go in ``control``.

Only the values that may differ between formations of one ``simulate`` call
can be swept (formation and flyer arguments, ``spacing`` and the forcing
terms' arguments); ``n_flyers``, ``t_end``, ``dt``, the unit system and the
other call-wide settings cannot.  A grid value is what ``simulate`` accepts for
*one* formation: a number, or a list of N numbers for a flyer argument, or of
N - 1 for ``spacing``.

Random distributions: ``uniform = [low, high]``, ``normal = [mean, std]``,
``loguniform = [low, high]`` (0 < low), ``choice = [v1, v2, ...]``.  ``per``
says how many numbers a formation draws: ``"flyer"`` (default for flyer
arguments: one per flyer, or per flyer listed in ``flyers``, 1-based; the
others keep the top-level value), ``"bond"`` (``spacing`` only: one per bond)
or ``"formation"`` (one, the default otherwise).

Every problem is reported as a :class:`ConfigError` (a ``ValueError``) whose
one-line message names the offending key.  Types are checked here; ranges
and combinations are checked by ``simulate``'s own validation
(``params.build_problem``), which the caller runs before anything is
computed.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from numbers import Integral, Real

import numpy as np

from .errors import ConfigError, kind_of
from .forcing import FORCING_KINDS
from .params import CGS_ONLY, DIMENSIONLESS_ONLY, PARAMETERS, keys_of
from .plugins import PhysicsSpec, physics_spec  # noqa: F401  (names of this module too)

__all__ = [
    "Config", "SweepSpec", "Draw", "PhysicsSpec", "ConfigError", "load_config", "parse_config",
    "GLOBAL_KEYS", "FORMATION_KEYS", "FLYER_KEYS", "SWEEPABLE", "CONFIG_KEYS", "DISTRIBUTIONS",
]


# The key lists come from simulate()'s parameter table (params.PARAMETERS).
# "global": settings shared by every formation of one simulate() call; they
# fix the shapes of the outputs (time axis, flyer count), so they cannot be swept.
GLOBAL_KEYS = keys_of("global")
FORMATION_KEYS = keys_of("formation")          # scalars or (E,) per formation
FLYER_KEYS = keys_of("flyer")
SWEEPABLE = FORMATION_KEYS + FLYER_KEYS + keys_of("bond")
# ``control``: numbers for a Physics controller, a list of up to four (not swept).
# ``physics``: "FILE.py:CLASS" or "MODULE:CLASS", the same for every formation.
CONFIG_KEYS = tuple(p.name for p in PARAMETERS if p.in_config)
# Keys of a file that are not simulate() keywords: the physics constructor's arguments.
FILE_KEYS = ("physics_args",)
# simulate() keywords a file cannot set, and why.
NOT_IN_FILES = {p.name: p.not_in_config for p in PARAMETERS if not p.in_config}
SWEEP_KEYS = ("grid", "random", "repeats", "seed", "chunk_size")
DISTRIBUTIONS = ("uniform", "normal", "loguniform", "choice")
FORCING_TYPES = {kind.__name__: kind for kind in FORCING_KINDS}
_NONE_ALLOWED = tuple(p.name for p in PARAMETERS if p.none_ok)
_FORCING_KEY = re.compile(r"^forcing\[(\d+)\]\.([a-z_][a-z0-9_]*)$")


@dataclass(frozen=True)
class Draw:
    """One random draw per formation: ``distribution(*args)``, ``per`` flyer/bond/formation."""

    key: str
    distribution: str
    args: tuple
    per: str
    flyers: tuple = ()          # 1-based flyers that draw (empty: all)


@dataclass(frozen=True)
class SweepSpec:
    """The ``[sweep]`` table: grid axes (document order), repeats, seed, draws, chunk size."""

    grid: dict = field(default_factory=dict)       # key -> list of per-formation values
    repeats: int = 1
    seed: int | None = None
    random: dict = field(default_factory=dict)     # key -> Draw
    chunk_size: int | None = None


@dataclass(frozen=True)
class Config:
    """A parsed configuration.

    Attributes
    ----------
    source : the file's path (or ``"<string>"``), used in messages.
    text : the file's text, stored verbatim in output files.
    document : the parsed TOML (plain Python values), for fingerprints.
    simulate : ``simulate()`` keywords from the top level (arrays as numpy,
        forcing as :class:`~flonon_ti.DC` ... objects).
    sweep : the ``[sweep]`` table, or None.
    physics : the ``physics`` key and ``[physics_args]`` as a
        :class:`PhysicsSpec`, or None (the instance is ``simulate["physics"]``).
    """

    source: str
    text: str
    document: dict
    simulate: dict
    sweep: SweepSpec | None = None
    physics: PhysicsSpec | None = None

    def document_json(self) -> str:
        """The parsed document as JSON, keys in document order (order matters for grids)."""
        return json.dumps(self.document, default=str)


# ----------------------------------------------------------------- entry points

def load_config(path) -> Config:
    """Read and check a TOML configuration file.

    Raises
    ------
    ConfigError
        If the file is missing or unreadable, is not valid TOML, or has an
        unknown key, a value of the wrong type, or a malformed ``[sweep]``.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ConfigError(f"config file {path!r} does not exist")
    if os.path.isdir(path):
        raise ConfigError(f"config file {path!r} is a folder")
    try:
        with open(path, "rb") as f:
            raw = f.read()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {path!r} cannot be read: {exc}") from None
    return parse_config(text, source=path, folder=os.path.dirname(os.path.abspath(path)))


def parse_config(text: str, source: str = "<string>", folder=None) -> Config:
    """Parse configuration ``text`` (see the module docstring for the format).

    ``folder`` is where a relative ``physics`` file path starts (default: the
    folder of ``source`` if it is a file, else the working directory).

    Raises
    ------
    ConfigError
        ``"<source>: <key>: <problem>"``.
    """
    if folder is None:
        folder = os.path.dirname(os.path.abspath(source)) if os.path.isfile(source) else os.getcwd()
    try:
        return _parse(text, source, os.fspath(folder))
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def _parse(text, source, folder):
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}") from None
    sweep_doc = document.get("sweep")
    top = {k: v for k, v in document.items() if k not in ("sweep", "physics", "physics_args")}
    kwargs = {}
    for key, value in top.items():
        kwargs[key] = _top_level(key, value, top)
    physics = None
    if "physics" in document:
        physics = physics_spec(document["physics"], document.get("physics_args", {}), folder)
        kwargs["physics"] = physics.create()
    elif "physics_args" in document:
        raise ConfigError("physics_args: there is no physics key naming the class they are for")
    sweep = None
    if sweep_doc is not None:
        if not isinstance(sweep_doc, dict):
            raise ConfigError(f"sweep: must be a table ([sweep]), got {_kind(sweep_doc)}")
        sweep = _sweep(sweep_doc, kwargs)
    return Config(source=source, text=text, document=document, simulate=kwargs, sweep=sweep, physics=physics)


# ----------------------------------------------------------------- top level

def _unknown(key, known, where=""):
    close = difflib.get_close_matches(key, known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"{where}{key}: unknown key{hint}; known keys: {', '.join(known)}")


def _top_level(key, value, top):
    if key in NOT_IN_FILES:
        raise ConfigError(f"{key}: cannot be set in a config file: {NOT_IN_FILES[key]}")
    if key not in CONFIG_KEYS:
        raise _unknown(key, sorted(CONFIG_KEYS + FILE_KEYS))
    units = top.get("units", "dimensionless")
    if isinstance(units, str):
        foreign = CGS_ONLY if units == "dimensionless" else DIMENSIONLESS_ONLY if units == "cgs" else ()
        if key in foreign:
            raise ConfigError(f"{key}: belongs to the other unit system, not units = {units!r}")
    if key == "forcing":
        return _forcing(value)
    return _typed(key, value, key)


_kind = kind_of


def _is_number(value):
    return isinstance(value, Real) and not isinstance(value, bool)


def _numbers(label, value):
    """A number or a rectangular nested list of numbers, as a float array."""
    def check(v):
        if isinstance(v, list):
            for item in v:
                check(item)
        elif not _is_number(v):
            raise ConfigError(f"{label} has the wrong type: expected a number or a list of numbers, "
                              f"found {_kind(v)} ({v!r})")
    check(value)
    try:
        arr = np.asarray(value, dtype=float)
    except ValueError:
        raise ConfigError(f"{label}: nested lists must be rectangular") from None
    return arr if arr.ndim else float(arr)


def _typed(key, value, label):
    """Type-check one simulate() keyword's TOML value and convert it."""
    if key in _NONE_ALLOWED and value == "none":
        return None
    if key == "n_flyers":
        if not isinstance(value, Integral) or isinstance(value, bool):
            raise ConfigError(f"{label} has the wrong type: expected an integer, found {_kind(value)} ({value!r})")
        return int(value)
    if key in ("units", "geometry", "on_collision", "method"):
        if not isinstance(value, str):
            raise ConfigError(f"{label} has the wrong type: expected a string, found {_kind(value)} ({value!r})")
        return value
    if key in ("t_end", "dt", "save_every", "stats_every", "history"):
        if not _is_number(value):
            extra = ' or "none"' if key in _NONE_ALLOWED else ""
            raise ConfigError(f"{label} has the wrong type: expected a number{extra}, "
                              f"found {_kind(value)} ({value!r})")
        return float(value)
    if key == "collision_spacing" and value == "chord":
        return value
    if key == "control":
        if not isinstance(value, list):
            raise ConfigError(f"{label} has the wrong type: expected a list of up to four numbers, "
                              f"found {_kind(value)} ({value!r})")
        return tuple(_numbers(f"{label}[{i}]", v) for i, v in enumerate(value))
    return _numbers(label, value)


def _forcing(value):
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list):
        raise ConfigError(f"forcing has the wrong type: expected [[forcing]] tables, found {_kind(value)}")
    terms = []
    for i, table in enumerate(value):
        label = f"forcing[{i}]"
        if not isinstance(table, dict):
            raise ConfigError(f"{label} has the wrong type: expected a table, found {_kind(table)}")
        kind = table.get("type")
        if kind not in FORCING_TYPES:
            raise ConfigError(f"{label}.type must be one of {', '.join(map(repr, FORCING_TYPES))}, "
                              f"found {kind!r}")
        cls = FORCING_TYPES[kind]
        args = {}
        for name, v in table.items():
            if name == "type":
                continue
            if name not in cls.fields:
                raise _unknown(name, list(cls.fields), where=f"{label}.")
            if name == cls.fields[0] and isinstance(v, str) and cls.groups:
                args[name] = v               # a Gust's "all" or "followers" (checked by simulate)
                continue
            args[name] = _numbers(f"{label}.{name}", v)
            if name == cls.fields[0] and isinstance(v, Integral) and not isinstance(v, bool):
                args[name] = int(v)          # flyer numbers stay integers
        required = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        for name in required:
            if name not in args:
                raise ConfigError(f"{label}.{name} is required for a {kind} term")
        terms.append(cls(**args))
    return terms


# ----------------------------------------------------------------- [sweep]

def _sweep(doc, kwargs):
    for key in doc:
        if key not in SWEEP_KEYS:
            raise _unknown(key, list(SWEEP_KEYS), where="sweep.")
    repeats = _count(doc, "repeats", 1, minimum=1)
    seed = _count(doc, "seed", None, minimum=0)
    chunk_size = _count(doc, "chunk_size", None, minimum=1)
    n = kwargs.get("n_flyers", 2)

    grid_doc = doc.get("grid", {})
    if not isinstance(grid_doc, dict):
        raise ConfigError(f"sweep.grid must be a table, found {_kind(grid_doc)}")
    grid = {}
    for key, values in grid_doc.items():
        label = f"sweep.grid.{key}"
        _check_sweepable(key, label, kwargs)
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{label} must be a non-empty list of values, found {_kind(values)} ({values!r})")
        grid[key] = _axis(key, label, values, n)

    random_doc = doc.get("random", {})
    if not isinstance(random_doc, dict):
        raise ConfigError(f"sweep.random must be a table, found {_kind(random_doc)}")
    draws = {}
    for key, spec in random_doc.items():
        label = f"sweep.random.{key}"
        _check_sweepable(key, label, kwargs, allow_base=True)
        if key in grid:
            raise ConfigError(f"{label}: {key} is also on the grid (sweep.grid.{key}); use one of the two")
        draws[key] = _draw(key, label, spec, n, kwargs)
    if draws and seed is None:
        raise ConfigError("sweep.seed is required with sweep.random (the draws must be reproducible)")
    return SweepSpec(grid=grid, repeats=repeats, seed=seed, random=draws, chunk_size=chunk_size)


def _count(doc, key, default, minimum):
    if key not in doc:
        return default
    value = doc[key]
    if not isinstance(value, Integral) or isinstance(value, bool):
        raise ConfigError(f"sweep.{key} has the wrong type: expected an integer, found {_kind(value)} ({value!r})")
    if value < minimum:
        raise ConfigError(f"sweep.{key} = {value} is out of range: it must be >= {minimum}")
    return int(value)


def _check_sweepable(key, label, kwargs, allow_base=False):
    if isinstance(kwargs.get(key), dict) or key == "forcing":
        raise ConfigError(f"{label}: name a forcing term's argument as a quoted key, "
                          f'e.g. "forcing[0].magnitude"')
    m = _FORCING_KEY.match(key)
    if m:
        i, name = int(m.group(1)), m.group(2)
        terms = kwargs.get("forcing", [])
        if i >= len(terms):
            raise ConfigError(f"{label}: there is no forcing[{i}] at the top level "
                              f"({len(terms)} [[forcing]] table(s), numbered from 0)")
        if name not in terms[i].fields or name == "flyer":
            fields = [f for f in terms[i].fields if f != "flyer"]
            raise ConfigError(f"{label}: a {type(terms[i]).__name__} term's sweepable arguments are "
                              f"{', '.join(fields)}")
        return  # the grid or draw replaces the term's top-level value
    if key == "control":
        raise ConfigError(f"{label}: control cannot be swept; set it at the top level")
    if key in ("physics", "physics_args") or key.startswith("physics_args."):
        raise ConfigError(f"{label}: the physics and its arguments are the same for every formation of a "
                          "run and cannot be swept; run one sweep per value (numbers a law reads per "
                          "formation go in control)")
    if key in GLOBAL_KEYS:
        raise ConfigError(f"{label}: {key} is the same for every formation of a run and cannot be swept; "
                          "run one sweep per value")
    if key.startswith("forcing"):
        raise ConfigError(f"{label}: {key!r} is not a forcing argument's key: write "
                          f'"forcing[K].<argument>" with K the [[forcing]] table\'s index from 0, '
                          f'e.g. "forcing[0].t0"')
    if key not in SWEEPABLE:
        raise _unknown(key, sorted(SWEEPABLE) + ["forcing[i].<argument>"], where="sweep.grid." if
                       label.startswith("sweep.grid") else "sweep.random.")
    if key in kwargs and not allow_base:
        raise ConfigError(f"{label}: {key} is also set at the top level; set it in one place")


def _axis(key, label, values, n):
    """Grid values as an array, (len,) or (len, width)."""
    arr = [_numbers(f"{label}[{i}]", v) if v != "chord" else v for i, v in enumerate(values)]
    if any(isinstance(v, str) for v in arr):
        raise ConfigError(f"{label}: only numbers can be swept (\"chord\" is a setting, put it at the top level)")
    shapes = {np.shape(v) for v in arr}
    width = {FLYER_KEYS: n, ("spacing",): n - 1}
    allowed_width = next((w for keys, w in width.items() if key in keys), None)
    for i, v in enumerate(arr):
        shape = np.shape(v)
        if shape == ():
            continue
        if allowed_width is None or len(shape) != 1 or shape[0] != allowed_width:
            what = ("a number" if allowed_width is None else
                    f"a number or a list of {allowed_width} numbers (one per {'flyer' if key in FLYER_KEYS else 'bond'})")
            raise ConfigError(f"{label}[{i}] = {values[i]!r}: each grid value is {what}")
    if len(shapes) > 1 or shapes != {()}:
        # Mixed scalars and vectors: a scalar means the same for every flyer (bond).
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), (allowed_width,)) for v in arr])
    return np.asarray(arr, dtype=float)


def _draw(key, label, spec, n, kwargs):
    if not isinstance(spec, dict):
        raise ConfigError(f"{label} must be a table such as {{uniform = [0.0, 1.0]}}, found {_kind(spec)}")
    names = [k for k in spec if k in DISTRIBUTIONS]
    for k in spec:
        if k not in DISTRIBUTIONS + ("per", "flyers"):
            raise _unknown(k, list(DISTRIBUTIONS) + ["per", "flyers"], where=f"{label}.")
    if len(names) != 1:
        raise ConfigError(f"{label} needs exactly one distribution among {', '.join(DISTRIBUTIONS)}")
    dist = names[0]
    args = spec[dist]
    where = f"{label}.{dist}"
    if not isinstance(args, list) or not all(_is_number(a) for a in args):
        raise ConfigError(f"{where} has the wrong type: expected a list of numbers, found {args!r}")
    args = tuple(float(a) for a in args)
    if dist == "choice":
        if not args:
            raise ConfigError(f"{where} must list at least one value")
    else:
        if len(args) != 2:
            shape = "[mean, std]" if dist == "normal" else "[low, high]"
            raise ConfigError(f"{where} must be {shape}, found {list(args)!r}")
        if not all(math.isfinite(a) for a in args):
            raise ConfigError(f"{where} = {list(args)!r} is out of range: the numbers must be finite")
        if dist in ("uniform", "loguniform") and not args[0] < args[1]:
            raise ConfigError(f"{where} = {list(args)!r} is out of range: low must be below high")
        if dist == "loguniform" and args[0] <= 0:
            raise ConfigError(f"{where} = {list(args)!r} is out of range: low must be > 0")
        if dist == "normal" and args[1] < 0:
            raise ConfigError(f"{where} = {list(args)!r} is out of range: std must be >= 0")

    is_flyer = key in FLYER_KEYS
    default_per = "flyer" if is_flyer else "formation"
    per = spec.get("per", default_per)
    allowed = ("flyer", "formation") if is_flyer else ("bond", "formation") if key == "spacing" else ("formation",)
    if per not in allowed:
        raise ConfigError(f"{label}.per = {per!r} is not allowed for {key}: use "
                          f"{' or '.join(map(repr, allowed))}")
    flyers = spec.get("flyers", [])
    if flyers:
        if per != "flyer":
            raise ConfigError(f"{label}.flyers needs per = \"flyer\"")
        if (not isinstance(flyers, list) or
                not all(isinstance(i, Integral) and not isinstance(i, bool) for i in flyers)):
            raise ConfigError(f"{label}.flyers has the wrong type: expected a list of flyer numbers (1-based)")
        if any(i < 1 or i > n for i in flyers) or len(set(flyers)) != len(flyers):
            raise ConfigError(f"{label}.flyers = {flyers!r} is out of range: distinct flyers 1..{n}")
    elif key in kwargs and not _FORCING_KEY.match(key):
        raise ConfigError(f"{label}: {key} is also set at the top level; set it in one place "
                          f"(a top-level value is kept only for the flyers not listed in {label}.flyers)")
    return Draw(key=key, distribution=dist, args=args, per=per, flyers=tuple(int(i) for i in flyers))
