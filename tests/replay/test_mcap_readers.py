"""Every kind of MCAP the project writes, opened by three readers it did not write.

- mcap's own Python reader, by its index and as a stream, CRCs checked (`validate_crcs=True`);
- rosbags' `AnyReader` (what a ROS user without ROS installed has), messages decoded by rosbags;
- Foxglove's `@mcap/core` under node (pinned in `mcap_js/package.json`), by its index as the
  Foxglove app opens a file, and as a stream, CRCs checked.

Each must see every message of every topic: the counts are those of the samples written.
The CSVs we write are read back by pyarrow.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from replay import synthetic
from replay.formats import mcap, mcap_bulk
from replay.formats.csv import write_csv

JS = Path(__file__).resolve().parent / "mcap_js"
STORE = get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="session")
def node_reader() -> Path:
    """The pinned @mcap/core, installed into tests/replay/mcap_js/node_modules when missing
    (`.ci/run` installs it first; a fresh checkout gets it here). No node is a failure, not a
    skip: this reader is the one Foxglove users have."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.fail("node and npm are needed to check our MCAP files with Foxglove's @mcap/core")
    if not (JS / "node_modules" / "@mcap" / "core").is_dir():
        done = subprocess.run(
            [npm, "ci", "--no-audit", "--no-fund"], cwd=JS, capture_output=True, text=True,
            timeout=600,
        )  # fmt: skip
        if done.returncode != 0:
            pytest.fail(f"npm ci in {JS} failed:\n{done.stdout}\n{done.stderr}")
    return JS / "read_mcap.mjs"


def _tally(out: dict, topic: str, log_time: int, size: int) -> None:
    t = out.setdefault(topic, {"count": 0, "first": None, "last": None, "bytes": 0})
    t["count"] += 1
    t["first"] = log_time if t["first"] is None else t["first"]
    t["last"] = log_time
    t["bytes"] += size


def read_mcap_python(path) -> dict:
    """Per topic: count, first and last log time, payload bytes, by mcap's indexed reader."""
    out: dict = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            _tally(out, channel.topic, message.log_time, len(message.data))
        stats = reader.get_summary().statistics
    counts = {t: v["count"] for t, v in out.items()}
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[k]: v for k, v in stats.channel_message_counts.items()} == counts
    assert stats.message_count == sum(counts.values())
    if counts:
        assert stats.message_start_time == min(v["first"] for v in out.values())
        assert stats.message_end_time == max(v["last"] for v in out.values())
    # The stream reader checks the data section's CRC (Data End) and every chunk's.
    streamed: Counter = Counter()
    topics = {}
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                streamed[topics[record.channel_id]] += 1
    assert dict(streamed) == counts
    return out


def read_rosbags(path) -> dict:
    """Per topic, as rosbags' AnyReader yields the messages; each decoded by rosbags, and its
    header stamp must be the MCAP log time."""
    out: dict = {}
    with AnyReader([Path(path)], default_typestore=STORE) as reader:
        listed = {c.topic: c.msgcount for c in reader.connections}
        for conn, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.msgtype == "tf2_msgs/msg/TFMessage":
                msg = msg.transforms[0]
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp == timestamp, (conn.topic, stamp, timestamp)
            _tally(out, conn.topic, timestamp, len(raw))
    assert listed == {t: v["count"] for t, v in out.items()}
    return out


def read_foxglove(node_reader: Path, path) -> dict:
    done = subprocess.run(
        ["node", str(node_reader), str(path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    for how in ("indexed", "stream"):
        assert "error" not in result[how], f"@mcap/core ({how}): {result[how]['error']}"
    assert result["stream"]["complete"]
    assert result["indexed"]["topics"] == result["stream"]["topics"]
    stats = result["indexed"]["statistics"]
    topics = result["indexed"]["topics"]
    assert int(stats["messageCount"]) == sum(v["count"] for v in topics.values())
    return {t: {**v, "first": int(v["first"]), "last": int(v["last"])} for t, v in topics.items()}


SLOTS = object()  # in `expected`: as many as `bias_slots` says


def bias_slots(path) -> int:
    """How many /imu/bias messages a file with estimates holds: one per 100 ms of log time that
    has an /imu/data message (the first of it), log times as mcap's reader gives them."""
    with open(path, "rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(topics=[mcap.ESTIMATE])]
    return len({t // 100_000_000 for t in times})


def check_three_readers(node_reader, path, expected: dict[str, int]) -> dict:
    """All three readers see `expected` (topic -> message count), the same times and bytes; a
    count of SLOTS is the 10 Hz /imu/bias's (`bias_slots`)."""
    ours = read_mcap_python(path)
    expected = {t: bias_slots(path) if n is SLOTS else n for t, n in expected.items()}
    assert {t: v["count"] for t, v in ours.items()} == expected
    assert read_rosbags(path) == ours
    assert read_foxglove(node_reader, path) == ours
    return ours


def _expected(n, mag=True, truth=False, estimates=True, bias=True):
    out = {mcap.RAW: n}
    if mag:
        out[mcap.MAG] = n
    if truth:
        out[mcap.TRUTH] = n
    if estimates:
        out[mcap.ESTIMATE] = n
        out[mcap.TF] = n
        if bias:  # the writers given the filter's bias (all but a bare McapWriter here)
            out[mcap.BIAS] = SLOTS
    return out


# --------------------------------------------------------------------------------------------
# Files written by the library and by `orient replay -o x.mcap` from every input format
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def motion():
    return synthetic.generate("slow-rotation", seed=3, duration_s=4, rate_hz=200)


def test_write_mcap_of_a_recording_and_its_estimate(node_reader, tmp_path, motion):
    from estimator import OrientationFilter

    est = OrientationFilter().update(motion.t, motion.gyr, motion.acc, motion.mag)
    path = tmp_path / "w.mcap"
    mcap.write_mcap(path, motion, est, batch=97)  # many batches: topics interleave in chunks
    check_three_readers(node_reader, path, _expected(len(motion), truth=True))
    raw_only = tmp_path / "raw.mcap"
    mcap.write_mcap(raw_only, motion)
    check_three_readers(node_reader, raw_only, _expected(len(motion), truth=True, estimates=False))


def test_many_chunks_each_with_its_message_indexes(node_reader, tmp_path):
    """An hour-like file in miniature: small chunks, several per batch, and batches that span
    chunks; every chunk index points at one Message Index record per channel in the chunk."""
    rec = synthetic.generate("fast-rotation", seed=1, duration_s=20, rate_hz=400)
    path = tmp_path / "many.mcap"
    with mcap.McapWriter(path, chunk_bytes=40_000, workers=2) as w:
        for i in range(0, len(rec), 1500):
            j = min(i + 1500, len(rec))
            t_ns = np.rint(rec.t[i:j] * 1e9).astype(np.int64)
            w.write_raw(t_ns, rec.gyr[i:j], rec.acc[i:j], rec.mag[i:j])
            w.write_estimates(t_ns, rec.quat[i:j], np.full((j - i, 3), 0.01))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert len(summary.chunk_indexes) > 50
    for ci in summary.chunk_indexes:
        assert ci.message_index_offsets and ci.message_index_length > 0
        end = ci.chunk_start_offset + ci.chunk_length
        assert min(ci.message_index_offsets.values()) == end
    check_three_readers(node_reader, path, _expected(len(rec), bias=False))


def _write_input(kind: str, rec, root: Path) -> Path:
    """`rec` as a log of `kind`, written by the tools that kind comes from."""
    t_ns = 1_700_000_000_000_000_000 + np.rint(rec.t * 1e9).astype(np.int64)
    if kind == "csv":
        write_csv(root / "in.csv", rec)
        return root / "in.csv"
    if kind == "mcap":
        mcap.write_mcap(root / "in.mcap", rec)
        return root / "in.mcap"
    if kind == "euroc":
        from tests.replay.test_formats import write_euroc

        return write_euroc(root / "seq", t_ns, rec.gyr, rec.acc, rec.quat).parents[2]
    if kind in ("ros2-sqlite3", "ros1"):
        from rosbags.rosbag1 import Writer as Bag1Writer
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Bag2Writer

        from tests.replay.test_formats import ros_messages

        ros1 = kind == "ros1"
        store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        _, msgs = ros_messages(store, rec, ros1=ros1)
        if ros1:
            path, writer, encode = (
                root / "in.bag",
                Bag1Writer(root / "in.bag"),
                store.serialize_ros1,
            )
        else:
            path, encode = root / "bag", store.serialize_cdr
            writer = Bag2Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3)
        imu_type, mag_type = "sensor_msgs/msg/Imu", "sensor_msgs/msg/MagneticField"
        with writer as w:
            imu_c = w.add_connection("/imu", imu_type, typestore=store)
            mag_c = w.add_connection("/mag", mag_type, typestore=store)
            for ns, imu, mag in msgs:
                w.write(imu_c, ns, encode(imu, imu_type))
                w.write(mag_c, ns, encode(mag, mag_type))
        return path
    if kind == "broad":
        import h5py

        path = root / "trial.hdf5"
        with h5py.File(path, "w") as f:  # BROAD's layout (see DESIGN.md)
            f.attrs["sampling_rate"] = rec.rate_hz
            f["imu_gyr"], f["imu_acc"], f["imu_mag"] = rec.gyr, rec.acc, rec.mag
            f["opt_quat"] = rec.quat
            f["movement"] = np.ones(len(rec), dtype=bool)
        return path
    if kind == "can":
        from tests.replay.test_can_log import j1939_messages, write_log

        path = root / "run.blf"
        write_log(path, j1939_messages(rec))
        return path
    raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind", ["csv", "mcap", "euroc", "ros2-sqlite3", "ros1", "broad", "can"]
)  # fmt: skip
def test_replay_output_from_every_input_format(node_reader, tmp_path, motion, kind):
    from replay.runner import replay_log

    log = _write_input(kind, motion, tmp_path)
    out = tmp_path / "out.mcap"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # notes about the inputs are not what is checked here
        result = replay_log(str(log), output=str(out), progress=False)
    n = result.samples
    assert n >= len(motion) - 2  # (a CAN log pairs frames: the last may be left out)
    has_mag = kind not in ("euroc", "can")
    has_truth = kind in ("csv", "mcap", "euroc", "broad")
    check_three_readers(node_reader, out, _expected(n, mag=has_mag, truth=has_truth))


def test_csv_we_write_reads_back_in_pyarrow(tmp_path, motion):
    import pyarrow.csv

    from replay.runner import replay_log

    write_csv(tmp_path / "in.csv", motion)
    table = pyarrow.csv.read_csv(tmp_path / "in.csv")
    assert table.num_rows == len(motion)
    np.testing.assert_array_equal(table["gyr_x"].to_numpy(), motion.gyr[:, 0])
    np.testing.assert_array_equal(table["mag_z"].to_numpy(), motion.mag[:, 2])
    replay_log(str(tmp_path / "in.csv"), output=str(tmp_path / "out.csv"), progress=False)
    out = pyarrow.csv.read_csv(tmp_path / "out.csv")
    assert out.num_rows == len(motion)
    q = np.column_stack([out[c].to_numpy() for c in ("q_w", "q_x", "q_y", "q_z")])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    np.testing.assert_array_equal(out["true_q_w"].to_numpy(), motion.quat[:, 0])


# --------------------------------------------------------------------------------------------
# Files cut off mid-write, and recovered
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flushed(tmp_path_factory, motion):
    """A file flushed (one chunk ended) every 50 samples, as the daemon's recorder does."""
    path = tmp_path_factory.mktemp("flushed") / "f.mcap"
    w = mcap.McapWriter(path)
    for i in range(0, len(motion), 50):
        t_ns = np.rint(motion.t[i : i + 50] * 1e9).astype(np.int64)
        s = slice(i, i + 50)
        w.write_raw(t_ns, motion.gyr[s], motion.acc[s], motion.mag[s])
        w.write_estimates(t_ns, motion.quat[s], np.full((t_ns.size, 3), 0.02))
        w.flush()
    w.close()
    return path


@pytest.mark.parametrize("where", ["mid-chunk", "after-index", "in-summary"])
def test_a_cut_off_file_is_recovered_whole_up_to_its_last_complete_chunk(
    node_reader, tmp_path, flushed, where
):
    with open(flushed, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    k = len(chunks) // 2
    if where == "mid-chunk":
        cut, kept = chunks[k].chunk_start_offset + chunks[k].chunk_length // 2, chunks[:k]
    elif where == "after-index":  # the chunk and its message indexes, nothing more
        cut = chunks[k].chunk_start_offset + chunks[k].chunk_length + chunks[k].message_index_length
        kept = chunks[: k + 1]
    else:
        cut, kept = summary_start(flushed) + 40, chunks
    cut_file = tmp_path / "cut.mcap"
    cut_file.write_bytes(flushed.read_bytes()[:cut])
    assert not mcap_bulk.complete(cut_file)
    # What mcap's own reader finds in those complete chunks, per topic, is the truth to meet.
    topics = {c.id: c.topic for c in summary.channels.values()}
    expected: Counter = Counter()
    with open(flushed, "rb") as f:
        found = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    for chunk in found[: len(kept)]:
        for record in breakup_chunk(chunk, validate_crc=True):
            if isinstance(record, Message):
                expected[topics[record.channel_id]] += 1
    kept_info = mcap_bulk.recover(cut_file)
    assert kept_info["messages"] == sum(expected.values())
    assert kept_info["cut"] == (where != "in-summary")  # a cut summary loses no message
    assert mcap_bulk.complete(cut_file)
    check_three_readers(node_reader, cut_file, dict(expected))


def summary_start(path) -> int:
    with open(path, "rb") as f:
        f.seek(-8 - 29, 2)
        footer = f.read(29)
    return int.from_bytes(footer[9:17], "little")


def test_recover_of_something_not_mcap_says_so(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match=r"x\.mcap: not an MCAP file that can be recovered"):
        mcap_bulk.recover(bad)
    assert bad.read_bytes() == b"not an mcap file at all"  # left as it was


def test_our_sequential_reader_skips_only_the_message_indexes(flushed):
    """`mcap_bulk.StreamReader` (used to read files sequentially) yields what mcap's own yields,
    less the Message Index records, CRCs checked: caught here if a new mcap changes its insides."""
    from mcap.records import MessageIndex

    with open(flushed, "rb") as f:
        theirs = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    with open(flushed, "rb") as f:
        ours = list(mcap_bulk.StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    assert sum(isinstance(r, MessageIndex) for r in theirs) > 20
    assert ours == [r for r in theirs if not isinstance(r, MessageIndex)]
