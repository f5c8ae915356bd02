"""A pair's push towards failure for ``fl.rare.gust_importance``: the gusts' linear response to its committor's direction.

Usage (from the repository root)::

    python benchmarks/bench_push.py [--intensity 0.075] [--formations 8000] [--seed 7]

Runs ``--formations`` unpushed pairs of ``experiments.rare_failure`` (its baseline, gust and dt)
to t = 20 and reads, every 0.1 period, each pair's bond (d = S - S*, v = dS/dt) and the gust held on
leader and follower (through ``fl.rare.resampling``'s ``importance`` hook, with tilt 0: no copies).
With y = c . (d, v, F_up, F_down), c the committor's direction (``rare_failure.COMMITTOR``), the
stationary state is nearly Gaussian, and the mean gust force at t - s on a path with y(t) = u is
u C(s) / Var y, C(s) = Cov(F(t - s), y(t)) (t >= 8, after the start's transient).  u = -c0 is
the committor's q = 1/2.  It fits peak exp(-(s - lead)^2 / (2 sigma^2)) to each flyer's mean
(lags -1 to 4 periods; scipy.optimize.curve_fit) and prints the fl.rare.Push.

Measured 2026-12-25 with the defaults (2-core machine): see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import curve_fit

from flonon_ti import rare


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intensity", type=float, default=0.075)
    ap.add_argument("--formations", type=int, default=8000)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    from flonon_ti.experiments import rare_failure as R
    c = R.COMMITTOR
    direction = np.array([c["d"], c["v"], c["up"], c["down"]])
    every, t_end, first = 0.1, 20.0, 80                 # checks every 0.1 period; t >= 8 for the statistics
    records = []

    def record(departure, rate, force_up, force_down):
        records.append(np.stack([departure[:, 0], rate[:, 0], force_up[:, 0], force_down[:, 0]], axis=1))
        return np.zeros_like(departure)

    started = time.perf_counter()
    rare.resampling(t_end=t_end, n=args.formations // 2, groups=2, tilt=0.0, every=every, importance=record,
                    seed=args.seed, **R.physical(2, args.intensity, R.FULL["dt"]))
    x = np.stack(records)                                # (checks, formations, 4)
    y = x @ direction
    y -= y.mean(axis=1, keepdims=True)
    forces = x[:, :, 2:] - x[:, :, 2:].mean(axis=1, keepdims=True)
    var = np.mean(y[first:] ** 2)
    u = -c["c0"]
    lags = np.arange(-10, 41)                           # checks of 0.1 period: s from -1 to 4
    mean = np.array([[_lagged(forces[:, :, f], y, first, s) for f in range(2)] for s in lags]) * u / var
    print(f"{x.shape[1]} pairs, {time.perf_counter() - started:.1f} s; sd of y {np.sqrt(var):.3f}, u = {u}")
    s = lags * every
    fits = []
    for f, name in enumerate(("leader", "follower")):
        top = int(np.argmax(np.abs(mean[:, f])))

        def bump(t, a, t0, w):
            return a * np.exp(-(t - t0) ** 2 / (2 * w * w))

        (a, t0, w), _ = curve_fit(bump, s, mean[:, f], p0=(mean[top, f], s[top], 0.5))
        fits.append((a, t0, abs(w)))
        print(f"{name}: " + " ".join(f"{v:+.3f}" for v in mean[::5, f]) + f"   fit peak {a:+.3f} lead {t0:.2f} sigma {abs(w):.2f}")
    print("push = fl.rare.Push((1, 2), peak=({:.3f}, {:.3f}), lead=({:.2f}, {:.2f}), sigma=({:.2f}, {:.2f}))".format(
        fits[0][0], fits[1][0], fits[0][1], fits[1][1], fits[0][2], fits[1][2]))


def _lagged(force, y, first, s):
    """Mean of F(t - s) y(t) over t >= first (in checks), both centred."""
    end = y.shape[0] - max(0, -s)
    return np.mean(force[first - s:end - s] * y[first:end])


if __name__ == "__main__":
    main()
