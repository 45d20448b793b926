"""`load_state` takes back what `state` gave, at any point of any run, and refuses a vector no run
can produce (each refusal names what is wrong); the filter is unchanged after a refusal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from estimator import OrientationFilter
from estimator import _layout as L
from replay import synthetic


@pytest.fixture(scope="module")
def saved_states():
    out = []
    for scenario in ("static", "fast-rotation", "magnetic-disturbance", "gimbal-lock"):
        rec = synthetic.generate(scenario, seed=5, duration_s=12.0)
        f = OrientationFilter()
        for part in np.array_split(np.arange(len(rec)), 7):
            f.update(rec.t[part], rec.gyr[part], rec.acc[part], rec.mag[part])
            out.append(json.loads(json.dumps(f.state)))  # as a file would hold it
    return out


def test_every_saved_state_loads_back(saved_states):
    for st in saved_states:
        g = OrientationFilter.from_state(st)
        assert g.state == st


def _with(st, index, value):
    bad = json.loads(json.dumps(st))
    bad["vector"][index] = value
    return bad


def _with_cov(st, fn):
    bad = json.loads(json.dumps(st))
    n = L.NX
    cov = np.array(bad["vector"][L.S_P : L.S_P + n * n]).reshape(n, n)
    bad["vector"][L.S_P : L.S_P + n * n] = fn(cov).ravel().tolist()
    return bad


CASES = {
    "nan quaternion": (lambda st: _with(st, L.S_Q, float("nan")), "non-finite"),
    "infinite covariance": (lambda st: _with(st, L.S_P, float("inf")), "non-finite"),
    "non-unit quaternion": (lambda st: _with(st, L.S_Q, 2.0), "unit"),
    "negative variance": (
        lambda st: _with_cov(st, lambda c: c - np.diag([5.0] + [0.0] * (L.NX - 1))),
        "positive semi-definite",
    ),
    "asymmetric covariance": (
        lambda st: _with_cov(st, lambda c: c + np.triu(np.full_like(c, 1e-3), 1)),
        "symmetric",
    ),
    "huge gyro bias": (lambda st: _with(st, L.S_B, 1e300), "gyro bias"),
    "flag of 0.5": (lambda st: _with(st, L.S_INIT, 0.5), "initialised"),
    "negative count": (lambda st: _with(st, L.S_NGAP, -3.0), "count"),
    "negative 1 sigma": (lambda st: _with(st, L.S_STD, -1.0), "1σ"),
    "a string in the vector": (lambda st: _with(st, 3, "x"), "list of numbers"),
    "params not a dict": (lambda st: {**st, "params": [1, 2]}, "params"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_a_state_no_run_can_produce_is_refused_by_name(saved_states, name):
    make, words = CASES[name]
    st = saved_states[10]
    f = OrientationFilter.from_state(saved_states[3])
    before = f.state
    with pytest.raises(ValueError, match=words):
        f.load_state(make(st))
    assert f.state == before
