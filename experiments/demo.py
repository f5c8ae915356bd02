"""Demonstration: a flonon growing down an open formation of six flyers.

A flonon is the paper's name (after the phonon of a crystal) for a
longitudinal wave that the flow carries down a formation: each flyer meets
its upstream neighbour's wake, so a disturbance of one bond is passed, and
amplified, to the bonds behind it.

Parameter block: the paper's Sec. V baseline (M* = 0.16, Re_f = 1500,
A* = 0.375, infinite tau), flyers started at the lattice spacing 1 + 1/6 at
the leader's U*, with a small kick on the leader after 20 periods.  The run
writes DIR/demo.h5 (the full result) and DIR/demo.png (read back from the
file): the kick's response of the spacings S_n(t), measured against an
unkicked twin in the same ensemble, and its amplitude growing down the group.

The bond oscillates with a period of about 2.1 flaps, so the spacings are
shown as a running mean over one flap of the saved trajectory (sampled every
0.05 flap); means over fixed one-flap windows would sample that oscillation
only twice a cycle and alias it into a zigzag.

    python -m flonon_ti.experiments.demo --out out
"""

import argparse
import os

import numpy as np

N_FLYERS = 6
T_END = 80.0          # leader periods
DT = 0.01
KICK = dict(magnitude=-0.02, t0=20.0, duration=0.5, sigma=0.1)  # F0 x period, backward
SAVE_EVERY = 0.05     # leader periods: 40 samples a bond oscillation
MEAN_OVER = 1.0       # leader periods: the running mean removes the flapping ripple


def running_mean(t, x, width=MEAN_OVER):
    """Centred running mean of ``x`` (nt, ...) over ``width`` in the units of ``t`` (nt,).

    The ends, where the window is incomplete, are NaN; so is any window with a NaN.
    """
    w = int(round(width / (t[1] - t[0])))
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), x], axis=0), axis=0)
    out = np.full(x.shape, np.nan)
    out[w // 2:w // 2 + x.shape[0] - w + 1] = (c[w:] - c[:-w]) / w
    return out


def run(path):
    import flonon_ti as fl
    # Formation 0 is kicked, formation 1 is its unkicked twin: their difference
    # is the kick's response alone, free of the start-up transient (the steady
    # past is not the flapping lattice, so every chain rings for ~20 periods).
    magnitude = np.array([KICK["magnitude"], 0.0])
    kick = fl.Impulse(1, magnitude, KICK["t0"], KICK["duration"], KICK["sigma"])
    res = fl.simulate(n_flyers=N_FLYERS, t_end=T_END, dt=DT, save_every=SAVE_EVERY, spacing=7 / 6,
                      m_star=0.16, re_f=1500.0, a_star=0.375, on_collision="truncate",
                      forcing=(kick,), progress=True)
    res.to_hdf5(path)
    return res


def plot(h5_path, png_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import flonon_ti as fl
    res = fl.load(h5_path)
    t = res.t
    # kicked minus unkicked twin, bonds 2..N (flyer 1, the leader, has none)
    response = running_mean(t, res.spacing[0][:, 1:] - res.spacing[1][:, 1:])
    flyers = np.arange(2, res.n_flyers + 1)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.4), gridspec_kw={"width_ratios": [2.2, 1]})
    ax.axvspan(0.0, KICK["t0"], color="0.92", lw=0)
    ax.text(1.0, 0.95, "start-up transient\n(both runs alike)", transform=ax.get_xaxis_transform(),
            va="top", fontsize=8, color="0.35")
    for j, n in enumerate(flyers):
        ax.plot(t, response[:, j], lw=1.2, label=f"$S_{n}$")
    ax.axvline(KICK["t0"], color="grey", ls=":", lw=0.8)
    ax.set_xlabel("time $t f$ (leader periods)")
    ax.set_ylabel(r"$\Delta S_n$, kicked $-$ unkicked, mean over one flap ($U/f$)")
    ax.set_title(f"backward kick of {-KICK['magnitude']:g} $F_0$ periods on the leader at $t f$ = {KICK['t0']:g}",
                 fontsize=10)
    ax.legend(fontsize=8, ncol=2, title="bond", title_fontsize=8)
    late = (t > KICK["t0"]) & np.isfinite(response).all(axis=1)
    amp = np.max(np.abs(response[late]), axis=0)
    bx.semilogy(flyers, amp, "o-")
    growth = np.exp(np.polyfit(flyers, np.log(amp), 1)[0])
    bx.set_xlabel("flyer $n$")
    bx.set_ylabel(r"max $|\Delta S_n|$ after the kick ($U/f$)")
    bx.set_title(f"x{growth:.2f} per flyer; status {res.status[0]}", fontsize=10)
    fig.suptitle("A flonon: a longitudinal wave carried by the flow down a formation of six flyers "
                 "(running mean over one flap)", fontsize=11)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output folder (default: out)")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    h5 = os.path.join(args.out, "demo.h5")
    run(h5)
    png = os.path.join(args.out, "demo.png")
    plot(h5, png)
    print(f"wrote {h5} and {png}")


if __name__ == "__main__":
    main()
