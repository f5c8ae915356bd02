"""Beyond the paper: disordered formations and vacancies -- N_max and failure.

The paper suggests (Secs. IV.B and VI) that members with different masses or
spring constants -- different flapping, or a vacancy in the crystal -- would
detune the resonance cascade and might suppress the flonon instability.  This
experiment measures it at the Fig. 15 baseline (M* = 0.16, Re_f = 1500,
A* = 0.375, S0 = 1 + 1/6 at U*, open, tau = inf).

Disorder
    Members 2..N draw a ratio ``exp(sigma xi)``, ``xi ~ N(0, 1)`` independently,
    for one of ``mass_ratio`` (M_n/M_1), ``amplitude_ratio`` (kappa_A) or
    ``frequency_ratio`` (kappa_f); the leader is the reference (ratio 1).
    ``sigma`` from 0.001 to 0.3.  Each realisation keeps its draws for all
    three measures below (paired comparison).
Vacancies
    One member missing behind member ``j`` (j = 1..7):
    *relaxed* -- its follower sits in the next stable site, S = 2 + 1/6;
    *unrelaxed* -- the other members keep their lattice places, S = 2 (1 + 1/6)
    = 7/3, which is 1/6 off the stable site.  With a bond of S ~ 2.2 the
    separation threshold must lie beyond it: the vacancy family (and its
    ordered control) uses ``separation_spacing = 3`` (between 2 + 5/6 and
    3 + 1/6); everything else uses 2, as in :mod:`experiments.failure`.

Measures (all with the truncate protocol of :mod:`experiments._large_common`)
    *N_max*: a chain of 16, unforced, 200 periods.  (With frequency disorder
    the members drift out of phase at a rate ~ sigma per period, so N_max then
    depends on the run length; the number is for 200 periods.)
    *AC failure*: the first 8 members, a resonant AC force of 0.035 F0 on the
    leader at the ordered lattice's ``f_R``, random phase, onset uniform in
    [40, 41) periods, 80 periods of observation.  In the ordered chain this
    amplitude breaks groups of N >= 6 and spares N <= 5 (:mod:`experiments.failure`).
    *Impulse failure*: the first 8 members, a kick of 0.3 F0 x period on the
    leader, random direction, duration uniform in [0.2, 0.4], onset uniform in
    [40, 41).  The ordered chain: N <= 3 survive, N >= 4 fail (mostly).
    Failure percentages carry Wilson 95 % intervals; N_max its mean with a
    95 % normal interval and its histogram.

    python -m flonon_ti.experiments.disorder  (or: flonon reproduce disorder -o out)
"""

from __future__ import annotations

import numpy as np

from . import _large_common as L
from .failure import DT, OBSERVE, T_ON, resonance

NAME = "disorder"
FIGURE = "beyond the paper (Secs. IV.B, VI: disordered crystals, vacancies)"

# ---- parameter block -------------------------------------------------------------
FULL = dict(sigmas=[0.001, 0.003, 0.01, 0.03, 0.1, 0.3], vacancy_positions=list(range(1, 8)), realisations=400)
QUICK = dict(sigmas=[0.01, 0.1], vacancy_positions=[2], realisations=12)
FAMILIES = {"mass": "mass_ratio", "amplitude": "amplitude_ratio", "frequency": "frequency_ratio"}
VACANCY_SPACING = {"vacancy_relaxed": 2.0 + 1.0 / 6.0, "vacancy_unrelaxed": 2.0 * L.LATTICE}
VACANCY_SEPARATION = 3.0
NMAX_T_END = 200.0
SHORT = 8                     # members in the failure runs
AC_AMPLITUDE = 0.035
KICK = 0.3
SIZES = np.arange(1, SHORT + 1)
SEED = 7051
CHUNK = 4096


def _cases(p):
    """Every case as (label, family, sigma, vacancy position, separation threshold)."""
    out = [("ordered", "ordered", 0.0, 0, L.SEPARATION)]
    for fam in FAMILIES:
        out += [(f"{fam} {s:g}", fam, float(s), 0, L.SEPARATION) for s in p["sigmas"]]
    out.append(("ordered (sep 3)", "ordered", 0.0, 0, VACANCY_SEPARATION))
    for fam in VACANCY_SPACING:
        out += [(f"{fam} {j}", fam, 0.0, int(j), VACANCY_SEPARATION) for j in p["vacancy_positions"]]
    return out


def _flyers(case, xi):
    """Flyer ratios and spacings for realisations with normal draws ``xi`` (R, 16)."""
    _, fam, sigma, pos, _ = case
    r = xi.shape[0]
    ratios = {}
    if fam in FAMILIES:
        ratio = np.exp(sigma * xi)
        ratio[:, 0] = 1.0
        ratios[FAMILIES[fam]] = ratio
    spacing = np.full((r, L.CHAIN - 1), L.LATTICE)
    if fam in VACANCY_SPACING:
        spacing[:, pos - 1] = VACANCY_SPACING[fam]
    return ratios, spacing


def _stack(cases, xi, rows_of):
    """Concatenate the per-case inputs into one ensemble; ``rows_of(case)`` realisations each."""
    keys = ["mass_ratio", "amplitude_ratio", "frequency_ratio"]
    cols = {k: [] for k in keys}
    spacing, sep, owner = [], [], []
    for c_index, case in enumerate(cases):
        n = rows_of(case)
        ratios, sp = _flyers(case, xi[:n])
        for k in keys:
            cols[k].append(ratios.get(k, np.ones((n, L.CHAIN))))
        spacing.append(sp)
        sep.append(np.full(n, case[4]))
        owner.append(np.full(n, c_index))
    return ({k: np.concatenate(v) for k, v in cols.items()}, np.concatenate(spacing), np.concatenate(sep),
            np.concatenate(owner))


def _simulate(n_flyers, ratios, spacing, sep, t_end, forcing_for):
    import flonon_ti as fl

    alive = []
    e = spacing.shape[0]
    for sl in L.chunked(e, CHUNK):
        kw = {k: v[sl, :n_flyers] for k, v in ratios.items()}
        res = fl.simulate(n_flyers=n_flyers, t_end=t_end, dt=DT, save_every=None, on_collision="truncate",
                          spacing=spacing[sl, :n_flyers - 1], separation_spacing=sep[sl], stall_speed=-np.inf,
                          forcing=forcing_for(sl), **L.FAILURE_BASE, **kw)
        alive.append(res.n_alive)
    return np.concatenate(alive)


def run(path, quick=False):
    import flonon_ti as fl
    from flonon_ti import stats

    p = QUICK if quick else FULL
    rng = np.random.default_rng(SEED)
    cases = _cases(p)
    r = int(p["realisations"])
    xi = rng.standard_normal((r, L.CHAIN))
    clock = L.Stopwatch()

    # N_max: deterministic cases need one run, random ones r.
    def n_rows(case):
        return r if case[1] in FAMILIES else 1
    ratios, spacing, sep, owner = _stack(cases, xi, n_rows)
    n_max = _simulate(L.CHAIN, ratios, spacing, sep, NMAX_T_END, lambda sl: ())
    time_nmax = clock.elapsed

    # Failure runs: r realisations of every case (random forcing even where the flyers are ordered).
    ratios_f, spacing_f, sep_f, owner_f = _stack(cases, xi, lambda case: r)
    e = owner_f.size
    f_r = resonance()
    phase = rng.uniform(0, 2 * np.pi, e)
    ac_onset = rng.uniform(T_ON, T_ON + 1.0, e)
    direction = rng.choice([-1.0, 1.0], e)
    duration = rng.uniform(0.2, 0.4, e)
    kick_onset = rng.uniform(T_ON, T_ON + 1.0, e)
    t_end = T_ON + 1.0 + OBSERVE
    alive_ac = _simulate(SHORT, ratios_f, spacing_f, sep_f, t_end,
                         lambda sl: (fl.AC(1, AC_AMPLITUDE, f_r, phase[sl], ac_onset[sl]),))
    alive_kick = _simulate(SHORT, ratios_f, spacing_f, sep_f, t_end,
                           lambda sl: (fl.Impulse(1, direction[sl] * KICK, kick_onset[sl], duration[sl],
                                                  duration[sl] / 4),))
    runtime = clock.elapsed

    labels = [c[0] for c in cases]
    nc = len(cases)
    nmax_mean, nmax_lo, nmax_hi = np.zeros(nc), np.zeros(nc), np.zeros(nc)
    hist = np.zeros((nc, L.CHAIN + 1), int)
    fails = {"ac": np.zeros((nc, SIZES.size), int), "impulse": np.zeros((nc, SIZES.size), int),
             "unforced": np.zeros((nc, SIZES.size), int)}
    trials = np.zeros(nc, int)
    for c in range(nc):
        nm = n_max[owner == c]
        nmax_mean[c] = nm.mean()
        half = 1.96 * nm.std(ddof=1) / np.sqrt(nm.size) if nm.size > 1 else 0.0
        nmax_lo[c], nmax_hi[c] = nmax_mean[c] - half, nmax_mean[c] + half
        hist[c] = np.bincount(nm, minlength=L.CHAIN + 1)[:L.CHAIN + 1]
        sel = owner_f == c
        trials[c] = sel.sum()
        fails["ac"][c] = L.failed_by_size(alive_ac[sel], SIZES).sum(axis=0)
        fails["impulse"][c] = L.failed_by_size(alive_kick[sel], SIZES).sum(axis=0)
        # Unforced failure of the first N: from the N_max runs (n_max < N), per realisation.
        unforced = L.failed_by_size(nm, SIZES).mean(axis=0)
        fails["unforced"][c] = np.round(unforced * trials[c]).astype(int)

    params = dict(p, base=L.FAILURE_BASE, families=FAMILIES, vacancy_spacing=VACANCY_SPACING,
                  vacancy_separation=VACANCY_SEPARATION, nmax_t_end=NMAX_T_END, short=SHORT,
                  ac_amplitude=AC_AMPLITUDE, ac_frequency=f_r, kick=KICK, t_on=T_ON, observe=OBSERVE, dt=DT,
                  seed=SEED, spacing=L.LATTICE, chain=L.CHAIN, c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open",
                  **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="N_max and failure under a resonant AC force or a kick, for disordered "
                                   "masses, amplitudes, frequencies and for vacancies.") as f:
        f.attrs["runtime_nmax_s"] = time_nmax
        L.put(f, "case", np.array(labels), "", "case label", "case")
        L.put(f, "family", np.array([c[1] for c in cases]), "", "ordered, mass, amplitude, frequency, vacancy_*",
              "case")
        L.put(f, "sigma", [c[2] for c in cases], "", "log-normal spread of the ratio", "case")
        L.put(f, "vacancy_position", [c[3] for c in cases], "", "vacancy behind member j (0: none)", "case")
        L.put(f, "separation_spacing", [c[4] for c in cases], "upstream wavelengths", "separation threshold", "case")
        L.put(f, "sizes", SIZES, "flyers", "group size N of the failure runs", "size")
        L.put(f, "n_max", n_max, "flyers", "N_max of each N_max run", "run")
        L.put(f, "n_max_case", owner, "", "case of each N_max run", "run")
        L.put(f, "n_max_mean", nmax_mean, "flyers", "mean N_max", "case")
        L.put(f, "n_max_ci_low", nmax_lo, "flyers", "95 % interval of the mean, low", "case")
        L.put(f, "n_max_ci_high", nmax_hi, "flyers", "95 % interval of the mean, high", "case")
        L.put(f, "n_max_hist", hist, "runs", "histogram of N_max (index = N_max)", "case, n_max")
        L.put(f, "trials", trials, "realisations", "failure runs per case", "case")
        for name, k in fails.items():
            frac, lo, hi = stats.wilson_interval(k, trials[:, None])
            g = f.create_group(name)
            L.put(g, "failures", k, "realisations", f"failing groups of N ({name})", "case, size")
            L.put(g, "failure_pct", 100 * frac, "%", "failure percentage", "case, size")
            L.put(g, "ci_low_pct", 100 * lo, "%", "Wilson 95 % lower bound", "case, size")
            L.put(g, "ci_high_pct", 100 * hi, "%", "Wilson 95 % upper bound", "case, size")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        labels = [str(x) for x in L.get(f, "case")]
        fam = [str(x) for x in L.get(f, "family")]
        sigma = f["sigma"][()]
        mean = f["n_max_mean"][()]
        sizes = list(f["sizes"][()])
        ac = f["ac/failure_pct"][()]
        kick = f["impulse/failure_pct"][()]
        out = dict(nmax_ordered=float(mean[labels.index("ordered")]),
                   ac_failure_pct_N6_ordered=float(ac[labels.index("ordered"), sizes.index(6)]),
                   kick_failure_pct_N4_ordered=float(kick[labels.index("ordered"), sizes.index(4)]))
        for name in FAMILIES:
            rows = [i for i, x in enumerate(fam) if x == name]
            big = rows[int(np.argmax(sigma[rows]))]
            out[f"nmax_mean_{name}_largest_sigma"] = float(mean[big])
            out[f"nmax_mean_{name}_best"] = float(mean[rows].max())
            out[f"ac_failure_pct_N6_{name}_largest_sigma"] = float(ac[big, sizes.index(6)])
        for name in VACANCY_SPACING:
            rows = [i for i, x in enumerate(fam) if x == name]
            out[f"nmax_min_{name}"] = float(mean[rows].min())
            out[f"nmax_max_{name}"] = float(mean[rows].max())
        out["nmax_ordered_sep3"] = float(mean[labels.index("ordered (sep 3)")])
        out["runtime_nmax_s"] = float(f.attrs["runtime_nmax_s"])
    return out


def _err(centre, low, high):
    """Error-bar lengths, never negative (rounding at 0 % and 100 %)."""
    return np.nan_to_num(np.clip([centre - low, high - centre], 0.0, None))


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        labels = [str(x) for x in L.get(f, "case")]
        fam = [str(x) for x in L.get(f, "family")]
        sigma, pos = f["sigma"][()], f["vacancy_position"][()]
        mean, lo, hi = f["n_max_mean"][()], f["n_max_ci_low"][()], f["n_max_ci_high"][()]
        sizes = f["sizes"][()]
        pct = {k: (f[f"{k}/failure_pct"][()], f[f"{k}/ci_low_pct"][()], f[f"{k}/ci_high_pct"][()])
               for k in ("ac", "impulse", "unforced")}
    o = labels.index("ordered")
    o3 = labels.index("ordered (sep 3)")
    fig, axes = L.figure(3, 2, width=4.8, height=3.8)
    ax = axes[0, 0]
    for name in FAMILIES:
        rows = [i for i, x in enumerate(fam) if x == name]
        ax.errorbar(sigma[rows], mean[rows], yerr=_err(mean[rows], lo[rows], hi[rows]), fmt="o-",
                    ms=4, capsize=2, label=name)
    ax.axhline(mean[o], color="k", ls="--", lw=0.8, label="ordered")
    ax.set_xscale("log")
    ax.set_xlabel(r"spread $\sigma$ of the ratio")
    ax.set_ylabel("mean $N_{max}$ (95 % interval)")
    ax.set_title("(a) disorder: maximal cohesive size", fontsize=10)
    ax.legend(fontsize=7)
    for ax, key, n, title in ((axes[0, 1], "ac", 6, f"(b) AC {AC_AMPLITUDE:g} F0 at $f_R$"),
                              (axes[0, 2], "impulse", 4, f"(c) kick {KICK:g} F0 x period")):
        p_, l_, h_ = pct[key]
        j = int(np.nonzero(sizes == n)[0][0])
        for name in FAMILIES:
            rows = [i for i, x in enumerate(fam) if x == name]
            ax.errorbar(sigma[rows], p_[rows, j], yerr=_err(p_[rows, j], l_[rows, j], h_[rows, j]),
                        fmt="o-", ms=4, capsize=2, label=name)
        ax.axhline(p_[o, j], color="k", ls="--", lw=0.8, label="ordered")
        ax.set_xscale("log")
        ax.set_xlabel(r"spread $\sigma$")
        ax.set_ylabel(f"failure of N = {n} (%, Wilson 95 %)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    ax = axes[1, 0]
    for name, mk in (("vacancy_relaxed", "o-"), ("vacancy_unrelaxed", "s-")):
        rows = [i for i, x in enumerate(fam) if x == name]
        ax.plot(pos[rows], mean[rows], mk, label=name.replace("_", ", "))
    ax.axhline(mean[o3], color="k", ls="--", lw=0.8, label="ordered")
    ax.set_xlabel("vacancy behind member j")
    ax.set_ylabel("$N_{max}$ (flyers present)")
    ax.set_title("(d) one missing member: $N_{max}$", fontsize=10)
    ax.legend(fontsize=7)
    ax = axes[1, 1]
    for name, mk in (("vacancy_relaxed", "o"), ("vacancy_unrelaxed", "s")):
        rows = [i for i, x in enumerate(fam) if x == name]
        for key, n, ls in (("ac", 6, "-"), ("impulse", 4, ":")):
            p_, l_, h_ = pct[key]
            j = int(np.nonzero(sizes == n)[0][0])
            ax.errorbar(pos[rows], p_[rows, j], yerr=_err(p_[rows, j], l_[rows, j], h_[rows, j]), fmt=mk + ls,
                        ms=4, capsize=2, label=f"{name.split('_')[1]}, {key} N = {n}")
    for key, n in (("ac", 6), ("impulse", 4)):
        ax.axhline(pct[key][0][o3, int(np.nonzero(sizes == n)[0][0])], color="k", ls="--", lw=0.6)
    ax.set_xlabel("vacancy behind member j")
    ax.set_ylabel("failure (%)")
    ax.set_title("(e) one missing member: failure (ordered dashed)", fontsize=10)
    ax.legend(fontsize=6)
    ax = axes[1, 2]
    show = [o] + [i for i, x in enumerate(fam) if x in FAMILIES and sigma[i] == max(sigma[np.array(fam) == x])]
    for i in show:
        p_, l_, h_ = pct["ac"]
        line, = ax.plot(sizes, p_[i], "o-", ms=3, label=labels[i])
        ax.fill_between(sizes, l_[i], h_[i], color=line.get_color(), alpha=0.25, lw=0)
    ax.set_xlabel("group size N")
    ax.set_ylabel("failure under the AC force (%)")
    ax.set_title("(f) AC failure against N", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Disordered formations and vacancies (M* = 0.16, Re_f = 1500, A* = 0.375)")


if __name__ == "__main__":
    L.script_main(NAME)
