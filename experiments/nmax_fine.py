"""Beyond the paper: a 64 x 64 map of the maximal cohesive size N_max (cf. Fig. 13c).

The paper's map came from one ``ddesd`` integration per group size and grid
point; with the truncate protocol (:mod:`experiments._large_common`) one chain
of 16 flyers per point gives N_max, so a 64 x 64 grid costs about as much as
the paper's figure did per point.  Same protocol, range and run length as
:mod:`experiments.nmax` (A* = 0.25, S0 = 1 + 1/6 at U*, 400 periods, dt = 0.01),
for both contact criteria (spacing below 0.01 and gap below one chord).

Theory overlay
    ``fl.theory.open_chain_growth`` of the linearised chain gives the peak
    amplification per member ``G`` of a disturbance running down the open chain
    (the paper's resonance cascade).  If an initial disturbance ``d0`` breaks a
    bond once it grows to ``d_c``, then ``N_max - 1 ~ ln(d_c/d0) / ln G``: groups
    should be larger where ``ln G`` is small.  The file stores ``ln G`` on the
    grid and the headline gives the rank correlation between ``N_max`` and
    ``1 / ln G`` (positive if the cascade sets the size).

Small masses
    The map reaches 10-13 at M* < 0.12 at isolated, parameter-sensitive
    points (dt = 0.005 changes 14 of those 576 cells, 7 up and 7 down, by up
    to 3: ``experiments/nmax_protocols.py``, which also runs the other
    protocols); the headline gives the distribution there (``small_m_*``) and
    the largest value on every sub-grid of stride ``COARSE_STRIDE`` (16 x 13
    points, as coarse as the ``nmax`` map), ``coarse_*``.

    python -m flonon_ti.experiments.nmax_fine  (or: flonon reproduce nmax_fine -o out)
"""

from __future__ import annotations

import numpy as np

from . import _large_common as L
from .nmax import A_STAR, CRITERIA, DT, PAPER_NMAX, SMALL_M, _log_edges, small_mass_distribution

NAME = "nmax_fine"
FIGURE = "Fig. 13c, refined"

# ---- parameter block -------------------------------------------------------------
FULL = dict(m_star=np.geomspace(0.05, 32.0, 64), re_f=np.geomspace(100.0, 5000.0, 64), t_end=400.0)
QUICK = dict(m_star=np.geomspace(0.05, 32.0, 8), re_f=np.geomspace(100.0, 5000.0, 6), t_end=300.0)
# Sub-grids of 16 x 13 points, about the resolution of ``nmax``'s 16 x 12 map (our reading of the
# paper's figure, whose grid it does not state).
COARSE_STRIDE = (4, 5)
CHUNK = 2048          # formations per simulate() call (bounds the history buffers)


def _growth(m_star, re_f):
    import flonon_ti as fl
    out = np.empty((m_star.size, re_f.size))
    for i, m in enumerate(m_star):
        for k, r in enumerate(re_f):
            chain = fl.theory.linear_chain(m, r, A_STAR, L.LATTICE, np.inf, c_t=L.C_T, c_d=L.C_D)
            out[i, k] = fl.theory.open_chain_growth(chain).spatial_growth_rate
    return out


def run(path, quick=False):
    p = QUICK if quick else FULL
    clock = L.Stopwatch()
    mm, rr = np.meshgrid(p["m_star"], p["re_f"], indexing="ij")
    maps, times = {}, {}
    for name, cs in CRITERIA.items():
        start = clock.elapsed
        maps[name] = L.nmax_runs(mm.ravel(), rr.ravel(), A_STAR, t_end=p["t_end"], dt=DT, collision_spacing=cs,
                                 chunk=CHUNK)
        times[name] = clock.elapsed - start
    growth = _growth(p["m_star"], p["re_f"])
    params = dict(p, a_star=A_STAR, dt=DT, chain=L.CHAIN, spacing=L.LATTICE, criteria=CRITERIA, c_t=L.C_T,
                  c_d=L.C_D, tau="inf", geometry="open", **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       runtime_s=clock.elapsed,
                       description="N_max on a fine (M*, Re_f) grid at A* = 0.25 for two contact criteria, "
                                   "with the linear per-member amplification ln G.") as f:
        L.put(f, "m_star", p["m_star"], "", "dimensionless mass M*", "m_star")
        L.put(f, "re_f", p["re_f"], "", "flapping Reynolds number Re_f", "re_f")
        L.put(f, "log_gain", growth, "e-folds per member",
              "ln of the peak per-member amplification of the linearised open chain", "m_star, re_f")
        for name, out in maps.items():
            g = f.create_group(name)
            g.attrs["collision_spacing"] = str(CRITERIA[name])
            g.attrs["runtime_s"] = times[name]
            L.put(g, "n_max", out["n_max"].reshape(mm.shape), "flyers", "maximal cohesive size at t_end",
                  "m_star, re_f")
            L.put(g, "n_max_half", out["n_max_half"].reshape(mm.shape), "flyers", "cohesive size at t_end / 2",
                  "m_star, re_f")
            L.put(g, "first_event", out["status"].reshape(mm.shape), "", "kind of the first failure", "m_star, re_f")


def _rank(x):
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(x.size)
    ranks[order] = np.arange(x.size)
    # average ties
    _, inv = np.unique(x, return_inverse=True)
    sums = np.bincount(inv, ranks)
    counts = np.bincount(inv)
    return (sums / counts)[inv]


def _coarse(m_star, n_max):
    """N_max at M* < 0.12 on every sub-grid of stride ``COARSE_STRIDE`` (as coarse as ``nmax``'s map).

    Returns the spread over the sub-grids' offsets of their largest small-M* value,
    the share of offsets whose largest value stays within the paper's 9, and the
    sub-grids' mean fraction of small-M* cells above 9.
    """
    sm, sr = COARSE_STRIDE
    if n_max.shape[0] < 2 * sm or n_max.shape[1] < 2 * sr:
        return {}
    peaks, fractions = [], []
    for i in range(sm):
        for j in range(sr):
            sub, m_sub = n_max[i::sm, j::sr], m_star[i::sm]
            small = sub[m_sub < SMALL_M]
            if small.size:
                peaks.append(small.max())
                fractions.append(np.mean(small > PAPER_NMAX))
    peaks = np.asarray(peaks, float)
    return dict(coarse_stride_m_star=float(sm), coarse_stride_re_f=float(sr),
                coarse_small_m_nmax_max_lowest=float(peaks.min()),
                coarse_small_m_nmax_max_median=float(np.median(peaks)),
                coarse_small_m_nmax_max_highest=float(peaks.max()),
                coarse_offsets_within_9=float(np.mean(peaks <= PAPER_NMAX)),
                coarse_small_m_fraction_above_9=float(np.mean(fractions)))


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        m = f["m_star"][()]
        paper, chord = f["paper/n_max"][()], f["chord/n_max"][()]
        half = f["paper/n_max_half"][()]
        lg = f["log_gain"][()]
        heavy = m > 1.0
        x, y = _rank(paper.ravel().astype(float)), _rank(1.0 / lg.ravel())
        rho = float(np.corrcoef(x, y)[0, 1])
        # Paper: for small-to-moderate M*, N_max decreases with Re_f.
        band = (m >= 0.1) & (m < 1.0)
        rr = np.broadcast_to(f["re_f"][()][None, :], paper.shape)[band]
        rho_re = float(np.corrcoef(_rank(paper[band].ravel().astype(float)), _rank(rr.ravel()))[0, 1])
        # Per Re_f column: the smallest grid M* from which on every point has N_max = 4.
        edge = []
        for col in paper.T:
            other = np.nonzero(col != 4)[0]
            first = 0 if other.size == 0 else other[-1] + 1
            edge.append(m[first] if first < m.size else np.nan)
        return dict(
            nmax_min=int(paper.min()), nmax_max=int(paper.max()),
            nmax_mean=float(paper.mean()),
            fraction_4_large_m=float(np.mean(paper[heavy] == 4)) if heavy.any() else float("nan"),
            m_star_all_four_median=float(np.nanmedian(edge)),
            nmax_min_chord=int(chord.min()), nmax_max_chord=int(chord.max()),
            chord_changed_fraction=float(np.mean(chord != paper)),
            nmax_converged_fraction=float(np.mean(half == paper)),
            rank_correlation_nmax_inverse_log_gain=rho,
            rank_correlation_nmax_re_f_moderate_m=rho_re,
            points=int(paper.size),
            runtime_paper_s=float(f["paper"].attrs["runtime_s"]),
            runtime_chord_s=float(f["chord"].attrs["runtime_s"]),
            grid_m_star=float(m.size), grid_re_f=float(paper.shape[1]), a_star=A_STAR,
            **small_mass_distribution(m, paper), **_coarse(m, paper),
        )


def plot(h5_path, png_path):
    import h5py
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap

    with h5py.File(h5_path, "r") as f:
        m, r = f["m_star"][()], f["re_f"][()]
        paper, chord = f["paper/n_max"][()], f["chord/n_max"][()]
        lg = f["log_gain"][()]
    top = int(max(paper.max(), chord.max()))
    cmap = ListedColormap([colormaps["viridis"]((k - 1) / max(top - 1, 1)) for k in range(1, top + 1)])
    norm = BoundaryNorm(np.arange(0.5, top + 1.5), cmap.N)
    fig, axes = L.figure(3, 1, width=5.2, height=4.3)
    for ax, nm, title in ((axes[0, 0], paper, "contact: S < 0.01 (paper)"), (axes[0, 1], chord, "contact: gap < 1 chord")):
        mesh = ax.pcolormesh(_log_edges(m), _log_edges(r), nm.T, cmap=cmap, norm=norm)
        cs = ax.contour(m, r, lg.T, levels=[0.5, 1.0, 1.5, 2.0, 2.5], colors="w", linewidths=0.7)
        ax.clabel(cs, fontsize=6, fmt="ln G=%.1f")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("$M^*$")
        ax.set_ylabel(r"$\mathrm{Re}_f$")
        ax.set_title(f"$N_{{max}}$, {title}", fontsize=10)
        fig.colorbar(mesh, ax=ax, ticks=range(1, top + 1), shrink=0.85)
    ax = axes[0, 2]
    for lo, hi, c in ((0.05, 0.1, "C0"), (0.1, 0.3, "C1"), (0.3, 1.0, "C2"), (1.0, 40.0, "C3")):
        band = (m >= lo) & (m < hi)
        if band.any():
            ax.plot(r, paper[band].mean(axis=0), "-", color=c, label=f"{lo:g} <= M* < {hi:g}")
    ax.axhline(4, color="k", ls=":", lw=0.8)
    ax.axhline(9, color="k", ls=":", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(r"$\mathrm{Re}_f$")
    ax.set_ylabel(r"mean $N_{max}$ over the $M^*$ band")
    ax.set_title("paper: 4-9, 4 for M* > 1 (dotted)", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title=f"Maximal cohesive size on a {m.size} x {r.size} grid, A* = {A_STAR}")


if __name__ == "__main__":
    L.script_main(NAME)
