"""The validation experiments (paper Sec. III, Figs. 3-11) at quick size.

Each experiment runs once per session through ``flonon_ti.experiments.registry.reproduce``;
its JSON numbers are checked against the paper's statements and against
``fl.theory`` evaluated here, never against earlier output of the experiment.
Tolerances are far below the size of what they guard (e.g. 0.1 on a lattice
spacing whose neighbouring states are 1 apart).
"""

import math
import os

import h5py
import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.experiments import _common as C
from flonon_ti.experiments import registry

OURS = ("five", "gain", "pair", "pair_force", "pair_kinematics", "self_interacting", "solo")


# ---- files and registry -------------------------------------------------------------

def test_registered_one_per_line_sorted():
    assert set(OURS) <= set(registry.names())
    assert list(registry.EXPERIMENTS) == sorted(registry.EXPERIMENTS)


@pytest.mark.parametrize("name", OURS)
def test_files_are_written_and_self_describing(name, reproduced, check_experiment_outputs):
    numbers, out = reproduced(name)
    # Quick sizes take a few seconds once compiled; the bound leaves room for a cold kernel
    # cache on a loaded machine.
    stored, h5 = check_experiment_outputs(name, out, runtime_limit_s=120.0)
    with h5py.File(h5, "r") as f:
        assert f.attrs["format_version"] == fl.store.FORMAT_VERSION
    # plot() and headline() read only the file: run them again from it.
    module = registry.load_module(name)
    again = module.headline(h5)
    for key, value in again.items():
        assert value == pytest.approx(stored[key], nan_ok=True)
    module.plot(h5, os.path.join(out, "again.png"))


# ---- Fig. 3: isolated flyer -----------------------------------------------------------

def test_solo_matches_equilibrium_speed_and_strouhal_range(reproduced):
    n, _ = reproduced("solo")
    assert n["n_not_ok"] == 0
    # Paper: "The observed values are between 0.1 and 0.5".
    assert 0.1 <= n["St_min"] < n["St_max"] <= 0.5
    # Terminal speed vs U* (Eq. Ueqm): within 0.5 % (the flapping ripple of U makes it ~0.3 %).
    assert n["max_rel_err_U_vs_Ustar"] < 5e-3
    # U ~ K (A f)^(4/3), K = (rho c/mu)^(1/3) (C_T/(2 C_D))^(2/3) pi^(4/3) ~ 21 (C_T/C_D)^(2/3).
    assert n["speed_exponent"] == pytest.approx(4 / 3, abs=5e-3)
    k = (C.RHO * C.CHORD / C.MU) ** (1 / 3) * (C.C_T / (2 * C.C_D)) ** (2 / 3) * math.pi ** (4 / 3)
    assert n["speed_prefactor"] == pytest.approx(k, rel=0.01)
    assert n["speed_prefactor"] == pytest.approx(21 * (C.C_T / C.C_D) ** (2 / 3), rel=0.01)


# ---- Fig. 4: self-interacting flyer -------------------------------------------------

def test_self_interacting_hysteresis_and_coexisting_states(reproduced):
    n, _ = reproduced("self_interacting")
    assert n["sweep_ok"] == 1 and n["n_ensemble_not_ok"] == 0
    # Paper: "the system displays multiple hysteresis loops".
    assert n["n_hysteresis_loops"] >= 2
    assert n["n_jumps_up"] >= 2 and n["n_jumps_down"] >= 2
    # Paper: "coexistence of up to four stable S* values for the same frequency".
    assert n["max_coexisting_states"] == 4
    # Paper: the ensemble finds a state near 7 + 1/6.
    assert n["found_state_near_7_1_6"] == 1
    # The fast plateau at the top of the sweep against the steady theory (branches ~1 apart).
    from flonon_ti.experiments import self_interacting as si
    f_top = si.QUICK["sweep_f_max"]
    s0 = fl.theory.noninteracting_spacing(si.LENGTH, si.AMPLITUDE, f_top)
    stable, _ = fl.theory.self_interacting_spacings(s0, f_top * C.TAU, 12.0)
    assert n["S_top"] == pytest.approx(stable[np.argmin(np.abs(stable - n["S_top"]))], abs=0.02)
    assert n["S_top"] == pytest.approx(2 + 1 / 6, abs=0.25)    # the j = 2 lattice state
    assert n["sweep_median_dev_from_theory"] < 0.03
    assert n["steady_states_max_dev_from_theory"] < 0.02


# ---- Fig. 5: identical pair ---------------------------------------------------------

def test_pair_states_and_speed(reproduced):
    n, _ = reproduced("pair")
    assert n["n_not_ok"] == 0
    assert n["fraction_in_expected_state"] == 1
    for j in (1, 2, 3):
        # Paper: S near j + 1/6 (tau -> inf) ...
        assert n[f"S_state_{j}"] == pytest.approx(j + 1 / 6, abs=0.1)
        # ... and the finite-tau roots of cos(2 pi S) = e^{-S/(f tau)}/2, averaged over f = 2, 3, 4 Hz.
        roots = []
        for f in (2.0, 3.0, 4.0):
            stable, _ = fl.theory.equilibrium_spacings(f * C.TAU, j + 1.0)
            roots.append(stable[np.argmin(np.abs(stable - (j + 1 / 6)))])
        assert n[f"S_state_{j}"] == pytest.approx(np.mean(roots), abs=0.015)
    # Paper: the pair flies at the isolated speed (small deviations at the largest gaps).
    assert n["max_abs_U_over_Ustar_minus_1"] < 0.02
    assert n["median_abs_U_over_Ustar_minus_1"] < 2e-3


# ---- Fig. 6: restoring force ----------------------------------------------------------

def test_pair_force_strength_strain_and_stiffness(reproduced):
    n, _ = reproduced("pair_force")
    b = fl.theory.bond_strengths(3.0 * C.TAU, 3)
    # The Ramananarivo foil at the caption's A = 1.7 cm, f = 3 Hz: lambda/c = U*/(f c) = 3.48 (caption: 3.2).
    u = fl.theory.equilibrium_speed(1.7, 3.0, C.RHO, C.MU, 3.8, C.C_T, C.C_D)
    assert n["wavelength_over_chord"] == pytest.approx(u / (3.0 * 3.8), rel=1e-9)
    assert n["wavelength_over_chord"] == pytest.approx(3.48, abs=0.01)
    for j in (1, 2, 3):
        k = fl.theory.spring_constant(b.spacing[j - 1], 3.0 * C.TAU)
        assert n[f"k_state_{j}"] == pytest.approx(k, rel=0.03)
        assert n[f"S_star_state_{j}"] == pytest.approx(b.spacing[j - 1], abs=0.01)
        # Quasi-static ramp: the steady theory's strengths (the maxima of Eq. eqmF).
        assert n[f"ramp_compressive_strength_state_{j}"] == pytest.approx(b.compressive_strength[j - 1], rel=0.05)
        assert n[f"ramp_tensile_strength_state_{j}"] == pytest.approx(-b.tensile_strength[j - 1], rel=0.05)
        # Step load from t = 0 (the paper's Eq. dcperturbation): the overshoot can only break a bond
        # at or below its static strength.
        assert n[f"compressive_strength_state_{j}"] <= b.compressive_strength[j - 1] * 1.01
        assert n[f"tensile_strength_state_{j}"] <= -b.tensile_strength[j - 1] * 1.01
    # Paper: compressive strains up to about 20 %; the step load breaks the first bond earlier than
    # the ramp, whose strain is the steady theory's (18 %).
    assert n["compressive_strain"] == pytest.approx(0.20, abs=0.06)
    assert n["ramp_compressive_strain"] == pytest.approx(-b.compressive_strain[0], abs=0.02)
    assert n["compressive_strain"] < n["ramp_compressive_strain"]
    # Tensile: the paper's numerics ~10 %, its theory (22 %) overestimating them; the step load lies between.
    assert n["ramp_tensile_strain"] == pytest.approx(b.tensile_strain[0], abs=0.03)
    assert 0.10 < n["tensile_strain"] < n["ramp_tensile_strain"]
    # Paper: under the loads the pair flies within 0.1 % of U*.
    assert n["max_abs_U_over_Ustar_minus_1"] < 1e-3
    # Stiffness over the (f, A) grid against Eq. DeltaTSstarAndSpringConst.
    assert n["k_rel_err_max"] < 0.03
    assert n["max_force_residual_vs_theory"] < 0.02


# ---- Figs. 7-8: distinct kinematics -------------------------------------------------

def test_pair_kinematics_states_phase_and_bounds(reproduced):
    n, _ = reproduced("pair_kinematics")
    # Paper: five distinct states (separation, stable position, stable cycle, unstable position, collision).
    assert n["n_states_found"] == 5
    # Paper: with f2 = f1 and A2/A1 in [0.4, 1.6] the follower finds stable positions.
    assert n["fraction_stable_at_equal_frequency"] == 1
    # Paper: S*(phi) ~ j + 1/6 + phi/2pi, slope 1.
    assert n["phase_slope"] == pytest.approx(1.0, abs=0.05)
    assert n["phase_max_dev_from_theory"] < 0.05
    assert n["phase_min_dist_to_unstable"] > 0.2
    # Paper: all stable positions inside 1 - e^{-S/(f tau)} <= kappa_A <= 1 + e^{-S/(f tau)}.
    assert n["kappa_n_positions"] >= 10
    assert n["kappa_points_outside_bounds"] == 0
    assert n["kappa_max_dev_from_theory"] < 0.05


def test_classifier_rules():
    from flonon_ti.experiments.pair_kinematics import classify_point, classify_run
    assert classify_point(["position", "separation"]) == "stable position"
    assert classify_point(["cycle", "collision"]) == "stable cycle"
    assert classify_point(["collision", "separation"]) == "unstable position"
    assert classify_point(["collision"] * 3) == "collision"
    assert classify_point(["separation"] * 3) == "separation"
    t = np.arange(1.0, 41.0)
    assert classify_run("ok", np.full(t.size, 1.2), t) == "position"
    assert classify_run("ok", 1.2 + 0.2 * np.sin(t), t) == "cycle"
    assert classify_run("ok", 1.0 + 0.1 * t, t) == "separation"      # still drifting back
    assert classify_run("collision", np.full(t.size, np.nan), t) == "collision"


# ---- Fig. 9: five flyers ------------------------------------------------------------

def test_five_lattice_resonance_and_bonds(reproduced):
    n, _ = reproduced("five")
    # Run at the paper's stated dimensionless baseline, no mass tuning.
    assert n["m_star"] == 0.16 and n["re_f"] == pytest.approx(1500.0) and n["a_star"] == pytest.approx(0.375)
    # The paper's ring flies through its [70, 100] s window; ours must too, at the leader's pace.
    assert n["ring_intact_through_window"] == 1 and n["ring_window_end"] == pytest.approx(100.0)
    assert n["ring_U_over_Ustar"] >= 0.9 and n["ring_U_over_Ustar_min_period_mean"] >= 0.9
    # Paper: the lattice bonds sit at S ~ 1 + 1/6; finite-tau root of cos(2 pi S) = e^{-S/(f tau)}/2.
    assert n["S_mean"] == pytest.approx(1 + 1 / 6, abs=0.1)
    stable, _ = fl.theory.equilibrium_spacings(2.5 * C.TAU, 3.0)
    s_star = stable[np.argmin(np.abs(stable - 7 / 6))]
    assert n["S_mean"] == pytest.approx(s_star, abs=0.03)
    # Eq. fRresonance at the baseline, evaluated here from the paper's dimensionless groups: 0.76 Hz
    # (paper: 0.77 Hz); the target band of the reproduction is 0.74-0.80 Hz.
    f_r = 2.5 * fl.theory.resonant_frequency_dimensionless(0.16, 1500.0, 0.375, s_star, 2.5 * C.TAU)
    assert n["f_R_theory"] == pytest.approx(f_r, rel=1e-9)
    assert 0.74 <= n["f_R_theory"] <= 0.80
    # Paper: simulated peaks at 0.6-0.7 Hz, below f_R, slightly lower downstream.
    assert 0.6 <= n["f_peak_sim"] <= 0.75
    assert n["f_peak_sim"] < n["f_R_theory"] - 0.05
    assert n["f_peak_N5"] <= n["f_peak_N2"] + 0.005
    # Paper: downstream members oscillate more (sigma_5 > sigma_4 > sigma_3 > sigma_2).
    assert n["sigma_ratio_last_to_second"] > 2.0
    assert n["sigma_peak_N2"] < n["sigma_peak_N3"] < n["sigma_peak_N4"] < n["sigma_peak_N5"]
    assert n["max_rel_dev_sigma_vs_linear"] < 0.1
    # DC curves of flyers 2-5 overlap and follow the bond's steady stiffness.
    k = fl.theory.spring_constant(fl.theory.bond_strengths(2.5 * C.TAU, 1).spacing[0], 2.5 * C.TAU)
    for flyer in (2, 3, 4, 5):
        assert n[f"dc_k_flyer_{flyer}"] == pytest.approx(k, rel=0.05)


def test_baseline_foil_realises_the_dimensionless_baseline():
    # Re_f = rho A f c / mu and A* = A/c at f = 2.5 Hz (paper Sec. V.C: 1500 and 0.375).
    assert C.BASELINE_CHORD == pytest.approx(4.0, rel=1e-12)
    assert C.BASELINE_AMPLITUDE == pytest.approx(1.5, rel=1e-12)
    re_f = fl.theory.flapping_reynolds_number(C.BASELINE_AMPLITUDE, 2.5, C.RHO, C.MU, C.BASELINE_CHORD)
    assert re_f == pytest.approx(1500.0, rel=1e-12)


# ---- Fig. 11: gain factor -------------------------------------------------------------

def test_gain_follows_classical_oscillator(reproduced):
    n, _ = reproduced("gain")
    # Paper: G -> 1 exactly as omega -> 0.
    assert n["G_low_freq"] == pytest.approx(1.0, abs=0.01)
    for zeta, key in ((0.1, "0p1"), (0.2, "0p2"), (0.4, "0p4")):
        assert n[f"zeta_theory_{key}"] == pytest.approx(zeta, rel=1e-9)
        g_max = 1 / (2 * zeta * math.sqrt(1 - zeta**2))
        w_max = math.sqrt(1 - 2 * zeta**2)
        assert n[f"G_peak_zeta_{key}"] == pytest.approx(g_max, rel=0.03)
        assert n[f"omega_peak_zeta_{key}"] == pytest.approx(w_max, abs=0.03)
        assert n[f"n_not_ok_zeta_{key}"] == 0
    assert n["max_rel_dev_from_classical_zeta_0p1"] < 0.02


# ---- shared helpers -------------------------------------------------------------------

def test_helpers():
    groups = C.cluster([3.0, 1.0, 1.05, np.nan, 2.9], 0.15)
    assert [sorted(g.tolist()) for g in groups] == [[1, 2], [0, 4]]
    assert C.true_runs([0, 1, 1, 0, 1]) == [(1, 3), (4, 5)]
    x = np.linspace(0, 2, 21)
    xp, yp = C.parabolic_peak(x, 3 - (x - 0.93) ** 2)
    assert xp == pytest.approx(0.93, abs=1e-9) and yp == pytest.approx(3.0, abs=1e-9)
    assert float(C.m_star_from_mass(C.mass_from_m_star(0.27))) == pytest.approx(0.27)
