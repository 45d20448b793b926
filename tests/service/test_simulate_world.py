"""`--simulate`'s world loops without a jump in its truth (issue 12, item 5)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from estimator import OrientationFilter
from replay import synthetic
from service.simulate import SimulatedSource, there_and_back


def _rot(q):
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def test_the_loop_is_continuous_and_its_gyro_integrates_to_its_truth():
    rec = synthetic.generate("slow-rotation", seed=5, duration_s=20.0)
    loop = there_and_back(rec)
    n = len(rec.t)
    assert len(loop.t) == 2 * n - 1 and np.all(np.diff(loop.t) > 0)
    # the loop ends where it began, so wrapping it (period = its span) is continuous
    assert (_rot(loop.quat[-1]) * _rot(loop.quat[0]).inv()).magnitude() < 1e-12
    # the reversed half's gyro (less the true bias) integrates to its truth (scipy, independent)
    half = slice(n - 1, None)
    w = (loop.gyr - loop.gyro_bias)[half]
    dt = np.diff(loop.t[half])
    r = _rot(loop.quat[n - 1])
    worst = 0.0
    for k in range(len(dt)):
        r = r * Rotation.from_rotvec(w[k + 1] * dt[k])
        if k % 200 == 0:
            worst = max(worst, (r * _rot(loop.quat[n + k]).inv()).magnitude())
    assert np.rad2deg(worst) < 1.0  # the sensor model's scale and noise, not a mismatch


def test_the_displayed_truth_never_jumps_across_the_wrap():
    rec = synthetic.generate("slow-rotation", seed=5, duration_s=20.0)
    loop = there_and_back(rec)
    src = SimulatedSource(None, None, loop, t0_s=0.0)
    span = loop.t[-1] - loop.t[0]
    times = np.arange(0.0, 2.5 * span, 0.01)
    qs = np.array([src.truth(round(t * 1e9)) for t in times])
    step = (_rot(qs[1:]) * _rot(qs[:-1]).inv()).magnitude()
    # 10 ms apart: never more than the scenario's peak rate allows (~120 °/s -> 1.2°)
    assert np.rad2deg(step.max()) < 2.0


def test_the_filter_follows_the_world_over_several_loops():
    rec = synthetic.generate("slow-rotation", seed=5, duration_s=20.0)
    loop = there_and_back(rec)
    span = loop.t[-1] - loop.t[0]
    t = np.concatenate([loop.t[:-1] + k * span for k in range(3)])
    gyr = np.vstack([loop.gyr[:-1]] * 3)
    acc = np.vstack([loop.acc[:-1]] * 3)
    truth = np.vstack([loop.quat[:-1]] * 3)
    est = OrientationFilter().update(t, gyr, acc)
    up_e = _rot(est.quat).inv().apply([0, 0, 1])
    up_t = _rot(truth).inv().apply([0, 0, 1])
    incl = np.rad2deg(np.arccos(np.clip(np.sum(up_e * up_t, 1), -1, 1)))
    assert incl[t > 5.0].max() < 3.0
