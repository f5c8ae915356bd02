"""Tests of flonon_ti.theory: property tests and checks against the paper's statements.

Numbers quoted from the paper (000_32552610cb05a10e.tex) are marked "paper:".
Checks compare with independent computations (the paper's own algebraic forms,
finite differences, contour integrals), never with earlier output of the module.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flonon_ti import theory as th

TWO_PI = 2.0 * np.pi
SETTINGS = settings(max_examples=40, deadline=None)

f_taus = st.one_of(st.floats(0.1, 100.0), st.just(np.inf))
phases = st.floats(0.0, TWO_PI, exclude_max=True)
kappas = st.floats(0.2, 1.9)


def quadratic_condition(s, f_tau, phase, kappa):
    """Paper Eq. quadraticKappaA, left minus right side."""
    e = np.exp(-s / f_tau)
    return kappa**2 - 2 * kappa * e * np.cos(TWO_PI * s - phase) + e**2 - 1


# ---------------------------------------------------------------- isolated flyer

def test_equilibrium_speed_prefactor_matches_paper():
    # paper Sec. III.A: rho=1, mu=0.01, c=3.8 give U* ~ 21 (C_T/C_D)^{2/3} (A f)^{4/3}
    for a, f, ct, cd in [(1.0, 1.0, 1.0, 1.0), (3.0, 2.5, 1.0, 10.0), (1.7, 3.0, 0.8, 7.0)]:
        u = th.equilibrium_speed(a, f, rho=1.0, mu=0.01, chord=3.8, c_t=ct, c_d=cd)
        assert u / ((ct / cd) ** (2 / 3) * (a * f) ** (4 / 3)) == pytest.approx(21.0, rel=5e-3)


@SETTINGS
@given(st.floats(0.5, 6.0), st.floats(0.5, 10.0), st.floats(0.5, 1.5), st.floats(0.005, 0.02),
       st.floats(1.0, 10.0), st.floats(0.5, 1.5), st.floats(2.0, 20.0))
def test_dimensionless_speed_reduces_to_eq_ueqm(a, f, rho, mu, c, ct, cd):
    re_f = rho * a * f * c / mu
    u_tilde = th.equilibrium_speed_dimensionless(re_f, c_t=ct, c_d=cd)
    assert u_tilde * a * f == pytest.approx(th.equilibrium_speed(a, f, rho, mu, c, ct, cd),
                                            rel=1e-12)
    # Re = Re_f U~ and St = A f / U = Re_f / Re (paper Eq. strouhal)
    re = th.reynolds_number(u_tilde * a * f, rho, mu, c)
    assert re == pytest.approx(re_f * u_tilde, rel=1e-12)
    assert th.strouhal_number(a, f, u_tilde * a * f) == pytest.approx(re_f / re, rel=1e-12)


@SETTINGS
@given(st.floats(0.05, 5.0), st.floats(100.0, 1e4), st.floats(0.1, 1.0), st.floats(0.3, 2.0),
       st.floats(0.5, 2.0))
def test_dimensionless_speed_balances_model(m_star, re_f, a_star, ka, kf):
    # dU/dt = a <V^2> - b U^{3/2} = 0 with V = ka kf cos(...)
    a, b = th.model_coefficients(m_star, re_f, a_star)
    u = th.equilibrium_speed_dimensionless(re_f, amplitude_ratio=ka, frequency_ratio=kf)
    assert a * (ka * kf) ** 2 / 2 == pytest.approx(b * u**1.5, rel=1e-12)


def test_broadcasting_shapes():
    a = np.linspace(1, 3, 4)[:, None]
    f = np.linspace(1, 4, 5)[None, :]
    assert th.equilibrium_speed(a, f).shape == (4, 5)
    s = np.linspace(0.1, 3, 7)
    assert th.spring_constant(s[:, None], np.array([1.5, np.inf])).shape == (7, 2)
    assert np.ndim(th.gain(0.5, 0.1)) == 0


# ---------------------------------------------------------------- equilibria

@SETTINGS
@given(f_taus, phases, kappas, st.floats(1.0, 8.0))
def test_roots_satisfy_equilibrium_condition(f_tau, phase, kappa, s_max):
    stable, unstable = th.equilibrium_spacings(f_tau, s_max, phase, kappa)
    roots = np.concatenate([stable, unstable])
    assert np.all((roots > 0) & (roots <= s_max))
    assert np.all(np.abs(quadratic_condition(roots, f_tau, phase, kappa)) < 1e-10)
    # the law-of-cosines bounds hold at every root (paper Eq. kappaAinequality)
    lower, upper = th.amplitude_ratio_bounds(roots, f_tau)
    assert np.all((lower <= kappa + 1e-12) & (kappa <= upper + 1e-12))
    # Eq. kappaAsoln: physical roots lie on the plus branch; the minus one is never > 0
    plus, minus = th.amplitude_ratio_at_equilibrium(roots, f_tau, phase)
    np.testing.assert_allclose(plus, kappa, atol=1e-8)
    assert np.all(minus <= 1e-12)


@SETTINGS
@given(f_taus, st.floats(1.0, 10.0))
def test_identical_flyer_roots_solve_transcendental_condition(f_tau, s_max):
    # paper Eq. transcendentalS: cos(2 pi S) = exp(-S/f_tau)/2, checked in scaled form
    roots = np.concatenate(th.equilibrium_spacings(f_tau, s_max))
    assert roots.size >= 2 * int(s_max) - 1
    assert np.all(np.abs(np.cos(TWO_PI * roots) - np.exp(-roots / f_tau) / 2) < 1e-10)


@SETTINGS
@given(f_taus, phases, kappas, st.floats(1.0, 8.0))
def test_stable_and_unstable_roots_alternate(f_tau, phase, kappa, s_max):
    stable, unstable = th.equilibrium_spacings(f_tau, s_max, phase, kappa)
    labels = np.concatenate([np.ones(stable.size), np.zeros(unstable.size)])
    order = np.argsort(np.concatenate([stable, unstable]))
    assert np.all(np.diff(labels[order]) != 0)


@SETTINGS
@given(f_taus, phases, kappas, st.floats(1.0, 8.0))
def test_spring_constant_positive_exactly_at_stable_roots(f_tau, phase, kappa, s_max):
    stable, unstable = th.equilibrium_spacings(f_tau, s_max, phase, kappa)
    k_s = th.spring_constant(stable, f_tau, phase, kappa)
    k_u = th.spring_constant(unstable, f_tau, phase, kappa)
    tiny = 1e-9  # only a root at a tangency could have |k| this small
    assert np.all(k_s[np.abs(k_s) > tiny] > 0) and np.all(k_u[np.abs(k_u) > tiny] < 0)
    assert np.all(th.is_stable(stable[np.abs(k_s) > tiny], f_tau, phase, kappa))
    # at a root the paper's reduced stiffness equals the true slope -dF/dS, itself
    # checked against a central difference of the force-spacing curve
    roots = np.concatenate([stable, unstable])
    h = 1e-6
    fd = -(th.force_spacing(roots + h, f_tau, phase, kappa)
           - th.force_spacing(roots - h, f_tau, phase, kappa)) / (2 * h)
    np.testing.assert_allclose(-th.force_spacing_slope(roots, f_tau, phase, kappa), fd,
                               atol=1e-7)
    np.testing.assert_allclose(th.spring_constant(roots, f_tau, phase, kappa), fd, atol=1e-7)


def test_no_decay_limit_gives_one_sixth_and_five_sixths():
    # paper Eq. theorySwithoutPhi: S* = j + 1/6 (stable), j + 5/6 (unstable)
    stable, unstable = th.equilibrium_spacings(np.inf, 10.0)
    np.testing.assert_allclose(stable, np.arange(10) + 1 / 6, atol=1e-14)
    np.testing.assert_allclose(unstable, np.arange(10) + 5 / 6, atol=1e-14)
    # the numerical path for a huge but finite f_tau converges to the same roots
    s2, u2 = th.equilibrium_spacings(1e9, 10.0)
    np.testing.assert_allclose(s2, stable, atol=1e-8)
    np.testing.assert_allclose(u2, unstable, atol=1e-8)


@SETTINGS
@given(phases, st.floats(1e7, 1e9))
def test_no_decay_limit_with_phase(phase, f_tau):
    # paper Eq. theorySwithPhi: S* = j + 1/6 + phi/2pi (stable), j - 1/6 + phi/2pi (unstable)
    s_max = 6.0
    stable, unstable = th.equilibrium_spacings(np.inf, s_max, phase)
    j = np.arange(-2, 9)
    for got, offset in ((stable, 1 / 6), (unstable, -1 / 6)):
        want = j + offset + phase / TWO_PI
        want = want[(want > 0) & (want <= s_max)]
        np.testing.assert_allclose(got, want, atol=1e-12)
    # the numerical branch agrees (roots near the interval ends excluded)
    s_num, u_num = th.equilibrium_spacings(f_tau, s_max, phase)
    inner = lambda r: r[(r > 1e-3) & (r < s_max - 1e-3)]
    np.testing.assert_allclose(inner(s_num), inner(stable), atol=1e-6)
    np.testing.assert_allclose(inner(u_num), inner(unstable), atol=1e-6)


@SETTINGS
@given(st.floats(0.2, 50.0))
def test_paper_stability_inequality_agrees(f_tau):
    # paper Eq. stabilityInequality (finite f_tau, identical flyers)
    stable, unstable = th.equilibrium_spacings(f_tau, 6.0)
    assert np.all(th.stability_ratio(stable) > 1)
    assert np.all(th.stability_ratio(unstable) < 1)


def test_amplitude_ratio_bounds_and_max_spacing():
    s = np.linspace(0.1, 5, 11)
    lower, upper = th.amplitude_ratio_bounds(s, 1.5)
    np.testing.assert_allclose(lower, 1 - np.exp(-s / 1.5))
    np.testing.assert_allclose(upper, 1 + np.exp(-s / 1.5))
    # at the largest admissible spacing kappa_A sits on a bound
    for kappa in (0.6, 1.3):
        s_lim = th.max_spacing_for_amplitude_ratio(kappa, 1.5)
        lo, hi = th.amplitude_ratio_bounds(s_lim, 1.5)
        assert min(abs(lo - kappa), abs(hi - kappa)) < 1e-12
        roots = np.concatenate(th.equilibrium_spacings(1.5, 20.0, 0.0, kappa))
        assert roots.max() <= s_lim + 1e-9
    assert th.max_spacing_for_amplitude_ratio(1.0, 1.5) == np.inf


def test_invalid_arguments_raise():
    with pytest.raises(ValueError, match="f_tau"):
        th.equilibrium_spacings(-1.0, 3.0)
    with pytest.raises(ValueError, match="s_max"):
        th.equilibrium_spacings(1.0, 0.0)
    with pytest.raises(ValueError, match="amplitude_ratio"):
        th.equilibrium_spacings(1.0, 3.0, amplitude_ratio=0.0)
    with pytest.raises(ValueError, match="n_flyers"):
        th.allowed_wave_numbers(1)
    with pytest.raises(ValueError, match="spacing"):
        th.linear_chain(0.16, 1500, 0.375, 1.2)  # 1.2 is not a root for f_tau = inf


def test_self_interacting_spacings_solve_balance():
    s0 = 5.3
    for f_tau in (8.0, np.inf):
        stable, unstable = th.self_interacting_spacings(s0, f_tau, 8.0)
        roots = np.concatenate([stable, unstable])
        e = np.exp(-roots / f_tau)
        np.testing.assert_allclose(1 + e**2 - 2 * e * np.cos(TWO_PI * roots),
                                   (s0 / roots) ** 1.5, atol=1e-10)
        assert stable.size and unstable.size
    # a flyer that meets no wake sits at S0
    assert th.noninteracting_spacing(92.0, 3.0, 2.5) == pytest.approx(
        2.5 * 92.0 / th.equilibrium_speed(3.0, 2.5))


# ---------------------------------------------------------------- strength of bonds

def test_bond_strengths_no_decay_closed_form():
    # f_tau = inf: F = cos(2 pi S) - 1/2, max 1/2 at S = j, min -3/2 at S = j + 1/2
    b = th.bond_strengths(np.inf, n_states=3)
    j = np.arange(1, 4)
    np.testing.assert_allclose(b.spacing, j + 1 / 6, atol=1e-12)
    np.testing.assert_allclose(b.compressive_spacing, j, atol=1e-9)
    np.testing.assert_allclose(b.tensile_spacing, j + 0.5, atol=1e-9)
    np.testing.assert_allclose(b.compressive_strength, 0.5, atol=1e-12)
    np.testing.assert_allclose(b.tensile_strength, -1.5, atol=1e-12)
    np.testing.assert_allclose(b.compressive_strain, (j - (j + 1 / 6)) / (j + 1 / 6), atol=1e-9)
    np.testing.assert_allclose(b.tensile_strain, (1 / 3) / (j + 1 / 6), atol=1e-9)


def test_bond_strains_against_paper():
    # paper Secs. III.C and conclusions: compressive strains "up to approximately 20%",
    # tensile strains "about 10%" -- numerical values (A = 1.7 cm, f = 3 Hz, tau = 0.5 s,
    # so f tau = 1.5); the paper adds that the steady theory overestimates the tensile
    # strains by about 60%.
    b = th.bond_strengths(1.5, n_states=1)
    # The theory reproduces the compressive figure: -18.3% at the first bond.
    assert -0.22 < b.compressive_strain[0] < -0.16
    # The theory's tensile strain is 21.6%.  The paper's numbers agree with each other: a
    # numerical strength 40% below the theory's 0.4394 F0 (0.264 F0) gives a static strain of
    # 8.7% ("about 10%"), and (21.6 - 8.7)/21.6 = 60%.  What differs is the model's bond,
    # which breaks near the theory's strength (experiments/PAPER.md, the Fig. 6 rows).
    assert 0.18 < b.tensile_strain[0] < 0.25
    # Without wake decay the first bond gives -1/7 (~14%) and +2/7 (~29%).
    b_inf = th.bond_strengths(np.inf, n_states=1)
    assert b_inf.compressive_strain[0] == pytest.approx(-1 / 7, abs=1e-9)
    assert b_inf.tensile_strain[0] == pytest.approx(2 / 7, abs=1e-9)


@SETTINGS
@given(st.one_of(st.floats(0.3, 30.0), st.just(np.inf)), phases, st.floats(0.7, 1.3))
def test_bond_strengths_are_extrema(f_tau, phase, kappa):
    b = th.bond_strengths(f_tau, n_states=2, phase=phase, amplitude_ratio=kappa)
    for s_star, s_c, s_t in zip(b.spacing, b.compressive_spacing, b.tensile_spacing):
        assert s_c < s_star < s_t
        assert abs(th.force_spacing_slope(s_c, f_tau, phase, kappa)) < 1e-9
        assert abs(th.force_spacing_slope(s_t, f_tau, phase, kappa)) < 1e-9
        grid = np.linspace(s_c - 0.05, s_t + 0.05, 401)
        f = th.force_spacing(grid, f_tau, phase, kappa)
        near_c, near_t = grid < s_star, grid > s_star
        assert th.force_spacing(s_c, f_tau, phase, kappa) >= f[near_c].max() - 1e-12
        assert th.force_spacing(s_t, f_tau, phase, kappa) <= f[near_t].min() + 1e-12
    assert np.all(b.compressive_strength > 0) and np.all(b.tensile_strength < 0)


# ---------------------------------------------------------------- resonance, damping, gain

CGS = dict(span=7.6, rho=1.0, mu=0.01, chord=3.8, c_t=1.0, c_d=10.0)


def _first_bond(f_tau):
    stable, unstable = th.equilibrium_spacings(f_tau, 3.0)
    return stable[stable > unstable.min()][0]  # the S ~ 1 + 1/6 state


def test_resonant_frequency_scales_as_inverse_sqrt_mass():
    s = _first_bond(1.25)
    f1 = th.resonant_frequency(10.0, 3.0, 2.5, s, 1.25, **CGS)
    f4 = th.resonant_frequency(40.0, 3.0, 2.5, s, 1.25, **CGS)
    assert f1 / f4 == pytest.approx(2.0, rel=1e-12)
    # independent evaluation of paper Eq. fRresonance
    u = (3.8 / 0.01) ** (1 / 3) * (1 / 20) ** (2 / 3) * (np.pi * 3.0 * 2.5) ** (4 / 3)  # Eq. Ueqm
    lam = u / 2.5
    f0 = 1.0 * 1.0 * 3.8 * 7.6 * (np.pi * 3.0 * 2.5) ** 2 / 2
    e = np.exp(-s / 1.25)
    k_hat = f0 * (TWO_PI * np.sin(TWO_PI * s) - np.cos(TWO_PI * s) / 1.25) * e
    assert f1 == pytest.approx(np.sqrt(k_hat / (lam * 10.0)) / TWO_PI, rel=1e-12)


def test_five_flyer_resonance_mass():
    # paper Sec. III.D: f_R = 0.77 Hz for f = 2.5 Hz (tau = 0.5 s); the mass is not
    # stated, so invert the formula and check the round trip.  A = 3 cm, c = 3.8 cm is
    # only a test case of the inversion (it gives M* = 0.267): the experiments model
    # Fig. 9 with the baseline foil (A = 1.5 cm, c = 4.0 cm, M* = 0.16, f_R = 0.762 Hz;
    # experiments/PAPER.md).
    s = _first_bond(1.25)
    mass = th.mass_for_resonance(0.77, 3.0, 2.5, s, 1.25, **CGS)
    assert th.resonant_frequency(mass, 3.0, 2.5, s, 1.25, **CGS) == pytest.approx(0.77, rel=1e-12)
    m_star = mass / (CGS["rho"] * CGS["chord"] ** 2 * CGS["span"])
    re_f = th.flapping_reynolds_number(3.0, 2.5)
    assert th.m_star_for_resonance(0.77 / 2.5, re_f, 3.0 / 3.8, s, 1.25) == pytest.approx(
        m_star, rel=1e-12)


@SETTINGS
@given(st.floats(1.0, 200.0), st.floats(0.5, 5.0), st.floats(0.5, 5.0),
       st.one_of(st.floats(0.5, 20.0), st.just(np.inf)), st.floats(2.0, 12.0))
def test_cgs_and_dimensionless_forms_agree(mass, a, f, f_tau, span):
    s = _first_bond(f_tau)
    cgs = dict(CGS, span=span)
    m_star = mass / (cgs["rho"] * cgs["chord"] ** 2 * span)
    re_f = th.flapping_reynolds_number(a, f)
    a_star = a / cgs["chord"]
    fr = th.resonant_frequency(mass, a, f, s, f_tau, **cgs)
    assert fr / f == pytest.approx(
        th.resonant_frequency_dimensionless(m_star, re_f, a_star, s, f_tau), rel=1e-10)
    zeta = th.damping_ratio(mass, a, f, s, f_tau, **cgs)
    assert zeta == pytest.approx(
        th.damping_ratio_dimensionless(m_star, re_f, a_star, s, f_tau), rel=1e-10)
    # the paper's Eq. zeta is the damping coefficient c; zeta = c / (2 M omega_0)
    c_paper = 0.75 * 10.0 * span * np.sqrt(1.0 * 0.01 * 3.8 * th.equilibrium_speed(a, f))
    assert zeta == pytest.approx(c_paper / (2 * mass * TWO_PI * fr), rel=1e-10)
    # normalised stiffness k_bar = k c / F0 (Fig. 6b)
    k = th.dimensional_spring_constant(a, f, s, f_tau, **cgs)
    f0 = th.reference_force(a, f, span=span)
    assert th.normalized_spring_constant(a, f, s, f_tau) == pytest.approx(k * 3.8 / f0, rel=1e-12)


@SETTINGS
@given(st.floats(0.01, 0.7))
def test_gain_low_frequency_limit_and_paper_form(zeta):
    assert th.gain(0.0, zeta) == 1.0
    assert th.gain(1e-7, zeta) == pytest.approx(1.0, abs=1e-12)
    w = np.linspace(0.01, 3, 50)
    paper = 1 / (w * np.sqrt((2 * zeta) ** 2 + (1 - w**2) ** 2 / w**2))
    np.testing.assert_allclose(th.gain(w, zeta), paper, rtol=1e-12)


@SETTINGS
@given(st.floats(0.0, 3.0), st.floats(0.01, 1.0))
def test_gain_exceeds_one_below_threshold(w, zeta):
    w_c = th.amplification_threshold(zeta)
    if abs(w - w_c) > 1e-6 and w > 1e-6:
        assert (th.gain(w, zeta) > 1) == (w**2 < 2 * (1 - 2 * zeta**2))
        assert (th.gain(w, zeta) > 1) == (w < w_c)


@SETTINGS
@given(st.floats(0.02, 0.69))
def test_gain_peak_location(zeta):
    w = np.linspace(0, 2, 200001)
    i = np.argmax(th.gain(w, zeta))
    w_peak, g_peak = th.gain_peak(zeta)
    assert w[i] == pytest.approx(np.sqrt(1 - 2 * zeta**2), abs=1e-4)
    assert w_peak == pytest.approx(w[i], abs=1e-4)
    assert g_peak == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-12)
    assert w_peak < th.amplification_threshold(zeta)


# ---------------------------------------------------------------- diodic chain (Sec. V.B)

def test_allowed_wave_numbers_three_flyers():
    # paper: for N = 3 the wave numbers are pi, 3 pi/4 and pi/4 (units 1/lambda)
    np.testing.assert_allclose(th.allowed_wave_numbers(3), [np.pi / 4, 3 * np.pi / 4, np.pi])


@pytest.mark.parametrize("n", range(2, 9))
def test_allowed_wave_numbers_zero_the_paper_determinant(n):
    def det(q):
        return (np.cos(q) * (np.sin((n + 1) * q) - np.sin((n - 1) * q))
                - np.sin(q) * (np.cos((n + 1) * q) - np.cos((n - 1) * q)))

    q = th.allowed_wave_numbers(n)
    assert q.size == n and np.all((q > 0) & (q <= np.pi))
    assert np.all(np.abs(det(q)) < 1e-12)
    grid = np.linspace(1e-9, np.pi - 1e-9, 100001)
    assert np.count_nonzero(np.diff(np.sign(det(grid)))) == n - 1  # plus the root at pi


def test_dispersion_and_group_speed_against_paper_closed_form():
    theta = np.linspace(0.05, np.pi, 60)
    omega0, lam = 1.7, 2.3
    omega = th.dispersion(theta, omega0)
    np.testing.assert_allclose(omega**2, omega0**2 * (1 - np.exp(1j * theta)), rtol=1e-12)
    assert np.all(omega.imag < 0)  # modes in (0, pi) grow in time
    # paper Eq. uwave
    alpha, beta = 1 - np.cos(theta), -np.sin(theta)
    r = np.sqrt(alpha**2 + beta**2)
    x = np.sqrt(r) * np.cos(np.arctan(beta / alpha) / 2)
    y = np.sqrt(r) * np.sin(np.arctan(beta / alpha) / 2)
    paper = lam / (2 * r) * omega0 * (np.sin(theta) * x - np.cos(theta) * y)
    got = th.group_speed(theta, omega0, lam)
    np.testing.assert_allclose(got, paper, rtol=1e-12)
    # and a central difference of Re(Omega) in q = theta / lam
    h = 1e-6
    fd = (th.dispersion(theta + h, omega0).real - th.dispersion(theta - h, omega0).real) / (2 * h)
    np.testing.assert_allclose(got, lam * fd, rtol=1e-7, atol=1e-9)  # U_wave changes sign


# ---------------------------------------------------------------- linearised delayed chain

BASE = dict(m_star=0.16, re_f=1500.0, a_star=0.375)  # paper Sec. V baseline


def _baseline_chain(f_tau=np.inf):
    return th.linear_chain(**BASE, spacing=_first_bond(f_tau), f_tau=f_tau)


@pytest.mark.parametrize("f_tau", [1.5, np.inf])
def test_linear_chain_matches_bond_theory(f_tau):
    chain = _baseline_chain(f_tau)
    s = chain.delay
    fr = th.resonant_frequency_dimensionless(**BASE, spacing=s, f_tau=f_tau)
    assert chain.natural_frequency == pytest.approx(TWO_PI * fr, rel=1e-12)
    assert chain.damping_ratio == pytest.approx(
        th.damping_ratio_dimensionless(**BASE, spacing=s, f_tau=f_tau), rel=1e-12)


def test_linearised_delay_matches_exact_passage_time():
    # X_{n-1}(t - Delta) = X_n(t) solved exactly for small displacements; the linear
    # theory says Delta = S* + [u_{n-1}(t - S*) - u_n(t)] / U*.
    from scipy.optimize import brentq
    chain = _baseline_chain()
    u_star, s_star, eps = chain.speed, chain.delay, 1e-6
    up = lambda t: eps * np.sin(2.1 * t + 0.3)
    me = lambda t: eps * np.cos(1.3 * t)
    for t in np.linspace(0, 5, 11):
        delta = brentq(lambda d: u_star * (t - d) + up(t - d) - (u_star * t - u_star * s_star
                                                                   + me(t)), 0.5, 2.0, xtol=1e-15)
        linear = s_star + (up(t - s_star) - me(t)) / u_star
        assert abs(delta - linear) < 1e-3 * eps  # second-order remainder


def test_open_chain_transfer_function():
    chain = _baseline_chain()
    assert th.transfer_function(0.0, chain) == pytest.approx(1.0, abs=1e-15)
    w = np.linspace(0, 3 * chain.natural_frequency, 200)
    # the delay is a pure phase: |H(i w)| is the paper's driven-oscillator gain
    np.testing.assert_allclose(np.abs(th.transfer_function(1j * w, chain)),
                               th.gain(w / chain.natural_frequency, chain.damping_ratio),
                               rtol=1e-12)
    growth = th.open_chain_growth(chain)
    w_peak, g_peak = th.gain_peak(chain.damping_ratio)
    assert growth.peak_gain == pytest.approx(g_peak, rel=1e-10)
    assert growth.peak_frequency == pytest.approx(w_peak * chain.natural_frequency, rel=1e-5)
    assert growth.spatial_growth_rate == pytest.approx(np.log(g_peak), rel=1e-9)
    root = growth.follower_root
    assert abs(root**2 + chain.damping * root + chain.stiffness) < 1e-10
    assert root.real == pytest.approx(-chain.damping / 2)
    assert 0 < growth.relative_speed <= 1
    # group delay against a numerical derivative of the unwrapped phase
    w = np.linspace(0.2, 5, 400)
    phase = np.unwrap(np.angle(th.transfer_function(1j * w, chain)))
    np.testing.assert_allclose(th.group_delay(w[1:-1], chain),
                               -(phase[2:] - phase[:-2]) / (w[2:] - w[:-2]), rtol=1e-4)


def test_ring_without_delay_reproduces_diodic_dispersion():
    k = 2.7
    chain = th.LinearChain(stiffness=k, damping=0.0, delay=0.0, speed=1.0)
    q = np.linspace(0.1, np.pi, 25)
    omega = th.dispersion(q, np.sqrt(k))
    p = th.chain_characteristic(1j * omega, chain, "ring", q)
    assert np.all(np.abs(p) < 1e-12)
    for qi, om in zip(q, omega):
        roots = th.ring_roots(chain, qi)
        assert np.min(np.abs(roots - 1j * om)) < 1e-12


def test_ring_roots_converge_to_no_delay_roots():
    k, g = 3.0, 0.4
    no_delay = th.ring_roots(th.LinearChain(k, g, 0.0, 1.0), 1.0)
    small = th.ring_roots(th.LinearChain(k, g, 1e-6, 1.0), 1.0)
    for r in no_delay:
        assert np.min(np.abs(small - r)) < 1e-4


def _roots_in_right_half_plane(chain, q, sigma):
    """Argument principle on a rectangle enclosing every root with Re s > sigma."""
    big = 3 * (chain.damping + 2 * np.sqrt(chain.stiffness)) + 1
    n = 40001
    edges = [np.linspace(sigma - 1j * big, big - 1j * big, n),
             np.linspace(big - 1j * big, big + 1j * big, n),
             np.linspace(big + 1j * big, sigma + 1j * big, n),
             np.linspace(sigma + 1j * big, sigma - 1j * big, n)]
    path = np.concatenate(edges)
    angle = np.unwrap(np.angle(th.chain_characteristic(path, chain, "ring", q)))
    return int(round((angle[-1] - angle[0]) / TWO_PI))


@pytest.mark.parametrize("chain, q", [
    (th.LinearChain(8.8, 1.2, 7 / 6, 7.1), np.pi / 2),
    (th.LinearChain(8.8, 1.2, 7 / 6, 7.1), 0.3),
    (th.LinearChain(4.0, 3.0, 1.0, 1.0), 0.5),
    (th.LinearChain(20.0, 0.5, 2.2, 1.0), 2.5),
])
def test_ring_roots_complete_in_right_half_plane(chain, q):
    sigma = 1e-3
    roots = th.ring_roots(chain, q)
    assert np.all(np.abs(th.chain_characteristic(roots, chain, "ring", q))
                  < 1e-9 * (1 + np.abs(roots) ** 2))
    assert np.all(np.diff(roots.real) <= 1e-12)  # rightmost first
    assert np.count_nonzero(roots.real > sigma) == _roots_in_right_half_plane(chain, q, sigma)


def test_ring_uniform_shift_is_neutral():
    chain = _baseline_chain()
    roots = th.ring_roots(chain, 0.0)
    assert np.min(np.abs(roots)) < 1e-12  # u_n = const solves the ring equations
    rates = th.ring_growth_rate(chain, th.ring_wave_numbers(4))
    assert rates.shape == (4,) and rates[0] >= -1e-12
