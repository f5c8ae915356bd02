"""Your own chain against the continuum: a kick on the leader of 40 flyers, both ways.

Run: ``python examples/continuum_vs_chain.py`` (about ten seconds).

The chain is solved by ``fl.simulate``, the density-field continuum by
``flonon_ti.continuum.solve`` for the same dimensionless groups; both start on
the lattice and the leader gets the same impulse.  Before anything runs, the
long-wave analysis (``continuum.long_wave``) says whether the continuum is a
well-posed description of this chain: with ``D < 0`` (the paper's baseline,
f tau = inf) long waves grow and the continuum amplifies what the chain does,
so the script warns.
"""

import warnings

import numpy as np

import flonon_ti as fl
from flonon_ti import continuum

# A chain that the continuum describes well: M* = 0.1 and a decaying wake (f tau = 0.5).
GROUPS = dict(m_star=0.1, re_f=1500.0, a_star=0.375)
F_TAU = 0.5
N, T_END = 40, 60.0
KICK = fl.Impulse(1, -0.05, 5.0, 2.0, 0.5)          # a backward kick on the leader, in F0 x periods
WATCH = [2, 5, 10, 20]                                # members whose spacing is compared
SAVE = 0.05                                           # 20 saves a period: period means resolve the kick

model = continuum.Model(**GROUPS, f_tau=F_TAU)
waves = continuum.long_wave(model.linear_chain())
if waves.diffusion < 0:
    warnings.warn(f"the continuum is ill-posed for this chain: long waves grow (D = {waves.diffusion:.3g} < 0, "
                  f"threshold gamma^2/2K = {waves.threshold:.3g} < 1); compare over short times only")
lattice = model.lattice()

chain = fl.simulate(n_flyers=N, t_end=T_END, dt=0.01, save_every=SAVE, tau=F_TAU, spacing=lattice.spacing,
                    forcing=(KICK,), **GROUPS)
field = continuum.solve(model, continuum.Grid(N, "open", cells_per_member=4), T_END, dt=0.05, save_every=SAVE,
                        forcing=(KICK,))
print(f"chain: {chain.status[0]}; continuum: {field.status}; long-wave speed c1 = {waves.c1:.3f} members/period")


def period_means(values):
    """(periods, k) means over each flapping period of saves every SAVE (the chain flaps; the field does not)."""
    per = round(1.0 / SAVE)
    usable = (values.shape[0] - 1) // per * per
    return values[1:usable + 1].reshape(-1, per, values.shape[1]).mean(axis=1)


s_chain = period_means(chain.spacing[0][:, [m - 1 for m in WATCH]])     # S_n = g_n f / U_{n-1}
s_field = period_means(field.at_members(field.spacing, WATCH))
steady = period_means(fl.simulate(n_flyers=N, t_end=T_END, dt=0.01, save_every=SAVE, tau=F_TAU,
                                  spacing=lattice.spacing, **GROUPS).spacing[0][:, [m - 1 for m in WATCH]])
for k, member in enumerate(WATCH):
    dip_chain = s_chain[:, k] - steady[:, k]          # the kick's wave: the same chain unkicked subtracted
    dip_field = s_field[:, k] - lattice.spacing
    print(f"member {member:2d}: the kick's largest change of the period-mean S: chain {np.max(np.abs(dip_chain)):.4f} "
          f"(period {np.argmax(np.abs(dip_chain)) + 1}), continuum {np.max(np.abs(dip_field)):.4f} "
          f"(period {np.argmax(np.abs(dip_field)) + 1})")
