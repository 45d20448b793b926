"""A recording written with a mounting, replayed with `-o`: the output's /imu/data rate is the
sensor's own axes' rate less the bias, R^T (ω_body - b), once turned (not twice, not left in
the body's axes), and its /imu/data_raw holds the input's sensor-axes samples. Truth: the
synthetic recording's exact body rate and gyro bias; reader: rosbags' AnyReader."""

from __future__ import annotations

import numpy as np
from rosbags.highlevel import AnyReader

from drivers.mounting import parse_mounting
from replay import runner, synthetic
from replay.formats.mcap import write_mcap

MOUNT = "x=-y,y=x,z=z"  # the sensor turned 90° about z on the body


def _vectors(path, topic, field):
    with AnyReader([path]) as reader:
        cons = [c for c in reader.connections if c.topic == topic]
        rows = []
        for con, _t, raw in reader.messages(connections=cons):
            v = getattr(reader.deserialize(raw, con.msgtype), field)
            rows.append([v.x, v.y, v.z])
    return np.array(rows)


def test_a_mounted_recordings_replay_output_keeps_the_sensor_axes(tmp_path):
    rec = synthetic.generate("slow-rotation", seed=1, duration_s=20)
    r = parse_mounting(MOUNT)
    src, out = tmp_path / "mounted.mcap", tmp_path / "out.mcap"
    write_mcap(src, rec, mounting=MOUNT)
    runner.replay_log(str(src), output=str(out), progress=False)
    raw = _vectors(out, "/imu/data_raw", "angular_velocity")
    np.testing.assert_allclose(raw, rec.gyr @ r, atol=1e-12)
    rate = _vectors(out, "/imu/data", "angular_velocity")
    truth = (rec.gyr - np.broadcast_to(rec.gyro_bias, rec.gyr.shape)) @ r
    late = slice(len(rate) // 2, None)  # once the bias estimate has converged
    err = np.median(np.abs(rate - truth)[late])
    assert err < np.deg2rad(0.1)  # within the bias estimate's error
    # in the body's axes, or turned twice, it would be off by the rate itself (~20 °/s)
    assert np.median(np.abs(rate - truth @ r.T)[late]) > 20 * err
    assert np.median(np.abs(rate - truth @ r)[late]) > 20 * err
