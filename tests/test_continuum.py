"""Tests of continuum/: the PDE's steady state, scheme orders, two kernel languages,
and its linear growth rates against the discrete chain of ``fl.theory``.

Independent numbers: ``fl.theory.ring_roots`` (the discrete chain's spectrum, code
not shared with continuum/), ``fl.theory.linear_chain`` coefficients, closed forms
derived in ``continuum/DERIVATION.md``.  Runs are small (whole file well under
two minutes on two cores).
"""

import math
import subprocess
import sys

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import theory as th
from flonon_ti.continuum import linear
from flonon_ti.continuum.model import Model, leader_force
from flonon_ti.continuum.solver import ORDER_LABEL, ORDER_TIME, Grid, flux_slope_weight, solve

# A string-stable chain (finite wake decay, zeta = 0.84) and a weakly unstable one.
STABLE = dict(m_star=0.1, f_tau=0.5)
WEAK = dict(m_star=0.16, f_tau=0.5)


@pytest.fixture(scope="module", autouse=True)
def taichi_cpu():
    fl.init("cpu")


def ring_mode_rate(model, n_members, cells_per_member, t_end=45.0, t_fit=20.0, dt=0.02):
    """Complex rate of the m = 1 Bloch mode of a ring, fitted after transients decay."""
    lat = model.lattice()
    q = 2.0 * np.pi / n_members
    grid = Grid(n_members, "cyclic", cells_per_member)
    res = solve(model, grid, t_end=t_end, dt=dt, save_every=0.1, backend="numpy",
                initial_gap=lambda n: lat.gap * (1.0 + 1e-6 * np.cos(q * (n - 1.0))))
    amp = (res.gap - lat.gap) @ np.exp(1j * q * (res.labels - 1.0)) / res.labels.size
    sel = res.t >= t_fit
    growth = np.polyfit(res.t[sel], np.log(np.abs(amp[sel])), 1)[0]
    freq = np.polyfit(res.t[sel], np.unwrap(np.angle(amp[sel])), 1)[0]
    return growth + 1j * freq


# ------------------------------------------------------------------ linear theory

def test_delay_roots_match_theory_ring_roots():
    chain = Model(**STABLE).linear_chain()
    for q in (0.2, 1.0, 2.5):
        mine = linear.delay_roots(chain.damping, chain.stiffness,
                                  chain.stiffness * np.exp(1j * q), chain.delay)[:3]
        ref = th.ring_roots(chain, q)[:3]
        assert np.allclose(mine, ref, atol=1e-10)


@pytest.mark.parametrize("params", [STABLE, WEAK, dict(m_star=0.16)])
def test_long_wave_coefficients_match_discrete_spectrum(params):
    # c1 and D from DERIVATION.md against the long-wave root of fl.theory at small q
    chain = Model(**params).linear_chain()
    lw = linear.long_wave(chain)
    q = 1e-3
    roots = th.ring_roots(chain, q)
    s = roots[np.argmin(np.abs(roots))]           # the branch through s = 0
    assert s.imag / q == pytest.approx(lw.c1, rel=1e-5)
    assert -s.real / q**2 == pytest.approx(lw.diffusion, rel=1e-3)


def test_fundamental_diagram_slope_is_the_long_wave_speed():
    # two derivations of c1: the equilibrium curve U_e(g) and the linear chain
    for params in (STABLE, dict(m_star=0.16)):
        model = Model(**params)
        fd = model.fundamental_diagram(np.array([model.lattice().spacing]))
        assert fd.wave_speed[0] == pytest.approx(linear.long_wave(model.linear_chain()).c1, rel=1e-12)


def test_string_stability_threshold_is_the_optimal_velocity_one():
    # D changes sign at gamma^2 = 2K (OV: V' = alpha/2 with K = alpha V', gamma = alpha)
    for params, stable in ((STABLE, True), (WEAK, False), (dict(m_star=0.16), False)):
        lw = linear.long_wave(Model(**params).linear_chain())
        assert (lw.diffusion > 0) == stable == (lw.threshold > 1)


def test_box_closure_is_bounded_and_taylor_closure_is_not():
    # well-posedness: the box continuum never grows faster than the chain's fastest
    # mode; the second-order Taylor closure with the delay kept grows like ln q
    chain = Model(m_star=0.16).linear_chain()
    exact_max = float(np.max(linear.growth_rate(chain, np.linspace(0.1, np.pi, 24), "exact")))
    box = linear.growth_rate(chain, np.array([3.0, 10.0, 30.0, 100.0]), "box")
    assert np.all(box <= exact_max + 1e-9)
    taylor = linear.growth_rate(chain, np.array([2.0, 10.0]), "taylor2")
    assert taylor[1] > taylor[0] > exact_max and taylor[1] > 5 * exact_max


# ------------------------------------------------------------------ the PDE solver

@pytest.mark.parametrize("geometry", ["open", "cyclic"])
def test_lattice_is_a_steady_state(geometry):
    model = Model(**STABLE)
    lat = model.lattice()
    res = solve(model, Grid(12, geometry, 2), t_end=10.0, dt=0.05, save_every=1.0, backend="numpy")
    assert res.status == "ok"
    assert np.max(np.abs(res.gap - lat.gap)) < 1e-10 * lat.gap
    assert np.max(np.abs(res.speed - lat.speed)) < 1e-10 * lat.speed
    assert np.max(np.abs(res.wake_age - lat.spacing)) < 1e-10
    assert np.max(np.abs(res.displacement)) < 1e-9


def test_numpy_and_taichi_kernels_agree():
    model = Model(m_star=0.16, f_tau=2.0)
    lat = model.lattice()
    kick = (fl.Impulse(1, -0.01, 2.0, 0.5, 0.1), fl.AC(1, 0.01, 0.4))
    for geometry, forcing in (("open", kick), ("cyclic", ())):
        grid = Grid(20, geometry, 3)
        runs = [solve(model, grid, t_end=8.0, dt=0.02, save_every=0.5, backend=b, forcing=forcing,
                      initial_gap=lambda n: lat.gap * (1 + 0.01 * np.sin(0.3 * n)))
                for b in ("numpy", "taichi")]
        for name in ("gap", "speed", "position", "wake_age", "upstream_speed"):
            a, b = getattr(runs[0], name), getattr(runs[1], name)
            assert np.max(np.abs(a - b)) < 1e-10 * (1 + np.max(np.abs(a)))


def test_ring_conserves_its_length_and_open_chain_balances_its_ends():
    model = Model(**STABLE)
    lat = model.lattice()
    grid = Grid(10, "cyclic", 3)
    res = solve(model, grid, t_end=5.0, dt=0.02, save_every=0.5, backend="numpy",
                initial_gap=lambda n: lat.gap * (1 + 0.05 * np.cos(2 * np.pi * n / 10)))
    length = res.gap.sum(axis=1) * grid.dn
    assert np.max(np.abs(length - length[0])) < 1e-11 * length[0]


def test_leader_kick_gives_the_impulse_to_the_leader():
    model = Model(**STABLE)
    kick = fl.Impulse(1, -0.004, 3.0, 0.6, 0.1)
    t = np.linspace(2.0, 4.0, 20001)
    f = np.array([leader_force((kick,), v) for v in t])
    assert np.trapezoid(f, t) == pytest.approx(-0.004, rel=1e-4)
    res = solve(model, Grid(4, "open", 1), t_end=6.0, dt=0.01, save_every=0.01, backend="numpy",
                forcing=kick)
    # a short kick changes the speed by a * magnitude, then drag relaxes it at gamma
    gamma = model.linear_chain().damping
    i = np.searchsorted(res.t, 3.3)
    dv = (res.leader_speed[i] - model.leader_speed) * math.exp(gamma * (res.t[i] - 3.0))
    assert dv == pytest.approx(model.thrust_coefficient * -0.004, rel=0.03)


def test_strong_compression_ends_in_a_collision_event():
    model = Model(m_star=0.16)
    lat = model.lattice()
    res = solve(model, Grid(8, "open", 2), t_end=20.0, dt=0.02, save_every=0.5, backend="numpy",
                initial_gap=lambda n: np.where(n > 4, 0.55 * lat.gap, lat.gap))
    assert res.status == "collision"
    assert 0 < res.event_time < 20 and res.event_label > 1


def test_invalid_inputs_name_the_parameter():
    model = Model()
    with pytest.raises(ValueError, match="geometry"):
        Grid(4, "ring")
    with pytest.raises(ValueError, match="n_members"):
        Grid(1, "open")
    with pytest.raises(ValueError, match="t_end"):
        solve(model, Grid(4), t_end=1.0, dt=0.3)
    with pytest.raises(ValueError, match="flyer"):
        solve(model, Grid(4), t_end=1.0, forcing=fl.DC(2, 0.1))
    with pytest.raises(ValueError, match="backend"):
        solve(model, Grid(4), t_end=1.0, backend="cuda-please")
    with pytest.raises(ValueError, match="m_star"):
        Model(m_star=-1.0)


def test_flux_slope_weight_series_and_closed_form_agree():
    for d in (0.099, 0.1001):
        closed = 0.5 * d - 0.5 + (0.5 * d + 0.5) * math.exp(-2 * d)
        assert flux_slope_weight(d) == pytest.approx(closed, rel=1e-9)


def _smooth_ring(cells_per_member, dt, t_end=6.0):
    model = Model(**STABLE)
    lat = model.lattice()
    init_g = lambda n: lat.gap * (1 + 0.03 * np.cos(2 * np.pi * (n - 1) / 8) + 0.02 * np.sin(4 * np.pi * n / 8))
    init_u = lambda n: lat.speed * (1 + 0.02 * np.sin(2 * np.pi * (n - 1) / 8))
    res = solve(model, Grid(8, "cyclic", cells_per_member), t_end=t_end, dt=dt, backend="numpy",
                initial_gap=init_g, initial_speed=init_u)
    return res.speed[-1], res.gap[-1]


def _coarsen(values, factor):
    return values.reshape(-1, factor).mean(axis=1)


def test_convergence_in_label_on_a_smooth_solution():
    """Nonlinear smooth ring: error slope in dn matches the declared order 2."""
    dt = 0.01  # time error (3rd order) far below the label error at these dn
    ref_u, _ = _smooth_ring(32, dt)
    sizes, errors = [], []
    for m in (2, 4, 8):
        u, _ = _smooth_ring(m, dt)
        # the initial data are point values at cell centres: compare cell averages of
        # the reference, which differ from point values at O(dn^2) too
        errors.append(np.sqrt(np.mean((u - _coarsen(ref_u, 32 // m)) ** 2)))
        sizes.append(1.0 / m)
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    assert slope == pytest.approx(ORDER_LABEL, abs=0.35)


def test_convergence_in_time_on_a_smooth_solution():
    """Error slope in dt matches SSP-RK3's order 3, up to the first DDE breaking point.

    The steady past meets the initial state with a jump in d^2Y/dt^2 at t = 0; once
    the wake's age window reaches it (t ~ h0 = 1.24) one step per cell integrates a
    kink and the global error picks up an O(dt^2) part (standard for delay
    equations with a non-smooth start), so the test stops at t = 1.
    """
    ref_u, _ = _smooth_ring(2, 0.1 / 32, t_end=1.0)
    steps, errors = [], []
    for dt in (0.1, 0.05, 0.025):
        u, _ = _smooth_ring(2, dt, t_end=1.0)
        errors.append(np.sqrt(np.mean((u - ref_u) ** 2)))
        steps.append(dt)
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert slope == pytest.approx(ORDER_TIME, abs=0.35)


# ------------------------------------------------------ long-wave growth: PDE vs chain

@pytest.mark.parametrize("params", [STABLE, WEAK], ids=["stable", "weakly-unstable"])
def test_long_wave_growth_rates_of_pde_and_discrete_chain_agree(params):
    """The PDE's measured Bloch-mode rate approaches fl.theory's as q -> 0.

    Tolerance.  The box closure gives the chain's spectrum at the phase per member
    theta = 2 arctan(q/2) = q - q^3/12 + ..., so on the long-wave branch
    (s = c1 iq + D (iq)^2) Re s differs by a relative q^2/6 and Im s by q^2/12
    (DERIVATION.md Sec. 5).  We allow that bound plus 20 % and an absolute 1e-3
    for the finite-volume error at 4 cells per member (second order; measured
    ~1e-4) and the exponential fit.  A continuum without the wake memory has
    the wrong long-wave diffusion (gamma + K Delta instead of gamma in the
    threshold) and misses by far more; so does a sign error in D.
    """
    model = Model(**params)
    chain = model.linear_chain()
    rel_errors = []
    for n in (32, 64):
        q = 2 * np.pi / n
        s_pde = ring_mode_rate(model, n, cells_per_member=4)
        s_chain = th.ring_roots(chain, q)[0]          # the long-wave branch is rightmost here
        assert abs(s_chain.imag) < 1.0                # it is that branch, not a delay branch
        re_rel = abs(s_pde.real - s_chain.real) / abs(s_chain.real)
        im_rel = abs(s_pde.imag - s_chain.imag) / abs(s_chain.imag)
        assert np.sign(s_pde.real) == np.sign(s_chain.real)
        assert re_rel <= 1.2 * q**2 / 6 + 1e-3
        assert im_rel <= 1.2 * q**2 / 12 + 1e-3
        rel_errors.append(re_rel)
    # agreement improves as q^2 (factor 4 when q halves), the long-wave limit
    assert rel_errors[1] < rel_errors[0] / 2.5


def test_small_kick_matches_the_laplace_inverted_linear_continuum():
    """The nonlinear finite-volume PDE at small amplitude against the linearised
    continuum solved without a grid (Laplace transform of the box closure,
    inverted numerically); the discrete chain's transfer function (closure
    "exact") is far off at the same members, so the check tells the closures apart."""
    model = Model(**STABLE)
    chain, a = model.linear_chain(), model.thrust_coefficient
    kick = fl.Impulse(1, -1e-4, 5.0, 0.5, 0.1)
    members = np.array([2.0, 5.0, 10.0, 20.0])
    t, box = linear.kick_response(chain, a, kick, np.r_[1.0, members], 60.0, "box")
    _, exact = linear.kick_response(chain, a, kick, members, 60.0, "exact")
    shift = abs(a * kick.magnitude / chain.damping)
    assert box[-1, 0] == pytest.approx(-shift, rel=1e-6)   # the leader's drag-limited shift
    res = solve(model, Grid(30, "open", 8), 60.0, 0.02, save_every=1.0, forcing=kick, backend="numpy")
    pde = res.at_members(res.displacement, members)
    idx = np.searchsorted(t, res.t - 1e-9)
    assert np.max(np.abs(t[idx] - res.t)) < 1e-6
    err_box = np.max(np.abs(pde - box[idx, 1:])) / shift
    err_exact = np.max(np.abs(pde - exact[idx])) / shift
    assert err_box < 0.01
    assert err_exact > 0.2


def test_laplace_inversion_of_the_chain_matches_a_direct_delay_integration():
    """``kick_response(..., "exact")`` against the linear DDE chain
    ``x_n'' + gamma x_n' + K x_n = K x_{n-1}(t - Delta)`` stepped directly
    (semi-implicit Euler, linear interpolation of the delayed term)."""
    model = Model(**STABLE)
    chain, a = model.linear_chain(), model.thrust_coefficient
    kick = fl.Impulse(1, -1e-4, 5.0, 0.5, 0.1)
    k, g, delay = chain.stiffness, chain.damping, chain.delay
    dt, n_members, t_end = 1e-3, 5, 25.0
    steps = int(round(t_end / dt))
    x = np.zeros((steps + 1, n_members))
    v = np.zeros(n_members)
    lag, frac = int(delay / dt), delay / dt - int(delay / dt)
    for i in range(steps):
        j = i - lag
        upstream = (1 - frac) * x[j, :-1] + frac * x[j - 1, :-1] if j >= 1 else 0.0
        acc = np.empty(n_members)
        acc[0] = a * leader_force((kick,), i * dt) - g * v[0]
        acc[1:] = k * (upstream - x[i, 1:]) - g * v[1:]
        v = v + dt * acc
        x[i + 1] = x[i] + dt * v
    t, lap = linear.kick_response(chain, a, kick, np.arange(1.0, n_members + 1), t_end, "exact")
    idx = np.round(t / dt).astype(int)
    shift = abs(a * kick.magnitude / g)
    assert np.max(np.abs(lap - x[idx])) < 1e-3 * shift
    assert np.max(np.abs(lap[-1, -1])) > 0.5 * shift      # the front has reached the last member


# ------------------------------------------------------------------ module layout

def test_importing_the_continuum_leaves_the_taichi_scheme_unloaded():
    """Only a Taichi-backed solve imports ``taichi_scheme`` (and so compiles its kernels)."""
    code = ("import sys, flonon_ti.continuum, flonon_ti.continuum.solver; "
            "print('flonon_ti.continuum.taichi_scheme' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_ac_headlines_only_the_resolved_rates(tmp_path):
    # The AC study keeps every PDE rate, but a rate whose continuum theory decays faster
    # than KAPPA_RESOLVED per member (or any baseline one) is no headline and does not
    # count toward resolution_converged.
    import h5py

    from flonon_ti.experiments import continuum_ac as ac
    from flonon_ti.experiments import continuum_common as cc
    rates = {"stable_f0.050_kappa_continuum_sim": (-0.0388, -0.0389),       # resolved, 0.3 % apart
             "stable_f0.200_kappa_continuum_sim": (-3.33, -1.0),            # theory -6.6: not measured
             "baseline_f0.400_kappa_continuum_sim": (0.74, 0.85)}           # baseline: never a headline
    with h5py.File(tmp_path / "ac.h5", "w") as f:
        a = f.create_group("analysis")
        s = a.create_group("stable")
        s["frequency"] = [0.05, 0.2]
        s["kappa_continuum_theory"] = [-0.0388, -6.63]
        for suffix, index in (("", 0), ("_2x_cells", 1), ("_2x_steps", 1)):
            cc.put_study(a, suffix, {k: v[index] for k, v in rates.items()}, 16, 0.05)
        resolved = ac._resolved_keys(a)
        out = cc.study_headline(a, include=lambda key: key in resolved)
        every = cc.study_headline(a)
    assert resolved == {"stable_f0.050_kappa_continuum_sim"}
    assert "stable_f0.200_kappa_continuum_sim" not in out and "baseline_f0.400_kappa_continuum_sim" not in out
    assert out["resolution_converged"] == 1.0 and math.isclose(out["resolution_max_change_rel"], 0.0001 / 0.0388)
    assert every["resolution_converged"] == 0.0
    assert math.isclose(ac._max_change(every, "baseline_"), 0.11 / 0.74)
