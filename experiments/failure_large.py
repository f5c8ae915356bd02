"""Beyond the paper: the failure maps of Fig. 15 from 10^5 random realisations each.

The paper averages each cell of its Fig. 15 over 10 (impulse) or 8 (AC)
deterministic cases.  Here every realisation draws what the paper fixed:

impulse map
    kick size ``|F_bar_1|`` on the grid of :mod:`experiments.failure`; direction
    +/- with probability 1/2; duration uniform in [0.2, 0.4] periods (the
    paper's 2-4 Delta), ``sigma = duration / 4``; kick time uniform in
    [40, 41) periods, i.e. a uniformly random flapping phase at the kick.
AC map
    amplitude on the grid of :mod:`experiments.failure`, at the bond resonance
    ``f_R``; phase ``phi`` uniform in [0, 2 pi); onset uniform in [40, 41).

Same baseline, chain of 8 (all N = 1..8 at once), thresholds, observation
time (80 periods after the onset) and step as :mod:`experiments.failure`.
Each cell's failure fraction is given with its Wilson 95 % score interval
(``flonon_ti.stats``) and the sample count behind it (``trials``: the valid
realisations of that cell, 5,000 a kick cell and 8,400 an AC cell at full
size, not the map's 10^5); invalid realisations (diverged, history_exceeded)
are left out and counted.
The realisations run in chunks of ``CHUNK`` formations (history buffers of
~60 kB per formation); a fixed seed makes the file reproducible.

    python -m flonon_ti.experiments.failure_large  (or: flonon reproduce failure_large -o out)
"""

from __future__ import annotations

import numpy as np

from . import _large_common as L
from .failure import FULL as DETERMINISTIC
from .failure import LARGE_KICK, OBSERVE, SIZES, SMALL_AC, T_ON, resonance, simulate_chain

NAME = "failure_large"
FIGURE = "Fig. 15, 10^5 realisations per map"

# ---- parameter block -------------------------------------------------------------
FULL = dict(kicks=DETERMINISTIC["kicks"], ac_amplitudes=DETERMINISTIC["ac_amplitudes"],
            per_kick=5000, per_amplitude=8400)            # 100 000 and 100 800 realisations
QUICK = dict(kicks=np.array([0.1, 0.5]), ac_amplitudes=np.array([0.005, 0.05]), per_kick=120, per_amplitude=120)
DURATION_RANGE = (0.2, 0.4)
ONSET_RANGE = (T_ON, T_ON + 1.0)
CHUNK = 10000
SEED = 20240615


def _in_chunks(n, make_forcing):
    """Run ``n`` realisations chunk by chunk.

    Returns n_alive, status, event_flyer (E,) and the groups' failed, invalid
    (E, len(SIZES)) (:func:`experiments._large_common.group_outcomes`).
    """
    out = [[] for _ in range(5)]
    for sl in L.chunked(n, CHUNK):
        res = simulate_chain(make_forcing(sl), t_end=ONSET_RANGE[1] + OBSERVE)
        for part, v in zip(out, (res.n_alive, res.status, res.event_flyer) + L.group_outcomes(res, SIZES)):
            part.append(v)
    return tuple(np.concatenate(part) for part in out)


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    rng = np.random.default_rng(SEED)
    kicks, amps = np.asarray(p["kicks"], float), np.asarray(p["ac_amplitudes"], float)

    # impulse realisations
    clock = L.Stopwatch()
    n_imp = kicks.size * p["per_kick"]
    kick = np.repeat(kicks, p["per_kick"])
    direction = rng.choice([-1.0, 1.0], n_imp)
    duration = rng.uniform(*DURATION_RANGE, n_imp)
    onset = rng.uniform(*ONSET_RANGE, n_imp)
    imp = _in_chunks(n_imp, lambda sl: (fl.Impulse(1, direction[sl] * kick[sl], onset[sl], duration[sl],
                                                   duration[sl] / 4),))
    time_imp = clock.elapsed

    # AC realisations
    clock = L.Stopwatch()
    f_r = resonance()
    n_ac = amps.size * p["per_amplitude"]
    amp = np.repeat(amps, p["per_amplitude"])
    phase = rng.uniform(0.0, 2 * np.pi, n_ac)
    ac_onset = rng.uniform(*ONSET_RANGE, n_ac)
    ac = _in_chunks(n_ac, lambda sl: (fl.AC(1, amp[sl], f_r, phase[sl], ac_onset[sl]),))
    time_ac = clock.elapsed

    params = dict(p, base=L.FAILURE_BASE, sizes=SIZES, duration_range=DURATION_RANGE, onset_range=ONSET_RANGE,
                  observe=OBSERVE, ac_frequency=f_r, chunk=CHUNK, seed=SEED, spacing=L.LATTICE, c_t=L.C_T,
                  c_d=L.C_D, tau="inf", geometry="open", **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       runtime_s=time_imp + time_ac,
                       description="Failure maps of Fig. 15 from random realisations (direction, duration, "
                                   "onset, phase), with Wilson 95 % intervals.") as f:
        L.put(f, "sizes", SIZES, "flyers", "group size N", "size")
        for name, grid, key, (alive, status, flyer, failed, invalid), draws, seconds in (
                ("impulse", kicks, "per_kick", imp,
                 dict(kick=kick, direction=direction, duration=duration, onset=onset), time_imp),
                ("ac", amps, "per_amplitude", ac, dict(amplitude=amp, phase=phase, onset=ac_onset), time_ac)):
            g = f.create_group(name)
            g.attrs["runtime_s"] = seconds
            g.attrs["realisations"] = alive.size
            unit = "F0 x periods" if name == "impulse" else "F0"
            L.put(g, "grid", grid, unit, "kick size |F_bar_1|" if name == "impulse" else "AC amplitude", "cell")
            units = dict(kick="F0 x periods", direction="", duration="periods", onset="periods", amplitude="F0",
                         phase="rad")
            for k, v in draws.items():
                L.put(g, k, v, units[k], f"drawn {k} of each realisation", "realisation")
            L.put(g, "n_alive", alive, "flyers", "flyers left", "realisation")
            L.put(g, "first_event", status, "", "kind of the first failure", "realisation")
            L.put(g, "first_event_flyer", flyer, "", "1-based flyer of the first failure", "realisation")
            L.put(g, "failed", failed.astype(np.int8), "", "1: the group of the first N flyers failed",
                  "realisation, size")
            L.put(g, "invalid", invalid.astype(np.int8), "", "1: no outcome (diverged or history_exceeded first)",
                  "realisation, size")
            cells = (grid.size, p[key], SIZES.size)
            frac = L.failure_fraction(failed.reshape(cells), invalid.reshape(cells), axis=1)
            L.put(g, "failures", frac["k"], "realisations", "failing realisations per cell", "cell, size")
            L.put(g, "trials", frac["n"], "realisations",
                  "valid realisations per cell: the sample count of its interval", "cell, size")
            L.put(g, "invalid_count", frac["n_invalid"], "realisations", "realisations left out (invalid)",
                  "cell, size")
            L.put(g, "failure_pct", 100 * frac["p"], "%", "failure percentage", "cell, size")
            L.put(g, "ci_low_pct", 100 * frac["lower"], "%", "Wilson 95 % lower bound", "cell, size")
            L.put(g, "ci_high_pct", 100 * frac["upper"], "%", "Wilson 95 % upper bound", "cell, size")


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes = list(f["sizes"][()])
        out = {}
        for name, x, n in (("impulse", LARGE_KICK, 2), ("ac", SMALL_AC, 6)):
            g = f[name]
            i = int(np.argmin(np.abs(g["grid"][()] - x)))
            j = sizes.index(n)
            tag = "N2_large_kick" if name == "impulse" else "N6_small_ac"
            out[f"failure_pct_{tag}"] = float(g["failure_pct"][i, j])
            out[f"failure_pct_{tag}_ci_low"] = float(g["ci_low_pct"][i, j])
            out[f"failure_pct_{tag}_ci_high"] = float(g["ci_high_pct"][i, j])
            out[f"samples_{tag}"] = float(g["trials"][i, j])          # the interval's sample count
            out[f"invalid_{name}"] = float(g["invalid"][()].any(axis=1).sum())
            out[f"realisations_{name}"] = int(g.attrs["realisations"])
            out[f"runtime_{name}_s"] = float(g.attrs["runtime_s"])
            out[f"max_ci_halfwidth_pct_{name}"] = float(np.max(g["ci_high_pct"][()] - g["ci_low_pct"][()]) / 2)
        imp = f["impulse"]
        i = int(np.argmin(np.abs(imp["grid"][()] - LARGE_KICK)))
        sel = imp["kick"][()] == imp["grid"][i]
        back = sel & (imp["direction"][()] < 0)
        fwd = sel & (imp["direction"][()] > 0)
        j = sizes.index(2)
        failed, invalid = imp["failed"][()][:, j].astype(bool), imp["invalid"][()][:, j].astype(bool)
        for tag, which in (("backward", back), ("forward", fwd)):
            frac = L.failure_fraction(failed[which], invalid[which])
            key = f"failure_pct_N2_large_kick_{tag}"
            out[key] = float(100 * frac["p"])
            out[key + "_ci_low"] = float(100 * frac["lower"])
            out[key + "_ci_high"] = float(100 * frac["upper"])
            out[f"samples_N2_large_kick_{tag}"] = float(frac["n"])
    return out


def plot(h5_path, png_path):
    import h5py

    from flonon_ti import stats

    with h5py.File(h5_path, "r") as f:
        sizes = f["sizes"][()]
        data = {k: {n: f[f"{k}/{n}"][()] for n in ("grid", "failure_pct", "ci_low_pct", "ci_high_pct")}
                for k in ("impulse", "ac")}
        counts = {k: int(f[k].attrs["realisations"]) for k in ("impulse", "ac")}
        imp = {n: f[f"impulse/{n}"][()] for n in ("kick", "direction", "onset", "failed", "invalid")}
        per_cell = {k: int(f[f"{k}/trials"][()].min()) for k in ("impulse", "ac")}
        j2 = int(np.nonzero(sizes == 2)[0][0])
    fig, axes = L.figure(3, 1, width=5.0, height=4.2)
    for ax, key, label in ((axes[0, 0], "impulse", r"$|\bar F_1|$ (F0 x period)"),
                           (axes[0, 1], "ac", r"$\bar a_{AC}$ (F0)")):
        d = data[key]
        for n in range(2, sizes.max() + 1):
            j = int(np.nonzero(sizes == n)[0][0])
            line, = ax.plot(d["grid"], d["failure_pct"][:, j], "-", lw=1, label=f"N = {n}")
            ax.fill_between(d["grid"], d["ci_low_pct"][:, j], d["ci_high_pct"][:, j], color=line.get_color(),
                            alpha=0.3, lw=0)
        if key == "ac":
            ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("failure (%), Wilson 95 % band")
        ax.set_title(f"({'a' if key == 'impulse' else 'b'}) {key}: {counts[key]:,} realisations, "
                     f"{per_cell[key]:,} a cell", fontsize=10)
        ax.legend(fontsize=6, ncol=2)
    ax = axes[0, 2]
    grid = data["impulse"]["grid"]
    i = int(np.argmin(np.abs(grid - LARGE_KICK)))
    bins = np.linspace(T_ON, T_ON + 1.0, 11)
    for sign, name in ((-1.0, "backward"), (1.0, "forward")):
        sel = (imp["kick"] == grid[i]) & (imp["direction"] == sign)
        which = np.digitize(imp["onset"][sel], bins) - 1
        valid = ~imp["invalid"][sel][:, j2].astype(bool)
        k = np.bincount(which, weights=(imp["failed"][sel][:, j2].astype(bool) & valid), minlength=10)[:10]
        n = np.bincount(which, weights=valid, minlength=10)[:10]
        p, lo, hi = stats.wilson_interval(k, n)
        centre = 0.5 * (bins[1:] + bins[:-1]) - T_ON
        err = np.nan_to_num(np.clip([100 * (p - lo), 100 * (hi - p)], 0, None))
        ax.errorbar(centre, 100 * p, yerr=err, fmt="o-", ms=3, capsize=2,
                    label=f"{name} kick ({int(n.sum()):,} realisations, ~{int(n.mean()):,} a bin)")
    ax.set_xlabel("flapping phase at the kick (periods)")
    ax.set_ylabel("failure of a pair (%)")
    ax.set_title(f"(c) N = 2, $|\\bar F_1|$ = {grid[i]:g}: by kick phase", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title="Failure maps from random realisations (M* = 0.16, Re_f = 1500, A* = 0.375)")


if __name__ == "__main__":
    L.script_main(NAME)
