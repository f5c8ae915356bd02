"""Fig. 13: maximal cohesive group size N_max over (M*, Re_f) at A* = 0.25 (paper Sec. V.A).

What runs
    *Map.*  One truncate-mode chain of 16 flyers per grid point (see
    :mod:`experiments._large_common`): ``n_alive`` at the end is N_max.  The
    grid is run twice, with the paper's contact criterion (spacing below 0.01,
    "a gap slightly above zero") and with a physical one (gap below one
    chord, ``collision_spacing="chord"``).
    *Collision example (Fig. 13a,b).*  Nine flyers at M* = 0.12, Re_f = 400,
    stopped at the first event: flyer 9 collides with flyer 8, as in the paper.
    *Bounce example.*  A pair of light flyers (M* = 0.05, Re_f = 1500): the
    follower, kicked forward (impulse 0.5 F0 x period), slips past the unstable
    spacing 5/6, runs up to S ~ 0.02 and comes back to the site S ~ 1/6 -- with
    ``collision_spacing = 0`` only a true passage would count.  The
    instantaneous thrust ``T_n/F0 = [cos 2 pi t - cos 2 pi t_n]^2`` is computed from
    the stored positions (``t_n`` from ``X_{n-1}(t_n) = X_n(t)``), beside the
    period-averaged ``fl.theory.mean_thrust`` of the delay ``t - t_n``: near
    contact the wake the follower meets is its leader's current flapping, the
    bracket vanishes and the follower, left with its drag (F0/2 on average),
    falls back.  Whether such a pair "collided" is decided by the threshold:
    0.01 (the paper's) says no, a chord says yes.

Small masses
    Below M* = 0.12 the map exceeds the paper's "at most 9" at isolated,
    parameter-sensitive points; the headline reports the distribution there
    (``small_m_*``: cells, fraction above 9, median, 90th percentile, maximum),
    not only the extremes.

Parameter choices (the paper is silent)
    Grid: M* in [0.05, 32] (the range of the paper's Fig. 14a, which it ties to
    Fig. 13c), 16 log-spaced values; Re_f in [100, 5000], 12 log-spaced values,
    spanning the validation experiments (Re_f = rho A f c / mu ~ 400-7000 for
    A = 1-6 cm, f = 1-3 Hz, c = 3.8 cm) and the paper's 400 and 1500.
    Start: the lattice S0 = 1 + 1/6 at the leader's U* (the paper's "initial
    speed of each flyer is the steady speed of the leader").
    Run length: 400 periods.  The last first-failure on the grid happens
    before 140 periods (heavy flyers fail slowest); the heaviest chains at
    high Re_f lose their fifth flyer between 200 and 400 periods, and reruns
    of those points to 2000 periods change nothing (N_max = 4).  The file keeps
    N_max at 200 periods too; ``nmax_converged_fraction`` is the share of
    points that did not change in the second half.
    dt = 0.01 periods (AB4).  On this map N_max is the same at dt = 0.005 in
    every cell with M* < 0.12, the sensitive ones (``experiments/nmax_protocols.py``),
    and the dt/2 run of ``experiments/PAPER.md`` gives every headline key
    unchanged.  On the finer 64 x 64 map of :mod:`experiments.nmax_fine`,
    dt = 0.005 changes 14 of its 576 cells with M* < 0.12 (7 up, 7 down, by
    up to 3): there the chain is chaotic.

    python -m flonon_ti.experiments.nmax  (or: flonon reproduce nmax -o out)
"""

from __future__ import annotations

import math

import numpy as np

from . import _large_common as L

NAME = "nmax"
FIGURE = "Fig. 13"

# ---- parameter block -------------------------------------------------------------
FULL = dict(m_star=np.geomspace(0.05, 32.0, 16), re_f=np.geomspace(100.0, 5000.0, 12), t_end=400.0)
QUICK = dict(m_star=np.geomspace(0.05, 20.0, 6), re_f=np.array([200.0, 1500.0, 5000.0]), t_end=300.0)
A_STAR = 0.25
DT = 0.01
CRITERIA = {"paper": 0.01, "chord": "chord"}   # collision_spacing of each map
EXAMPLE = dict(n_flyers=9, m_star=0.12, re_f=400.0, t_end=40.0, save_every=0.02)
BOUNCE = dict(m_star=0.05, re_f=1500.0, kick=0.5, t_kick=5.0, duration=0.3, t_end=20.0, dt=0.005)


SMALL_M = 0.12        # M* below which the maps exceed the paper's 9 (the distribution is reported there)
PAPER_NMAX = 9        # the paper's largest N_max ("4 to 9 flyers")


def small_mass_distribution(m_star, n_max, prefix=""):
    """Distribution of N_max over the grid points with M* < ``SMALL_M``.

    ``n_max`` is (M*, Re_f); returns the number of cells, the fraction above the
    paper's 9, and the median, 90th percentile and maximum of N_max there.
    """
    small = np.asarray(n_max)[np.asarray(m_star) < SMALL_M]
    if small.size == 0:
        return {}
    return {f"{prefix}small_m_cells": float(small.size),
            f"{prefix}small_m_fraction_above_9": float(np.mean(small > PAPER_NMAX)),
            f"{prefix}small_m_nmax_median": float(np.median(small)),
            f"{prefix}small_m_nmax_p90": float(np.percentile(small, 90)),
            f"{prefix}small_m_nmax_max": float(small.max())}


def _bounce():
    """The kicked pair of :data:`BOUNCE`, with its instantaneous thrust and wake delay."""
    import flonon_ti as fl

    b = BOUNCE
    res = fl.simulate(n_flyers=2, t_end=b["t_end"], dt=b["dt"], save_every=b["dt"], m_star=b["m_star"],
                      re_f=b["re_f"], a_star=A_STAR, spacing=L.LATTICE, collision_spacing=0.0,
                      forcing=(fl.Impulse(2, b["kick"], b["t_kick"], b["duration"], b["duration"] / 4),),
                      **L.EVENTS)
    u_star = float(fl.theory.equilibrium_speed_dimensionless(b["re_f"], L.C_T, L.C_D))
    t, x_up, x = res.t, res.X[0, :, 0], res.X[0, :, 1]
    # t_n: when the leader was where the follower is (the leader's X increases).
    t_wake = np.interp(x, x_up, t)
    t_wake[x < x_up[0]] = np.nan   # the wake met before t = 0 was laid in the (unsaved) past
    return dict(t=t, spacing=(x_up - x) / u_star, speed=res.U[0, :, 1], speed_up=res.U[0, :, 0],
                thrust=(np.cos(2 * math.pi * t) - np.cos(2 * math.pi * t_wake)) ** 2, delay=t - t_wake,
                status=res.status[0])


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    clock = L.Stopwatch()
    mm, rr = np.meshgrid(p["m_star"], p["re_f"], indexing="ij")
    maps = {name: L.nmax_runs(mm.ravel(), rr.ravel(), A_STAR, t_end=p["t_end"], dt=DT, collision_spacing=cs)
            for name, cs in CRITERIA.items()}
    map_time = clock.elapsed

    ex = fl.simulate(n_flyers=EXAMPLE["n_flyers"], t_end=EXAMPLE["t_end"], dt=DT, save_every=EXAMPLE["save_every"],
                     m_star=EXAMPLE["m_star"], re_f=EXAMPLE["re_f"], a_star=A_STAR, spacing=L.LATTICE, **L.EVENTS)

    bounce = _bounce()
    runtime = clock.elapsed

    params = dict(p, a_star=A_STAR, dt=DT, chain=L.CHAIN, spacing=L.LATTICE, criteria=CRITERIA,
                  example=EXAMPLE, c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open", **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="Maximal cohesive size over (M*, Re_f) at A* = 0.25 for two contact "
                                   "criteria; a nine-flyer collision; a bond that bounces near contact.") as f:
        f.attrs["map_runtime_s"] = map_time
        g = f.create_group("map")
        L.put(g, "m_star", p["m_star"], "", "dimensionless mass M*", "m_star")
        L.put(g, "re_f", p["re_f"], "", "flapping Reynolds number Re_f", "re_f")
        for name, out in maps.items():
            sub = g.create_group(name)
            sub.attrs["collision_spacing"] = str(CRITERIA[name])
            shape = mm.shape
            L.put(sub, "n_max", out["n_max"].reshape(shape), "flyers", "maximal cohesive size at t_end", "m_star, re_f")
            L.put(sub, "n_max_half", out["n_max_half"].reshape(shape), "flyers", "cohesive size at t_end / 2",
                  "m_star, re_f")
            L.put(sub, "first_event", out["status"].reshape(shape), "", "kind of the first failure", "m_star, re_f")
            L.put(sub, "first_event_time", out["event_time"].reshape(shape), "periods", "time of the first failure",
                  "m_star, re_f")
            L.put(sub, "first_event_flyer", out["event_flyer"].reshape(shape), "", "1-based flyer of the first failure",
                  "m_star, re_f")
            L.put(sub, "min_spacing", out["min_spacing"].reshape(shape), "upstream wavelengths",
                  "closest approach of the surviving bonds", "m_star, re_f")
        e = f.create_group("example")
        L.put(e, "t", ex.t, "periods", "save times", "save")
        L.put(e, "X", ex.X[0], "A", "positions (NaN after the collision)", "save, flyer")
        L.put(e, "U", ex.U[0], "A f", "speeds (NaN after the collision)", "save, flyer")
        e.attrs["status"] = str(ex.status[0])
        e.attrs["event_flyer"] = int(ex.event_flyer[0])
        e.attrs["event_time"] = float(ex.event_time[0])
        e.attrs["u_star"] = float(fl.theory.equilibrium_speed_dimensionless(EXAMPLE["re_f"], L.C_T, L.C_D))
        b = f.create_group("bounce")
        for k, v in BOUNCE.items():
            b.attrs[k] = v
        b.attrs["status"] = str(bounce.pop("status"))
        b.attrs["u_star"] = float(fl.theory.equilibrium_speed_dimensionless(BOUNCE["re_f"], L.C_T, L.C_D))
        units = dict(t="periods", spacing="U*/f (initial wavelengths)", speed="A f", speed_up="A f", thrust="F0",
                     delay="periods")
        for k, v in bounce.items():
            L.put(b, k, v, units[k], f"kicked pair: {k}", "save")
        s = np.linspace(0.0, 0.5, 201)
        L.put(b, "theory_delay", s, "periods", "delay (= spacing) grid of the steady thrust", "s")
        L.put(b, "theory_mean_thrust", fl.theory.mean_thrust(s, np.inf), "F0",
              "period-averaged thrust on a follower at delay S (fl.theory.mean_thrust); drag is 1/2", "s")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m = f["map/m_star"][()]
        paper, chord = f["map/paper/n_max"][()], f["map/chord/n_max"][()]
        half = f["map/paper/n_max_half"][()]
        heavy = m > 1.0
        out = dict(
            nmax_min=int(paper.min()), nmax_max=int(paper.max()),
            nmax_max_large_m=int(paper[heavy].max()) if heavy.any() else float("nan"),
            nmax_min_large_m=int(paper[heavy].min()) if heavy.any() else float("nan"),
            nmax_max_m_above_0p1=int(paper[m >= 0.1].max()),
            nmax_min_chord=int(chord.min()), nmax_max_chord=int(chord.max()),
            chord_changed_fraction=float(np.mean(chord != paper)),
            nmax_converged_fraction=float(np.mean(half == paper)),
            example_event_flyer=int(f["example"].attrs["event_flyer"]),
            example_event_time=float(f["example"].attrs["event_time"]),
            bounce_min_spacing=float(np.nanmin(f["bounce/spacing"][()])),
            bounce_final_spacing=float(f["bounce/spacing"][-1]),
            bounce_survived=float(f["bounce"].attrs["status"] == "ok"),
            map_runtime_s=float(f.attrs["map_runtime_s"]),
            grid_m_star=float(m.size), grid_re_f=float(paper.shape[1]), a_star=A_STAR,
        )
        out.update(small_mass_distribution(m, paper))
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m, r = f["map/m_star"][()], f["map/re_f"][()]
        maps = {k: f[f"map/{k}/n_max"][()] for k in CRITERIA}
        t, X, U = f["example/t"][()], f["example/X"][()], f["example/U"][()]
        ex = dict(f["example"].attrs)
        b = {k: f[f"bounce/{k}"][()] for k in f["bounce"]}
        battrs = dict(f["bounce"].attrs)

    fig, axes = L.figure(3, 2, width=5.0, height=3.9)
    ax = axes[0, 0]
    for n in range(X.shape[1]):
        ax.plot(t, X[:, n] - ex["u_star"] * t, lw=1.0, label=f"{n + 1}")
    ax.set_xlabel("t (periods)")
    ax.set_ylabel(r"$X_n - U^* t$ (A)")
    ax.set_title(f"(a) collision: flyer {ex['event_flyer']} hits {ex['event_flyer'] - 1} "
                 f"at t = {ex['event_time']:.1f}")
    ax.legend(fontsize=6, ncol=3, title="flyer", title_fontsize=6)
    ax = axes[0, 1]
    for n in range(U.shape[1]):
        ax.plot(t, U[:, n], lw=0.8)
    ax.axhline(ex["u_star"], color="k", ls="--", lw=0.8, label="$U^*$")
    ax.set_xlabel("t (periods)")
    ax.set_ylabel("$U_n$ (A f)")
    ax.set_title("(b) speeds up to the collision")
    ax.legend(fontsize=7)

    top = int(max(v.max() for v in maps.values()))
    for ax, (name, nm) in zip((axes[0, 2], axes[1, 0]), maps.items()):
        label = "S < 0.01 (paper)" if name == "paper" else "gap < 1 chord"
        nmax_panel(fig, ax, m, r, nm, top, f"({'c' if name == 'paper' else 'd'}) $N_{{max}}$, contact: {label}",
                   ticks=range(1, top + 1))

    ax = axes[1, 1]
    ax.plot(b["t"], b["spacing"], color="C0", label="$g_2 f / U^*$")
    ax.axhline(0.01, color="C3", ls=":", lw=0.8, label="S = 0.01 (paper)")
    ax.axhline(1.0 / (A_STAR * battrs["u_star"]), color="grey", ls="--", lw=0.8, label="gap = 1 chord")
    ax.set_yscale("log")
    ax.set_xlabel("t (periods)")
    ax.set_ylabel("spacing")
    tw = ax.twinx()
    tw.plot(b["t"], b["thrust"], color="C1", lw=0.6)
    tw.set_ylabel("follower thrust $T_2 / F_0$", color="C1")
    ax.set_title(f"(e) kicked pair, M* = {battrs['m_star']:g}, Re_f = {battrs['re_f']:g}: "
                 f"min S = {np.nanmin(b['spacing']):.3f}, {battrs['status']}", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    ax = axes[1, 2]
    ax.plot(b["delay"], b["thrust"], ".", ms=1.5, color="C1", label="simulated, instantaneous")
    ax.plot(b["theory_delay"], b["theory_mean_thrust"], "k-", lw=1.2, label=r"period average $1 - \cos 2\pi\Delta$")
    ax.plot(b["theory_delay"], 2 * b["theory_mean_thrust"], "k:", lw=1.0, label=r"bound $4 \sin^2 \pi\Delta$")
    ax.axhline(0.5, color="grey", ls="--", lw=0.8, label="mean drag at $U^*$")
    ax.set_xlim(0, 0.5)
    ax.set_xlabel("wake delay $t - t_2$ (periods)")
    ax.set_ylabel("$T_2 / F_0$")
    ax.set_title("(f) thrust collapses near contact")
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Maximal cohesive group size (paper Fig. 13), A* = 0.25")


def nmax_panel(fig, ax, m, r, nm, top, title, ticks=None, fontsize=6):
    """One N_max map over (M*, Re_f): a colour per size 1..top, the numbers written in."""
    from matplotlib.colors import BoundaryNorm, ListedColormap

    cmap = ListedColormap([_shade(k, top) for k in range(1, top + 1)])
    norm = BoundaryNorm(np.arange(0.5, top + 1.5), cmap.N)
    mesh = ax.pcolormesh(_log_edges(m), _log_edges(r), nm.T, cmap=cmap, norm=norm)
    if nm.size <= 400:
        for i in range(m.size):
            for k in range(r.size):
                ax.text(m[i], r[k], str(int(nm[i, k])), ha="center", va="center", fontsize=fontsize,
                        color="w" if nm[i, k] < 0.6 * top else "k")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$M^*$")
    ax.set_ylabel(r"$\mathrm{Re}_f$")
    ax.set_title(title, fontsize=10)
    fig.colorbar(mesh, ax=ax, ticks=ticks, shrink=0.8)


def _log_edges(v):
    """Cell edges of log-spaced centres (geometric midpoints, extended at both ends)."""
    lv = np.log(np.asarray(v, float))
    if lv.size == 1:
        return np.exp(lv + np.array([-0.5, 0.5]))
    mid = 0.5 * (lv[1:] + lv[:-1])
    return np.exp(np.concatenate([[2 * lv[0] - mid[0]], mid, [2 * lv[-1] - mid[-1]]]))


def _shade(k, top):
    from matplotlib import colormaps
    return colormaps["viridis"]((k - 1) / max(top - 1, 1))


if __name__ == "__main__":
    L.script_main(NAME)
