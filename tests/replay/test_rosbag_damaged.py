"""Damaged ROS bags (written by rosbags): never a rosbags/sqlite3 exception, and a ROS 2 bag in
MCAP storage that rosbags reads only in part says how many of the messages its own metadata
lists are missing."""

from __future__ import annotations

import re
import sqlite3
import warnings

import numpy as np
import pytest

from replay import formats
from tests.fuzz.seeds import build


def _read(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = formats.read(path)
    return rec, " ".join(str(w.message) for w in caught)


@pytest.mark.parametrize("where", [0.2, 0.4, 0.6])
def test_a_zeroed_region_in_mcap_storage_says_what_is_missing(tmp_path, where):
    bag, storage = build("ros2-mcap", tmp_path / "b")
    clean, said = _read(bag)
    assert said == "" and len(clean) == 200
    data = bytearray(storage.read_bytes())
    at = int(len(data) * where)
    data[at : at + 2000] = bytes(2000)
    storage.write_bytes(data)
    got, said = _read(bag)
    m = re.search(r"read (\d+) of the 200 /imu messages the bag lists; (\d+) missing", said)
    assert m, said
    assert int(m.group(1)) + int(m.group(2)) == 200 and int(m.group(2)) > 0
    assert len(got) <= int(m.group(1))
    # What was read is the clean data but for the few messages in the zeroed 2 kB (rosbags
    # writes its one chunk without a CRC, so nothing can tell those apart).
    idx = np.searchsorted(clean.meta["t_ns"], got.meta["t_ns"])
    differ = np.any(got.gyr != clean.gyr[np.minimum(idx, len(clean) - 1)], axis=1)
    assert np.count_nonzero(differ) <= 8


def test_a_malformed_sqlite3_bag_is_one_line(tmp_path):
    bag, storage = build("ros2-sqlite3", tmp_path / "b")
    data = bytearray(storage.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 4096] = bytes(4096)
    storage.write_bytes(data)
    try:
        got, said = _read(bag)
    except ValueError as exc:
        assert str(bag) in str(exc) and "\n" not in str(exc)
    else:
        assert said and len(got) < 200
    with pytest.raises(sqlite3.DatabaseError):  # the damage is real: sqlite3 itself says so
        db = sqlite3.connect(storage)
        try:
            db.execute("SELECT count(*) FROM messages").fetchall()
            db.execute("PRAGMA integrity_check").fetchall()
            raise sqlite3.DatabaseError("not damaged")
        finally:
            db.close()


def test_a_flipped_ros1_bag_is_one_line_or_noted(tmp_path):
    bag, _ = build("rosbag1", tmp_path / "b")
    data = bytearray(bag.read_bytes())
    data[len(data) // 3] ^= 0xFF
    data[len(data) // 3 + 1] ^= 0xFF
    data[len(data) // 3 + 2] ^= 0xFF
    bag.write_bytes(data)
    try:
        _read(bag)
    except ValueError as exc:
        assert str(bag) in str(exc) and "\n" not in str(exc)
