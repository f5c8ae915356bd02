"""Continuum vs chain: a kick on the leader of a long chain (N = 10^2 - 10^4).

Stable regime (:data:`continuum_common.STABLE`).  A brief backward impulse on the
leader (``fl.Impulse``, magnitude ``KICK`` in ``F0`` x periods) slows it by
``a |KICK|``; drag restores its speed at rate ``gamma``, leaving it displaced by
``a KICK / gamma``.  Every member must end up displaced by the same amount
(``H(0) = 1``), and the displacement front travels down the chain at the
long-wave speed ``c1 = K/(gamma + K S*)`` members per period while spreading as
``sqrt(2 D t)`` (``flonon_ti.continuum.linear.long_wave``).

* ``/discrete/stable``: the flapping chain of ``N`` (E = 2: kicked and an unkicked
  twin; their difference removes the flapping exactly as far as it is linear).
* ``/continuum/stable``: the PDE for the same ``N``; ``/continuum/stable_long``:
  the PDE for ``N_LONG`` members (10^4) on the same cells, whose first ``N`` must
  agree with it to round-off -- the tail never acts on the front (one-way
  coupling, no tail boundary condition).
* front position and width from the gap perturbation ``dg = -d_n(dX)``: its
  first moment (members) and variance, fitted against time.

Baseline regime (``/discrete/baseline``, ``/continuum/baseline``): a chain of
``N_UNSTABLE = 6`` (longer flapping chains break by themselves: their own
flapping seeds the instability, paper Sec. V.A) with a small kick.  The
disturbance grows down the chain (gain up to 2.5 per member near resonance for
the chain, up to 3.2 for the continuum, see ``continuum_ac``); the peak response
of each member, its growth per member and any collision are compared.
"""

from __future__ import annotations

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_kick"

# ------------------------------------------------------------------ parameter block
N = (1000, 150)                 # discrete and continuum chain, full / quick
N_LONG = (10000, 1000)          # continuum only
T_END = (400.0, 100.0)
KICK = -0.01                    # F0 x periods: slows the leader by a |KICK| ~ 0.19 A f (2.6 %)
KICK_T0, KICK_DURATION, KICK_SIGMA = 5.0, 0.5, 0.1
DT_DISCRETE = 0.01
DT_CONTINUUM = 0.05
CELLS_PER_MEMBER = 2
SAVE_EVERY = 1.0
N_UNSTABLE = 6                  # the flapping chain of the baseline survives 6; 9 or more collide
KICK_UNSTABLE = -3e-4
T_UNSTABLE = 40.0


def _kick(magnitude):
    import flonon_ti as fl
    return fl.Impulse(1, magnitude, KICK_T0, KICK_DURATION, KICK_SIGMA)


def _moments(labels, dg):
    """First moment and variance of a pulse over the label axis (rows = times)."""
    w = np.where(np.isfinite(dg), dg, 0.0)
    mass = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (w * labels).sum(axis=1) / mass
        var = (w * (labels - mean[:, None]) ** 2).sum(axis=1) / mass
    return mean, var


def run(path, quick=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve

    k = 1 if quick else 0
    n, n_long, t_end = N[k], N_LONG[k], T_END[k]
    params = dict(regime=CC.STABLE, n=n, n_long=n_long, t_end=t_end, kick=KICK, kick_t0=KICK_T0,
                  kick_duration=KICK_DURATION, kick_sigma=KICK_SIGMA, dt_discrete=DT_DISCRETE,
                  dt_continuum=DT_CONTINUUM, cells_per_member=CELLS_PER_MEMBER, n_unstable=N_UNSTABLE,
                  kick_unstable=KICK_UNSTABLE, t_unstable=T_UNSTABLE, baseline=CC.BASELINE)
    with CC.output_file(path, experiment=NAME, quick=quick, parameters=params,
                        description="kick on the leader: displacement front, chain vs continuum") as f:
        model = CC.continuum_model(CC.STABLE)
        lat = model.lattice()
        res = fl.simulate(n_flyers=n, t_end=t_end, dt=DT_DISCRETE, save_every=SAVE_EVERY,
                          spacing=lat.spacing, forcing=(fl.Impulse(1, np.array([KICK, 0.0]), KICK_T0,
                                                                  KICK_DURATION, KICK_SIGMA),),
                          **CC.discrete_kwargs(CC.STABLE))
        C.put_result(f["discrete"].create_group("stable"), res,
                     description="formation 0 kicked, formation 1 its unkicked twin")
        cres = solve(model, Grid(n, "open", CELLS_PER_MEMBER), t_end, DT_CONTINUUM, save_every=SAVE_EVERY,
                     forcing=_kick(KICK))
        CC.put_continuum(f["continuum"].create_group("stable"), cres, description="PDE, same kick")
        long = solve(model, Grid(n_long, "open", CELLS_PER_MEMBER), t_end, DT_CONTINUUM,
                     save_every=SAVE_EVERY, forcing=_kick(KICK),
                     save_cells=slice(0, cres.grid.n_cells))
        CC.put_continuum(f["continuum"].create_group("stable_long"), long,
                         description=f"PDE, chain of {n_long} (first {n} members saved)")

        a = f["analysis"].create_group("stable")
        dx = res.X[0] - res.X[1]                       # (nt, N): response of member n
        members = np.arange(1, n + 1, dtype=float)
        C.put(a, "t", res.t, "periods", "save times", "save")
        C.put(a, "discrete_displacement", dx, "A", "X(kicked) - X(twin)", "save, member")
        cdx = cres.at_members(cres.displacement, members[1:])
        cdx = np.concatenate([(cres.leader_position - lat.speed * cres.t)[:, None], cdx], axis=1)
        C.put(a, "continuum_displacement", cdx, "A", "X - X* at the members", "save, member")
        ldx = long.at_members(long.displacement, members[1:])
        C.put(a, "long_displacement", ldx, "A", "long chain, X - X*", "save, member")
        chain = model.linear_chain()
        shift = model.thrust_coefficient * KICK / chain.damping
        a.attrs["leader_shift_theory"] = shift
        # front: moments of the gap perturbation dg_n = dX_{n-1} - dX_n
        for name, disp in (("discrete", dx), ("continuum", cdx)):
            dg = disp[:, :-1] - disp[:, 1:]
            mean, var = _moments(members[1:], dg)
            C.put(a, f"{name}_front", mean, "members", "first moment of dg", "save")
            C.put(a, f"{name}_width2", var, "members^2", "variance of dg", "save")
        from flonon_ti.continuum.linear import long_wave
        lw = long_wave(chain)
        a.attrs["c1"] = lw.c1
        a.attrs["diffusion"] = lw.diffusion
        a.attrs["long_wall_time_s"] = long.wall_time
        a.attrs["long_cells"] = long.grid.n_cells
        a.attrs["long_status"] = long.status

        # baseline: growth to collision
        base = CC.continuum_model(CC.BASELINE)
        blat = base.lattice()
        bres = fl.simulate(n_flyers=N_UNSTABLE, t_end=T_UNSTABLE, dt=DT_DISCRETE, save_every=0.05,
                           spacing=blat.spacing, forcing=(fl.Impulse(1, np.array([KICK_UNSTABLE, 0.0]), KICK_T0,
                                                                    KICK_DURATION, KICK_SIGMA),),
                           **CC.discrete_kwargs(CC.BASELINE))
        C.put_result(f["discrete"].create_group("baseline"), bres, description="kicked and twin")
        bc = solve(base, Grid(N_UNSTABLE, "open", 4), T_UNSTABLE, 0.02, save_every=0.1,
                   forcing=_kick(KICK_UNSTABLE))
        CC.put_continuum(f["continuum"].create_group("baseline"), bc, description="PDE, same kick")
        b = f["analysis"].create_group("baseline")
        # peak response of each member before the first event
        ddx = bres.X[0] - bres.X[1]
        C.put(b, "discrete_peak", np.nanmax(np.abs(ddx), axis=0), "A", "max |dX_n| before events", "member")
        cpk = np.nanmax(np.abs(bc.at_members(bc.displacement, np.arange(2, N_UNSTABLE + 1))), axis=0)
        C.put(b, "continuum_peak", np.concatenate([[np.nan], cpk]), "A", "max |X - X*|", "member")
        b.attrs["discrete_status"] = str(bres.status[0])
        b.attrs["discrete_event_time"] = float(bres.event_time[0])
        b.attrs["discrete_event_flyer"] = int(bres.event_flyer[0])
        b.attrs["twin_status"] = str(bres.status[1])
        b.attrs["twin_event_time"] = float(bres.event_time[1])
        b.attrs["twin_event_flyer"] = int(bres.event_flyer[1])
        b.attrs["continuum_status"] = bc.status
        b.attrs["continuum_event_time"] = bc.event_time
        b.attrs["continuum_event_label"] = bc.event_label


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        a = f["analysis"]["stable"]
        t = C.get(a, "t")
        p = CC.read_continuum(f["continuum"]["stable"])
        out["n_members"] = float(p["n_members"])
        fit = (t >= max(0.25 * t[-1], KICK_T0 + 5.0))
        for name in ("discrete", "continuum"):
            front, w2 = C.get(a, f"{name}_front"), C.get(a, f"{name}_width2")
            ok = fit & np.isfinite(front)
            out[f"{name}_front_speed"] = float(np.polyfit(t[ok], front[ok], 1)[0])
            out[f"{name}_diffusion"] = float(0.5 * np.polyfit(t[ok], w2[ok], 1)[0])
            disp = C.get(a, f"{name}_displacement")
            out[f"{name}_leader_shift"] = float(disp[-1, 0])
        out["theory_front_speed_c1"] = float(a.attrs["c1"])
        out["theory_diffusion"] = float(a.attrs["diffusion"])
        out["theory_leader_shift"] = float(a.attrs["leader_shift_theory"])
        dd, cd = C.get(a, "discrete_displacement"), C.get(a, "continuum_displacement")
        scale = abs(float(a.attrs["leader_shift_theory"]))
        out["max_profile_difference_rel"] = float(np.nanmax(np.abs(dd[-1] - cd[-1])) / scale)
        ld = C.get(a, "long_displacement")
        out["long_vs_short_max_difference"] = float(np.nanmax(np.abs(ld - cd[:, 1:])))
        out["long_chain_cells"] = float(a.attrs["long_cells"])
        out["long_chain_wall_time_s"] = float(a.attrs["long_wall_time_s"])
        b = f["analysis"]["baseline"]
        out["baseline_discrete_collision_time"] = float(b.attrs["discrete_event_time"])
        out["baseline_discrete_collision_member"] = float(b.attrs["discrete_event_flyer"])
        out["baseline_twin_collision_time"] = float(b.attrs["twin_event_time"])
        out["baseline_continuum_collision_time"] = float(b.attrs["continuum_event_time"])
        out["baseline_continuum_collision_label"] = float(b.attrs["continuum_event_label"])
        dp, cp = C.get(b, "discrete_peak"), C.get(b, "continuum_peak")
        m = np.arange(1, dp.size + 1)
        sel = (m >= 2) & np.isfinite(dp) & np.isfinite(cp)
        out["baseline_discrete_gain_per_member"] = float(np.exp(np.polyfit(m[sel], np.log(dp[sel]), 1)[0]))
        out["baseline_continuum_gain_per_member"] = float(np.exp(np.polyfit(m[sel], np.log(cp[sel]), 1)[0]))
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        a = f["analysis"]["stable"]
        t = C.get(a, "t")
        dd, cd = C.get(a, "discrete_displacement"), C.get(a, "continuum_displacement")
        shift = float(a.attrs["leader_shift_theory"])
        fig, axes = C.figure(3, 1, width=4.6, height=3.6)
        ax = axes[0][0]
        members = np.arange(1, dd.shape[1] + 1)
        for j, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
            i = min(int(frac * (t.size - 1)), t.size - 1)
            ax.plot(members, dd[i] / shift, "-", color=C.COLORS[j], lw=2, alpha=0.6,
                    label=f"chain t = {t[i]:.0f}")
            ax.plot(members, cd[i] / shift, "k--", lw=0.8)
        ax.plot([], [], "k--", lw=0.8, label="continuum")
        ax.set_xlim(0, min(members[-1], 1.3 * a.attrs["c1"] * t[-1] + 20))
        ax.set_xlabel("member n")
        ax.set_ylabel("displacement / leader's final shift")
        ax.legend(fontsize=7)
        ax = axes[0][1]
        after = t > KICK_T0 + 1.0
        for name, col in (("discrete", C.COLORS[0]), ("continuum", C.COLORS[1])):
            ax.plot(t[after], C.get(a, f"{name}_front")[after], "-", color=col, label=f"{name} front (1st moment)")
        ax.plot(t, a.attrs["c1"] * (t - KICK_T0) + 1.5, "k:", label="c1 t (theory)")
        ax.set_xlabel("t (periods)")
        ax.set_ylabel("front position (members)")
        ax.legend(fontsize=7)
        ax = axes[0][2]
        b = f["analysis"]["baseline"]
        dp, cp = C.get(b, "discrete_peak"), C.get(b, "continuum_peak")
        m = np.arange(1, dp.size + 1)
        ax.semilogy(m, dp, "o-", color=C.COLORS[0], label="chain max |dX_n|")
        ax.semilogy(m, cp, "s--", color=C.COLORS[1], label="continuum max |X - X*|")
        ax.set_xlabel("member n")
        ax.set_ylabel("peak response (A)")
        cont = b.attrs["continuum_status"]
        if cont != "ok":
            cont += f" at label {b.attrs['continuum_event_label']:.1f}, t = {b.attrs['continuum_event_time']:.0f}"
        ax.set_title(f"baseline N={dp.size}: chain {b.attrs['discrete_status']}, continuum {cont}", fontsize=8)
        ax.legend(fontsize=7)
    C.save_figure(fig, png_path, "Kick on the leader: chain vs continuum")
