"""Beyond the paper: how long open groups live in a gusty sky (issue 28; the paper's closing question).

Setup
    The Fig. 15 baseline (M* = 0.16, Re_f = 1500, A* = 0.375; flyers on the
    lattice S0 = 1 + 1/6 at U*; a failure is a collision, S < 0.01, or a
    separation, S > 2: see :mod:`experiments._large_common`).  Every flyer
    feels its own gust, ``fl.Gust("all", intensity, CORRELATION)``: an
    Ornstein-Uhlenbeck force of standard deviation ``intensity`` (F0) and
    correlation time ``CORRELATION`` periods, from t = 0.  One truncate-mode
    chain of ``N_CHAIN`` flyers per realisation gives the lifetime of every
    group size N = 2..N_CHAIN at once: with one-way coupling the first N flyers
    of a longer chain move as a group of N, and the group of N ends when one of
    them is dropped (``fl.stats.cohesion_survival``).  Each realisation has its
    own seed; survivors are censored at ``t_end``.

Reported
    Kaplan-Meier survival curves of every N at every intensity (with their
    log-log band), the median lifetime with its interval, the mean hazard
    (failures per period of exposure), and the slope of ln(median lifetime)
    against N at each intensity (a per-bond gain would make the lifetime fall
    exponentially in N).  Refinement: every run again at dt / 2 (other random
    numbers, the same law: the medians must agree within their intervals).

The five-flyer ring of Fig. 9 under a weak gust
    The ring of :mod:`experiments.five` (C = 92 cm, cgs baseline, tau = 0.5 s,
    four bonds at 7/6 wavelengths and the remainder in the closing bond), with
    ``fl.Gust("all", RING_INTENSITY, RING_CORRELATION)`` on ``RING_REALISATIONS``
    seeds and without it: sigma(S_n) of each bond over the paper's window
    [70, 100] s (up to a breakup), from trajectories saved every 0.05 s, S_n as
    five.py computes it.  The paper says fluctuations grow down the ring in
    bursts; the unforced model ring is quiet once its start has decayed
    (PAPER.md, row 9).  Reported: sigma(S_5) / sigma(S_2), gusty (the mean of
    sigma over realisations, at dt and dt / 2) and unforced.

Parameter choices (the paper is silent)
    CORRELATION = 1 period (gusts about as long as a flap; the bond mode's
    period is about 2).  Intensities 0.01 ... 0.2 F0 span "no group of two
    fails in 1,000 periods" to "most fail within 50".  The unforced chain keeps
    7 flyers (N_max = 7 at this point), so N = 8 fails with or without gusts;
    it is kept as the reference column.  dt = 0.01 periods (0.02 in the quick
    size), dt / 2 for the refinement.

    The ring's gust: 0.01 F0 (weak: a tenth of the AC force five.py resonates
    the open chain with), correlation one flap, 0.4 s; 16 realisations (4 quick).

    python -m flonon_ti.experiments.gusts  (or: flonon reproduce gusts -o out)
"""

from __future__ import annotations

import math

import numpy as np

from . import _common
from . import _large_common as L

NAME = "gusts"
FIGURE = "beyond the paper (Sec. VI's question: size and lifetime of groups)"

# ---- parameter block -------------------------------------------------------------
FULL = dict(intensities=np.array([0.01, 0.02, 0.05, 0.1, 0.2]), realisations=200, t_end=1000.0, dt=0.01)
QUICK = dict(intensities=np.array([0.02, 0.05, 0.1, 0.2]), realisations=24, t_end=100.0, dt=0.02)
SMOKE = dict(intensities=np.array([0.05, 0.2]), realisations=8, t_end=30.0, dt=0.02)
N_CHAIN = 8
SIZES = np.arange(2, N_CHAIN + 1)
CORRELATION = 1.0           # periods
CURVE_POINTS = 201          # the survival curves are stored on this many times in [0, t_end]
LEVEL = 0.95
RING_INTENSITY = 0.01       # F0
RING_CORRELATION = 0.4      # s: one flap at 2.5 Hz
RING_REALISATIONS = {"full": 16, "quick": 4, "smoke": 2}


def ring_sigmas(realisations, intensity, dt_factor=1.0):
    """sigma(S_n) of the Fig. 9 ring over the paper's window, (realisations, 5), and each ring's breakup time (inf: none)."""
    import flonon_ti as fl

    from . import five

    th = five._theory()
    kw = five._kw(th)
    kw["dt"] = kw["dt"] * dt_factor
    forcing = (fl.Gust("all", intensity, RING_CORRELATION),) if intensity > 0 else ()
    res = fl.simulate(**kw, geometry="cyclic", length=five.RING_LENGTH, speed=th["u_star"],
                      spacing=np.full((realisations, five.N_FLYERS - 1), five.RING_BOND), t_end=five.RING_WINDOW[1],
                      save_every=0.05, forcing=forcing, seed=np.arange(realisations))
    x, u = res.X, res.U
    s = np.empty_like(x)
    s[..., 1:] = (x[..., :-1] - x[..., 1:]) * five.FREQUENCY / u[..., :-1]
    s[..., 0] = (x[..., -1] + five.RING_LENGTH - x[..., 0]) * five.FREQUENCY / u[..., -1]
    breakup = np.where(np.isfinite(res.event_time), res.event_time, np.inf)
    sigmas = np.full((realisations, five.N_FLYERS), np.nan)
    for r in range(realisations):
        window = (res.t >= five.RING_WINDOW[0]) & (res.t <= min(five.RING_WINDOW[1], breakup[r]))
        if window.sum() > 1:
            sigmas[r] = np.std(s[r, window], axis=0)
    return sigmas, breakup


def lifetimes(intensity, realisations, t_end, dt):
    """Survival of the first N flyers (N = 1..N_CHAIN) in one gusty truncate-mode ensemble: dict N -> Survival."""
    import flonon_ti as fl

    res = fl.simulate(n_flyers=N_CHAIN, t_end=t_end, dt=dt, save_every=None, on_collision="truncate",
                      spacing=L.LATTICE, seed=np.arange(realisations),
                      forcing=(fl.Gust("all", intensity, CORRELATION),), **L.FAILURE_BASE, **L.EVENTS)
    return fl.stats.cohesion_survival(res, level=LEVEL)


def run(path, quick=False, smoke=False):
    p = SMOKE if smoke else QUICK if quick else FULL
    clock = L.Stopwatch()
    intensities = np.asarray(p["intensities"], float)
    steps = (p["dt"], p["dt"] / 2)
    times = np.linspace(0.0, p["t_end"], CURVE_POINTS)
    shape = (len(steps), intensities.size, SIZES.size)
    curves = {name: np.zeros(shape + (CURVE_POINTS,)) for name in ("survival", "lower", "upper")}
    numbers = {name: np.zeros(shape) for name in ("median", "median_lower", "median_upper", "hazard", "hazard_lower",
                                                  "hazard_upper", "failed", "valid")}
    for d, dt in enumerate(steps):
        for i, intensity in enumerate(intensities):
            by_size = lifetimes(float(intensity), p["realisations"], p["t_end"], dt)
            for j, n in enumerate(SIZES):
                s = by_size[int(n)]
                curves["survival"][d, i, j] = s(times)
                for name, values in (("lower", s.lower), ("upper", s.upper)):
                    idx = np.searchsorted(s.t, times, side="right") - 1
                    curves[name][d, i, j] = np.where(idx < 0, 1.0, values[np.maximum(idx, 0)])
                for name, value in (("median", s.median), ("median_lower", s.median_lower),
                                    ("median_upper", s.median_upper), ("hazard", s.hazard_rate),
                                    ("hazard_lower", s.hazard_lower), ("hazard_upper", s.hazard_upper),
                                    ("failed", s.n_failed), ("valid", s.n)):
                    numbers[name][d, i, j] = value
    size = "smoke" if smoke else "quick" if quick else "full"
    ring = {"calm": ring_sigmas(1, 0.0)}
    for label, factor in (("gusty", 1.0), ("gusty_dt_half", 0.5)):
        ring[label] = ring_sigmas(RING_REALISATIONS[size], RING_INTENSITY, factor)
    runtime = clock.elapsed
    params = dict(p, base=L.FAILURE_BASE, n_chain=N_CHAIN, correlation=CORRELATION, flyers="all",
                  spacing=L.LATTICE, refinement_dt=steps[1], seeds="0 .. realisations - 1", level=LEVEL,
                  c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open", on_collision="truncate", **L.EVENTS)
    dims = "dt, intensity, size"
    with _common.output_file(path, experiment=NAME, figure=FIGURE, quick=quick or smoke, smoke=smoke,
                             parameters=params, runtime_s=runtime, units=L.DIMENSIONLESS_UNITS,
                             description="Kaplan-Meier lifetimes of open groups of N = 2..8 under "
                                         "Ornstein-Uhlenbeck gusts on every flyer (truncate protocol, one chain "
                                         "per realisation).") as f:
        L.put(f, "dt", np.array(steps), "periods", "time step (the second: the refinement)", "dt")
        L.put(f, "intensities", intensities, "F0", "gust intensity (stationary standard deviation)", "intensity")
        L.put(f, "sizes", SIZES, "flyers", "group size N", "size")
        L.put(f, "t", times, "periods", "times of the stored survival curves", "time")
        g = f.create_group("ring")
        g.attrs["intensity"] = RING_INTENSITY
        g.attrs["correlation_s"] = RING_CORRELATION
        for label, (sigmas, breakup) in ring.items():
            L.put(g, f"sigma_S_{label}", sigmas, "wavelengths",
                  f"sigma(S_n) over [70, 100] s, bond of flyer n (1: the closing bond), {label}", "realisation, flyer")
            L.put(g, f"breakup_{label}", breakup, "s", f"time of the ring's first event (inf: none), {label}",
                  "realisation")
        L.put(f, "survival", curves["survival"], "", "Kaplan-Meier S(t): share of groups still whole",
              dims + ", time")
        L.put(f, "survival_lower", curves["lower"], "", f"lower bound of S's {LEVEL:.0%} log-log band",
              dims + ", time")
        L.put(f, "survival_upper", curves["upper"], "", f"upper bound of S's {LEVEL:.0%} log-log band",
              dims + ", time")
        for name, unit, text in (
                ("median", "periods", "median lifetime (inf: S stays above 1/2 to t_end)"),
                ("median_lower", "periods", "lower end of the median's interval (from the band)"),
                ("median_upper", "periods", "upper end of the median's interval (inf: open)"),
                ("hazard", "1/period", "failures per period of exposure"),
                ("hazard_lower", "1/period", "lower end of the hazard's exact Poisson interval"),
                ("hazard_upper", "1/period", "upper end of the hazard's exact Poisson interval"),
                ("failed", "groups", "groups that failed before t_end"),
                ("valid", "groups", "groups counted (realisations less invalid ones)")):
            L.put(f, name, numbers[name], unit, text, dims)


def _log_slope(sizes, medians):
    """Slope of ln(median) against N over the finite medians (NaN with fewer than two)."""
    ok = np.isfinite(medians) & (medians > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(sizes[ok], np.log(medians[ok]), 1)[0])


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        intensities, sizes = f["intensities"][()], f["sizes"][()]
        median, hazard, failed, valid = f["median"][()], f["hazard"][()], f["failed"][()], f["valid"][()]
        lo, hi = f["median_lower"][()], f["median_upper"][()]
        t_end = float(L.read_parameters(f)["t_end"])
        ring = {label: f[f"ring/sigma_S_{label}"][()] for label in ("calm", "gusty", "gusty_dt_half")}
        intact = f["ring/breakup_gusty"][()] >= 100.0
    out = {f"intensity_I{k}": float(v) for k, v in enumerate(intensities)}
    with np.errstate(invalid="ignore"):
        for label, sigmas in ring.items():
            mean = np.nanmean(sigmas, axis=0) if np.any(np.isfinite(sigmas)) else np.full(sigmas.shape[1], np.nan)
            suffix = "" if label == "calm" else "_" + label
            out[f"ring_sigma_ratio_last_to_second{suffix or '_calm'}"] = float(mean[4] / mean[1])
            for n in range(1, 6):
                out[f"ring_sigma_S{n}_{label}"] = float(mean[n - 1])
    out["ring_intact_fraction_gusty"] = float(np.mean(intact))
    out["ring_intensity"] = RING_INTENSITY
    out["ring_correlation_s"] = RING_CORRELATION
    out["t_end"] = t_end
    for k in range(intensities.size):
        for j, n in enumerate(sizes):
            out[f"lifetime_median_N{n}_I{k}"] = float(median[0, k, j])
            out[f"lifetime_median_lower_N{n}_I{k}"] = float(lo[0, k, j])
            out[f"lifetime_median_upper_N{n}_I{k}"] = float(hi[0, k, j])
            out[f"lifetime_median_N{n}_I{k}_dt_half"] = float(median[1, k, j])
            out[f"hazard_N{n}_I{k}"] = float(hazard[0, k, j])
            out[f"failed_fraction_N{n}_I{k}"] = float(failed[0, k, j] / valid[0, k, j]) if valid[0, k, j] else math.nan
        out[f"lifetime_log_slope_per_flyer_I{k}"] = _log_slope(sizes[:-1], median[0, k, :-1])
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        intensities, sizes, t = f["intensities"][()], f["sizes"][()], f["t"][()]
        s, lo, hi, median = f["survival"][()], f["survival_lower"][()], f["survival_upper"][()], f["median"][()]
        ring = {label: f[f"ring/sigma_S_{label}"][()] for label in ("calm", "gusty", "gusty_dt_half")}
    fig, axes = L.figure(intensities.size + 2, 1, width=3.6, height=3.4)
    colours = [f"C{j}" for j in range(sizes.size)]
    for k, intensity in enumerate(intensities):
        ax = axes[0, k]
        for j, n in enumerate(sizes):
            ax.step(t, s[0, k, j], where="post", color=colours[j], label=f"N = {n}")
            ax.fill_between(t, lo[0, k, j], hi[0, k, j], step="post", color=colours[j], alpha=0.15, lw=0)
        ax.set_title(f"intensity {intensity:g} F0", fontsize=10)
        ax.set_xlabel("t [periods]")
        ax.set_ylim(-0.02, 1.02)
    axes[0, 0].set_ylabel("groups still whole S(t)")
    axes[0, 0].legend(fontsize=7)
    ax = axes[0, -1]
    with np.errstate(invalid="ignore"):
        for label, marker in (("calm", "s-"), ("gusty", "o-"), ("gusty_dt_half", "x")):
            if np.any(np.isfinite(ring[label])):
                ax.semilogy(np.arange(1, 6), np.nanmean(ring[label], axis=0), marker, label=label.replace("_", " "))
    ax.set_xlabel("flyer n (1: the closing bond)")
    ax.set_ylabel("sigma(S_n) over [70, 100] s")
    ax.set_title(f"Fig. 9 ring, gust {RING_INTENSITY:g} F0", fontsize=10)
    ax.legend(fontsize=7)
    ax = axes[0, -2]
    for k, intensity in enumerate(intensities):
        finite = np.isfinite(median[0, k])
        ax.semilogy(sizes[finite], median[0, k, finite], "o-", label=f"{intensity:g} F0")
        ax.semilogy(sizes[finite], median[1, k, finite], "x", color=ax.lines[-1].get_color())
    ax.set_xlabel("group size N")
    ax.set_ylabel("median lifetime [periods] (x: dt / 2)")
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Open groups under Ornstein-Uhlenbeck gusts (correlation 1 period)")


if __name__ == "__main__":
    L.script_main(NAME)
