"""ROS 2 messages as CDR bytes, a whole batch at once, and the one place quaternions change order.

A message whose strings are the same in every sample (`frame_id`) has the same byte layout in
every sample, so a batch is a `(N, L)` byte array: a template row repeated, with the stamps and the
float64 fields written through strided views. That is ~100x faster than serialising message by
message, and `rosbags` (the reference serialiser) checks the bytes in the tests. Messages whose
layout differs (another frame_id per message, big-endian CDR) are decoded by `rosbags` instead.

ROS stores quaternions `x, y, z, w`; here they are converted from and to our `[w, x, y, z]`.
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import numpy as np
from numba import njit

from replay.formats.packing import copy_in, store_le

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation header: plain CDR, little endian

# Field lists: ("stamp",), ("string", name), ("u32", value) or ("f64", name, count). The names of
# float fields are ours: `quat` is [w, x, y, z] and is reordered on the way in and out.
_HEADER = (("stamp",), ("string", "frame_id"))
IMU = (
    *_HEADER,
    ("f64", "quat", 4),
    ("f64", "orientation_covariance", 9),
    ("f64", "angular_velocity", 3),
    ("f64", "angular_velocity_covariance", 9),
    ("f64", "linear_acceleration", 3),
    ("f64", "linear_acceleration_covariance", 9),
)
MAGNETIC_FIELD = (*_HEADER, ("f64", "magnetic_field", 3), ("f64", "magnetic_field_covariance", 9))
QUATERNION_STAMPED = (*_HEADER, ("f64", "quat", 4))
VECTOR3_STAMPED = (*_HEADER, ("f64", "vector", 3))
TF_MESSAGE = (  # a TFMessage holding exactly one TransformStamped
    ("u32", 1),
    *_HEADER,
    ("string", "child_frame_id"),
    ("f64", "translation", 3),
    ("f64", "quat", 4),
)
TYPES = {
    "sensor_msgs/msg/Imu": IMU,
    "sensor_msgs/msg/MagneticField": MAGNETIC_FIELD,
    "geometry_msgs/msg/QuaternionStamped": QUATERNION_STAMPED,
    "tf2_msgs/msg/TFMessage": TF_MESSAGE,
    "geometry_msgs/msg/Vector3Stamped": VECTOR3_STAMPED,
}


def _to_ros(quat_wxyz: np.ndarray) -> np.ndarray:
    return quat_wxyz[..., [1, 2, 3, 0]]


def _from_ros(quat_xyzw: np.ndarray) -> np.ndarray:
    return quat_xyzw[..., [3, 0, 1, 2]]


@dataclass(frozen=True)
class Layout:
    """Byte offsets of one message type with given strings; `size` bytes per message."""

    size: int
    stamp: int
    floats: dict[str, tuple[int, int]]  # name -> (offset, count)
    template: bytes

    @classmethod
    def build(cls, fields: tuple, strings: dict[str, str]) -> Layout:
        body = bytearray()  # CDR aligns relative to the first byte after the encapsulation header

        def pad(n: int) -> None:
            body.extend(b"\x00" * (-len(body) % n))

        stamp = -1
        floats: dict[str, tuple[int, int]] = {}
        for field in fields:
            if field[0] == "stamp":
                pad(4)
                stamp = 4 + len(body)
                body.extend(b"\x00" * 8)
            elif field[0] == "string":
                text = strings[field[1]].encode() + b"\x00"
                pad(4)
                body.extend(np.uint32(len(text)).tobytes())
                body.extend(text)
            elif field[0] == "u32":
                pad(4)
                body.extend(np.uint32(field[1]).tobytes())
            else:
                _, name, count = field
                pad(8)
                floats[name] = (4 + len(body), count)
                body.extend(b"\x00" * (8 * count))
        template = CDR_LE + bytes(body)
        return cls(len(template), stamp, floats, template)

    def encode(self, t_ns: np.ndarray, values: dict[str, np.ndarray]) -> np.ndarray:
        """`(N, size)` uint8 messages; `values` maps float field names to (N, count) or (count,)."""
        n = t_ns.shape[0]
        out = np.empty((n, self.size), dtype=np.uint8)
        self.encode_into(out.reshape(-1), 0, self.size, t_ns, values)
        return out

    def encode_into(
        self, buf: np.ndarray, start: int, stride: int, t_ns: np.ndarray, values: dict
    ) -> None:
        """Write N messages into the flat uint8 array `buf`: message i at `start + i * stride`
        (so straight into the records of an MCAP chunk, without a copy)."""
        n = t_ns.shape[0]
        start, stride = operator.index(start), operator.index(stride)  # Python ints: no wrap
        if (
            buf.dtype != np.uint8 or buf.ndim != 1 or not buf.flags.c_contiguous
            or not buf.flags.writeable
        ):  # fmt: skip
            raise ValueError(
                f"buf must be a flat, contiguous, writeable uint8 array, got {buf.dtype} "
                f"{buf.shape}{'' if buf.flags.writeable else ' (read-only)'}"
            )
        if n and (
            start < 0 or stride < self.size or start + (n - 1) * stride + self.size > buf.size
        ):
            raise ValueError(
                f"{n} messages of {self.size} bytes {stride} bytes apart from byte {start} do "
                f"not fit in {buf.size} bytes"
            )
        template, fields = self._prepared(n, values)
        _encode_rows(
            buf,
            start,
            stride,
            template,
            self.stamp,
            _frozen(t_ns, np.int64),
            *fields,
        )

    def _prepared(self, n: int, values: dict) -> tuple[np.ndarray, list]:
        """What `_encode_rows` writes: the template with the fields that are the same in every
        message (a covariance, given as (count,)) already in it, and the others as `_SLOTS`
        pairs of (n, count) float64 values and the byte offset (count,) of each of their columns
        in a message (a quaternion's columns go to ROS's x, y, z, w places: no reordered copy)."""
        fields, same = [], []
        for name, value in values.items():
            offset, count = self.floats[name]
            value = np.asarray(value, dtype=np.float64)
            if value.ndim == 2 and value.shape[0] == 1 and n != 1:
                value = value[0]  # one row for every message
            if value.shape == (count,):
                same.append((name, value))
            elif value.shape == (n, count):
                fields += [_frozen(value), _places(offset, count, name == "quat")]
            else:
                raise ValueError(
                    f"{name} must be ({n}, {count}) or ({count},) float64, got {value.shape}"
                )
        return self._template(same), fields + _NO_FIELD * (_SLOTS - len(fields) // 2)

    def _template(self, same: list) -> np.ndarray:
        """The template with the fields of `same` [(name, (count,) values)] in it (kept: a
        writer gives the same covariances with every batch)."""
        key = (self.template, *self.floats.items(), *((n, v.tobytes()) for n, v in same))
        template = _TEMPLATES.get(key)
        if template is None:
            body = bytearray(self.template)
            for name, value in same:
                offset, count = self.floats[name]
                value = _to_ros(value) if name == "quat" else value
                body[offset : offset + 8 * count] = value.astype("<f8").tobytes()
            if len(_TEMPLATES) > 256:  # bounded: covariances that change with every batch
                _TEMPLATES.clear()
            template = _TEMPLATES[key] = _frozen(np.frombuffer(body, np.uint8), np.uint8)
        return template

    def decode(
        self, rows: np.ndarray, fields: tuple[str, ...] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """int64 ns stamps (N,) and each float field (N, count), or those in `fields`, from
        `(N, size)` uint8 messages (any row stride: a strided view into a decompressed MCAP
        chunk is read in place)."""

        def field(offset, count, dtype):
            return rows[:, offset : offset + count * np.dtype(dtype).itemsize].view(dtype)

        sec = field(self.stamp, 1, "<i4")[:, 0].astype(np.int64)
        nsec = field(self.stamp + 4, 1, "<u4")[:, 0].astype(np.int64)
        values = {}
        for name, (offset, count) in self.floats.items():
            if fields is not None and name not in fields:
                continue
            v = np.ascontiguousarray(field(offset, count, "<f8"), dtype=np.float64)
            values[name] = _from_ros(v) if name == "quat" else v
        return sec * 1_000_000_000 + nsec, values


def layout_of(typename: str, payload: bytes) -> Layout | None:
    """The layout `payload` has, read from its own strings; None if it is not plain LE CDR."""
    fields = TYPES[typename]
    if payload[:4] != CDR_LE:
        return None
    strings: dict[str, str] = {}
    pos = 4
    for field in fields:
        if field[0] == "stamp":
            pos += (-(pos - 4) % 4) + 8
        elif field[0] == "u32":
            pos += -(pos - 4) % 4
            if int.from_bytes(payload[pos : pos + 4], "little") != field[1]:
                return None  # e.g. a TFMessage with several transforms
            pos += 4
        elif field[0] == "string":
            pos += -(pos - 4) % 4
            length = int.from_bytes(payload[pos : pos + 4], "little")
            strings[field[1]] = payload[pos + 4 : pos + 3 + length].decode(errors="replace")
            pos += 4 + length
        else:
            pos += (-(pos - 4) % 8) + 8 * field[2]
    layout = _built(typename, tuple(strings.items()))
    return layout if layout.size == len(payload) else None


@functools.lru_cache(maxsize=64)
def _built(typename: str, strings: tuple) -> Layout:
    return Layout.build(TYPES[typename], dict(strings))


# The most float fields a message type has: `_encode_rows` takes that many (values, places)
# pairs, the unused ones empty, so it is compiled once for every type.
_SLOTS = max(sum(f[0] == "f64" for f in fields) for fields in TYPES.values())


def _frozen(a, dtype=np.float64) -> np.ndarray:
    """`a` as a contiguous read-only array of `dtype`: numba types read-only and writeable
    arrays apart, so every array `_encode_rows` only reads is given to it read-only (one
    compiled signature, whatever the caller's arrays are)."""
    a = np.ascontiguousarray(a, dtype=dtype).view()
    a.flags.writeable = False
    return a


@functools.lru_cache(maxsize=256)
def _places(offset: int, count: int, quat: bool) -> np.ndarray:
    """Byte offsets of the `count` float64 columns of a field at `offset`; a quaternion's
    [w, x, y, z] columns at ROS's x, y, z, w places."""
    columns = np.arange(count, dtype=np.int64)
    return _frozen(offset + 8 * ((columns + 3) % 4 if quat else columns), np.int64)


_TEMPLATES: dict = {}  # (a layout, its constant fields' bytes) -> template (`Layout._template`)
_NO_FIELD = [_frozen(np.empty((0, 0))), _frozen(np.empty(0), np.int64)]


@njit(cache=True, nogil=True)
def _encode_rows(
    buf, start, stride, template, stamp, t_ns, v0, p0, v1, p1, v2, p2, v3, p3, v4, p4, v5, p5
):
    """Messages i = 0..N-1 into the flat uint8 `buf` at `start + i * stride`: the template, the
    stamp (`t_ns` (N,) int64 ns as int32 s and uint32 ns at byte `stamp`), and each float64
    field `vk` (N, count) with its column j at byte `pk[j]`, little endian. One pass a message,
    where NumPy took one strided pass over the whole batch a field."""
    for i in range(t_ns.shape[0]):
        p = start + i * stride
        copy_in(buf, p, template)
        sec = t_ns[i] // 1_000_000_000  # floor: the nanoseconds are never negative
        store_le(buf, p + stamp, np.int32(sec))
        store_le(buf, p + stamp + 4, np.uint32(t_ns[i] - sec * 1_000_000_000))
        _put_row(buf, p, v0, p0, i)
        _put_row(buf, p, v1, p1, i)
        _put_row(buf, p, v2, p2, i)
        _put_row(buf, p, v3, p3, i)
        _put_row(buf, p, v4, p4, i)
        _put_row(buf, p, v5, p5, i)


@njit(cache=True, nogil=True, inline="always")
def _put_row(buf, p, values, places, i):
    for j in range(places.shape[0]):
        store_le(buf, p + places[j], values[i, j])
