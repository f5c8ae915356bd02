"""Beyond brute force: the probability that an open group fails within a fixed time under gusts (issue 29).

Setup
    The Fig. 15 baseline (M* = 0.16, Re_f = 1500, A* = 0.375; flyers on the
    lattice S0 = 1 + 1/6 at U*; a failure is a collision, S < 0.01, or a
    separation, S > 2, in stop mode; no stall: see :mod:`experiments._large_common`).
    Every flyer feels its own gust, ``fl.Gust("all", intensity, CORRELATION)``.
    For each group size N and intensity, ``REPEATS`` independent
    ``fl.rare.splitting`` estimates of P(failure before T_END), each from its
    own seed.

Reported
    P (the mean of the repeats), its relative error (the repeats' spread over
    their mean: the error of one estimate), the cost of one estimate in
    formation-runs of the whole horizon, and the speed-up over brute force at
    the same relative error, (1 - P) / (P rel^2) formation-runs.

Where the paper is silent
    The horizon (t_end periods) and the intensities are ours, from brute-force
    probes at 4,000 formations (N = 2: 2.5e-4 at 0.1 F0, 1.6e-2 at 0.13; N = 4:
    7.5e-4 at 0.045, 2e-2 at 0.06; N = 6: 0.23 at 0.02) and single splitting
    estimates (N = 6 at 0.012: 4e-2 and 6.5e-2).  They do not reach 10^-6: on
    this score the splitting degrades below about 10^-5 (see INTENSITIES).  The
    full size has not been run yet.
"""

from __future__ import annotations

import math

import numpy as np

from flonon_ti import rare

from . import _common
from . import _large_common as L

NAME = "rare_failure"
FIGURE = "beyond the paper (rare failures under gusts, by splitting)"

# Parameter block.  The intensities (F0) of each size: longer groups break at much weaker gusts
# (N = 6 fails in a fifth of 20-period runs at 0.02 F0, a pair in one of 4,000 at 0.1 F0).
# Below P ~ 1e-5 the splitting on this score degrades: a pair at 0.1 F0 (brute force 2.5e-4) takes
# 50-75 levels and two estimates read 1.3e-4 +- 0.7e-4 and 2.3e-4 +- 2.2e-4; at 0.08 F0 three estimates
# went extinct twice (0) and once read 6e-18, so the table stops at 0.1 F0 for a pair.
INTENSITIES = {2: (0.1, 0.11, 0.12), 4: (0.04, 0.045, 0.05), 6: (0.008, 0.012, 0.016)}
FULL = dict(sizes=(2, 4, 6), levels=(0, 1, 2), repeats=10, n=100, groups=10, t_end=20.0, dt=0.02)
QUICK = dict(sizes=(2, 4), levels=(1, 2), repeats=3, n=50, groups=4, t_end=20.0, dt=0.02)
SMOKE = dict(sizes=(2,), levels=(2,), repeats=2, n=20, groups=2, t_end=10.0, dt=0.02)
CORRELATION = 1.0      # periods
KEEP = 0.5             # the fraction kept at each level (0.2 read low against brute force: flonon_ti.rare)


def estimate(n_flyers, intensity, p, seed):
    """One splitting estimate (flonon_ti.rare.SplittingResult)."""
    return rare.splitting(t_end=p["t_end"], n=p["n"], groups=p["groups"], keep=KEEP, seed=seed,
                          n_flyers=n_flyers, dt=p["dt"], spacing=L.LATTICE,
                          forcing=(_gust(intensity),), **L.FAILURE_BASE, **L.EVENTS)


def _gust(intensity):
    import flonon_ti as fl
    return fl.Gust("all", intensity, CORRELATION)


def run(path, quick=False, smoke=False):
    p = SMOKE if smoke else QUICK if quick else FULL
    clock = L.Stopwatch()
    sizes = np.array(p["sizes"])
    intensities = np.array([[INTENSITIES[int(n)][k] for k in p["levels"]] for n in sizes], float)
    shape = (sizes.size, intensities.shape[1], p["repeats"])
    est, se, cost = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    for i, n_flyers in enumerate(sizes):
        for k, intensity in enumerate(intensities[i]):
            for r in range(p["repeats"]):
                out = estimate(int(n_flyers), float(intensity), p, seed=10_000 * i + 100 * k + r)
                est[i, k, r], se[i, k, r], cost[i, k, r] = out.probability, out.standard_error, \
                    out.cost_formation_runs
    params = dict(p, intensities={str(k): v for k, v in INTENSITIES.items()}, base=L.FAILURE_BASE, correlation=CORRELATION, keep=KEEP, flyers="all", spacing=L.LATTICE,
                  c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open", on_collision="stop", **L.EVENTS)
    dims = "size, intensity, repeat"
    with _common.output_file(path, experiment=NAME, figure=FIGURE, quick=quick or smoke, smoke=smoke,
                             parameters=params, runtime_s=clock.elapsed, units=L.DIMENSIONLESS_UNITS,
                             description="Splitting estimates of the probability that an open group fails "
                                         "within t_end under Ornstein-Uhlenbeck gusts on every flyer.") as f:
        L.put(f, "sizes", sizes, "flyers", "group size N", "size")
        L.put(f, "intensities", intensities, "F0", "gust intensity (stationary standard deviation) of each size",
              "size, intensity")
        L.put(f, "estimate", est, "", "P(failure before t_end), one splitting estimate", dims)
        L.put(f, "standard_error", se, "", "the estimate's own standard error (independent groups)", dims)
        L.put(f, "cost", cost, "formation-runs", "cost of the estimate in runs of one formation to t_end", dims)


def _table(f):
    est, cost = f["estimate"][()], f["cost"][()]
    p = est.mean(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.std(est, axis=-1, ddof=1) / p
        brute = (1 - p) / (p * rel**2)
    return p, rel, cost.mean(axis=-1), brute


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes, intensities = f["sizes"][()], f["intensities"][()]
        p, rel, cost, brute = _table(f)
    out = {}
    for i, n in enumerate(sizes):
        for k in range(intensities.shape[1]):
            out[f"intensity_N{n}_I{k}"] = float(intensities[i, k])
            out[f"p_N{n}_I{k}"] = float(p[i, k])
            out[f"rel_err_N{n}_I{k}"] = float(rel[i, k])
            out[f"cost_N{n}_I{k}"] = float(cost[i, k])
            out[f"speedup_N{n}_I{k}"] = float(brute[i, k] / cost[i, k]) if cost[i, k] > 0 else math.nan
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes, intensities = f["sizes"][()], f["intensities"][()]
        est = f["estimate"][()]
        p, rel, cost, _ = _table(f)
    fig, axes = L.figure(1, 1, width=5.0, height=4.0)
    ax = axes[0, 0]
    for i, n in enumerate(sizes):
        ok = p[i] > 0
        ax.errorbar(intensities[i][ok], p[i][ok], yerr=(p[i] * np.nan_to_num(rel[i]))[ok] / math.sqrt(est.shape[-1]),
                    marker="o", capsize=3, label=f"N = {n}")
    ax.set_yscale("log")
    ax.set_xlabel("gust intensity [F0]")
    ax.set_ylabel("P(failure before t_end)")
    ax.legend(fontsize=8)
    L.save_figure(fig, png_path, title="Rare failures by splitting (error bars: the mean's)")


if __name__ == "__main__":
    L.script_main(NAME)
