"""Every thread works at any ensemble size: the kernels map their items to threads themselves.

Taichi's own CPU loop hands each thread a block of at least 512 iterations, so
an ensemble of two lockstep groups (16 formations) ran on one thread.  Wall
times are no judge on a shared machine, so the check counts each thread's CPU
time (Linux's per-thread accounting) over one launch.
"""

import os
import sys

import numpy as np
import pytest

import flonon_ti as fl
from flonon_ti import backend, ensemble

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                                reason="per-thread CPU time from /proc, and two cores")


def _thread_ticks():
    """CPU time (clock ticks) each thread of this process has used so far."""
    ticks = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except OSError:         # a thread that ended meanwhile
            continue
        ticks[tid] = int(fields[11]) + int(fields[12])      # utime + stime
    return ticks


@pytest.mark.parametrize("formations, lockstep", [(16, True), (2, False)])
def test_a_small_ensemble_keeps_two_threads_busy(monkeypatch, formations, lockstep):
    backend.init("cpu", threads=2)
    try:
        # One launch for the whole run, so that no thread takes the items of another launch.
        monkeypatch.setattr(ensemble, "FLYER_STEPS_PER_LAUNCH", 10**12)
        kw = dict(n_flyers=5, t_end=2000.0, dt=0.01, save_every=None, spacing=7 / 6,
                  phase=np.zeros((formations, 1)))
        if not lockstep:
            kw["method"] = "rk4"          # the scalar kernel: its items are formations
        problem = fl.params.build_problem(dict(kw))
        assert ensemble.lockstep_applies(problem, ensemble.DEFAULT_PHYSICS) == lockstep
        fl.simulate(**{**kw, "t_end": 1.0})           # compile
        before = _thread_ticks()
        result = fl.simulate(**kw)
        after = _thread_ticks()
    finally:
        backend.init("cpu")
    assert not result.failed.any()
    used = sorted((after[t] - before.get(t, 0) for t in after), reverse=True)
    total = sum(used)
    assert total >= 20, f"too little work to judge: {total} ticks"
    # Both workers ran: the busiest thread did at most about two thirds of it (an even split is one half).
    assert used[0] <= 0.7 * total, f"thread CPU ticks {used}"
