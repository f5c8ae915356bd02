"""Continuum vs chain: linear dispersion, growth rates, and the traffic-model anchors.

Bloch waves ``exp(s t - i q n)`` of a ring.  Theory (``/analysis/<regime>``): the
discrete chain's rightmost roots (``fl.theory.ring_roots``), the box continuum's
(the same at ``theta = 2 arctan(q/2)``), the second-order Taylor closure with the
delay kept (Berg-Mason-Woods type, ill-posed), and the two local continua of
traffic type tuned to the chain's long-wave coefficients, Payne-Whitham-like and
Aw-Rascle-Zhang-like (``flonon_ti.continuum.linear.local_model_rates``).

Measurements:

* ``/continuum/ring_<regime>_<N>``: the finite-volume PDE on rings of ``N``
  members, seeded with the ``m = 1`` mode (``q = 2 pi/N``) at ``1e-6``; its complex
  rate is fitted after the faster branches have died out (stable regime) or on
  the rightmost branch before it saturates (baseline).
* ``/discrete/ring_<N>``: the flapping chain (``fl.simulate``, cyclic, length
  ``N g*``) seeded with the same mode at ``1e-3``; gaps averaged over a period,
  projected on the mode, the rate fitted the same way (stable regime only: the
  baseline ring collides within a few tens of periods).

Traffic anchor.  The chain's long waves grow iff ``K > gamma^2/2`` (``zeta <
1/sqrt 2``): the optimal-velocity model's ``V' > alpha/2`` with ``K = alpha V'``,
``gamma = alpha``.  With the wake memory expanded away (quasi-steady wake,
``Delta -> 0`` in the delayed term) the threshold would be ``(gamma + K Delta)^2 >
2K`` instead -- satisfied at the baseline, so such a model calls the paper's chain
stable: the memory is what makes it unstable.
"""

from __future__ import annotations

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_dispersion"

# ------------------------------------------------------------------ parameter block
THEORY_REGIMES = ("stable", "baseline")
N_Q = (40, 8, 3)                    # theory grid points in (0, pi], full / quick / smoke
Q_MAX_CONTINUUM = 3.0 * np.pi       # the continuum's q has no Brillouin zone
PDE_RINGS = {"stable": ((8, 16, 32, 64), (32,), (8,)), "baseline": ((8, 16), (8,), (8,))}
# Resolution (the study: /analysis/resolution, JSON _2x_cells/_2x_steps): smooth m = 1
# modes, whose fitted rates move < 0.01 % on either refinement (quick size).
PDE_CELLS_PER_MEMBER = 4
PDE_DT = 0.02
RESOLUTION_REASON = "smooth m = 1 ring modes: 8 cells per member or dt 0.01 move the rates < 0.01 %"
PDE_EPS = {"stable": 1e-6, "baseline": 1e-9}
PDE_WINDOW = {"stable": (20.0, 45.0), "baseline": (15.0, 40.0)}   # fit window [t0, t_end]
PDE_WINDOW_SMOKE = {"stable": (8.0, 16.0), "baseline": (6.0, 14.0)}  # the smoke size's (CI: runs, not rates)
DISCRETE_RINGS = ((16, 32), (16,), (8,))
DISCRETE_EPS = 1e-3
DISCRETE_WINDOW = ((30.0, 120.0), (30.0, 70.0), (10.0, 25.0))
DISCRETE_DT = 0.01


def _theory(group, regime, n_q):
    from flonon_ti.continuum import linear as L
    model = CC.continuum_model(CC.REGIMES[regime])
    chain = model.linear_chain()
    q = np.linspace(np.pi / n_q, np.pi, n_q)
    qc = np.linspace(Q_MAX_CONTINUUM / (2 * n_q), Q_MAX_CONTINUUM, 2 * n_q)
    exact = L.ring_rates(chain, q, "exact", 3)
    box = L.ring_rates(chain, qc, "box", 3)
    qt = qc[qc <= 3.0 * np.pi][:: 2]
    taylor = L.ring_rates(chain, qt, "taylor2", 1)[..., 0]
    pw = L.local_model_rates(chain, qc, "payne_whitham")[..., 0]
    arz = L.local_model_rates(chain, qc, "aw_rascle")[..., 0]
    lw = L.long_wave(chain)
    C.put(group, "q", q, "rad/member", "Bloch wave numbers of the chain", "q")
    C.put(group, "q_continuum", qc, "rad/member", "continuum wave numbers", "qc")
    C.put(group, "q_taylor", qt, "rad/member", "wave numbers of the Taylor closure", "qt")
    C.put(group, "exact_roots", exact, "1/period", "chain: 3 rightmost roots", "q, root")
    C.put(group, "box_roots", box, "1/period", "box continuum: 3 rightmost roots", "qc, root")
    C.put(group, "taylor2_rate", taylor, "1/period", "Taylor-2 closure with delay: rightmost", "qt")
    C.put(group, "payne_whitham_rate", pw, "1/period", "local PW-type model: rightmost", "qc")
    C.put(group, "aw_rascle_rate", arz, "1/period", "local ARZ-type model: rightmost", "qc")
    for k, v in lw._asdict().items():
        group.attrs[k] = v
    group.attrs["stiffness"] = chain.stiffness
    group.attrs["damping"] = chain.damping
    group.attrs["delay"] = chain.delay
    group.attrs["zeta"] = chain.damping_ratio
    # the quasi-steady (memoryless) wake's long-wave threshold, for the anchor
    big = chain.damping + chain.stiffness * chain.delay
    group.attrs["memoryless_threshold"] = big**2 / (2.0 * chain.stiffness)
    return model, chain


def run(path, quick=False, smoke=False):
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve
    from flonon_ti.continuum import linear as L

    k = C.size_index(quick, smoke)
    params = dict(regimes={r: CC.REGIMES[r] for r in THEORY_REGIMES}, n_q=N_Q[k],
                  pde_rings={r: v[k] for r, v in PDE_RINGS.items()}, pde_cells_per_member=PDE_CELLS_PER_MEMBER,
                  pde_dt=PDE_DT, resolution_reason=RESOLUTION_REASON, pde_eps=PDE_EPS, pde_window=PDE_WINDOW_SMOKE if smoke else PDE_WINDOW, discrete_rings=DISCRETE_RINGS[k],
                  discrete_eps=DISCRETE_EPS, discrete_window=DISCRETE_WINDOW[k], discrete_dt=DISCRETE_DT)
    with CC.output_file(path, experiment=NAME, quick=quick, smoke=smoke, parameters=params,
                        description="Bloch-mode rates: chain theory, continuum theory and both simulated") as f:
        study = {suffix: {} for suffix, _, _ in CC.RESOLUTIONS}
        for regime in THEORY_REGIMES:
            model, chain = _theory(f["analysis"].create_group(regime), regime, N_Q[k])
            lat = model.lattice()
            meas = f["analysis"].create_group(f"pde_{regime}")
            rows = []
            for n in PDE_RINGS[regime][k]:
                q = 2 * np.pi / n
                eps = PDE_EPS[regime]
                t0, t1 = (PDE_WINDOW_SMOKE if smoke else PDE_WINDOW)[regime]
                rates = {}
                for suffix, cpm, dt in CC.resolutions(PDE_CELLS_PER_MEMBER, PDE_DT):
                    res = solve(model, Grid(n, "cyclic", cpm), t1, dt, save_every=0.1,
                                initial_gap=lambda lab: lat.gap * (1 + eps * np.cos(q * (lab - 1.0))))
                    CC.put_continuum(f["continuum"].create_group(f"ring_{regime}_{n}{suffix}"), res,
                                     description=f"ring of {n}, m = 1 mode seeded at {eps}")
                    rates[suffix] = CC.fit_rate(res.t, CC.mode_amplitude(res.gap - lat.gap, res.labels, q), t0, t1)
                    study[suffix][f"{regime}_pde_N{n}_growth"] = rates[suffix].real
                    study[suffix][f"{regime}_pde_N{n}_freq"] = rates[suffix].imag
                s = rates[""]
                rows.append((n, q, s, L.ring_rates(chain, q, "exact", 1)[0], L.ring_rates(chain, q, "box", 1)[0]))
            C.put(meas, "n", [r[0] for r in rows], "members", "ring size", "ring")
            C.put(meas, "q", [r[1] for r in rows], "rad/member", "m = 1 wave number", "ring")
            C.put(meas, "measured", np.array([r[2] for r in rows]), "1/period", "fitted rate", "ring")
            C.put(meas, "exact", np.array([r[3] for r in rows]), "1/period", "chain theory", "ring")
            C.put(meas, "box", np.array([r[4] for r in rows]), "1/period", "continuum theory", "ring")

        # the flapping chain itself, stable regime
        regime = CC.STABLE
        model = CC.continuum_model(regime)
        lat, chain = model.lattice(), model.linear_chain()
        t0, t1 = DISCRETE_WINDOW[k]
        rows = []
        for n in DISCRETE_RINGS[k]:
            q = 2 * np.pi / n
            labels = np.arange(2, n + 1)
            spacing = lat.spacing * (1 + DISCRETE_EPS * np.cos(q * (labels - 1.0)))
            res = fl.simulate(n_flyers=n, t_end=t1, dt=DISCRETE_DT, save_every=0.05, geometry="cyclic",
                              length=n * lat.gap, spacing=spacing[None, :], **CC.discrete_kwargs(regime))
            C.put_result(f["discrete"].create_group(f"ring_{n}"), res,
                         description=f"flapping ring of {n}, m = 1 mode seeded at {DISCRETE_EPS}")
            x = res.X[0]
            gaps = np.empty_like(x)
            gaps[:, 1:] = x[:, :-1] - x[:, 1:]
            gaps[:, 0] = x[:, -1] + n * lat.gap - x[:, 0]
            gbar = CC.period_mean(res.t, gaps, axis=0)
            amp = CC.mode_amplitude(gbar - np.nanmean(gbar[res.t > t0], axis=0).mean(), np.arange(1, n + 1), q)
            rows.append((n, q, CC.fit_rate(res.t, amp, t0, t1 - 1.0),
                         L.ring_rates(chain, q, "exact", 1)[0], L.ring_rates(chain, q, "box", 1)[0]))
        for suffix, cpm, dt in CC.resolutions(PDE_CELLS_PER_MEMBER, PDE_DT):
            CC.put_study(f["analysis"], suffix, study[suffix], cpm, dt)
        meas = f["analysis"].create_group("discrete_stable")
        C.put(meas, "n", [r[0] for r in rows], "members", "ring size", "ring")
        C.put(meas, "q", [r[1] for r in rows], "rad/member", "m = 1 wave number", "ring")
        C.put(meas, "measured", np.array([r[2] for r in rows]), "1/period", "fitted rate (flapping chain)", "ring")
        C.put(meas, "exact", np.array([r[3] for r in rows]), "1/period", "chain theory", "ring")
        C.put(meas, "box", np.array([r[4] for r in rows]), "1/period", "continuum theory", "ring")


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        out.update(CC.study_headline(f["analysis"]))
        for regime in THEORY_REGIMES:
            a = f["analysis"][regime]
            for key in ("c1", "diffusion", "relaxation", "relative_speed", "threshold", "zeta",
                        "memoryless_threshold"):
                out[f"{regime}_{key}"] = float(a.attrs[key])
            q, ex = C.get(a, "q"), C.get(a, "exact_roots")[:, 0]
            qc, bx = C.get(a, "q_continuum"), C.get(a, "box_roots")[:, 0]
            i, j = int(np.argmax(ex.real)), int(np.argmax(bx.real))
            out[f"{regime}_max_growth_chain"] = float(ex.real[i])
            out[f"{regime}_q_max_growth_chain"] = float(q[i])
            out[f"{regime}_max_growth_continuum"] = float(bx.real[j])
            out[f"{regime}_q_max_growth_continuum"] = float(qc[j])
            out[f"{regime}_max_growth_taylor2"] = float(np.nanmax(C.get(a, "taylor2_rate").real))
            out[f"{regime}_max_growth_payne_whitham"] = float(np.max(C.get(a, "payne_whitham_rate").real))
            out[f"{regime}_max_growth_aw_rascle"] = float(np.max(C.get(a, "aw_rascle_rate").real))
            m = f["analysis"][f"pde_{regime}"]
            for n, s, e, b in zip(C.get(m, "n"), C.get(m, "measured"), C.get(m, "exact"), C.get(m, "box")):
                out[f"{regime}_pde_N{n}_chain_growth"] = float(e.real)
                out[f"{regime}_pde_N{n}_rel_err_vs_chain"] = float(abs(s.real - e.real) / abs(e.real))
                out[f"{regime}_pde_N{n}_rel_err_vs_continuum_theory"] = float(abs(s.real - b.real) / abs(b.real))
                out[f"{regime}_pde_N{n}_freq_rel_err_vs_chain"] = float(abs(s.imag - e.imag) / abs(e.imag))
        m = f["analysis"]["discrete_stable"]
        for n, s, e in zip(C.get(m, "n"), C.get(m, "measured"), C.get(m, "exact")):
            out[f"stable_flapping_N{n}_growth"] = float(s.real)
            out[f"stable_flapping_N{n}_freq"] = float(s.imag)
            out[f"stable_flapping_N{n}_chain_theory_growth"] = float(e.real)
            out[f"stable_flapping_N{n}_chain_theory_freq"] = float(e.imag)
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        fig, axes = C.figure(3, 1, width=4.6, height=3.8)
        for ax, regime in zip(axes[0][:2], THEORY_REGIMES):
            a = f["analysis"][regime]
            q, qc, qt = C.get(a, "q"), C.get(a, "q_continuum"), C.get(a, "q_taylor")
            ax.plot(q, C.get(a, "exact_roots")[:, 0].real, "k-", lw=2, label="chain (fl.theory)")
            ax.plot(qc, C.get(a, "box_roots")[:, 0].real, "-", color=C.COLORS[1], label="box continuum")
            ax.plot(qt, C.get(a, "taylor2_rate").real, "--", color=C.COLORS[2], label="Taylor-2 + delay")
            ax.plot(qc, C.get(a, "payne_whitham_rate").real, ":", color=C.COLORS[3], label="PW-type (local)")
            ax.plot(qc, C.get(a, "aw_rascle_rate").real, "-.", color=C.COLORS[4], label="ARZ-type (local)")
            m = f["analysis"][f"pde_{regime}"]
            ax.plot(C.get(m, "q"), C.get(m, "measured").real, "s", color=C.COLORS[1], mfc="none",
                    label="PDE simulated")
            if regime == "stable":
                d = f["analysis"]["discrete_stable"]
                ax.plot(C.get(d, "q"), C.get(d, "measured").real, "o", color="k", mfc="none",
                        label="flapping chain simulated")
            top = 1.5 * max(0.05, float(np.max(C.get(a, "exact_roots")[:, 0].real)))
            ax.set_ylim(-0.3 if regime == "stable" else -0.5, top)
            ax.axhline(0, color="#999999", lw=0.5)
            ax.set_xlabel("q (rad per member)")
            ax.set_ylabel("growth rate Re s (1/period)")
            meas = C.get(m, "measured").real
            vs_box = np.max(np.abs(meas - C.get(m, "box").real) / np.abs(C.get(m, "box").real))
            vs_chain = np.max(np.abs(meas - C.get(m, "exact").real) / np.abs(C.get(m, "exact").real))
            ax.set_title(f"{regime}: zeta = {a.attrs['zeta']:.2f}; PDE Re s vs box theory {vs_box:.2%}, "
                         f"vs chain {vs_chain:.2%}", fontsize=7)
        axes[0][0].legend(fontsize=6)
        ax = axes[0][2]
        for regime, col in zip(THEORY_REGIMES, C.COLORS):
            m = f["analysis"][f"pde_{regime}"]
            q = C.get(m, "q")
            rel = np.abs(C.get(m, "measured").real - C.get(m, "exact").real) / np.abs(C.get(m, "exact").real)
            ax.loglog(q, rel, "s-", color=col, label=f"PDE vs chain, {regime}")
        qq = np.geomspace(0.05, 1.0, 20)
        ax.loglog(qq, qq**2 / 6, "k:", label="q^2/6 (closure error)")
        ax.set_xlabel("q")
        ax.set_ylabel("relative error of Re s")
        ax.set_title("PDE (finite volumes) vs the chain's theory", fontsize=8)
        ax.legend(fontsize=7)
    C.save_figure(fig, png_path, "Dispersion: chain vs continuum vs traffic-type continua")
