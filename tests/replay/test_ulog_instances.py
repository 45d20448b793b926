"""PX4 ULog multi-instance sensors: a small log in the ULog file format (PX4's spec: header, flag
bits, formats, subscriptions, data), packed here and parsed by pyulog, with two sensor_gyro /
sensor_accel / sensor_mag instances at their own rates."""

import struct

import numpy as np
import pytest
from pyulog import ULog

from replay import formats

FORMATS = {
    "sensor_gyro": "uint64_t timestamp;uint64_t timestamp_sample;float x;float y;float z;",
    "sensor_accel": "uint64_t timestamp;uint64_t timestamp_sample;float x;float y;float z;",
    "sensor_mag": "uint64_t timestamp;uint64_t timestamp_sample;float x;float y;float z;",
}


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(path, streams):
    """streams: {(topic, instance): (t_us (N,), xyz (N, 3))}, written in stamp order."""
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _message("B", bytes(16) + bytes(24))  # no compat/incompat flags, nothing appended
    for name, fields in FORMATS.items():
        out += _message("F", f"{name}:{fields}".encode())
    ids = {}
    for k, (topic, instance) in enumerate(streams):
        ids[topic, instance] = k
        out += _message("A", struct.pack("<BH", instance, k) + topic.encode())
    items = []
    for key, (t_us, xyz) in streams.items():
        for t, v in zip(t_us, xyz, strict=True):
            body = struct.pack("<HQQfff", ids[key], int(t), int(t), *v)
            items.append((int(t), ids[key], _message("D", body)))
    for _, _, m in sorted(items, key=lambda x: (x[0], x[1])):
        out += m
    path.write_bytes(bytes(out))


@pytest.fixture
def log(tmp_path):
    rng = np.random.default_rng(4)
    t_g = 1_000_000 + np.arange(0, 2_000_000, 1250)  # 800 Hz
    t_a = 1_000_000 + np.arange(0, 2_000_000, 2500)  # 400 Hz
    t_m = 1_000_000 + np.arange(0, 2_000_000, 10000)  # 100 Hz
    gyro = [rng.normal(0, 0.1, (t_g.size, 3)).astype(np.float32) + k for k in (0, 1)]
    accel = [np.tile(np.float32([0.2, -0.1, -9.8]), (t_a.size, 1)) + np.float32(k) for k in (0, 1)]
    accel[0][:, 0] = np.linspace(0, 1, t_a.size, dtype=np.float32)  # a ramp to check interpolation
    mag = [np.tile(np.float32([0.2, 0.05, 0.4]), (t_m.size, 1)) * (k + 1) for k in (0, 1)]
    streams = {}
    for k in (0, 1):
        streams["sensor_gyro", k] = (t_g, gyro[k])
        streams["sensor_accel", k] = (t_a, accel[k])
        streams["sensor_mag", k] = (t_m, mag[k])
    path = tmp_path / "multi.ulg"
    write_ulog(path, streams)
    return path, t_g, t_a, gyro, accel, mag


def test_pyulog_reads_the_log_written_here(log):
    path, t_g, *_ = log
    ulog = ULog(str(path))
    got = {(d.name, d.multi_id): len(d.data["timestamp"]) for d in ulog.data_list}
    assert got[("sensor_gyro", 1)] == t_g.size and len(got) == 6


@pytest.mark.parametrize("instance", [0, 1])
def test_gyro_and_accel_instances_at_the_gyros_full_rate(log, instance):
    path, t_g, t_a, gyro, accel, mag = log
    rec = formats.read(path, instance=instance, mag_instance=instance)
    assert rec.meta["imu"] == f"sensor_gyro[{instance}] + sensor_accel[{instance}]"
    assert rec.rate_hz == pytest.approx(800.0)
    np.testing.assert_array_equal(rec.meta["t_ns"], t_g * 1000)
    np.testing.assert_array_equal(rec.gyr, gyro[instance])
    # The accelerometer onto the gyro's stamps: linear between its own samples (numpy's interp).
    expected = np.interp(t_g, t_a, accel[instance][:, 0].astype(np.float64))
    np.testing.assert_allclose(rec.acc[:, 0], expected, rtol=1e-12, atol=1e-12)
    # The magnetometer in µT (gauss x 100), held from its latest sample.
    np.testing.assert_allclose(rec.mag[0], mag[instance][0].astype(np.float64) * 100.0, rtol=1e-7)
    assert rec.quat is None  # no vehicle_attitude in this log


def test_without_sensor_combined_the_first_instance_is_read(log):
    path, _, _, gyro, *_ = log
    np.testing.assert_array_equal(formats.read(path).gyr, gyro[0])
    with pytest.raises(
        ValueError, match=r"multi\.ulg: no sensor_gyro instance 2 .*sensor_gyro\[1\]"
    ):
        formats.read(path, instance=2)
