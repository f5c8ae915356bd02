"""Every invalid argument raises ValueError naming the parameter, before any kernel runs."""

import math

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.params import build_problem

BASE = dict(n_flyers=3, t_end=1.0, dt=0.01, save_every=0.1)


def problem(**kw):
    return build_problem({**BASE, **kw})


CASES = [
    ("mass", dict(units="cgs", mass=-1.0, amplitude=2.0, frequency=3.0)),
    ("mass_ratio", dict(mass_ratio=[1.0, 0.0, 1.0])),
    ("m_star", dict(m_star=0.0)),
    ("dt", dict(dt=0.0)),
    ("dt", dict(dt=-0.01)),
    ("t_end", dict(t_end=-1.0)),
    ("t_end", dict(t_end=1.005)),          # not a multiple of dt
    ("chord", dict(units="cgs", chord=0.0, mass=5.0, amplitude=2.0, frequency=3.0)),
    ("re_f", dict(re_f=float("nan"))),
    ("a_star", dict(a_star=float("inf"))),
    ("spacing", dict(spacing=float("nan"))),
    ("phase", dict(phase=float("inf"))),
    ("tau", dict(tau=float("nan"))),
    ("n_flyers", dict(n_flyers=0)),
    ("n_flyers", dict(n_flyers=2.5)),
    ("geometry", dict(geometry="ring")),
    ("units", dict(units="SI")),
    ("length", dict(geometry="cyclic")),                      # cyclic without a length
    ("length", dict(geometry="cyclic", length=5.0)),          # shorter than the formation
    ("spacing", dict(spacing=0.0)),
    ("spacing", dict(spacing=-1.0)),
    ("forcing[0].flyer", dict(forcing=(fl.DC(4, 0.1),))),     # no flyer 4
    ("forcing[0].flyer", dict(forcing=(fl.AC(0, 0.1, 0.5),))),
    ("forcing[0].duration", dict(forcing=(fl.Impulse(1, 0.1, 0.5, 0.001, 0.01),))),
    ("amplitude_ratio", dict(amplitude_ratio=np.ones((2, 4)))),  # wrong shape (E, 4) for N = 3
    ("m_star", dict(m_star=np.ones((2, 2)))),                 # formation argument 2-D
    ("spacing", dict(spacing=np.ones((3, 2)), m_star=np.ones(4))),  # E = 3 against E = 4
    ("save_every", dict(save_every=0.015)),
    ("on_collision", dict(on_collision="bounce")),
    ("method", dict(method="abm4")),
    ("re_f", dict(units="cgs", re_f=100.0, mass=5.0, amplitude=2.0, frequency=3.0)),  # other system
    ("rho", dict(rho=1.0)),                                   # cgs name, dimensionless call
    ("speed", dict(speed=-1.0)),
    ("collision_spacing", dict(collision_spacing="touch")),
    ("bogus", dict(bogus=1)),
    ("t_end", dict(t_end="60")),                              # a string is not a number
    ("m_star", dict(m_star=True)),                            # nor a boolean
    ("m_star", dict(m_star=0.16 + 0.01j)),                    # complex: the imaginary part would be lost
    ("phase", dict(phase=np.array([0.0, 1j, 0.0]))),
    ("mass_ratio", dict(mass_ratio=[1.0, True, 1.0])),
    ("t_end", dict(t_end=[60, 30])),                          # one duration
    ("dt", dict(dt=1e-300)),                                  # 10^300 steps
    ("spacing", dict(spacing=1e5)),                           # separates at once; a 0.9 GiB history
    ("forcing[0].force", dict(forcing=(fl.DC(2, "0.1"),))),
]


@pytest.mark.parametrize("name,kw", CASES, ids=[f"{i}-{c[0]}" for i, c in enumerate(CASES)])
def test_invalid_argument_names_the_parameter(name, kw):
    with pytest.raises(ValueError) as info:
        problem(**kw)
    assert "\n" not in str(info.value) and len(str(info.value)) < 400, str(info.value)
    assert name in str(info.value)


def test_error_comes_before_any_kernel(monkeypatch):
    # simulate() must validate before touching the stepping kernel.
    import flonon_ti.ensemble as ensemble
    called = []
    monkeypatch.setattr(ensemble, "advance", lambda *a, **k: called.append(1))
    with pytest.raises(ValueError):
        fl.simulate(**BASE, spacing=-1.0)
    assert not called


def test_valid_shapes_broadcast():
    p = problem(m_star=np.array([0.1, 0.2]), amplitude_ratio=np.array([[1.0], [1.1]]),
                phase=np.array([0.0, 0.1, 0.2]), spacing=np.array([[1.2, 1.3], [1.1, 1.4]]))
    assert p.n_formations == 2 and p.n_flyers == 3
    assert math.isclose(p.flyer[1, 2, 1], 1.1)
    assert np.allclose(-p.theta0[0], [0.0, 0.1, 0.2])


def test_one_dimensional_spacing_is_per_bond():
    # n_flyers=3: a 1-D spacing of length N-1 = 2 gives each bond its own S0 (one formation).
    p = problem(spacing=[1.2, 1.3])
    u = p.u0[0, 0]
    assert p.n_formations == 1
    assert p.per_formation["spacing"].tolist() == [[1.2, 1.3]]
    # Positions from S0 in upstream wavelengths U0 / f (f = 1): X_2 = -1.2 U0, X_3 = -(1.2 + 1.3) U0.
    assert np.allclose(p.x0[0], [0.0, -1.2 * u, -2.5 * u], rtol=0, atol=1e-14)


def test_per_formation_spacing_is_a_column():
    p = problem(spacing=[[1.2], [1.3]])
    assert p.n_formations == 2
    assert p.per_formation["spacing"].tolist() == [[1.2, 1.2], [1.3, 1.3]]
    p = problem(spacing=np.array([[1.2, 1.5], [1.3, 1.6]]), m_star=[0.1, 0.2])
    assert p.per_formation["spacing"].tolist() == [[1.2, 1.5], [1.3, 1.6]]


@pytest.mark.parametrize("n,spacing", [(3, [1.2, 1.3, 1.4]), (2, [1.2, 1.3]), (3, np.ones((2, 3))),
                                       (3, np.ones((2, 2, 1)))])
def test_spacing_of_another_shape_names_both_shapes(n, spacing):
    with pytest.raises(ValueError) as info:
        problem(n_flyers=n, spacing=spacing)
    text = str(info.value)
    assert text.startswith("spacing=")
    assert f"({n - 1},)" in text and "(E, 1)" in text
