"""Fig. 15: failure percentage of a formation against its size N and the forcing on the leader.

Setup (paper Sec. V.C)
    M* = 0.16, Re_f = 1500, A* = 0.375, flyers on the lattice S0 = 1 + 1/6 at
    U*.  A failure is any collision (S < 0.01) or separation (S > 2, past the
    unstable 1 + 5/6: see :mod:`experiments._large_common`).  One truncate-mode
    chain of 8 flyers per forcing case gives the outcome for every group size
    N = 1..8 at once (one-way coupling: a group of N fails iff ``n_alive < N``).
    Unforced, this chain keeps 7 flyers (N_max = 7 at this point), so N = 8
    fails in every case; it is shown as the reference column.  A group fails
    when one of its flyers is dropped by a physical failure
    (``Result.flyer_failed``); a case that ends "diverged" or
    "history_exceeded" is left out (``invalid``), and every percentage is
    stored with its sample count (``samples``).

(a) Impulse on the leader
    The paper's truncated Gaussian kick of size ``|F_bar_1|`` (impulse in F0 x
    periods) in both directions (the paper's sign, backward, and forward) and
    five durations ``delta``; the failure percentage of a cell is the share of
    the 10 (direction, duration) cases that fail.
(b) Oscillatory force on the leader at resonance
    ``a_bar sin(2 pi f_R t - phi)`` with ``f_R`` the bond's natural frequency
    (``fl.theory.resonant_frequency_dimensionless``, 0.472 per period here),
    eight phases ``phi = k pi/4``; percentage over the phases.

Parameter choices (the paper is silent)
    Durations: the paper's ``delta in {2, 2.5, ..., 4} Delta`` with ``Delta`` the
    largest ``ddesd`` step; we take ``Delta = 0.1`` period, so ``delta`` = 0.2 ...
    0.4 periods, and ``sigma = delta / 4`` (the Gaussian is cut at 2 sigma).
    Kick time / AC onset ``t0 = 40`` periods: the unforced chain of 7 has
    settled by then (the spacing fluctuations of flyer 7 are back to the
    flapping ripple by ~35 periods).  Observation: 80 periods after ``t0``
    (the disturbance crosses 8 bonds in ~25 periods; bonds ring down in ~2).
    Kick sizes 0.05 ... 1.0 in steps of 0.05 (1.0 changes the leader's speed by
    1.6 U*, more than stopping it); AC amplitudes 0.002 ... 0.5 F0 (log-spaced,
    hand-picked so that 0.05, the "small amplitude" of the headline, is on the grid).
    dt = 0.01 periods.

    python -m flonon_ti.experiments.failure  (or: flonon reproduce failure -o out)
"""

from __future__ import annotations

import numpy as np

from . import _large_common as L

NAME = "failure"
FIGURE = "Fig. 15"

# ---- parameter block -------------------------------------------------------------
FULL = dict(kicks=np.round(np.arange(0.05, 1.0001, 0.05), 4),
            ac_amplitudes=np.array([0.002, 0.005, 0.01, 0.02, 0.035, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.5]))
QUICK = dict(kicks=np.array([0.1, 0.3, 0.5, 0.7]), ac_amplitudes=np.array([0.005, 0.05, 0.5]))
N_CHAIN = 8
SIZES = np.arange(1, N_CHAIN + 1)
DURATIONS = np.array([0.2, 0.25, 0.3, 0.35, 0.4])    # periods (2 ... 4 Delta, Delta = 0.1)
DIRECTIONS = np.array([-1.0, 1.0])                   # -1: the paper's sign (toward the follower)
PHASES = np.arange(8) * np.pi / 4
T_ON = 40.0
OBSERVE = 80.0
DT = 0.01
SMALL_AC = 0.05
LARGE_KICK = 0.5


def resonance():
    import flonon_ti as fl
    b = L.FAILURE_BASE
    return float(fl.theory.resonant_frequency_dimensionless(b["m_star"], b["re_f"], b["a_star"], L.LATTICE, np.inf,
                                                            c_t=L.C_T, c_d=L.C_D))


def simulate_chain(forcing, n_flyers=N_CHAIN, t_end=T_ON + OBSERVE, **extra):
    """One truncate-mode ensemble at the Fig. 15 baseline; returns the Result."""
    import flonon_ti as fl
    kw = dict(L.FAILURE_BASE, spacing=L.LATTICE)
    kw.update(extra)
    return fl.simulate(n_flyers=n_flyers, t_end=t_end, dt=DT, save_every=None, on_collision="truncate",
                       forcing=forcing, **{**L.EVENTS, **kw})


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    clock = L.Stopwatch()
    kicks = np.asarray(p["kicks"], float)
    amps = np.asarray(p["ac_amplitudes"], float)
    # (a) impulse: kick x duration x direction
    kk, dd, ss = (g.ravel() for g in np.meshgrid(kicks, DURATIONS, DIRECTIONS, indexing="ij"))
    imp = simulate_chain((fl.Impulse(1, ss * kk, T_ON, dd, dd / 4),))
    # (b) AC at resonance: amplitude x phase
    f_r = resonance()
    aa, pp = (g.ravel() for g in np.meshgrid(amps, PHASES, indexing="ij"))
    ac = simulate_chain((fl.AC(1, aa, f_r, pp, T_ON),))
    free = simulate_chain(())
    runtime = clock.elapsed

    imp_shape = (kicks.size, DURATIONS.size, DIRECTIONS.size)
    ac_shape = (amps.size, PHASES.size)
    params = dict(p, base=L.FAILURE_BASE, n_chain=N_CHAIN, durations=DURATIONS, sigma="duration / 4",
                  directions=DIRECTIONS, phases=PHASES, t_on=T_ON, observe=OBSERVE, dt=DT, spacing=L.LATTICE,
                  ac_frequency=f_r, c_t=L.C_T, c_d=L.C_D, tau="inf", geometry="open", **L.EVENTS)
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="Failure of formations of N = 1..8 under a kick or a resonant AC force on "
                                   "the leader (truncate protocol, one chain per case).") as f:
        L.put(f, "sizes", SIZES, "flyers", "group size N", "size")
        f.attrs["n_max_unforced"] = int(free.n_alive[0])
        g = f.create_group("impulse")
        L.put(g, "kicks", kicks, "F0 x periods", "kick size |F_bar_1|", "kick")
        L.put(g, "durations", DURATIONS, "periods", "kick duration delta", "duration")
        L.put(g, "directions", DIRECTIONS, "", "-1: backward (paper's sign), +1: forward", "direction")
        L.put(g, "n_alive", imp.n_alive.reshape(imp_shape), "flyers", "flyers left", "kick, duration, direction")
        L.put(g, "first_event", imp.status.reshape(imp_shape), "", "kind of the first failure",
              "kick, duration, direction")
        L.put(g, "first_event_flyer", imp.event_flyer.reshape(imp_shape), "", "1-based flyer of the first failure",
              "kick, duration, direction")
        failed, invalid = (a.reshape(imp_shape + (SIZES.size,)) for a in L.group_outcomes(imp, SIZES))
        _put_outcomes(g, failed, invalid, "kick, duration, direction, size")
        both = L.failure_fraction(failed, invalid, axis=(1, 2))
        by_dir = L.failure_fraction(failed, invalid, axis=1)
        L.put(g, "failure_pct", 100 * both["p"], "%", "share of the valid (direction, duration) cases that fail",
              "kick, size")
        L.put(g, "samples", both["n"], "cases", "valid cases behind each failure_pct (10 unless some are invalid)",
              "kick, size")
        L.put(g, "failure_pct_by_direction", 100 * by_dir["p"], "%", "share of the valid durations that fail",
              "kick, direction, size")
        L.put(g, "samples_by_direction", by_dir["n"], "cases", "valid cases behind each failure_pct_by_direction",
              "kick, direction, size")
        g = f.create_group("ac")
        g.attrs["frequency"] = f_r
        L.put(g, "amplitudes", amps, "F0", "AC amplitude a_bar", "amplitude")
        L.put(g, "phases", PHASES, "rad", "phase phi", "phase")
        L.put(g, "n_alive", ac.n_alive.reshape(ac_shape), "flyers", "flyers left", "amplitude, phase")
        L.put(g, "first_event", ac.status.reshape(ac_shape), "", "kind of the first failure", "amplitude, phase")
        failed, invalid = (a.reshape(ac_shape + (SIZES.size,)) for a in L.group_outcomes(ac, SIZES))
        _put_outcomes(g, failed, invalid, "amplitude, phase, size")
        frac = L.failure_fraction(failed, invalid, axis=1)
        L.put(g, "failure_pct", 100 * frac["p"], "%", "share of the valid phases that fail", "amplitude, size")
        L.put(g, "samples", frac["n"], "cases", "valid phases behind each failure_pct (8 unless some are invalid)",
              "amplitude, size")


def _put_outcomes(g, failed, invalid, dims):
    L.put(g, "failed", failed.astype(np.int8), "", "1: the group of the first N flyers failed (Result.flyer_failed)",
          dims)
    L.put(g, "invalid", invalid.astype(np.int8), "",
          "1: the case ended diverged or history_exceeded first (no outcome; left out)", dims)


def _at(values, grid, x):
    return values[int(np.argmin(np.abs(np.asarray(grid) - x)))]


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes = f["sizes"][()]
        kicks, imp = f["impulse/kicks"][()], f["impulse/failure_pct"][()]
        by_dir = f["impulse/failure_pct_by_direction"][()]
        amps, ac = f["ac/amplitudes"][()], f["ac/failure_pct"][()]
        n_max = int(f.attrs["n_max_unforced"])
        n_imp, n_dir = f["impulse/samples"][()], f["impulse/samples_by_direction"][()]
        n_ac = f["ac/samples"][()]
        n_invalid = int(f["impulse/invalid"][()].any(axis=-1).sum() + f["ac/invalid"][()].any(axis=-1).sum())
    col = {int(n): i for i, n in enumerate(sizes)}
    big = kicks >= LARGE_KICK
    return dict(
        failure_pct_N2_large_kick=float(_at(imp[:, col[2]], kicks, LARGE_KICK)),
        samples_N2_large_kick=float(_at(n_imp[:, col[2]], kicks, LARGE_KICK)),
        failure_pct_N2_large_kick_mean=float(imp[big, col[2]].mean()) if big.any() else float("nan"),
        failure_pct_N2_large_kick_backward=float(_at(by_dir[:, 0, col[2]], kicks, LARGE_KICK)),
        samples_N2_large_kick_backward=float(_at(n_dir[:, 0, col[2]], kicks, LARGE_KICK)),
        failure_pct_N2_large_kick_forward=float(_at(by_dir[:, 1, col[2]], kicks, LARGE_KICK)),
        samples_N2_large_kick_forward=float(_at(n_dir[:, 1, col[2]], kicks, LARGE_KICK)),
        failure_pct_N2_kick_max=float(imp[-1, col[2]]),
        failure_pct_N6_small_ac=float(_at(ac[:, col[6]], amps, SMALL_AC)),
        samples_N6_small_ac=float(_at(n_ac[:, col[6]], amps, SMALL_AC)),
        failure_pct_N2_small_ac=float(_at(ac[:, col[2]], amps, SMALL_AC)),
        failure_pct_N2_ac_max=float(ac[-1, col[2]]),
        smallest_failing_ac_N6=float(amps[np.argmax(ac[:, col[6]] > 0)]) if np.any(ac[:, col[6]] > 0) else float("nan"),
        smallest_failing_kick_N6=float(kicks[np.argmax(imp[:, col[6]] > 0)]) if np.any(imp[:, col[6]] > 0) else float("nan"),
        n_max_unforced=n_max,
        invalid_cases=float(n_invalid),
        # the corners of map (a): smallest kick at N = 2, largest kick at the largest cohesive size
        failure_pct_impulse_lower_left=float(imp[0, col[2]]),
        failure_pct_impulse_upper_right=float(imp[-1, col[min(n_max, max(col))]]),
        # "AC more dangerous than impulse, especially at large N": each map's mean over its grid
        **{f"failure_pct_map_mean_{name}_N{n}": float(np.mean(z[:, col[n]]))
           for name, z in (("impulse", imp), ("ac", ac)) for n in (2, 4, 6)},
    )


def plot(h5_path, png_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        sizes = f["sizes"][()]
        kicks, imp = f["impulse/kicks"][()], f["impulse/failure_pct"][()]
        by_dir = f["impulse/failure_pct_by_direction"][()]
        amps, ac = f["ac/amplitudes"][()], f["ac/failure_pct"][()]
        f_r = f["ac"].attrs["frequency"]
        n_max = int(f.attrs["n_max_unforced"])
        n_dir = f["impulse/samples_by_direction"][()]
        n_imp, n_ac = f["impulse/samples"][()], f["ac/samples"][()]
    fig, axes = L.figure(3, 1, width=5.0, height=4.2)
    show = sizes >= 2
    for ax, z, y, label, title in (
            (axes[0, 0], imp, kicks, r"$|\bar F_1|$ (F0 x period)",
             f"(a) impulse on the leader ({n_imp.min()} cases a cell)"),
            (axes[0, 1], ac, amps, r"$\bar a_{AC}$ (F0)",
             f"(b) AC on the leader at $f_R$ = {f_r:.3f} f ({n_ac.min()} cases a cell)")):
        yy = np.arange(y.size)
        mesh = ax.pcolormesh(sizes[show], yy, z[:, show], cmap="magma_r", vmin=0, vmax=100, shading="nearest")
        ax.set_yticks(yy)
        ax.set_yticklabels([f"{v:g}" for v in y], fontsize=6)
        ax.set_xlabel("group size N")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.axvline(n_max + 0.5, color="c", lw=1, ls="--")
        fig.colorbar(mesh, ax=ax, label="failure (%)", shrink=0.85)
    ax = axes[0, 2]
    i2 = int(np.nonzero(sizes == 2)[0][0])
    ax.plot(kicks, by_dir[:, 0, i2], "o-", label=f"N = 2, backward kick (paper's sign; {n_dir[:, 0, i2].min()} cases)")
    ax.plot(kicks, by_dir[:, 1, i2], "s-", label=f"N = 2, forward kick ({n_dir[:, 1, i2].min()} cases)")
    ax.plot(kicks, imp[:, i2], "k-", lw=2, label=f"N = 2, both (the map; {n_imp[:, i2].min()} cases)")
    ax.axhline(50, color="grey", ls=":", lw=0.8)
    ax.axvline(0.5, color="grey", ls=":", lw=0.8)
    ax.set_xlabel(r"$|\bar F_1|$")
    ax.set_ylabel("failure (%)")
    ax.set_title("(c) pair: paper ~50 % for $|\\bar F_1| \\gtrsim 0.5$", fontsize=10)
    ax.legend(fontsize=7)
    L.save_figure(fig, png_path, title=f"Failure of formations (paper Fig. 15): M* = 0.16, Re_f = 1500, A* = 0.375; "
                                       f"unforced N_max = {n_max} (dashed)")


if __name__ == "__main__":
    L.script_main(NAME)
