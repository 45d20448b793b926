"""MCAP and the CDR batch codec, checked against rosbags' serialiser and mcap_ros2's decoder."""

import os
import warnings

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore

from replay import synthetic
from replay.formats import mcap, ros_cdr

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


def decoded(path, topic):
    """Messages of `topic` decoded by mcap_ros2, the reference decoder Foxglove's stack uses."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [m for _, _, _, m in reader.iter_decoded_messages(topics=[topic])]


def header(ns, frame):
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def vec(v):
    return T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])


def quat(q):  # ours [w, x, y, z] -> ROS x, y, z, w
    return T["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0])


def imu_msg(ns, frame, q, oc, w, a):
    return T["sensor_msgs/msg/Imu"](
        header=header(ns, frame),
        orientation=quat(q),
        orientation_covariance=oc,
        angular_velocity=vec(w),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(a),
        linear_acceleration_covariance=np.zeros(9),
    )


@pytest.mark.parametrize("frame", ["imu_link", "", "a", "abc", "a_longer_frame_name"])
def test_imu_batch_bytes_equal_rosbags(frame):
    rng = np.random.default_rng(len(frame))
    t = np.array([0, 1, 1_700_000_000_123_456_789])
    q, w, a, oc = (rng.normal(size=(3, k)) for k in (4, 3, 3, 9))
    layout = ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": frame})
    rows = layout.encode(
        t,
        {"quat": q, "orientation_covariance": oc, "angular_velocity": w, "linear_acceleration": a},
    )
    for k in range(3):
        expected = bytes(
            STORE.serialize_cdr(
                imu_msg(int(t[k]), frame, q[k], oc[k], w[k], a[k]), "sensor_msgs/msg/Imu"
            )
        )
        assert rows[k].tobytes() == expected
        assert ros_cdr.layout_of("sensor_msgs/msg/Imu", expected) == layout
    t2, values = layout.decode(rows)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(values["quat"], q)
    np.testing.assert_array_equal(values["angular_velocity"], w)


def test_fields_the_same_in_every_message_are_the_bytes_rosbags_writes():
    # A (count,) value (a noise covariance) is written into the template once, the (N, count)
    # ones row by row: the messages are rosbags' serialisation of the same values either way.
    rng = np.random.default_rng(3)
    t = np.array([5, 6_000_000_007, 1_700_000_000_123_456_789, 1_700_000_000_123_456_790])
    q, w, a = (rng.normal(size=(4, k)) for k in (4, 3, 3))
    oc, gyro_cov, acc_cov = (rng.normal(size=9) for _ in range(3))
    layout = ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": "imu_link"})
    values = {
        "quat": q, "orientation_covariance": oc, "angular_velocity": w,
        "angular_velocity_covariance": gyro_cov, "linear_acceleration": a,
        "linear_acceleration_covariance": acc_cov,
    }  # fmt: skip
    rows = layout.encode(t, values)
    for k in range(t.size):
        msg = imu_msg(int(t[k]), "imu_link", q[k], oc, w[k], a[k])
        msg.angular_velocity_covariance = gyro_cov
        msg.linear_acceleration_covariance = acc_cov
        assert rows[k].tobytes() == bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
    # The layout's own template is untouched: a batch without those values has zeros there.
    again = layout.encode(t[:1], {"quat": q[:1]})[0].tobytes()
    zeros = imu_msg(int(t[0]), "imu_link", q[0], np.zeros(9), np.zeros(3), np.zeros(3))
    assert again == bytes(STORE.serialize_cdr(zeros, "sensor_msgs/msg/Imu"))


def test_messages_laid_into_a_buffer_leave_the_bytes_between_them_alone():
    # encode_into writes each message at start + i * stride of a larger buffer (an MCAP chunk's
    # records): with the compiled stores, what lies between them must stay as it was, and a
    # batch that would not fit is refused before anything is written.
    rng = np.random.default_rng(7)
    t = np.array([3, 1_000_000_000, 1_700_000_000_999_999_999])
    w, a = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    layout = ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": "imu_link"})
    start, stride = 31, layout.size + 40
    buf = rng.integers(0, 256, start + 3 * stride, dtype=np.uint8)
    before = buf.copy()
    layout.encode_into(buf, start, stride, t, {"angular_velocity": w, "linear_acceleration": a})
    for k in range(3):
        at = start + k * stride
        msg = imu_msg(int(t[k]), "imu_link", np.array([1.0, 0, 0, 0]), np.zeros(9), w[k], a[k])
        msg.orientation = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0)
        expected = bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Imu"))
        assert buf[at : at + layout.size].tobytes() == expected
        gap = slice(at + layout.size, at + stride)
        assert buf[gap].tobytes() == before[gap].tobytes()
    assert buf[:start].tobytes() == before[:start].tobytes()
    with pytest.raises(ValueError, match="do not fit"):
        layout.encode_into(buf, start + 41, stride, t, {"angular_velocity": w})
    with pytest.raises(ValueError, match=r"angular_velocity must be \(3, 3\)"):
        layout.encode(t, {"angular_velocity": w[:2]})


def test_stamps_before_1970_are_seconds_and_nanoseconds_as_rosbags_writes_them():
    # builtin_interfaces/Time is int32 seconds and uint32 nanoseconds in [0, 1e9): a stamp 1 ns
    # before the epoch is sec -1, nanosec 999999999.
    t = np.array([-1, -1_500_000_000, 0])
    layout = ros_cdr.Layout.build(ros_cdr.VECTOR3_STAMPED, {"frame_id": "imu_link"})
    v = np.arange(9.0).reshape(3, 3)
    rows = layout.encode(t, {"vector": v})
    for k in range(3):
        sec, nsec = divmod(int(t[k]), 10**9)
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        msg = T["geometry_msgs/msg/Vector3Stamped"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="imu_link"), vector=vec(v[k])
        )
        assert rows[k].tobytes() == bytes(
            STORE.serialize_cdr(msg, "geometry_msgs/msg/Vector3Stamped")
        )


def test_the_encoder_is_compiled_once_for_every_message_type_and_kind_of_array():
    # One compiled signature whatever the type (fields padded to a fixed count), and whether
    # the caller's arrays are writeable, read-only or slices: a new signature would be a
    # compile in the middle of a replay.
    rng = np.random.default_rng(2)
    t = np.arange(4, dtype=np.int64)
    frozen = rng.normal(size=(4, 3))
    frozen.flags.writeable = False
    for fields in ros_cdr.TYPES.values():
        layout = ros_cdr.Layout.build(fields, {"frame_id": "a", "child_frame_id": "b"})
        for name, (_, count) in layout.floats.items():
            layout.encode(t, {name: rng.normal(size=(8, count))[::2]})
            layout.encode(t[::-1].copy(), {name: rng.normal(size=count)})
        layout.encode(t, {})
    ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": "a"}).encode(t, {"angular_velocity": frozen})
    assert len(ros_cdr._encode_rows.signatures) == 1


def test_magnetic_field_and_tf_bytes_equal_rosbags():
    ns = 12_345_678_901
    m = np.array([[2.0e-5, -1.0e-5, -4.2e-5]])
    layout = ros_cdr.Layout.build(ros_cdr.MAGNETIC_FIELD, {"frame_id": "imu_link"})
    msg = T["sensor_msgs/msg/MagneticField"](
        header=header(ns, "imu_link"),
        magnetic_field=vec(m[0]),
        magnetic_field_covariance=np.zeros(9),
    )
    assert layout.encode(np.array([ns]), {"magnetic_field": m})[0].tobytes() == bytes(
        STORE.serialize_cdr(msg, "sensor_msgs/msg/MagneticField")
    )
    q = np.array([[0.5, 0.5, -0.5, 0.5]])
    layout = ros_cdr.Layout.build(
        ros_cdr.TF_MESSAGE, {"frame_id": "world", "child_frame_id": "imu_link"}
    )
    transform = T["geometry_msgs/msg/Transform"](
        translation=vec([0.0, 0.0, 0.0]), rotation=quat(q[0])
    )
    tf = T["tf2_msgs/msg/TFMessage"](
        transforms=[
            T["geometry_msgs/msg/TransformStamped"](
                header=header(ns, "world"), child_frame_id="imu_link", transform=transform
            )
        ]
    )
    assert layout.encode(np.array([ns]), {"quat": q, "translation": np.zeros(3)})[
        0
    ].tobytes() == bytes(STORE.serialize_cdr(tf, "tf2_msgs/msg/TFMessage"))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    from estimator import OrientationFilter

    rec = synthetic.generate("slow-rotation", seed=2, duration_s=8)
    est = OrientationFilter().update(rec.t, rec.gyr, rec.acc, rec.mag)
    path = tmp_path_factory.mktemp("mcap") / "rec.mcap"
    mcap.write_mcap(path, rec, est)
    return rec, est, path


def test_written_file_reads_in_the_ros2_decoder(written):
    rec, est, path = written
    raw = decoded(path, "/imu/data_raw")
    assert len(raw) == len(rec)
    assert raw[0].orientation_covariance[0] == -1.0
    np.testing.assert_array_equal(
        [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in raw], rec.gyr
    )
    mags = [m.magnetic_field for m in decoded(path, "/imu/mag")]
    np.testing.assert_allclose([[v.x, v.y, v.z] for v in mags], rec.mag * 1e-6, rtol=1e-15)
    data = decoded(path, "/imu/data")
    got = np.array(
        [[m.orientation.w, m.orientation.x, m.orientation.y, m.orientation.z] for m in data]
    )
    np.testing.assert_array_equal(got, est.quat)
    # About the world's axes (robot_localization's roll, pitch, yaw): the filter's full world
    # covariance; turned into the body axes by scipy's R, its diagonal is the local 1σ² (to the
    # turn within one correction block, at which the local 1σ is evaluated).
    from scipy.spatial.transform import Rotation

    for k in (len(data) // 2, len(data) - 1):
        got_cov = np.asarray(data[k].orientation_covariance).reshape(3, 3)
        np.testing.assert_allclose(got_cov, est.attitude_cov[k], rtol=1e-12, atol=1e-18)
        r = Rotation.from_quat(est.quat[k, [1, 2, 3, 0]]).as_matrix()
        local_sd = np.sqrt(np.diag(r.T @ got_cov @ r))
        np.testing.assert_allclose(local_sd, est.attitude_std[k], rtol=0.05)
    # Beside the orientation, as imu_filter_madgwick publishes it: the bias-corrected rate and the
    # measured acceleration (zeros there would read as data to a consumer such as robot_localization).
    rate = [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in data]
    np.testing.assert_array_equal(rate, rec.gyr - est.gyro_bias)
    acc = [
        [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in data
    ]
    np.testing.assert_array_equal(acc, rec.acc)
    tf = [m.transforms[0] for m in decoded(path, "/tf")]
    assert tf[0].header.frame_id == "world" and tf[0].child_frame_id == "imu_link"
    assert tf[5].transform.rotation.w == est.quat[5, 0]


def test_summary_statistics_and_crcs_pass_the_mcap_reader(written):
    from mcap.stream_reader import StreamReader

    rec, _, path = written
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    # /imu/bias: the first sample of every 100 ms of log time (10 Hz for a plot)
    slots = len(np.unique(np.round(rec.t * 1e9).astype(np.int64) // 100_000_000))
    assert counts == {
        **{t: len(rec) for t in ("/imu/mag", "/imu/data_raw", "/imu/truth", "/imu/data", "/tf")},
        "/imu/bias": slots,
    }
    assert summary.statistics.message_count == 5 * len(rec) + slots
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) >= 1
    with open(path, "rb") as f:
        kinds = [type(r).__name__ for r in StreamReader(f, validate_crcs=True).records]
    assert kinds.count("Message") == 5 * len(rec) + slots and kinds[-1] == "Footer"
    with open(path, "rb") as f:  # time-ordered reading through the chunk indexes
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(topics=["/imu/data_raw"])]
    assert times == sorted(times) and len(times) == len(rec)


def test_round_trip(written):
    rec, _, path = written
    back = mcap.read_mcap(path)
    np.testing.assert_array_equal(back.gyr, rec.gyr)
    np.testing.assert_array_equal(back.acc, rec.acc)
    np.testing.assert_allclose(back.mag, rec.mag, rtol=1e-15)
    np.testing.assert_array_equal(back.quat, rec.quat)
    np.testing.assert_allclose(back.t, rec.t - rec.t[0], atol=1e-9)
    assert back.meta["t_ns"].dtype == np.int64
    assert abs(back.rate_hz - rec.rate_hz) < 1e-6


def test_truncated_file_reads_up_to_the_cut(written, tmp_path):
    rec, _, _ = written
    # A recorder killed mid-write: small chunks, no footer, a half-written last record.
    cut = tmp_path / "cut.mcap"
    with mcap.McapWriter(cut, chunk_bytes=4096) as w:
        w.write_raw(mcap._t_ns(rec), rec.gyr, rec.acc, rec.mag)
    data = cut.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match="ends early"):
        back = mcap.read_mcap(cut)
    assert 0 < len(back) < len(rec)
    np.testing.assert_array_equal(back.gyr, rec.gyr[: len(back)])


@pytest.mark.parametrize("lost", [1, 8, 40, 200, 600])
def test_a_file_cut_in_its_summary_reads_every_chunk(written, tmp_path, lost):
    """Cut after the last chunk (the footer, the summary or the data-end record lost): every
    sample is still there; at most a warning, never a traceback."""
    rec, _, path = written
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) - lost])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        back = mcap.read_mcap(cut)
    np.testing.assert_array_equal(back.gyr, rec.gyr)


def test_a_file_cut_before_its_first_chunk_says_so(written, tmp_path):
    _, _, path = written
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:3000])  # header, schemas and channels, no whole chunk
    with pytest.raises(ValueError, match="ends before its first complete chunk"):
        mcap.read_mcap(cut)
    cut.write_bytes(b"")
    with pytest.raises(ValueError, match="not a readable MCAP file"):
        mcap.read_mcap(cut)


def test_a_clock_that_steps_back_is_reported_not_re_sorted(written, tmp_path):
    from dataclasses import replace

    from replay import runner

    rec, _, _ = written
    t = rec.t.copy()
    t[300:] -= 0.5  # the clock steps back half a second at sample 300
    path = tmp_path / "step.mcap"
    mcap.write_mcap(path, replace(rec, t=t))
    back = mcap.read_mcap(path)
    np.testing.assert_array_equal(back.gyr, rec.gyr)  # the log's order, not the stamps'
    with pytest.raises(ValueError, match=r"step\.mcap: sample 300: .*goes back in time"):
        runner.replay_log(str(path), progress=False)


def test_several_imu_topics_need_a_choice(tmp_path):
    from mcap_ros2.writer import Writer

    path = tmp_path / "two.mcap"
    msgdef = mcap.msgdef("sensor_msgs/msg/Imu").decode()
    with open(path, "wb") as f:
        w = Writer(f)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", msgdef)
        for k in range(5):
            for topic, frame in (("/left/imu", "left_imu_frame"), ("/right/imu", f"r{k}")):
                msg = {
                    "header": {"stamp": {"sec": 1, "nanosec": k * 1000}, "frame_id": frame},
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    "angular_velocity": {"x": float(k), "y": 0.0, "z": 0.0},
                    "linear_acceleration": {"x": 0.0, "y": 0.0, "z": 9.81},
                }
                w.write_message(topic, schema, msg, log_time=10**9 + k * 1000)
        w.finish()
    with pytest.raises(ValueError, match=r"/left/imu, /right/imu"):
        mcap.read_mcap(path)
    left = mcap.read_mcap(path, topic="/left/imu")
    np.testing.assert_array_equal(left.gyr[:, 0], np.arange(5.0))
    right = mcap.read_mcap(path, topic="/right/imu")  # frame_id length varies: the slow path
    np.testing.assert_array_equal(right.gyr[:, 0], np.arange(5.0))
    with pytest.raises(ValueError, match=r"no topic '/nope'"):
        mcap.read_mcap(path, topic="/nope")


def test_not_an_mcap_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"this is not mcap at all" * 10)
    with pytest.raises(ValueError, match=r"bad\.mcap"):
        mcap.read_mcap(bad)
    with pytest.raises(FileNotFoundError, match=r"missing\.mcap"):
        mcap.read_mcap(tmp_path / "missing.mcap")
    assert not os.path.exists(tmp_path / "missing.mcap")


@pytest.mark.parametrize("typename", sorted(set(mcap._TYPE_OF.values())))
def test_schema_text_is_rosbags_msgdef(typename):
    # the schemas are written from our own field table (no type store imported at start-up):
    # the text must be rosbags' ROS 2 Humble definition, byte for byte
    expected, _ = STORE.generate_msgdef(typename, ros_version=2)
    assert mcap.msgdef(typename) == expected.encode()


def test_message_records_are_the_mcap_librarys_bytes(tmp_path):
    """A batch of Message records laid out in bulk is, record by record, what mcap's own
    `Message.write` serialises (the sequence wrapping past 2^32 as a uint32 does)."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import Message

    from replay.formats.mcap_bulk import BulkWriter

    writer = BulkWriter(tmp_path / "x.mcap", "ros2", "test")
    channel = writer.add_channel("/imu/data_raw", "cdr", 0)
    writer._sequence[channel] = 2**32 - 2
    rng = np.random.default_rng(3)
    stamps = np.int64(1_700_000_000_123_456_789) + np.cumsum(rng.integers(1, 10**7, 5))
    payloads = rng.integers(0, 256, (5, 13), dtype=np.uint8)
    records = writer._message_records(channel, stamps, 13).reshape(5, -1)
    records[:, -13:] = payloads
    for i, stamp in enumerate(stamps.tolist()):
        builder = RecordBuilder()
        sequence = (2**32 - 2 + i) % 2**32
        Message(
            channel_id=channel, sequence=sequence, log_time=stamp, publish_time=stamp,
            data=payloads[i].tobytes(),
        ).write(builder)  # fmt: skip
        assert records[i].tobytes() == builder.end()
    writer.finish()


def test_a_threaded_replay_output_decodes_in_mcap_ros2_to_the_log_and_the_filter(
    tmp_path, monkeypatch
):
    """`orient replay -o x.mcap` lays its chunks' records out in the compressing threads and does
    not wait for a chunk at each step of the replay; its file must still be the log and the
    filter's estimate, message for message, as mcap_ros2 decodes it through mcap's indexed reader
    (CRCs checked), rosbags through the Message Index records and mcap's stream reader (Data End
    CRC checked) find it, sequence numbers counting up per channel. Truth: the recording itself, and the filter run on it in memory."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    from replay import formats, runner

    rec = synthetic.generate("slow-rotation", seed=5, duration_s=12, rate_hz=1000)
    log, out = tmp_path / "log.mcap", tmp_path / "out.mcap"
    formats.write(log, rec)
    # replay chunks across the file's chunks, made 1 MiB here (an estimates file's are 4 MiB)
    monkeypatch.setattr(runner, "CHUNK", 1500)
    monkeypatch.setattr(mcap, "ESTIMATES_CHUNK_BYTES", 1 << 20)
    runner.replay_log(str(log), output=str(out), progress=False)
    whole = runner.run(formats.read(log), progress=False).estimate
    with open(out, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 10  # many chunks, in several threads

    raw = decoded(out, mcap.RAW)
    est = decoded(out, mcap.ESTIMATE)
    tf = decoded(out, mcap.TF)
    assert len(raw) == len(est) == len(tf) == len(rec)

    def xyz(ms, name):
        return np.array([[getattr(m, name).x, getattr(m, name).y, getattr(m, name).z] for m in ms])

    def wxyz(qs):
        return np.array([[q.w, q.x, q.y, q.z] for q in qs])

    np.testing.assert_array_equal(xyz(raw, "angular_velocity"), rec.gyr)
    np.testing.assert_array_equal(xyz(raw, "linear_acceleration"), rec.acc)
    np.testing.assert_array_equal(wxyz([m.orientation for m in est]), whole.quat)
    np.testing.assert_array_equal(
        wxyz([m.transforms[0].transform.rotation for m in tf]), whole.quat
    )
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in est]
    assert stamps == [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in raw]
    assert np.all(np.diff(stamps) > 0)

    # Every Message Index entry (the MCAP spec's layout, read by hand) points at a Message record
    # of its channel with its log time, in the chunk's records as zstd decompresses them.
    import struct

    import zstandard

    data = out.read_bytes()
    for ci in chunks:
        at = ci.chunk_start_offset + 1 + 8 + 8 + 8
        size, _crc, name_len = struct.unpack_from("<QII", data, at)
        at += 16 + name_len
        (records_len,) = struct.unpack_from("<Q", data, at)
        records = zstandard.ZstdDecompressor().decompress(
            data[at + 8 : at + 8 + records_len], max_output_size=size
        )
        for channel, offset in ci.message_index_offsets.items():
            assert data[offset] == 0x07  # Message Index
            entries = np.frombuffer(
                data,
                "<u8",
                count=struct.unpack_from("<I", data, offset + 11)[0] // 8,
                offset=offset + 15,
            )
            for log_time, where in entries.reshape(-1, 2).tolist():
                assert records[where] == 0x05
                assert struct.unpack_from("<HIQ", records, where + 9)[::2] == (channel, log_time)

    # rosbags finds the messages through the chunks' Message Index records and decodes them
    from rosbags.highlevel import AnyReader

    with AnyReader([out], default_typestore=STORE) as reader:
        conns = [c for c in reader.connections if c.topic == mcap.ESTIMATE]
        found = [
            (stamp, reader.deserialize(raw, c.msgtype))
            for c, stamp, raw in reader.messages(connections=conns)
        ]
    assert [stamp for stamp, _ in found] == stamps
    np.testing.assert_array_equal(wxyz([m.orientation for _, m in found]), whole.quat)

    sequences: dict[int, list[int]] = {}
    with open(out, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Message):
                sequences.setdefault(record.channel_id, []).append(record.sequence)
    for seq in sequences.values():
        assert seq == list(range(len(seq)))
