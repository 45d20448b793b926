"""Raw counts in calibration: the full-scale fit, its composition with the fine fit, the pose
splitter on a still period broken by a tap, and the imu_tk Xsens session (Kyle-ak/imu_tk
bin/test_data, BSD-style) end to end through `orient calibrate`."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from estimator.calibration.models import apply_calibration
from estimator.calibration.still import compose_full_scale, detect_still, fit_full_scale
from replay.synthetic import generate
from tests.estimator.test_calibration import SENSOR
from tests.real_data import REAL

G = 9.81
# A 16-bit sensor read as unsigned (zero at 2**15), per-axis counts per unit: a datasheet's kind
ACC_PER_M_S2 = np.array([414.0, 409.0, 420.0])
ACC_OFFSET = np.array([32768.0 + 350, 32768.0 - 120, 32768.0 + 40])
GYR_PER_RAD_S = 4800.0
GYR_OFFSET = np.array([32778.0, 32460.0, 32512.0])


@pytest.fixture(scope="module")
def session():
    return generate("calibration", seed=11, sensor=SENSOR)


def _counts(rec):
    return dataclasses.replace(
        rec,
        acc=np.rint(rec.acc * ACC_PER_M_S2 + ACC_OFFSET),
        gyr=np.rint(rec.gyr * GYR_PER_RAD_S + GYR_OFFSET),
        mag=None,
    )


def test_full_scale_recovers_the_counts_per_unit(session):
    raw = _counts(session)
    full = fit_full_scale(raw.t, raw.gyr, raw.acc, G)
    # The session's own scale errors (about 2 %) ride on the full scale: within 3 %, and the
    # offsets within a few % of g and of a slow rate.
    np.testing.assert_allclose(full.acc_per_m_s2, ACC_PER_M_S2, rtol=0.03)
    assert np.all(np.abs(full.acc_offset - ACC_OFFSET) < 0.05 * G * ACC_PER_M_S2)
    assert full.gyr_per_rad_s == pytest.approx(GYR_PER_RAD_S, rel=0.03)
    assert np.all(np.abs(full.gyr_offset - GYR_OFFSET) < 0.02 * GYR_PER_RAD_S)


def test_composed_calibration_corrects_counts_like_the_si_one_corrects_si(session):
    from estimator.calibration import fit

    raw = _counts(session)
    full = fit_full_scale(raw.t, raw.gyr, raw.acc, G)
    fine = fit.calibrate(raw.t, full.gyr(raw.gyr), full.acc(raw.acc), posterior="never",
                         sensor_id="s", gravity_m_s2=G)  # fmt: skip
    cal = compose_full_scale(fine.calibration, full)
    assert cal.fit["units"] == "counts"
    gyr_c, acc_c, _ = apply_calibration(cal, raw.gyr, raw.acc)
    gyr_f, acc_f, _ = apply_calibration(fine.calibration, full.gyr(raw.gyr), full.acc(raw.acc))
    np.testing.assert_allclose(acc_c, acc_f, atol=1e-9)
    np.testing.assert_allclose(gyr_c, gyr_f, atol=1e-9)
    # Against the truth: the calibrated accelerometer reads g at every still pose, and the
    # calibrated gyro the true rate (the counts' rounding, 1/4800 rad/s, is the floor).
    truth = session.meta["truth"]
    for t0, t1 in session.meta["still_intervals_s"]:
        inside = (session.t > t0 + 0.5) & (session.t < t1 - 0.5)
        assert np.linalg.norm(acc_c[inside].mean(axis=0)) == pytest.approx(G, abs=0.01)
    err = np.linalg.norm(gyr_c - truth["angular_velocity_rad_s"], axis=1)
    assert np.median(err) < 0.01


def test_a_tap_does_not_split_one_still_period_into_two_poses(session):
    t0, t1 = max(session.meta["still_intervals_s"], key=lambda iv: iv[1] - iv[0])
    mid = np.flatnonzero(session.t >= 0.5 * (t0 + t1))[0]
    n = max(5, round(0.3 * session.rate_hz))
    rng = np.random.default_rng(0)
    acc, gyr = session.acc.copy(), session.gyr.copy()
    acc[mid : mid + n] += rng.normal(0.0, 0.5, (n, 3))  # a knock on the table: no net turn
    gyr[mid : mid + n] += rng.normal(0.0, 0.02, (n, 3))
    gyr[mid : mid + n] -= gyr[mid : mid + n].mean(axis=0) - session.gyr[mid : mid + n].mean(axis=0)
    clean = detect_still(session.t, session.gyr, session.acc)
    tapped = detect_still(session.t, gyr, acc)
    assert len(tapped.intervals) == len(clean.intervals)
    hit = [iv for iv in tapped.intervals if iv.t_start_s <= session.t[mid] <= iv.t_stop_s]
    assert len(hit) == 1  # one pose spanning the tap
    # its statistics leave the tap's samples out
    assert not np.any(tapped.still[mid : mid + n])
    np.testing.assert_allclose(hit[0].acc_mean, session.acc[hit[0].start : hit[0].stop][
        ~np.isin(np.arange(hit[0].start, hit[0].stop), np.flatnonzero(~tapped.still))].mean(axis=0), atol=1e-12)  # fmt: skip


@pytest.mark.skipif(
    not (REAL / "xsens_acc.mat").exists(), reason="the shared real logs are beside the repository"
)
def test_imu_tk_xsens_session_calibrates_from_raw_counts(tmp_path, capsys):
    from service.cli import main

    acc, gyr = REAL / "xsens_acc.mat", REAL / "xsens_gyro.mat"
    out = tmp_path / "xsens.toml"
    assert main(["calibrate", str(acc), "--gyro", str(gyr), "-o", str(out)]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "full scale: accelerometer" in text and "counts per rad/s" in text
    doc = tomllib.loads(out.read_text())
    assert doc["fit"]["units"] == "counts"
    from replay.calibration_file import load_calibration

    cal = load_calibration(str(out))
    a, g = np.loadtxt(acc), np.loadtxt(gyr)
    gyr_c, acc_c, _ = apply_calibration(cal, g[:, 1:], a[:, 1:])
    # The initial still period (the first 50 s): gravity's size and no rotation, in SI.
    rest = a[:, 0] < a[0, 0] + 45.0
    assert np.linalg.norm(acc_c[rest].mean(axis=0)) == pytest.approx(G, abs=0.01)
    # (the bias is fitted over every pose: measured 0.08 °/s off the first 45 s, a warm-up drift)
    assert np.linalg.norm(gyr_c[rest].mean(axis=0)) < np.deg2rad(0.2)
    # One pose per still period: no two neighbours with the same gravity a short break apart.
    det = detect_still(a[:, 0], gyr_c, acc_c)
    for p, q in zip(det.intervals, det.intervals[1:], strict=False):
        same = np.degrees(np.arccos(np.clip(p.up @ q.up, -1, 1))) < 1.0
        assert not (same and q.t_start_s - p.t_stop_s < 1.0), (p.t_start_s, q.t_start_s)
    assert len(det.intervals) == 38  # 41 runs before the splitter was fixed, 3 of them halves
