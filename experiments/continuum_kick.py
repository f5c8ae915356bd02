"""Continuum vs chain: a kick on the leader of a long chain (N = 10^2 - 10^4).

Stable regime (:data:`continuum_common.STABLE`).  A brief backward impulse on the
leader (``fl.Impulse``, magnitude ``KICK`` in ``F0`` x periods) slows it by
``a |KICK|``; drag restores its speed at rate ``gamma``, leaving it displaced by
``a KICK / gamma``.  Every member must end up displaced by the same amount
(``H(0) = 1``), and the displacement front travels down the chain at the
long-wave speed ``c1 = K/(gamma + K S*)`` members per period while spreading as
``sqrt(2 D t)`` (``continuum.linear.long_wave``).

* ``/discrete/stable``: the flapping chain of ``N`` (E = 3: kicked by ``KICK``, by
  ``KICK_LARGE`` and an unkicked twin; the difference removes the flapping as far
  as it is linear).
* ``/continuum/stable<suffix>``: the PDE for the same ``N`` at the chosen resolution
  and at its two refinements (:data:`continuum_common.RESOLUTIONS`);
  ``/continuum/stable_large``: the PDE kicked by ``KICK_LARGE``;
  ``/continuum/stable_long``: ``N_LONG`` members (10^4) on the chosen cells, whose
  first ``N`` must agree with the short chain to round-off (one-way coupling, no
  tail condition).
* ``/analysis/linear``: the linearised responses without a grid
  (``continuum.linear.kick_response``, Laplace inversion): the box continuum and
  the averaged chain (``fl.theory``'s transfer function), whose front moments over
  the same fit window are the finite-time references for ``c1`` and ``D``.
* ``/analysis/modulation``: the averaging premise (A1) tested: the flapping chain's
  front diffusion in a family of regimes with the same damping ratio ``zeta`` and
  a flapping modulation of the speed halved at each step (``M*`` doubled, the
  wake decay ``f tau`` chosen to keep ``zeta``), against the averaged chain's.
* front position and width from the gap perturbation ``dg = -d_n(dX)``: its
  first moment (members) and variance, fitted against time.

The flapping chain started on the averaged lattice is not at its own (flapping)
equilibrium: it relaxes to it through a front that runs down the chain at
``c1``.  The kick comes late enough (``KICK_T0``) for its front to trail that one
by ~20 members; a kick at t = 5 rides on it, and the chain's front diffusion
then reads 16 % lower.

Baseline regime (``/discrete/baseline``, ``/continuum/baseline<suffix>``): a chain of
``N_UNSTABLE = 6`` (longer flapping chains break by themselves: their own
flapping seeds the instability, paper Sec. V.A) with a small kick.  The
displacement response of each member (kicked minus twin for the chain, ``X - X*``
for the continuum, whose unkicked state is the lattice) is compared member by
member: its peak before any event and its growth per member.
"""

from __future__ import annotations

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_kick"

# ------------------------------------------------------------------ parameter block
N = (1000, 150, 40)             # discrete and continuum chain, full / quick / smoke
N_LONG = (10000, 1000, 80)      # continuum only
T_END = (460.0, 160.0, 90.0)
# KICK slows the leader by a |KICK| ~ 0.019 A f (0.26 %): the linear regime, where the
# long-wave theory applies.  At KICK_LARGE (2.6 %) the measured front diffusion of the
# PDE is 4.0 % (full size; quick 7.0 %) below the small-kick value: the pulse's own
# nonlinearity (c(g) depends on g) reshapes it, so it is kept as a second, nonlinear case.
KICK = -0.001                   # F0 x periods
KICK_LARGE = -0.01
# The flapping chain, started on the averaged lattice S*, relaxes to its own flapping
# equilibrium (period-strobed gaps 0.7 % below g*) through a front that runs down the
# chain at c1 itself.  A kick at t = 5 rides on that front (its diffusion then reads
# 16 % low at quick size); at t = 60 the kick's front trails it by c1 * 60 = 22 members.
KICK_T0, KICK_DURATION, KICK_SIGMA = 60.0, 0.5, 0.1
KICK_T0_UNSTABLE = 5.0
DT_DISCRETE = 0.01
# Resolution: at 2 cells per member the front (a few members wide) is under-resolved
# and the limited reconstruction sharpens it (front diffusion -57 % at quick size);
# from 4 cells per member on every headline moves < 2 % on refinement (the study in
# /analysis/resolution and the JSON's _2x_cells / _2x_steps keys).
CELLS_PER_MEMBER = 4
DT_CONTINUUM = 0.05
SAVE_EVERY = 1.0
N_UNSTABLE = 6                  # the flapping chain of the baseline survives 6; 9 or more collide
KICK_UNSTABLE = -3e-4
T_UNSTABLE = 40.0
# The baseline continuum breaks at the label scale near the leader (DERIVATION.md Sec. 8.2):
# at 4 cells per member it collides at label 2.9, at 8 at 1.3; from 16 on the collision
# time and label move < 2 % (16 -> 32 cells: t 32.6 -> 32.9, label 1.094 -> 1.078).
CELLS_UNSTABLE, DT_UNSTABLE = 16, 0.02
# A1 family: M* doubled at each step, f tau from zeta = zeta(STABLE); kick time and run
# time scaled with 1/c1 so that the fronts travel the same numbers of members.
MODULATION_M_STAR = ((0.1, 0.2, 0.4, 0.8), (0.1, 0.4), (0.1,))
MODULATION_N = 80
MODULATION_KICK = -1e-4


def _kick(magnitude, t0=KICK_T0):
    import flonon_ti as fl
    return fl.Impulse(1, magnitude, t0, KICK_DURATION, KICK_SIGMA)


def _moments(labels, dg):
    """First moment and variance of a pulse over the label axis (rows = times)."""
    w = np.where(np.isfinite(dg), dg, 0.0)
    mass = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (w * labels).sum(axis=1) / mass
        var = (w * (labels - mean[:, None]) ** 2).sum(axis=1) / mass
    return mean, var


def _front_fit(t, disp, t_end, t0=KICK_T0):
    """Front speed and diffusion of a displacement response ``disp`` (nt, members 1..).

    Fitted over the last three quarters of the time after the kick at ``t0``.
    """
    members = np.arange(2, disp.shape[1] + 1, dtype=float)
    mean, var = _moments(members, disp[:, :-1] - disp[:, 1:])
    ok = (t >= t0 + 0.25 * (t_end - t0)) & np.isfinite(mean)
    return float(np.polyfit(t[ok], mean[ok], 1)[0]), float(0.5 * np.polyfit(t[ok], var[ok], 1)[0])


def _member_response(cres, n):
    """``X - X*`` of a continuum run at members 1..n (the leader from its own ODE)."""
    lat = cres.model.lattice()
    body = cres.at_members(cres.displacement, np.arange(2, n + 1, dtype=float))
    return np.concatenate([(cres.leader_position - lat.speed * cres.t)[:, None], body], axis=1)


def _stable_continuum(f, n, t_end, suffix, cpm, dt, kick=KICK):
    from flonon_ti.continuum.solver import Grid, solve
    model = CC.continuum_model(CC.STABLE)
    cres = solve(model, Grid(n, "open", cpm), t_end, dt, save_every=SAVE_EVERY, forcing=_kick(kick))
    CC.put_continuum(f["continuum"].create_group("stable" + suffix), cres,
                     description=f"PDE, kick {kick}, {cpm} cells per member, dt {dt}")
    disp = _member_response(cres, n)
    C.put(f["analysis"]["stable"], "continuum_displacement" + suffix, disp, "A",
          "X - X* at the members", "save, member")
    return cres, disp


def _linear(f, chain, a, n, t_end):
    """Grid-free linear responses (box continuum and averaged chain) at whole periods."""
    from flonon_ti.continuum.linear import kick_response
    reach = min(n, int(chain.stiffness / (chain.damping + chain.stiffness * chain.delay) * t_end) + 40)
    g = f["analysis"].create_group("linear")
    out = {}
    for closure in ("box", "exact"):
        t, x = kick_response(chain, a, _kick(KICK), np.arange(1, reach + 1, dtype=float), t_end, closure)
        whole = np.abs(t - np.round(t)) < 1e-9
        C.put(g, f"{closure}_displacement", x[whole], "A", f"linear response, closure {closure}",
              "save, member")
        out[closure] = _front_fit(t[whole], x[whole], t_end)
    C.put(g, "t", t[whole], "periods", "times", "save")
    return out


def _modulation(f, m_stars):
    """Chain vs averaged-chain front diffusion as the flapping modulation shrinks."""
    import flonon_ti as fl
    from scipy.optimize import brentq
    from flonon_ti.continuum.linear import kick_response, long_wave
    from flonon_ti.continuum.model import Model
    zeta = CC.continuum_model(CC.STABLE).linear_chain().damping_ratio
    g = f["analysis"].create_group("modulation")
    rows = []
    for m_star in m_stars:
        f_tau = brentq(lambda ft: Model(m_star=m_star, f_tau=ft).linear_chain().damping_ratio - zeta, 0.2, 2.0)
        reg = dict(CC.STABLE, m_star=m_star, f_tau=f_tau)
        model = CC.continuum_model(reg)
        chain, lat, lw = model.linear_chain(), model.lattice(), long_wave(model.linear_chain())
        # the same members travelled as in the stable regime's quick run
        scale = CC.continuum_model(CC.STABLE).linear_chain()
        scale = long_wave(scale).c1 / lw.c1
        t0, t_end = float(np.ceil(KICK_T0 * scale)), float(np.ceil((KICK_T0 + 100.0) * scale))
        res = fl.simulate(n_flyers=MODULATION_N, t_end=t_end, dt=DT_DISCRETE, save_every=SAVE_EVERY,
                          spacing=lat.spacing, forcing=(fl.Impulse(1, np.array([MODULATION_KICK, 0.0]), t0,
                                                                  KICK_DURATION, KICK_SIGMA),),
                          **CC.discrete_kwargs(reg))
        c_chain, d_chain = _front_fit(res.t, res.X[0] - res.X[1], t_end, t0)
        t, x = kick_response(chain, model.thrust_coefficient, _kick(MODULATION_KICK, t0),
                             np.arange(1, MODULATION_N + 1, dtype=float), t_end, "exact")
        whole = np.abs(t - np.round(t)) < 1e-9
        c_lin, d_lin = _front_fit(t[whole], x[whole], t_end, t0)
        rows.append([m_star, f_tau, model.thrust_coefficient / (8 * np.pi * lat.speed), lw.c1,
                     lw.diffusion, c_lin, d_lin, c_chain, d_chain, t_end])
    cols = ("m_star", "f_tau", "modulation", "c1", "diffusion", "linear_front_speed", "linear_diffusion",
            "chain_front_speed", "chain_diffusion", "t_end")
    units = ("", "periods", "", "members/period", "members^2/period", "members/period",
             "members^2/period", "members/period", "members^2/period", "periods")
    for j, (name, unit) in enumerate(zip(cols, units)):
        C.put(g, name, np.array([r[j] for r in rows]), unit, name.replace("_", " "), "regime")


def _baseline(f):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve
    base = CC.continuum_model(CC.BASELINE)
    blat = base.lattice()
    bres = fl.simulate(n_flyers=N_UNSTABLE, t_end=T_UNSTABLE, dt=DT_DISCRETE, save_every=0.05,
                       spacing=blat.spacing, forcing=(fl.Impulse(1, np.array([KICK_UNSTABLE, 0.0]),
                                                                KICK_T0_UNSTABLE, KICK_DURATION, KICK_SIGMA),),
                       **CC.discrete_kwargs(CC.BASELINE))
    C.put_result(f["discrete"].create_group("baseline"), bres, description="kicked and twin")
    b = f["analysis"].create_group("baseline")
    C.put(b, "discrete_peak", np.nanmax(np.abs(bres.X[0] - bres.X[1]), axis=0), "A",
          "max |dX_n| (kicked - twin) before events", "member")
    for attr in ("status", "event_time", "event_flyer"):
        b.attrs[f"discrete_{attr}"] = np.asarray(getattr(bres, attr))[0].item()
        b.attrs[f"twin_{attr}"] = np.asarray(getattr(bres, attr))[1].item()
    numbers = {}
    for suffix, cpm, dt in CC.resolutions(CELLS_UNSTABLE, DT_UNSTABLE):
        bc = solve(base, Grid(N_UNSTABLE, "open", cpm), T_UNSTABLE, dt, save_every=0.1,
                   forcing=_kick(KICK_UNSTABLE, KICK_T0_UNSTABLE))
        CC.put_continuum(f["continuum"].create_group("baseline" + suffix), bc, description="PDE, same kick")
        peak = np.nanmax(np.abs(_member_response(bc, N_UNSTABLE)), axis=0)
        C.put(b, "continuum_peak" + suffix, peak, "A", "max |X - X*| at the members", "member")
        numbers[suffix] = dict(baseline_continuum_collision_time=bc.event_time,
                               baseline_continuum_collision_label=bc.event_label,
                               baseline_continuum_gain_per_member=_gain(peak))
    return numbers


def _gain(peak):
    m = np.arange(1, peak.size + 1)
    sel = (m >= 2) & np.isfinite(peak)
    return float(np.exp(np.polyfit(m[sel], np.log(peak[sel]), 1)[0]))


def run(path, quick=False, smoke=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve

    k = C.size_index(quick, smoke)
    n, n_long, t_end = N[k], N_LONG[k], T_END[k]
    params = dict(regime=CC.STABLE, n=n, n_long=n_long, t_end=t_end, kick=KICK, kick_large=KICK_LARGE,
                  kick_t0=KICK_T0, kick_t0_unstable=KICK_T0_UNSTABLE, kick_duration=KICK_DURATION, kick_sigma=KICK_SIGMA,
                  dt_discrete=DT_DISCRETE, dt_continuum=DT_CONTINUUM, cells_per_member=CELLS_PER_MEMBER,
                  resolution_reason="2 cells per member under-resolve the front (diffusion -57 %); "
                                    "from 4 on every headline moves < 2 % on refinement; the baseline "
                                    "continuum's collision converges only from 16 cells per member",
                  n_unstable=N_UNSTABLE, kick_unstable=KICK_UNSTABLE, t_unstable=T_UNSTABLE,
                  cells_unstable=CELLS_UNSTABLE, dt_unstable=DT_UNSTABLE, baseline=CC.BASELINE,
                  modulation_m_star=MODULATION_M_STAR[k], modulation_n=MODULATION_N,
                  modulation_kick=MODULATION_KICK)
    with CC.output_file(path, experiment=NAME, quick=quick, smoke=smoke, parameters=params,
                        description="kick on the leader: displacement front, chain vs continuum") as f:
        model = CC.continuum_model(CC.STABLE)
        lat, chain = model.lattice(), model.linear_chain()
        res = fl.simulate(n_flyers=n, t_end=t_end, dt=DT_DISCRETE, save_every=SAVE_EVERY, spacing=lat.spacing,
                          forcing=(fl.Impulse(1, np.array([KICK, KICK_LARGE, 0.0]), KICK_T0,
                                              KICK_DURATION, KICK_SIGMA),), **CC.discrete_kwargs(CC.STABLE))
        C.put_result(f["discrete"].create_group("stable"), res,
                     description="formation 0 kicked by KICK, 1 by KICK_LARGE, 2 the unkicked twin")
        a = f["analysis"].create_group("stable")
        C.put(a, "t", res.t, "periods", "save times", "save")
        C.put(a, "discrete_displacement", res.X[0] - res.X[2], "A", "X(kicked) - X(twin)", "save, member")
        C.put(a, "discrete_displacement_large", res.X[1] - res.X[2], "A", "KICK_LARGE - twin", "save, member")
        a.attrs["leader_shift_theory"] = model.thrust_coefficient * KICK / chain.damping
        from flonon_ti.continuum.linear import long_wave
        lw = long_wave(chain)
        a.attrs["c1"] = lw.c1
        a.attrs["diffusion"] = lw.diffusion
        for suffix, cpm, dt in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
            cres, disp = _stable_continuum(f, n, t_end, suffix, cpm, dt)
            speed, diff = _front_fit(res.t, disp, t_end)
            dd = res.X[0, -1] - res.X[2, -1]
            CC.put_study(f["analysis"], suffix, dict(
                continuum_front_speed=speed, continuum_diffusion=diff, continuum_leader_shift=disp[-1, 0],
                max_profile_difference_rel=np.max(np.abs(dd - disp[-1])) / abs(a.attrs["leader_shift_theory"])),
                cpm, dt)
        _, large = _stable_continuum(f, n, t_end, "_large", CELLS_PER_MEMBER, DT_CONTINUUM, KICK_LARGE)
        long = solve(model, Grid(n_long, "open", CELLS_PER_MEMBER), t_end, DT_CONTINUUM,
                     save_every=SAVE_EVERY, forcing=_kick(KICK), save_cells=slice(0, cres.grid.n_cells))
        CC.put_continuum(f["continuum"].create_group("stable_long"), long,
                         description=f"PDE, chain of {n_long} (first {n} members saved)")
        short = f["analysis"]["stable"]["continuum_displacement"][:, 1:]
        a.attrs["long_vs_short_max_difference"] = float(np.nanmax(np.abs(_member_response(long, n)[:, 1:] - short)))
        a.attrs["long_wall_time_s"] = long.wall_time
        a.attrs["long_cells"] = long.grid.n_cells
        a.attrs["long_status"] = long.status
        for name, (c, d) in _linear(f, chain, model.thrust_coefficient, n, t_end).items():
            a.attrs[f"linear_{name}_front_speed"] = c
            a.attrs[f"linear_{name}_diffusion"] = d
        _modulation(f, MODULATION_M_STAR[k])
        for suffix, numbers in _baseline(f).items():
            study = f["analysis"]["resolution"][suffix.lstrip("_") or "chosen"]
            for key, v in numbers.items():
                study.attrs[key] = float(v)


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        an = f["analysis"]
        a = an["stable"]
        t = C.get(a, "t")
        t_end = float(t[-1])
        out["n_members"] = float(CC.read_continuum(f["continuum"]["stable"])["n_members"])
        out.update(CC.study_headline(an))
        for name, key in (("discrete", "discrete_displacement"), ("discrete_large", "discrete_displacement_large"),
                          ("continuum_large", "continuum_displacement_large")):
            disp = C.get(a, key)
            out[f"{name}_front_speed"], out[f"{name}_diffusion"] = _front_fit(t, disp, t_end)
        out["discrete_leader_shift"] = float(C.get(a, "discrete_displacement")[-1, 0])
        for key in ("c1", "diffusion", "leader_shift_theory", "linear_box_front_speed", "linear_box_diffusion",
                    "linear_exact_front_speed", "linear_exact_diffusion", "long_vs_short_max_difference"):
            out[{"c1": "theory_front_speed_c1", "diffusion": "theory_diffusion",
                 "leader_shift_theory": "theory_leader_shift"}.get(key, key)] = float(a.attrs[key])
        out["continuum_diffusion_vs_theory_rel"] = out["continuum_diffusion"] / out["theory_diffusion"] - 1.0
        out["continuum_front_speed_vs_theory_rel"] = out["continuum_front_speed"] / out["theory_front_speed_c1"] - 1.0
        out["discrete_diffusion_vs_theory_rel"] = out["discrete_diffusion"] / out["theory_diffusion"] - 1.0
        out["long_chain_cells"] = float(a.attrs["long_cells"])
        out["long_chain_wall_time_s"] = float(a.attrs["long_wall_time_s"])
        m = an["modulation"]
        for j, m_star in enumerate(C.get(m, "m_star")):
            tag = f"mstar_{m_star:g}".replace(".", "p")
            out[f"modulation_{tag}"] = float(C.get(m, "modulation")[j])
            out[f"modulation_{tag}_chain_diffusion_vs_linear_rel"] = float(
                C.get(m, "chain_diffusion")[j] / C.get(m, "linear_diffusion")[j] - 1.0)
            out[f"modulation_{tag}_chain_front_speed_vs_linear_rel"] = float(
                C.get(m, "chain_front_speed")[j] / C.get(m, "linear_front_speed")[j] - 1.0)
        b = an["baseline"]
        out["baseline_discrete_collision_time"] = float(b.attrs["discrete_event_time"])
        out["baseline_discrete_collision_member"] = float(b.attrs["discrete_event_flyer"])
        out["baseline_twin_collision_time"] = float(b.attrs["twin_event_time"])
        out["baseline_discrete_gain_per_member"] = _gain(C.get(b, "discrete_peak"))
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        a = f["analysis"]["stable"]
        t = C.get(a, "t")
        dd, cd = C.get(a, "discrete_displacement"), C.get(a, "continuum_displacement")
        shift = float(a.attrs["leader_shift_theory"])
        h = headline(h5_path)
        fig, axes = C.figure(3, 1, width=4.6, height=3.8)
        ax = axes[0][0]
        members = np.arange(1, dd.shape[1] + 1)
        for j, frac in enumerate((0.25, 0.5, 0.75, 1.0)):
            i = int(np.argmin(np.abs(t - (KICK_T0 + frac * (t[-1] - KICK_T0)))))
            ax.plot(members, dd[i] / shift, "-", color=C.COLORS[j], lw=2, alpha=0.6, label=f"chain t = {t[i]:.0f}")
            ax.plot(members, cd[i] / shift, "k--", lw=0.8)
        ax.plot([], [], "k--", lw=0.8, label="continuum (same times)")
        ax.set_xlim(0, min(members[-1], 1.2 * a.attrs["c1"] * (t[-1] - KICK_T0) + 20))
        ax.set_xlabel("member n")
        ax.set_ylabel("displacement response / leader's final shift")
        ax.set_title(f"max |chain - continuum| at t = {t[-1]:.0f}: {h['max_profile_difference_rel']:.3f}", fontsize=8)
        ax.legend(fontsize=7)
        ax = axes[0][1]
        after = t > KICK_T0 + 1.0
        labels = np.arange(2, dd.shape[1] + 1, dtype=float)
        for name, disp, col in (("chain", dd, C.COLORS[0]), ("continuum", cd, C.COLORS[1])):
            mean, var = _moments(labels, disp[:, :-1] - disp[:, 1:])
            ax.plot(t[after], var[after], "-", color=col, label=f"{name}")
        lin = f["analysis"]["linear"]
        lt, lx = C.get(lin, "t"), C.get(lin, "exact_displacement")
        _, lvar = _moments(np.arange(2, lx.shape[1] + 1, dtype=float), lx[:, :-1] - lx[:, 1:])
        ax.plot(lt[lt > KICK_T0 + 1], lvar[lt > KICK_T0 + 1], "k:", label="averaged linear chain")
        ax.set_xlabel("t (periods)")
        ax.set_ylabel("front variance (members$^2$)")
        ax.set_title(f"D: chain {h['discrete_diffusion']:.4f}, continuum {h['continuum_diffusion']:.4f}, "
                     f"theory {h['theory_diffusion']:.4f}\nc: chain {h['discrete_front_speed']:.4f}, "
                     f"continuum {h['continuum_front_speed']:.4f}, c1 {h['theory_front_speed_c1']:.4f}", fontsize=7)
        ax.legend(fontsize=7)
        ax = axes[0][2]
        b = f["analysis"]["baseline"]
        dp, cp = C.get(b, "discrete_peak"), C.get(b, "continuum_peak")
        m = np.arange(1, dp.size + 1)
        ax.semilogy(m, dp, "o-", color=C.COLORS[0], label="chain")
        ax.semilogy(m, cp, "s--", color=C.COLORS[1], label="continuum")
        ax.set_xlabel("member n")
        ax.set_ylabel("peak |displacement response| (A)")
        cont = str(b.attrs.get("continuum_status", ""))
        cstat = f["continuum"]["baseline"].attrs
        cont = cstat["status"] if cstat["status"] == "ok" else \
            f"{cstat['status']} at label {cstat['event_label']:.1f}, t = {cstat['event_time']:.0f}"
        ax.set_title(f"baseline N={dp.size}: chain {b.attrs['discrete_status']}, continuum {cont}\n"
                     f"gain/member: chain {h['baseline_discrete_gain_per_member']:.2f}, "
                     f"continuum {h['baseline_continuum_gain_per_member']:.2f}", fontsize=7)
        ax.legend(fontsize=7)
    C.save_figure(fig, png_path, "Kick on the leader: chain vs continuum (same quantity on each axis)")
