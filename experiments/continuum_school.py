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
    closure is BBM-like): it rings behind the shock (the undershoot below the
    block, in units of the jump, is a headline) -- a short-wave failure of the PDE.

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
# sizes: full / quick / smoke
N_BLOCK = (300, 120, 40)
BLOCK = ((51, 150), (21, 60), (8, 20))   # first and last member of the compressed block
S_BLOCK = 1.15                         # S* = 1.243 in the stable regime: 7.5 % compression
T_BLOCK = (300.0, 80.0, 24.0)
N_RING = 32
RING_MODE = 4
RING_SEED = (0.02, 0.08, 0.08)
T_RING = (3000.0, 900.0, 60.0)
DT_DISCRETE = 0.01
DT_CONTINUUM = 0.05
# Resolution (the study: /analysis/resolution, JSON _2x_cells/_2x_steps).
CELLS_PER_MEMBER = 4
RESOLUTION_REASON = ("4 -> 8 cells per member and dt 0.05 -> 0.025 move every continuum headline < 2 % "
                     "(quick size: 1.2 %, the mid-fan edge, quantised by the label grid)")
SNAPSHOTS = 6
LATE_GROWTH_FLOOR = 1e-4           # per period: a late growth below this is "saturated"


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


def _block_numbers(name, times, labels, rows, attrs):
    """Fan-edge and shock speeds: where the gap crosses 10/50/90 % of the jump, fitted in time."""
    g_star, g_block = float(attrs["g_star"]), float(attrs["g_block"])
    mid = 0.5 * (attrs["front_label"] + attrs["back_label"])
    edges = {}
    for tag, frac, side in (("fan_fast", 0.9, "front"), ("fan_mid", 0.5, "front"),
                            ("fan_slow", 0.1, "front"), ("shock", 0.5, "back")):
        level = g_star - frac * (g_star - g_block)
        pts = []
        for i in range(1, len(times)):
            inside = np.isfinite(rows[i]) & (rows[i] < level)
            cand = labels[inside & (labels < mid)] if side == "front" else labels[inside & (labels >= mid)]
            if cand.size:
                pts.append((times[i], cand.min() if side == "front" else cand.max()))
        if len(pts) >= 2:
            pts = np.array(pts)
            edges[f"block_{name}_{tag}_speed"] = float(np.polyfit(pts[:, 0], pts[:, 1], 1)[0])
    return edges


def _undershoot(row, attrs):
    """Dispersive ringing behind the shock: undershoot below the block, relative to the jump."""
    g_star, g_block = float(attrs["g_star"]), float(attrs["g_block"])
    return float((g_block - np.nanmin(row)) / (g_star - g_block))


def _ring_numbers(t, g, labels, lattice, q):
    """Mode amplitude and the late travelling wave's spacing range, label speed and growth."""
    amp = CC.mode_amplitude(g - lattice.gap, labels, q)
    late = t >= 0.8 * t[-1]
    s_late = g[late] / lattice.speed
    rate = CC.fit_rate(t, amp, 0.8 * t[-1], t[-1])
    return amp, dict(spacing_min=float(np.nanmin(s_late)), spacing_max=float(np.nanmax(s_late)),
                     label_speed=float(rate.imag / q), late_growth=float(rate.real))


def run(path, quick=False, smoke=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve

    k = C.size_index(quick, smoke)
    params = dict(stable=CC.STABLE, weak=CC.WEAK, n_block=N_BLOCK[k], block=BLOCK[k], s_block=S_BLOCK,
                  t_block=T_BLOCK[k], n_ring=N_RING, ring_mode=RING_MODE, ring_seed=RING_SEED[k],
                  t_ring=T_RING[k], dt_discrete=DT_DISCRETE, dt_continuum=DT_CONTINUUM,
                  cells_per_member=CELLS_PER_MEMBER, resolution_reason=RESOLUTION_REASON)
    with CC.output_file(path, experiment=NAME, quick=quick, smoke=smoke, parameters=params,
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
        # the Result group already holds its own (empty) ``t``: the snapshots get their own name
        C.put(grp, "snapshot_time", res.t[keep], "periods", "snapshot times", "snap")
        C.put(grp, "gap_mean", gbar[keep], "A", "gaps g_n (n = 2..N) averaged over a period", "snap, member")

        def g_init(lab):
            return np.where((lab >= b0 - 0.5) & (lab < b1 + 0.5), S_BLOCK, lat.spacing) * lat.speed

        a = f["analysis"].create_group("block")
        for key, v in _reduced_waves(model, S_BLOCK).items():
            a.attrs[key] = v
        a.attrs["front_label"] = b0 - 0.5
        a.attrs["back_label"] = b1 + 0.5
        study = {}
        for suffix, cpm, dt in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
            cres = solve(model, Grid(n, "open", cpm), t_end, dt, save_every=snap, initial_gap=g_init)
            CC.put_continuum(f["continuum"].create_group("block" + suffix), cres, description="PDE, same block")
            study[suffix] = _block_numbers("continuum", cres.t, cres.labels, cres.gap, a.attrs)
            study[suffix]["block_continuum_undershoot"] = _undershoot(cres.gap[-1], a.attrs)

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
        r = f["analysis"].create_group("ring")
        for suffix, cpm, dt in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
            cring = solve(wmodel, Grid(N_RING, "cyclic", cpm), t_ring, dt, save_every=1.0,
                          initial_gap=lambda n_: wl.gap * (1 + seed * np.cos(q * (n_ - 1.0))))
            CC.put_continuum(f["continuum"].create_group("ring" + suffix), cring, description="PDE ring, same seed")
            amp, numbers = _ring_numbers(cring.t, cring.gap, cring.labels, wl, q)
            C.put(r, "continuum_mode" + suffix, amp, "A", f"m = {RING_MODE} Bloch amplitude of the gaps", "save")
            study[suffix].update({f"ring_continuum_{k}": v for k, v in numbers.items()})
            study[suffix]["ring_continuum_ok"] = float(cring.status == "ok")
            CC.put_study(f["analysis"], suffix, study[suffix], cpm, dt)
        x = rres.X[0]
        rg = np.empty_like(x)
        rg[:, 1:] = x[:, :-1] - x[:, 1:]
        rg[:, 0] = x[:, -1] + N_RING * wl.gap - x[:, 0]
        C.put(r, "discrete_gap", rg, "A", "ring gaps at whole periods", "save, member")
        amp, numbers = _ring_numbers(rres.t, rg, np.arange(1, N_RING + 1.0), wl, q)
        C.put(r, "discrete_mode", amp, "A", f"m = {RING_MODE} Bloch amplitude of the gaps", "save")
        for key, v in numbers.items():
            r.attrs[f"discrete_{key}"] = v
        r.attrs["linear_label_speed"] = float(
            __import__("flonon_ti.continuum.linear", fromlist=["ring_rates"]).ring_rates(
                wmodel.linear_chain(), q, "exact", 1)[0].imag / q)
        r.attrs["discrete_status"] = str(rres.status[0])


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        a = f["analysis"]["block"]
        for key in ("shock_speed", "c_star", "c_block", "u_block"):
            out[f"block_theory_{key}"] = float(a.attrs[key])
        d = f["discrete"]["block"]
        t, gd = C.get(d, "snapshot_time"), C.get(d, "gap_mean")
        out.update(_block_numbers("discrete", t, np.arange(2, gd.shape[1] + 2, dtype=float), gd, a.attrs))
        last = max(i for i in range(len(gd)) if np.isfinite(gd[i]).any())   # the period mean ends early
        out["block_discrete_undershoot"] = _undershoot(gd[last], a.attrs)
        # a saturated wave's late growth is zero up to the fit's noise: compare it on the
        # scale of the linear long-wave growth of the ring's mode (~1e-2 per period)
        out.update(CC.study_headline(f["analysis"], floors={"ring_continuum_late_growth": LATE_GROWTH_FLOOR}))
        r = f["analysis"]["ring"]
        for key in ("spacing_min", "spacing_max", "label_speed", "late_growth"):
            out[f"ring_discrete_{key}"] = float(r.attrs[f"discrete_{key}"])
        out["ring_discrete_ok"] = float(r.attrs["discrete_status"] == "ok")
        out["ring_linear_label_speed"] = float(r.attrs["linear_label_speed"])
        for name in ("discrete", "continuum"):
            out[f"ring_{name}_peak_to_peak"] = out[f"ring_{name}_spacing_max"] - out[f"ring_{name}_spacing_min"]
        out["ring_continuum_vs_discrete_speed_rel"] = (out["ring_continuum_label_speed"]
                                                       / out["ring_discrete_label_speed"] - 1.0)
        out["ring_continuum_vs_discrete_peak_to_peak_rel"] = (out["ring_continuum_peak_to_peak"]
                                                              / out["ring_discrete_peak_to_peak"] - 1.0)
    return out


def plot(h5_path, png_path):
    import h5py
    h = headline(h5_path)
    with h5py.File(h5_path, "r") as f:
        fig, axes = C.figure(3, 1, width=4.6, height=3.8)
        a = f["analysis"]["block"]
        d = f["discrete"]["block"]
        t, gd = C.get(d, "snapshot_time"), C.get(d, "gap_mean")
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
        ax.set_ylabel("g / g* (chain: period mean)")
        ax.set_title(f"shock speed: chain {h.get('block_discrete_shock_speed', np.nan):.3f}, continuum "
                     f"{h.get('block_continuum_shock_speed', np.nan):.3f}, RH {h['block_theory_shock_speed']:.3f}\n"
                     f"undershoot / jump: chain {h['block_discrete_undershoot']:.2f}, "
                     f"continuum {h['block_continuum_undershoot']:.2f}", fontsize=7)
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
        ax.set_title(f"late label speed: chain {h['ring_discrete_label_speed']:.4f}, continuum "
                     f"{h['ring_continuum_label_speed']:.4f} ({h['ring_continuum_vs_discrete_speed_rel']:+.1%})",
                     fontsize=7)
        ax.legend(fontsize=7)
        ax = axes[0][2]
        rg = C.get(r, "discrete_gap")
        ax.plot(np.arange(1, rg.shape[1] + 1), rg[-1], "o-", color="k", ms=3, label="chain, final")
        ax.plot(cr["labels"], cr["gap"][-1], "--", color=C.COLORS[1], label="continuum, final")
        ax.set_xlabel("member n")
        ax.set_ylabel("gap (A)")
        ax.set_title(f"ring: late spacing peak to peak: chain {h['ring_discrete_peak_to_peak']:.3f}, "
                     f"continuum {h['ring_continuum_peak_to_peak']:.3f} "
                     f"({h['ring_continuum_vs_discrete_peak_to_peak_rel']:+.1%})", fontsize=7)
        ax.legend(fontsize=7)
    C.save_figure(fig, png_path, "Nonlinear: block spreading and ring travelling waves")
