"""Continuum vs chain: AC forcing of the leader, spatial growth per member.

A force ``a_AC cos(2 pi f_AC t)`` on the leader (``fl.AC`` with phase ``-pi/2``:
no net impulse, hence no drifting displacement to leak into the lock-in); after the transient each member
oscillates at ``omega = 2 pi f_AC`` with amplitude ``~ exp(kappa n)``.  The chain's
rate is ``kappa = ln|H(i omega)|`` (``fl.theory.transfer_function``); the box
continuum's is ``2 Re[(H - 1)/(H + 1)]`` (``continuum.linear.open_spatial_rate``):
equal while the phase lag per member is small, apart as it nears pi (a short
wave, which the continuum puts at ``q -> inf``).

* ``stable`` regime, chains of ``N``: a sweep of ``f_AC``; the flapping chain as an
  ensemble (one formation per frequency plus an unforced twin, subtracted), the
  PDE one run per frequency.  Amplitudes by least-squares lock-in over the last
  ``WINDOW`` periods (with a linear trend); ``kappa`` fitted over members
  ``FIT_MEMBERS``.
* ``baseline`` regime, six members, ``f_AC`` around the bond's resonance: the gain
  per member (2.5 for the chain at its peak).  The baseline continuum is also
  unstable at short label scales (its zig-zag mode sits at ``q = inf``, see
  ``DERIVATION.md``), so its window is short, and it is run at one cell per
  member, which cuts its label wave numbers at ``pi``.

Where the phase lag per member approaches pi the continuum's own answer is a
label scale far below one member, so the PDE's fitted ``kappa`` there depends on
``dn`` (it is not converged) and departs from both theories; only the band where
the two theories agree is a faithful continuum regime.
"""

from __future__ import annotations

import numpy as np

from . import _common as C
from . import continuum_common as CC

NAME = "continuum_ac"

# ------------------------------------------------------------------ parameter block
# sizes: full / quick / smoke
N = (200, 60, 20)
# cycles per period; the lock-in window holds at least three cycles of the lowest
FREQUENCIES = (np.linspace(0.02, 0.26, 9), np.array([0.06, 0.1, 0.16, 0.24]), np.array([0.16]))
AMPLITUDE = 0.002                     # F0
PHASE = -np.pi / 2                    # force a cos(2 pi f t): no net impulse, so no drifting shift
T_END = (300.0, 110.0, 40.0)
WINDOW = (150.0, 50.0, 20.0)
FIT_MEMBERS = (2, 16)
DT_DISCRETE = 0.01
SAVE_DISCRETE = 0.1
DT_CONTINUUM = 0.05
# Resolution (the study: /analysis/resolution, JSON _2x_cells/_2x_steps).  The response
# decays by up to e^1.8 per member in the headline band, so 16 cells per member: at full
# size 16 -> 32 cells and dt 0.05 -> 0.025 move every headline rate by at most 0.26 %.
CELLS_PER_MEMBER = 16
RESOLUTION_REASON = ("16 cells per member: the headline responses decay by up to e^1.8 per member; "
                     "16 -> 32 cells and dt 0.05 -> 0.025 move every headline kappa by at most 0.26 %")
# The baseline continuum is absolutely unstable at the label scale (DERIVATION.md Sec. 8.2):
# its response depends on the grid at any resolution (1 -> 2 cells: kappa 0.74 -> 0.85 at
# f_AC = 0.4).  One cell per member cuts its label wave numbers at pi; the study records
# how far these numbers are from converged (resolution_max_change_rel_baseline).
CELLS_BASE, DT_BASE = 1, 0.02
# Which PDE rates are headlines: those of the stable regime where the continuum's theory
# decays by less than e^2 per member.  A faster response (near and past the chain's
# resonance: theory 2.6-6.6 e-folds per member at f_AC >= 0.17) falls to the PDE's
# round-off floor, about e^-18 below the leader, within two or three members, so the fit
# window holds hardly any signal: its rate moves up to 165 % on refinement (full size),
# or stays put at half the theory's (f_AC = 0.20: -3.33 against -6.63).
# Those rates, and the baseline's, stay in the file and the figure, not in the headline.
KAPPA_RESOLVED = 2.0
# The PDE runs are analysed at every 0.1-period save but stored at one in ten (once a
# period): at 16 and 32 cells per member the full record filled 2.9 GB at full size.
STORED_EVERY = 10
N_BASE = 6
FREQ_BASE = (np.array([0.3, 0.4, 0.45, 0.5, 0.6]), np.array([0.4, 0.47]), np.array([0.4]))
AMP_BASE = 1e-5
T_BASE = 30.0
WINDOW_BASE = 14.0


def _fit_kappa(amp, members):
    # A fast-decaying response meets a floor (the start-up transient's slow tail, then
    # round-off) within a few members: fit only down to its first minimum.
    lo, hi = FIT_MEMBERS
    a = np.abs(amp)
    window = (members >= lo) & (members <= hi) & np.isfinite(a)
    idx = np.nonzero(window)[0]
    if idx.size < 3:
        return float("nan")
    stop = idx[np.argmin(a[idx])] if a[idx[-1]] < a[idx[0]] else idx[-1]
    sel = window & (members <= members[stop]) & (a > 0)
    if sel.sum() < 3:
        sel = window & (members <= members[idx[2]])
    return float(np.polyfit(members[sel], np.log(np.abs(amp[sel])), 1)[0])


def run(path, quick=False, smoke=False):
    import flonon_ti as fl
    from flonon_ti.continuum import linear as L

    k = C.size_index(quick, smoke)
    n, freqs, t_end, window = N[k], FREQUENCIES[k], T_END[k], WINDOW[k]
    params = dict(regime=CC.STABLE, n=n, frequencies=freqs, amplitude=AMPLITUDE, t_end=t_end,
                  window=window, fit_members=FIT_MEMBERS, phase=PHASE, dt_discrete=DT_DISCRETE, dt_continuum=DT_CONTINUUM,
                  cells_per_member=CELLS_PER_MEMBER, resolution_reason=RESOLUTION_REASON,
                  cells_base=CELLS_BASE, dt_base=DT_BASE, baseline=CC.BASELINE, n_base=N_BASE,
                  freq_base=FREQ_BASE[k], amp_base=AMP_BASE, t_base=T_BASE, window_base=WINDOW_BASE)
    with CC.output_file(path, experiment=NAME, quick=quick, smoke=smoke, parameters=params,
                        description="AC forcing of the leader: spatial growth, chain vs continuum") as f:
        study = {suffix: {} for suffix, _, _ in CC.RESOLUTIONS}
        for regime_name, regime, nn, fr, amp0, te, win, cpm, dtc in (
                ("stable", CC.STABLE, n, freqs, AMPLITUDE, t_end, window, CELLS_PER_MEMBER, DT_CONTINUUM),
                ("baseline", CC.BASELINE, N_BASE, FREQ_BASE[k], AMP_BASE, T_BASE, WINDOW_BASE, CELLS_BASE, DT_BASE)):
            model = CC.continuum_model(regime)
            lat, chain = model.lattice(), model.linear_chain()
            e = fr.size
            amps = np.append(np.full(e, amp0), 0.0)
            fr_all = np.append(fr, fr[0])
            res = fl.simulate(n_flyers=nn, t_end=te, dt=DT_DISCRETE, save_every=SAVE_DISCRETE,
                              spacing=lat.spacing, forcing=(fl.AC(1, amps, fr_all, PHASE),),
                              **CC.discrete_kwargs(regime))
            C.put_result(f["discrete"].create_group(regime_name), res,
                         description="one formation per frequency; the last is the unforced twin")
            members = np.arange(1, nn + 1, dtype=float)
            a = f["analysis"].create_group(regime_name)
            sel = res.t >= te - win
            disc = np.full((e, nn), np.nan + 0j)
            for j, fa in enumerate(fr):
                disc[j] = CC.lockin(res.t[sel], (res.X[j] - res.X[-1])[sel], 2 * np.pi * fa, axis=0)
            for suffix, c_cells, c_dt in CC.resolutions(cpm, dtc):
                cont = _continuum_amplitudes(f, regime_name, model, nn, fr, amp0, te, win, c_cells, c_dt, suffix)
                C.put(a, "continuum_amplitude" + suffix, cont, "A", "lock-in amplitude of X - X* (PDE)",
                      "freq, member")
                kc = [_fit_kappa(cont[j], members) for j in range(e)]
                C.put(a, "kappa_continuum" + suffix, kc, "1/member", "fitted (PDE)", "freq")
                for j, fa in enumerate(fr):
                    study[suffix][f"{regime_name}_f{fa:.3f}_kappa_continuum_sim"] = kc[j]
            C.put(a, "frequency", fr, "1/period", "f_AC", "freq")
            C.put(a, "discrete_amplitude", disc, "A", "lock-in amplitude of dX_n (chain)", "freq, member")
            omega = 2 * np.pi * fr
            C.put(a, "kappa_chain_theory", L.open_spatial_rate(omega, chain, "exact"), "1/member",
                  "ln|H(i omega)|", "freq")
            C.put(a, "kappa_continuum_theory", L.open_spatial_rate(omega, chain, "box"), "1/member",
                  "2 Re[(H-1)/(H+1)]", "freq")
            C.put(a, "kappa_taylor2_theory", L.open_spatial_rate(omega, chain, "taylor2"), "1/member",
                  "second-order Taylor closure", "freq")
            C.put(a, "kappa_discrete", [_fit_kappa(disc[j], members) for j in range(e)], "1/member",
                  "fitted (flapping chain)", "freq")
            phase = -np.angle(L.transfer_per_member(omega, chain))
            C.put(a, "phase_per_member", np.mod(phase, 2 * np.pi), "rad", "chain's phase lag per member", "freq")
            wf = np.linspace(0.002, 1.5 * max(fr.max(), 0.05), 200)
            C.put(a, "f_fine", wf, "1/period", "fine frequency grid", "fine")
            C.put(a, "kappa_chain_fine", L.open_spatial_rate(2 * np.pi * wf, chain, "exact"), "1/member", "", "fine")
            C.put(a, "kappa_continuum_fine", L.open_spatial_rate(2 * np.pi * wf, chain, "box"), "1/member", "", "fine")
        for suffix, cpm, dtc in CC.resolutions(CELLS_PER_MEMBER, DT_CONTINUUM):
            CC.put_study(f["analysis"], suffix, study[suffix], cpm, dtc)


def _continuum_amplitudes(f, regime_name, model, nn, fr, amp0, te, win, cpm, dtc, suffix):
    """Lock-in amplitudes (freq, member) of the PDE's ``X - X*`` at one resolution."""
    import flonon_ti as fl
    from flonon_ti.continuum.solver import Grid, solve
    lat = model.lattice()
    members = np.arange(1, nn + 1, dtype=float)
    cont = np.full((fr.size, nn), np.nan + 0j)
    for j, fa in enumerate(fr):
        cres = solve(model, Grid(nn, "open", cpm), te, dtc, save_every=0.1, forcing=fl.AC(1, amp0, fa, PHASE))
        CC.put_continuum(f["continuum"].create_group(f"{regime_name}_{j}{suffix}"), cres,
                         description=f"PDE, f_AC = {fa}, {cpm} cells per member, dt {dtc}", every=STORED_EVERY)
        csel = cres.t >= te - win
        cdx = np.concatenate([(cres.leader_position - lat.speed * cres.t)[:, None],
                              cres.at_members(cres.displacement, members[1:])], axis=1)
        if cres.status == "ok":
            cont[j] = CC.lockin(cres.t[csel], cdx[csel], 2 * np.pi * fa, axis=0)
    return cont


def _max_change(out, prefix, exclude=()):
    """Largest relative change on refinement among the study keys starting with ``prefix``."""
    worst = 0.0
    for key in (k for k in out if k.startswith(prefix) and k.endswith("_kappa_continuum_sim") and k not in exclude):
        for suffix in ("_2x_cells", "_2x_steps"):
            a, b = out[key], out[key + suffix]
            if np.isfinite(a) or np.isfinite(b):
                worst = max(worst, abs(b - a) / abs(a) if np.isfinite(b - a) else np.inf)
    return float(worst)


def _resolved_keys(analysis):
    """The study keys that are headlines: stable frequencies whose theory decays slower than KAPPA_RESOLVED."""
    a = analysis["stable"]
    return {f"stable_f{fa:.3f}_kappa_continuum_sim"
            for fa, k in zip(C.get(a, "frequency"), C.get(a, "kappa_continuum_theory")) if abs(k) < KAPPA_RESOLVED}


def headline(h5_path):
    import h5py
    out = {}
    with h5py.File(h5_path, "r") as f:
        resolved = _resolved_keys(f["analysis"])
        out.update(CC.study_headline(f["analysis"], include=lambda key: key in resolved))
        every = CC.study_headline(f["analysis"])
        # Not headlines, named as such: how far the other PDE rates move on refinement.
        out["stable_unresolved_max_change_rel"] = _max_change(every, "stable_", exclude=resolved)
        out["baseline_continuum_not_converged_max_change_rel"] = _max_change(every, "baseline_")
        out["stable_f_max_resolved"] = max((float(k.split("_f")[1].split("_")[0]) for k in resolved), default=np.nan)
        for regime in ("stable", "baseline"):
            a = f["analysis"][regime]
            fr = C.get(a, "frequency")
            kd = C.get(a, "kappa_discrete")
            td, tc = C.get(a, "kappa_chain_theory"), C.get(a, "kappa_continuum_theory")
            for j, fa in enumerate(fr):
                tag = f"{regime}_f{fa:.3f}"
                out[f"{tag}_kappa_chain_sim"] = float(kd[j])
                out[f"{tag}_kappa_chain_theory"] = float(td[j])
                out[f"{tag}_kappa_continuum_theory"] = float(tc[j])
            if regime == "stable":
                # lowest frequency where the continuum's theory is 10 % off the chain's
                ff, kf, cf = C.get(a, "f_fine"), C.get(a, "kappa_chain_fine"), C.get(a, "kappa_continuum_fine")
                bad = np.abs(cf - kf) > 0.1 * np.abs(kf)
                out["stable_f_continuum_10pct_off"] = float(ff[np.argmax(bad)]) if bad.any() else float("nan")
            else:
                out["baseline_peak_gain_chain_theory"] = float(np.exp(np.nanmax(C.get(a, "kappa_chain_fine"))))
                out["baseline_peak_gain_continuum_theory"] = float(np.exp(np.nanmax(C.get(a, "kappa_continuum_fine"))))
                out["baseline_peak_gain_chain_sim"] = float(np.exp(np.nanmax(kd)))
    return out


def plot(h5_path, png_path):
    import h5py
    with h5py.File(h5_path, "r") as f:
        fig, axes = C.figure(3, 1, width=4.6, height=3.6)
        for ax, regime in zip(axes[0][:2], ("stable", "baseline")):
            a = f["analysis"][regime]
            ff = C.get(a, "f_fine")
            ax.plot(ff, C.get(a, "kappa_chain_fine"), "k-", label="chain theory ln|H|")
            ax.plot(ff, C.get(a, "kappa_continuum_fine"), "-", color=C.COLORS[1], label="continuum theory")
            fr = C.get(a, "frequency")
            ax.plot(fr, C.get(a, "kappa_discrete"), "o", color="k", mfc="none", label="flapping chain")
            ax.plot(fr, C.get(a, "kappa_continuum"), "s", color=C.COLORS[1], mfc="none", label="PDE")
            ax.axhline(0, color="#999999", lw=0.5)
            lo = np.nanmin(C.get(a, "kappa_chain_fine"))
            hi = np.nanmax(C.get(a, "kappa_chain_fine"))
            ax.set_ylim(min(lo, -0.05) * 1.6, max(hi, 0.05) * 1.6)
            ax.set_xlabel("f_AC (per flapping period)")
            ax.set_ylabel("kappa (e-folds per member)")
            dev_c = np.nanmax(np.abs(C.get(a, "kappa_continuum") - C.get(a, "kappa_continuum_theory")))
            dev_d = np.nanmax(np.abs(C.get(a, "kappa_discrete") - C.get(a, "kappa_chain_theory")))
            ax.set_title(f"{regime}: max |PDE - continuum theory| = {dev_c:.3f}\n"
                         f"max |chain - chain theory| = {dev_d:.3f} (per member)", fontsize=7)
        axes[0][0].legend(fontsize=7)
        ax = axes[0][2]
        a = f["analysis"]["stable"]
        d, c = C.get(a, "discrete_amplitude"), C.get(a, "continuum_amplitude")
        m = np.arange(1, d.shape[1] + 1)
        for j in range(0, d.shape[0], max(1, d.shape[0] // 4)):
            ax.semilogy(m, np.abs(d[j]), "-", color=C.COLORS[j % 8], label=f"chain f={C.get(a, 'frequency')[j]:.2f}")
            ax.semilogy(m, np.abs(c[j]), "--", color=C.COLORS[j % 8])
        ax.set_xlim(1, 40)
        ax.set_xlabel("member n")
        ax.set_ylabel("|amplitude of the displacement response| (A)")
        ax.set_title("solid: chain (kicked - twin), dashed: PDE (X - X*)", fontsize=7)
        ax.legend(fontsize=6)
    C.save_figure(fig, png_path, "AC forcing of the leader: spatial growth per member")
