"""flonon_ti.schemes: each formula's order conditions, in exact arithmetic."""

from fractions import Fraction

import pytest

from flonon_ti.schemes import AB4, ABM6, PAST_ORDER, RK4, RK4_TABLEAU, SCHEMES


def exact(weights, denominator):
    return [Fraction(int(w)) / int(denominator) for w in weights]


def quadrature_orders(weights, nodes):
    """Largest p with sum_j w_j tau_j^q = 1/(q+1) for q < p (the step's integral, in units of h)."""
    p = 0
    while p < 20 and sum(w * Fraction(t) ** p for w, t in zip(weights, nodes)) == Fraction(1, p + 1):
        p += 1
    return p


@pytest.mark.parametrize("scheme, n_weights", [(AB4, 4), (ABM6, 6)])
def test_adams_bashforth_predictor_has_its_declared_order(scheme, n_weights):
    # Slopes at t_k, t_{k-1}, ...: tau = 0, -1, ...; exactly the declared order, not more.
    weights = exact(scheme.predictor, scheme.denominator)
    assert len(weights) == n_weights
    assert quadrature_orders(weights, [-j for j in range(n_weights)]) == scheme.order


def test_adams_moulton_corrector_has_order_six():
    # Slopes at t_{k+1}, t_k, ..., t_{k-4}: tau = 1, 0, ..., -4.
    weights = exact(ABM6.corrector, ABM6.denominator)
    assert quadrature_orders(weights, [1 - j for j in range(6)]) == 6


def test_start_up_fills_every_past_slope_the_formula_reads():
    assert AB4.startup_steps == len(AB4.predictor) - 1
    assert ABM6.startup_steps == len(ABM6.predictor) - 1


def test_rk4_tableau_meets_the_fourth_order_conditions():
    c = [Fraction(x) for x in RK4_TABLEAU["c"]]
    a = [[Fraction(x) for x in row] + [Fraction(0)] * (4 - len(row)) for row in RK4_TABLEAU["a"]]
    b = [Fraction(x) / Fraction(RK4_TABLEAU["b_denominator"]) for x in RK4_TABLEAU["b"]]
    assert all(sum(row) == ci for row, ci in zip(a, c))            # rows sum to the nodes
    ac = [sum(a[i][j] * c[j] for j in range(4)) for i in range(4)]
    ac2 = [sum(a[i][j] * c[j] ** 2 for j in range(4)) for i in range(4)]
    aac = [sum(a[i][j] * ac[j] for j in range(4)) for i in range(4)]
    dot = lambda u, v: sum(x * y for x, y in zip(u, v))               # noqa: E731
    conditions = [(sum(b), 1), (dot(b, c), Fraction(1, 2)), (dot(b, [x ** 2 for x in c]), Fraction(1, 3)),
                  (dot(b, ac), Fraction(1, 6)), (dot(b, [x ** 3 for x in c]), Fraction(1, 4)),
                  (dot(b, [x * y for x, y in zip(c, ac)]), Fraction(1, 8)), (dot(b, ac2), Fraction(1, 12)),
                  (dot(b, aac), Fraction(1, 24))]
    assert all(got == want for got, want in conditions)
    assert dot(b, [x ** 4 for x in c]) != Fraction(1, 5)             # and not fifth order
    assert RK4.order == 4


def test_every_scheme_declares_an_observed_order_capped_by_the_past():
    for scheme in SCHEMES.values():
        assert scheme.observed_order == min(scheme.order, PAST_ORDER)
    assert {s.code for s in SCHEMES.values()} == {0, 1, 2}


def test_every_scheme_keeps_the_slopes_its_formulas_read_and_counts_their_bytes():
    from flonon_ti.stepper import SLOPE_RING
    for scheme in SCHEMES.values():
        # The predictor reads f_k (new) and slopes_kept older ones at most; the corrector one fewer.
        assert scheme.slopes_kept >= max(len(scheme.predictor), len(scheme.corrector)) - 1, scheme.name
        assert scheme.slope_bytes >= 8 * scheme.slopes_kept, scheme.name
        if scheme.lockstep:
            assert scheme.slope_bytes >= 8 * SLOPE_RING and SLOPE_RING > scheme.slopes_kept, scheme.name
    assert [s.name for s in SCHEMES.values() if s.lockstep] == ["ab4", "abm6"]


def test_validation_and_its_error_text_name_exactly_the_declared_schemes():
    from flonon_ti.params import PARAMETER, build_problem
    for name in SCHEMES:
        assert build_problem(dict(method=name, t_end=1.0)).method == name
        assert f'"{name}"' in PARAMETER["method"].doc
    with pytest.raises(ValueError, match="^method='ab5' is not allowed: use one of " + ", ".join(map(repr, SCHEMES)) + "$"):
        build_problem(dict(method="ab5"))
