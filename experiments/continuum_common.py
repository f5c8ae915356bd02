"""Shared pieces of the continuum-versus-chain experiments (``continuum_*``; not registered).

Regimes (dimensionless, ``Re_f = 1500``, ``A* = 0.375``, ``C_T = 1``, ``C_D = 10``)
    ``BASELINE``  the paper's Sec. V chain, ``M* = 0.16``, ``f tau = inf``: strongly
                  string-unstable (``zeta = 0.20``, gain 2.5 per member).
    ``STABLE``    ``M* = 0.1``, ``f tau = 0.5`` (the validation section's wake decay,
                  tau = 0.5 s at about 1 Hz): ``zeta = 0.84 > 1/sqrt 2``, every
                  disturbance decays, so chains of 10^2-10^4 survive and long waves
                  can be followed.  Flapping modulates the speed by 10 % and the
                  bond's natural frequency is 0.18 f, so the averaged thrust (the
                  continuum's premise) is a fair description.
    ``WEAK``      ``M* = 0.16``, ``f tau = 0.5``: just past the threshold
                  (``zeta = 0.67``, gain 1.007 per member, long waves grow at
                  ``0.007 q^2`` per period).
    The paper's regime has no string-stable member: at ``f tau = inf`` the
    threshold ``zeta = 1/sqrt 2`` needs ``M* ~ 0.013``, where flapping modulates the
    speed by ~80 % and the averaging premise fails.

Resolution study: every continuum headline is computed at the chosen resolution
(``cells_per_member``, ``dt``), at twice the cells and at twice the steps
(:data:`RESOLUTIONS`); the file keeps all three under ``/analysis/resolution``
and the JSON gives each headline with its ``_2x_cells`` and ``_2x_steps`` twins
plus the largest relative change, which must stay below :data:`STUDY_TOLERANCE`.

Files: the root and dataset conventions of :mod:`experiments._common`; the
discrete runs under ``/discrete/<run>`` (:func:`experiments._common.put_result`),
the continuum runs under ``/continuum/<run>`` (:func:`put_continuum`), derived
arrays under ``/analysis``.  Units are the paper's dimensionless ones.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from . import _common as C

__all__ = ["BASELINE", "STABLE", "WEAK", "REGIMES", "UNITS", "output_file", "discrete_kwargs",
           "continuum_model", "put_continuum", "read_continuum", "lockin", "period_mean",
           "mode_amplitude", "fit_rate", "RESOLUTIONS", "resolutions", "put_study", "study_headline",
           "STUDY_TOLERANCE"]

BASELINE = dict(m_star=0.16, re_f=1500.0, a_star=0.375, f_tau=math.inf)
STABLE = dict(m_star=0.1, re_f=1500.0, a_star=0.375, f_tau=0.5)
WEAK = dict(m_star=0.16, re_f=1500.0, a_star=0.375, f_tau=0.5)
REGIMES = {"baseline": BASELINE, "stable": STABLE, "weak": WEAK}
UNITS = "dimensionless: time in leader periods 1/f, length in A, speed in A f, force in F0"


@contextlib.contextmanager
def output_file(path, *, experiment, quick, parameters, description, smoke=False):
    """:func:`experiments._common.output_file` with the dimensionless unit attribute."""
    with C.output_file(path, experiment=experiment, figure="beyond the paper (Conclusions)",
                       quick=quick, parameters=parameters, description=description, smoke=smoke) as f:
        f.attrs["units"] = UNITS
        f.create_group("discrete")
        f.create_group("continuum")
        f.create_group("analysis")
        yield f


def discrete_kwargs(regime):
    """``fl.simulate`` keywords of a regime (``tau`` is ``f tau`` in periods)."""
    return dict(m_star=regime["m_star"], re_f=regime["re_f"], a_star=regime["a_star"],
                tau=regime["f_tau"], units="dimensionless")


def continuum_model(regime):
    from flonon_ti.continuum.model import Model
    return Model(m_star=regime["m_star"], re_f=regime["re_f"], a_star=regime["a_star"],
                 f_tau=regime["f_tau"])


def put_continuum(group, res, description="", every=1):
    """Store a :class:`continuum.solver.ContinuumResult` with units on every dataset.

    ``every`` > 1 keeps every that many saves only (the analysis used them all):
    a long fine-grid run can otherwise fill gigabytes.
    """
    group.attrs["kind"] = "continuum"
    group.attrs["description"] = description
    group.attrs["saves_kept_every"] = int(every)
    res.write_attributes(group)
    s = slice(None, None, every)
    C.put(group, "t", res.t[s], "periods", "save times", "save")
    C.put(group, "labels", res.labels, "members", "cell centres (member k at label k)", "cell")
    C.put(group, "gap", res.gap[s], "A", "gap g to the upstream neighbour", "save, cell")
    C.put(group, "speed", res.speed[s], "A f", "speed U", "save, cell")
    C.put(group, "position", res.position[s], "A", "position X", "save, cell")
    C.put(group, "wake_age", res.wake_age[s], "periods", "age h of the wake met", "save, cell")
    C.put(group, "upstream_speed", res.upstream_speed[s], "A f", "U_up = U + dg/dt", "save, cell")
    C.put(group, "leader_position", res.leader_position[s], "A", "open leader (NaN on a ring)", "save")
    C.put(group, "leader_speed", res.leader_speed[s], "A f", "open leader (NaN on a ring)", "save")


def read_continuum(group):
    out = C.read_group(group)
    out.update({k: group.attrs[k] for k in group.attrs})
    return out


def lockin(t, x, omega, axis=-1):
    """Complex amplitude ``A`` of ``x ~ Re(A e^{i omega t}) + a + b t`` (least squares).

    ``t`` (nt,); ``x`` with time on ``axis``.  A linear trend is fitted away too, so
    a slow drift (a permanent shift being reached) does not leak into ``A``.
    """
    t = np.asarray(t, float)
    basis = np.stack([np.cos(omega * t), -np.sin(omega * t), np.ones_like(t), t - t.mean()], axis=1)
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    flat = x.reshape(x.shape[0], -1)
    coef, *_ = np.linalg.lstsq(basis, flat, rcond=None)
    amp = (coef[0] + 1j * coef[1]).reshape(x.shape[1:])
    return amp


def period_mean(t, x, period=1.0, axis=-1):
    """Running mean of ``x`` over one flapping period (centred; edges NaN)."""
    t = np.asarray(t, float)
    dt = t[1] - t[0]
    w = int(round(period / dt))
    x = np.moveaxis(np.asarray(x, float), axis, -1)
    c = np.cumsum(np.concatenate([np.zeros(x.shape[:-1] + (1,)), x], axis=-1), axis=-1)
    mean = (c[..., w:] - c[..., :-w]) / w
    out = np.full(x.shape, np.nan)
    lo = w // 2
    out[..., lo:lo + mean.shape[-1]] = mean
    return np.moveaxis(out, -1, axis)


def mode_amplitude(values, labels, q):
    """Complex amplitude of the Bloch component ``e^{-i q (n - 1)}`` over the last axis."""
    return values @ np.exp(1j * q * (np.asarray(labels) - 1.0)) / np.asarray(labels).size


def fit_rate(t, amp, t0, t1=np.inf):
    """Complex rate ``s`` of ``amp ~ e^{s t}`` fitted on ``t0 <= t <= t1``."""
    sel = (t >= t0) & (t <= t1) & np.isfinite(amp) & (np.abs(amp) > 0)
    if sel.sum() < 3:
        return complex(np.nan, np.nan)
    growth = np.polyfit(t[sel], np.log(np.abs(amp[sel])), 1)[0]
    freq = np.polyfit(t[sel], np.unwrap(np.angle(amp[sel])), 1)[0]
    return complex(growth, freq)


# Suffix of each resolution of the study, with its factor on cells per member and on steps.
RESOLUTIONS = (("", 1, 1), ("_2x_cells", 2, 1), ("_2x_steps", 1, 2))
STUDY_TOLERANCE = 0.02


def resolutions(cells_per_member, dt):
    """``(suffix, cells_per_member, dt)`` of the chosen resolution and its two refinements."""
    return [(suffix, cells_per_member * fc, dt / fs) for suffix, fc, fs in RESOLUTIONS]


def put_study(analysis, suffix, numbers, cells_per_member, dt):
    """Store one resolution's continuum headline numbers as attributes."""
    group = analysis.require_group("resolution").create_group(suffix.lstrip("_") or "chosen")
    group.attrs["cells_per_member"] = float(cells_per_member)
    group.attrs["dt"] = float(dt)
    for k, v in numbers.items():
        group.attrs[k] = float(v)


def study_headline(analysis, floors=None, include=None):
    """Flat headline of the study: ``key``, ``key_2x_cells``, ``key_2x_steps`` and the changes.

    ``resolution_max_change_rel`` is the largest relative change of any headline on
    either refinement (NaN-valued headlines, such as an event that did not happen,
    count when only one side is NaN).  ``floors`` maps a key to the scale below
    which its value counts as zero (a saturated wave's growth rate, say): its
    change is taken relative to ``max(|value|, floor)``.  ``resolution_converged`` is 1
    when that change stays below :data:`STUDY_TOLERANCE`.  ``include(key)``, if
    given, picks the keys that are headlines (the file keeps them all).
    """
    floors = floors or {}
    study = analysis["resolution"]
    out, worst = {}, 0.0
    chosen = study["chosen"].attrs
    # the headlines are the numeric attributes (a file's writer may add others, such as a digest)
    keys = [k for k in chosen if k not in ("cells_per_member", "dt") and isinstance(chosen[k], (float, np.floating))
            and (include is None or include(k))]
    for suffix, _, _ in RESOLUTIONS:
        attrs = study[suffix.lstrip("_") or "chosen"].attrs
        for k in keys:
            out[k + suffix] = float(attrs[k])
            a, b = float(chosen[k]), float(attrs[k])
            if math.isnan(a) and math.isnan(b):
                continue
            change = abs(b - a) / max(abs(a), floors.get(k, 0.0), 1e-300)
            worst = max(worst, change if math.isfinite(change) else math.inf)
    out["resolution_cells_per_member"] = float(chosen["cells_per_member"])
    out["resolution_dt"] = float(chosen["dt"])
    out["resolution_max_change_rel"] = worst
    out["resolution_converged"] = float(worst < STUDY_TOLERANCE)
    return out
