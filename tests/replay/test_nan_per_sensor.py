"""A sensor's NaN drops only that sensor's sample: in replay (the imu_tools bag, whose
magnetometer is NaN in half its messages: CCNYRoboticsLab/imu_tools, BSD) and in calibration."""

import math

import numpy as np
import pytest
from rich.console import Console

from replay import runner, synthetic
from tests.real_data import REAL

BAG = REAL / "phidgets_imu_upside_down.bag"


@pytest.mark.skipif(not BAG.exists(), reason="the shared real logs are beside the repository")
def test_the_bag_counts_its_nan_magnetometer_samples_per_sensor():
    from rosbags.highlevel import AnyReader

    # The truth from rosbags itself: how many MagneticField messages are NaN.
    with AnyReader([BAG]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/MagneticField"]
        nan = sum(
            not math.isfinite(reader.deserialize(raw, c.msgtype).magnetic_field.x)
            for c, _, raw in reader.messages(connections=conns)
        )
    replay = runner.replay_log(str(BAG), progress=False)
    assert replay.non_finite == {"gyr": 0, "acc": 0, "mag": 6990}
    assert nan >= 6990 - 1  # held at the IMU stamps: one NaN message may cover one more sample
    console = Console(record=True, width=120)
    runner.print_summary(replay, console=console)
    text = console.export_text()
    assert "6,990 of 13,964 samples NaN" in text and "skipped samples" not in text
    # The upside-down sensor's gravity is still seen: the gyro/acc samples were all used.
    assert replay.rest_fraction > 0.0


def test_calibration_uses_the_valid_magnetometer_samples():
    from estimator.calibration import fit

    rec = synthetic.generate("calibration", seed=3)
    full = fit.calibrate(rec.t, rec.gyr, rec.acc, rec.mag, posterior="never", sensor_id="s")
    mag = rec.mag.copy()
    mag[1::2] = np.nan  # every other magnetometer sample lost, as in the bag
    half = fit.calibrate(rec.t, rec.gyr, rec.acc, mag, posterior="never", sensor_id="s")
    a, b = full.calibration, half.calibration
    assert b.mag_hard_iron_ut is not None
    np.testing.assert_allclose(b.mag_hard_iron_ut, a.mag_hard_iron_ut, atol=0.3)
    np.testing.assert_array_equal(b.acc_bias_m_s2, a.acc_bias_m_s2)  # acc untouched
