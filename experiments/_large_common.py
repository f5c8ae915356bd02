"""Shared pieces of the large-formation experiments (paper Sec. V, Figs. 13-15, and beyond).

Everything here is dimensionless (paper Sec. II.C): time in leader periods
(flaps), lengths in the leader's amplitude ``A``, speeds in ``A f``, forces in
``F0 = rho C_T c s (pi A f)^2 / 2`` and impulses in ``F0`` x periods.  Open
geometry and ``tau = inf`` throughout, as in the paper's Sec. V.

Protocols
    *Maximal cohesive size.*  A chain of ``CHAIN`` identical flyers starts on
    the lattice ``S0 = 1 + 1/6`` at the leader's ``U*`` and runs with
    ``on_collision="truncate"``: each collision or separation drops the failing
    flyer and all behind it.  Because the wake coupling is one-way, the first
    ``k`` flyers do not know about the ones behind, so ``n_alive`` at the end is
    the largest cohesive group ``N_max`` -- one run instead of one per ``N``.
    The same argument gives, for any perturbed chain, "a group of ``N`` fails"
    iff one of its first ``N`` flyers was dropped by a physical failure
    (``Result.flyer_failed``; :func:`group_outcomes`), i.e. ``n_alive < N``; a
    formation that ends "diverged" or "history_exceeded" (``Result.invalid``)
    has no outcome and is left out of every fraction, whose sample count is
    stored beside it (:func:`failure_fraction`, Wilson intervals from
    ``flonon_ti.stats``).

    *Separation.*  ``separation_spacing = 2``: past the unstable spacing
    ``1 + 5/6`` a follower falls back to the next lattice site ``2 + 1/6``; the
    threshold 2 lies between the two.  The package's rule (README, Events)
    counts a bond as broken only when its physical spacing (upstream
    wavelength from the upstream flyer's period-mean speed) stays beyond 2
    for one bond period (the default ``separation_dwell``): a bond that is
    stretched by a kick and recovers is not a failure.  The threshold also
    keeps the wake buffers short (memory of ~2 periods).

    *Stall.*  ``stall_speed = -inf``: a hard backward kick may stop the leader
    for a moment; that is not by itself a failure of the formation (the
    follower's collision, if any, is).

Files
    :func:`output_file` writes the experiment's HDF5 atomically; root attributes
    carry the package, version, creation time, experiment, figure, size, units,
    the parameter block (JSON) and the wall time of the simulations, in the
    layout of every experiment file (``_common.output_file``): CF ``units``
    and ``long_name`` on every dataset, axes named by dimension scales.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from . import _common
from ._common import get, put  # noqa: F401  (one reader and one writer of annotated datasets)

__all__ = [
    "C_T", "C_D", "LATTICE", "CHAIN", "SEPARATION", "EVENTS", "FAILURE_BASE",
    "f0_dimensionless", "impulse_for_velocity", "failed_by_size", "group_outcomes", "failure_fraction",
    "nmax_runs", "output_file", "put", "get", "read_parameters", "Stopwatch",
    "figure", "save_figure", "chunked", "Checkpoints",
]

C_T = 1.0
C_D = 10.0
LATTICE = 1.0 + 1.0 / 6.0      # the stable lattice spacing S* = j + 1/6, j = 1
CHAIN = 16                      # N_max <= 13 anywhere we looked, so 16 never saturates
SEPARATION = 2.0                # between the unstable 1 + 5/6 and the next site 2 + 1/6
EVENTS = dict(separation_spacing=SEPARATION, stall_speed=-math.inf)

# Paper Fig. 15: the baseline of the experiments of Newbolt et al. (2024).
FAILURE_BASE = dict(m_star=0.16, re_f=1500.0, a_star=0.375)


def f0_dimensionless(a_star, c_t=C_T):
    """The paper's F0 in its dimensionless force unit ``rho c^2 s A f^2``: ``pi^2 C_T A*/2``.

    The paper writes kicks as ``F1 = eta M*`` in that unit, i.e. a velocity
    change ``eta`` (in ``A f``) whatever the mass.
    """
    return math.pi**2 * c_t * np.asarray(a_star, float) / 2.0


def impulse_for_velocity(eta, m_star, a_star, c_t=C_T):
    """Impulse in ``F0`` x periods whose velocity change is ``eta`` (``A f``).

    ``F_bar_1 = F1 / F0 = eta M* / (pi^2 C_T A*/2)`` (paper Fig. 14b caption).
    """
    return np.asarray(eta, float) * np.asarray(m_star, float) / f0_dimensionless(a_star, c_t)


def failed_by_size(n_alive, sizes):
    """(E, len(sizes)) booleans: a group of the first ``N`` flyers broke (``n_alive < N``).

    For runs whose Result is not at hand; :func:`group_outcomes` is the same count
    from a Result, with invalid formations set apart.
    """
    return np.asarray(n_alive)[:, None] < np.asarray(sizes)[None, :]


def group_outcomes(res, sizes):
    """``(failed, invalid)``, each (E, len(sizes)) bool: the group of the first ``N`` flyers of each formation.

    ``res`` is a truncate-mode Result.  *failed*: a flyer among the first ``N``
    was dropped by a physical failure (``Result.flyer_failed``: collision,
    separation, stall); with the one-way coupling that is ``n_alive < N``.
    *invalid*: not failed, but the formation or one of those flyers ended
    "diverged" or "history_exceeded" (``Result.invalid``, ``Result.flyer_invalid``):
    its outcome is unknown, so it is left out of every fraction.
    """
    n = np.asarray(sizes, int)
    flyer_failed = np.asarray(res.flyer_failed, bool)
    flyer_invalid = np.asarray(res.flyer_invalid, bool) | np.asarray(res.invalid, bool)[:, None]
    # first N flyers: a running "any" along the chain
    failed = np.logical_or.accumulate(flyer_failed, axis=1)[:, n - 1]
    invalid = np.logical_or.accumulate(flyer_invalid, axis=1)[:, n - 1] & ~failed
    return failed, invalid


def failure_fraction(failed, invalid, axis=0, level=0.95):
    """Failure fraction over ``axis`` with its Wilson interval (``fl.stats``) and the counts behind it.

    Returns a dict of arrays: ``p``, ``lower``, ``upper``, ``k`` (failed), ``n``
    (valid samples: the interval's sample count) and ``n_invalid`` (left out).
    """
    from flonon_ti import stats

    k, n, n_invalid = stats.failure_counts(failed, invalid, axis=axis)
    p, lower, upper = stats.wilson_interval(k, n, level)
    return dict(p=p, lower=lower, upper=upper, k=k, n=n, n_invalid=n_invalid)


def chunked(n, size):
    """Slices that cut ``range(n)`` into pieces of at most ``size`` (memory per call)."""
    return [slice(i, min(i + size, n)) for i in range(0, n, size)]


def nmax_runs(m_star, re_f, a_star, *, t_end, dt=0.01, collision_spacing=0.01, chunk=4096,
              n_flyers=CHAIN, **extra):
    """Maximal cohesive size over an ensemble of (M*, Re_f, A*) points (truncate protocol).

    Parameters
    ----------
    m_star, re_f, a_star : array_like, broadcast to (E,)
    t_end, dt : run length and step [periods]
    collision_spacing : 0.01 (the paper's "gap slightly above zero") or "chord"
    n_flyers : chain length (the largest N_max it can show)
    extra : further ``simulate`` keywords (e.g. flyer ratios of shape (E, CHAIN);
        a tuple such as ``control`` is cut into chunks item by item)

    Returns
    -------
    dict of (E,) arrays: ``n_max`` (flyers left at ``t_end``), ``n_max_half`` (at
    ``t_end / 2``, a convergence check), ``status``, ``event_time``, ``event_flyer``
    (the first failure), ``min_spacing`` (closest approach of the surviving bonds).
    Two statistics windows of ``t_end / 2`` suffice for both checks and keep the
    output small for 10^4-point maps.
    """
    import flonon_ti as fl

    m, r, a = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float)) for v in (m_star, re_f, a_star)))
    e = m.size
    out = {k: [] for k in ("n_max", "n_max_half", "status", "event_time", "event_flyer", "min_spacing")}
    for sl in chunked(e, chunk):
        def part(v):
            if isinstance(v, tuple):
                return tuple(part(item) for item in v)
            return v[sl] if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == e else v

        kw = {k: part(v) for k, v in extra.items()}
        res = fl.simulate(n_flyers=n_flyers, t_end=t_end, dt=dt, save_every=None, stats_every=t_end / 2,
                          m_star=m[sl], re_f=r[sl], a_star=a[sl], spacing=LATTICE,
                          on_collision="truncate", collision_spacing=collision_spacing,
                          **EVENTS, **kw)
        alive = np.isfinite(res.stats["U_mean"])                      # (E, windows, N)
        out["n_max"].append(res.n_alive)
        out["n_max_half"].append(alive[:, 0, :].sum(axis=1))
        out["status"].append(res.status)
        out["event_time"].append(res.event_time)
        out["event_flyer"].append(res.event_flyer)
        smin = res.stats["S_min"]
        closest = np.full(res.n_alive.shape, np.nan)
        for i, n in enumerate(res.n_alive):
            if n > 1:
                closest[i] = np.nanmin(smin[i, :, 1:n])
        out["min_spacing"].append(closest)
    return {k: np.concatenate(v) for k, v in out.items()}


# --------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------

class Stopwatch:
    """Wall time of the simulations, stored in the file as ``runtime_s``."""

    def __init__(self):
        self.started = time.perf_counter()

    @property
    def elapsed(self):
        return time.perf_counter() - self.started


DIMENSIONLESS_UNITS = ("dimensionless: time in leader periods (flaps), length in A, speed in A f, "
                       "force in F0 = rho C_T c s (pi A f)^2 / 2, impulse in F0 x periods")


def output_file(path, *, experiment, figure, quick, parameters, description, runtime_s=None):
    """Open a new experiment file (dimensionless units); see ``_common.output_file``."""
    return _common.output_file(path, experiment=experiment, figure=figure, quick=quick,
                               parameters=parameters, description=description,
                               units=DIMENSIONLESS_UNITS, runtime_s=runtime_s)




def read_parameters(f):
    """The parameter block stored at the file's root."""
    return json.loads(f.attrs["parameters"])


class Checkpoints:
    """Finished pieces of a long experiment, kept beside its output so that a killed run resumes.

    The sweep's journal folder (:class:`flonon_ti.journal.Journal`, ``OUT.h5.parts/``) holds
    ``plan.json`` (the experiment's parameter block and the code fingerprint) and one
    ``NAME.json`` per finished piece, each written atomically: the files present are exactly
    the pieces done.  A folder whose plan differs (other parameters, other code, or a damaged
    plan) is discarded, since its pieces would not be the ones asked for.  :meth:`remove`
    deletes the folder once the output file is complete.
    """

    def __init__(self, out_path, parameters):
        from flonon_ti.journal import Journal
        from flonon_ti.store import code_fingerprint

        self._journal = Journal(out_path)
        # In JSON's own form (lists for tuples), to compare equal with the stored plan.
        self.plan = json.loads(json.dumps(_common._jsonable(
            {"parameters": parameters, "code_sha256": code_fingerprint()}), sort_keys=True))
        try:
            self._planned = self._journal.read_plan() == self.plan
        except ValueError:                      # a damaged plan.json
            self._planned = False
        if not self._planned:
            self._journal.remove()

    def _path(self, name):
        return os.path.join(self._journal.folder, f"{name}.json")

    def get(self, name):
        """The stored piece ``name`` (a dict), or None if it is not done."""
        try:
            with open(self._path(name)) as f:
                return json.load(f)
        except (OSError, ValueError):
            return None

    def put(self, name, values: dict):
        from flonon_ti.files import atomic_text

        if not self._planned:
            self._journal.write_plan(self.plan)
            self._planned = True
        atomic_text(self._path(name), json.dumps(values))

    def remove(self):
        self._journal.remove()


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------

def figure(ncols, nrows=1, width=5.0, height=4.0):
    """A Matplotlib figure without pyplot's global state."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def save_figure(fig, path, title=None):
    if title:
        fig.suptitle(title, fontsize=11)
    fig.savefig(os.fspath(path), dpi=110)


def script_main(name):
    """``python -m flonon_ti.experiments.NAME [--out DIR] [--quick]``: the registry's reproduce."""
    import argparse

    import flonon_ti as fl
    from .registry import reproduce
    parser = argparse.ArgumentParser(description=f"reproduce the {name!r} experiment")
    parser.add_argument("--out", default="out")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    fl.init("cpu")
    os.makedirs(args.out, exist_ok=True)
    print(reproduce(name, args.out, quick=args.quick))
