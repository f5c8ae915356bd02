"""Which states of a gusted pair go on to fail: the committor, measured, and the importance function fitted to it.

Usage (from the repository root)::

    python benchmarks/bench_committor.py [--intensity 0.14] [--formations 40000] [--states 800]
        [--copies 100] [--within 3.0] [--amplitude 0.4] [--tilt 0]

Runs ``--formations`` pairs of ``experiments.rare_failure`` (its baseline, gust and dt) to
t = 10 with their states kept (with ``--tilt``, resampled every 0.1 period towards failure on
the way), takes the first ``--states`` that are still flying, compressed
(S < S*) and of bond amplitude above ``--amplitude`` (``fl.rare.resampling``'s default A),
and continues each ``--copies`` times with fresh streams for ``--within`` periods.  The fraction
of a state's copies that fail is its committor q.  Prints how the states of high q differ from
the others, then the logistic fit logit q = c0 + c_d d + c_v v + c_up F_up + c_down F_down
(d = S - S*, v = dS/dt, the held gust forces on leader and follower), by maximum likelihood,
with the fit's log-likelihood beside those of fits on fewer of the four.

Measured 2026-12-25 with the defaults (2-core machine, 44 s): 800 states, 208 with q > 0.02.
They differ from the others most in direction: d -0.54 against -0.40, v -0.28 against +0.01,
F_down +0.12 against 0.00 (A 0.67 against 0.49: some are past the barrier).  Fit: c0 -6.71,
c_d -6.85, c_v -5.48, c_up +0.52, c_down +8.37 (negative log-likelihood 15,553; on d and v alone
18,371).  ``experiments.rare_failure`` takes A = (c_d d + c_v v + c_up F_up + c_down F_down) / -c0,
1 where q = 1/2, for its pairs, with the coefficients of an earlier draw of the same fit (other
seeds): -6.74, -6.89, -5.32, +0.37, +8.50.  A probe of 197 states at 0.10 F0 with A > 0.45 (200
copies, 4 periods): the 9 with q > 0.02 had A 0.506 against 0.501, d -0.41 against -0.20, v -0.30
against -0.01, F_down - F_up -0.41 against -0.06: the amplitude alone did not tell them apart.
``--intensity 0.075 --formations 10000 --tilt 17`` (29 s): 448 states, 18 with q > 0.02; fit c0
-40.40, c_d -60.12, c_v -16.82, c_up +4.68, c_down +26.90 (over -c0: -1.49, -0.42, +0.12, +0.67).
With ``--tilt 20`` the population is past the barrier by t = 10 (42 states, mean q 0.98).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize

import flonon_ti as fl


def fit(features, failed, copies):
    """Maximum-likelihood logistic coefficients (intercept first) and the negative log-likelihood."""
    design = np.column_stack([np.ones(len(failed)), features])

    def nll(b):
        eta = design @ b
        return -np.sum(failed * eta - copies * np.logaddexp(0.0, eta))

    out = minimize(nll, np.zeros(design.shape[1]), method="BFGS")
    return out.x, out.fun


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--intensity", type=float, default=0.14)
    parser.add_argument("--formations", type=int, default=40_000)
    parser.add_argument("--states", type=int, default=800)
    parser.add_argument("--copies", type=int, default=100)
    parser.add_argument("--within", type=float, default=3.0)
    parser.add_argument("--amplitude", type=float, default=0.4)
    parser.add_argument("--tilt", type=float, default=0.0,
                        help="> 0: the states from a population tilted towards failure (for weak gusts)")
    args = parser.parse_args(argv)
    fl.init("cpu")
    from flonon_ti import rare
    from flonon_ti.experiments import rare_failure as R

    started = time.perf_counter()
    run = dict(save_every=None, **R.physical(2, args.intensity, 0.02))
    kept = dict(run, keep_state=True, stop_at_score=np.inf)

    def bonds_of(state):
        return rare._bonds(state.arrays["state"], state.arrays["gusts"].reshape(args.formations, 2, -1),
                           state.problem["form"], state.problem["flyer"], state.arrays["score"][:, 2])

    res = fl.simulate(t_end=0.1 if args.tilt else 10.0, seed=np.arange(args.formations), **kept)
    if args.tilt:
        # A weak gust's plain runs seldom come near the barrier: resample the whole ensemble every 0.1
        # period by exp(tilt x the growth of rare_failure.compression), with fresh streams, up to t = 10.
        rng = np.random.default_rng(1)
        then = np.zeros(args.formations)
        for step in range(2, 101):
            value = np.clip(R.compression(*bonds_of(res.state)).max(axis=1), 0.0, 1.0)
            alive = (res.status == "ok") | (res.status == "stopped")
            w = np.where(alive, np.exp(args.tilt * (value - then)), 0.0)
            pick = rng.choice(args.formations, args.formations, p=w / w.sum())
            start = res.state[pick].reseed(rng.integers(0, 2**62, args.formations).astype(np.uint64))
            then = value[pick]
            res = fl.simulate(t_end=step / 10, start=start, **kept)
    state = res.state
    form, stable = state.problem["form"], state.arrays["score"][:, 2]
    bonds = bonds_of(state)
    d, v, up, down = (b[:, 0] for b in bonds)
    amplitude = rare._amplitude(bonds, form, stable, None)
    picked = np.flatnonzero((res.status == "stopped") | (res.status == "ok"))
    picked = picked[(amplitude[picked] > args.amplitude) & (d[picked] < 0)][:args.states]
    copies = state[np.repeat(picked, args.copies)].reseed(np.arange(picked.size * args.copies) + 10**7)
    later = fl.simulate(t_end=10.0 + args.within, start=copies, **run)
    failed = later.failed.reshape(picked.size, args.copies).sum(axis=1)
    q = failed / args.copies
    high = q > 0.02
    print(f"{picked.size} states at {args.intensity} F0 (A > {args.amplitude}, S < S*), {args.copies} copies each "
          f"over {args.within} periods: {int(high.sum())} with q > 0.02, mean q {q.mean():.3f}")
    for name, values in (("A", amplitude), ("d", d), ("v", v), ("F_up", up), ("F_down", down)):
        values = values[picked]
        print(f"  {name:6s} q > 0.02: {values[high].mean():+.3f} (sd {values[high].std():.3f});  "
              f"others: {values[~high].mean():+.3f} (sd {values[~high].std():.3f})")
    for names, columns in ((("d", "v"), (d, v)), (("d", "v", "F_up", "F_down"), (d, v, up, down))):
        coef, nll = fit(np.column_stack([c[picked] for c in columns]), failed, args.copies)
        shown = ", ".join(f"c_{k} {c:+.2f}" for k, c in zip(names, coef[1:]))
        print(f"  logit q on {', '.join(names)}: c0 {coef[0]:+.2f}, {shown}; negative log-likelihood {nll:,.0f}")
    print(f"{time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
