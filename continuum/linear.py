"""Linear analysis of the continuum beside the discrete chain (``fl.theory``).

Both are linearised about the lattice ``g = S* U*``, ``U = U*``.  The discrete
chain (:func:`flonon_ti.theory.linear_chain`) reads
``u_n'' + gamma u_n' + K u_n = K u_{n-1}(t - Delta)`` with ``Delta = S*``; a Bloch
wave ``u_n ~ exp(s t - i q n)`` (fl.theory's sign: ``u_{n-1} = e^{iq} u_n``) obeys

    s^2 + gamma s + K = K Shift(q) e^{-s Delta},          Shift = e^{iq}.

The continuum replaces the shift to the upstream neighbour, ``e^{iq}``, by the
symbol of its label operator; everything else (inertia, drag, the wake's delay) is
kept exactly.  Closures (:data:`CLOSURES`):

``"exact"``    ``e^{iq}``: the discrete chain itself.
``"box"``      ``(1 + iq/2)/(1 - iq/2)``: the continuum of this package (trapezoidal
               rule over one label, the BBM-type form ``(1 + d_n/2) d_t g + d_n U = 0``).
               Unimodular, so its spectrum is the chain's at the phase per member
               ``theta(q) = 2 arctan(q/2) = q - q^3/12 + ...``.
``"taylor1"``  ``1 + iq`` (first-order gradient expansion).
``"taylor2"``  ``1 + iq - q^2/2`` (second order, the Berg-Mason-Woods closure of
               car-following models).  ``|Shift| > 1`` at short waves: with the
               delay kept, growth rates rise like ``(2/Delta) ln q`` (ill-posed).

Local (delay-expanded) continua of the traffic literature are in
:func:`local_model_rates`: ``"payne_whitham"`` (a damped wave equation with
characteristics both ways in label) and ``"aw_rascle"`` (characteristics only
downstream), each tuned to the chain's long-wave coefficients.

Long waves.  Expanding ``s = c1 (iq) + D (iq)^2 + ...`` in the exact relation:
``c1 = K / Gamma``, ``D = K (gamma^2/2 - K) / Gamma^3``, ``Gamma = gamma + K Delta``
(:func:`long_wave`).  ``Re s = -D q^2``: long waves grow iff ``K > gamma^2 / 2``,
i.e. ``zeta < 1/sqrt 2`` -- the optimal-velocity model's string-instability
condition ``V' > alpha/2`` with ``K = alpha V'``, ``gamma = alpha``.  The box
closure has the same ``c1`` and ``D``; its error on the long-wave branch is a
relative ``q^2/6`` in ``Re s`` and ``q^2/12`` in ``Im s`` (from ``theta - q``).

Pure NumPy; rates per flapping period, ``q`` in radians per member.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flonon_ti import theory

__all__ = ["CLOSURES", "shift_symbol", "closure_phase", "characteristic", "delay_roots",
           "growth_rate", "ring_rates", "LongWave", "long_wave", "local_model_rates",
           "open_spatial_rate", "transfer_per_member", "short_wave_growth", "impulse_transform",
           "kick_response"]

CLOSURES = ("exact", "box", "taylor1", "taylor2")


def _check_closure(closure):
    if closure not in CLOSURES:
        raise ValueError(f"closure={closure!r} is not allowed: use one of {CLOSURES}")


def shift_symbol(q, closure="box"):
    """Symbol of the label operator that stands for the upstream neighbour.

    Parameters
    ----------
    q : array_like
        Wave number per member (rad); complex allowed.
    closure : str
        One of :data:`CLOSURES`.
    """
    _check_closure(closure)
    q = np.asarray(q, complex)
    iq = 1j * q
    if closure == "exact":
        return np.exp(iq)
    if closure == "box":
        return (1.0 + 0.5 * iq) / (1.0 - 0.5 * iq)
    if closure == "taylor1":
        return 1.0 + iq
    return 1.0 + iq + 0.5 * iq * iq


def closure_phase(q):
    """Phase per member ``theta(q) = 2 arctan(q/2)`` realised by the box closure.

    The box continuum's Bloch wave of label wave number ``q`` has the discrete
    chain's spectrum at ``theta``; ``theta < pi`` for every ``q``, so the whole
    Brillouin zone is squeezed into ``0 <= q < inf``.
    """
    return 2.0 * np.arctan(0.5 * np.asarray(q, float))


def characteristic(s, chain, q, closure="box"):
    """``P(s, q) = s^2 + gamma s + K - K Shift(q) e^{-s Delta}`` (zeros are the modes)."""
    s = np.asarray(s, complex)
    return (s * s + chain.damping * s + chain.stiffness
            - chain.stiffness * shift_symbol(q, closure) * np.exp(-s * chain.delay))


def _chebyshev(n):
    # Trefethen's Chebyshev differentiation matrix on x_j = cos(j pi / n).
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(n + 1))
    return d - np.diag(d.sum(axis=1))


def delay_roots(damping, stiffness, coupling, delay, n_nodes=None):
    """Roots of ``s^2 + damping s + stiffness = coupling e^{-s delay}``, rightmost first.

    ``coupling`` may be any complex number (``K Shift(q)``).  Guesses are the
    eigenvalues of the delay equation's generator on Chebyshev nodes of
    ``[-delay, 0]`` (Breda-Maset-Vermiglio), refined by Newton on the exact
    function; unconverged or repeated values are dropped.  An implementation
    independent of ``fl.theory.ring_roots`` (the tests compare them).
    """
    g, k, c, tau = float(damping), float(stiffness), complex(coupling), float(delay)
    if tau == 0.0:
        r = np.roots([1.0, g, k - c]).astype(complex)
        return r[np.argsort(-r.real)]
    if n_nodes is None:
        # Roots with Re s >= 0 have |s|^2 <~ |k| + |c|: resolve that frequency on [-tau, 0].
        scale = np.sqrt(abs(k) + abs(c)) + abs(g) + 1.0
        n_nodes = int(min(max(32, 3.0 * scale * tau), 300))
    d = _chebyshev(n_nodes) * (2.0 / tau)  # nodes theta_j = tau (x_j - 1)/2: 0 .. -tau
    m = n_nodes + 1
    gen = np.zeros((2 * m, 2 * m), complex)
    gen[:m, :m] = d
    gen[m:, m:] = d
    gen[0, :] = 0.0
    gen[0, m] = 1.0
    gen[m, :] = 0.0
    gen[m, 0] = -k
    gen[m, m] = -g
    gen[m, n_nodes] += c
    # Newton on all guesses at once; far-left guesses may overflow and are dropped.
    s = np.linalg.eigvals(gen).astype(complex)
    with np.errstate(all="ignore"):
        for _ in range(80):
            e = np.exp(-s * tau)
            step = (s * s + g * s + k - c * e) / (2.0 * s + g + tau * c * e)
            s = np.where(np.isfinite(step), s - step, s)
            if np.all(~np.isfinite(step) | (np.abs(step) <= 1e-14 * (1.0 + np.abs(s)))):
                break
        f = s * s + g * s + k - c * np.exp(-s * tau)
        good = np.isfinite(s) & (np.abs(f) <= 1e-9 * (np.abs(s) ** 2 + np.abs(g * s) + abs(k) + abs(c)))
    found = []
    for v in s[good][np.argsort(-s[good].real)]:
        if all(abs(v - r) > 1e-8 * (1.0 + abs(v)) for r in found):
            found.append(v)
    return np.asarray(found, complex)


def ring_rates(chain, q, closure="box", n_roots=1):
    """Rightmost ``n_roots`` roots (complex) for each ``q`` (array), shape ``q.shape + (n_roots,)``."""
    _check_closure(closure)
    q = np.asarray(q, float)
    out = np.full(q.shape + (n_roots,), np.nan + 0j)
    for idx, v in np.ndenumerate(q):
        if closure in ("exact", "box"):
            theta = v if closure == "exact" else float(closure_phase(v))
            r = theory.ring_roots(chain, theta)
        else:
            r = delay_roots(chain.damping, chain.stiffness,
                            chain.stiffness * complex(shift_symbol(v, closure)), chain.delay)
        k = min(n_roots, r.size)
        out[idx][:k] = r[:k]
    return out


def growth_rate(chain, q, closure="box"):
    """Largest ``Re s`` for each ``q`` [1/period] (array of ``q``'s shape)."""
    return ring_rates(chain, q, closure, 1)[..., 0].real


class LongWave(NamedTuple):
    """Long-wave expansion ``s = c1 (iq) + D (iq)^2`` of the chain (and of the box continuum).

    Attributes
    ----------
    c1 : label-space wave speed ``K/Gamma`` [members per period], downstream.
    diffusion : ``D = K (gamma^2/2 - K)/Gamma^3`` [members^2 per period]; negative
        means long waves grow at ``|D| q^2``.
    relaxation : ``Gamma = gamma + K Delta`` [1/period], the rate at which a member
        relaxes to the equilibrium speed of its gap (the wake's delay adds
        ``K Delta`` to the drag's ``gamma``).
    relative_speed : ``c1 S*``, the disturbance's speed through the formation in
        units of the flight speed (paper Eq. Unprop's ``U_P^rel`` for long waves).
    lab_speed_fraction : ``1 - c1 S*``, its lab-frame speed over the flight speed.
    threshold : ``gamma^2 / (2 K)``; long waves are stable iff it exceeds 1.
    """

    c1: float
    diffusion: float
    relaxation: float
    relative_speed: float
    lab_speed_fraction: float
    threshold: float


def long_wave(chain) -> LongWave:
    """Long-wave coefficients of the linear chain (see the module docstring)."""
    k, g, delay = chain.stiffness, chain.damping, chain.delay
    big = g + k * delay
    c1 = k / big
    return LongWave(c1=c1, diffusion=k * (0.5 * g * g - k) / big**3, relaxation=big,
                    relative_speed=c1 * delay, lab_speed_fraction=1.0 - c1 * delay,
                    threshold=g * g / (2.0 * k))


def local_model_rates(chain, q, model="payne_whitham"):
    """Both roots ``s(q)`` of the local (delay-expanded) continua tuned to :func:`long_wave`.

    Expanding the delay too, ``e^{-s Delta} ~ 1 - s Delta``, and keeping second
    order only in the combination that long waves need (``d_t ~ -c1 d_n`` in the
    second-order terms, Chapman-Enskog) leaves two-equation models of traffic type
    for ``(g, U)``:

    ``"payne_whitham"``  ``s^2 + Gamma s - i q K + P q^2 = 0``, ``P = (K/2)(gamma/Gamma)^2``:
        a damped wave equation whose characteristics run at ``+-sqrt(P)`` members
        per period, one of them upstream (followers would steer the leader).
    ``"aw_rascle"``      ``s^2 + (Gamma - i q c) s - i q K = 0``, ``c = gamma^2/(2 Gamma)``:
        ARZ-type, the speed responds to the relative speed; characteristics ``0``
        and ``c`` (downstream only).

    Both have the chain's ``c1`` and ``D``; their short-wave growth is
    ``(Gamma/2)(sqrt(2K)/gamma - 1)`` and ``Gamma (2K/gamma^2 - 1)`` respectively,
    positive (and large) exactly when the lattice is long-wave unstable.

    Returns
    -------
    ndarray of complex, shape ``q.shape + (2,)``, sorted by decreasing real part.
    """
    q = np.asarray(q, float)
    k, g, delay = chain.stiffness, chain.damping, chain.delay
    big = g + k * delay
    iq = 1j * q
    if model == "payne_whitham":
        b, c0 = big + 0 * iq, -iq * k + 0.5 * k * (g / big) ** 2 * q * q
    elif model == "aw_rascle":
        b, c0 = big - iq * (g * g / (2.0 * big)), -iq * k
    else:
        raise ValueError(f"model={model!r} is not allowed: use 'payne_whitham' or 'aw_rascle'")
    disc = np.sqrt(b * b - 4.0 * c0 + 0j)
    r = np.stack([(-b + disc) / 2.0, (-b - disc) / 2.0], axis=-1)
    order = np.argsort(-r.real, axis=-1)
    return np.take_along_axis(r, order, axis=-1)


def transfer_per_member(omega, chain):
    """The discrete open chain's transfer ``H(i omega)`` (``fl.theory.transfer_function``)."""
    return theory.transfer_function(1j * np.asarray(omega, float), chain)


def open_spatial_rate(omega, chain, closure="box"):
    """Spatial growth per member of the open chain's response to a leader driven at ``omega``.

    The leader's oscillation reaches member ``n`` with amplitude ``~ exp(kappa n)``.
    Discrete (``"exact"``): ``kappa = ln|H(i omega)|``.  Box continuum: the mode
    ``exp(i omega t - i q n)`` with ``Shift(q) = 1/H``, i.e.
    ``q = -2i (1 - H)/(1 + H)``, has ``kappa = Im q = 2 Re[(H - 1)/(H + 1)]``; it
    agrees with the discrete for ``|H - 1| << 1`` (low frequencies) and overshoots
    near resonance, where the phase per member is not small.
    """
    _check_closure(closure)
    h = transfer_per_member(omega, chain)
    if closure == "exact":
        return np.log(np.abs(h))
    if closure == "box":
        return 2.0 * np.real((h - 1.0) / (h + 1.0))
    # Shift(q) = 1/H for the polynomial closures; kappa = Im q = -Re(iq).
    z = 1.0 / h
    if closure == "taylor1":
        iq = z - 1.0
    else:  # 1 + iq + (iq)^2/2 = z: the root that vanishes with z - 1 (the long wave)
        iq = -1.0 + np.sqrt(2.0 * z - 1.0 + 0j)
    return -np.real(iq)


def short_wave_growth(chain, closure, q_max=np.pi * 8):
    """Largest growth rate over ``0 < q <= q_max`` (a well-posedness diagnostic)."""
    q = np.linspace(q_max / 40.0, q_max, 40)
    if closure in CLOSURES:
        return float(np.nanmax(growth_rate(chain, q, closure)))
    return float(np.nanmax(local_model_rates(chain, q, closure)[..., 0].real))


def impulse_transform(s, magnitude, t0, duration, sigma, nodes=64):
    """Laplace transform of ``fl.Impulse``'s truncated Gaussian (time integral ``magnitude``).

    Gauss-Legendre quadrature over its support ``|t - t0| <= duration/2``; ``s``
    complex array [1/period].
    """
    s = np.asarray(s, complex)
    x, w = np.polynomial.legendre.leggauss(nodes)
    lag = 0.5 * duration * x
    pulse = np.exp(-lag * lag / (2.0 * sigma * sigma))
    pulse *= magnitude / np.sum(0.5 * duration * w * pulse)
    return np.exp(-s * t0) * ((0.5 * duration * w * pulse) * np.exp(-s[..., None] * lag)).sum(-1)


def kick_response(chain, thrust_coefficient, impulse, members, t_end, closure="box", time_step=1.0 / 64):
    """Linear displacement response of an open chain to an impulse on its leader.

    An independent route to the linearised continuum (no label grid, no time
    stepping): Laplace transforms, inverted numerically.  The leader obeys
    ``x_1'' + gamma x_1' = a F(t)``; member ``n`` responds with
    ``x_n(s) = x_1(s) exp(-(n - 1) kappa(s))``, where ``exp(kappa)`` is the closure's
    shift symbol at ``1/H(s)`` (``H`` of ``fl.theory.transfer_function``):
    ``"exact"`` the discrete chain, ``kappa = -ln H``; ``"box"`` the continuum,
    ``kappa = 2 (1 - H)/(1 + H)``.  The Bromwich integral is summed on the line
    ``Re s = sigma`` by the trapezoidal rule (Dubner-Abate), period ``2 T`` with
    ``T >= 2 t_end``, so the aliased copies are damped by ``e^{-2 sigma T} ~ 1e-9``;
    frequencies up to ``pi / time_step``.

    Parameters
    ----------
    chain : fl.theory.LinearChain
    thrust_coefficient : float
        ``a`` (the force's scale in the momentum equation).
    impulse : fl.Impulse with scalar arguments.
    members : (k,) member numbers (1 = leader; any real label for ``"box"``).
    t_end : float
        Latest time wanted [periods].
    closure : {"exact", "box"}
    time_step : float
        Spacing of the output times (a power of two keeps whole periods on the grid).

    Returns
    -------
    t : (n_t,) times ``0, time_step, ...`` up to ``t_end``; x : (n_t, k) displacements [A].
    """
    if closure not in ("exact", "box"):
        raise ValueError(f"closure={closure!r} is not allowed: use 'exact' or 'box'")
    n_freq = 1 << int(math.ceil(math.log2(4.0 * float(t_end) / time_step)))
    half_period = 0.5 * n_freq * time_step
    sigma = 10.0 / half_period
    s = sigma + 1j * np.pi * np.arange(n_freq) / half_period
    force = impulse_transform(s, float(impulse.magnitude), float(impulse.t0), float(impulse.duration),
                              float(impulse.sigma))
    lead = thrust_coefficient * force / (s * (s + chain.damping))
    h = theory.transfer_function(s, chain)
    t = time_step * np.arange(n_freq)
    keep = t <= t_end + 1e-12
    labels = np.asarray(members, float) - 1.0
    x = np.empty((int(keep.sum()), labels.size))
    kappa = None if closure == "exact" else 2.0 * (1.0 - h) / (1.0 + h)
    for lo in range(0, labels.size, 32):          # blocks of members bound the memory
        m = labels[None, lo:lo + 32]
        if closure == "exact":
            spectrum = lead[:, None] * h[:, None] ** m
        else:
            # the boundary condition is on the flux, Phi(1) = U_1, so the field at label 1
            # is x_1 (1 - kappa/2) (a leader effectively half a member ahead), not x_1
            spectrum = (lead * (1.0 - 0.5 * kappa))[:, None] * np.exp(-m * kappa[:, None])
            spectrum[:, m[0] == 0.0] = lead[:, None]
        spectrum[0] *= 0.5
        # sum over k of Re(F_k e^{i pi k t / T}) on t_j = j time_step: an inverse FFT
        x[:, lo:lo + 32] = (np.real(np.fft.ifft(spectrum, axis=0))[keep] * n_freq
                            * np.exp(sigma * t[keep])[:, None] / half_period)
    return t[keep], x
