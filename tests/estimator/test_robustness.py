"""The filter on sensors unlike BROAD's (issue 12): a large gyro bias, recovery from a large error.

Truth comes from the synthetic generator (exact orientation and bias) or from the construction
of the signal (a still sensor's accelerometer gives its vertical); rotations checked with scipy.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from rich.console import Console
from scipy.spatial.transform import Rotation

from estimator import OrientationFilter, smooth
from replay import formats, synthetic
from replay.runner import print_summary, replay_log

DEG = np.pi / 180.0
FS = 200.0
G0 = 9.80665  # m/s², standard gravity
SPEED_CHANGE = 2.0  # m/s, relevel_speed_change_m_s's default (docs/filter.md)
BLOCK_S = 0.06  # s, update_period_s's default
# EuRoC's ADIS16448 measured about 4.5 °/s on z (../shared/data/real/README.md)
LARGE_BIAS = np.array([1.0, -2.0, 4.5]) * DEG


def _with_bias(rec, bias):
    rec.gyr = rec.gyr + bias
    rec.gyro_bias = rec.gyro_bias + bias
    return rec


def _up_body(quat):
    """The world's +z seen in the body frame, through scipy (scalar-last)."""
    return Rotation.from_quat(quat[:, [1, 2, 3, 0]]).inv().apply([0.0, 0.0, 1.0])


def _inclination_deg(q_est, q_ref):
    return np.rad2deg(np.arccos(np.clip(np.sum(_up_body(q_est) * _up_body(q_ref), 1), -1, 1)))


def test_large_bias_on_a_still_sensor_is_found_at_the_defaults():
    rec = _with_bias(synthetic.generate("static", seed=4, duration_s=40.0), LARGE_BIAS)
    f = OrientationFilter()
    est = f.update(rec.t, rec.gyr, rec.acc)
    after = rec.t >= 30.0
    assert np.all(np.abs(est.gyro_bias[after] - rec.gyro_bias[after]) < 0.05 * DEG)
    assert np.all(_inclination_deg(est.quat[after], rec.quat[after]) < 0.5)
    assert f.counts["bias_at_bound_s"] == 0 and not est.bias_at_bound.any()


def test_large_bias_in_motion_keeps_the_tilt():
    rec = _with_bias(synthetic.generate("slow-rotation", seed=2, duration_s=60.0), LARGE_BIAS)
    for est in (
        OrientationFilter().update(rec.t, rec.gyr, rec.acc),
        smooth(rec.t, rec.gyr, rec.acc),
    ):
        incl = _inclination_deg(est.quat, rec.quat)
        assert np.sqrt(np.mean(incl[rec.t > 10.0] ** 2)) < 2.0
        assert not est.bias_at_bound.any()


def test_a_bias_beyond_its_bound_is_flagged_counted_and_summarised(tmp_path):
    rec = _with_bias(synthetic.generate("static", seed=4, duration_s=20.0), LARGE_BIAS)
    tight = {"gyro_bias_max_rad_s": 3.0 * DEG}
    f = OrientationFilter(**tight)
    est = f.update(rec.t, rec.gyr, rec.acc)
    assert est.bias_at_bound[-1] and est.bias_at_bound.mean() > 0.5
    assert f.counts["bias_at_bound_s"] > 10.0
    # the replay's summary and notes say so
    path = tmp_path / "biased.csv"
    formats.write(path, rec)
    out = replay_log(str(path), params=tight, progress=False, threads=False)
    assert out.bias_at_bound > 0.5 * out.samples
    assert any("raise gyro_bias_max_rad_s" in n for n in out.notes)
    buf = io.StringIO()
    print_summary(out, console=Console(file=buf, width=200))
    assert "gyro bias at its bound" in buf.getvalue()
    # at the defaults (10 °/s) the same log is fine and says nothing
    fine = replay_log(str(path), progress=False, threads=False)
    assert fine.bias_at_bound == 0 and not any("bound" in n for n in fine.notes)


def _wrong_then_still(angle_deg, seed=0):
    """3 s of a still sensor at `angle_deg` from the final pose about a horizontal axis, then 10 s
    still at the final pose; the gyro sees no rotation between (the filter starts far off)."""
    rng = np.random.default_rng(seed)
    axis = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
    q_wrong = Rotation.from_rotvec(np.deg2rad(angle_deg) * axis)
    q_final = Rotation.from_rotvec([0.05, -0.02, 0.3])
    bias = np.array([0.3, -0.2, 0.4]) * DEG
    parts = []
    for q, dur in ((q_wrong, 3.0), (q_final, 10.0)):
        n = int(dur * FS)
        f = q.inv().apply([0.0, 0.0, 9.81])
        acc = f + rng.normal(0, 150e-6 * 9.81 * np.sqrt(FS), (n, 3))
        gyr = bias + rng.normal(0, 0.01 * DEG * np.sqrt(FS), (n, 3))
        parts.append((gyr, acc))
    gyr = np.vstack([p[0] for p in parts])
    acc = np.vstack([p[1] for p in parts])
    return np.arange(len(gyr)) / FS, gyr, acc, q_final.inv().apply([0.0, 0.0, 1.0])


@pytest.mark.parametrize("angle_deg", [20.0, 60.0, 164.0, 180.0])
def test_a_quiet_sensor_is_relevelled_within_3_s(angle_deg):
    t, gyr, acc, up_true = _wrong_then_still(angle_deg)
    f = OrientationFilter()
    for est in (f.update(t, gyr, acc), smooth(t, gyr, acc)):
        err = np.rad2deg(np.arccos(np.clip(_up_body(est.quat) @ up_true, -1, 1)))
        quiet_from = 3.0
        assert err[t < quiet_from].min() > 0.8 * angle_deg - 5  # it was really wrong
        assert np.all(err[t >= quiet_from + 3.0] < 2.0)
        # below 90° the raised covariance lets the gravity update bring it back by itself
        n = est.releveled.sum()
        assert n == 1 if angle_deg > 90 else n <= 1
        # an error of 10° never comes with a 1σ about its axis under 3° beyond the first steady
        # block that can see it (the block holding the jump is not steady: two blocks)
        sig = _sigma_about_error_axis(est, up_true)
        late = t > quiet_from + 2 * BLOCK_S
        assert not np.any((err > 10) & (np.rad2deg(sig) < 3) & late)
    assert f.counts["relevels"] <= 1


def _sigma_about_error_axis(est, up_body):
    """1σ (rad) of the reported world covariance about the horizontal axis that takes the
    estimate's world image of the true up onto +z (scipy rotates)."""
    v = Rotation.from_quat(est.quat[:, [1, 2, 3, 0]]).apply(up_body)
    u = np.cross(v, [0.0, 0.0, 1.0])
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    return np.sqrt(np.einsum("ni,nij,nj->n", u, est.attitude_cov, u))


def _exactly_off(angle_deg, seed=0):
    """As `_wrong_then_still`, but the wrong pose is the final one turned by `angle_deg` about a
    horizontal world axis, so that the verticals differ by exactly `angle_deg`."""
    rng = np.random.default_rng(seed)
    q_final = Rotation.from_rotvec([0.05, -0.02, 0.3])
    q_wrong = Rotation.from_rotvec(np.deg2rad(angle_deg) * np.array([0.6, -0.8, 0.0])) * q_final
    parts = []
    for q, dur in ((q_wrong, 3.0), (q_final, 6.0)):
        n = int(dur * FS)
        acc = q.inv().apply([0.0, 0.0, G0]) + rng.normal(0, 150e-6 * G0 * np.sqrt(FS), (n, 3))
        gyr = np.array([0.2, 0.1, -0.3]) * DEG + rng.normal(0, 0.01 * DEG * np.sqrt(FS), (n, 3))
        parts.append((gyr, acc))
    gyr = np.vstack([p[0] for p in parts])
    acc = np.vstack([p[1] for p in parts])
    return np.arange(len(gyr)) / FS, gyr, acc, q_final.inv().apply([0.0, 0.0, 1.0])


@pytest.mark.parametrize("angle_deg", [10.0, 15.0, 20.0, 45.0, 90.0, 170.0])
def test_the_reported_sigma_covers_an_observed_disagreement_at_once(angle_deg):
    """A quiet sensor exactly angle_deg off: beyond the first steady block after the error
    appears, no sample has an error over 10° with a 1σ about its axis under 3° (causal and
    smoother). The report does not wait for the speed-change evidence; the gain does: the
    covariance that sets it (the filter's P, saved in its state) still has the tilt's 1σ of
    under 1° 0.15 s after the onset at 10-20°, while the report covers the error."""
    t, gyr, acc, up_true = _exactly_off(angle_deg)
    onset = 3.0
    f = OrientationFilter()
    for est in (f.update(t, gyr, acc), smooth(t, gyr, acc)):
        err = np.rad2deg(np.arccos(np.clip(_up_body(est.quat) @ up_true, -1, 1)))
        assert err[(t >= onset) & (t < onset + 0.1)].min() > angle_deg - 0.5  # really that far off
        sig = np.rad2deg(_sigma_about_error_axis(est, up_true))
        late = t > onset + 2 * BLOCK_S
        assert not np.any((err > 10) & (sig < 3) & late)
    if angle_deg <= 20.0:
        g = OrientationFilter()
        n = int((onset + 0.15) * FS)
        est = g.update(t[:n], gyr[:n], acc[:n])
        p = np.array(g.state["fields"]["covariance"]).reshape(16, 16)
        assert np.rad2deg(np.sqrt(max(p[0, 0], p[1, 1]))) < 1.0  # the gain has not moved
        err = np.rad2deg(np.arccos(np.clip(_up_body(est.quat[-1:]) @ up_true, -1, 1)))[0]
        assert np.rad2deg(_sigma_about_error_axis(est, up_true)[-1]) >= 0.95 * err  # the report has


@pytest.mark.parametrize("scenario", ["static", "slow-rotation", "translation", "vibration"])
def test_no_relevel_when_the_estimate_is_right(scenario):
    rec = synthetic.generate(scenario, seed=1, duration_s=40.0)
    f = OrientationFilter()
    est = f.update(rec.t, rec.gyr, rec.acc, rec.mag)
    assert f.counts["relevels"] == 0 and not est.releveled.any()
    # nor is the tilt covariance ever raised by the consistency test: the same output without it
    off = OrientationFilter(relevel_inflate_time_s=np.inf).update(rec.t, rec.gyr, rec.acc, rec.mag)
    np.testing.assert_array_equal(est.attitude_cov_packed, off.attitude_cov_packed)
    np.testing.assert_array_equal(est.quat, off.quat)


def test_a_ground_robot_driving_keeps_its_tilt_and_never_raises_its_covariance():
    """A wheeled robot's speed ramps (up to 1.5 m/s over 1-2 s, no rotation: steady blocks whose
    specific force leans by up to ~10°) are a motion, not a tilt error: the consistency test never
    raises the covariance, and the estimate stays on the exact truth. Before the speed-change
    bound the raise tripped on the ramps and the gravity update then followed the acceleration
    (this seed: causal RMSE 2.3°, 12.6° at worst; offline 1.5°, 7.5°)."""
    rec = synthetic.generate("ground-hard-iron", seed=1, duration_s=40.0)
    moving = rec.movement
    off = {"relevel_inflate_time_s": np.inf}
    runs = (
        lambda **kw: OrientationFilter(**kw).update(rec.t, rec.gyr, rec.acc),
        lambda **kw: smooth(rec.t, rec.gyr, rec.acc, **kw),
    )
    for run in runs:
        est = run()
        incl = _inclination_deg(est.quat, rec.quat)
        assert np.sqrt(np.mean(incl[moving] ** 2)) < 1.3 and incl.max() < 5.0
        np.testing.assert_array_equal(est.attitude_cov_packed, run(**off).attitude_cov_packed)


def _level_push(accel_m_s2, duration_s):
    """A level, still sensor pushed along body x at a constant `accel_m_s2` for `duration_s`
    after 3 s, then still again for 3 s (no rotation): (t, gyr, acc, onset s)."""
    rng = np.random.default_rng(3)
    t = np.arange(int((6.0 + duration_s) * FS)) / FS
    acc = np.tile([0.0, 0.0, G0], (t.size, 1))
    acc[(t >= 3.0) & (t < 3.0 + duration_s), 0] = accel_m_s2
    acc += rng.normal(0, 150e-6 * G0 * np.sqrt(FS), acc.shape)
    gyr = rng.normal(0, 0.01 * DEG * np.sqrt(FS), acc.shape)
    return t, gyr, acc, 3.0


@pytest.mark.parametrize("duration_s", [1.5, 3.0])
def test_the_covariance_is_raised_only_beyond_the_speed_change_a_motion_makes(duration_s):
    """1 m/s² held for 1.5 s is a speed change of 1.5 m/s (below the bound: no raise); held for 3 s
    the speed would change by 3 m/s, so the disagreement is taken for a tilt error about 2 s in.
    (The reset, which reads a quiet disagreement as a tilt error after relevel_time_s whatever
    the speed change, is off here: it would level onto the push 0.86 s in.)"""
    t, gyr, acc, onset = _level_push(1.0, duration_s)
    est = OrientationFilter(relevel_time_s=1e9).update(t, gyr, acc)
    ref = OrientationFilter(relevel_time_s=1e9, relevel_inflate_time_s=np.inf).update(t, gyr, acc)
    raised = np.any(est.attitude_cov_packed != ref.attitude_cov_packed, axis=1)
    if duration_s * 1.0 < SPEED_CHANGE:
        assert not raised.any()
    else:
        first = t[raised.argmax()] - onset
        assert raised.any() and SPEED_CHANGE / 1.0 - 0.1 < first < SPEED_CHANGE / 1.0 + 0.3


def test_state_of_version_4_migrates():
    rec = synthetic.generate("static", seed=1, duration_s=5.0)
    f = OrientationFilter()
    f.update(rec.t[:500], rec.gyr[:500], rec.acc[:500])
    from estimator import _layout as L
    from tests.estimator.v5_layout import old_block, v5_offset, v5_vector

    state = f.state
    vec = [float(v) for v in v5_vector(state["fields"])]
    # a version-4 vector: no slots V5_ADDED before the covariance
    cut, cov = v5_offset("bias_at_bound_s"), v5_offset("covariance")
    old = {"params": state["params"], "version": 4, "vector": vec[:cut] + vec[cov:]}
    g = OrientationFilter.from_state(old)
    assert g.counts["relevels"] == 0 and g.counts["bias_at_bound_s"] == 0
    np.testing.assert_array_equal(g.quat, f.quat)
    np.testing.assert_array_equal(old_block(g.covariance), old_block(f.covariance))
    assert not g.covariance[L.X_M : L.X_M + 3].any()  # no misalignment states then
    assert sum(L.V5_ADDED.values()) == cov - cut


@pytest.mark.parametrize("acc_mg", [0.1, 0.5, 2.0])
@pytest.mark.parametrize("gyr_dps", [0.005, 0.05])
def test_rest_adapts_to_the_noise_level(acc_mg, gyr_dps):
    """Noise densities per √Hz at 200 Hz; a still sensor's bias is within 0.05 °/s after 30 s."""
    sensor = synthetic.SensorModel().replace(
        acc_noise_density_m_s2_sqrt_hz=acc_mg * 1e-3 * 9.80665,
        gyro_noise_density_rad_s_sqrt_hz=gyr_dps * DEG,
    )
    rec = synthetic.generate("static", seed=3, duration_s=40.0, sensor=sensor)
    est = OrientationFilter().update(rec.t, rec.gyr, rec.acc)
    after = rec.t >= 30.0
    assert est.rest[after].mean() > 0.9
    assert np.all(np.abs(est.gyro_bias[after] - rec.gyro_bias[after]) < 0.05 * DEG)


@pytest.mark.parametrize("acc_mg", [0.1, 2.0])
def test_a_slow_turn_about_a_horizontal_axis_is_never_rest(acc_mg):
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 40.0, 1.0 / FS)
    w = np.array([1.0, 0.4, 0.0]) / np.linalg.norm([1.0, 0.4, 0.0]) * DEG  # 1 °/s
    q = Rotation.from_rotvec(np.outer(t, w))
    acc = q.inv().apply([0, 0, 9.80665]) + rng.normal(
        0, acc_mg * 1e-3 * 9.80665 * np.sqrt(FS), (t.size, 3)
    )
    gyr = (
        w + np.array([0.2, -0.1, 0.3]) * DEG + rng.normal(0, 0.02 * DEG * np.sqrt(FS), (t.size, 3))
    )
    est = OrientationFilter().update(t, gyr, acc)
    assert not est.rest.any()


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_motion_that_starts_smoothly_is_not_taken_for_gyro_bias(seed):
    """A quiet (industrial-grade) gyro at rest, then a motion whose rate ramps up smoothly: the
    rest detector still says rest for its first tenths of a second, and the zero-rate update must
    not read that rate as bias (without the rest gate: 0.05-0.17 °/s off on some axis, 1-3x the
    sensor's whole bias, held for minutes by the quiet gyro's tiny update variance)."""
    sensor = synthetic.SensorModel().replace(
        gyro_noise_density_rad_s_sqrt_hz=0.003 * DEG,
        gyro_bias_sigma_rad_s=0.05 * DEG,
        gyro_bias_random_walk_rad_s_sqrt_s=2e-6,
    )
    rec = synthetic.plan("translation", seed=seed, duration_s=30.0).record(seed=seed, sensor=sensor)
    est = OrientationFilter().update(rec.t, rec.gyr, rec.acc, rec.mag)
    moving = (rec.t > 4.0) & (rec.t < 12.0)
    assert rec.movement[moving].all() and est.rest.any()
    err = np.abs(est.gyro_bias[moving] - rec.gyro_bias[moving])
    assert err.max() < 0.03 * DEG
