"""simulate()'s explicit signature, its parameter table, the config keys and the README agree."""

import inspect
import math
import os
import re

import pytest

import flonon_ti as fl
from flonon_ti import config, params

import flonon_ti.sweep_engine as sweep  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Written out here, independently of the table: the names the design names, and their defaults.
EXPECTED_DEFAULTS = {
    "n_flyers": 2, "t_end": 60.0, "dt": 0.01, "save_every": 0.01, "stats_every": None,
    "units": "dimensionless", "m_star": 0.16, "re_f": 1500.0, "a_star": 0.375, "amplitude_ratio": 1.0,
    "frequency_ratio": 1.0, "mass_ratio": 1.0, "rho": 1.0, "mu": 0.01, "chord": 3.8, "span": 29.0 / 3.8,
    "mass": None, "amplitude": None, "frequency": None, "phase": 0.0, "tau": math.inf, "c_t": 1.0,
    "c_d": 10.0, "geometry": "open", "length": None, "spacing": 1.25, "speed": None, "forcing": (), "seed": 0,
    "collision_spacing": 0.01, "separation_spacing": 4.0, "separation_dwell": None, "stall_speed": 0.0,
    "on_collision": "stop",
    "method": "ab4", "history": None, "physics": None, "control": (), "reaction_delay": 0.0,
    "progress": False, "stop_at_score": None, "keep_state": False, "start": None,
}


def test_signature_is_explicit_keyword_only_and_matches_the_table():
    sig = inspect.signature(fl.simulate)
    kinds = {p.kind for p in sig.parameters.values()}
    assert kinds == {inspect.Parameter.KEYWORD_ONLY}          # no **kwargs, nothing positional
    assert list(sig.parameters) == [p.name for p in params.PARAMETERS]
    assert {k: p.default for k, p in sig.parameters.items()} == EXPECTED_DEFAULTS
    assert params.DEFAULTS == EXPECTED_DEFAULTS


def test_docstring_documents_every_parameter():
    doc = fl.simulate.__doc__
    for p in params.PARAMETERS:
        header = re.search(rf"^{p.name} : (.+), default (.+)$", doc, re.M)
        assert header, p.name
        assert header.group(2) == ("inf" if p.default == math.inf else repr(p.default))
        body = doc[header.end():].split("\n")[1:3]
        assert body[0].startswith("    "), p.name
    assert "Shape: scalar, (N-1,), (E, 1) or (E, N-1)" in " ".join(doc.split())   # spacing


def test_config_keys_come_from_the_table():
    names = {p.name for p in params.PARAMETERS}
    assert set(config.CONFIG_KEYS) | set(config.NOT_IN_FILES) == names
    assert set(config.NOT_IN_FILES) == {"progress", "stop_at_score", "keep_state", "start"}
    assert set(config.GLOBAL_KEYS) == {"n_flyers", "t_end", "dt", "save_every", "stats_every", "units",
                                       "geometry", "on_collision", "method", "history"}
    assert set(config.FLYER_KEYS) == {"amplitude", "frequency", "phase", "mass", "amplitude_ratio",
                                      "frequency_ratio", "mass_ratio"}
    assert set(config.SWEEPABLE) == names - set(config.GLOBAL_KEYS) - {
        "forcing", "control", "physics", "progress", "units", "keep_state", "start"}
    assert set(params._KNOWN) == names
    assert sweep._FLYER_DEFAULTS == {"phase": 0.0, "amplitude_ratio": 1.0, "frequency_ratio": 1.0,
                                     "mass_ratio": 1.0}
    assert set(params.DIMENSIONLESS_ONLY) == {"m_star", "re_f", "a_star", "amplitude_ratio",
                                              "frequency_ratio", "mass_ratio"}
    assert set(params.CGS_ONLY) == {"rho", "mu", "chord", "span", "mass", "amplitude", "frequency"}


def test_readme_table_is_the_table():
    # The table lives in docs/parameters.md (the README links it), between its markers.
    with open(os.path.join(ROOT, "docs", "parameters.md")) as f:
        text = f.read()
    block = text.split("<!-- simulate-parameters:start -->\n", 1)[1].split("\n<!-- simulate-parameters:end -->")[0]
    assert block == params.readme_table()
    listed = re.findall(r"^\| [^|]+ \| `([a-z_]+)` \|", block, re.M)
    assert listed == list(EXPECTED_DEFAULTS)


@pytest.mark.parametrize("kw,name", [
    (dict(rho=1.0), "rho"),                                                  # cgs name, dimensionless call
    (dict(mass=[1.0, 1.0]), "mass"),
    (dict(units="cgs", mass=5.0, amplitude=2.0, frequency=3.0, m_star=0.16), "m_star"),  # even the default value
    (dict(units="cgs", mass=5.0, amplitude=2.0, frequency=3.0, mass_ratio=1.0), "mass_ratio"),
])
def test_other_unit_system_is_refused_by_name(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}=.*other unit system"):
        fl.simulate(n_flyers=2, t_end=0.1, **kw)


def test_defaults_reach_the_problem_and_cgs_needs_its_flyer_values():
    p = params.build_problem({})
    assert p.n_flyers == 2 and p.n_steps == 6000
    assert p.per_formation["m_star"][0] == 0.16 and p.per_formation["spacing"][0, 0] == 1.25
    with pytest.raises(ValueError, match="^mass is required with units='cgs'"):
        fl.simulate(units="cgs", amplitude=2.0, frequency=3.0, t_end=0.1)
    with pytest.raises(TypeError, match="m_sta"):
        fl.simulate(m_sta=0.1)                        # not a parameter: Python's own error
