"""Figs. 7-8: two flyers with distinct kinematics (paper Sec. III.D, IV.E).

The leader flaps with A1 = 4 cm, f1 = 3 Hz (the paper's Fig. 8 values); the
follower with A2 = kappa_A A1, f2 = kappa_f f1 and phase lag phi.  Open
geometry: the leader's motion is its own (the paper characterises the states
by the follower's motion relative to a leader "independent of the
follower").  Four ensembles, each one ``fl.simulate`` call (the fourth, Fig. 7
(a)-(c) at their captions' own kinematics, ``PANELS``, over the diagram's
starts: ``panel_*`` keys):

Phase diagram (Fig. 7e)
    A grid of (kappa_f, kappa_A), phi = 0, each point from several initial
    spacings S0.  Every run is classified from the window means of its
    spacing S = g f1/U1 over the last ``TAIL`` seconds:

    * "collision" / "separation": the solver's events (S below 0.01, or above
      ``SEPARATION_SPACING``); a run still drifting steadily at the end
      (|linear trend over the tail| > ``DRIFT_LIMIT``) counts as the event it
      is heading for; a stall counts as a separation;
    * "position": bounded, window means within ``POSITION_RANGE``;
    * "cycle": bounded, but the window means oscillate by more.

    A parameter point is then a *stable position* if any of its runs is a
    position, else a *stable cycle* if any is a cycle, else an *unstable
    position* if its runs both collide and separate (the outcome depends on
    S0, the paper's purple), else *collision* or *separation* (all runs
    agree).  Windows are whole leader periods.

Stable positions against the phase lag (Fig. 8a)
    kappa_A = kappa_f = 1, phi over [0, 2 pi), many S0.  Stable positions are
    tracked in phi by continuity and fitted with one common slope
    dS*/d(phi/2 pi) and an intercept per branch; theory S* = j + 1/6 + phi/2 pi
    (tau -> inf; slope 1) and the finite-tau roots of
    cos(2 pi S - phi) = e^{-S/(f tau)}/2 (``fl.theory.equilibrium_spacings``).
    Basins: initial S0 coloured by S0 <= <S*> (red) or > (blue).  As in the
    paper, positions beyond S = 4 (``PHASE_S_MAX``) are left out: the wake has
    decayed to e^{-4/(f tau)} there and the weak bond departs from the steady
    theory by a few hundredths.

Stable positions against kappa_A and phi (Fig. 8b)
    Every stable position must lie inside 1 - e^{-S/(f tau)} <= kappa_A <=
    1 + e^{-S/(f tau)} (paper Eq. kappaAinequality) and on the branch of
    Eq. kappaAsoln.

Parameter choices (``experiments/PAPER.md``)
    The foil: the Ramananarivo foils (c = 3.8 cm, c s = 29 cm^2; ``CGS`` in
    ``experiments/_common.py``); the paper gives no other chord for this setup.
    M* = 0.16 (the paper's one stated validation mass), tau = 0.5 s; grids
    span kappa_f = 0.8-1.2 and kappa_A = 0.4-1.6 (the paper's Fig. 7e range).
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _common as C

NAME = "pair_kinematics"
FIGURE = "Figs. 7-8"

# ---- parameter block -------------------------------------------------------------
A1 = 4.0                  # cm, leader amplitude
F1 = 3.0                  # Hz, leader frequency
M_STAR = C.M_STAR_VALIDATION
SEPARATION_SPACING = 6.0  # S above which the pair has separated
WINDOW = 1.0              # s (3 leader periods)
TAIL = 20.0               # s, classification window at the end
POSITION_RANGE = 0.05     # window means of a stable position vary less than this
DRIFT_LIMIT = 0.5         # |trend| over the tail marking an unresolved drift
PHASE_S_MAX = 4.0         # the paper shows stable positions for S <~ 4 (interactions weaken beyond)
STEPS_PER_PERIOD = 64     # at the fastest follower
# Fig. 7 (a)-(c) at their captions' kinematics: (a) A = 6 cm, f = 2 Hz for both; (b) f2/f1 = 0.9,
# A2 f2/(A1 f1) = 1.1 with f2 = 2 Hz, A2 = 8 cm; (c) f2/f1 = 1.1, A2 f2/(A1 f1) = 0.8 with
# f2 = 3.5 Hz, A2 = 2 cm (so A1 = A2 kappa_f / (A2 f2/(A1 f1)), f1 = f2 / kappa_f).
PANELS = {"a": dict(a1=6.0, f1=2.0, kappa_f=1.0, kappa_a=1.0),
          "b": dict(a1=8.0 * 0.9 / 1.1, f1=2.0 / 0.9, kappa_f=0.9, kappa_a=1.1 / 0.9),
          "c": dict(a1=2.0 * 1.1 / 0.8, f1=3.5 / 1.1, kappa_f=1.1, kappa_a=0.8 / 1.1)}
STATES = ("separation", "stable position", "stable cycle", "unstable position", "collision")
STATE_COLORS = {"separation": "tab:blue", "stable position": "gold", "stable cycle": "tab:green",
                "unstable position": "tab:purple", "collision": "tab:red"}
FULL = dict(
    diagram_kappa_f=list(np.round(np.arange(0.8, 1.2001, 0.025), 4)),
    diagram_kappa_a=list(np.round(np.arange(0.4, 1.6001, 0.1), 4)),
    diagram_s0=[0.15, 0.4, 0.9, 1.4, 1.9, 2.4, 2.9, 3.4, 3.9],
    diagram_t_end=60.0,
    phase_n=16, phase_s0=list(np.round(np.linspace(0.2, 4.2, 25), 4)), phase_t_end=40.0,
    kappa_a=list(np.round(np.arange(0.4, 1.6001, 0.1), 4)), kappa_phase_n=8,
    kappa_s0=list(np.round(np.linspace(0.2, 4.0, 12), 4)), kappa_t_end=40.0,
)
QUICK = dict(
    diagram_kappa_f=[0.85, 0.9, 1.0, 1.1, 1.15], diagram_kappa_a=[0.4, 0.8, 1.0, 1.2, 1.6],
    diagram_s0=[0.15, 0.4, 1.2, 2.4, 3.6], diagram_t_end=40.0,
    phase_n=8, phase_s0=list(np.round(np.linspace(0.2, 4.2, 13), 4)), phase_t_end=30.0,
    kappa_a=[0.5, 0.8, 1.2, 1.5], kappa_phase_n=4, kappa_s0=list(np.round(np.linspace(0.2, 4.0, 8), 4)),
    kappa_t_end=30.0,
)


def _pairs(kappa_f, kappa_a, phase, s0, t_end, a1=A1, f1=F1):
    """One ensemble of open pairs (leader amplitude ``a1`` cm, frequency ``f1`` Hz, (E,) arrays or scalars)."""
    import flonon_ti as fl

    e = len(s0)
    a1, f1 = np.broadcast_to(np.asarray(a1, float), (e,)), np.broadcast_to(np.asarray(f1, float), (e,))
    amplitude = np.stack([a1, a1 * np.asarray(kappa_a, float)], axis=1)
    frequency = np.stack([f1, f1 * np.asarray(kappa_f, float)], axis=1)
    phase = np.stack([np.zeros(e), np.asarray(phase, float)], axis=1)
    dt = 1.0 / (STEPS_PER_PERIOD * np.ceil(frequency.max()))   # divides the 1 s window
    return fl.simulate(n_flyers=2, geometry="open", **C.CGS, mass=C.mass_from_m_star(M_STAR),
                       amplitude=amplitude, frequency=frequency, phase=phase, spacing=np.asarray(s0, float)[:, None],
                       separation_spacing=SEPARATION_SPACING, t_end=t_end, dt=dt, save_every=None,
                       stats_every=WINDOW)


def run(path, quick=False):
    p = QUICK if quick else FULL
    kf, ka, s0 = (a.ravel() for a in np.meshgrid(np.asarray(p["diagram_kappa_f"], float),
                                                  np.asarray(p["diagram_kappa_a"], float),
                                                  np.asarray(p["diagram_s0"], float), indexing="ij"))
    diagram = _pairs(kf, ka, np.zeros_like(kf), s0, p["diagram_t_end"])

    phases = 2 * np.pi * np.arange(p["phase_n"]) / p["phase_n"]
    ph, ps0 = (a.ravel() for a in np.meshgrid(phases, np.asarray(p["phase_s0"], float), indexing="ij"))
    phase_res = _pairs(np.ones_like(ph), np.ones_like(ph), ph, ps0, p["phase_t_end"])

    kphases = 2 * np.pi * np.arange(p["kappa_phase_n"]) / p["kappa_phase_n"]
    kka, kph, ks0 = (a.ravel() for a in np.meshgrid(np.asarray(p["kappa_a"], float), kphases,
                                                     np.asarray(p["kappa_s0"], float), indexing="ij"))
    kappa_res = _pairs(np.ones_like(kka), kka, kph, ks0, p["kappa_t_end"])

    # Fig. 7 (a)-(c) at the caption's own kinematics, over the diagram's starts
    names = list(PANELS)
    pan, ps = (a.ravel() for a in np.meshgrid(np.arange(len(names)), np.asarray(p["diagram_s0"], float),
                                              indexing="ij"))
    spec = {k: np.array([PANELS[names[i]][k] for i in pan]) for k in ("a1", "f1", "kappa_f", "kappa_a")}
    panels_res = _pairs(spec["kappa_f"], spec["kappa_a"], np.zeros(pan.size), ps, p["diagram_t_end"],
                        a1=spec["a1"], f1=spec["f1"])

    params = dict(p, a1=A1, f1=F1, m_star=M_STAR, separation_spacing=SEPARATION_SPACING, window=WINDOW,
                  tail=TAIL, position_range=POSITION_RANGE, drift_limit=DRIFT_LIMIT, **C.CGS)
    with C.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params,
                       description="Leader-follower pairs with distinct kinematics: state diagram over "
                                   "(f2/f1, A2/A1), stable positions against the phase lag and kappa_A.") as f:
        for name, res, arrays in (
                ("diagram", diagram, dict(kappa_f=kf, kappa_a=ka, phase=np.zeros_like(kf), S0=s0)),
                ("phase", phase_res, dict(kappa_f=np.ones_like(ph), kappa_a=np.ones_like(ph), phase=ph, S0=ps0)),
                ("kappa", kappa_res, dict(kappa_f=np.ones_like(kka), kappa_a=kka, phase=kph, S0=ks0)),
                ("panels", panels_res, dict(kappa_f=spec["kappa_f"], kappa_a=spec["kappa_a"], phase=np.zeros(pan.size),
                                            S0=ps))):
            g = f.create_group(name)
            C.put_result(g.create_group("result"), res, trajectories=False,
                         description=f"open pairs ({name}); S stats of flyer 2 are the follower's spacing")
            C.put(g, "kappa_f", arrays["kappa_f"], "", "frequency ratio f2/f1", "formation")
            C.put(g, "kappa_a", arrays["kappa_a"], "", "amplitude ratio A2/A1", "formation")
            C.put(g, "phase", arrays["phase"], "rad", "follower phase lag phi", "formation")
            C.put(g, "S0", arrays["S0"], "leader wavelengths", "initial spacing", "formation")
        g = f["panels"]
        C.put(g, "panel", np.array(names)[pan], "", "Fig. 7 panel", "formation")
        C.put(g, "a1", spec["a1"], "cm", "leader amplitude", "formation")
        C.put(g, "f1", spec["f1"], "Hz", "leader frequency", "formation")


# ---- analysis (reads only the file) ----------------------------------------------

def classify_run(status, s_windows, t_windows):
    """Outcome of one run: collision, separation, position or cycle (see the module docstring)."""
    if status == "collision":
        return "collision"
    if status in ("separation", "stall", "diverged"):
        return "separation"
    tail = t_windows > t_windows[-1] - TAIL + 1e-9
    s = s_windows[tail]
    slope = np.polyfit(t_windows[tail], s, 1)[0]
    if abs(slope) * TAIL > DRIFT_LIMIT:
        return "separation" if slope > 0 else "collision"
    return "position" if np.ptp(s) < POSITION_RANGE else "cycle"


def classify_point(outcomes):
    """State of one (kappa_f, kappa_A) point from the outcomes of its runs."""
    outcomes = set(outcomes)
    if "position" in outcomes:
        return "stable position"
    if "cycle" in outcomes:
        return "stable cycle"
    if {"collision", "separation"} <= outcomes:
        return "unstable position"
    return "collision" if "collision" in outcomes else "separation"


def _load(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        for name in ("diagram", "phase", "kappa", "panels"):
            g = C.read_group(f[name])
            g["status"] = C.get(f[name]["result"], "status")
            g["S_windows"] = f[name]["result/stats/S_mean"][()][:, :, 1]
            g["t_windows"] = f[name]["result/stats/t"][()]
            g["outcome"] = np.array([classify_run(st, s, g["t_windows"])
                                     for st, s in zip(g["status"], g["S_windows"])])
            tail = g["t_windows"] > g["t_windows"][-1] - TAIL + 1e-9
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)   # NaN rows: runs that ended early
                g["S_final"] = np.nanmean(g["S_windows"][:, tail], axis=1)
            out[name] = g
        out["f_tau"] = F1 * C.TAU
    return out


def _diagram_points(g):
    pts = []
    for kf in np.unique(g["kappa_f"]):
        for ka in np.unique(g["kappa_a"]):
            sel = (g["kappa_f"] == kf) & (g["kappa_a"] == ka)
            pts.append((kf, ka, classify_point(g["outcome"][sel])))
    return pts


def _positions(g, keys):
    """Distinct stable positions per parameter tuple: list of (params..., S*)."""
    rows = []
    pos = g["outcome"] == "position"
    combos = np.unique(np.stack([g[k] for k in keys], axis=1), axis=0)
    for combo in combos:
        sel = pos & np.all(np.stack([g[k] for k in keys], axis=1) == combo, axis=1)
        idx = np.nonzero(sel)[0]
        for grp in C.cluster(g["S_final"][idx], 0.05):
            rows.append(tuple(combo) + (float(np.mean(g["S_final"][idx[grp]])),))
    return np.array(rows).reshape(-1, len(keys) + 1)


def _branches(x, s, jump=0.35):
    """Track points (x, s) into branches continuous in x; returns a branch label per point."""
    order = np.lexsort((s, x))
    label = np.full(len(x), -1)
    last = {}                      # branch -> (x, s) of its latest point
    xs = np.unique(x)
    n_branch = 0
    for i, xv in enumerate(xs):
        here = order[x[order] == xv]
        for k in here:
            prev = [b for b, (xb, sb) in last.items() if i > 0 and xb == xs[i - 1] and abs(s[k] - sb) < jump]
            if prev:
                b = min(prev, key=lambda b: abs(s[k] - last[b][1]))
            else:
                b, n_branch = n_branch, n_branch + 1
            label[k] = b
            last[b] = (xv, s[k])
    return label


def _common_slope(x, s, label, min_points=3):
    num = den = 0.0
    for b in np.unique(label):
        sel = label == b
        if sel.sum() < min_points:
            continue
        dx = x[sel] - x[sel].mean()
        num += np.sum(dx * (s[sel] - s[sel].mean()))
        den += np.sum(dx * dx)
    return num / den if den > 0 else float("nan")


def _nearest_theory(s, f_tau, phase, kappa_a, s_max=5.0):
    import flonon_ti as fl
    stable, unstable = fl.theory.equilibrium_spacings(f_tau, s_max, phase, kappa_a)
    if stable.size == 0:
        return float("nan"), float("nan")
    near = stable[np.argmin(np.abs(stable - s))]
    d_un = float(np.min(np.abs(unstable - s))) if unstable.size else float("inf")
    return float(near), d_un


def headline(h5_path):
    d = _load(h5_path)
    ft = d["f_tau"]
    pts = _diagram_points(d["diagram"])
    found = sorted({state for _, _, state in pts}, key=STATES.index)
    out = {"n_states_found": float(len(found))}
    for state in STATES:
        out[f"n_points_{state.replace(' ', '_')}"] = float(sum(1 for p in pts if p[2] == state))
    # kappa_f = 1 with kappa_A in [0.4, 1.6] should be stable positions (paper Sec. III.D).
    at_one = [p for p in pts if abs(p[0] - 1.0) < 1e-9]
    out["fraction_stable_at_equal_frequency"] = float(np.mean([p[2] == "stable position" for p in at_one]))
    # Fig. 7 (a)-(c): the outcomes over the starts at each caption's kinematics
    pg = d["panels"]
    for name in PANELS:
        sel = pg["panel"] == name
        for outcome in ("position", "cycle", "collision", "separation"):
            out[f"panel_{name}_fraction_{outcome}"] = float(np.mean(pg["outcome"][sel] == outcome))
        pos = sel & (pg["outcome"] == "position")
        out[f"panel_{name}_n_stable_positions"] = float(len(C.cluster(pg["S_final"][pos], 0.05)))
    # At the ends of that range the keep-up bound |kappa_A - 1| <= e^{-S/(f tau)} leaves only
    # spacings below -f tau ln|kappa_A - 1|: the largest stable spacing found there says which.
    g = d["diagram"]
    for ka in (min(g["kappa_a"]), max(g["kappa_a"])):
        sel = (np.abs(g["kappa_f"] - 1.0) < 1e-9) & (g["kappa_a"] == ka) & (g["outcome"] == "position")
        key = f"equal_frequency_largest_stable_spacing_kappa_a_{ka:g}".replace(".", "p")
        out[key] = float(np.max(g["S_final"][sel])) if sel.any() else float("nan")
        out[key + "_bound"] = float(-ft * np.log(abs(ka - 1.0))) if ka != 1.0 else float("inf")

    rows = _positions(d["phase"], ("phase",))
    rows = rows[rows[:, 1] <= PHASE_S_MAX]
    x, s = rows[:, 0] / (2 * np.pi), rows[:, 1]
    label = _branches(x, s)
    out["phase_slope"] = float(_common_slope(x, s, label))
    theory = np.array([_nearest_theory(sv, ft, ph, 1.0) for ph, sv in rows])
    out["phase_slope_theory"] = float(_common_slope(x, theory[:, 0], label))
    out["phase_max_dev_from_theory"] = float(np.nanmax(np.abs(s - theory[:, 0])))
    out["phase_min_dist_to_unstable"] = float(np.min(theory[:, 1]))
    out["phase_n_positions"] = float(len(s))
    # Deviation from the tau -> infinity lines j + 1/6 + phi/2pi.
    frac = (s - 1 / 6 - x) % 1.0
    out["phase_max_dev_from_j_plus_1_6"] = float(np.max(np.minimum(frac, 1 - frac)))

    rows = _positions(d["kappa"], ("kappa_a", "phase"))
    ka, ph, s = rows[:, 0], rows[:, 1], rows[:, 2]
    e = np.exp(-s / ft)
    outside = (ka < 1 - e) | (ka > 1 + e)
    out["kappa_points_outside_bounds"] = float(np.sum(outside))
    out["kappa_n_positions"] = float(len(s))
    theory = np.array([_nearest_theory(sv, ft, p_, k_) for k_, p_, sv in rows])
    out["kappa_max_dev_from_theory"] = float(np.nanmax(np.abs(s - theory[:, 0])))
    out["kappa_min_margin_to_bounds"] = float(np.min(np.minimum(ka - (1 - e), (1 + e) - ka)))
    return out


def plot(h5_path, png_path):
    import flonon_ti as fl

    d = _load(h5_path)
    ft = d["f_tau"]
    fig, ax = C.figure(2, 2, width=6.0, height=4.6)
    (a, b), (c, e) = ax

    # (a) phase diagram
    pts = _diagram_points(d["diagram"])
    for state in STATES:
        sel = [p for p in pts if p[2] == state]
        if sel:
            a.plot([p[0] for p in sel], [p[1] for p in sel], "o", ms=6, color=STATE_COLORS[state], label=state)
    kf_line = np.linspace(0.78, 1.22, 100)
    a.plot(kf_line, 1 / kf_line, "k--", lw=0.8, label=r"$A_2 f_2 = A_1 f_1$")
    a.axvline(1.0, color="k", ls="--", lw=0.6)
    a.axhline(1.0, color="k", ls="--", lw=0.6)
    a.set_xlabel(r"frequency ratio $f_2/f_1$")
    a.set_ylabel(r"amplitude ratio $A_2/A_1$")
    a.set_title(r"(a) states of the follower, $\phi = 0$")
    a.legend(fontsize=6, loc="upper left")

    # (b) representative time series, one per state
    g = d["diagram"]
    t = g["t_windows"]
    for state in STATES:
        match = [p for p in pts if p[2] == state]
        if not match:
            continue
        kf, ka, _ = match[len(match) // 2]
        sel = np.nonzero((g["kappa_f"] == kf) & (g["kappa_a"] == ka))[0]
        for k in sel[:3]:
            b.plot(t - WINDOW / 2, g["S_windows"][k], color=STATE_COLORS[state], lw=1.0,
                   label=f"{state} ({kf:g}, {ka:g})" if k == sel[0] else None)
    b.set_ylim(0, SEPARATION_SPACING)
    b.set_xlabel("time t [s]")
    b.set_ylabel(r"window-mean spacing $\langle S\rangle$ (1 s)")
    b.set_title(r"(b) examples: label ($f_2/f_1$, $A_2/A_1$)")
    b.legend(fontsize=6, loc="upper right")

    # (c) stable positions against phi
    g = d["phase"]
    rows = _positions(g, ("phase",))
    rows = rows[rows[:, 1] <= PHASE_S_MAX]
    x = g["phase"] / (2 * np.pi)
    final = g["S_final"]
    pos = g["outcome"] == "position"
    below = pos & (g["S0"] <= final)
    c.plot(g["S0"][below], x[below] - 0.012, "^", ms=3, color="r", alpha=0.6, label=r"$S_0 \leq \langle S^*\rangle$")
    c.plot(g["S0"][pos & ~below], x[pos & ~below] + 0.012, "v", ms=3, color="b", alpha=0.6,
           label=r"$S_0 > \langle S^*\rangle$")
    c.plot(rows[:, 1], rows[:, 0] / (2 * np.pi), "o", ms=7, color="sienna", alpha=0.8, label="stable $S^*$")
    phi_line = np.linspace(0, 1, 200)
    for j in range(-1, 6):
        c.plot(j + 1 / 6 + phi_line, phi_line, "k-", lw=0.8, label=r"$j + 1/6 + \phi/2\pi$" if j == 0 else None)
        c.plot(j - 1 / 6 + phi_line, phi_line, "k--", lw=0.8, label=r"$j - 1/6 + \phi/2\pi$" if j == 0 else None)
    c.set_xlim(0, 4.5)
    c.set_ylim(-0.05, 1.0)
    c.set_xlabel(r"spacing $S$")
    c.set_ylabel(r"phase lag $\phi / 2\pi$")
    c.set_title(r"(c) stable positions vs phase, $A_2 = A_1$, $f_2 = f_1$")
    c.legend(fontsize=6, loc="upper right")

    # (d) stable positions against kappa_A and phi
    g = d["kappa"]
    rows = _positions(g, ("kappa_a", "phase"))
    phases = np.unique(g["phase"])
    cmap = __import__("matplotlib").colormaps["copper"]
    s_line = np.linspace(0.05, 4.2, 800)
    for i, ph in enumerate(phases):
        col = cmap(i / max(1, len(phases) - 1) * 0.85)
        sel = rows[:, 1] == ph
        e.plot(rows[sel, 2], rows[sel, 0], "o", ms=5, color=col, label=rf"$\phi/2\pi$ = {ph / (2 * np.pi):.3g}")
        plus, _ = fl.theory.amplitude_ratio_at_equilibrium(s_line, ft, ph)
        stable = fl.theory.spring_constant(s_line, ft, ph, plus) > 0
        e.plot(np.where(stable, s_line, np.nan), plus, "-", lw=0.8, color=col)
    lo, hi = fl.theory.amplitude_ratio_bounds(s_line, ft)
    e.plot(s_line, lo, "k--", lw=0.8, label=r"$1 \pm e^{-S/(f\tau)}$")
    e.plot(s_line, hi, "k--", lw=0.8)
    e.set_ylim(0.2, 1.9)
    e.set_xlabel(r"spacing $S$")
    e.set_ylabel(r"amplitude ratio $\kappa_A = A_2/A_1$")
    e.set_title(r"(d) stable positions vs $\kappa_A$ (curves: Eq. kappaAsoln, stable part)")
    e.legend(fontsize=6, loc="upper right")
    C.save_figure(fig, png_path, f"Two flyers with distinct kinematics (paper Figs. 7-8): A1 = {A1:g} cm, "
                                 f"f1 = {F1:g} Hz, tau = 0.5 s, open")
