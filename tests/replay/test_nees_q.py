"""The replica of PX4's Q attitude estimator (`benchmarks/_px4_q.py`) and the model of the PX4
log's NEES expectation (`benchmarks/_nees_q.py`), against independent truths: the log's own
`vehicle_attitude` (PX4's estimator ran on board), the complementary filter's closed-form
variance on a still sensor, a known white-noise density, and a still truth with a known
accelerometer bias."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from benchmarks import _nees_q as NQ
from benchmarks._px4_q import QParams, q_estimator
from tests.real_data import REAL

G = 9.80665
PX4 = REAL / "px4_sample.ulg"
needs_log = pytest.mark.skipif(not PX4.exists(), reason=f"{PX4} absent (../shared not here)")

# measured (docs/filter.md): tilt RMS 0.0065°, max 0.079° over 6459 stamps. The bound is ~3x the
# RMS and ~2.5x the max; every plainly wrong replica below misses it by 6x or more.
RMS_MEASURED_DEG, RMS_DEG, MAX_DEG = 0.0065, 0.02, 0.2


@pytest.fixture(scope="module")
def log():
    return NQ.load(PX4)


@needs_log
def test_the_replica_follows_the_logs_vehicle_attitude(log):
    """Started from PX4's state at its first logged attitude, the replica stays within the bound
    of PX4's own output for the 69 s of the log, through the turns of up to 190 °/s."""
    r = NQ.replica_vs_log(log)
    assert r["n"] > 6000
    assert r["rms"] < RMS_DEG and r["max"] < MAX_DEG, r
    assert r["yaw_rms"] < 0.05, r  # the magnetometer's heading correction too


@needs_log
@pytest.mark.parametrize(
    "wrong",
    ["no gyro-bias term", "no bias at the start", "no gyro low-pass", "accelerometer sign", "FLU"],
)
def test_a_plainly_wrong_replica_misses_the_bound(log, wrong):
    kw = {
        "no gyro-bias term": {"params": replace(log.params, w_gyro_bias=0.0)},
        "no bias at the start": {"bias0": np.zeros(3)},
        "no gyro low-pass": {"params": replace(log.params, gyr_lp_hz=0.0)},
        "accelerometer sign": {"_acc_sign": -1.0},
        "FLU": {"frd": False},  # our frames fed to PX4's
    }[wrong]
    r = NQ.replica_vs_log(log, **kw)
    assert r["rms"] > 6 * RMS_MEASURED_DEG or r["max"] > 2 * MAX_DEG, r
    assert not (r["rms"] < RMS_DEG and r["max"] < MAX_DEG), r


@needs_log
def test_the_logs_parameters_are_read(log):
    """ATT_* as PX4's parameter list in the log holds them (pyulog), not the replica's defaults."""
    from pyulog import ULog

    p = ULog(str(PX4), ["vehicle_attitude"]).initial_parameters
    assert log.params.w_acc == pytest.approx(p["ATT_W_ACC"])
    assert log.params.w_gyro_bias == pytest.approx(p["ATT_W_GYRO_BIAS"])
    assert log.params.bias_max == pytest.approx(p["ATT_BIAS_MAX"])
    assert log.boot_s > 100  # the log starts 112.6 s after boot: PX4's estimator had settled


def _still_tilt_variance(p: QParams, gyr_density, acc_density, seconds, seed, gyr_bias=0.0):
    """Per-axis variance (rad²) of the replica's tilt error on a still, level sensor (body FRD),
    white noise at the densities given (rad/s/√Hz, m/s²/√Hz), after a 100 s start."""
    rng = np.random.default_rng(seed)
    dt = 0.004
    n = int(seconds / dt)
    t = np.arange(n) * dt
    gyr = gyr_bias + rng.standard_normal((n, 3)) * gyr_density / math.sqrt(dt)
    acc = np.array([0.0, 0.0, -G]) + rng.standard_normal((n, 3)) * acc_density / math.sqrt(dt)
    q, _ = q_estimator(t, gyr, acc, None, p)
    w, x, y, z = q[t > 100].T
    down = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x)], 1)  # ≈ the two tilt angles
    return float(np.mean(down**2))


def test_still_sensor_matches_the_first_order_complementary_filter():
    """Without the bias term the loop is ė = −k e + n_g + k n_a: variance k σ_a²/2 + σ_g²/(2k)
    per axis (σ_a the accelerometer's density over g), both terms of similar size here. 3000 s
    with a 5 s correlation time: the estimate's 1σ is ~6 %; tolerance 20 %."""
    k, sg, sa = 0.2, 3e-4, 0.015
    p = QParams(w_acc=k, w_gyro_bias=0.0)
    expected = k * (sa / G) ** 2 / 2 + sg**2 / (2 * k)
    got = _still_tilt_variance(p, sg, sa, 3000.0, seed=1)
    assert got == pytest.approx(expected, rel=0.2)


def test_still_sensor_with_the_bias_term_matches_the_lyapunov_solution():
    """With the bias term the loop has a second state, the residual bias β: ė = β − k e + n_g +
    k n_a, β̇ = −k_i (e − n_a), k_i = ATT_W_ACC · ATT_W_GYRO_BIAS (the bias integrates the whole
    correction). Its stationary covariance (scipy's Lyapunov solver) against the replica's, a
    constant gyro bias of 0.3 °/s removed by the loop; tolerance 20 % (5000 s; seeds 2 and 3 land
    within 2 %). The bias gain 0.5 (the log's is 0.1) makes the loop underdamped, so the answer
    is 2.3x the first-order one."""
    k, kb, sg, sa = 0.2, 0.5, 3e-4, 0.015
    ki = k * kb
    a = np.array([[-k, 1.0], [-ki, 0.0]])
    b = np.array([[1.0, k], [0.0, ki]])
    q = np.diag([sg**2, (sa / G) ** 2])
    expected = solve_continuous_lyapunov(a, -b @ q @ b.T)[0, 0]
    p = QParams(w_acc=k, w_gyro_bias=kb)
    got = _still_tilt_variance(p, sg, sa, 5000.0, seed=2, gyr_bias=math.radians(0.3))
    assert got == pytest.approx(expected, rel=0.2)
    # and not the first-order figure, which it exceeds by the integral's overshoot
    first_order = k * (sa / G) ** 2 / 2 + sg**2 / (2 * k)
    assert got > 1.8 * first_order


def test_noise_density_of_white_noise():
    """The 1 s block estimator returns the density white noise was made with (within 15 %: 600
    blocks), also when a slow drift is added."""
    rng = np.random.default_rng(3)
    dt, density = 0.004, np.array([1e-3, 2e-3, 4e-3])
    t = np.arange(int(600 / dt)) * dt
    x = rng.standard_normal((len(t), 3)) * density / math.sqrt(dt) + 1e-4 * t[:, None]
    got = NQ.noise_densities(t, x, np.ones(len(t), bool))
    np.testing.assert_allclose(got, density, rtol=0.15)


def test_a_shared_accelerometer_bias_cancels_in_ours_minus_the_replica():
    """A still truth with a 0.05 m/s² horizontal accelerometer bias (0.29° of tilt): ours and the
    replica are both off the truth by about that, ours − replica is much smaller (the
    cancellation the model is for)."""
    n = 30000  # 120 s at 250 Hz
    t = np.arange(n) * 0.004
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    truth = NQ.Truth(
        t, q, np.zeros((n, 3)), np.tile([0.0, 0.0, G], (n, 1)), np.tile([0.2, 0.0, -0.4], (n, 1))
    )
    sensor = NQ.Sensor(
        gyr_density=np.full(3, 7e-5),
        acc_density=np.full(3, 1.3e-3),
        mag_std=np.full(3, 0.005),
        gyr_bias=np.zeros(3),
        acc_bias_std=0.0,
    )
    ref_i = np.arange(5000, n, 3)
    bias = np.array([0.05, 0.0, 0.0])
    r = NQ.run_seed(truth, sensor, QParams(), 30.0, ref_i, seed=0, prior=0.05, acc_bias=bias)
    tilt = math.degrees(0.05 / G)
    for kind in ("causal", "offline"):
        e = np.degrees(np.linalg.norm(r[kind]["e"], axis=1))
        d = np.degrees(np.linalg.norm(r[kind]["d"], axis=1))
        assert np.median(e) == pytest.approx(tilt, rel=0.2)
        assert np.median(d) < 0.1 * tilt
    assert np.median(np.degrees(np.linalg.norm(r["e_ref"], axis=1))) == pytest.approx(tilt, rel=0.2)


@needs_log
def test_the_report_gives_observed_expected_and_their_ratio():
    """`nees.py --real`'s PX4 table (2 seeds here): every row, the ratio the quotient of the
    observed and expected cells."""
    from benchmarks import _markdown

    text = NQ.report(PX4, range(2))
    table = next(t for t in _markdown.parse(text) if t.columns == ["row", "causal", "offline"])
    rows = {r[0]: r[1:] for r in table.rows}
    num = lambda s: float(s.strip("*"))  # noqa: E731
    for cov in ("reported covariance", "P alone"):
        for lab in ("constant bias", "drifting bias"):
            for j in range(2):
                obs = num(rows[f"{cov}: observed"][j])
                exp = num(rows[f"{cov}: expected ({lab})"][j])
                ratio = num(rows[f"{cov}: observed / expected ({lab})"][j])
                assert ratio == pytest.approx(obs / exp, rel=0.02)


@pytest.mark.parametrize("compensated", [False, True])
def test_acceleration_compensation_from_a_gps_velocity(compensated):
    """A level sensor heading north accelerating at 1 m/s² north (specific force (1, 0, −g) in
    FRD), GPS velocity at 5 Hz: uncompensated the replica leans onto the tilted specific force,
    atan(1/g) = 5.8° (after 60 s, 12 of its 5 s time constants); with ATT_ACC_COMP and the
    velocity it stays level."""
    dt, n = 0.004, 15000
    t = np.arange(n) * dt
    acc = np.tile([1.0, 0.0, -G], (n, 1))
    fix_t = np.floor(t / 0.2) * 0.2  # the latest 5 Hz fix's stamp at each sample
    vel = np.c_[fix_t, np.zeros(n), np.zeros(n)]  # v = a t at the fix
    q, _ = q_estimator(
        t,
        np.zeros((n, 3)),
        acc,
        np.tile([0.2, 0.0, 0.4], (n, 1)),
        QParams(acc_comp=compensated),
        vel=vel,
        vel_t=fix_t,
        q0=np.array([1.0, 0, 0, 0]),
    )
    x, y = q[-1, 1], q[-1, 2]
    tilt = math.degrees(math.acos(1 - 2 * (x * x + y * y)))
    if compensated:
        assert tilt < 0.05
    else:
        assert tilt == pytest.approx(math.degrees(math.atan(1 / G)), rel=0.02)
