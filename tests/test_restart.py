"""Restart: 0 -> T in one call equals 0 -> T/2 then start= -> T, bit for bit; selection, reseeding, files."""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import ensemble

T = 20.0
E = 9          # one lockstep group of 8 and a left-over formation
CASES = {
    "open-stop": dict(geometry="open", on_collision="stop"),
    "open-truncate": dict(geometry="open", on_collision="truncate"),
    "cyclic-stop-stats": dict(geometry="cyclic", length=26.8, stats_every=1.0),
}


def _kw(method, case, intensity=0.2):
    return dict(n_flyers=3, dt=0.02, save_every=0.1, spacing=1.25, method=method,
                forcing=(fl.Gust("all", intensity, 1.0),), **CASES[case])


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


@pytest.mark.parametrize("method", ["ab4", "abm6", "rk4"])
@pytest.mark.parametrize("case", list(CASES))
def test_half_then_start_is_bitwise_the_whole_run(method, case):
    kw = _kw(method, case)
    seeds = np.arange(E) + 100
    whole = fl.simulate(t_end=T, seed=seeds, **kw)
    half = fl.simulate(t_end=T / 2, seed=seeds, keep_state=True, **kw)
    assert isinstance(half.state, fl.State) and half.state.n_formations == E
    assert np.all(half.state.t == T / 2)
    rest = fl.simulate(t_end=T, start=half.state, **kw)
    # The formations include some that failed before T/2 and some that failed after it.
    assert np.any(whole.event_time < T / 2) and np.any(whole.event_time > T / 2)
    first = np.searchsorted(whole.t, T / 2 - 1e-9)
    assert rest.t[0] == T / 2 and rest.t[-1] == T and _same(rest.t, whole.t[first:])
    for name in ("X", "U"):
        assert _same(getattr(rest, name), getattr(whole, name)[:, first:]), name
    for name in ("status", "event_time", "event_flyer", "n_alive", "flyer_status", "flyer_event_time"):
        assert _same(getattr(rest, name), getattr(whole, name)), name
    for name, values in whole.stats.items():
        assert _same(rest.stats[name], values[:, len(whole.t_stats) - len(rest.t_stats):]), name
    assert _same(rest.t_stats, whole.t_stats[len(whole.t_stats) - len(rest.t_stats):])


def test_the_scalar_kernel_continues_a_lockstep_state_and_back(monkeypatch):
    kw = _kw("ab4", "open-stop")
    seeds = np.arange(E)
    whole = fl.simulate(t_end=T, seed=seeds, **kw)
    half = fl.simulate(t_end=T / 2, seed=seeds, keep_state=True, **kw)      # lockstep
    monkeypatch.setattr(ensemble, "LOCKSTEP", False)
    rest = fl.simulate(t_end=T, start=half.state, **kw)                      # scalar
    assert _same(rest.X, whole.X[:, np.searchsorted(whole.t, T / 2 - 1e-9):])
    scalar_half = fl.simulate(t_end=T / 2, seed=seeds, keep_state=True, **kw)
    running = half.state.arrays["status"][:, 3] == 0
    assert 0 < running.sum() < E
    for name, values in half.state.arrays.items():
        # A frozen formation's past accelerations are never read again (the lanes keep them in a ring).
        rows = running if name == "slopes" else slice(None)
        assert _same(values[rows], scalar_half.state.arrays[name][rows]), name


def test_selection_repeats_formations_and_reseed_changes_the_continuation():
    kw = _kw("ab4", "open-stop", intensity=0.05)
    seeds = np.arange(4) + 7
    whole = fl.simulate(t_end=T, seed=seeds, **kw)
    half = fl.simulate(t_end=T / 2, seed=seeds, keep_state=True, **kw)
    idx = np.array([2, 2, 0, 3, 2, 1, 1, 0, 3, 2])
    picked = half.state[idx]
    assert picked.n_formations == 10 and np.array_equal(picked.seed, seeds[idx].astype(np.uint64))
    rest = fl.simulate(t_end=T, start=picked, **kw)
    assert np.array_equal(rest.parameters["seed"], seeds[idx])
    first = np.searchsorted(whole.t, T / 2 - 1e-9)
    assert _same(rest.X, whole.X[idx, first:]) and _same(rest.status, whole.status[idx])
    # New streams: the copies of formation 2 part ways after T/2, and none follows its parent.
    fresh = fl.simulate(t_end=T, start=half.state[[2, 2, 2]].reseed(np.array([11, 12, 13])), **kw)
    assert np.array_equal(fresh.X[:, 0], whole.X[[2, 2, 2], first])                  # the same start
    ends = fresh.X[:, -1, -1]
    assert len(set(ends.tolist())) == 3 and whole.X[2, -1, -1] not in ends.tolist()
    # Reseeding with the formation's own seed gives its own continuation back.
    same = fl.simulate(t_end=T, start=half.state[[2]].reseed(np.array([seeds[2]])), **kw)
    assert _same(same.X[0], whole.X[2, first:])
    mask = fl.simulate(t_end=T, start=half.state[np.array([True, False, True, False])], **kw)
    assert _same(mask.X, whole.X[[0, 2], first:])


def test_hdf5_round_trip_and_a_state_from_other_code_is_refused(tmp_path, monkeypatch):
    kw = _kw("abm6", "open-stop")
    seeds = np.arange(E)
    whole = fl.simulate(t_end=T, seed=seeds, **kw)
    half = fl.simulate(t_end=T / 2, seed=seeds, keep_state=True, **kw)
    path = tmp_path / "state.h5"
    half.state.to_hdf5(path)
    back = fl.State.load(path)
    assert back.step == half.state.step and back.settings == half.state.settings
    rest = fl.simulate(t_end=T, start=back, **kw)
    assert _same(rest.X, whole.X[:, np.searchsorted(whole.t, T / 2 - 1e-9):])
    import flonon_ti.store as store
    monkeypatch.setattr(store, "code_fingerprint", lambda: "0" * 64)
    with pytest.raises(ValueError, match=r"^path=.*written by other code[^\n]*$"):
        fl.load_state(path)


@pytest.mark.parametrize("change,pattern", [
    (dict(m_star=0.17), r"^start: the state was made with other physical arguments \(its form table"),
    (dict(forcing=(fl.Gust("all", 0.3, 1.0),)), r"^start: .*its forcing table"),
    (dict(method="rk4"), r"^start: the state was made with method='ab4', not 'rk4'"),
    (dict(dt=0.01), r"^start: the state was made with (history_length|dt)"),
    (dict(n_flyers=4, spacing=1.25), r"^start: the state was made with n_flyers=3, not 4"),
    (dict(t_end=5.0), r"^t_end=5.0 is not allowed: the state is at t=10.0"),
    (dict(seed=3), r"^seed=3 is not allowed with start="),
    (dict(m_star=np.full(3, 0.16)), r"^start has 4 formations but the arguments give 3"),
])
def test_a_continuation_with_other_arguments_is_a_one_line_value_error(change, pattern):
    kw = _kw("ab4", "open-stop")
    half = fl.simulate(t_end=T / 2, seed=np.arange(4), keep_state=True, **kw)
    with pytest.raises(ValueError, match=pattern) as info:
        fl.simulate(**{"t_end": T, **kw, **change, "start": half.state})
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("kw,pattern", [
    (dict(keep_state=1), r"^keep_state=1 is not allowed"),
    (dict(start="state.h5"), r"^start=str is not allowed"),
])
def test_bad_restart_keywords_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        fl.simulate(t_end=1.0, **kw)


def test_bad_selection_and_seeds_are_refused():
    half = fl.simulate(t_end=1.0, seed=np.arange(3), keep_state=True, n_flyers=2)
    with pytest.raises(ValueError, match=r"^idx=.*indices must lie in \[-3, 3\)"):
        half.state[[0, 3]]
    with pytest.raises(ValueError, match=r"^seeds of shape \(2,\).*an \(3,\) array"):
        half.state.reseed(np.array([1, 2]))
    with pytest.raises(ValueError, match=r"^seeds .*integers in \[0, 2\*\*64\)"):
        half.state.reseed(np.array([1, -2, 3]))


# ----------------------------------------------------------------- the score and stop_at_score

def _score_from_saves(res, stable=7.0 / 6.0, collision=0.01, separation=4.0):
    """The score after every step, from positions saved every step: s = gap f_up / U0 (f = 1 here)."""
    s = (res.X[:, :, :-1] - res.X[:, :, 1:]) / res.parameters["speed"][:, None, None]
    bond = np.maximum((stable - s) / (stable - collision), (s - stable) / (separation - stable))
    return np.max(bond, axis=-1)         # (E, nt); NaN after an event


_SCORED = dict(n_flyers=3, dt=0.02, save_every=0.02, spacing=1.25, forcing=(fl.Gust("all", 0.2, 1.0),))


def test_max_score_is_the_largest_bond_progress_and_the_level_stops_there(tmp_path):
    seeds = np.arange(E)
    free = fl.simulate(t_end=T, seed=seeds, stop_at_score=np.inf, **_SCORED)
    by_hand = _score_from_saves(free)[:, 1:]          # S* = 7/6: the closed form for identical flyers, f tau = inf
    assert np.all(np.isnan(fl.simulate(t_end=1.0, **_SCORED).max_score))        # not tracked by default
    # Up to the rounding of the gap's division (the kernel multiplies by the rate 2 pi, then divides).
    assert np.allclose(free.max_score, np.nanmax(by_hand, axis=1), rtol=0, atol=1e-12)
    assert np.all(free.status != "stopped")
    z = 0.5
    stopped = fl.simulate(t_end=T, seed=seeds, stop_at_score=z, keep_state=True, **_SCORED)
    reached = np.nanmax(by_hand, axis=1) >= z
    assert 0 < reached.sum() < E
    assert np.array_equal(stopped.status == "stopped", reached)
    assert not np.any(stopped.failed | stopped.invalid)
    first = np.array([free.t[1:][np.argmax(row >= z)] for row in by_hand[reached]])
    assert np.allclose(stopped.event_time[reached], first, rtol=0, atol=1e-9)
    assert np.all(stopped.max_score[reached] >= z) and np.all(stopped.max_score[~reached] < z)
    # The event flyer is the follower of the bond that scores highest at the stop; the file keeps it all.
    at = np.searchsorted(free.t, stopped.event_time[reached] - 1e-9)
    bonds = (free.X[reached, at, :-1] - free.X[reached, at, 1:]) / free.parameters["speed"][reached, None]
    best = np.argmax(np.maximum((7 / 6 - bonds) / (7 / 6 - 0.01), (bonds - 7 / 6) / (4.0 - 7 / 6)), axis=1)
    assert np.array_equal(stopped.event_flyer[reached], best + 2)
    path = tmp_path / "stopped.h5"
    stopped.to_hdf5(path)
    assert np.array_equal(fl.load(path).status, stopped.status)
    # Each formation continues from its own stop, bit for bit the run that never stopped.
    rest = fl.simulate(t_end=T, start=stopped.state, **_SCORED)
    whole = fl.simulate(t_end=T, seed=seeds, **_SCORED)
    assert np.allclose(rest.t[0], first.min())
    for name in ("status", "event_time", "event_flyer", "flyer_status", "flyer_event_time"):
        assert _same(getattr(rest, name), getattr(whole, name)), name
    for f in range(E):
        own = whole.t >= stopped.state.t[f] - 1e-9
        assert _same(rest.X[f, -own.sum():], whole.X[f, own]), f


def test_the_twin_scores_and_stops_as_the_kernel():
    from flonon_ti.params import build_problem
    from flonon_ti.reference import reference_run
    problem = build_problem(dict(t_end=12.0, seed=np.arange(4), stop_at_score=np.array([0.45, 0.5, np.inf, 0.6]),
                                 method="abm6", **_SCORED))
    res = ensemble.run(problem)
    assert "stopped" in res.status
    for f in range(4):
        twin = reference_run(problem, f)
        assert twin["status"] == res.status[f] and _same(twin["event_time"], res.event_time[f])
        assert twin["event_flyer"] == res.event_flyer[f]
        assert abs(twin["max_score"] - res.max_score[f]) <= 1e-13
        assert np.max(np.abs(res.X[f] - twin["X"]), initial=0.0, where=~np.isnan(twin["X"])) <= 1e-11


@pytest.mark.parametrize("kw,pattern", [
    (dict(stop_at_score=np.nan), r"^stop_at_score=nan is not allowed: NaN"),
    (dict(stop_at_score=0.5, on_collision="truncate"), r"^stop_at_score=0.5 is not allowed: it needs on_collision"),
    (dict(stop_at_score=np.ones((2, 2))), r"^stop_at_score=.* is not allowed: a formation argument"),
])
def test_bad_levels_are_refused(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        fl.simulate(t_end=1.0, **kw)


@pytest.mark.parametrize("geometry", ["open", "cyclic"])   # open: the lockstep kernel's layout; cyclic: the scalar's
def test_copies_on_the_device_continue_as_their_sources_and_as_a_selected_state(geometry):
    """DeviceEnsemble.copy_formations (what resampling does between intervals) against State selection."""
    from flonon_ti.params import build_problem
    kw = dict(_kw("ab4", "open-stop" if geometry == "open" else "cyclic-stop-stats"), save_every=None,
              stats_every=None, t_end=T)
    e = 17
    seeds, later = np.arange(e) + 300, np.arange(e) + 900
    device = ensemble.DeviceEnsemble(build_problem(dict(kw, seed=seeds)))
    assert device.lanes == (8 if geometry == "open" else 1)
    device.advance(round(T / 2 / 0.02))
    into, source = np.array([3, 9, 16]), np.array([5, 12, 5])
    device.copy_formations(into, source)
    device.reseed(later)
    device.advance(round(T / 0.02))
    on_device = device.result()
    device.close()
    # The same by the host: the state at T/2, its formations selected, reseeded, continued.
    half = fl.simulate(seed=seeds, keep_state=True, **dict(kw, t_end=T / 2))
    order = np.arange(e)
    order[into] = source
    rest = fl.simulate(start=half.state[order].reseed(later), **kw)
    assert np.any(rest.event_time > T / 2) and np.any(np.isnan(rest.event_time))
    for name in ("X", "U", "status", "event_time", "flyer_status", "flyer_event_time"):
        assert _same(getattr(on_device, name), getattr(rest, name)), name


def test_bad_copies_are_refused():
    from flonon_ti.params import build_problem
    device = ensemble.DeviceEnsemble(build_problem(dict(n_flyers=2, t_end=1.0, seed=np.arange(4))))
    with pytest.raises(ValueError, match="^into is not allowed: distinct formations, none of them a source"):
        device.copy_formations([1, 2], [2, 0])
    with pytest.raises(ValueError, match=r"^into and source are not allowed: .* in \[0, 4\)"):
        device.copy_formations([1, 7], [0, 0])
    device.close()
