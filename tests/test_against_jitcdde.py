"""The Taichi solver against an independent jitcdde integration of the paper's
formulation (t_n as a state with dt_n/dt = U_n / U_{n-1}(t_n)), run here.

Relative error in positions: max |X - X_ref| / max |X_ref| over all saves and
flyers, after 20 leader periods; required <= 1e-6.  jitcdde runs at
atol = rtol = 1e-10 (its own error is ~3e-11, see tests/test_crosscheck.py).
RK4 runs at dt = 0.01 period; Adams-Bashforth 4, whose error constant is about
30 times larger (7e-6 on the cyclic pair at dt = 0.01), at dt = 0.005: two
evaluations per 0.01 period against RK4's four.  ABM6 (one evaluation a step)
runs at dt = 0.01.
"""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.crosscheck import jitcdde_solve

TOLERANCE = 1e-6

DIMLESS = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
CGS = dict(rho=1.0, mu=0.01, chord=3.8, span=7.6)

CASES = {
    # three identical flyers in the open, infinite tau
    "open-three": dict(units="dimensionless", n_flyers=3, spacing=1.25, **DIMLESS),
    # the paper's closed tank: two flyers, tau = 0.5 s, cgs
    "cyclic-pair-cgs": dict(units="cgs", n_flyers=2, spacing=1.2, geometry="cyclic", length=40.0,
                            tau=0.5, mass=20.0, amplitude=2.0, frequency=3.0, **CGS),
    # a single flyer meeting its own wake
    "self-interacting": dict(units="cgs", n_flyers=1, geometry="cyclic", length=30.0, tau=0.5,
                             mass=20.0, amplitude=3.0, frequency=2.5, **CGS),
    # a follower with a phase lag and a larger amplitude, finite tau
    "phase-and-amplitude": dict(units="dimensionless", n_flyers=2, spacing=1.4, tau=1.5,
                                phase=[0.0, 0.9], amplitude_ratio=[1.0, 1.15], **DIMLESS),
    # unequal masses and frequencies with DC and AC forcing
    "forced-heterogeneous": dict(units="dimensionless", n_flyers=3, spacing=1.2,
                                 frequency_ratio=[1.0, 1.02, 0.98], mass_ratio=[1.0, 1.3, 0.8],
                                 forcing="dc-ac", **DIMLESS),
}


def _forcing(kind):
    if kind != "dc-ac":
        return (), ()
    ours = (fl.DC(2, 0.05), fl.AC(1, 0.1, 0.35, 0.3))
    theirs = ({"kind": "DC", "flyer": 2, "force": 0.05},
              {"kind": "AC", "flyer": 1, "amplitude": 0.1, "frequency": 0.35, "phase": 0.3})
    return ours, theirs


@pytest.mark.parametrize("method", ["ab4", "abm6", "rk4"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_positions_match_jitcdde(case, method):
    kw = dict(CASES[case])
    ours_force, their_force = _forcing(kw.pop("forcing", None))
    period = 1.0 / kw["frequency"] if kw["units"] == "cgs" else 1.0
    if kw["units"] == "cgs":
        kw["frequency"] = np.full(kw["n_flyers"], kw["frequency"])
    t_end, every = 20 * period, 0.5 * period
    dt = {"ab4": 0.005, "abm6": 0.01, "rk4": 0.01}[method] * period
    res = fl.simulate(t_end=t_end, dt=dt, save_every=every, method=method, forcing=ours_force, **kw)
    assert res.status[0] == "ok"
    ref = jitcdde_solve(kw.pop("n_flyers"), res.t, forcing=their_force, atol=1e-10, rtol=1e-10, **kw)
    x, x_ref = res.X[0], ref["X"]
    error = np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref))
    assert error <= TOLERANCE, error
    # the speeds too, relative to the speed scale
    assert np.max(np.abs(res.U[0] - ref["U"])) / np.max(np.abs(ref["U"])) <= 1e-4


def test_abm6_reaches_ab4_accuracy_at_two_and_a_half_times_the_step():
    # The README's claim, on the benchmark's system (five flyers, S0 = 7/6)
    # over 20 periods, against jitcdde at a tolerance far below both errors.
    kw = dict(spacing=7 / 6, **DIMLESS)
    ab4 = fl.simulate(n_flyers=5, t_end=20.0, dt=0.01, save_every=0.5, **kw)
    abm6 = fl.simulate(n_flyers=5, t_end=20.0, dt=0.025, save_every=0.5, method="abm6", **kw)
    x_ref = jitcdde_solve(5, ab4.t, atol=1e-11, rtol=1e-11, **kw)["X"]
    error = {name: np.max(np.abs(res.X[0] - x_ref)) / np.max(np.abs(x_ref))
             for name, res in (("ab4", ab4), ("abm6", abm6))}
    assert error["ab4"] > 1e-9           # both far above jitcdde's own error (~3e-11)
    assert error["abm6"] <= error["ab4"], error
