"""Demonstration: a flonon growing down an open formation of six flyers.

Parameter block: the paper's Sec. V baseline (M* = 0.16, Re_f = 1500,
A* = 0.375, infinite tau), flyers started at the lattice spacing 1 + 1/6 at
the leader's U*, with a small kick on the leader after 20 periods.  The run
writes DIR/demo.h5 (the full result) and DIR/demo.png (read back from the
file): spacings S_n(t), and their amplitude growing down the group.

    python -m flonon_ti.experiments.demo --out out
"""

import argparse
import os

import numpy as np

N_FLYERS = 6
T_END = 80.0          # leader periods
DT = 0.01
KICK = dict(magnitude=-0.02, t0=20.0, duration=0.5, sigma=0.1)  # F0 x period, backward


def run(path):
    import flonon_ti as fl
    res = fl.simulate(n_flyers=N_FLYERS, t_end=T_END, dt=DT, save_every=0.05, stats_every=1.0, spacing=7 / 6,
                      m_star=0.16, re_f=1500.0, a_star=0.375, on_collision="truncate",
                      forcing=(fl.Impulse(1, **KICK),), progress=True)
    res.to_hdf5(path)
    return res


def plot(h5_path, png_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import flonon_ti as fl
    res = fl.load(h5_path)
    s = res.stats["S_mean"][0]       # period-averaged spacings, (windows, N)
    t = res.t_stats - 0.5
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2.2, 1]})
    for n in range(1, res.n_flyers):
        ax.plot(t, s[:, n], lw=1.2, label=f"$S_{n + 1}$")
    ax.axhline(7 / 6, color="k", ls="--", lw=0.8, label="$1+1/6$ (theory)")
    ax.axvline(KICK["t0"], color="grey", ls=":", lw=0.8)
    ax.set_xlabel("time $t f$ (leader periods)")
    ax.set_ylabel(r"period-averaged spacing $\langle S_n \rangle$")
    ax.set_title("kick on the leader at $t f = 20$")
    ax.legend(fontsize=8, ncol=2)
    late = t > KICK["t0"]
    amp = np.nanstd(s[late], axis=0)[1:]
    bx.semilogy(np.arange(2, res.n_flyers + 1), amp, "o-")
    bx.set_xlabel("flyer $n$")
    bx.set_ylabel(r"std of $\langle S_n \rangle$ after the kick")
    bx.set_title(f"status: {res.status[0]}, {res.n_alive[0]} flyers left")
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
