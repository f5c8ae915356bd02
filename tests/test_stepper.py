"""The stepping kernel: against its NumPy twin, its own order, and closed forms."""

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti.ensemble import run
from flonon_ti.params import build_problem
from flonon_ti.reference import reference_run
from flonon_ti.schemes import SCHEMES

TWIN_CASES = {
    "open-three": dict(n_flyers=3, spacing=1.25),
    "cyclic-pair-tau": dict(n_flyers=2, spacing=1.1, geometry="cyclic", length=40.0, tau=1.5),
    "self-interacting": dict(n_flyers=1, geometry="cyclic", length=15.0, tau=1.5),
    "heterogeneous-forced": dict(
        n_flyers=3, spacing=1.3, phase=[0.0, 0.7, -0.4], amplitude_ratio=[1.0, 1.2, 0.9],
        frequency_ratio=[1.0, 1.0, 1.05], mass_ratio=[1.0, 1.3, 0.8],
        forcing=(fl.DC(2, 0.1), fl.AC(1, 0.05, 0.3, 0.2, 1.0), fl.Impulse(3, -0.2, 2.0, 0.5, 0.1))),
}


@pytest.mark.parametrize("method", ["ab4", "abm6", "rk4"])
@pytest.mark.parametrize("case", sorted(TWIN_CASES))
def test_kernel_agrees_with_numpy_twin_to_round_off(case, method):
    problem = build_problem(dict(t_end=6.0, dt=0.01, save_every=0.25, method=method, **TWIN_CASES[case]))
    twin = reference_run(problem)
    res = run(problem)
    scale = np.max(np.abs(twin["X"]))
    assert np.max(np.abs(res.X[0] - twin["X"])) <= 1e-12 * scale
    assert np.max(np.abs(res.U[0] - twin["U"])) <= 1e-12 * np.max(np.abs(twin["U"]))
    assert res.status[0] == twin["status"] == "ok"


def test_twin_agrees_when_upstream_flyer_moves_backwards():
    # A hard backward push makes the leader reverse: the follower, arriving
    # there about three periods later, must meet the *latest* passage of the
    # wake, found on non-monotone Hermite pieces.  The twin finds those roots
    # with numpy's polynomial roots instead of the kernel's bisection.
    kw = dict(n_flyers=2, t_end=4.5, dt=0.01, save_every=0.05, spacing=3.2, stall_speed=-np.inf,
              separation_spacing=8.0, collision_spacing=0.0,
              forcing=(fl.DC(1, -4.0, 0.5), fl.DC(1, 4.0, 0.9)))
    problem = build_problem(kw)
    res = run(problem)
    twin = reference_run(problem)
    assert np.nanmin(res.U[0, :, 0]) < -5.0          # the leader did move backwards
    assert res.status[0] == twin["status"]
    assert abs(res.event_time[0] - twin["event_time"]) < 1e-9
    assert res.event_time[0] > 3.0                  # after the follower met the reversed wake
    scale = np.nanmax(np.abs(twin["X"]))
    assert np.nanmax(np.abs(res.X[0] - twin["X"])) < 1e-9 * scale


@pytest.mark.parametrize("method", ["ab4", "abm6", "rk4"])
def test_fitted_convergence_order(method):
    # Self-convergence over 20 periods: the wake delay spans ~120 knots, so the
    # Hermite past and the delay root are part of what is measured.
    kw = dict(n_flyers=3, t_end=20.0, save_every=None, spacing=1.25, tau=3.0, phase=[0.0, 0.3, 0.6],
              method=method)
    dts = np.array([0.04, 0.02, 0.01, 0.005])
    if method == "abm6":
        dts = dts / 2      # dt = 0.04 is at ABM6's stability limit here
    x = [fl.simulate(dt=dt, **kw).X[0, -1] for dt in dts]
    diffs = np.array([np.max(np.abs(x[i] - x[i + 1])) for i in range(len(dts) - 1)])
    slope = np.polyfit(np.log(dts[:-1]), np.log(diffs), 1)[0]
    assert slope >= SCHEMES[method].observed_order - 0.3, (slope, diffs)


def test_leader_is_unaffected_by_followers():
    alone = fl.simulate(n_flyers=1, t_end=10.0, dt=0.01, save_every=0.1)
    group = fl.simulate(n_flyers=5, t_end=10.0, dt=0.01, save_every=0.1, spacing=1.2)
    assert np.array_equal(alone.X[0, :, 0], group.X[0, :, 0])
    assert np.array_equal(alone.U[0, :, 0], group.U[0, :, 0])


def test_formation_bitwise_identical_alone_and_in_ensemble_of_1000():
    rng = np.random.default_rng(7)
    e = 1000
    m_star = rng.uniform(0.1, 1.0, e)
    spacing = rng.uniform(1.1, 1.3, e)
    m_star[417], spacing[417] = 0.16, 7 / 6
    kw = dict(n_flyers=4, t_end=5.0, dt=0.01, save_every=0.5)
    ensemble = fl.simulate(m_star=m_star, spacing=spacing[:, None], **kw)
    alone = fl.simulate(m_star=0.16, spacing=7 / 6, **kw)
    assert np.array_equal(ensemble.X[417], alone.X[0])
    assert np.array_equal(ensemble.U[417], alone.U[0])


def test_isolated_flyer_speed_matches_closed_form():
    res = fl.simulate(n_flyers=1, t_end=40.0, dt=0.01, save_every=0.01, m_star=0.16, re_f=1500.0,
                      a_star=0.375, speed=3.0)
    u = res.U[0, :, 0]
    tail = res.t >= 20.0
    u_star = fl.theory.equilibrium_speed_dimensionless(1500.0)
    assert abs(np.mean(u[tail][:-1]) / u_star - 1) < 0.005
    # Exact period balance: <b |U|^(1/2) U> = a <V^2> = a / 2.
    p = build_problem(dict(n_flyers=1, m_star=0.16, re_f=1500.0, a_star=0.375))
    a, b = p.form[0, 1], p.form[0, 2]
    balance = np.mean(b * np.sqrt(np.abs(u[tail][:-1])) * u[tail][:-1]) / (a / 2)
    assert abs(balance - 1) < 1e-5


def test_cgs_and_dimensionless_calls_agree():
    rho, mu, c, s, M, A, f = 1.0, 0.01, 3.8, 7.6, 12.0, 2.0, 3.0
    cgs = fl.simulate(units="cgs", n_flyers=2, t_end=5.0 / f, dt=0.01 / f, save_every=0.5 / f,
                      rho=rho, mu=mu, chord=c, span=s, mass=M, amplitude=A, frequency=f,
                      tau=0.5, spacing=1.2, geometry="cyclic", length=60.0)
    dim = fl.simulate(n_flyers=2, t_end=5.0, dt=0.01, save_every=0.5, m_star=M / (rho * c**2 * s),
                      re_f=rho * A * f * c / mu, a_star=A / c, tau=0.5 * f, spacing=1.2,
                      geometry="cyclic", length=60.0 / A)
    assert np.allclose(cgs.X[0] / A, dim.X[0], rtol=1e-12, atol=1e-12)
    assert np.allclose(cgs.U[0] / (A * f), dim.U[0], rtol=1e-12)
    assert np.allclose(cgs.t * f, dim.t, rtol=1e-12)


def test_window_statistics_match_numpy_on_saved_trajectory():
    # S statistics use the window's mean upstream speed: S = g f / <U_up>.
    res = fl.simulate(n_flyers=3, t_end=6.0, dt=0.01, save_every=0.01, stats_every=2.0, spacing=1.2)
    x, u = res.X[0], res.U[0]
    for w, t_end in enumerate(res.t_stats):
        window = (res.t > t_end - 2.0 + 1e-9) & (res.t <= t_end + 1e-9)
        for n in (1, 2):
            s = (x[window, n - 1] - x[window, n]) / u[window, n - 1].mean()
            assert np.isclose(res.stats["S_mean"][0, w, n], s.mean(), rtol=1e-12)
            assert np.isclose(res.stats["S_std"][0, w, n], s.std(), rtol=1e-7)
            assert np.isclose(res.stats["S_min"][0, w, n], s.min(), rtol=1e-13)
            assert np.isclose(res.stats["U_max"][0, w, n], u[window, n].max(), rtol=1e-15)
            assert np.isclose(res.stats["U_std"][0, w, n], u[window, n].std(), rtol=1e-7)
    assert np.all(np.isnan(res.stats["S_mean"][0, :, 0]))   # the open leader has no spacing


def test_hdf5_round_trip(tmp_path):
    import h5py
    res = fl.simulate(n_flyers=2, t_end=2.0, dt=0.01, save_every=0.1, stats_every=1.0,
                      m_star=np.array([0.16, 0.3]), forcing=(fl.DC(2, np.array([0.0, 0.1])),))
    path = tmp_path / "r.h5"
    res.to_hdf5(path)
    back = fl.load(path)
    assert np.array_equal(back.X, res.X) and np.array_equal(back.U, res.U)
    assert list(back.status) == list(res.status)
    assert np.array_equal(back.stats["S_mean"], res.stats["S_mean"], equal_nan=True)
    with h5py.File(path, "r") as f:           # plain h5py sees a self-describing file
        assert f.attrs["units"] == "dimensionless"
        assert f.attrs["version"] == fl.__version__
        assert "forcing" in f.attrs["config"]
        assert f["parameters/m_star"].shape == (2,)


def test_result_does_not_depend_on_thread_count(tmp_path):
    import subprocess
    import sys
    script = (
        "import sys, numpy as np, flonon_ti as fl\n"
        "fl.init('cpu', threads=1)\n"
        "r = fl.simulate(n_flyers=3, t_end=5.0, dt=0.01, save_every=0.5, m_star=np.linspace(0.1, 1, 64))\n"
        "np.save(sys.argv[1], r.X)\n"
    )
    path = tmp_path / "one_thread.npy"
    subprocess.run([sys.executable, "-c", script, str(path)], check=True, timeout=300)
    here = fl.simulate(n_flyers=3, t_end=5.0, dt=0.01, save_every=0.5, m_star=np.linspace(0.1, 1, 64))
    assert np.array_equal(np.load(path), here.X)


def test_a_second_process_of_the_same_config_compiles_nothing(tmp_path):
    # A one-thread sweep worker after a full-machine run: the thread count
    # must not enter Taichi's cache key, so the second process only loads.
    import os
    import subprocess
    import sys
    script = ("import sys, flonon_ti as fl\n"
              "fl.init('cpu', threads=None if sys.argv[1] == 'all' else int(sys.argv[1]))\n"
              "fl.simulate(n_flyers=2, t_end=0.05, dt=0.01, save_every=None, spacing=1.2)\n")
    cache = tmp_path / "cache"
    env = {**os.environ, "TI_OFFLINE_CACHE_FILE_PATH": str(cache)}

    def files():
        return sorted(str(p) for p in cache.rglob("*") if p.is_file())

    subprocess.run([sys.executable, "-c", script, "all"], check=True, timeout=300, env=env)
    first = files()
    assert len(first) > 0                       # the cache is where the test looks
    subprocess.run([sys.executable, "-c", script, "1"], check=True, timeout=300, env=env)
    assert files() == first


def test_the_kernel_arrays_record_names_the_kernels_array_parameters():
    # ensemble passes the record by keyword; the kernel repacks it by keyword.
    import inspect
    from flonon_ti.stepper import KernelArrays, advance
    names = list(inspect.signature(advance).parameters)
    assert names[:len(KernelArrays._fields)] == list(KernelArrays._fields)
    assert "first_step" in names[len(KernelArrays._fields):]


def test_reused_device_arrays_leave_no_trace_of_the_run_before():
    # A small run hands its device arrays to the next run of the same shapes. A run
    # after one whose flyers collided and stalled, and were dropped (truncate mode),
    # must give, bit for bit, what it gives on fresh arrays.
    from flonon_ti import ensemble
    shapes = dict(n_flyers=4, t_end=30.0, dt=0.01, save_every=0.5, stats_every=5.0, m_star=[0.16, 0.3])
    messy = dict(on_collision="truncate", forcing=(fl.DC(3, 1.5, 2.0), fl.DC(2, -1.6, 4.0)))
    before = fl.simulate(**shapes, **messy)
    assert set(before.flyer_status.ravel()) == {"ok", "stall", "collision"}
    pooled = lambda: [a for arrays in ensemble._pool["free"].values() for a in arrays]   # noqa: E731
    kept = pooled()            # held here, so no new array can take an old one's id
    assert kept, "a small run's arrays are kept"
    reused = fl.simulate(**shapes)
    assert {id(a) for a in kept} & {id(a) for a in pooled()}, "and reused"
    ensemble._pool["free"] = {}
    fresh = fl.simulate(**shapes)
    assert not {id(a) for a in kept} & {id(a) for a in pooled()}
    for name in ("X", "U", "status", "event_time", "flyer_status", "flyer_event_time", "n_alive"):
        np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name), err_msg=name)
    for name, value in fresh.stats.items():
        np.testing.assert_array_equal(reused.stats[name], value, err_msg=name)
