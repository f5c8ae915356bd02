"""Continuum vs chain, nonlinear: a spreading block and travelling waves (Oza et al. anchor).

Oza, Kanso & Shelley (2025) coarse-grain in-line flapping swimmers into density
and force PDEs and report unstable uniform states, travelling waves on periodic
domains, and finite schools that spread as a rarefaction plus a shock.  Here:

Block (stable regime, ``/discrete/block``, ``/continuum/block``)
    An open chain whose members ``BLOCK`` start compressed (``S = S_BLOCK < S*``),
    the rest on the lattice, all at ``U*``.  The reduced (equilibrium) law
    ``d_t g + d_n U_e(g) = 0`` with the fundamental diagram ``U_e``
    (``continuum.model.Model.fundamental_diagram``) has the label speed
    ``c(g) = U_e'(g)``, which here falls as ``g`` grows (``c = 0.417`` in the block,
    ``0.371`` on the lattice).  So the block's front (lattice ahead, block behind:
    diverging characteristics) opens into a rarefaction fan with edges ``c(g*)``
    and ``c(g_block)``, and its back (block ahead, lattice behind) is a shock at
    the Rankine-Hugoniot speed ``[U_e]/[g]``: the compressed school spreads as a
    rarefaction plus a shock.  Gaps of the chain are averaged over a flapping
    period; edges are where the gap crosses 10 %, 50 % and 90 % of the jump.
    The chain's shock is monotone; the continuum's is dispersive (the box
    closure is BBM-like): it rings behind the shock, undershooting by 25-30 % of
    the jump, converged in ``dn`` -- a short-wave failure of the PDE.

Ring (weakly unstable regime, ``/discrete/ring``, ``/continuum/ring``)
    ``N_RING`` members on a ring of ``N_RING g*`` seeded with the ``m = RING_MODE``
    Bloch mode.  Long waves grow (``D < 0``) until the nonlinear thrust law
    saturates them: a travelling wave of permanent form, whose amplitude and
    label speed are compared.  (The strongly unstable baseline ring collides
    within tens of periods in both descriptions.)
"""

from __future__ import annotations

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_school"

# ------------------------------------------------------------------ parameter block
N_BLOCK = (300, 120)
BLOCK = ((51, 150), (21, 60))          # first and last member of the compressed block
S_BLOCK = 1.15                         # S* = 1.243 in the stable regime: 7.5 % compression
T_BLOCK = (300.0, 80.0)
N_RING = 32
RING_MODE = 4
RING_SEED = (0.02, 0.08)
T_RING = (3000.0, 900.0)
DT_DISCRETE = 0.01
DT_CONTINUUM = 0.05
CELLS_PER_MEMBER = 2
SNAPSHOTS = 6


def _reduced_waves(model, s_block):
    """Shock and fan speeds of the equilibrium law at the block's two edges."""
    lat = model.lattice()
    fd = model.fundamental_diagram(np.array([lat.spacing, s_block]))
    # a member at gap g relaxes to U_e(g); the block's wake age is g/U_e, so solve for it
    from scipy.optimize import brentq

    def age_of_gap(g):
        return brentq(lambda h: float(model.fundamental_diagram(np.array([h])).gap[0]) - g,
                      lat.spacing - 0.4, lat.spacing + 0.3)

    g_star, g_block = lat.gap, s_block * lat.speed
    h_block = age_of_gap(g_block)
    fb = model.fundamental_diagram(np.array([h_block]))
    u_star, u_block = lat.speed, float(fb.speed[0])
    c_star, c_block = float(fd.wave_speed[0]), float(fb.wave_speed[0])
    shock = (u_star - u_block) / (g_star - g_block)
    return dict(g_star=g_star, g_block=g_block, u_block=u_block, c_star=c_star, c_block=c_block,
                shock_speed=shock, block_wake_age=h_block)


def run(path, quick=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve

    k = 1 if quick else 0
    params = dict(stable=CC.STABLE, weak=CC.WEAK, n_block=N_BLOCK[k], block=BLOCK[k], s_block=S_BLOCK,
                  t_block=T_BLOCK[k], n_ring=N_RING, ring_mode=RING_MODE, ring_seed=RING_SEED[k],
                  t_ring=T_RING[k], dt_discrete=DT_DISCRETE, dt_continuum=DT_CONTINUUM,
                  cells_per_member=CELLS_PER_MEMBER)
    with CC.output_file(path, experiment=NAME, quick=quick, parameters=params,
                        description="block spreading (shock + rarefaction) and ring travelling waves") as f:
        # ---------------------------------------------------------------- block
        model = CC.continuum_model(CC.STABLE)
        lat = model.lattice()
        n, (b0, b1), t_end = N_BLOCK[k], BLOCK[k], T_BLOCK[k]
        members = np.arange(2, n + 1)
        s0 = np.where((members >= b0) & (members <= b1), S_BLOCK, lat.spacing)
        res = fl.simulate(n_flyers=n, t_end=t_end, dt=DT_DISCRETE, save_every=0.05, spacing=s0[None, :],
                          **CC.discrete_kwargs(CC.STABLE))
        snap = max(1.0, float(round(t_end / SNAPSHOTS)))     # whole periods: both solvers' save grids
        keep = np.arange(0, res.t.size, int(round(snap / 0.05)))
        gaps = res.X[0][:, :-1] - res.X[0][:, 1:]
        gbar = CC.period_mean(res.t, gaps, axis=0)
        grp = f["discrete"].create_group("block")
        C.put_result(grp, res, trajectories=False, description="compressed block in a lattice")
        C.put(grp, "t", res.t[keep], "periods", "snapshot times", "snap")
        C.put(grp, "gap_mean", gbar[keep], "A", "gaps g_n (n = 2..N) averaged over a period", "snap, member")

        def g_init(lab):
            return np.where((lab >= b0 - 0.5) & (lab < b1 + 0.5), S_BLOCK, lat.spacing) * lat.speed

        cres = solve(model, Grid(n, "open", CELLS_PER_MEMBER), t_end, DT_CONTINUUM, save_every=snap,
                     initial_gap=g_init)
        CC.put_continuum(f["continuum"].create_group("block"), cres, description="PDE, same block")
        a = f["analysis"].create_group("block")
        for key, v in _reduced_waves(model, S_BLOCK).items():
            a.attrs[key] = v
        a.attrs["front_label"] = b0 - 0.5
        a.attrs["back_label"] = b1 + 0.5

        # ---------------------------------------------------------------- ring
        wmodel = CC.continuum_model(CC.WEAK)
        wl = wmodel.lattice()
        q = 2 * np.pi * RING_MODE / N_RING
        seed, t_ring = RING_SEED[k], T_RING[k]
        lab = np.arange(2, N_RING + 1)
        spacing = wl.spacing * (1 + seed * np.cos(q * (lab - 1.0)))
        rres = fl.simulate(n_flyers=N_RING, t_end=t_ring, dt=DT_DISCRETE, save_every=1.0, geometry="cyclic",
                           length=N_RING * wl.gap, spacing=spacing[None, :], **CC.discrete_kwargs(CC.WEAK))
        C.put_result(f["discrete"].create_group("ring"), rres, description="ring seeded with a Bloch mode")
        cring = solve(wmodel, Grid(N_RING, "cyclic", CELLS_PER_MEMBER), t_ring, DT_CONTINUUM, save_every=1.0,
                      initial_gap=lambda n_: wl.gap * (1 + seed * np.cos(q * (n_ - 1.0))))
        CC.put_continuum(f["continuum"].create_group("ring"), cring, description="PDE ring, same seed")
        r = f["analysis"].create_group("ring")
        x = rres.X[0]
        rg = np.empty_like(x)
        rg[:, 1:] = x[:, :-1] - x[:, 1:]
        rg[:, 0] = x[:, -1] + N_RING * wl.gap - x[:, 0]
        C.put(r, "discrete_gap", rg, "A", "ring gaps at whole periods", "save, member")
        for name, t, g, labels in (("discrete", rres.t, rg, np.arange(1, N_RING + 1.0)),
                                   ("continuum", cring.t, cring.gap, cring.labels)):
            amp = CC.mode_amplitude(g - wl.gap, labels, q)
            C.put(r, f"{name}_mode", amp, "A", f"m = {RING_MODE} Bloch amplitude of the gaps", "save")
            late = t >= 0.8 * t[-1]
            s_late = g[late] / wl.speed
            r.attrs[f"{name}_spacing_min"] = float(np.nanmin(s_late))
            r.attrs[f"{name}_spacing_max"] = float(np.nanmax(s_late))
            rate = CC.fit_rate(t, amp, 0.8 * t[-1], t[-1])
            r.attrs[f"{name}_label_speed"] = float(rate.imag / q)
            r.attrs[f"{name}_late_growth"] = float(rate.real)
        r.attrs["linear_label_speed"] = float(
            __import__("flonon_ti.continuum.linear", fromlist=["ring_rates"]).ring_rates(
                wmodel.linear_chain(), q, "exact", 1)[0].imag / q)
        r.attrs["discrete_status"] = str(rres.status[0])
        r.attrs["continuum_status"] = cring.status


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        a = f["analysis"]["block"]
        for key in ("shock_speed", "c_star", "c_block", "u_block"):
            out[f"block_theory_{key}"] = float(a.attrs[key])
        d = f["discrete"]["block"]
        t, gd = C.get(d, "t"), C.get(d, "gap_mean")
        c = CC.read_continuum(f["continuum"]["block"])
        g_star, g_block = float(a.attrs["g_star"]), float(a.attrs["g_block"])
        members = np.arange(2, gd.shape[1] + 2, dtype=float)
        mid = 0.5 * (a.attrs["front_label"] + a.attrs["back_label"])
        edges = {}
        for name, times, labels, rows in (("discrete", t, members, gd), ("continuum", c["t"], c["labels"], c["gap"])):
            for tag, frac, side in (("fan_fast", 0.9, "front"), ("fan_mid", 0.5, "front"),
                                    ("fan_slow", 0.1, "front"), ("shock", 0.5, "back")):
                level = g_star - frac * (g_star - g_block)
                pts = []
                for i in range(1, len(times)):
                    row = rows[i]
                    inside = np.isfinite(row) & (row < level)
                    part = (labels < mid) if side == "front" else (labels > mid)
                    cand = labels[inside & part] if side == "front" else labels[inside & ~(labels < mid)]
                    if cand.size:
                        pts.append((times[i], cand.min() if side == "front" else cand.max()))
                if len(pts) >= 2:
                    pts = np.array(pts)
                    edges[f"block_{name}_{tag}_speed"] = float(np.polyfit(pts[:, 0], pts[:, 1], 1)[0])
        out.update(edges)
        # dispersive ringing behind the shock: undershoot below the block, relative to the jump
        jump = g_star - g_block
        last = max(i for i in range(len(gd)) if np.isfinite(gd[i]).any())   # the period mean ends early
        out["block_discrete_undershoot"] = float((g_block - np.nanmin(gd[last])) / jump)
        out["block_continuum_undershoot"] = float((g_block - np.nanmin(c["gap"][-1])) / jump)
        r = f["analysis"]["ring"]
        for name in ("discrete", "continuum"):
            out[f"ring_{name}_spacing_min"] = float(r.attrs[f"{name}_spacing_min"])
            out[f"ring_{name}_spacing_max"] = float(r.attrs[f"{name}_spacing_max"])
            out[f"ring_{name}_label_speed"] = float(r.attrs[f"{name}_label_speed"])
            out[f"ring_{name}_late_growth"] = float(r.attrs[f"{name}_late_growth"])
            out[f"ring_{name}_ok"] = float(r.attrs[f"{name}_status"] == "ok")
        out["ring_linear_label_speed"] = float(r.attrs["linear_label_speed"])
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        fig, axes = C.figure(3, 1, width=4.6, height=3.6)
        a = f["analysis"]["block"]
        d = f["discrete"]["block"]
        t, gd = C.get(d, "t"), C.get(d, "gap_mean")
        c = CC.read_continuum(f["continuum"]["block"])
        ax = axes[0][0]
        members = np.arange(2, gd.shape[1] + 2)
        for i in range(0, len(t), max(1, len(t) // 4)):
            col = C.COLORS[(i // max(1, len(t) // 4)) % 8]
            ax.plot(members, gd[i] / a.attrs["g_star"], "-", color=col, lw=2, alpha=0.6, label=f"chain t={t[i]:.0f}")
            jc = int(np.argmin(np.abs(c["t"] - t[i])))
            ax.plot(c["labels"], c["gap"][jc] / a.attrs["g_star"], "k--", lw=0.8)
            # reduced theory: shock and fan edges
            ts = t[i]
            ax.axvline(a.attrs["back_label"] + a.attrs["shock_speed"] * ts, color=col, ls=":", lw=0.8)
            ax.axvspan(a.attrs["front_label"] + a.attrs["c_star"] * ts, a.attrs["front_label"] + a.attrs["c_block"] * ts,
                       color=col, alpha=0.12, lw=0)
        ax.plot([], [], "k--", lw=0.8, label="continuum")
        ax.plot([], [], "k:", lw=0.8, label="shock (RH) / fan (shaded), reduced law")
        ax.set_xlabel("member n")
        ax.set_ylabel("g / g*")
        ax.legend(fontsize=6)
        r = f["analysis"]["ring"]
        ax = axes[0][1]
        dm = C.get(r, "discrete_mode")
        cm = C.get(r, "continuum_mode")
        dr = f["discrete"]["ring"]
        cr = CC.read_continuum(f["continuum"]["ring"])
        ax.semilogy(C.get(dr, "t"), np.abs(dm), "k-", label="chain |mode|")
        ax.semilogy(cr["t"], np.abs(cm), "--", color=C.COLORS[1], label="continuum |mode|")
        ax.set_xlabel("t (periods)")
        ax.set_ylabel(f"|m={RING_MODE} amplitude| (A)")
        ax.legend(fontsize=7)
        ax = axes[0][2]
        rg = C.get(r, "discrete_gap")
        ax.plot(np.arange(1, rg.shape[1] + 1), rg[-1], "o-", color="k", ms=3, label="chain, final")
        ax.plot(cr["labels"], cr["gap"][-1], "--", color=C.COLORS[1], label="continuum, final")
        ax.set_xlabel("member n")
        ax.set_ylabel("gap (A)")
        ax.set_title("ring: travelling wave", fontsize=9)
        ax.legend(fontsize=7)
    C.save_figure(fig, png_path, "Nonlinear: block spreading and ring travelling waves")
