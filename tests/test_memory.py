"""10^5 formations of 10 flyers fit in a few GB (measured, in a fresh process).

At dt = 0.02 and separation_spacing = 1.5 each flyer keeps L = 95 knots of
48 B (X, U, theta, rate, cos and sin of theta) and 200 B more: 4.8 GB.
"""

import json
import subprocess
import sys

SCRIPT = r"""
import json, resource
import numpy as np
import flonon_ti as fl
from flonon_ti.params import build_problem
fl.init("cpu")
kw = dict(n_flyers=10, t_end=0.2, dt=0.02, save_every=None, separation_spacing=1.5,
          m_star=np.full(100_000, 0.16), spacing=7 / 6)
estimate = build_problem(kw).memory_bytes()
res = fl.simulate(**kw)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"estimate": estimate, "peak": peak, "ok": int(np.sum(res.status == "ok"))}))
"""


def test_hundred_thousand_formations_of_ten_fit_in_a_few_gigabytes():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    numbers = json.loads(out.stdout.strip().splitlines()[-1])
    assert numbers["ok"] == 100_000
    gib = 2**30
    assert numbers["estimate"] < 4.5 * gib                       # the documented budget
    assert numbers["peak"] < numbers["estimate"] + 1.5 * gib     # the process, Python and Taichi included
