"""Fig. 4: a single flyer meeting its own wake in a closed orbit (paper Sec. III.B).

Two computations, A = 3 cm, tau = 0.5 s, an orbit of length L = 230 cm:

Frequency sweep (Fig. 4a, b)
    One continuous trajectory whose flapping frequency climbs a staircase from
    2 to 20 Hz and back down.  Each step holds the frequency long enough for
    the flyer to reach its terminal speed (the paper's protocol: "allow the
    system to reach a terminal flight speed and then increase f by a small
    amount"); the step between levels is a 1 s smooth ramp.  This is a real
    quasi-static sweep, not a chain of restarts: the frequency program is a
    user law plugged into the kernel through ``fl.Physics.phase_rate``
    (:class:`FrequencyStaircase`), so the wake the flyer meets was laid down by
    its own earlier laps at the earlier frequencies, and the history records
    the flapping phase and its rate (README, Numerics).  The terminal speed of a
    level is the mean U over the last quarter of its hold; S = f L/U.
    A hysteresis loop is a maximal run of frequencies where the up- and
    down-sweep spacings differ by more than ``LOOP_THRESHOLD`` (the two
    branches then sit on different lattice states, about one unit of S apart).

Ensemble of initial speeds (Fig. 4c)
    For each frequency, many formations start from different speeds
    U0 = f L/S0 (the steady past at U0) and run to equilibrium.  As in the
    paper, <S*> is the time average of S = f L/U over the second half of the
    run.  Per frequency the <S*> are grouped into coexisting states: sorted,
    two neighbours belong to one state when they differ by less than
    ``STATE_TOLERANCE`` or by less than half the larger modulation range of the
    two (max - min of the 2 s window means over the second half), because a
    strongly modulated orbit gives a different time average from each start.
    A state is "steady" when its members' window means vary by less than
    ``STEADY_RANGE``; the others are bounded, modulated orbits about a mean,
    which the paper also counts.  Theory: ``fl.theory.self_interacting_spacings`` (the
    period-averaged balance, blue stable / red unstable branches) and the
    isolated flyer's S0(f) = f L/U* (dotted cyan).

Where the paper is silent (``experiments/PAPER.md``)
    The foil: the Ramananarivo foils (c = 3.8 cm, c s = 29 cm^2; ``CGS`` in
    ``experiments/_common.py``); the paper gives no other chord for this setup.
    The paper does not give L.  We take L = 230 cm because it reproduces the
    paper's own statements about Fig. 4: the fast high-frequency plateaus sit
    on the j = 2 and j = 3 lattice states (S ~ 2.35 and 3.35 here, the
    finite-tau counterparts of the paper's j + 1/6 lines; the flyer keeps
    U > U* there, so the spacing is pushed above j + 1/6), the up- and
    down-sweeps form separate hysteresis loops between about 5 and 19 Hz, the
    isolated S0(f) lies between the slow and fast branches for 5 < f < 9 Hz,
    and an ensemble finds a state at S ~ 7.1 (the paper's "7 + 1/6", which it
    places near 10 Hz; here 6-9 Hz).  Shorter orbits (150-170 cm) merge the
    loops into one; a longer one (260 cm) pushes the j = 2 loop beyond 20 Hz.
    Mass: M* = 0.16 (the paper's one stated validation mass).  The time step
    resolves 20 Hz with 50 steps per period.
"""

from __future__ import annotations

import numpy as np

from flonon_ti.backend import ti
import flonon_ti as fl

from . import _common as C

NAME = "self_interacting"
FIGURE = "Fig. 4"

# ---- parameter block -------------------------------------------------------------
AMPLITUDE = 3.0        # cm
LENGTH = 230.0         # cm, orbit length L (chosen, see the docstring)
M_STAR = C.M_STAR_VALIDATION
DT = 1.0e-3            # s: 50 steps per period at 20 Hz
LOOP_THRESHOLD = 0.3   # |S_up - S_down| marking a hysteresis loop
JUMP_THRESHOLD = 0.3   # |S change| between two levels marking a jump
STATE_TOLERANCE = 0.15 # spacing gap separating two coexisting states
STEADY_RANGE = 0.02    # max - min of window means for a "steady" state
WINDOW = 2.0           # s, statistics window of the ensemble (whole periods on a half-Hz grid)
FULL = dict(
    sweep_f_min=2.0, sweep_f_max=20.0, sweep_step=0.2, hold=12.0, ramp=1.0,
    ensemble_frequencies=list(np.arange(4.0, 20.01, 0.5)), n_initial=48,
    initial_range=(0.6, 1.6),      # S0 / S0_noninteracting(f)
    ensemble_t_end=120.0,
)
QUICK = dict(FULL, sweep_step=0.5, hold=8.0, ensemble_frequencies=[7.0], n_initial=32,
             ensemble_t_end=60.0)


@ti.data_oriented
class FrequencyStaircase(fl.Physics):
    """Flapping frequency program: levels f_lo, f_lo + step, ... up to the top and back.

    All numbers are in the kernel's units (the reference frequency is the
    call's ``frequency``, i.e. the first level): multipliers of it and times in
    its periods.  Level k (k = 0 .. 2 n - 2) holds for ``hold``; the first
    ``ramp`` of each level blends from the previous one with a smoothstep, so
    the rate (hence the heave speed) stays continuous.
    """

    def __init__(self, lowest, step, n_levels_up, hold, ramp):
        self.lowest = float(lowest)
        self.step = float(step)
        self.n = int(n_levels_up)
        self.hold = float(hold)
        self.ramp = float(ramp)

    @ti.func
    def level(self, k):
        k = ti.min(ti.max(k, 0), 2 * self.n - 2)
        j = k
        if k >= self.n:
            j = 2 * self.n - 2 - k
        return self.lowest + self.step * j

    @ti.func
    def phase_rate(self, t, flyer, prescribed_rate, gap, relative_speed, felt_wake, control):
        k = ti.cast(ti.floor(t / self.hold), ti.i32)
        g = self.level(k)
        s = (t - k * self.hold) / self.ramp
        if k > 0 and s < 1.0:
            w = s * s * (3.0 - 2.0 * s)
            g = self.level(k - 1) + (g - self.level(k - 1)) * w
        return prescribed_rate * g


def _noninteracting(f):
    return fl.theory.noninteracting_spacing(LENGTH, AMPLITUDE, f, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D)


def _sweep(p):
    f_up = np.round(np.arange(p["sweep_f_min"], p["sweep_f_max"] + 1e-9, p["sweep_step"]), 6)
    n = len(f_up)
    f_levels = np.concatenate([f_up, f_up[-2::-1]])
    f0 = f_up[0]
    physics = FrequencyStaircase(1.0, p["sweep_step"] / f0, n, p["hold"] * f0, p["ramp"] * f0)
    window = p["hold"] / 4
    u0 = fl.theory.equilibrium_speed(AMPLITUDE, f0, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D)
    # The longest lap is the slowest state at the lowest frequency: S/f ~ 1.5 S0(f0)/f0.
    history = 2.0 * 1.5 * float(_noninteracting(f0)) / f0
    res = fl.simulate(n_flyers=1, geometry="cyclic", length=LENGTH, **C.CGS,
                      mass=C.mass_from_m_star(M_STAR), amplitude=AMPLITUDE, frequency=f0, speed=u0,
                      t_end=len(f_levels) * p["hold"], dt=DT, save_every=None, stats_every=window,
                      physics=physics, history=history)
    u_mean = res.stats["U_mean"][0, :, 0].reshape(len(f_levels), 4)
    u_terminal = u_mean[:, -1]
    return res, f_levels, u_terminal, u_mean


def _ensemble(p):
    freqs = np.asarray(p["ensemble_frequencies"], float)
    lo, hi = p["initial_range"]
    frac = np.linspace(lo, hi, p["n_initial"])
    ff, fr = np.meshgrid(freqs, frac, indexing="ij")
    s0 = (fr * _noninteracting(ff)).ravel()
    ff = ff.ravel()
    u0 = ff * LENGTH / s0
    # A formation may end much slower than it started: hold the slowest state's lap.
    history = 1.3 * hi * float(np.max(_noninteracting(freqs) / freqs))
    res = fl.simulate(n_flyers=1, geometry="cyclic", length=LENGTH, **C.CGS,
                      mass=C.mass_from_m_star(M_STAR), amplitude=AMPLITUDE, frequency=ff[:, None],
                      speed=u0, t_end=p["ensemble_t_end"], dt=DT, save_every=None, stats_every=WINDOW,
                      history=history)
    return res, ff, s0


def run(path, quick=False):
    """Frequency sweep (one trajectory) and ensemble of initial speeds; writes ``path``."""
    p = QUICK if quick else FULL
    sweep, f_levels, u_terminal, u_windows = _sweep(p)
    ens, ens_f, ens_s0 = _ensemble(p)

    params = dict(p, amplitude=AMPLITUDE, length=LENGTH, m_star=M_STAR, dt=DT, window=WINDOW,
                  loop_threshold=LOOP_THRESHOLD, jump_threshold=JUMP_THRESHOLD,
                  state_tolerance=STATE_TOLERANCE, steady_range=STEADY_RANGE, **C.CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Self-interacting flyer in a ring: quasi-static frequency sweep "
                                   "up and down, and an ensemble of initial speeds.") as f:
        g = f.create_group("sweep")
        C.put_result(g.create_group("result"), sweep, trajectories=False,
                     description="one flyer in the ring; frequency program FrequencyStaircase")
        C.put(g, "frequency", f_levels, "Hz", "frequency of each level (up, then down)", "level")
        C.put(g, "U_terminal", u_terminal, "cm/s", "mean speed over the last quarter of each hold", "level")
        C.put(g, "U_windows", u_windows, "cm/s", "mean speed in each quarter of each hold", "level, quarter")
        C.put(g, "n_up", len(f_levels) // 2 + 1, "", "levels of the up-sweep (the top level is shared)")
        e = f.create_group("ensemble")
        C.put_result(e.create_group("result"), ens, trajectories=False,
                     description="one flyer in the ring per (f, S0)")
        C.put(e, "frequency", ens_f, "Hz", "flapping frequency", "formation")
        C.put(e, "S0", ens_s0, "wavelengths", "initial spacing f L / U0", "formation")


# ---- analysis (reads only the file) ----------------------------------------------

def _load(h5_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        sw = C.read_group(f["sweep"])
        status_sweep = C.get(f["sweep/result"], "status")[0]
        en = C.read_group(f["ensemble"])
        en["U_mean"] = f["ensemble/result/stats/U_mean"][()][:, :, 0]
        en["status"] = C.get(f["ensemble/result"], "status")
    n_up = int(sw["n_up"])
    f_lev = sw["frequency"]
    s_lev = f_lev * LENGTH / sw["U_terminal"]
    up = dict(f=f_lev[:n_up], S=s_lev[:n_up], U=sw["U_terminal"][:n_up])
    down = dict(f=f_lev[n_up - 1:][::-1], S=s_lev[n_up - 1:][::-1], U=sw["U_terminal"][n_up - 1:][::-1])
    # Ensemble: second-half averages (the paper's <S*>) and window-mean ranges.
    u = en["U_mean"]
    half = u[:, u.shape[1] // 2:]
    s_windows = en["frequency"][:, None] * LENGTH / half
    en["S_star"] = en["frequency"] * LENGTH / np.mean(half, axis=1)
    en["S_range"] = np.max(s_windows, axis=1) - np.min(s_windows, axis=1)
    return dict(up=up, down=down, ensemble=en, sweep_status=status_sweep)


def _states(en):
    """Per frequency: list of (mean S*, member indices, steady?)."""
    out = {}
    ok = en["status"] == "ok"
    for fq in np.unique(en["frequency"]):
        idx = np.nonzero((en["frequency"] == fq) & ok)[0]
        idx = idx[np.argsort(en["S_star"][idx])]
        groups = []
        for i in idx:
            if groups:
                prev = groups[-1][-1]
                tol = max(STATE_TOLERANCE, 0.5 * max(en["S_range"][i], en["S_range"][prev]))
                if en["S_star"][i] - en["S_star"][prev] < tol:
                    groups[-1].append(i)
                    continue
            groups.append([i])
        out[float(fq)] = [(float(np.mean(en["S_star"][g])), np.asarray(g),
                           bool(np.all(en["S_range"][g] < STEADY_RANGE))) for g in groups]
    return out


def _theory_branches(freqs, s_max=12.0):
    rows = []
    for fq in freqs:
        st, un = fl.theory.self_interacting_spacings(float(_noninteracting(fq)), fq * C.TAU, s_max)
        rows.append((fq, st, un))
    return rows


def headline(h5_path):
    d = _load(h5_path)
    up, down = d["up"], d["down"]
    differ = np.abs(up["S"] - down["S"]) > LOOP_THRESHOLD
    loops = C.true_runs(differ)
    out = {
        "n_hysteresis_loops": float(len(loops)),
        "n_jumps_up": float(np.sum(np.abs(np.diff(up["S"])) > JUMP_THRESHOLD)),
        "n_jumps_down": float(np.sum(np.abs(np.diff(down["S"])) > JUMP_THRESHOLD)),
        "sweep_ok": float(d["sweep_status"] == "ok"),
    }
    for i, (a, b) in enumerate(loops[:4], start=1):
        out[f"loop{i}_f_min"] = float(up["f"][a])
        out[f"loop{i}_f_max"] = float(up["f"][b - 1])
    # The top of the sweep sits on a fast lattice state; compare with the steady theory.
    f_top = float(up["f"][-1])
    st, _ = fl.theory.self_interacting_spacings(float(_noninteracting(f_top)), f_top * C.TAU, 12.0)
    s_top = float(up["S"][-1])
    out["S_top"] = s_top
    out["S_top_theory"] = float(st[np.argmin(np.abs(st - s_top))]) if st.size else float("nan")
    # Every level of both branches against the nearest theoretical stable branch.
    devs, to_unstable = [], []
    for branch in (up, down):
        for fq, s in zip(branch["f"], branch["S"]):
            st, un = fl.theory.self_interacting_spacings(float(_noninteracting(fq)), fq * C.TAU, 12.0)
            if st.size:
                devs.append(np.min(np.abs(st - s)))
            if np.size(un):
                to_unstable.append(np.min(np.abs(np.asarray(un) - s)))
    out["sweep_median_dev_from_theory"] = float(np.median(devs))
    # The paper: the unstable branches (S ~ j + 5/6) "are avoided by the system".
    out["sweep_min_distance_to_unstable_branch"] = float(np.min(to_unstable)) if to_unstable else float("nan")
    # The paper: "increasingly higher flapping frequencies lead to ... wider hysteresis loops".
    for i, (a, b) in enumerate(loops[:4], start=1):
        out[f"loop{i}_width"] = out[f"loop{i}_f_max"] - out[f"loop{i}_f_min"]
    # Fig. 4b: where the non-interacting flyer's S0(f) lies between the two branches of a loop.
    s0 = np.array([float(_noninteracting(fq)) for fq in up["f"]])
    between = differ & (s0 > np.minimum(up["S"], down["S"])) & (s0 < np.maximum(up["S"], down["S"]))
    out["isolated_between_branches_f_min"] = float(up["f"][between].min()) if between.any() else float("nan")
    out["isolated_between_branches_f_max"] = float(up["f"][between].max()) if between.any() else float("nan")

    states = _states(d["ensemble"])
    counts = {fq: len(v) for fq, v in states.items()}
    steady = {fq: sum(1 for s in v if s[2]) for fq, v in states.items()}
    best = max(counts, key=lambda k: (counts[k], -k))
    out["max_coexisting_states"] = float(counts[best])
    out["f_max_coexisting"] = best
    out["max_coexisting_steady_states"] = float(max(steady.values()))
    # Steady states against the nearest theoretical stable branch.
    devs = []
    for fq, v in states.items():
        st, _ = fl.theory.self_interacting_spacings(float(_noninteracting(fq)), fq * C.TAU, 12.0)
        for s_mean, _, is_steady in v:
            if is_steady and st.size:
                devs.append(np.min(np.abs(st - s_mean)))
    out["steady_states_max_dev_from_theory"] = float(np.max(devs)) if devs else float("nan")
    s_all = d["ensemble"]["S_star"]
    near7 = np.abs(s_all - (7 + 1 / 6)) < 0.15
    out["found_state_near_7_1_6"] = float(np.any(near7))
    out["n_ensemble_not_ok"] = float(np.sum(d["ensemble"]["status"] != "ok"))
    return out


def plot(h5_path, png_path):
    d = _load(h5_path)
    up, down, en = d["up"], d["down"], d["ensemble"]
    fig, ax = C.figure(3, 1, width=5.2, height=4.3)
    a, b, c = ax[0]
    a.plot(up["f"], up["U"], "^-", ms=3, lw=0.8, color="m", label="up-sweep")
    a.plot(down["f"], down["U"], "v-", ms=3, lw=0.8, color="g", label="down-sweep")
    f_line = np.linspace(up["f"].min(), up["f"].max(), 200)
    a.plot(f_line, fl.theory.equilibrium_speed(AMPLITUDE, f_line, C.RHO, C.MU, C.CHORD, C.C_T, C.C_D),
           ":", color="c", label="isolated flyer U*")
    a.set_xlabel("flapping frequency f [Hz]")
    a.set_ylabel("terminal flight speed U [cm/s]")
    a.set_title(f"(a) sweep, A = {AMPLITUDE:g} cm, L = {LENGTH:g} cm")
    a.legend(fontsize=7)

    f_theory = np.linspace(up["f"].min(), up["f"].max(), 181)
    for ax_ in (b, c):
        for fq, st, un in _theory_branches(f_theory):
            ax_.plot(np.full(st.size, fq), st, ".", ms=1.5, color="tab:blue")
            ax_.plot(np.full(un.size, fq), un, ".", ms=1.5, color="tab:red")
        ax_.plot([], [], ".", color="tab:blue", label="theory, stable")
        ax_.plot([], [], ".", color="tab:red", label="theory, unstable")
        ax_.plot(f_theory, _noninteracting(f_theory), ":", color="c", label="isolated S0 = f L/U*")
        for j in (2, 3):
            ax_.axhline(j + 1 / 6, color="k", lw=0.7)
            ax_.axhline(j + 5 / 6, color="k", lw=0.7, ls="--")
        ax_.set_xlabel("flapping frequency f [Hz]")
        ax_.set_ylabel("spacing S = f L / U")
        ax_.set_ylim(1.5, 11.0)
    b.plot(up["f"], up["S"], "^", ms=3, color="m", label="up-sweep")
    b.plot(down["f"], down["S"], "v", ms=3, color="g", label="down-sweep")
    b.set_title(r"(b) sweep in S; black: $j+1/6$, $j+5/6$ ($\tau\to\infty$)")
    b.legend(fontsize=6, loc="upper right")

    below = en["S0"] <= en["S_star"]
    c.plot(en["frequency"][below] - 0.08, en["S0"][below], "^", ms=1.5, color="r", alpha=0.3,
           label=r"$S_0 \leq \langle S^*\rangle$")
    c.plot(en["frequency"][~below] - 0.08, en["S0"][~below], "v", ms=1.5, color="b", alpha=0.3,
           label=r"$S_0 > \langle S^*\rangle$")
    ok = en["status"] == "ok"
    c.plot(en["frequency"][ok] + 0.08, en["S_star"][ok], "o", ms=4, mfc="none", color="purple",
           label=r"$\langle S^*\rangle$ (second half)")
    c.set_title("(c) ensemble of initial speeds")
    c.legend(fontsize=6, loc="upper right")
    if np.unique(en["frequency"]).size == 1:
        fq = en["frequency"][0]
        c.set_xlim(fq - 2, fq + 2)
    C.save_figure(fig, png_path, "Self-interacting flyer (paper Fig. 4): tau = 0.5 s, M* = 0.16")
