"""flonon_ti.forcing: each kind is one record, and every consumer reads the records.

A kind's value in the kernel (its ``ti_value``) and in the twin (its
``np_value``) are checked against the force its docstring defines, written
out here from the term's own arguments; the consumers (validation, the
table, the config reader, the exports, the continuum, the docs) are checked
to list exactly the declared kinds.
"""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import config, forcing
from flonon_ti.backend import ti
from flonon_ti.continuum.model import CONTINUUM_KINDS, check_forcing, leader_force
from flonon_ti.params import build_problem
from flonon_ti.parameters import PARAMETER
from flonon_ti.tables import FORCING_WIDTH, forcing_table
from scipy.integrate import quad
from scipy.special import ndtr

TIME_SCALE = 0.4          # call-time units per period, as a cgs run at 2.5 Hz has


def defined_force(term, t):
    """The force each kind's docstring defines, at call time ``t``, from the term's arguments."""
    if isinstance(term, fl.DC):
        return term.force if t >= term.t_on else 0.0
    if isinstance(term, fl.AC):
        return term.amplitude * math.sin(2 * math.pi * term.frequency * t - term.phase) if t >= term.t_on else 0.0
    if isinstance(term, fl.Impulse):
        s, half = term.sigma, term.duration / 2
        if abs(t - term.t0) > half:
            return 0.0
        inside = ndtr(half / s) - ndtr(-half / s)
        return term.magnitude / math.sqrt(2 * math.pi * s * s) * math.exp(-(t - term.t0) ** 2 / (2 * s * s)) / inside
    raise AssertionError(term)


TERMS = (fl.DC(1, 0.3, t_on=0.8), fl.AC(1, -0.2, 1.7, phase=0.6, t_on=0.3), fl.Impulse(1, -0.05, 1.2, 0.5, 0.15))
TIMES = np.linspace(0.0, 2.5, 501)         # call time: each term switches on or off inside


def rows(terms, dt=0.01):
    args = [(term, forcing.forcing_arrays(term)) for term in terms]
    return forcing_table(args, 1, np.array([TIME_SCALE]), dt)[0]


@pytest.mark.parametrize("term", TERMS, ids=lambda term: type(term).__name__)
def test_each_kinds_numpy_value_is_the_force_it_defines(term):
    row = rows([term])[0]
    got = np.array([term.np_value(row[forcing.FIRST_NUMBER:], t / TIME_SCALE) for t in TIMES])
    want = np.array([defined_force(term, t) for t in TIMES])
    assert np.count_nonzero(want) > 50 and np.count_nonzero(want == 0.0) > 10
    assert np.max(np.abs(got - want)) < 1e-13 * np.max(np.abs(want))


@ti.kernel
def _kernel_values(table: ti.types.ndarray(ndim=3), times: ti.types.ndarray(ndim=1), out: ti.types.ndarray(ndim=2)):
    for i in range(times.shape[0]):
        for k in range(table.shape[1]):
            code = ti.cast(table[0, k, 0], ti.i32)
            for kind in ti.static(forcing.FORCING_KINDS):
                if ti.static(not kind.held):
                    if code == kind.kind:
                        out[i, k] = kind.ti_value(table, 0, k, times[i])


def test_each_kinds_kernel_value_is_its_numpy_value():
    table = rows(TERMS)
    periods = TIMES / TIME_SCALE
    out = np.full((periods.size, len(TERMS)), np.nan)
    _kernel_values(np.ascontiguousarray(table[None]), periods, out)
    want = np.array([[forcing.KINDS_BY_CODE[int(row[0])].np_value(row[forcing.FIRST_NUMBER:], t) for row in table]
                     for t in periods])
    assert np.count_nonzero(want) > 100
    assert np.max(np.abs(out - want)) < 1e-15


def test_an_impulse_gives_its_magnitude_and_the_continuum_its_leader_force():
    kick = fl.Impulse(1, -0.004, 3.0, 0.6, 0.1)
    inside, _ = quad(kick.force_at, 2.7, 3.3, epsabs=0, epsrel=1e-12)
    assert inside == pytest.approx(-0.004, rel=1e-10)
    assert kick.force_at(2.69) == kick.force_at(3.31) == 0.0
    terms = check_forcing(TERMS)
    for v in (0.2, 0.9, 1.25, 2.4):
        assert leader_force(terms, v) == pytest.approx(sum(defined_force(term, v) for term in TERMS), rel=1e-13)


def test_the_table_is_as_wide_as_the_widest_kind_and_a_gust_keeps_its_columns():
    assert FORCING_WIDTH == forcing.FIRST_NUMBER + max(len(kind.columns) for kind in forcing.FORCING_KINDS)
    for kind in forcing.FORCING_KINDS:
        term = kind(**{name: 1.0 for name in kind.fields})
        b = {name: np.ones(1) for name in kind.fields}
        assert len(kind.encode(b, 1.0, 0.01)) == len(kind.columns), kind
    # The lockstep kernel reads a Gust's numbers by column (2 .. 5).
    assert [fl.Gust.column(name) for name in ("rho", "kick", "intensity", "t_on")] == [2, 3, 4, 5]
    table = build_problem(dict(forcing=(fl.Gust("followers", 0.2, 0.5, t_on=1.0),), dt=0.01)).forcing[0, 0]
    assert table[1] == forcing.EVERY_FOLLOWER and table[2] == pytest.approx(math.exp(-0.02))
    assert table[4] == 0.2 and table[5] == 1.0 and term is not None


def test_every_consumer_lists_exactly_the_declared_kinds():
    names = [kind.__name__ for kind in forcing.FORCING_KINDS]
    assert list(config.FORCING_TYPES) == names
    assert all(getattr(fl, name) is kind for name, kind in zip(names, forcing.FORCING_KINDS))
    assert set(names) <= set(fl.__all__)
    assert all(f"fl.{name}" in PARAMETER["forcing"].type for name in names)
    assert all(f"fl.{kind.__name__}({', '.join(kind.fields)}), {kind.description}" in PARAMETER["forcing"].doc
               for kind in forcing.FORCING_KINDS)
    assert CONTINUUM_KINDS == tuple(kind for kind in forcing.FORCING_KINDS if kind.continuum)
    assert fl.Gust not in CONTINUUM_KINDS
    with pytest.raises(ValueError, match="use " + ", ".join(f"fl.{n}" for n in names[:-1]) + f" or fl.{names[-1]}$"):
        build_problem(dict(forcing=(object(),)))
    with pytest.raises(ValueError, match=r"forcing\[0\]=Gust.*use fl\.DC, fl\.AC or fl\.Impulse$"):
        check_forcing(fl.Gust(1, 0.1, 1.0))


def test_a_kinds_own_checks_run_in_validation_and_in_the_continuum():
    with pytest.raises(ValueError, match=r"^forcing\[0\]\.frequency=-1\. is not allowed: it must be >= 0$"):
        build_problem(dict(forcing=fl.AC(1, 0.1, -1.0)))
    with pytest.raises(ValueError, match=r"^forcing\[1\]\.duration=0\.01 is not allowed: it must be at least 2 dt"):
        build_problem(dict(forcing=(fl.DC(1, 0.1), fl.Impulse(2, 0.1, 1.0, 0.01, 0.1))))
    with pytest.raises(ValueError, match=r"^forcing\[0\]\.sigma=0\. is not allowed: it must be > 0$"):
        check_forcing(fl.Impulse(1, 0.1, 1.0, 0.5, 0.0))
    with pytest.raises(ValueError, match=r"^forcing\[0\]=3 is not allowed"):
        check_forcing(3)
