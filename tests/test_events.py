"""Per-formation events: kind, time, flyer; freezing and the truncate mode."""

import numpy as np
import pytest

import flonon_ti as fl

KW = dict(t_end=30.0, dt=0.01, save_every=0.1, spacing=7 / 6)


def test_each_formation_reports_its_own_event():
    # One ensemble: a free pair, a follower pushed into the leader, one pulled
    # away, and a leader braked to a stop.
    # (the bond strengths at infinite tau are +0.5 and -1.5 F0; a pulled
    # follower's oscillating speed touches zero, so it may not stall there)
    force_on_2 = np.array([0.0, 0.6, -1.6, 0.0])
    brake_1 = np.array([0.0, 0.0, 0.0, -2.0])
    stall = np.array([0.0, 0.0, -np.inf, 0.0])
    res = fl.simulate(n_flyers=2, forcing=(fl.DC(2, force_on_2), fl.DC(1, brake_1)),
                      separation_spacing=2.0, stall_speed=stall, **KW)
    assert list(res.status) == ["ok", "collision", "separation", "stall"]
    assert list(res.event_flyer) == [0, 2, 2, 1]
    assert np.isnan(res.event_time[0]) and np.all(res.event_time[1:] > 0)
    # After its event a formation is frozen: later saves are NaN.
    after = res.t > res.event_time[1] + 0.1
    assert np.all(np.isnan(res.X[1, after]))
    # The collision happened where the event spacing crossed the threshold.
    before = res.t <= res.event_time[1]
    gap = res.X[1, before, 0] - res.X[1, before, 1]
    assert gap[-1] < 0.15 * gap[0]


def test_diverged_is_reported():
    # Explicit stepping far beyond its stability limit (dt much larger than the
    # mass-drag time) must end in a named event, not in silent garbage.
    res = fl.simulate(n_flyers=2, t_end=50.0, dt=0.5, save_every=None, m_star=1e-4, spacing=1.2,
                      stall_speed=-np.inf, separation_spacing=np.inf, collision_spacing=0.0,
                      history=600.0)
    assert res.status[0] == "diverged"


def test_truncate_drops_the_colliding_flyer_and_those_behind():
    push = fl.DC(5, 0.8)
    stop = fl.simulate(n_flyers=8, forcing=(push,), **KW)
    cut = fl.simulate(n_flyers=8, forcing=(push,), on_collision="truncate", **KW)
    four = fl.simulate(n_flyers=4, **KW)
    assert stop.status[0] == "collision" and stop.event_flyer[0] == 5
    assert cut.status[0] == "collision" and cut.event_flyer[0] == 5
    assert cut.n_alive[0] == 4
    assert cut.event_time[0] == stop.event_time[0]
    # One-way coupling: the survivors are exactly a four-flyer formation.
    assert np.array_equal(cut.X[0, :, :4], four.X[0])
    assert np.all(np.isnan(cut.X[0, -1, 4:]))


def test_physical_contact_criterion_is_stricter():
    push = fl.DC(2, np.array([0.3, 0.45, 0.6]))
    slight = fl.simulate(n_flyers=2, forcing=(push,), **KW)
    chord = fl.simulate(n_flyers=2, forcing=(push,), collision_spacing="chord", **KW)
    # Whatever collides with the paper's threshold collides earlier at one chord.
    hit = slight.status == "collision"
    assert np.all(chord.status[hit] == "collision")
    assert np.all(chord.event_time[hit] <= slight.event_time[hit])


# --- failure kinds that mean what they say -------------------------------------------

BASE = dict(m_star=0.16, re_f=1500.0, a_star=0.375, spacing=7 / 6)


def period_mean_spacing(res, n):
    """The paper's S of flyer n (0-based) from saved trajectories, upstream speed averaged over a period."""
    dt = res.t[1] - res.t[0]
    m = int(round(1.0 / dt))
    x_up, x = res.X[0, :, n - 1], res.X[0, :, n]
    s = np.full(res.t.size, np.nan)
    s[m:] = (x_up[m:] - x[m:]) / (x_up[m:] - x_up[:-m])
    return s


def test_a_bond_that_stretches_and_recovers_is_not_a_separation():
    kick = fl.Impulse(1, 1.0, 20.0, 2.0, 0.5)           # forward, on the leader
    res = fl.simulate(n_flyers=2, t_end=60.0, separation_spacing=2.0, forcing=(kick,), **BASE)
    # Measured with the initial wavelength the gap reads as broken (the old rule) ...
    u0 = res.U[0, 0, 0]
    assert np.nanmax((res.X[0, :, 0] - res.X[0, :, 1]) / u0) > 2.0
    # ... but the physical spacing never reaches 2 and the pair settles back at its bond.
    assert np.nanmax(period_mean_spacing(res, 1)) < 2.0
    assert res.status[0] == "ok" and list(res.flyer_status[0]) == ["ok", "ok"] and res.n_alive[0] == 2
    assert abs(period_mean_spacing(res, 1)[-1] - 7 / 6) < 0.02      # fl.theory's j + 1/6 at tau = inf


def test_the_dwell_tells_a_stretch_from_a_break():
    # This kick stretches the bond past S = 1.5 for less than one bond period.
    kick = fl.Impulse(1, 1.5, 20.0, 2.0, 0.5)
    kw = dict(n_flyers=2, t_end=60.0, separation_spacing=1.5, forcing=(kick,), **BASE)
    patient = fl.simulate(**kw)
    hasty = fl.simulate(separation_dwell=0.0, **kw)
    assert np.nanmax(period_mean_spacing(patient, 1)) > 1.5
    assert patient.status[0] == "ok"
    assert hasty.status[0] == "separation" and hasty.event_flyer[0] == 2
    # The default dwell is one bond period of fl.theory (at least one flap).
    rate = fl.theory.resonant_frequency_dimensionless(0.16, 1500.0, 0.375, 7 / 6, np.inf)
    assert abs(patient.parameters["separation_dwell"][0] - 1.0 / rate) < 1e-12


def test_a_pulled_follower_separates_when_it_crossed_for_good():
    # (its oscillating speed touches zero: stalls are switched off)
    res = fl.simulate(n_flyers=2, t_end=40.0, separation_spacing=2.0, stall_speed=-np.inf,
                      forcing=(fl.DC(2, -1.6),), **BASE)
    assert res.status[0] == "separation" and res.event_flyer[0] == 2
    assert list(res.flyer_status[0]) == ["ok", "separation"] and res.n_alive[0] == 1
    assert res.flyer_event_time[0, 1] == res.event_time[0]
    # The event time is the last crossing of the threshold by the physical spacing;
    # the formation froze once the bond had stayed beyond it for the dwell, or
    # earlier, when its delay outgrew the buffer (which holds 15 % more than
    # the threshold's), and it was beyond the threshold all that while.
    s = period_mean_spacing(res, 1)
    crossed = res.t[np.nonzero((s[:-1] <= 2.0) & (s[1:] > 2.0))[0][-1]]
    assert abs(res.event_time[0] - crossed) <= 0.011
    saved = np.isfinite(res.X[0, :, 0])
    frozen_at = res.t[saved][-1]
    assert frozen_at <= res.event_time[0] + res.parameters["separation_dwell"][0] + 0.011
    assert np.all(s[saved & (res.t > crossed + 0.011)] > 2.0)


def test_a_backward_kick_is_a_collision():
    kick = fl.Impulse(1, -1.0, 20.0, 2.0, 0.5)
    res = fl.simulate(n_flyers=2, t_end=60.0, separation_spacing=2.0, forcing=(kick,), **BASE)
    assert res.status[0] == "collision" and res.event_flyer[0] == 2
    assert list(res.flyer_status[0]) == ["ok", "collision"]


def test_blow_ups_are_diverged_with_the_flyer_that_went_bad():
    pushed = fl.simulate(n_flyers=2, t_end=1.0, forcing=(fl.DC(2, 1e300),))
    assert pushed.status[0] == "diverged" and pushed.event_flyer[0] == 2
    assert list(pushed.flyer_status[0]) == ["ok", "diverged"]
    # With M* = 1e-300 every flyer blows up in the first step, the leader first
    # (it steps first): alone it does the same.
    light = fl.simulate(n_flyers=2, t_end=1.0, m_star=1e-300)
    alone = fl.simulate(n_flyers=1, t_end=1.0, m_star=1e-300)
    assert light.status[0] == alone.status[0] == "diverged"
    assert light.event_flyer[0] == 1 and light.event_time[0] == alone.event_time[0]


def test_a_history_too_short_for_the_threshold_is_refused():
    with pytest.raises(ValueError, match=r"^history=1e-06 is not allowed: .*separation_spacing"):
        fl.simulate(n_flyers=2, t_end=1.0, history=1e-6)


def test_a_follower_overtaking_within_one_step_collides_when_it_crossed():
    # A hard push: at dt = 0.05 the follower passes the leader within one step.
    kw = dict(n_flyers=2, t_end=8.0, collision_spacing=0.0, forcing=(fl.DC(2, 30.0, 5.0),), method="rk4", **BASE)
    coarse = fl.simulate(dt=0.05, save_every=0.05, **kw)
    fine = fl.simulate(dt=0.001, save_every=0.001, **kw)
    assert coarse.status[0] == fine.status[0] == "collision"
    assert coarse.event_flyer[0] == fine.event_flyer[0] == 2
    last = coarse.t[np.isfinite(coarse.X[0, :, 0])][-1]
    assert coarse.X[0, coarse.t == last, 0] - coarse.X[0, coarse.t == last, 1] > 1.0   # more than a step away
    assert last < coarse.event_time[0] < last + 0.05
    assert abs(coarse.event_time[0] - fine.event_time[0]) < 0.2 * 0.05


def test_truncate_records_every_drop():
    res = fl.simulate(n_flyers=16, t_end=200.0, save_every=None, on_collision="truncate", **BASE)
    times = res.flyer_event_time[0]
    kinds = res.flyer_status[0]
    drops = np.unique(times[np.isfinite(times)])
    assert drops.size >= 2                           # two separate break-ups
    assert res.event_time[0] == drops[0] and kinds[res.event_flyer[0] - 1] == res.status[0]
    assert res.n_alive[0] == np.sum(kinds == "ok")
    # The flyers that remain are the front of the chain, and each drop took
    # its flyer and all behind it.
    alive = res.n_alive[0]
    assert np.all(kinds[:alive] == "ok") and np.all(kinds[alive:] != "ok")
    assert np.all(np.diff(times[alive:]) <= 0)
    # One-way coupling: the front is exactly a chain of its own size.
    front = fl.simulate(n_flyers=int(alive), t_end=200.0, save_every=None, **BASE)
    assert np.array_equal(front.X[0, -1], res.X[0, -1, :alive])


def test_healthy_members_of_a_mixed_ensemble_equal_their_solo_runs():
    forces = np.array([0.0, 0.8, -1.6, 1e300, 0.1])
    kw = dict(n_flyers=2, t_end=40.0, save_every=0.5, separation_spacing=2.0, stall_speed=-np.inf, **BASE)
    mixed = fl.simulate(forcing=(fl.DC(2, forces),), **kw)
    assert list(mixed.status) == ["ok", "collision", "separation", "diverged", "ok"]
    for i, force in enumerate(forces):
        solo = fl.simulate(forcing=(fl.DC(2, force),), **kw)
        assert solo.status[0] == mixed.status[i]
        assert np.array_equal(solo.X[0], mixed.X[i], equal_nan=True)
        assert np.array_equal(solo.flyer_event_time[0], mixed.flyer_event_time[i], equal_nan=True)


def test_kernel_and_twin_agree_on_every_event():
    from flonon_ti.ensemble import run
    from flonon_ti.params import build_problem
    from flonon_ti.reference import reference_run
    forces = np.array([0.8, -1.6, 1e300, 30.0])
    problem = build_problem(dict(n_flyers=3, t_end=25.0, dt=0.02, save_every=0.5, separation_spacing=2.0,
                                 on_collision="truncate", stall_speed=-np.inf, forcing=(fl.DC(3, forces, 5.0),), **BASE))
    res = run(problem)
    for i in range(forces.size):
        twin = reference_run(problem, formation=i)
        assert res.status[i] == twin["status"] and res.event_flyer[i] == twin["event_flyer"]
        assert list(res.flyer_status[i]) == twin["flyer_status"]
        np.testing.assert_allclose(res.flyer_event_time[i], twin["flyer_event_time"], rtol=1e-12, atol=0)
