"""The gap-damping controller (fl.controllers.GapDamper) and the ``control`` experiment.

Known answers: the paper's statement that passive cohesive groups hold 4-9
members; the issue's target (controlled formations of 100 flyers whole for
200 flaps); and the bond's natural period from ``fl.theory``: a reaction that
comes a quarter of a bond period late turns the added damping into
anti-damping, so it must break the formation the controller saved.
"""

import json
import math
import os

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.experiments import registry
from flonon_ti.controllers import GapDamper

BASELINE = dict(m_star=0.16, re_f=1500.0, a_star=0.375)
LATTICE = 1.0 + 1.0 / 6.0
CHAIN = dict(t_end=200.0, dt=0.01, save_every=None, spacing=LATTICE, on_collision="truncate",
             separation_spacing=3.0, stall_speed=-math.inf, **BASELINE)


@pytest.fixture(scope="module")
def damper():
    return GapDamper(sensing_window=1.0)


def test_hundred_flyers_stay_whole_where_passive_ones_break(damper):
    n = 100
    control = GapDamper.control_for(**BASELINE)
    res_passive = fl.simulate(n_flyers=n, **CHAIN)
    res = fl.simulate(n_flyers=n, physics=damper, control=control, reaction_delay=0.1, **CHAIN)
    assert 4 <= res_passive.n_alive[0] <= 9          # the paper's cohesive sizes
    assert res.status[0] == "ok" and res.n_alive[0] == n
    assert np.all(np.isfinite(res.X[0, -1]))


def test_a_late_reaction_undoes_the_control(damper):
    # A reaction delay of a quarter bond period (plus the half-window lag of
    # the sensed rate) shifts the damping force by more than 90 degrees.
    f_r = float(fl.theory.resonant_frequency_dimensionless(0.16, 1500.0, 0.375, LATTICE, math.inf))
    late = round(0.25 / f_r / 0.01) * 0.01
    control = GapDamper.control_for(**BASELINE)
    res = fl.simulate(n_flyers=30, physics=damper, control=control, reaction_delay=np.array([0.0, late]),
                      **{**CHAIN, "t_end": 100.0})
    assert res.n_alive[0] == 30
    assert res.n_alive[1] < 10


def test_gains_follow_the_bond_frequency():
    # k_v = 2 (zeta - zeta_D) omega_0 lambda / (a (1 - cos 2 pi S)): omega_0 / a ~ M*^(1/2), and the
    # drag's zeta_D ~ M*^(-1/2) is negligible for very heavy flyers.
    heavy = GapDamper.control_for(1e4, 1500.0, 0.25)[2]
    heavier = GapDamper.control_for(1e6, 1500.0, 0.25)[2]
    assert heavier / heavy == pytest.approx(10.0, rel=0.01)
    # Light flyers whose drag already damps enough get no feedback at all.
    assert GapDamper.control_for(0.05, 1500.0, 0.25, damping_ratio=0.2)[2] == 0.0


@pytest.mark.parametrize("kw, match", [(dict(sensing_window=0.0), "sensing_window"),
                                       (dict(max_amplitude=1.0), "max_amplitude")])
def test_bad_controller_settings(kw, match):
    with pytest.raises(ValueError, match=match):
        GapDamper(**kw)


def test_control_experiment_quick(tmp_path):
    numbers = registry.reproduce("control", tmp_path, quick=True)
    for ext in ("h5", "png", "json"):
        assert os.path.getsize(tmp_path / f"control.{ext}") > 0
    with open(tmp_path / "control.json") as f:
        stored = json.load(f)
    for key in ("nmax_passive", "nmax_controlled", "max_reaction_delay_flaps"):
        assert key in stored
    assert 4 <= numbers["nmax_passive"] <= 13                # passive chains: the nmax experiment's range
    assert numbers["nmax_controlled"] > 2 * numbers["nmax_passive"]
    assert numbers["failure_percent_controlled_n10"] < numbers["failure_percent_passive_n10"]
    assert numbers["big_controlled_n_alive"] == numbers["big_flyers"] >= 100
    assert 0.0 < numbers["max_reaction_delay_flaps"] < 2.0   # far below the passive instability times
    assert numbers["runtime_s"] < 60.0
