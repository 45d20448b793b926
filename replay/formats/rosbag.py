"""ROS 1 `.bag` files and ROS 2 bags (a directory with metadata.yaml, or its `.db3` / `.mcap`), read
with rosbags: no ROS installation needed.

Any `sensor_msgs/msg/Imu` topic (and `sensor_msgs/msg/MagneticField`, in tesla) is read; when a bag
has several, the caller names one and the error lists them. ROS 2 messages are decoded a batch at a
time from their CDR bytes (`ros_cdr`); ROS 1 messages go through rosbags' deserialiser.
"""

from __future__ import annotations

import operator
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from replay.formats import Format, align
from replay.formats.mcap import UT_PER_T, decode_batch, pick_topic
from replay.recording import Recording

IMU, MAG = "sensor_msgs/msg/Imu", "sensor_msgs/msg/MagneticField"
_BATCH = 4096  # messages of a stream decoded at a time
_MMAP_BYTES = 1 << 40  # sqlite's memory map of a bag's file: all of it (it stops at its size)


def bag_path(path: str | os.PathLike[str]) -> Path:
    """The path rosbags opens: a `.bag` file, or the directory of a ROS 2 bag."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such file or directory")
    if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise ValueError(f"{p}: a ROS 2 bag directory needs its metadata.yaml")
    return p


def read_bag(
    path: str | os.PathLike[str], topic: str | None = None, mag_topic: str | None = None
) -> Recording:
    """Read IMU samples (and the magnetometer) from a ROS 1 or ROS 2 bag into a Recording."""
    return align.concat(iter_bag(path, topic, mag_topic))


def iter_bag(
    path: str | os.PathLike[str],
    topic: str | None = None,
    mag_topic: str | None = None,
    samples: int = 65536,
) -> Iterator[Recording]:
    """The bag in Recording chunks of about `samples`; messages are decoded a batch at a time."""
    given = 0
    for part in _iter_bag(path, topic, mag_topic, samples):
        given += len(part)
        yield part
    if given == 0:  # messages there, but none made a sample (damaged stamps or fields)
        raise ValueError(f"{bag_path(path)}: no IMU sample could be read from the bag")


def _iter_bag(path, topic, mag_topic, samples) -> Iterator[Recording]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    where = bag_path(path)
    try:
        reader = _PlainBag.open(where)
        if reader is None:
            reader = AnyReader([where], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
    except Exception as exc:  # rosbags raises its own error types for corrupt bags
        storage = _mcap_storage(where)
        if storage is not None:
            # A ROS 2 bag in MCAP storage cut off (a recorder killed): rosbags needs the footer,
            # the MCAP reader reads up to the last complete chunk and says how far it got.
            from replay.formats.mcap import iter_mcap

            warnings.warn(
                f"{where}: rosbags cannot open the bag ({_one_line(exc)}); reading its MCAP storage "
                f"{storage.name} directly",
                stacklevel=2,
            )
            yield from iter_mcap(storage, topic=topic, mag_topic=mag_topic, samples=samples)
            return
        hint = ""
        if where.suffix == ".bag" and "index" in str(exc).lower():
            hint = "; a ROS 1 bag cut off mid-write needs `rosbag reindex` before it can be read"
        raise ValueError(
            f"{where}: not a readable ROS bag ({type(exc).__name__}: {_one_line(exc)}){hint}"
        ) from exc
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        imu_topic = pick_topic(str(where), topics, IMU, "/imu/data_raw", topic)
        if imu_topic is None:
            raise ValueError(f"{where}: no {IMU} topic; topics: {topics or 'none'}")
        mag_name = pick_topic(str(where), topics, MAG, "/imu/mag", mag_topic)
        streams = {imu_topic: "imu", **({mag_name: "mag"} if mag_name else {})}
        meta = {"source": str(where), "format": "rosbag", "topic": imu_topic}
        aligner = align.Aligner(streams.values(), samples, meta)
        wanted = [c for c in reader.connections if c.topic in streams]
        # Per stream: (connection, raw messages) segments waiting to be decoded, and their count.
        batch: dict[str, list] = {name: [] for name in streams}
        waiting = dict.fromkeys(streams, 0)
        count = 0

        def drain(name: str):
            t_ns, v = _decode(reader, IMU if streams[name] == "imu" else MAG, batch[name])
            batch[name], waiting[name] = [], 0
            if streams[name] == "imu":
                aligner.add("imu", t_ns, v["angular_velocity"], v["linear_acceleration"])
            else:
                aligner.add("mag", t_ns, v["magnetic_field"] * UT_PER_T)

        try:
            for conn, datas in _rows(reader, wanted):
                name = conn.topic
                batch[name].append((conn, datas))
                waiting[name] += len(datas)
                count += len(datas) if name == imu_topic else 0
                if waiting[name] >= _BATCH:
                    drain(name)
                    yield from aligner.chunks()
        except Exception as exc:  # rosbags' ReaderError, AssertionError, SerdeError, sqlite3's
            # DatabaseError, OverflowError on a corrupt length: the bag is damaged from here on.
            why = f"{type(exc).__name__}: {_one_line(exc)}"
            storage = _mcap_storage(where)
            if count == 0 and storage is not None:
                # Nothing given out yet: our MCAP reader checks each chunk's CRC and reads on
                # past a damaged one, where rosbags stops.
                from replay.formats.mcap import iter_mcap

                warnings.warn(
                    f"{where}: rosbags stops at a damaged part ({why}); reading its MCAP "
                    f"storage {storage.name} directly",
                    stacklevel=2,
                )
                for part in iter_mcap(
                    storage, topic=imu_topic, mag_topic=mag_name, samples=samples
                ):
                    count += len(part)
                    yield part
                _check_counts(where, wanted, imu_topic, count)
                return
            if count == 0:
                raise ValueError(f"{where}: not a readable ROS bag ({why})") from None
            warnings.warn(
                f"{where}: the bag is damaged after {count} {imu_topic} messages ({why}); "
                "read what came before",
                stacklevel=2,
            )
            batch = {name: [] for name in streams}  # a batch may hold the damaged message
        if count == 0:
            raise ValueError(f"{where}: topic {imu_topic} has no messages")
        for name in streams:
            if batch[name]:
                try:
                    drain(name)
                except Exception as exc:  # bytes that are not the message type they claim
                    warnings.warn(
                        f"{where}: the last {name} messages do not decode "
                        f"({type(exc).__name__}: {str(exc)[:200]}); skipped",
                        stacklevel=2,
                    )
        _check_counts(where, wanted, imu_topic, count)
        yield from aligner.chunks(final=True)
    finally:
        reader.close()


def _one_line(exc: BaseException) -> str:
    """A library's message on one line and at most 200 characters (rosbags quotes whole
    message definitions, newlines and all)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:200] + "..."


def _mcap_storage(where: Path) -> Path | None:
    """The one MCAP storage file of a ROS 2 bag folder, or None."""
    storage = sorted(where.glob("*.mcap")) if where.is_dir() else []
    return storage[0] if len(storage) == 1 else None


def _check_counts(where: Path, wanted: list, topic: str, count: int) -> None:
    """Warn when fewer `topic` messages were read than the bag's own index or metadata lists
    (rosbags stops quietly at a damaged region of MCAP storage)."""
    listed = sum(int(getattr(c, "msgcount", 0) or 0) for c in wanted if c.topic == topic)
    if listed > count:
        warnings.warn(
            f"{where}: read {count} of the {listed} {topic} messages the bag lists; "
            f"{listed - count} missing (damaged storage)",
            stacklevel=3,
        )


def _rows(reader, wanted: list) -> Iterator[tuple[object, list]]:
    """(connection, [raw messages]) of the `wanted` connections in rosbags' order (storage file
    by file, by bag timestamp), a message at a time; from an uncompressed ROS 2 sqlite3 bag with
    a single wanted topic, `_BATCH` messages at a time, fetched by sqlite in one SELECT."""
    fast = _sqlite_storages(reader)
    if fast is None:
        for conn, _, data in reader.messages(connections=wanted):
            yield conn, [data]
        return
    import sqlite3

    for storage in fast:
        ids = {}
        for x in storage.connections:
            conn = next((y for y in wanted if y.topic == x.topic and y.msgtype == x.msgtype), None)
            if conn is not None:
                ids[x.id] = conn
        if not ids:
            continue
        marks = ",".join("?" for _ in ids)
        db = sqlite3.connect(Path(storage.path).absolute().as_uri() + "?mode=ro", uri=True)
        try:
            # Pages read through a memory map rather than copied into sqlite's cache: ~10% less
            # CPU fetching the rows (read only; sqlite maps no more than the file's size).
            db.execute(f"PRAGMA mmap_size = {_MMAP_BYTES}")
            if len(ids) == 1:
                ((cid, conn),) = ids.items()
                rows = db.execute(
                    "SELECT data FROM messages WHERE topic_id = ? ORDER BY timestamp", (cid,)
                )
                while block := rows.fetchmany(_BATCH):
                    yield conn, _Blobs(map(_FIRST, block))  # C-level: no Python per row
            else:
                rows = db.execute(
                    f"SELECT topic_id, data FROM messages WHERE topic_id IN ({marks}) "
                    "ORDER BY timestamp",
                    tuple(ids),
                )
                for cid, data in rows:
                    yield ids[cid], [data]
        finally:
            db.close()


def _sqlite_storages(reader) -> list | None:
    """The sqlite3 storages of a single uncompressed ROS 2 bag, or None (rosbags reads it)."""
    if isinstance(reader, _PlainBag):
        return [reader]
    bags = getattr(reader, "readers", [])
    if len(bags) != 1 or getattr(bags[0], "compression_mode", None) != "":
        return None
    storages = getattr(getattr(bags[0], "storage", None), "storages", None)
    if not storages or not all(getattr(st, "dbconn", None) is not None for st in storages):
        return None
    return list(storages)


class _Topic:
    """What the reading needs of a bag's connection (rosbags' `Connection` has these too)."""

    class ext:  # rosbags' attribute name: the serialization its messages are in
        serialization_format = "cdr"

    msgcount = 0  # unknown: the rows read are the rows the table holds

    def __init__(self, ident: int, topic: str, msgtype: str) -> None:
        self.id, self.topic, self.msgtype = ident, topic, msgtype


class _PlainBag:
    """A ROS 2 bag of one uncompressed sqlite3 file whose topics are all CDR, opened with sqlite3
    alone: its topics from the `topics` table. rosbags' reader counts every topic's messages as
    it opens a bag (a join over the whole messages table, ~30% of fetching them), which a replay
    does not need. Anything else (ROS 1, MCAP storage, compression, several files, a file sqlite
    or the YAML will not take) is left to rosbags (`open` gives None)."""

    def __init__(self, path: Path, connections: list[_Topic]) -> None:
        self.path, self.connections = path, connections

    @classmethod
    def open(cls, where: Path) -> _PlainBag | None:
        import sqlite3

        meta = where / "metadata.yaml"
        if not where.is_dir() or not meta.is_file():
            return None
        try:
            info = _yaml(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            files = info.get("relative_file_paths") or []
            if (
                info.get("storage_identifier") != "sqlite3"
                or info.get("compression_mode") not in ("", None)
                or info.get("compression_format") not in ("", None)
                or len(files) != 1
                or not str(files[0]).endswith(".db3")
            ):
                return None
            db3 = where / str(files[0])
            db = sqlite3.connect(db3.absolute().as_uri() + "?mode=ro", uri=True)
            try:
                rows = db.execute(
                    "SELECT id, name, type, serialization_format FROM topics ORDER BY id"
                ).fetchall()
            finally:
                db.close()
        except Exception:  # rosbags' reader says what is wrong with it
            return None
        if not rows or any(fmt != "cdr" for *_, fmt in rows):
            return None
        return cls(db3, [_Topic(int(i), str(name), str(kind)) for i, name, kind, _ in rows])

    def close(self) -> None:
        pass  # each read opens and closes its own connection


def _yaml(text: str):
    """metadata.yaml as Python objects: PyYAML's C loader where installed, else ruamel's (the
    one rosbags itself uses)."""
    try:
        import yaml

        return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except ImportError:
        from ruamel.yaml import YAML

        return YAML(typ="safe").load(text)


_FIRST = operator.itemgetter(0)  # a row's one cell, its data


class _Blobs(list):
    """Message rows as sqlite hands them over: bytes objects already (no check needed)."""


def _decode(reader, typename: str, segments: list) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Header stamps and fields of (connection, [raw messages]) segments; ROS 2 CDR in one batch,
    ROS 1 message by message."""
    first = segments[0][0]
    if first.msgtype == typename and _is_ros2(first):
        datas = segments[0][1] if len(segments) == 1 else [d for _, ds in segments for d in ds]
        blobs = all(isinstance(ds, _Blobs) for _, ds in segments)
        if not blobs and not all(type(d) is bytes for d in datas):
            datas = [bytes(d) for d in datas]
        wanted = (
            ("angular_velocity", "linear_acceleration") if typename == IMU else ("magnetic_field",)
        )
        return decode_batch(typename, datas, wanted)
    n = sum(len(ds) for _, ds in segments)
    t = np.empty(n, dtype=np.int64)
    out: dict[str, list] = {}
    k = 0
    for conn, datas in segments:
        for data in datas:
            msg = reader.deserialize(data, conn.msgtype)
            t[k] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            k += 1
            for name in (
                ("angular_velocity", "linear_acceleration")
                if typename == IMU
                else ("magnetic_field",)
            ):
                v = getattr(msg, name)
                out.setdefault(name, []).append((v.x, v.y, v.z))
    return t, {k: np.asarray(v, dtype=np.float64).reshape(-1, 3) for k, v in out.items()}


def _is_ros2(conn) -> bool:
    # rosbags marks ROS 1 connections by their ros1 extension record (md5sum, callerid...).
    return getattr(conn.ext, "serialization_format", None) == "cdr"


def _rosbag_storage(p: Path) -> bool:
    """A ROS 2 bag folder, or the MCAP storage file inside one (read with its metadata)."""
    return (p / "metadata.yaml").exists() if p.is_dir() else (p.parent / "metadata.yaml").exists()


FORMAT = Format(
    "rosbag",
    iter_bag,
    (".bag", ".db3"),
    (".mcap",),
    _rosbag_storage,
    {"topic": "topic", "mag_topic": "mag_topic"},
    folders=True,
)
