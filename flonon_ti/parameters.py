"""The parameter table: every keyword of :func:`flonon_ti.simulate`, and the texts made from it.

The one list of simulate()'s keywords: its signature (checked by the tests),
its docstring (:func:`numpydoc_parameters`), the config checker's key lists,
the sweep's flyer defaults and the table in ``docs/parameters.md``
(:func:`readme_table`) are all read from here.  The forcing kinds and the
schemes it names come from their declarations (:mod:`flonon_ti.forcing`,
:mod:`flonon_ti.schemes`).
"""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass

from .forcing import FORCING_KINDS
from .schemes import spelled as _methods_spelled

__all__ = ["Parameter", "PARAMETERS", "PARAMETER", "DEFAULTS", "DIMENSIONLESS_ONLY", "CGS_ONLY", "FLYER_ARGS",
           "DEFAULT_COLLISION_SPACING", "DEFAULT_SEPARATION_SPACING", "keys_of", "numpydoc_parameters", "readme_table"]

# Paper's "gap slightly above zero" (Sec. V.A), as a spacing S = g f / U.
DEFAULT_COLLISION_SPACING = 0.01
DEFAULT_SEPARATION_SPACING = 4.0

_TIME = "leader periods (dimensionless) or s (cgs)"
_SPEED = "A f (dimensionless) or cm/s (cgs)"
_SHAPES = {
    "global": "scalar",
    "formation": "scalar or (E,)",
    "flyer": "scalar, (N,), (E, 1) or (E, N)",
    "bond": "scalar, (N-1,), (E, 1) or (E, N-1)",
    "forcing": "sequence of terms, each argument a scalar or (E,)",
    "control": "up to four scalars or (E,) arrays",
    "physics": "one instance",
}


@dataclass(frozen=True)
class Parameter:
    """One keyword of :func:`flonon_ti.simulate`.

    ``kind`` says how it broadcasts and whether a sweep may vary it: "global"
    (one value per call), "formation" (scalar or (E,)), "flyer" (against
    (E, N)), "bond" (against (E, N-1)), or "forcing", "control", "physics".
    ``system`` is "both", "dimensionless" or "cgs"; a name of the other
    system is refused.  ``none_ok``: None (TOML "none") is a valid value.
    ``in_config``: a TOML config may set it (else ``not_in_config`` says why).
    """

    name: str
    default: object
    kind: str
    type: str
    units: str
    doc: str
    group: str
    system: str = "both"
    none_ok: bool = False
    not_in_config: str = ""

    @property
    def shape(self) -> str:
        return _SHAPES.get(self.kind, "scalar")

    @property
    def in_config(self) -> bool:
        return not self.not_in_config


_P = Parameter
PARAMETERS = (
    _P("n_flyers", 2, "global", "int", "-", "flyers per formation N (>= 1)", "size and time"),
    _P("t_end", 60.0, "global", "float", _TIME, "duration; a whole multiple of dt", "size and time"),
    _P("dt", 0.01, "global", "float", _TIME, "time step", "size and time"),
    _P("save_every", 0.01, "global", "float or None", _TIME,
       "interval between saved states, a multiple of dt; None keeps only the last state", "size and time",
       none_ok=True),
    _P("stats_every", None, "global", "float or None", _TIME,
       "window of the running statistics (mean, std, min, max of S_n and U_n), a multiple of dt; "
       "None: no statistics", "size and time", none_ok=True),
    _P("units", "dimensionless", "global", "str", "-",
       '"dimensionless" (m_star, re_f, a_star and the ratios) or "cgs" (rho, mu, chord, span, mass, '
       "amplitude, frequency)", "unit system"),
    _P("m_star", 0.16, "formation", "float", "-", "mass number M* = M / (rho c^2 s) of the leader",
       "dimensionless system", system="dimensionless"),
    _P("re_f", 1500.0, "formation", "float", "-", "flapping Reynolds number Re_f = rho A f c / mu",
       "dimensionless system", system="dimensionless"),
    _P("a_star", 0.375, "formation", "float", "-", "amplitude over chord A* = A / c",
       "dimensionless system", system="dimensionless"),
    _P("amplitude_ratio", 1.0, "flyer", "float", "-", "kappa_A = A_n / A_1", "dimensionless system",
       system="dimensionless"),
    _P("frequency_ratio", 1.0, "flyer", "float", "-", "kappa_f = f_n / f_1", "dimensionless system",
       system="dimensionless"),
    _P("mass_ratio", 1.0, "flyer", "float", "-", "M_n / M_1", "dimensionless system", system="dimensionless"),
    _P("rho", 1.0, "formation", "float", "g/cm^3", "fluid density", "cgs system", system="cgs"),
    _P("mu", 0.01, "formation", "float", "g/(cm s)", "dynamic viscosity", "cgs system", system="cgs"),
    _P("chord", 3.8, "formation", "float", "cm", "chord c", "cgs system", system="cgs"),
    _P("span", 29.0 / 3.8, "formation", "float", "cm", "span s", "cgs system", system="cgs"),
    _P("mass", None, "flyer", "float", "g", "flyer masses M_n (required with units='cgs')", "cgs system",
       system="cgs"),
    _P("amplitude", None, "flyer", "float", "cm, peak-to-peak",
       "heave amplitudes A_n (required with units='cgs')", "cgs system", system="cgs"),
    _P("frequency", None, "flyer", "float", "Hz", "flapping frequencies f_n (required with units='cgs')",
       "cgs system", system="cgs"),
    _P("phase", 0.0, "flyer", "float", "rad", "flapping phase phi_n in V_n = pi A_n f_n cos(2 pi f_n t - phi_n)",
       "both systems"),
    _P("tau", math.inf, "formation", "float", _TIME, "wake decay time (inf: no decay)", "both systems"),
    _P("c_t", 1.0, "formation", "float", "-", "thrust coefficient C_T", "both systems"),
    _P("c_d", 10.0, "formation", "float", "-", "drag coefficient C_D", "both systems"),
    _P("geometry", "open", "global", "str", "-", '"open" or "cyclic" (needs length)', "geometry and start"),
    _P("length", None, "formation", "float or None", "A (dimensionless) or cm (cgs)",
       "circumference of the cyclic domain; only with geometry='cyclic'", "geometry and start", none_ok=True),
    _P("spacing", 1.25, "bond", "float", "upstream wavelengths U0 / f_{n-1}",
       "initial spacings S0 of the bonds (a 1-D array: one per bond)", "geometry and start"),
    _P("speed", None, "formation", "float or None", _SPEED,
       "initial speed U0 of every flyer; None: the leader's isolated equilibrium U*", "geometry and start",
       none_ok=True),
    _P("forcing", (), "forcing", "sequence of " + ", ".join(f"fl.{kind.__name__}" for kind in FORCING_KINDS),
       "F0 = rho C_T c s (pi A f)^2 / 2",
       "external forces; positive pushes forward; flyers 1-based: "
       + "; ".join(f"fl.{kind.__name__}({', '.join(kind.fields)}), {kind.description}" for kind in FORCING_KINDS),
       "forcing"),
    _P("seed", 0, "formation", "int", "-",
       "key of each formation's random stream (Philox4x64-10), from which fl.Gust draws: an integer in "
       "[0, 2**64); one value gives every formation the same gusts, an (E,) array (e.g. numpy.arange(E)) "
       "independent ones", "forcing"),
    _P("collision_spacing", DEFAULT_COLLISION_SPACING, "formation", 'float or "chord"',
       "upstream wavelengths",
       "S below which a bond collides (the paper's 'slightly above zero'), or 'chord': a gap below one "
       "chord; near contact a follower can bounce back from S ~ 0.02, so the choice matters", "events"),
    _P("separation_spacing", DEFAULT_SEPARATION_SPACING, "formation", "float", "upstream wavelengths",
       "physical spacing S (upstream flyer's period-mean speed) above which an open-chain bond separates "
       "once it has stayed there for separation_dwell (inf: never); it also sizes the wake history",
       "events"),
    _P("separation_dwell", None, "formation", "float or None", _TIME,
       "how long S must stay above separation_spacing for a separation; None: one period of the bond mode "
       "(fl.theory), at least one flap", "events", none_ok=True),
    _P("stall_speed", 0.0, "formation", "float", _SPEED, "speed at or below which a flyer stalls (-inf: never)",
       "events"),
    _P("on_collision", "stop", "global", "str", "-",
       '"stop" freezes a formation at its first event; "truncate" drops the failing flyer and all behind '
       "it and carries on", "events"),
    _P("method", "ab4", "global", "str", "-", _methods_spelled(), "numerics"),
    _P("history", None, "global", "float or None", _TIME,
       "length of the wake history; None: sized from separation_spacing (or the ring)", "numerics",
       none_ok=True),
    _P("physics", None, "physics", "fl.Physics or None", "-",
       "the force, wake and flapping laws; None: the paper's (fl.Physics())", "numerics"),
    _P("control", (), "control", "tuple", "-", "per-formation numbers handed to a Physics controller",
       "numerics"),
    _P("reaction_delay", 0.0, "formation", "float", _TIME,
       "how long before each step a controller senses, a multiple of dt", "numerics"),
    _P("progress", False, "option", "bool", "-", "show a progress bar", "numerics",
       not_in_config="progress bars are the command line's business (--quiet turns them off)"),
    _P("stop_at_score", None, "formation", "float or None", "-",
       "stop a formation (status 'stopped', not a failure, its state kept) the first time its score, the "
       "largest over bonds of its progress from the stable spacing S* to a failure threshold (1 at collision "
       "or separation spacing), reaches this; None: no score is tracked; needs on_collision='stop'",
       "restart", none_ok=True, not_in_config="a splitting level: flonon_ti.rare sets it"),
    _P("keep_state", False, "option", "bool", "-",
       "return the final state of every formation as res.state (fl.State), to continue with start=",
       "restart", not_in_config="a state lives in memory or its own HDF5 file (State.to_hdf5)"),
    _P("start", None, "option", "fl.State or None", "-",
       "continue these formations from their state (res.state of a run with keep_state=True) with the "
       "same physical arguments and their own seeds; t_end stays absolute; None: start at t = 0",
       "restart", none_ok=True, not_in_config="a state is an object, not a config value"),
)
del _P
PARAMETER = {p.name: p for p in PARAMETERS}
DEFAULTS = {p.name: p.default for p in PARAMETERS}
DIMENSIONLESS_ONLY = tuple(p.name for p in PARAMETERS if p.system == "dimensionless")
CGS_ONLY = tuple(p.name for p in PARAMETERS if p.system == "cgs")
FLYER_ARGS = tuple(p.name for p in PARAMETERS if p.kind == "flyer")
_KNOWN = tuple(p.name for p in PARAMETERS)


def keys_of(kind: str) -> tuple:
    """Names of the parameters of one ``kind`` ("global", "formation", "flyer", ...), in table order."""
    return tuple(p.name for p in PARAMETERS if p.kind == kind)


def _show_default(value) -> str:
    return "inf" if value == math.inf else repr(value)


def numpydoc_parameters() -> str:
    """The ``Parameters`` section of ``simulate``'s docstring, one entry per parameter."""
    lines = ["Parameters", "----------"]
    for p in PARAMETERS:
        lines.append(f"{p.name} : {p.type}, default {_show_default(p.default)}")
        extra = "" if p.system == "both" else f" Only with units={p.system!r}."
        units = "" if p.units == "-" else f" Units: {p.units}."
        body = f"{p.doc}.{extra}{units} Shape: {p.shape}."
        lines.extend("    " + line for line in textwrap.wrap(body, 76))
    return "\n".join(lines)


def readme_table() -> str:
    """The table of ``simulate`` keywords in ``docs/parameters.md`` (between its markers)."""
    rows = ["| group | keyword | default | units | shape | meaning |", "|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        doc = p.doc.replace("|", "/")
        rows.append(f"| {p.group} | `{p.name}` | `{_show_default(p.default)}` | {p.units} | {p.shape} | {doc} |")
    return "\n".join(rows)

