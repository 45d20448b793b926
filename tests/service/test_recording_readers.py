"""The daemon's recordings, rotated segments and a file cut by SIGKILL (after `orient recover`),
opened by mcap's Python reader, rosbags and Foxglove's @mcap/core (see tests/replay/test_mcap_readers.py)."""

from collections import Counter

import pytest
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader

from replay.formats import mcap, mcap_bulk
from service.cli import main
from tests.replay.test_mcap_readers import SLOTS, check_three_readers, node_reader  # noqa: F401

from .daemon_helpers import DaemonProcess

RATE = 'rate_hz = 500.0\nchip = "mpu9250"\nscenario = "slow-rotation"'
TOPICS = {mcap.RAW, mcap.MAG, mcap.ESTIMATE, mcap.TF}


def readable_before_the_cut(path) -> Counter:
    """Messages per topic that mcap's stream reader reads from a file before it ends early."""
    out: Counter = Counter()
    topics = {}
    with open(path, "rb") as f:
        records = StreamReader(f, validate_crcs=True).records
        try:
            for record in records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    out[topics[record.channel_id]] += 1
        except Exception:  # the cut
            pass
    return out


def test_rotated_segments_read_in_every_reader(node_reader, tmp_path):  # noqa: F811
    rec_dir = tmp_path / "rec"
    record = f'[record]\ndir = "{rec_dir}"\nrotate_s = 1.0\nflush_s = 0.25'
    with DaemonProcess(tmp_path, sensor=RATE, record=record) as d:
        d.wait_ready()
        d.wait_status(
            lambda st: st["recording"]["files"] >= 2 and st["recording"]["samples"] > 1000
        )
        assert d.stop()[0] == 0, d.log()
    paths = sorted(rec_dir.glob("*.mcap"))
    assert len(paths) >= 2
    total = 0
    for p in paths:
        assert mcap_bulk.complete(p)
        n = readable_before_the_cut(p)[mcap.RAW]  # the whole file: it is complete
        # the mounting once a file, on /tf_static (base_link -> imu_link)
        seen = check_three_readers(
            node_reader, p, {**dict.fromkeys(TOPICS, n), mcap.TF_STATIC: 1, mcap.BIAS: SLOTS}
        )
        total += seen[mcap.RAW]["count"]
    assert total > 1000


def test_a_recording_cut_by_sigkill_is_recovered_for_every_reader(node_reader, tmp_path, capsys):  # noqa: F811
    rec_dir = tmp_path / "rec"
    with DaemonProcess(tmp_path, sensor=RATE, record=f'[record]\ndir = "{rec_dir}"') as d:
        d.wait_ready()
        # killed after a flush that followed the status counting 300 samples (its size grew)
        counted = d.wait_status(lambda st: st["recording"]["samples"] > 300)
        d.wait_status(lambda st: st["recording"]["bytes"] > counted["recording"]["bytes"])
        d.proc.kill()
        d.proc.wait()
    (path,) = sorted(rec_dir.glob("*.mcap"))
    assert not mcap_bulk.complete(path)
    before = readable_before_the_cut(path)
    assert set(before) == TOPICS | {mcap.TF_STATIC, mcap.BIAS} and before[mcap.RAW] > 300
    assert main(["recover", str(path)]) == 0
    said = capsys.readouterr().out
    assert f"{sum(before.values())} messages" in said and "cut off" in said
    assert mcap_bulk.complete(path)
    check_three_readers(node_reader, path, dict(before))
    # A second recovery of the now complete file changes nothing a reader sees.
    assert main(["recover", str(path)]) == 0
    check_three_readers(node_reader, path, dict(before))


def test_recover_of_a_missing_file_is_one_line(tmp_path, capsys):
    assert main(["recover", str(tmp_path / "none.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"orient recover: error: {tmp_path / 'none.mcap'}: no such file"
    with pytest.raises(SystemExit):
        main(["recover"])


def test_recordings_carry_the_noise_covariances_of_the_filter_and_sensor(tmp_path):
    """The daemon's Imu messages: rate and acceleration covariances N² · ODR from the filter's
    densities (here set in [filter]) and the sensor's 500 Hz, not zeros."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rec_dir = tmp_path / "rec"
    extra = "[filter]\ngyro_noise_rad_s_sqrt_hz = 0.0002\nacc_noise_m_s2_sqrt_hz = 0.004"
    with DaemonProcess(
        tmp_path, sensor=RATE, record=f'[record]\ndir = "{rec_dir}"', extra=extra
    ) as d:
        d.wait_ready()
        d.wait_status(lambda st: st["recording"]["samples"] > 0)
        assert d.stop()[0] == 0, d.log()
    (path,) = sorted(rec_dir.glob("*.mcap"))
    store = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        for topic in (mcap.RAW, mcap.ESTIMATE):
            conn = next(c for c in reader.connections if c.topic == topic)
            _, _, raw = next(reader.messages([conn]))
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.angular_velocity_covariance[0] == pytest.approx(0.0002**2 * 500)
            assert msg.angular_velocity_covariance[4] == pytest.approx(0.0002**2 * 500)
            assert msg.linear_acceleration_covariance[8] == pytest.approx(0.004**2 * 500)
            assert msg.linear_acceleration_covariance[1] == 0.0
