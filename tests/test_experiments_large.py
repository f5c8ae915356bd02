"""The large-formation experiments (paper Sec. V, Figs. 13-15, and beyond) at quick size.

Each experiment runs once per session through ``flonon_ti.experiments.registry.reproduce``.
Its numbers are checked against the paper's statements, against ``fl.theory``
evaluated here, or against logical consequences of the model (one-way coupling:
a stricter contact criterion can only shrink N_max) -- never against earlier
output of the experiment.  Tolerances are far from the value they guard.
"""

import math
import os

import h5py
import numpy as np
import pytest
import scipy.stats

import flonon_ti as fl
from flonon_ti.experiments import _large_common as L
from flonon_ti.experiments import registry

OURS = ("disorder", "failure", "failure_large", "instability", "nmax", "nmax_fine", "propagation")


def _h5(reproduced, name):
    return os.path.join(reproduced(name)[1], f"{name}.h5")


# ---- files and registry -------------------------------------------------------------

def test_registered_and_sorted():
    assert set(OURS) <= set(registry.names())
    assert list(registry.EXPERIMENTS) == sorted(registry.EXPERIMENTS)


@pytest.mark.parametrize("name", OURS)
def test_files_written_and_self_describing(name, reproduced, check_experiment_outputs):
    numbers, out = reproduced(name)
    stored, h5 = check_experiment_outputs(name, out, runtime_limit_s=60.0)   # quick: well under a minute
    assert all(math.isfinite(v) for v in stored.values())
    with h5py.File(h5, "r") as f:
        assert "dimensionless" in f.attrs["units"]


# ---- helpers --------------------------------------------------------------------

def test_group_outcomes_split_failed_from_invalid():
    class Stub:   # a truncate-mode result of three formations of four flyers
        flyer_failed = np.array([[0, 0, 1, 1], [0, 0, 0, 0], [0, 1, 1, 1]], bool)
        flyer_invalid = np.zeros((3, 4), bool)
        invalid = np.array([False, False, True])    # the third diverged after flyer 2 was dropped
    failed, invalid = L.group_outcomes(Stub, [1, 2, 3, 4])
    assert failed.tolist() == [[0, 0, 1, 1], [0, 0, 0, 0], [0, 1, 1, 1]]
    assert invalid.tolist() == [[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0]]
    frac = L.failure_fraction(failed, invalid)
    assert frac["n"].tolist() == [2, 3, 3, 3] and frac["n_invalid"].tolist() == [1, 0, 0, 0]
    assert frac["k"].tolist() == [0, 1, 2, 2]


def test_kick_unit_is_a_velocity_change():
    # F1 = eta M* in the paper's force unit is a speed change eta: impulse x (F0/M) = eta.
    a_coef, _ = fl.theory.model_coefficients(2.0, 400.0, 0.25)
    assert L.impulse_for_velocity(1e-3, 2.0, 0.25) * a_coef == pytest.approx(1e-3, rel=1e-12)


# ---- Fig. 13: N_max ---------------------------------------------------------------

def test_nmax_matches_the_paper(reproduced):
    numbers, _ = reproduced("nmax")
    assert numbers["nmax_min"] == 4                     # paper: 4 to 9
    assert numbers["nmax_max_large_m"] == 4             # paper: only 4 for M* > 1
    assert numbers["nmax_min_large_m"] == 4
    assert 5 <= numbers["nmax_max_m_above_0p1"] <= 9    # paper: at most 9 (for M* >= 0.1 here)
    assert numbers["example_event_flyer"] == 9          # paper Fig. 13a: flyer 9 hits flyer 8
    _check_small_mass_distribution(numbers, "nmax")


def _check_small_mass_distribution(numbers, name):
    # The distribution at M* < 0.12 (where the maps exceed the paper's 9 at isolated cells) covers
    # exactly the grid's cells there.  The quick grids hold 3-6 such cells, too few for the bulk's
    # statement (full maps: 5.6-5.7 % above 9, median 7; experiments/PAPER.md).
    module = registry.load_module(name)
    m, r = np.asarray(module.QUICK["m_star"]), np.asarray(module.QUICK["re_f"])
    assert numbers["small_m_cells"] == np.sum(m < 0.12) * r.size
    assert 0.0 <= numbers["small_m_fraction_above_9"] <= 1.0
    assert 4 <= numbers["small_m_nmax_median"] <= numbers["small_m_nmax_p90"] <= numbers["small_m_nmax_max"]
    assert numbers["small_m_nmax_max"] <= L.CHAIN


def test_nmax_largest_at_small_mass(reproduced):
    with h5py.File(_h5(reproduced, "nmax"), "r") as f:
        m, nm = f["map/m_star"][()], f["map/paper/n_max"][()]
    # paper: the largest groups sit at small M*; they shrink to 4 as M* grows
    assert nm[0].max() == nm.max()
    assert np.all(np.diff(nm.max(axis=1)) <= 0)
    assert np.all(nm[m > 1.0] == 4)


def test_stricter_contact_criterion_never_enlarges_nmax(reproduced):
    # A gap below one chord is crossed before S < 0.01 is (chord >> 0.01 wavelength); upstream
    # flyers never feel the ones behind, so N_max(chord) <= N_max(paper) at every point.
    with h5py.File(_h5(reproduced, "nmax"), "r") as f:
        paper, chord = f["map/paper/n_max"][()], f["map/chord/n_max"][()]
        re_f = f["map/re_f"][()]
    assert np.all(chord <= paper)
    assert np.any(chord < paper)                         # and it matters somewhere
    # chord in units of the lattice wavelength: 1 / (A* U*) -- well above 0.01 everywhere
    u_star = fl.theory.equilibrium_speed_dimensionless(re_f)
    assert np.all(1.0 / (0.25 * u_star) > 0.1)


def test_bounce_from_near_contact(reproduced):
    numbers, _ = reproduced("nmax")
    # The kicked light pair comes within S ~ 0.02 of contact and survives ...
    assert 0.01 < numbers["bounce_min_spacing"] < 0.05
    assert numbers["bounce_survived"] == 1
    # ... to settle in the stable site j = 0 of the steady theory (S* = 1/6).
    stable, _ = fl.theory.equilibrium_spacings(np.inf, 1.0)
    assert numbers["bounce_final_spacing"] == pytest.approx(stable[0], abs=0.06)
    with h5py.File(_h5(reproduced, "nmax"), "r") as f:
        delay, thrust = f["bounce/delay"][()], f["bounce/thrust"][()]
    ok = np.isfinite(delay)
    # Instantaneous thrust never exceeds 4 sin^2(pi delay) = 2 mean_thrust (collapse as delay -> 0).
    bound = 2 * fl.theory.mean_thrust(delay[ok], np.inf)
    assert np.all(thrust[ok] <= bound * (1 + 1e-3) + 1e-6)


def test_nmax_fine_map(reproduced):
    numbers, _ = reproduced("nmax_fine")
    assert numbers["fraction_4_large_m"] == 1.0          # paper: only 4 for M* > 1
    assert numbers["nmax_min"] == 4
    # The linear resonance cascade (fl.theory.open_chain_growth) orders the sizes.
    assert numbers["rank_correlation_nmax_inverse_log_gain"] > 0.5
    # paper: for small-to-moderate M*, N_max decreases with Re_f
    assert numbers["rank_correlation_nmax_re_f_moderate_m"] < -0.2
    with h5py.File(_h5(reproduced, "nmax_fine"), "r") as f:
        assert np.all(f["chord/n_max"][()] <= f["paper/n_max"][()])
    _check_small_mass_distribution(numbers, "nmax_fine")


def test_coarse_subgrids_of_a_known_map():
    # A known map: 12 at one small-M* cell, 7 elsewhere.  Of the 4 x 5 offsets of a stride-(4, 5)
    # sub-grid, the 5 with M* offset 3 hold no M* < 0.12 row (rows 0-2 are the small ones), and one
    # of the other 15 meets the 12.
    from flonon_ti.experiments.nmax_fine import _coarse
    m = np.geomspace(0.05, 32.0, 16)
    n_max = np.full((16, 15), 7)
    n_max[1, 3] = 12
    out = _coarse(m, n_max)
    assert out["coarse_small_m_nmax_max_highest"] == 12 and out["coarse_small_m_nmax_max_lowest"] == 7
    assert np.sum(m < 0.12) == 3
    assert out["coarse_offsets_within_9"] == pytest.approx(14 / 15)


# ---- Fig. 14a: instability time -------------------------------------------------------

def test_instability_time_in_flaps(reproduced):
    numbers, _ = reproduced("instability")
    # The paper's fit (slope of ln|U_N - U*| of instantaneous speeds): "within about 2 to 20 flaps"
    assert 1.5 <= numbers["flaps_min"] and numbers["flaps_max"] <= 25.0
    # paper: shortest near M* ~ 1, "only 2 ~ 5 flaps" there; both limits "slightly more safe"
    assert 0.2 <= numbers["M_at_shortest"] <= 2.0
    assert 1.5 <= numbers["flaps_moderate_m_min"] <= numbers["flaps_moderate_m_max"] <= 6.0
    assert numbers["flaps_typical_large_m"] > 3 * numbers["flaps_typical_min"]
    assert numbers["flaps_typical_small_m"] > 1.5 * numbers["flaps_typical_min"]
    assert numbers["estimated_fraction"] >= 0.9
    # The second curve (half-period means vs the leader) reaches back to the start of the growth
    # and so reads the moderate-mass growth as faster than the paper's fit does.
    assert numbers["mean_fit_estimated_fraction"] == 1.0
    assert numbers["mean_fit_flaps_typical_min"] < numbers["flaps_typical_min"]


def test_instability_failing_flyer_is_beyond_nmax(reproduced):
    # The failing flyer of the stopped chain is the first flyer beyond the cohesive group,
    # so it is at least 5 (N_max >= 4), and its growth is much faster than the time to fail.
    with h5py.File(_h5(reproduced, "instability"), "r") as f:
        flyer, flaps, ttf = f["failing_flyer"][()], f["flaps"][()], f["time_to_failure"][()]
        flaps_mean = f["flaps_mean_fit"][()]
    assert np.all(flyer >= 5)
    ok = np.isfinite(flaps)
    assert np.all(flaps[ok] < ttf[ok]) and np.all(flaps_mean < ttf)


# ---- Fig. 14b: propagation speed ------------------------------------------------------

def test_propagation_between_the_bounds(reproduced):
    numbers, _ = reproduced("propagation")
    assert numbers["all_ok"] == 1
    # small M*: limited by the flight speed, U_P^rel -> O(1) from below
    assert 0.6 < numbers["speed_rel_small_M"] <= 1.0
    # large M*: the diodic chain's wave speed (fl.theory.group_speed at q lambda = pi/4)
    assert numbers["ratio_to_wave_bound_large_M"] == pytest.approx(1.0, abs=0.1)
    assert numbers["large_m_log_slope"] == pytest.approx(-0.5, abs=0.1)   # omega_0 ~ M*^-1/2
    assert numbers["max_over_bounds"] <= 1.05
    # linear regime: the four kick sizes agree
    assert numbers["kick_spread_max"] < 0.02


def test_propagation_slows_with_mass(reproduced):
    with h5py.File(_h5(reproduced, "propagation"), "r") as f:
        rel = f["speed_rel"][()].mean(axis=1)
        bound = f["wave_bound"][()]
        m = f["m_star"][()]
    assert np.all(np.diff(rel) < 0)          # paper: U_P^rel decreases with M*
    # the bound is computed here independently of the file
    q = np.min(fl.theory.allowed_wave_numbers(3))
    assert q == pytest.approx(np.pi / 4)
    w0 = 2 * np.pi * fl.theory.resonant_frequency_dimensionless(m, 400.0, 0.25, 7 / 6, np.inf)
    assert np.allclose(bound, fl.theory.group_speed(q, w0, 1.0))


# ---- Fig. 15: failure ---------------------------------------------------------------

def test_failure_matches_the_paper(reproduced):
    numbers, _ = reproduced("failure")
    # paper: N = 2 and |F1| >~ 0.5 -- about 50 % fail
    assert numbers["failure_pct_N2_large_kick"] == pytest.approx(50.0, abs=15.0)
    # paper: N = 6 very fragile under small resonant AC; N = 2 much safer
    assert numbers["failure_pct_N6_small_ac"] >= 75.0
    assert numbers["failure_pct_N2_small_ac"] == 0.0
    assert numbers["failure_pct_N2_ac_max"] <= 25.0


def test_failure_corners(reproduced):
    with h5py.File(_h5(reproduced, "failure"), "r") as f:
        sizes = f["sizes"][()]
        imp = f["impulse/failure_pct"][()]
        f_r = f["ac"].attrs["frequency"]
    j2, j8 = int(np.nonzero(sizes == 2)[0][0]), int(np.nonzero(sizes == 8)[0][0])
    assert imp[0, j2] == 0.0          # lower left: small kick, pair recovers
    assert imp[-1, j8] == 100.0       # upper right: always fails
    # the AC frequency is the bond resonance of the steady theory
    assert f_r == pytest.approx(fl.theory.resonant_frequency_dimensionless(0.16, 1500.0, 0.375, 7 / 6, np.inf))


def test_failure_large_statistics(reproduced):
    numbers, _ = reproduced("failure_large")
    lo, hi = numbers["failure_pct_N2_large_kick_ci_low"], numbers["failure_pct_N2_large_kick_ci_high"]
    assert lo <= numbers["failure_pct_N2_large_kick"] <= hi
    assert lo <= 50.0 + 15.0 and hi >= 50.0 - 15.0       # paper: about 50 %
    assert numbers["failure_pct_N6_small_ac"] >= 75.0     # paper: N = 6 very fragile
    with h5py.File(_h5(reproduced, "failure_large"), "r") as f:
        for name in ("impulse", "ac"):
            g = f[name]
            p, lo_, hi_ = g["failure_pct"][()], g["ci_low_pct"][()], g["ci_high_pct"][()]
            assert np.all((lo_ <= p + 1e-9) & (p <= hi_ + 1e-9) & (lo_ >= -1e-9) & (hi_ <= 100 + 1e-9))
            # each interval is SciPy's Wilson interval of its own cell's counts (not the map's)
            k, n = g["failures"][()], g["trials"][()]
            assert n.max() < g.attrs["realisations"]
            for i, j in ((0, 1), (k.shape[0] - 1, 5)):
                ci = scipy.stats.binomtest(int(k[i, j]), int(n[i, j])).proportion_ci(method="wilson")
                assert lo_[i, j] == pytest.approx(100 * ci.low, abs=1e-9)
                assert hi_[i, j] == pytest.approx(100 * ci.high, abs=1e-9)
            # draws stay in their stated ranges
            assert np.all((g["onset"][()] >= 40.0) & (g["onset"][()] < 41.0))
        d = f["impulse/duration"][()]
        assert np.all((d >= 0.2) & (d <= 0.4))
    # the large-kick cell split by direction: the two halves make up the cell
    assert (numbers["samples_N2_large_kick_backward"] + numbers["samples_N2_large_kick_forward"]
            == numbers["samples_N2_large_kick"])
    both = (numbers["failure_pct_N2_large_kick_backward"] * numbers["samples_N2_large_kick_backward"]
            + numbers["failure_pct_N2_large_kick_forward"] * numbers["samples_N2_large_kick_forward"])
    assert both / numbers["samples_N2_large_kick"] == pytest.approx(numbers["failure_pct_N2_large_kick"])


# ---- beyond: disorder and vacancies --------------------------------------------------

def test_disorder(reproduced):
    numbers, _ = reproduced("disorder")
    # A follower flapping at another frequency cannot hold a lattice site (paper Fig. 8):
    # the formation falls apart.
    assert numbers["nmax_mean_frequency_largest_sigma"] < 3.0
    assert numbers["nmax_mean_frequency_largest_sigma"] < numbers["nmax_ordered"] - 3
    # Small mass or amplitude spreads leave the size of order of the ordered one.
    assert abs(numbers["nmax_mean_mass_best"] - numbers["nmax_ordered"]) <= 2
    assert abs(numbers["nmax_mean_amplitude_best"] - numbers["nmax_ordered"]) <= 2


def test_relaxed_vacancy_bond_is_as_stiff():
    # With tau = inf the bond at 2 + 1/6 has the same stiffness as at 1 + 1/6, which is why a
    # relaxed vacancy changes little; checked on the theory the experiment relies on.
    assert fl.theory.spring_constant(13 / 6, np.inf) == pytest.approx(fl.theory.spring_constant(7 / 6, np.inf))
