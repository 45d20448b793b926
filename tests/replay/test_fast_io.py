"""The fast paths of replay: compiled CSV text, verbatim CSV rows, and the streamed estimates files.

Oracles: Python's own `float` for the text, the input file's bytes for the verbatim copy, the
careful reader (`read_csv`) and the sequential filter for the estimates.
"""

from __future__ import annotations

import decimal
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator import OrientationFilter
from replay import formats, runner, synthetic
from replay.formats import numtext
from replay.formats.csv import read_csv


def _cells(text: bytes) -> list[str]:
    return text.decode().replace("\n", ",").split(",")[:-1]


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


def test_floats_read_back_bit_for_bit_at_every_magnitude():
    rng = np.random.default_rng(7)
    n = 50_000
    values = np.concatenate(
        [
            rng.standard_normal(n),
            rng.uniform(-1, 1, n),
            10.0 ** rng.uniform(-30, 14, n) * rng.choice([-1.0, 1.0], n),
            np.round(rng.standard_normal(n), 4),
            np.arange(n) * 0.001,
            [
                0.0,
                -0.0,
                np.nan,
                np.inf,
                -np.inf,
                0.1,
                0.30000000000000004,
                1e-5,
                9.999999999999999e-5,
            ],
            [5e-324, 1e-300, 1e300, 1e14, -2.5e15, 1e-31],  # outside the kernel's range: repr
        ]
    )
    text = numtext.rows([values])
    back = np.array([float(c) for c in _cells(text)])
    assert _same_bits(back, values)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=20))
def test_any_float_reads_back_exactly(values):
    values = np.array(values, dtype=np.float64)
    back = np.array([float(c) for c in _cells(numtext.rows([values[:, None]]))])
    assert _same_bits(back, values)


def test_round_values_are_short_like_repr():
    values = np.array([0.1, 1.5, 2.0, 1e-5, 0.0001, 123456.75, -0.25, 3.0e-8])
    assert _cells(numtext.rows([values])) == [repr(float(v)) for v in values]


# What the formatter wrote before it put the digits straight in place (its text, captured from
# that version): one value per branch (0.0ddd, ddd.ddd, d.ddde-XX, whole, 15 or 17 digits).
_WRITTEN_BEFORE = {
    0.7071067811865476: "0.70710678118654757", -0.5: "-0.5", 0.012345678901234568:
    "0.012345678901234568", -0.0012345: "-0.0012345", 0.00012345678901234567:
    "0.00012345678901234567", 9.80665: "9.80665", 123.456: "123.456", 12345678901234.5:
    "12345678901234.5", -3.0000000000000004: "-3.0000000000000004", 1.2345678901234567e-05:
    "1.2345678901234568e-05", -9.999999999999999e-05: "-9.9999999999999991e-05", 3.5e-07:
    "3.5e-07", 1e-20: "9.9999999999999995e-21", 2.0: "2.0", 7.0: "7.0", 12.0: "12.0", -0.0:
    "-0.0", 0.30000000000000004: "0.30000000000000004", 1.5e-30: "1.4999999999999999e-30",
}  # fmt: skip


def test_the_text_is_the_same_as_before_and_reads_back():
    values = np.array(list(_WRITTEN_BEFORE))
    cells = _cells(numtext.rows([values]))
    assert cells == list(_WRITTEN_BEFORE.values())
    assert _same_bits(np.array([float(c) for c in cells]), values)


def _significant(x: float, n: int) -> str:
    """x rounded to n significant digits (ties away from zero), by the decimal module."""
    with decimal.localcontext(decimal.Context(prec=n, rounding=decimal.ROUND_HALF_UP)):
        return f"{+decimal.Decimal(x):.{n - 1}e}"


def _spec_cell(x: float) -> str:
    """The cell numtext's docstring promises, spelt by the decimal module (not our code): the
    nearest decimal of 15 significant digits if it reads back to x (tried from 1e-8 up), else
    of 17; trailing zeros dropped; positional for 1e-4 <= |x| < 1e16, else d.ddde±XX; whole
    numbers, zeros and non-finite values as repr has them."""
    if x != x or x in (math.inf, -math.inf) or x == 0.0 or x == math.floor(x):
        return repr(x)
    digits = _significant(x, 17)
    if int(digits.split("e")[1]) >= -8 and float(_significant(x, 15)) == x:
        digits = _significant(x, 15)
    mantissa, exponent = digits.split("e")
    sign, mantissa = ("-", mantissa[1:]) if mantissa.startswith("-") else ("", mantissa)
    figures, e10 = mantissa.replace(".", "").rstrip("0"), int(exponent)
    if -4 <= e10 < 0:
        return f"{sign}0.{'0' * (-e10 - 1)}{figures}"
    if 0 <= e10 < 16:
        whole, fraction = figures[: e10 + 1].ljust(e10 + 1, "0"), figures[e10 + 1 :]
        return f"{sign}{whole}.{fraction or '0'}"
    point = f"{figures[0]}.{figures[1:]}" if len(figures) > 1 else figures
    return f"{sign}{point}e{'-' if e10 < 0 else '+'}{abs(e10):02d}"


def test_the_text_is_the_documented_spelling_at_every_magnitude():
    # Every branch (0.0ddd, ddd.ddd, d.ddde-XX, 15 or 17 digits, carries into the next power of
    # ten) against the spelling made by the decimal module; the kernel writes its digits with
    # 8-byte stores, so cells of every length in every position of a row are covered. From 1e-6
    # up, where x * 10^k is one exact product; below, two (a double-double), whose last digit may
    # be the other neighbour of a near-tie: that text reads back too (tested above), so is kept.
    rng = np.random.default_rng(21)
    n = 40_000
    powers = 10.0 ** rng.integers(-6, 14, n)
    scale = 10.0 ** rng.integers(0, 9, n)
    values = np.concatenate(
        [
            rng.standard_normal(n) * 10.0 ** rng.integers(-5, 8, n),
            10.0 ** rng.uniform(-6, 14, n) * rng.choice([-1.0, 1.0], n),
            np.rint(rng.uniform(-1e4, 1e4, n) * scale) / scale,  # a few decimals
            np.nextafter(powers, 0.0),
            np.nextafter(powers, np.inf),
            powers,
            [0.1, 0.30000000000000004, 1e-4, 9.999999999999999e-5, 9.999999999999998e13],
        ]
    )
    values = values[np.abs(values) >= 1e-6]
    values = values[: values.size // 7 * 7].reshape(-1, 7)
    cells = _cells(numtext.rows([values], workers=2))
    assert cells == [_spec_cell(float(v)) for v in values.reshape(-1)]


def test_cells_repeated_from_the_row_above_are_spelt_like_any_other():
    # A cell with the bits of the one above it is written from that cell's held text: runs of
    # repeats of every length, in some columns and not others, of every length of text, signs,
    # zeros of both signs (different bits, different text) and NaN, against the decimal module's
    # spelling of each cell on its own.
    rng = np.random.default_rng(8)
    n, m = 6_000, 5
    fresh = rng.standard_normal((n, m)) * 10.0 ** rng.integers(-5, 6, (n, m))
    fresh[rng.random((n, m)) < 0.05] = rng.choice([0.0, -0.0, np.nan, 2.0, 0.25], 1)[0]
    values = fresh.copy()
    keep = rng.random((n, m)) < np.array([0.0, 0.5, 0.9, 0.98, 1.0])  # per column
    for i in range(1, n):
        values[i, keep[i]] = values[i - 1, keep[i]]
    values[n // 2, 3] = -0.0
    values[n // 2 + 1, 3] = 0.0
    cells = _cells(numtext.rows([values], workers=2))
    assert cells == [_spec_cell(float(v)) if v == v else "nan" for v in values.reshape(-1)]


def test_text_arrays_used_again_give_each_call_its_own_rows():
    # The writer hands the formatter the same arrays for every chunk: larger chunks grow them,
    # smaller ones leave stale text past their end, none of which may reach the rows.
    rng = np.random.default_rng(9)
    kept: list = []
    for n in (9_000, 20_000, 300, 20_000, 8_193):
        values = rng.standard_normal((n, 3)) * 10.0 ** rng.integers(-4, 4, (n, 3))
        flags = rng.integers(0, 7, n)
        parts = numtext.row_parts([values, flags], workers=2, buffers=kept)
        got = b"".join(bytes(p) for p in parts)  # (valid until the next call)
        assert got == numtext.rows([values, flags])
    assert 1 <= len(kept) <= 2


def test_verbatim_rows_of_every_length_are_copied_exactly():
    # Rows copied 8 bytes a move: lengths 0 to 40 at every alignment, up to the text's last byte.
    rng = np.random.default_rng(4)
    lengths = rng.integers(0, 41, 5_000)
    rows = [bytes(rng.integers(33, 127, k, dtype=np.uint8)) for k in lengths]
    text = b"\n".join(rows)  # no line end after the last row: it ends at the buffer's end
    buf = np.frombuffer(text, np.uint8)
    ends = np.cumsum(lengths + 1) - 1
    starts = ends - lengths
    cells = np.arange(len(rows), dtype=np.int64)
    out = numtext.rows([cells], prefix=buf, starts=starts, ends=ends)
    assert out == b"".join(r + b",%d\n" % i for i, r in enumerate(rows))


def test_ints_bools_and_verbatim_prefixes_in_order():
    prefix = np.frombuffer(b"a,b\nc,d\n", np.uint8)
    text = numtext.rows(
        [np.array([1.5, -2.0]), np.array([-(2**63), 2**63 - 1]), np.array([True, False])],
        prefix=prefix,
        starts=np.array([0, 4]),
        ends=np.array([3, 7]),
    )
    assert text == b"a,b,1.5,-9223372036854775808,1\nc,d,-2.0,9223372036854775807,0\n"


def _csv_log(tmp_path, seconds=20, **kwargs):
    rec = synthetic.generate("slow-rotation", seed=5, duration_s=seconds, **kwargs)
    path = tmp_path / "log.csv"
    formats.write(path, rec)
    return rec, path


def _sequential_estimate(rec):
    return OrientationFilter().update(rec.t, rec.gyr, rec.acc, rec.mag)


def test_estimates_csv_copies_the_input_rows_verbatim(tmp_path, monkeypatch):
    rec, log = _csv_log(tmp_path)
    # Text the writer would never produce: padded digits, CRLF line ends, another column order.
    lines = log.read_text().splitlines()
    header = lines[0].split(",")
    order = [header.index(c) for c in reversed(header)]
    rows = [",".join(line.split(",")[k] for k in order) for line in lines[1:]]
    rows = [r.replace("9.80665", "9.806650") for r in rows]
    log.write_bytes(("\r\n".join([",".join(reversed(header)), *rows]) + "\r\n").encode())
    monkeypatch.setattr(runner, "CHUNK", 700)  # several chunks
    out = tmp_path / "out.csv"
    runner.replay_log(str(log), output=str(out), progress=False)
    written = out.read_text().splitlines()
    n_in = len(header)
    truth = {"q_w", "q_x", "q_y", "q_z", "bias_x", "bias_y", "bias_z"}
    expected = ["true_" + c if c in truth else c for c in reversed(header)]
    assert written[0].split(",")[:n_in] == expected
    assert [",".join(w.split(",")[:n_in]) for w in written[1:]] == rows  # the input, to the byte
    est = _sequential_estimate(read_csv(log))
    back = read_csv(out)  # the estimates file reads back: truth from true_*, estimate in q_*
    np.testing.assert_array_equal(back.quat, rec.quat)
    cells = np.array([w.split(",") for w in written[1:]])
    names = written[0].split(",")
    for k, c in enumerate(("q_w", "q_x", "q_y", "q_z")):
        assert _same_bits(cells[:, names.index(c)].astype(np.float64), est.quat[:, k])
    assert _same_bits(cells[:, names.index("std_z")].astype(np.float64), est.attitude_std[:, 2])
    assert _same_bits(cells[:, names.index("flags")].astype(np.float64), est.flags)


def test_a_chunk_the_fast_parser_refuses_keeps_the_columns(tmp_path, monkeypatch):
    rec, log = _csv_log(tmp_path, seconds=10)
    lines = log.read_text().splitlines()
    lines.insert(1300, "")  # a blank line in the third chunk: read again by the careful reader
    log.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(runner, "CHUNK", 500)
    out = tmp_path / "out.csv"
    runner.replay_log(str(log), output=str(out), progress=False)
    back = read_csv(out)
    assert len(back) == len(rec)
    np.testing.assert_array_equal(back.gyr, rec.gyr)
    np.testing.assert_array_equal(back.t, rec.t)
    est = _sequential_estimate(rec)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    names = out.read_text().splitlines()[0].split(",")
    assert _same_bits(data[:, names.index("q_x")], est.quat[:, 1])


@pytest.mark.parametrize("calibrated", [False, True])
def test_the_output_holds_the_logged_samples_and_the_calibrated_estimate(tmp_path, calibrated):
    """With a calibration the estimate comes from the calibrated samples, but the output's
    sample columns stay the log's own (so replaying it with the calibration again is right)."""
    rec, log = _csv_log(tmp_path, seconds=5)
    out = tmp_path / "out.csv"

    def twice(chunk):
        from dataclasses import replace

        return replace(chunk, gyr=chunk.gyr * 2.0)

    runner.replay_log(
        str(log), output=str(out), calibrate=twice if calibrated else None, progress=False
    )
    back = read_csv(out)
    np.testing.assert_array_equal(back.gyr, rec.gyr)
    est = OrientationFilter().update(
        rec.t, rec.gyr * (2.0 if calibrated else 1.0), rec.acc, rec.mag
    )
    written = np.loadtxt(out, delimiter=",", skiprows=1, usecols=_columns(out, "q_w", "q_z"))
    np.testing.assert_array_equal(written, est.quat)


def test_imu_data_carries_the_calibrated_rate_and_acceleration(tmp_path):
    """In an MCAP output /imu/data_raw is the log's samples, /imu/data the filter's view: the
    calibrated rate less the estimated bias (which is the calibrated gyro's), as the daemon
    records it."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rec, log = _csv_log(tmp_path, seconds=5)
    out = tmp_path / "out.mcap"

    def calibrate(chunk):
        from dataclasses import replace

        return replace(chunk, gyr=chunk.gyr * 2.0 + 0.01, acc=chunk.acc * 1.01)

    runner.replay_log(str(log), output=str(out), calibrate=calibrate, progress=False)
    seen = calibrate(rec)
    est = OrientationFilter().update(seen.t, seen.gyr, seen.acc, seen.mag)
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = {"/imu/data": [], "/imu/data_raw": []}
        for _, channel, _, m in reader.iter_decoded_messages(topics=list(msgs)):
            msgs[channel.topic].append(m)

    def vectors(topic, field):
        return np.array([[getattr(m, field).x, getattr(m, field).y, getattr(m, field).z]
                         for m in msgs[topic]])  # fmt: skip

    np.testing.assert_array_equal(vectors("/imu/data_raw", "angular_velocity"), rec.gyr)
    np.testing.assert_array_equal(
        vectors("/imu/data", "angular_velocity"), seen.gyr - est.gyro_bias
    )
    np.testing.assert_array_equal(vectors("/imu/data", "linear_acceleration"), seen.acc)


def _columns(path, first: str, last: str) -> range:
    header = open(path).readline().strip().split(",")
    return range(header.index(first), header.index(last) + 1)


def _mcap_log(tmp_path, seconds=20):
    rec = synthetic.generate("slow-rotation", seed=6, duration_s=seconds)
    path = tmp_path / "log.mcap"
    formats.write(path, rec)
    return rec, path


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_threaded_replay_writes_the_same_bytes_as_the_sequential_one(tmp_path, monkeypatch, suffix):
    rec, log = (_csv_log if suffix == ".csv" else _mcap_log)(tmp_path)
    monkeypatch.setattr(runner, "CHUNK", 2500)
    outs = {}
    for threads in (False, True):
        out = tmp_path / f"out-{threads}{suffix}"
        result = runner.replay_log(str(log), output=str(out), threads=threads, progress=False)
        outs[threads] = (out.read_bytes(), result)
    assert outs[True][0] == outs[False][0]
    a, b = outs[True][1], outs[False][1]
    assert a.samples == b.samples == len(rec)
    assert a.errors_deg == b.errors_deg and a.notes == b.notes
    np.testing.assert_array_equal(a.trace.quat, b.trace.quat)
    np.testing.assert_array_equal(a.final_bias, b.final_bias)


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
@pytest.mark.parametrize("threads", [False, True])
def test_a_failure_mid_way_leaves_every_chunk_before_it_readable(
    tmp_path, monkeypatch, suffix, threads
):
    rec, log = (_csv_log if suffix == ".csv" else _mcap_log)(tmp_path)
    out = tmp_path / f"out{suffix}"
    seen = []

    def dies_on_the_fourth_chunk(chunk):
        seen.append(len(chunk))
        if len(seen) == 4:
            raise RuntimeError("boom")
        return chunk

    monkeypatch.setattr(runner, "CHUNK", len(rec) // 6)
    with pytest.raises(RuntimeError, match="boom"):
        runner.replay_log(
            str(log), output=str(out), calibrate=dies_on_the_fourth_chunk,
            threads=threads, progress=False,
        )  # fmt: skip
    back = formats.read(out)
    done = sum(seen[:3])
    assert len(back) == done > 0  # the three chunks before the failure, whole
    np.testing.assert_array_equal(back.gyr, rec.gyr[:done])


def test_a_reader_error_reaches_the_caller_after_the_chunks_before_it(tmp_path, monkeypatch):
    rec, log = _csv_log(tmp_path, seconds=10)
    lines = log.read_text().splitlines()
    cells = lines[1301].split(",")
    cells[1] = "oops"
    lines[1301] = ",".join(cells)
    log.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(runner, "CHUNK", 500)
    out = tmp_path / "out.csv"
    with pytest.raises(ValueError, match=r"log\.csv, line 1302, column gyr_x: 'oops' is not a"):
        runner.replay_log(str(log), output=str(out), progress=False)
    back = read_csv(out)  # the two chunks before the bad one, whole
    np.testing.assert_array_equal(back.gyr, rec.gyr[:1000])


def _write_bag(path, rec, mag: bool):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from replay.formats import mcap, ros_cdr

    store = get_typestore(Stores.ROS2_HUMBLE)
    t_ns = mcap._t_ns(rec)
    cov = np.zeros(9)
    cov[0] = -1.0
    imu = ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": "imu_link"})
    rows = imu.encode(
        t_ns,
        {
            "orientation_covariance": cov,
            "angular_velocity": rec.gyr,
            "linear_acceleration": rec.acc,
        },
    )
    field = ros_cdr.Layout.build(ros_cdr.MAGNETIC_FIELD, {"frame_id": "imu_link"})
    mags = field.encode(t_ns + 500_000, {"magnetic_field": rec.mag / 1e6})
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        c_imu = w.add_connection("/imu/data_raw", "sensor_msgs/msg/Imu", typestore=store)
        c_mag = w.add_connection("/imu/mag", "sensor_msgs/msg/MagneticField", typestore=store)
        for k, stamp in enumerate(t_ns.tolist()):
            w.write(c_imu, stamp, rows[k].tobytes())
            if mag and k % 2 == 0:
                w.write(c_mag, stamp + 500_000, mags[k].tobytes())


@pytest.mark.parametrize("mag", [False, True])
def test_a_sqlite_bag_read_in_blocks_matches_rosbags_message_by_message(tmp_path, monkeypatch, mag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from replay.formats import rosbag

    rec = synthetic.generate("slow-rotation", seed=8, duration_s=30)
    bag = tmp_path / "bag"
    _write_bag(bag, rec, mag)
    monkeypatch.setattr(rosbag, "_BATCH", 700)
    fast = formats.read(bag)
    # Oracle: rosbags' own deserialiser, message by message.
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == "/imu/data_raw"]
        assert rosbag._sqlite_storages(reader) is not None  # the block path is the one tested
        listed = [(c.topic, c.msgtype) for c in reader.connections]
        msgs = [reader.deserialize(d, c.msgtype) for c, _, d in reader.messages(connections=conns)]
    gyr = np.array(
        [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in msgs]
    )
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs]
    np.testing.assert_array_equal(fast.gyr, gyr)
    assert fast.meta["t_ns"].tolist() == stamps
    # Opened by sqlite alone (rosbags' reader counts every message as it opens a bag).
    plain = rosbag._PlainBag.open(bag)
    assert plain is not None
    assert [(c.topic, c.msgtype) for c in plain.connections] == listed
    # And the same recording as through rosbags' reader and its message iterator (the path for
    # other bags).
    monkeypatch.setattr(rosbag._PlainBag, "open", classmethod(lambda cls, where: None))
    monkeypatch.setattr(rosbag, "_sqlite_storages", lambda reader: None)
    slow = formats.read(bag)
    for name in ("t", "gyr", "acc", "mag"):
        a, b = getattr(fast, name), getattr(slow, name)
        if a is None or b is None:
            assert a is None and b is None and name == "mag" and not mag
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_rows_formatted_in_threads_are_the_same_bytes():
    rng = np.random.default_rng(9)
    n = 20_000
    floats = rng.standard_normal((n, 5))
    ints = rng.integers(-(10**12), 10**12, (n, 2))
    text = b"".join(b"row%d,x" % i + b"\n" for i in range(n))
    buf = np.frombuffer(text, np.uint8)
    ends = np.flatnonzero(buf == 10)
    starts = np.concatenate([[0], ends[:-1] + 1])
    args = dict(prefix=buf, starts=starts, ends=ends)
    one = numtext.rows([floats, ints], workers=1, **args)
    assert numtext.rows([floats, ints], workers=3, **args) == one
    assert one.splitlines()[123].startswith(b"row123,x,")


@pytest.mark.parametrize("level", [1, -3])
def test_chunks_compressed_in_threads_give_the_same_file(tmp_path, level):
    from replay.formats.mcap import McapWriter

    rec = synthetic.generate("slow-rotation", seed=10, duration_s=30)
    est = _sequential_estimate(rec)
    t_ns = np.int64(1_700_000_000_000_000_000) + np.rint(rec.t * 1e9).astype(np.int64)
    files = []
    for workers in (0, 2):
        path = tmp_path / f"w{workers}.mcap"
        with McapWriter(path, chunk_bytes=1 << 16, level=level, workers=workers) as w:
            for i in range(0, len(rec), 1000):
                j = i + 1000
                w.write_raw(t_ns[i:j], rec.gyr[i:j], rec.acc[i:j], rec.mag[i:j])
                w.write_estimates(t_ns[i:j], est.quat[i:j], est.attitude_std[i:j], rec.gyr[i:j])
                if i == 3000:
                    w.write_raw(t_ns[i:j], rec.gyr[i:j], rec.acc[i:j], truth_quat=rec.quat[i:j])
                w.flush()
        files.append(path.read_bytes())
    assert files[0] == files[1]


def test_a_replayed_mcap_reads_with_mcaps_own_reader_and_decoder(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rec, log = _mcap_log(tmp_path, seconds=30)
    out = tmp_path / "out.mcap"
    runner.replay_log(str(log), output=str(out), progress=False)
    est = _sequential_estimate(formats.read(log))
    quats, counts, log_ns = [], {}, []
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/imu/data":
                log_ns.append(message.log_time)
                q = msg.orientation
                quats.append([q.w, q.x, q.y, q.z])
    assert counts.pop("/imu/bias") == len(np.unique(np.array(log_ns) // 100_000_000))  # 10 Hz
    assert counts == {
        t: len(rec) for t in ("/imu/data_raw", "/imu/mag", "/imu/data", "/tf", "/imu/truth")
    }
    np.testing.assert_array_equal(np.array(quats), est.quat)


@pytest.mark.parametrize("samples", [1, 7, 333, 5000])
@pytest.mark.parametrize("ending", ["\n", "\r\n", ""])
def test_chunks_of_any_size_read_the_same_rows(tmp_path, monkeypatch, samples, ending):
    from replay.formats import csv as rcsv
    from replay.formats.align import concat

    monkeypatch.setattr(rcsv, "_BLOCK_BYTES", 1000)  # many reads a chunk, rows cut across reads
    _, log = _csv_log(tmp_path, seconds=8)
    lines = log.read_text().splitlines()
    log.write_bytes(("\r\n" if ending == "\r\n" else "\n").join(lines).encode() + ending.encode())
    chunks = list(formats.iter_read(log, samples=samples))
    assert all(len(c) == samples for c in chunks[:-1]) and 0 < len(chunks[-1]) <= samples
    whole = concat(chunks)
    careful = read_csv(log)
    for name in ("t", "gyr", "acc", "mag", "quat", "gyro_bias"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(careful, name), err_msg=name)
    # Each chunk's row text is its rows, without line ends.
    text = [
        bytes(c.meta["csv_rows"].text[a:b])
        for c in chunks
        for a, b in zip(c.meta["csv_rows"].starts, c.meta["csv_rows"].ends, strict=True)
    ]
    assert [t.decode() for t in text] == lines[1:]


def _format_and_compress_in_threads(path: str) -> None:
    from replay.formats.mcap import McapWriter

    rows = np.random.default_rng(0).standard_normal((20_000, 3))
    assert len(numtext.rows([rows], workers=2).splitlines()) == 20_000
    t_ns = np.arange(5000, dtype=np.int64) * 1_000_000
    with McapWriter(path, chunk_bytes=1 << 14, workers=2) as w:
        w.write_raw(t_ns, rows[:5000], rows[:5000] + 9.8)


def test_the_thread_pools_work_in_a_forked_process(tmp_path):
    import multiprocessing

    _format_and_compress_in_threads(str(tmp_path / "parent.mcap"))  # the parent's pools exist
    child = multiprocessing.get_context("fork").Process(
        target=_format_and_compress_in_threads, args=(str(tmp_path / "child.mcap"),)
    )
    child.start()
    try:
        child.join(timeout=60)
        assert child.exitcode == 0  # None: it hung on a pool whose threads stayed in the parent
    finally:
        if child.is_alive():
            child.kill()
    assert len(formats.read(tmp_path / "child.mcap")) == 5000


def test_the_plot_trace_keeps_copies_not_views_of_each_chunk():
    # A strided view would keep every chunk's arrays alive to the end: memory growing with the log.
    rec = synthetic.generate("slow-rotation", seed=11, duration_s=5)
    est = _sequential_estimate(rec)
    trace = runner.Trace.of(rec, est, 4)
    for got, whole in ((trace.t, rec.t), (trace.quat, est.quat), (trace.std, est.attitude_std),
                       (trace.truth, rec.quat)):  # fmt: skip
        assert not np.shares_memory(got, whole)
        np.testing.assert_array_equal(got, whole[::4])


@pytest.mark.parametrize("fails", [False, True])
def test_a_threaded_replay_leaves_no_thread_of_its_own_behind(tmp_path, monkeypatch, fails):
    """The parser, checker and writer threads are stopped and joined, also when the replay fails
    while they are still chunks ahead of it."""
    import threading

    rec, log = _csv_log(tmp_path, seconds=10)
    seen = []

    def dies_on_the_second_chunk(chunk):
        seen.append(chunk)
        if fails and len(seen) == 2:
            raise RuntimeError("boom")
        return chunk

    monkeypatch.setattr(runner, "CHUNK", len(rec) // 10)
    out = str(tmp_path / "out.csv")
    if fails:
        with pytest.raises(RuntimeError, match="boom"):
            runner.replay_log(str(log), output=out, calibrate=dies_on_the_second_chunk)
    else:
        runner.replay_log(str(log), output=out, calibrate=dies_on_the_second_chunk)
    assert [t.name for t in threading.enumerate() if t.name.startswith("replay-")] == []


def test_replay_outputs_are_not_fsynced_but_recordings_are(tmp_path, monkeypatch):
    """An estimates MCAP (made again from its log) is handed to the OS chunk by chunk, without
    waiting for the disk; the daemon's `McapWriter` still fsyncs at every flush and at close."""
    import os

    from replay.formats.mcap import McapWriter

    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: calls.append(fd) or real(fd))
    rec, log = _mcap_log(tmp_path, seconds=10)
    calls.clear()
    monkeypatch.setattr(runner, "CHUNK", 2500)
    runner.replay_log(str(log), output=str(tmp_path / "out.mcap"), progress=False)
    assert calls == []
    assert len(formats.read(tmp_path / "out.mcap")) == len(rec)  # complete all the same
    with McapWriter(tmp_path / "rec.mcap") as w:
        w.write_raw(np.arange(3, dtype=np.int64), rec.gyr[:3], rec.acc[:3])
        w.flush()
        assert len(calls) == 1
    assert len(calls) == 2


def test_an_estimates_csv_read_by_pyarrow_is_the_estimate_bit_for_bit(tmp_path, monkeypatch):
    """pyarrow's own CSV reader (not ours) reads the estimate cells back to the filter's values,
    every bit, and the copied input cells to the logged samples."""
    import pyarrow.csv as pacsv

    rec, log = _csv_log(tmp_path, seconds=15)
    monkeypatch.setattr(runner, "CHUNK", 1000)
    out = tmp_path / "out.csv"
    runner.replay_log(str(log), output=str(out), progress=False)
    table = pacsv.read_csv(out)
    col = lambda *names: np.stack([table.column(c).to_numpy() for c in names], axis=1)  # noqa: E731
    est = _sequential_estimate(read_csv(log))
    assert _same_bits(col("q_w", "q_x", "q_y", "q_z"), est.quat)
    assert _same_bits(col("bias_x", "bias_y", "bias_z"), est.gyro_bias)
    assert _same_bits(col("std_x", "std_y", "std_z"), est.attitude_std)
    assert _same_bits(col("rest")[:, 0], est.rest) and _same_bits(col("flags")[:, 0], est.flags)
    assert _same_bits(col("gyr_x", "gyr_y", "gyr_z"), rec.gyr)


@pytest.mark.parametrize("engine", ["c", "pyarrow"])
def test_an_estimates_csv_read_by_pandas_is_the_estimate_bit_for_bit(tmp_path, monkeypatch, engine):
    """pandas' readers (its own C parser and its pyarrow engine; neither is ours) read every
    estimate cell back to the filter's value, every bit (cells repeated from the row above, as
    bias and 1σ mostly are, included), and the copied input cells to the logged samples."""
    import pandas as pd

    rec, log = _csv_log(tmp_path, seconds=30)
    monkeypatch.setattr(runner, "CHUNK", 4000)
    out = tmp_path / "out.csv"
    runner.replay_log(str(log), output=str(out), progress=False)
    frame = pd.read_csv(out, engine=engine)
    col = lambda *names: frame[list(names)].to_numpy(dtype=np.float64)  # noqa: E731
    est = _sequential_estimate(read_csv(log))
    assert np.mean(est.gyro_bias[1:] == est.gyro_bias[:-1]) > 0.5  # repeats are covered
    assert _same_bits(col("q_w", "q_x", "q_y", "q_z"), est.quat)
    assert _same_bits(col("bias_x", "bias_y", "bias_z"), est.gyro_bias)
    assert _same_bits(col("std_x", "std_y", "std_z"), est.attitude_std)
    assert _same_bits(col("rest")[:, 0], est.rest) and _same_bits(col("flags")[:, 0], est.flags)
    assert _same_bits(col("gyr_x", "gyr_y", "gyr_z"), rec.gyr)
    assert _same_bits(col("acc_x", "acc_y", "acc_z"), rec.acc)
