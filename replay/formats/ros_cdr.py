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
from dataclasses import dataclass

import numpy as np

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
        rows = np.ndarray((n, self.size), np.uint8, buffer=buf, offset=start, strides=(stride, 1))
        # A field the same in every message (a covariance) goes into the template once, which
        # every row copies anyway; only the per-message fields are written row by row.
        template = None
        per_row = []
        for name, value in values.items():
            offset, count = self.floats[name]
            value = np.asarray(value, dtype=np.float64)
            if name == "quat":
                value = _to_ros(value)
            if value.ndim < 2:
                if template is None:
                    template = np.frombuffer(self.template, dtype=np.uint8).copy()
                same = np.ascontiguousarray(np.broadcast_to(value, (count,)), dtype="<f8")
                template[offset : offset + 8 * count] = same.view(np.uint8)
            else:
                per_row.append((offset, count, value))
        if template is None:
            template = np.frombuffer(self.template, dtype=np.uint8)
        rows[:] = template
        sec, nsec = np.divmod(np.asarray(t_ns, dtype=np.int64), 1_000_000_000)
        self._field(buf, start, stride, n, self.stamp, 1, "<i4")[:, 0] = sec
        self._field(buf, start, stride, n, self.stamp + 4, 1, "<u4")[:, 0] = nsec
        for offset, count, value in per_row:
            self._field(buf, start, stride, n, offset, count, "<f8")[:] = value

    @staticmethod
    def _field(buf, start, stride, n, offset, count, dtype) -> np.ndarray:
        return np.ndarray(
            (n, count), dtype=dtype, buffer=buf, offset=start + offset,
            strides=(stride, np.dtype(dtype).itemsize),
        )  # fmt: skip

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

    def _view(self, rows: np.ndarray, offset: int, count: int, dtype: str) -> np.ndarray:
        # Strided view of one field in every row; unaligned float access is fine for NumPy.
        return np.ndarray(
            (rows.shape[0], count),
            dtype=dtype,
            buffer=rows,
            offset=offset,
            strides=(rows.strides[0], np.dtype(dtype).itemsize),
        )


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
