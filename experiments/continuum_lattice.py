"""Continuum vs chain: the uniform lattice state (density ``1/g*``, speed ``U*``).

The continuum's lattice is exact: ``g* = S* U*`` with ``S*`` the stable root of the
steady theory (paper Eq. transcendentalS; ``7/6`` for ``f tau = inf``) and ``U*`` the
isolated leader's speed.  The discrete chain flaps: its spacings oscillate within
each period and their means settle near, not at, ``S*`` (the averaged thrust drops
the flapping harmonics and the drag's curvature).  Both are started on the lattice
and run side by side:

* open chains of ``N`` in the three regimes of :mod:`continuum_common`
  (the baseline chain only ``N = 5``: longer ones collide, paper Sec. V.A);
* a ring of 20 at circumference ``20 g*`` in the stable regime.

For the chain the mean spacing of each bond is taken over the last
``AVERAGE_WINDOW`` periods (``S_n = g_n f / U_{n-1}``, as the paper); the
continuum's state is read at the end (it must not have moved).
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_lattice"

# ------------------------------------------------------------------ parameter block
RUNS = {  # regime -> (N, t_end) full / quick / smoke
    "stable": ((100, 150.0), (30, 40.0), (10, 12.0)),
    "weak": ((100, 150.0), (30, 40.0), (10, 12.0)),
    "baseline": ((5, 60.0), (5, 30.0), (5, 12.0)),
}
RING_N = 20
AVERAGE_WINDOW = (40.0, 15.0, 5.0)     # periods, full / quick / smoke
DT_DISCRETE = 0.01
SAVE_DISCRETE = 0.05
DT_CONTINUUM = 0.05
# The lattice is a steady state of the scheme at any resolution; 4 cells per member as
# in the other continuum experiments (the study: /analysis/resolution, JSON _2x_cells/_2x_steps).
CELLS_PER_MEMBER = 4


def _runs(k):
    out = {}
    for regime, sizes in RUNS.items():
        out[regime] = dict(zip(("n", "t_end"), sizes[k]), geometry="open")
    n, t_end = (RING_N, RUNS["stable"][k][1])
    out["ring"] = dict(n=n, t_end=t_end, geometry="cyclic", regime="stable")
    return out


def run(path, quick=False, smoke=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve

    k = C.size_index(quick, smoke)
    runs = _runs(k)
    window = AVERAGE_WINDOW[k]
    params = dict(runs=runs, average_window=window, dt_discrete=DT_DISCRETE, dt_continuum=DT_CONTINUUM,
                  cells_per_member=CELLS_PER_MEMBER, regimes=CC.REGIMES,
                  resolution_reason="a steady state of the scheme: exact at any resolution")
    with CC.output_file(path, experiment=NAME, quick=quick, smoke=smoke, parameters=params,
                        description="uniform lattice: discrete chain (flapping) vs continuum") as f:
        study = {suffix: {} for suffix, _, _ in CC.RESOLUTIONS}
        for name, spec in runs.items():
            regime = CC.REGIMES[spec.get("regime", name)]
            model = CC.continuum_model(regime)
            lat = model.lattice()
            kw = CC.discrete_kwargs(regime)
            if spec["geometry"] == "cyclic":
                kw.update(geometry="cyclic", length=spec["n"] * lat.gap)
            res = fl.simulate(n_flyers=spec["n"], t_end=spec["t_end"], dt=DT_DISCRETE,
                              save_every=SAVE_DISCRETE, spacing=lat.spacing, **kw)
            C.put_result(f["discrete"].create_group(name), res,
                         description=f"{spec['geometry']} chain of {spec['n']} on the lattice")
            for suffix, cpm, dt in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
                cres = solve(model, Grid(spec["n"], spec["geometry"], cpm), spec["t_end"], dt,
                             save_every=spec["t_end"] / 10)
                CC.put_continuum(f["continuum"].create_group(name + suffix), cres,
                                 description="continuum on the lattice")
                study[suffix][f"{name}_spacing_continuum"] = float(np.mean(cres.spacing[-1]))
                study[suffix][f"{name}_speed_continuum"] = float(np.mean(cres.speed[-1]))
                study[suffix][f"{name}_continuum_ok"] = float(cres.status == "ok")
            # bond means over the window
            sel = res.t >= res.t[-1] - window
            s = res.spacing[0][sel]
            g = f["analysis"].create_group(name)
            with warnings.catch_warnings():   # the open leader's column is all NaN (no bond)
                warnings.simplefilter("ignore", RuntimeWarning)
                C.put(g, "mean_spacing", np.nanmean(s, axis=0), "wavelengths", "time-mean S_n", "flyer")
                C.put(g, "std_spacing", np.nanstd(s, axis=0), "wavelengths", "std of S_n over the window", "flyer")
            C.put(g, "mean_speed", np.nanmean(res.U[0][sel], axis=0), "A f", "time-mean U_n", "flyer")
            g.attrs["theory_spacing"] = lat.spacing
            g.attrs["theory_speed"] = lat.speed
            g.attrs["discrete_status"] = str(res.status[0])
        for suffix, cpm, dt in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
            CC.put_study(f["analysis"], suffix, study[suffix], cpm, dt)


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        out.update(CC.study_headline(f["analysis"]))
        for name in (n for n in f["analysis"] if n != "resolution"):
            a = f["analysis"][name]
            ms = C.get(a, "mean_spacing")
            followers = ms[np.isfinite(ms)]
            cont = CC.read_continuum(f["continuum"][name])
            s_cont = out[f"{name}_spacing_continuum"]
            s_star = a.attrs["theory_spacing"]
            out[f"{name}_spacing_theory"] = float(s_star)
            out[f"{name}_spacing_continuum_max_dev"] = float(np.max(np.abs(cont["gap"] / a.attrs["theory_speed"] - s_star)))
            out[f"{name}_spacing_discrete"] = float(np.mean(followers))
            out[f"{name}_spacing_discrete_spread"] = float(np.ptp(followers))
            out[f"{name}_spacing_rel_diff"] = float(np.mean(followers) / s_cont - 1.0)
            out[f"{name}_speed_discrete"] = float(np.nanmean(C.get(a, "mean_speed")))
            out[f"{name}_discrete_ok"] = float(a.attrs["discrete_status"] == "ok")
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        names = [n for n in f["analysis"] if n != "resolution"]
        h = headline(h5_path)
        fig, axes = C.figure(len(names), 1, width=4.0, height=3.4)
        for ax, name in zip(axes[0], names):
            a = f["analysis"][name]
            ms, sd = C.get(a, "mean_spacing"), C.get(a, "std_spacing")
            n = np.arange(1, ms.size + 1)
            ax.errorbar(n, ms, yerr=sd, fmt="o", ms=2.5, color=C.COLORS[0], ecolor="#bbbbbb",
                        label="chain: mean S_n (bar: std in time)")
            cont = CC.read_continuum(f["continuum"][name])
            ax.plot(cont["labels"], cont["gap"][-1] / cont["upstream_speed"][-1], "-", color=C.COLORS[1],
                    label="continuum g/U_up at the end")
            ax.axhline(a.attrs["theory_spacing"], ls=":", color="k", label="steady theory S*")
            ax.set_xlabel("member n")
            ax.set_ylabel("spacing S")
            ax.set_title(f"{name}: mean S chain {h[name + '_spacing_discrete']:.4f}, continuum "
                         f"{h[name + '_spacing_continuum']:.4f}\n({h[name + '_spacing_rel_diff']:+.2%})", fontsize=8)
        axes[0][0].legend(fontsize=7)
    C.save_figure(fig, png_path, "Uniform lattice: chain (flapping) vs continuum")
