"""Corrupted MCAP files: every chunk's CRC is checked, a bad chunk is named with its time range and
read past, and no library exception reaches the caller. Chunk positions come from `mcap`'s own
reader (the summary's chunk indexes); truth is the clean file read the same way."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from mcap.reader import make_reader

from replay import synthetic
from replay.formats import mcap, mcap_bulk


def _write(path, compression="zstd"):
    rec = synthetic.generate("slow-rotation", seed=3, duration_s=6.0)
    t_ns = mcap._t_ns(rec)
    with mcap.McapWriter(path, chunk_bytes=1 << 16, compression=compression) as w:
        for i in range(0, len(rec), 300):
            j = i + 300
            w.write_raw(t_ns[i:j], rec.gyr[i:j], rec.acc[i:j], rec.mag[i:j])
            w.flush()  # one chunk per topic per batch: several chunks to corrupt
    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes
    return index


def _read(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = mcap.read_mcap(path)
    return rec, [str(w.message) for w in caught]


@pytest.mark.parametrize("compression", ["zstd", ""])
def test_a_flipped_byte_in_a_chunk_is_reported_by_time_range_and_read_past(tmp_path, compression):
    clean_path = tmp_path / "clean.mcap"
    index = _write(clean_path, compression)
    clean, notes = _read(clean_path)
    assert notes == []
    data = bytearray(clean_path.read_bytes())
    bad = index[2]  # a chunk in the middle
    data[bad.chunk_start_offset + bad.chunk_length - 40] ^= 0x10  # inside its message data
    (tmp_path / "bad.mcap").write_bytes(data)
    got, notes = _read(tmp_path / "bad.mcap")
    assert len(notes) == 1, notes
    m = re.search(r"chunk 3 \(log time ([\d.]+) to ([\d.]+) s\) is corrupt", notes[0])
    assert m, notes[0]
    t0, t1 = float(m.group(1)), float(m.group(2))
    assert (t0, t1) == (bad.message_start_time / 1e9, bad.message_end_time / 1e9)
    # Everything read is what the clean file holds; what is missing lies in the bad chunk's range.
    clean_t = np.round(clean.t * 1e9).astype(np.int64)
    got_t = np.round(got.t * 1e9).astype(np.int64)
    keep = np.isin(clean_t, got_t)
    assert 0 < np.count_nonzero(~keep) < len(clean)
    lost = clean.t[~keep] + clean.meta.get("t0", 0.0)
    assert np.all((lost >= t0 - 1e-9) & (lost <= t1 + 1e-9))
    np.testing.assert_array_equal(got.gyr, clean.gyr[keep])
    np.testing.assert_array_equal(got.acc, clean.acc[keep])
    assert np.nanmax(np.abs(got.mag)) <= np.nanmax(np.abs(clean.mag))  # never 7e157 µT


def test_a_file_cut_mid_chunk_and_zero_padded_reads_up_to_the_cut(tmp_path):
    index = _write(tmp_path / "clean.mcap")
    data = (tmp_path / "clean.mcap").read_bytes()
    cut = index[5].chunk_start_offset + 300  # a power cut: the tail of the file is zeros
    (tmp_path / "cut.mcap").write_bytes(data[:cut] + bytes(len(data) - cut))
    got, notes = _read(tmp_path / "cut.mcap")
    assert any("chunk 6" in n and "corrupt" in n for n in notes), notes
    clean, _ = _read(tmp_path / "clean.mcap")
    n = len(got)
    assert 0 < n < len(clean)
    np.testing.assert_array_equal(got.gyr, clean.gyr[:n])


def test_messages_on_an_undeclared_channel_are_skipped_with_a_note(tmp_path):
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    path = tmp_path / "orphan.mcap"
    with open(path, "wb") as f:
        w = Writer(f)  # mcap's own writer, which does not check channel ids
        w.start("ros2", "test")
        schema = w.register_schema(
            "sensor_msgs/msg/Imu", "ros2msg", mcap.msgdef("sensor_msgs/msg/Imu")
        )
        imu = w.register_channel("/imu/data_raw", "cdr", schema)
        for k in range(20):
            stamp = T["builtin_interfaces/msg/Time"](sec=0, nanosec=k * 10_000_000)
            v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81)
            msg = T["sensor_msgs/msg/Imu"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="imu"),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.zeros(9),
                angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=v,
                linear_acceleration_covariance=np.zeros(9),
            )
            data = store.serialize_cdr(msg, "sensor_msgs/msg/Imu")
            t = k * 10_000_000
            w.add_message(imu, log_time=t, data=data, publish_time=t)
            if k < 5:
                w.add_message(imu + 50, log_time=t, data=data, publish_time=t)  # never declared
        w.finish()
    got, notes = _read(path)
    assert len(got) == 20
    assert any("5 messages on channels the file never declares" in n for n in notes), notes


def test_chunk_records_refuses_a_size_or_crc_that_does_not_match():
    from mcap.records import Chunk

    body = b"\x05" + (30).to_bytes(8, "little") + bytes(30)
    good = dict(message_start_time=0, message_end_time=1, compression="", data=body)
    crc = mcap_bulk.crc32(body)
    mcap_bulk.chunk_records(Chunk(uncompressed_size=len(body), uncompressed_crc=crc, **good))
    with pytest.raises(mcap_bulk.BadChunk, match="CRC"):
        mcap_bulk.chunk_records(
            Chunk(uncompressed_size=len(body), uncompressed_crc=crc ^ 1, **good)
        )
    with pytest.raises(mcap_bulk.BadChunk, match="header says"):
        mcap_bulk.chunk_records(
            Chunk(uncompressed_size=len(body) + 1, uncompressed_crc=crc, **good)
        )


def test_a_damaged_summary_is_noted_and_the_topics_come_from_the_data(tmp_path):
    _write(tmp_path / "clean.mcap")
    data = bytearray((tmp_path / "clean.mcap").read_bytes())
    at = data.rfind(b"/imu/mag")  # the summary's copy of the channel (after the data)
    data[at : at + 8] = bytes(8)  # the magnetometer's topic gone from the summary
    (tmp_path / "bad.mcap").write_bytes(data)
    clean, _ = _read(tmp_path / "clean.mcap")
    got, notes = _read(tmp_path / "bad.mcap")
    assert any("summary section fails its CRC" in n for n in notes), notes
    np.testing.assert_array_equal(got.mag, clean.mag)  # not silently read without it
