"""fl.theory's steady theory against the solver (issue: theory against the solver)."""

import numpy as np
import pytest

import flonon_ti as fl

th = fl.theory


@pytest.mark.parametrize("f_tau", [np.inf, 1.5])
def test_pair_mean_spacing_matches_theory_for_first_three_states(f_tau):
    stable, _ = th.equilibrium_spacings(f_tau, 3.5)
    stable = stable[stable > 0.5][:3]                   # j = 1, 2, 3
    res = fl.simulate(n_flyers=2, t_end=80.0, dt=0.01, save_every=0.01, tau=f_tau, spacing=stable[:, None],
                      separation_spacing=4.5)
    assert list(res.status) == ["ok"] * 3
    tail = res.t >= 40.0
    # S = <g> f / <U_1>: the time-averaged upstream speed, as the paper reports it
    spacing = (res.X[:, tail, 0] - res.X[:, tail, 1]).mean(axis=1) / res.U[:, tail, 0].mean(axis=1)
    assert np.all(np.abs(spacing / stable - 1) < 0.01), (spacing, stable)


def test_stiffness_from_one_dc_ensemble_matches_spring_constant():
    forces = np.linspace(-0.1, 0.1, 9)                 # units of F0, on the follower
    res = fl.simulate(n_flyers=2, t_end=100.0, dt=0.01, save_every=0.01, spacing=7 / 6,
                      forcing=(fl.DC(2, forces),))
    tail = res.t >= 60.0
    spacing = (res.X[:, tail, 0] - res.X[:, tail, 1]).mean(axis=1) / res.U[:, tail, 0].mean(axis=1)
    k_sim = -np.polyfit(spacing, forces, 1)[0]          # F = -k (S - S*)
    k_theory = th.spring_constant(7 / 6, np.inf)
    assert abs(k_sim / k_theory - 1) < 0.05, (k_sim, k_theory)


def test_ac_forced_pair_resonates_near_f_r():
    f_r = th.resonant_frequency_dimensionless(0.16, 1500.0, 0.375, 7 / 6, np.inf)
    zeta = th.damping_ratio_dimensionless(0.16, 1500.0, 0.375, 7 / 6, np.inf)
    w = np.linspace(0.5, 1.5, 21)
    freq = np.concatenate([[0.0], w * f_r])             # formation 0: unforced reference
    amplitude = np.where(freq > 0, 0.005, 0.0)
    res = fl.simulate(n_flyers=2, t_end=150.0, dt=0.01, save_every=0.1, spacing=7 / 6,
                      forcing=(fl.AC(1, amplitude, freq),))
    tail = res.t >= 75.0
    dx = res.X[1:, tail, :] - res.X[:1, tail, :]         # the paper's Delta X_n
    gain = dx[:, :, 1].std(axis=1) / dx[:, :, 0].std(axis=1)
    w_peak, g_peak = th.gain_peak(zeta)
    assert abs(w[np.argmax(gain)] - w_peak) <= 0.1
    assert abs(gain.max() / g_peak - 1) < 0.05
