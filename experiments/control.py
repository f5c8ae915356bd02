"""Beyond the paper: a feedback controller that stops flonons (its closing question).

The controller (:class:`flonon_ti.controllers.GapDamper`)
    Every follower senses its gap to the flyer ahead and the gap's mean rate
    over the last flapping period, ``reaction_delay`` old, and raises its
    heave amplitude when the gap opens (lowers it when it closes):
    ``A_n = 1 + k_v <dg/dt> / lambda``.  ``k_v`` tops the drag's damping up to
    a total damping ratio of 0.42 at the bond's natural frequency (both from
    ``fl.theory``): the peak transfer gain of a bond, 3.0 passive at M* = 0.16
    and A* = 0.25, drops to 1.3 in the oscillator model (``fl.theory.gain_peak``).  The
    leader flaps as prescribed.  Gains are per formation (``control=``), so a
    whole map is one compiled kernel.

What runs
    *Map (Fig. 13 grid).*  The ``nmax`` grid (M* x Re_f at A* = 0.25), a
    truncate-mode chain of ``CHAIN`` flyers per point, passive and controlled
    (reaction delay ``MAP_REACTION`` flaps).  N_max is ``n_alive`` at the end;
    the failure percentage of size N is the share of grid points whose
    N-flyer formation did not survive (one-way coupling: that is
    ``n_max < N``).
    *Reaction time.*  Chains of ``REACTION_CHAIN`` at Re_f = 1500, A* = 0.25
    for a ladder of M* and reaction delays: the longest delay at which the
    chain stays whole, against the bond period ``1 / f_R`` and the passive
    chain's first failure time (the paper's instability times, 2-20 flaps).
    *Target.*  ``BIG`` flyers at the paper's baseline (M* = 0.16, Re_f = 1500,
    A* = 0.375) for 200 flaps, passive (breaks at N_max = 7) and controlled.

Parameter choices
    Damping ratio 0.42: 0.3-0.4 keep 32-flyer chains at A* = 0.25 whole for
    400 periods from M* = 0.16 up, but the 128 flyers of the baseline (A* =
    0.375) need 0.40-0.45 (0.35 keeps 57-61, 0.5 keeps 26-62); 0.5 and more
    destabilise the light flyers, whose bond period is only ~2 flaps and whose
    sensed rate lags by half a flap.  The good range is narrow.
    Sensing window one period (half a period leaves a flap-rate ripple in the
    sensed rate that the light flyers amplify).  ``MAP_REACTION = 0.1`` flap: a
    quick reaction, within what the reaction study allows at every M* >= 0.1.
    Separation at S > 3 (the controller may hold the chain at a stretched
    spacing for a while; 3 is past every stable lattice site it visits).
    dt = 0.01 periods (AB4).

    python -m flonon_ti.experiments.control  (or: flonon reproduce control -o out)
"""

from __future__ import annotations

import math

import numpy as np

from . import _large_common as L
from .nmax import FULL as NMAX_FULL, QUICK as NMAX_QUICK, A_STAR

NAME = "control"
FIGURE = "beyond the paper (Sec. VI)"

# ---- parameter block -------------------------------------------------------------
CHAIN = 32
DAMPING_RATIO = 0.42
WINDOW = 1.0
MAP_REACTION = 0.1
SEPARATION = 3.0
DT = 0.01
SIZES = (5, 10, 16, 32)
REACTION = dict(m_star=np.array([0.1, 0.16, 0.5, 2.0, 8.0, 32.0]),
                delays=np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0]),
                re_f=1500.0, t_end=200.0)
REACTION_CHAIN = 30
BIG = dict(n_flyers=128, m_star=0.16, re_f=1500.0, a_star=0.375, t_end=200.0, reaction_delay=0.1,
           save_every=0.5)
FULL = dict(map=NMAX_FULL, reaction=REACTION, big=BIG)
QUICK = dict(map=dict(NMAX_QUICK, t_end=150.0),
             reaction=dict(REACTION, m_star=np.array([0.16, 8.0]), delays=np.array([0.0, 0.1, 0.3, 1.0, 3.0]),
                           t_end=100.0),
             big=dict(BIG, n_flyers=100, t_end=100.0, save_every=1.0))
EVENTS = dict(separation_spacing=SEPARATION, stall_speed=-math.inf)


def _controller():
    from flonon_ti.controllers import GapDamper
    return GapDamper(sensing_window=WINDOW)


def _control(m_star, re_f, a_star):
    from flonon_ti.controllers import GapDamper
    return GapDamper.control_for(m_star, re_f, a_star, damping_ratio=DAMPING_RATIO, spacing=L.LATTICE)


def _map(p, physics):
    mm, rr = np.meshgrid(p["m_star"], p["re_f"], indexing="ij")
    m, r = mm.ravel(), rr.ravel()
    common = dict(t_end=p["t_end"], dt=DT, n_flyers=CHAIN)
    passive = L.nmax_runs(m, r, A_STAR, **common)
    controlled = L.nmax_runs(m, r, A_STAR, physics=physics, control=_control(m, r, A_STAR),
                             reaction_delay=MAP_REACTION, **common)
    return mm.shape, passive, controlled


def _reaction(p, physics):
    import flonon_ti as fl

    mm, dd = np.meshgrid(p["m_star"], p["delays"], indexing="ij")
    common = dict(n_flyers=REACTION_CHAIN, t_end=p["t_end"], dt=DT, save_every=None, re_f=p["re_f"],
                  a_star=A_STAR, spacing=L.LATTICE, on_collision="truncate", **EVENTS)
    ctl = fl.simulate(m_star=mm.ravel(), physics=physics, control=_control(mm.ravel(), p["re_f"], A_STAR),
                      reaction_delay=dd.ravel(), **common)
    passive = fl.simulate(m_star=p["m_star"], **common)
    bond_period = 1.0 / np.asarray(fl.theory.resonant_frequency_dimensionless(
        p["m_star"], p["re_f"], A_STAR, L.LATTICE, np.inf), float)
    return dict(n_alive=ctl.n_alive.reshape(mm.shape), passive_n_alive=passive.n_alive,
                passive_event_time=passive.event_time, bond_period=bond_period)


def _max_delay(n_alive, delays, chain):
    """Longest delay up to which every delay kept the chain whole (NaN: not even zero)."""
    whole = n_alive >= chain
    if not whole[0]:
        return float("nan")
    broken = np.flatnonzero(~whole)
    return float(delays[broken[0] - 1] if broken.size else delays[-1])


def _big(b, physics):
    import flonon_ti as fl

    common = dict(n_flyers=b["n_flyers"], t_end=b["t_end"], dt=DT, save_every=b["save_every"],
                  m_star=b["m_star"], re_f=b["re_f"], a_star=b["a_star"], spacing=L.LATTICE,
                  on_collision="truncate", **EVENTS)
    passive = fl.simulate(**common)
    controlled = fl.simulate(physics=physics, control=_control(b["m_star"], b["re_f"], b["a_star"]),
                             reaction_delay=b["reaction_delay"], **common)
    return passive, controlled


def run(path, quick=False):
    import flonon_ti as fl

    p = QUICK if quick else FULL
    physics = _controller()
    clock = L.Stopwatch()
    shape, passive, controlled = _map(p["map"], physics)
    reaction = _reaction(p["reaction"], physics)
    big_passive, big_ctl = _big(p["big"], physics)
    runtime = clock.elapsed

    params = dict(chain=CHAIN, damping_ratio=DAMPING_RATIO, sensing_window=WINDOW, map_reaction_delay=MAP_REACTION,
                  dt=DT, a_star=A_STAR, spacing=L.LATTICE, separation_spacing=SEPARATION, sizes=SIZES,
                  map=p["map"], reaction=p["reaction"], reaction_chain=REACTION_CHAIN, big=p["big"],
                  controller="flonon_ti.controllers.GapDamper", geometry="open", tau="inf")
    with L.output_file(path, experiment=NAME, figure=FIGURE, quick=quick, parameters=params, runtime_s=runtime,
                       description="N_max and failure with and without a gap-damping amplitude controller; "
                                   "the longest reaction delay it tolerates; a 100+ flyer formation.") as f:
        g = f.create_group("map")
        L.put(g, "m_star", p["map"]["m_star"], "", "dimensionless mass M*", "m_star")
        L.put(g, "re_f", p["map"]["re_f"], "", "flapping Reynolds number Re_f", "re_f")
        for name, out in (("passive", passive), ("controlled", controlled)):
            sub = g.create_group(name)
            L.put(sub, "n_max", out["n_max"].reshape(shape), "flyers", "cohesive size at t_end", "m_star, re_f")
            L.put(sub, "first_event_time", out["event_time"].reshape(shape), "periods", "first failure",
                  "m_star, re_f")
        r = f.create_group("reaction")
        L.put(r, "m_star", p["reaction"]["m_star"], "", "M* (Re_f = 1500, A* = 0.25)", "m_star")
        L.put(r, "delay", p["reaction"]["delays"], "periods", "reaction delay", "delay")
        L.put(r, "n_alive", reaction["n_alive"], "flyers", "controlled chain size at t_end", "m_star, delay")
        L.put(r, "passive_n_alive", reaction["passive_n_alive"], "flyers", "passive chain size at t_end", "m_star")
        L.put(r, "passive_event_time", reaction["passive_event_time"], "periods",
              "first failure of the passive chain", "m_star")
        L.put(r, "bond_period", reaction["bond_period"], "periods", "1 / f_R (fl.theory)", "m_star")
        L.put(r, "max_delay", np.array([_max_delay(n, p["reaction"]["delays"], REACTION_CHAIN)
                                        for n in reaction["n_alive"]]), "periods",
              "longest reaction delay keeping the chain whole", "m_star")
        for name, res in (("passive", big_passive), ("controlled", big_ctl)):
            sub = f.create_group(f"big/{name}")
            L.put(sub, "t", res.t, "periods", "save times", "save")
            L.put(sub, "X", res.X[0], "A", "positions (NaN once dropped)", "save, flyer")
            L.put(sub, "U", res.U[0], "A f", "speeds (NaN once dropped)", "save, flyer")
            sub.attrs["n_alive"] = int(res.n_alive[0])
            sub.attrs["status"] = str(res.status[0])
            sub.attrs["event_time"] = float(res.event_time[0])
        f["big"].attrs["u_star"] = float(fl.theory.equilibrium_speed_dimensionless(p["big"]["re_f"]))


def headline(h5_path):
    import h5py

    with h5py.File(h5_path, "r") as f:
        passive, ctl = f["map/passive/n_max"][()], f["map/controlled/n_max"][()]
        m = f["map/m_star"][()]
        r_m, max_delay = f["reaction/m_star"][()], f["reaction/max_delay"][()]
        period = f["reaction/bond_period"][()]
        fail_time = f["reaction/passive_event_time"][()]
        big_p, big_c = dict(f["big/passive"].attrs), dict(f["big/controlled"].attrs)
        n_big = f["big/controlled/X"].shape[1]
    base = int(np.argmin(np.abs(r_m - 0.16)))
    out = dict(
        nmax_passive=int(passive.max()), nmax_passive_min=int(passive.min()),
        nmax_controlled=int(np.median(ctl)), nmax_controlled_min=int(ctl.min()),
        nmax_controlled_max=int(ctl.max()), chain=CHAIN,
        controlled_whole_fraction=float(np.mean(ctl >= CHAIN)),
        controlled_whole_fraction_m_above_0p1=float(np.mean(ctl[m >= 0.1] >= CHAIN)),
        max_reaction_delay_flaps=float(max_delay[base]),
        max_reaction_delay_bond_periods=float(max_delay[base] / period[base]),
        passive_first_failure_flaps=float(fail_time[base]),
        big_flyers=int(n_big), big_passive_n_alive=int(big_p["n_alive"]), big_controlled_n_alive=int(big_c["n_alive"]),
    )
    for n in SIZES:
        out[f"failure_percent_passive_n{n}"] = float(100.0 * np.mean(passive < n))
        out[f"failure_percent_controlled_n{n}"] = float(100.0 * np.mean(ctl < n))
    for mi, d, per in zip(r_m, max_delay, period):
        key = f"{mi:g}".replace(".", "p")
        out[f"max_reaction_delay_flaps_m{key}"] = float(d)
        out[f"bond_period_flaps_m{key}"] = float(per)
    return out


def plot(h5_path, png_path):
    import h5py
    from .nmax import nmax_panel

    with h5py.File(h5_path, "r") as f:
        m, r = f["map/m_star"][()], f["map/re_f"][()]
        maps = {k: f[f"map/{k}/n_max"][()] for k in ("passive", "controlled")}
        rm, delay = f["reaction/m_star"][()], f["reaction/delay"][()]
        n_alive, period = f["reaction/n_alive"][()], f["reaction/bond_period"][()]
        big = {k: (f[f"big/{k}/t"][()], f[f"big/{k}/X"][()], dict(f[f"big/{k}"].attrs)) for k in ("passive", "controlled")}
        u_star = f["big"].attrs["u_star"]

    fig, axes = L.figure(3, 2, width=5.0, height=3.9)
    for ax, (name, nm) in zip(axes[0, :2], maps.items()):
        nmax_panel(fig, ax, m, r, nm, CHAIN, f"({'a' if name == 'passive' else 'b'}) $N_{{max}}$ {name}"
                   + ("" if name == "passive" else f", reaction {MAP_REACTION:g} flap"), fontsize=5)

    ax = axes[0, 2]
    for i, mi in enumerate(rm):
        x = np.where(delay > 0, delay, delay[delay > 0].min() / 2 if (delay > 0).any() else 1e-2)
        ax.plot(x, n_alive[i], "o-", ms=3, label=f"M* = {mi:g} (bond period {period[i]:.1f})")
    ax.set_xscale("log")
    ax.axvspan(2.0, 20.0, color="grey", alpha=0.15, label="paper's instability times")
    ax.set_xlabel("reaction delay (flaps; leftmost point: 0)")
    ax.set_ylabel(f"flyers left of {REACTION_CHAIN}")
    ax.set_title("(c) how quick the reaction must be", fontsize=10)
    ax.legend(fontsize=6)

    ax = axes[1, 0]
    sizes = np.arange(1, CHAIN + 1)
    for name, nm in maps.items():
        ax.plot(sizes, [100.0 * np.mean(nm < n) for n in sizes], "o-", ms=3, label=name)
    ax.set_xlabel("formation size N")
    ax.set_ylabel("failure (% of grid points)")
    ax.set_title("(d) failure percentage over the Fig. 13 grid", fontsize=10)
    ax.legend(fontsize=7)

    for ax, name in zip(axes[1, 1:], ("passive", "controlled")):
        t, X, attrs = big[name]
        gaps = (X[:, :-1] - X[:, 1:]) / u_star
        kept = max(int(attrs["n_alive"]) - 1, 1)      # bonds of the flyers still there at the end
        show = np.unique(np.linspace(0, kept - 1, min(8, kept)).astype(int))
        for k in show:
            ax.plot(t, gaps[:, k], lw=0.8, label=f"bond {k + 1}-{k + 2}")
        ax.set_xlabel("t (periods)")
        ax.set_ylabel("spacing $g_n f / U^*$")
        ax.set_ylim(0, 3)
        ax.set_title(f"({'e' if name == 'passive' else 'f'}) {X.shape[1]} flyers, {name}: "
                     f"{attrs['n_alive']} left", fontsize=10)
        ax.legend(fontsize=6, ncol=2)
    L.save_figure(fig, png_path, title="Feedback control of flonons (amplitude damping of the gap)")


if __name__ == "__main__":
    L.script_main(NAME)
