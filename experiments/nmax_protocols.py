"""N_max at small mass under the protocols the paper may have used (a study for ``experiments/PAPER.md``).

Our Fig. 13 map (:mod:`experiments.nmax`) finds N_max of 10-13 at isolated
cells with M* < 0.12, where the paper says "at most 9".  These cells are the
ones whose N_max is most sensitive to the disturbance a chain meets (the
per-member gain of the linear cascade, ``fl.theory.open_chain_growth``, is
1.2-3.2 there).  Each protocol below reruns the small-M* cells of the 16 x 12
map (M* = 0.05, 0.077, 0.118 x 12 values of Re_f; A* = 0.25, the lattice
start at U*, contact at S < 0.01, separation as in ``experiments._large_common``)
and reports the distribution there:

``baseline``
    the map's protocol: a truncate-mode chain of 16 for 400 periods, dt 0.01.
``dt_half``
    the same at dt 0.005.
``per_n_stop``
    one chain per N = 2..16, each stopped at its first event (``on_collision
    = "stop"``), N_max the largest N that lasts the 400 periods -- the paper's
    protocol, instead of one truncated chain.
``long``
    the truncate chain of 16 for 2,000 periods.
``jitcdde_*``
    JiTCDDE (``flonon_ti.crosscheck``), one chain per N stopped at its first
    contact (:func:`jitcdde_per_n`), at ddesd's default tolerances (RelTol
    1e-3, AbsTol 1e-6: the paper's solver settings) and at tight ones (1e-8,
    1e-10), on the 16 x 12 map's cells only.
``solver_noise_*``
    the error a loose adaptive solver makes, as a random per-step disturbance:
    MATLAB's ``ddesd`` at its defaults (RelTol 1e-3, AbsTol 1e-6) may make an
    error of about RelTol |U| in a flyer's speed per step; with the step
    Delta = 0.1 period that :mod:`experiments.failure` assumes, that is a force
    held over Delta (``fl.Gust``, correlation Delta, on every flyer) of standard
    deviation ``RelTol U* / (a Delta)`` in F0 (``a`` = F0 in units of
    acceleration, ``fl.theory.model_coefficients``).  ``SEEDS`` independent
    realisations per cell; also at a tenth of that size.

Reduced (the machine is shared): the small-M* cells of the maps only (36 of
the 16 x 12 map, 576 of the 64 x 64 map), ``SEEDS`` = 4 noise realisations.

    python -m flonon_ti.experiments.nmax_protocols [OUT.json [16x12 | 64x64]]
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from . import _large_common as L
from .nmax import A_STAR, DT, FULL, PAPER_NMAX, SMALL_M
from .nmax_fine import FULL as FINE

T_END = 400.0
T_LONG = 2000.0
REL_TOL = 1e-3            # ddesd's default RelTol
SOLVER_STEP = 0.1         # periods: the ddesd step Delta of experiments.failure
SEEDS = 4
CHUNK = 1024


GRIDS = {"16x12": FULL, "64x64": FINE}


def cells(grid="16x12"):
    """(M*, Re_f) of the small-mass cells of a map: (36,) on the 16 x 12 map, (576,) on the 64 x 64."""
    g = GRIDS[grid]
    m = g["m_star"][g["m_star"] < SMALL_M]
    mm, rr = np.meshgrid(m, g["re_f"], indexing="ij")
    return mm.ravel(), rr.ravel()


def distribution(n_max):
    """The headline numbers of a set of N_max values."""
    n_max = np.asarray(n_max)
    return dict(cells=int(n_max.size), fraction_above_9=float(np.mean(n_max > PAPER_NMAX)),
                median=float(np.median(n_max)), p90=float(np.percentile(n_max, 90)), max=int(n_max.max()),
                min=int(n_max.min()))


def truncate_map(m, r, *, t_end=T_END, dt=DT, chunk=CHUNK, **extra):
    return L.nmax_runs(m, r, A_STAR, t_end=t_end, dt=dt, chunk=chunk, **extra)["n_max"]


def per_n_stop(m, r, n_max_chain=L.CHAIN, t_end=T_END):
    """N_max from one stopped chain per N: the largest N whose chain lasts ``t_end``."""
    import flonon_ti as fl
    survives = np.zeros((m.size, n_max_chain + 1), bool)
    survives[:, :2] = True          # a group of 0 or 1 (the leader alone) never fails
    for n in range(2, n_max_chain + 1):
        res = fl.simulate(n_flyers=n, t_end=t_end, dt=DT, save_every=None, m_star=m, re_f=r, a_star=A_STAR,
                          spacing=L.LATTICE, on_collision="stop", collision_spacing=0.01, **L.EVENTS)
        if res.invalid.any():
            raise RuntimeError(f"per_n_stop: N = {n}: {int(res.invalid.sum())} invalid runs")
        survives[:, n] = ~res.failed
    # N_max: the largest N that survives with every smaller N surviving too
    first_fail = np.argmin(np.concatenate([survives, np.zeros((m.size, 1), bool)], axis=1), axis=1)
    return first_fail - 1, survives


def solver_noise(m, r, scale=1.0, seeds=SEEDS):
    """N_max of truncate chains under a per-step disturbance of ``scale`` x ddesd's RelTol."""
    import flonon_ti as fl
    a, _ = fl.theory.model_coefficients(m, r, A_STAR, L.C_T, L.C_D)
    u_star = fl.theory.equilibrium_speed_dimensionless(r, L.C_T, L.C_D)
    intensity = scale * REL_TOL * u_star / (a * SOLVER_STEP)
    mm, rr, ii = (np.repeat(v, seeds) for v in (m, r, intensity))
    seed = np.arange(mm.size, dtype=np.uint64) + 1
    # one chunk: nmax_runs cuts arrays into chunks, not the arrays inside a forcing term
    n = truncate_map(mm, rr, forcing=(fl.Gust("all", ii, SOLVER_STEP),), seed=seed, chunk=mm.size)
    return n.reshape(m.size, seeds), intensity


def jitcdde_per_n(m, r, rtol, atol, t_end=T_END, save=0.05):
    """N_max from JiTCDDE (``flonon_ti.crosscheck``) at tolerances ``rtol``, ``atol``, one chain per N.

    Starting from a chain of 16, each run stops at its first contact (JiTCDDE
    raises there, naming the flyer k); the next run has the k - 1 flyers ahead
    of it, until a chain lasts ``t_end`` with every spacing (upstream wavelength
    from the upstream flyer's period-mean speed) above 0.01 and never beyond 2
    for two periods running.  Returns N_max (cells,) and the sequence of runs.
    """
    import re

    from flonon_ti.crosscheck import jitcdde_solve

    times = np.arange(0.0, t_end + 1e-9, save)
    per = int(round(1.0 / save))
    out, runs = [], []
    for mi, ri in zip(m, r):
        n, history = L.CHAIN, []
        while n > 1:
            try:
                sol = jitcdde_solve(n, times, m_star=float(mi), re_f=float(ri), a_star=A_STAR, spacing=L.LATTICE,
                                    rtol=rtol, atol=atol)
            except RuntimeError as exc:          # contact: "flyer k reached its upstream neighbour"
                k = int(re.search(r"flyer (\d+)", str(exc)).group(1))
                history.append((n, "collision", k))
                n = k - 1
                continue
            x, u = sol["X"], sol["U"]
            c = np.cumsum(np.vstack([np.zeros((1, n)), u]), axis=0)
            ubar = np.full_like(u, np.nan)
            ubar[per // 2:per // 2 + u.shape[0] - per + 1] = (c[per:] - c[:-per]) / per
            spacing = (x[:, :-1] - x[:, 1:]) / ubar[:, :-1]
            far = np.nan_to_num(spacing, nan=0.0) > L.SEPARATION
            run, longest = np.zeros(n - 1, int), np.zeros(n - 1, int)
            for row in far:
                run = np.where(row, run + 1, 0)
                longest = np.maximum(longest, run)
            bad = np.nonzero((np.nan_to_num(spacing, nan=1.0) < 0.01).any(axis=0) | (longest >= 2 * per))[0]
            if bad.size:
                history.append((n, "spacing", int(bad[0]) + 2))
                n = int(bad[0]) + 1
                continue
            break
        out.append(n)
        runs.append(history)
    return np.array(out), runs


def main(out_path=None, grid="16x12"):
    import flonon_ti as fl   # noqa: F401  (initialises the backend)
    m, r = cells(grid)
    report, tables = {"grid": grid}, {"m_star": m.tolist(), "re_f": r.tolist()}

    def record(name, n_max, started, **extra):
        n_max = np.asarray(n_max)
        if n_max.size == m.size and "baseline" in tables:
            extra["cells_differing_from_baseline"] = int(np.sum(n_max != np.asarray(tables["baseline"])))
        report[name] = dict(distribution(n_max), seconds=round(time.perf_counter() - started, 1), **extra)
        tables[name] = np.asarray(n_max).tolist()
        print(name, json.dumps(report[name]), flush=True)

    t0 = time.perf_counter()
    base = truncate_map(m, r)
    record("baseline", base, t0)
    t0 = time.perf_counter()
    record("dt_half", truncate_map(m, r, dt=DT / 2), t0)
    t0 = time.perf_counter()
    stop, _ = per_n_stop(m, r)
    record("per_n_stop", stop, t0)
    t0 = time.perf_counter()
    record("long", truncate_map(m, r, t_end=T_LONG), t0, t_end=T_LONG)
    for scale, tag in ((1.0, "solver_noise_reltol"), (0.1, "solver_noise_reltol_tenth")):
        t0 = time.perf_counter()
        noisy, intensity = solver_noise(m, r, scale)
        record(tag, noisy.ravel(), t0, seeds=SEEDS, intensity_min_f0=float(intensity.min()),
               intensity_max_f0=float(intensity.max()),
               cell_median_fraction_above_9=float(np.mean(np.median(noisy, axis=1) > PAPER_NMAX)))
    if grid == "16x12":        # JiTCDDE costs about a second a cell: the coarse map only
        for (rtol, atol), tag in (((1e-3, 1e-6), "jitcdde_ddesd_tolerance"), ((1e-8, 1e-10), "jitcdde_tight")):
            t0 = time.perf_counter()
            n_max, _ = jitcdde_per_n(m, r, rtol, atol)
            record(tag, n_max, t0, rtol=rtol, atol=atol)
    if out_path:
        with open(out_path, "w") as f:
            json.dump(dict(report=report, n_max=tables), f, indent=1)
    return report


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None, sys.argv[2] if len(sys.argv) > 2 else "16x12")
