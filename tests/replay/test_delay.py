"""replay.delay: a gyro's lag behind a reference, measured on synthetic sensors of known delay."""

from __future__ import annotations

import numpy as np
import pytest

from replay.delay import gyro_delay, suggested_predict_ahead_s
from replay.synthetic import SensorModel, generate


@pytest.mark.parametrize("delay_s", [0.0, 0.0041, 0.012])
@pytest.mark.parametrize("sensor", ["ideal", "typical"])
def test_recovers_the_sensor_output_delay(delay_s, sensor):
    base = SensorModel.ideal() if sensor == "ideal" else SensorModel()
    model = SensorModel(**{**base.as_dict(), "output_delay_s": delay_s})
    rec = generate("fast-rotation", seed=1, duration_s=30.0, rate_hz=285.7, sensor=model)
    got = gyro_delay(rec.t, rec.gyr, rec.quat, rec.movement)
    # within a twentieth of a sample interval (0.18 ms at 285.7 Hz)
    assert abs(got - delay_s) < 0.05 / 285.7


def test_jittered_timestamps_and_missing_reference():
    model = SensorModel(output_delay_s=0.005, timestamp_jitter_std_s=2e-4)
    rec = generate("slow-rotation", seed=2, duration_s=40.0, rate_hz=200.0, sensor=model)
    q = rec.quat.copy()
    q[1000:1400] = np.nan  # hidden markers
    assert abs(gyro_delay(rec.t, rec.gyr, q) - 0.005) < 0.1 / 200.0


def test_suggested_predict_ahead_subtracts_half_a_sample():
    t = np.arange(100) / 250.0
    assert suggested_predict_ahead_s(0.004, float(np.median(np.diff(t)))) == pytest.approx(
        0.004 - 0.002
    )


def test_needs_motion_and_matching_shapes():
    rec = generate("static", seed=0, duration_s=10.0, rate_hz=100.0)
    with pytest.raises(ValueError, match="in motion"):
        gyro_delay(rec.t, rec.gyr, rec.quat)
    with pytest.raises(ValueError, match=r"q_ref \(N, 4\)"):
        gyro_delay(rec.t, rec.gyr, rec.quat[:, :3])
    with pytest.raises(ValueError, match="movement must have shape"):
        gyro_delay(rec.t, rec.gyr, rec.quat, np.ones(5, dtype=bool))


def test_skipped_gyro_samples_are_left_out():
    model = SensorModel(output_delay_s=0.010)
    rec = generate("fast-rotation", seed=5, duration_s=20.0, rate_hz=200.0, sensor=model)
    gyr = rec.gyr.copy()
    gyr[np.arange(50, gyr.shape[0], 97)] = np.nan  # skipped samples, as a log may hold them
    assert abs(gyro_delay(rec.t, gyr, rec.quat) - 0.010) < 0.1 / 200.0


def test_a_delay_beyond_the_search_range_is_an_error_not_a_guess():
    model = SensorModel(output_delay_s=0.030)
    rec = generate("fast-rotation", seed=5, duration_s=20.0, rate_hz=200.0, sensor=model)
    with pytest.raises(ValueError, match="beyond the search range"):
        gyro_delay(rec.t, rec.gyr, rec.quat, max_delay_s=0.01)
    assert abs(gyro_delay(rec.t, rec.gyr, rec.quat, max_delay_s=0.05) - 0.030) < 0.1 / 200.0


def test_replay_of_a_log_with_truth_reports_the_delay(tmp_path, capsys):
    """`replay_log` streams the log and measures the delay on its first samples with truth; the
    summary prints it with the filter setting that compensates it."""
    from replay import formats, runner

    rate = 200.0
    rec = generate("fast-rotation", seed=6, duration_s=30.0, rate_hz=rate,
                   sensor=SensorModel(output_delay_s=0.007))  # fmt: skip
    path = tmp_path / "late.csv"
    formats.write(path, rec)
    out = runner.replay_log(str(path), progress=False)
    assert abs(out.gyro_delay_s - 0.007) < 0.1 / rate
    assert out.predict_ahead_s == pytest.approx(out.gyro_delay_s - 0.5 / rate, abs=1e-6)
    runner.print_summary(out)
    assert "gyro lags the reference by" in capsys.readouterr().out
    plain = generate("fast-rotation", seed=6, duration_s=30.0, rate_hz=rate)
    plain.quat = None
    formats.write(tmp_path / "plain.csv", plain)
    assert runner.replay_log(str(tmp_path / "plain.csv"), progress=False).gyro_delay_s is None
