"""Beyond the paper: designing a flock that lasts -- CMA-ES with the ensemble as its population.

The paper closes by asking for flocks "towards the goal of suppressing the
instability and maximizing the size and lifetime of groups".  Here
:mod:`flonon_ti.design` searches the members' kinematics for it.

Setup (the Fig. 15 baseline, :mod:`experiments.failure` and
:mod:`experiments._large_common`)
    An open chain of 16 at M* = 0.16, Re_f = 1500, A* = 0.375, tau = inf,
    starting on the lattice S0 = 1 + 1/6 at U*, truncate mode (collision
    S < 0.01, separation S > 2 held for a bond period, no stall), 200 periods
    at dt = 0.01 -- the disorder experiment's N_max protocol -- under a weak
    gust: an Ornstein-Uhlenbeck force on every flyer of standard deviation
    ``GUST_INTENSITY`` F0 and correlation time ``GUST_CORRELATION`` periods
    from t = 0.  Unforced, the ordered chain keeps 7 (N_max).
Design
    The flapping phase phi_n (rad) and amplitude ratio kappa_A of members
    2..16 (30 coordinates); the leader is the reference.  Bounds: kappa_A in
    [0.5, 1.5], the keep-up band 1 +/- e^{-S/(f tau)} of the paper's Fig. 8b
    at its S ~ 1.2, f tau = 1.5 (1 +/- 0.46, rounded); phi_n in [-pi/2, pi/2],
    so that every bond's phase difference lies in [-pi, pi], where a stable
    site S* = j + 1/6 + dphi / 2 pi exists below the separation threshold
    (paper Figs. 7-8a: stable positions exist at every phase).  The search
    starts at the ordered flock (the middle of the bounds) with a step of
    ``SIGMA0`` of each range.  Objective: the mean cohesive size at the end
    (``"cohesive_size"``) over the generation's realisations, which share
    their gusts across the candidates (common random numbers) and change
    from one generation to the next.  Three optimiser seeds.
Comparison (fresh realisations, the same seeds for every flock: a paired comparison)
    the ordered flock; the best of ``random_flocks`` random flocks drawn
    uniformly within the same bounds (the disorder experiment's protocol:
    every draw scored on the same ``random_realisations`` realisations, the
    best kept); the designed flock (of the three seeds, the one whose design
    scored best on its own fresh seeds).  Measures: the cohesive size at the
    end (mean, 95 % Student interval, sample count) and the Kaplan-Meier
    median lifetime of the first 8 members (``fl.stats.kaplan_meier`` with its
    interval; a median beyond the run is reported as 200, the run's end) and
    the fraction of the first 8 still together at the end (Wilson).
Refinement
    The ordered and the designed flock again at dt / 2 on ``refine`` other
    realisations (the gust is drawn per step, so halving dt draws other gusts
    of the same law): the mean cohesive sizes must agree within their intervals.
Explanation
    Per bond n (flyer n behind n-1) at tau = inf the steady theory's
    equilibrium is the law of cosines kappa_n^2 + kappa_{n-1}^2 - 2 kappa_n
    kappa_{n-1} cos psi_n = 1 (psi_n = 2 pi S_n - dphi_n; the drag at U* is
    the leader's), the stable branch sin psi_n > 0, and the bond's stiffness
    is proportional to kappa_n kappa_{n-1} sin psi_n (for kappa_{n-1} = 1 it
    is ``fl.theory.spring_constant``'s).  A stiffer or softer bond rings at
    sqrt(k_n) times the ordered bond's resonance with damping ratio
    zeta_0 / sqrt(k_n); ``fl.theory.gain`` of each bond at the ordered
    resonance, multiplied from the leader down (:func:`cascade_gain`), says
    how much a detuned chain damps the resonance cascade that limits the
    ordered one.  The figure shows the designed phases, their differences,
    the amplitude ratios, the stiffness relative to the ordered bond and
    that cascade gain; the headline gives the gain to member 16.

Measured (MEDIUM, 2026-12-24; 95 % intervals, 2,000 fresh realisations each)
    Cohesive size at the end: ordered 5.998 [5.987, 6.009]; best of 250
    random flocks 7.889 [7.875, 7.903]; designed (seed 2) 11.854 [11.839,
    11.869], 1.50 times the best random flock; the best of FULL's 1,000
    random draws (the same protocol, its first 250 the draws above) keeps
    7.913 [7.897, 7.929] on the same realisations, a ratio of 1.498.  At dt / 2 (1,000 other
    realisations): ordered 5.996 [5.980, 6.012], designed 11.851 [11.829,
    11.873].  The first 8 stay together to the end in 0 % [0, 0.19] of the
    ordered flocks (median lifetime 17.6 [17.5, 17.8] periods), 88.9 % [87.4,
    90.2] of the best random ones and 100 % [99.8, 100] of the designed ones
    (both medians beyond the run).  The three seeds' designs keep 10.79,
    11.85 and 10.14 (15.7 % apart): at 40 generations the searches are still
    climbing and their step size has not shrunk (sigma 0.074-0.077 of the
    range).  All three lower the amplitude of two or three of members 5-8
    to kappa_A 0.5-0.6: soft bonds (seed 2: 0.24-0.63 of the ordered
    stiffness) that are detuned from the ordered resonance, and the steady
    theory's cascade gain to member 16 falls from 6.7e5 (ordered) to 342; it
    falls to 82 for the best random flock too, which keeps fewer, so the
    stiffness detuning alone does not rank the flocks.

    python -m flonon_ti.experiments.design  (or: flonon reproduce design -o out)
"""

from __future__ import annotations

import math

import numpy as np

from . import _common as C
from . import _large_common as L
from .failure import DT

NAME = "design"
FIGURE = "beyond the paper (Sec. VI: flocks that suppress the instability)"

# ---- parameter block -------------------------------------------------------------
T_END = 200.0                      # periods, as the disorder experiment's N_max runs
GUST_INTENSITY = 0.01              # F0: weak (the ordered chain loses about one member)
GUST_CORRELATION = 1.0             # periods
PHASE_BOUNDS = (-math.pi / 2, math.pi / 2)    # rad, members 2..16
AMPLITUDE_BOUNDS = (0.5, 1.5)                 # kappa_A, members 2..16
SIGMA0 = 0.05                      # initial step, a fraction of each range (disorder of 0.15 already costs members)
FIRST = 8                          # the group whose lifetime is reported
OPTIMISER_SEEDS = (1, 2, 3)
RANDOM_SEED = 7052                 # the random flocks' draws and their scoring realisations
FRESH_SEED = 7053                  # the comparison's realisations
FULL = dict(candidates=14, realisations=32, generations=60, random_flocks=1000, random_realisations=16,
            fresh=10_000, design_fresh=64, refine=2000, t_end=T_END)
QUICK = dict(candidates=6, realisations=3, generations=2, random_flocks=8, random_realisations=3,
             fresh=20, design_fresh=3, refine=6, t_end=T_END)
# The size behind the figures quoted below (a quarter of FULL's search, 250 random flocks, 2,000 fresh):
# run(path, params=MEDIUM), 25 min on 2 busy cores.
MEDIUM = dict(candidates=14, realisations=16, generations=40, random_flocks=250, random_realisations=16,
              fresh=2000, design_fresh=32, refine=1000, t_end=T_END)
SMOKE = dict(candidates=4, realisations=2, generations=2, random_flocks=4, random_realisations=2,
             fresh=6, design_fresh=2, refine=2, t_end=20.0)


def _setup(t_end):
    import flonon_ti as fl

    return dict(n_flyers=L.CHAIN, t_end=float(t_end), dt=DT, save_every=None, on_collision="truncate",
                spacing=L.LATTICE, forcing=(fl.Gust("all", GUST_INTENSITY, GUST_CORRELATION),),
                **L.FAILURE_BASE, **L.EVENTS)


def _variables():
    from flonon_ti import design as fd

    return [fd.Variable("phase", "followers", *PHASE_BOUNDS),
            fd.Variable("amplitude_ratio", "followers", *AMPLITUDE_BOUNDS)]


def _fresh(designs, setup, realisations, seed):
    """Every design (K, D) on the same ``realisations`` fresh seeds: (K, R) cohesive sizes and lifetimes."""
    import flonon_ti as fl
    from flonon_ti import design as fd

    coords = fd.coordinates(_variables(), L.CHAIN)
    seeds = np.random.SeedSequence(seed).generate_state(realisations, dtype=np.uint64)
    kw = dict(setup, **fd.design_arguments(coords, designs, setup, L.CHAIN, realisations))
    res = fl.simulate(**kw, seed=np.tile(seeds, designs.shape[0]))
    k = designs.shape[0]
    alive = np.where(res.invalid, -1, res.n_alive).reshape(k, realisations)
    times, failed, invalid = fd.group_lifetimes(res, FIRST)
    return alive, times.reshape(k, -1), failed.reshape(k, -1), invalid.reshape(k, -1)


def refinement(flocks, setup, realisations):
    """(K, 4) mean cohesive size, its 95 % interval and count of ``flocks`` (K, D) at dt / 2."""
    from flonon_ti import design as fd

    alive = _fresh(flocks, dict(setup, dt=DT / 2), realisations, FRESH_SEED + 1)[0]
    return np.array([fd.mean_interval(a[a >= 0]) for a in alive], float)


def _bond_theory(phase, kappa):
    """Per bond 2..N of a flock (phase, kappa (N,) with the leader's 0, 1): stable S* and stiffness / ordered."""
    dphi = np.diff(phase)
    k_up, k_n = kappa[:-1], kappa[1:]
    cos_psi = (k_n**2 + k_up**2 - 1.0) / (2.0 * k_n * k_up)
    ok = np.abs(cos_psi) <= 1.0
    psi = np.where(ok, np.arccos(np.clip(cos_psi, -1, 1)), np.nan)      # the stable branch: sin psi > 0
    s_star = (psi + dphi) / (2 * np.pi)
    s_star = s_star + np.round(L.LATTICE - s_star)                      # the site nearest the start
    stiffness = k_n * k_up * np.sin(psi) / math.sin(math.pi / 3)
    return s_star, stiffness


def cascade_gain(phase, kappa):
    """(N - 1,) steady-theory amplification of a disturbance at the ordered chain's bond resonance, leader to member n.

    Bond n's stiffness ratio k_n (:func:`_bond_theory`) moves its natural
    frequency to sqrt(k_n) times the ordered bond's and its damping ratio to
    zeta_0 / sqrt(k_n) (same mass and drag); ``fl.theory.gain`` of each bond at
    the ordered resonance, multiplied down the chain.  NaN past a bond with no
    equilibrium.
    """
    import flonon_ti as fl

    b = L.FAILURE_BASE
    zeta0 = float(fl.theory.damping_ratio_dimensionless(b["m_star"], b["re_f"], b["a_star"], L.LATTICE, np.inf,
                                                         c_t=L.C_T, c_d=L.C_D))
    k = _bond_theory(np.asarray(phase, float), np.asarray(kappa, float))[1]
    per_bond = fl.theory.gain(1.0 / np.sqrt(k), zeta0 / np.sqrt(k))
    return np.cumprod(per_bond)


def run(path, quick=False, smoke=False, params=None, progress=False):
    """Run the three searches and the comparison; write ``path``.

    ``params`` overrides the size's parameter block (a dict like ``FULL``);
    ``progress`` prints one line per generation.
    """
    from flonon_ti import design as fd
    from flonon_ti import stats

    p = dict(SMOKE if smoke else QUICK if quick else FULL, **(params or {}))
    setup = _setup(p["t_end"])
    variables = _variables()
    clock = L.Stopwatch()

    searches = []
    for seed in OPTIMISER_SEEDS:
        d = fd.optimise(variables, "cohesive_size", simulate_kwargs=setup, candidates=p["candidates"],
                        realisations=p["realisations"], generations=p["generations"], sigma0=SIGMA0, seed=seed,
                        fresh_realisations=p["design_fresh"], progress=progress)
        searches.append(d)
    time_search = clock.elapsed

    # The best of random flocks drawn uniformly in the same box, scored on common realisations.
    coords = fd.coordinates(variables, L.CHAIN)
    rng = np.random.default_rng(RANDOM_SEED)
    random_designs = coords.to_physical(rng.uniform(size=(p["random_flocks"], coords.size)))
    random_alive = _fresh(random_designs, setup, p["random_realisations"], RANDOM_SEED)[0]
    random_scores = np.array([a[a >= 0].mean() if np.any(a >= 0) else np.nan for a in random_alive])
    best_random = random_designs[int(np.nanargmax(random_scores))]
    time_random = clock.elapsed - time_search

    chosen = int(np.nanargmax([d.score for d in searches]))
    ordered = coords.to_physical(np.full(coords.size, 0.5))          # phase 0, kappa 1: the middle of the box
    flocks = np.stack([ordered, best_random] + [d.best for d in searches])
    alive, times, failed, invalid = _fresh(flocks, setup, p["fresh"], FRESH_SEED)
    # The refinement: ordered and designed at dt / 2 (other gusts of the same law: a statistical check)
    half = refinement(flocks[[0, 2 + chosen]], setup, p["refine"])
    runtime = clock.elapsed

    labels = ["ordered", "best random", *[f"designed, seed {s}" for s in OPTIMISER_SEEDS]]
    nk = len(labels)
    mean, lower, upper, count = (np.zeros(nk) for _ in range(4))
    med, med_lo, med_hi, together, tog_lo, tog_hi, n_group = (np.zeros(nk) for _ in range(7))
    km_t, km_p, km_lo, km_hi = [], [], [], []
    for k in range(nk):
        a = alive[k][alive[k] >= 0]
        mean[k], lower[k], upper[k], count[k] = fd.mean_interval(a)
        keep = ~invalid[k]
        km = stats.kaplan_meier(times[k][keep], failed[k][keep])
        cap = lambda x: min(x, p["t_end"])                              # noqa: E731
        med[k], med_lo[k], med_hi[k] = cap(km.median), cap(km.median_lower), cap(km.median_upper)
        n_group[k] = keep.sum()
        kept = int(np.sum(~failed[k][keep]))
        together[k], tog_lo[k], tog_hi[k] = stats.wilson_interval(kept, int(n_group[k]))
        km_t.append(km.t), km_p.append(km.probability), km_lo.append(km.lower), km_hi.append(km.upper)
    hist = np.stack([np.bincount(alive[k][alive[k] >= 0], minlength=L.CHAIN + 1)[:L.CHAIN + 1] for k in range(nk)])

    full_phase = np.zeros((nk, L.CHAIN))
    full_kappa = np.ones((nk, L.CHAIN))
    full_phase[:, 1:] = flocks[:, :L.CHAIN - 1]
    full_kappa[:, 1:] = flocks[:, L.CHAIN - 1:]
    bonds = [_bond_theory(full_phase[k], full_kappa[k]) for k in range(nk)]

    params_used = dict(p, base=L.FAILURE_BASE, chain=L.CHAIN, dt=DT, spacing=L.LATTICE, tau="inf", geometry="open",
                       gust_intensity=GUST_INTENSITY, gust_correlation=GUST_CORRELATION, phase_bounds=PHASE_BOUNDS,
                       amplitude_bounds=AMPLITUDE_BOUNDS, sigma0=SIGMA0, first=FIRST,
                       optimiser_seeds=OPTIMISER_SEEDS, random_seed=RANDOM_SEED, fresh_seed=FRESH_SEED,
                       chosen_seed=OPTIMISER_SEEDS[chosen], **L.EVENTS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, smoke=smoke, parameters=params_used,
                       units=L.DIMENSIONLESS_UNITS, runtime_s=runtime,
                       description="CMA-ES design of the phases and amplitude ratios of members 2..16 for the "
                                   "cohesive size under a weak gust, against the ordered and the best random "
                                   "flock on fresh realisations.") as f:
        f.attrs["runtime_search_s"] = time_search
        f.attrs["runtime_random_s"] = time_random
        f.attrs["chosen"] = chosen
        put = L.put
        put(f, "flock", np.array(labels), "", "flock compared", "flock")
        put(f, "member", np.arange(1, L.CHAIN + 1), "1", "member, 1-based", "member")
        put(f, "phase", full_phase, "rad", "flapping phase phi_n of each flock", "flock, member")
        put(f, "amplitude_ratio", full_kappa, "1", "amplitude ratio kappa_A of each flock", "flock, member")
        put(f, "bond_site", np.stack([b[0] for b in bonds]), "upstream wavelengths",
            "steady theory's stable site of bond n (in front of member n + 1), tau = inf", "flock, bond")
        put(f, "bond_stiffness", np.stack([b[1] for b in bonds]), "1",
            "steady theory's bond stiffness over the ordered bond's", "flock, bond")
        put(f, "cohesive_mean", mean, "flyers", "mean cohesive size at the end (fresh realisations)", "flock")
        put(f, "cohesive_lower", lower, "flyers", "95 % Student interval, lower end", "flock")
        put(f, "cohesive_upper", upper, "flyers", "95 % Student interval, upper end", "flock")
        put(f, "cohesive_count", count, "1", "valid realisations behind the mean", "flock")
        put(f, "cohesive_hist", hist, "realisations", "histogram of the cohesive size at the end", "flock, size")
        put(f, "lifetime_median", med, "periods", f"Kaplan-Meier median lifetime of the first {FIRST} "
            "(the run's end if not reached)", "flock")
        put(f, "lifetime_lower", med_lo, "periods", "its 95 % interval, lower end", "flock")
        put(f, "lifetime_upper", med_hi, "periods", "its 95 % interval, upper end (the run's end if not reached)",
            "flock")
        put(f, "together_fraction", together, "1", f"fraction of the first {FIRST} together at the end", "flock")
        put(f, "together_lower", tog_lo, "1", "Wilson 95 % interval, lower end", "flock")
        put(f, "together_upper", tog_hi, "1", "Wilson 95 % interval, upper end", "flock")
        put(f, "group_count", n_group, "1", f"valid realisations of the first-{FIRST} group", "flock")
        put(f, "half_dt_cohesive", half, "flyers", "ordered and designed flock at dt / 2: mean cohesive size, "
            "95 % interval (lower, upper) and count", "refined, statistic")
        for k in range(nk):
            g = f.create_group(f"survival_{k}")
            g.attrs["flock"] = labels[k]
            put(g, "t", km_t[k], "periods", "observed times", "t")
            put(g, "probability", km_p[k], "1", f"Kaplan-Meier S(t) of the first {FIRST}", "t")
            put(g, "lower", km_lo[k], "1", "95 % band, lower", "t")
            put(g, "upper", km_hi[k], "1", "95 % band, upper", "t")
        r = f.create_group("random")
        put(r, "scores", random_scores, "flyers", "mean cohesive size of each random flock on the scoring "
            "realisations", "draw")
        for i, (seed, d) in enumerate(zip(OPTIMISER_SEEDS, searches)):
            g = f.create_group(f"search_{i}")
            g.attrs["seed"] = seed
            g.attrs["best_from"] = d.best_from
            put(g, "scores", d.scores, "flyers", "mean cohesive size of each candidate", "generation, candidate")
            put(g, "mean", d.mean, "", "the optimiser's mean after each generation (phases in rad, then kappa_A)",
                "generation, coordinate")
            put(g, "sigma", d.sigma, "1", "the optimiser's step size, a fraction of each range", "generation")
            put(g, "best", d.best, "", "best design (phases of members 2..16 in rad, then kappa_A)", "coordinate")
            put(g, "fresh_score", np.float64(d.score), "flyers", "its mean cohesive size on the search's fresh seeds")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        labels = [str(x) for x in L.get(f, "flock")]
        chosen = int(f.attrs["chosen"])
        get = {k: f[k][()] for k in ("cohesive_mean", "cohesive_lower", "cohesive_upper", "cohesive_count",
                                     "lifetime_median", "lifetime_lower", "lifetime_upper", "together_fraction",
                                     "together_lower", "together_upper")}
        half = f["half_dt_cohesive"][()]
        phase, kappa = f["phase"][()], f["amplitude_ratio"][()]
    rows = {"ordered": 0, "best_random": 1, "designed": 2 + chosen}
    out = {}
    for key, k in rows.items():
        out[f"cohesive_{key}"] = float(get["cohesive_mean"][k])
        out[f"cohesive_{key}_lower"] = float(get["cohesive_lower"][k])
        out[f"cohesive_{key}_upper"] = float(get["cohesive_upper"][k])
        out[f"lifetime{FIRST}_{key}"] = float(get["lifetime_median"][k])
        out[f"lifetime{FIRST}_{key}_lower"] = float(get["lifetime_lower"][k])
        out[f"lifetime{FIRST}_{key}_upper"] = float(get["lifetime_upper"][k])
        out[f"together{FIRST}_{key}"] = float(get["together_fraction"][k])
        out[f"together{FIRST}_{key}_lower"] = float(get["together_lower"][k])
        out[f"together{FIRST}_{key}_upper"] = float(get["together_upper"][k])
    out["fresh_realisations"] = float(get["cohesive_count"][0])
    for k, key in enumerate(("ordered", "designed")):
        for j, suffix in enumerate(("", "_lower", "_upper")):
            out[f"cohesive_{key}_half_dt{suffix}"] = float(half[k, j])
    out["half_dt_realisations"] = float(half[0, 3])
    designed = get["cohesive_mean"][2:]
    for seed, value in zip(OPTIMISER_SEEDS, designed):
        out[f"cohesive_designed_seed{seed}"] = float(value)
    out["designed_seed_spread_pct"] = float(100 * (designed.max() - designed.min()) / designed.mean())
    for key, k in rows.items():
        out[f"cascade_gain{L.CHAIN}_{key}"] = float(cascade_gain(phase[k], kappa[k])[-1])
    out["designed_over_best_random"] = float(get["cohesive_mean"][rows["designed"]] / get["cohesive_mean"][1])
    assert labels[0] == "ordered"
    return out


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        labels = [str(x) for x in L.get(f, "flock")]
        chosen = int(f.attrs["chosen"])
        member = f["member"][()]
        phase, kappa = f["phase"][()], f["amplitude_ratio"][()]
        stiff = f["bond_stiffness"][()]
        mean, lo, hi = f["cohesive_mean"][()], f["cohesive_lower"][()], f["cohesive_upper"][()]
        surv = [(f[f"survival_{k}/t"][()], f[f"survival_{k}/probability"][()]) for k in range(len(labels))]
        traces = [(f[f"search_{i}/scores"][()], int(f[f"search_{i}"].attrs["seed"])) for i in range(len(labels) - 2)]
        t_end = L.read_parameters(f)["t_end"]
    fig, axes = L.figure(3, 2, width=4.6, height=3.6)
    colours = ["k", "tab:grey", "tab:blue", "tab:orange", "tab:green"]

    ax = axes[0, 0]
    for scores, seed in traces:
        g = np.arange(1, scores.shape[0] + 1)
        ax.plot(g, np.nanmax(scores, axis=1), "-", label=f"seed {seed}: best")
        ax.plot(g, np.nanmean(scores, axis=1), ":", color=ax.lines[-1].get_color())
    ax.axhline(mean[0], color="k", ls="--", lw=0.8, label="ordered (fresh)")
    ax.set_xlabel("generation")
    ax.set_ylabel("mean cohesive size (dotted: population mean)")
    ax.set_title("(a) the three searches", fontsize=10)
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    x = np.arange(len(labels))
    ax.bar(x, mean, color=colours[:len(labels)], yerr=np.abs(np.stack([mean - lo, hi - mean])), capsize=3)
    ax.set_xticks(x, [s.replace(", ", "\n") for s in labels], fontsize=7)
    ax.set_ylabel("cohesive size at the end (95 %)")
    ax.set_title("(b) fresh realisations", fontsize=10)

    ax = axes[0, 2]
    for k, (t, s) in enumerate(surv):
        ax.step(np.r_[0.0, t], np.r_[1.0, s], where="post", color=colours[k], label=labels[k])
    ax.set_xlim(0, t_end)
    ax.set_xlabel("time (periods)")
    ax.set_ylabel(f"first {FIRST} still together (Kaplan-Meier)")
    ax.set_title(f"(c) lifetime of the first {FIRST}", fontsize=10)
    ax.legend(fontsize=7)

    d = 2 + chosen
    ax = axes[1, 0]
    for k in range(2, len(labels)):
        ax.plot(member, phase[k], "o-" if k == d else ".-", color=colours[k], ms=4, label=labels[k])
    ax.plot(member[1:], np.diff(phase[d]), "s--", color=colours[d], ms=3, mfc="none", label="phase difference")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("member n")
    ax.set_ylabel(r"$\phi_n$ (rad)")
    ax.set_title("(d) designed phases", fontsize=10)
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    for k in range(2, len(labels)):
        ax.plot(member, kappa[k], "o-" if k == d else ".-", color=colours[k], ms=4, label=labels[k])
    ax.plot(member[1:], stiff[d], "s--", color=colours[d], ms=3, mfc="none", label="bond stiffness / ordered")
    ax.axhline(1, color="k", lw=0.6)
    ax.set_xlabel("member n")
    ax.set_ylabel(r"$\kappa_A = A_n / A_1$; stiffness ratio")
    ax.set_title("(e) designed amplitude ratios", fontsize=10)
    ax.legend(fontsize=7)

    ax = axes[1, 2]
    for k in (0, 1, d):
        ax.semilogy(member[1:], cascade_gain(phase[k], kappa[k]), "o-", color=colours[k], ms=4, label=labels[k])
    ax.set_xlabel("member n")
    ax.set_ylabel("gain at the ordered resonance, leader to n")
    ax.set_title("(f) the bonds' detuning (steady theory, fl.theory.gain)", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Designing a flock that lasts: CMA-ES over phases and amplitudes")


if __name__ == "__main__":
    L.script_main(NAME)
