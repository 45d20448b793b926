"""The kernel's per-sample loop allocates nothing: numba's NRT allocation counters (enabled with
NUMBA_NRT_STATS=1, in a fresh process) move by the same count for a chunk of 100 samples as for one
of 6,000, causal (6D, 9D) and smoothed; only the per-call boxing of the arguments allocates."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import json
import numpy as np
from numba.core.runtime import rtsys
from estimator import OrientationFilter, smooth
from replay import synthetic

rec = synthetic.generate("magnetic-disturbance", seed=1, duration_s=30.0)

def allocs(fn):
    a = rtsys.get_allocation_stats().alloc
    fn()
    return rtsys.get_allocation_stats().alloc - a

out = {}
for mag in (False, True):
    for n in (100, 6000):
        m = rec.mag[:n] if mag else None
        f = OrientationFilter()
        f.update(rec.t[:10], rec.gyr[:10], rec.acc[:10], None if m is None else m[:10])
        out[f"causal {mag} {n}"] = allocs(
            lambda: f.update(rec.t[10:n], rec.gyr[10:n], rec.acc[10:n], None if m is None else m[10:])
        )
        out[f"smooth {mag} {n}"] = allocs(lambda: smooth(rec.t[:n], rec.gyr[:n], rec.acc[:n], m))
print(json.dumps(out))
"""


def test_the_per_sample_loop_allocates_nothing():
    env = {**os.environ, "NUMBA_NRT_STATS": "1", "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    counts = json.loads(res.stdout.strip().splitlines()[-1])
    for kind in ("causal", "smooth"):
        for mag in (False, True):
            short, long = counts[f"{kind} {mag} 100"], counts[f"{kind} {mag} 6000"]
            assert short == long, (kind, mag, counts)
    assert counts["causal False 6000"] < 50  # a handful per call, not per sample or block
