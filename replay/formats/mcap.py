"""MCAP (profile ros2, CDR messages): the project's native recording format.

Topics (all stamps int64 ns, header.stamp = MCAP log time):

| topic | type | content |
| --- | --- | --- |
| `/imu/data_raw` | sensor_msgs/msg/Imu | raw gyro (rad/s) and accelerometer (m/s²); orientation_covariance[0] = -1 (no orientation) |
| `/imu/mag` | sensor_msgs/msg/MagneticField | magnetometer in tesla (the Recording holds µT) |
| `/imu/data` | sensor_msgs/msg/Imu | the estimate: orientation, its covariance about the world's axes (rad², `world_covariance`) |
| `/tf` | tf2_msgs/msg/TFMessage | world -> imu_link, the estimate, so Foxglove shows it in 3D |
| `/imu/truth` | geometry_msgs/msg/QuaternionStamped | ground truth, when the recording has it (synthetic) |

Reading takes any file with a `sensor_msgs/msg/Imu` topic: `/imu/data_raw` when present, else the
only Imu topic, else the caller names one (`topic=`); an ambiguous file is an error that lists the
candidates. A truncated file (a recorder killed mid-write) reads up to its last complete chunk, with
a warning that says how far it got.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator

import numpy as np

from replay.formats import Format, align, mcap_bulk, ros_cdr
from replay.recording import Recording

RAW, MAG, ESTIMATE, TF, TRUTH = "/imu/data_raw", "/imu/mag", "/imu/data", "/tf", "/imu/truth"
TF_STATIC = "/tf_static"
BIAS = "/imu/bias"  # the gyro bias estimate (geometry_msgs/Vector3Stamped, rad/s), for plots
BIAS_PERIOD_NS = 100_000_000  # files: /imu/bias at the first sample of every 100 ms of log time
FRAME, WORLD, BASE = "imu_link", "world", "base_link"
UT_PER_T = 1e6

_TYPE_OF = {
    RAW: "sensor_msgs/msg/Imu",
    MAG: "sensor_msgs/msg/MagneticField",
    ESTIMATE: "sensor_msgs/msg/Imu",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
    BIAS: "geometry_msgs/msg/Vector3Stamped",
    TRUTH: "geometry_msgs/msg/QuaternionStamped",
}


# The fields of the messages written, and of those they contain (ROS 2 Humble's definitions), so
# that writing a schema does not import rosbags' type store (0.15 s of each replay's start);
# `msgdef` writes them out as rosbags' `generate_msgdef` does (a test compares the two).
_FIELDS = {
    "sensor_msgs/msg/Imu": (
        "std_msgs/Header header", "geometry_msgs/Quaternion orientation",
        "float64[9] orientation_covariance", "geometry_msgs/Vector3 angular_velocity",
        "float64[9] angular_velocity_covariance", "geometry_msgs/Vector3 linear_acceleration",
        "float64[9] linear_acceleration_covariance",
    ),
    "sensor_msgs/msg/MagneticField": (
        "std_msgs/Header header", "geometry_msgs/Vector3 magnetic_field",
        "float64[9] magnetic_field_covariance",
    ),
    "tf2_msgs/msg/TFMessage": ("geometry_msgs/TransformStamped[] transforms",),
    "geometry_msgs/msg/Vector3Stamped": ("std_msgs/Header header", "geometry_msgs/Vector3 vector"),
    "geometry_msgs/msg/QuaternionStamped": (
        "std_msgs/Header header", "geometry_msgs/Quaternion quaternion",
    ),
    "geometry_msgs/msg/TransformStamped": (
        "std_msgs/Header header", "string child_frame_id", "geometry_msgs/Transform transform",
    ),
    "geometry_msgs/msg/Transform": (
        "geometry_msgs/Vector3 translation", "geometry_msgs/Quaternion rotation",
    ),
    "std_msgs/msg/Header": ("builtin_interfaces/Time stamp", "string frame_id"),
    "builtin_interfaces/msg/Time": ("int32 sec", "uint32 nanosec"),
    "geometry_msgs/msg/Quaternion": ("float64 x", "float64 y", "float64 z", "float64 w"),
    "geometry_msgs/msg/Vector3": ("float64 x", "float64 y", "float64 z"),
}  # fmt: skip


def msgdef(typename: str) -> bytes:
    """The ros2msg text (with its dependencies) of `typename`, as MCAP schemas hold it: its own
    fields, then each message type it uses, depth first, once, after a line of "="."""
    parts = ["\n".join(_FIELDS[typename]) + "\n"]
    seen = {typename}

    def visit(name: str) -> None:
        for field in _FIELDS[name]:
            kind = field.split()[0].split("[")[0]
            if "/" not in kind:
                continue  # a builtin type
            pkg, _, msg = kind.partition("/")
            full = f"{pkg}/msg/{msg}"
            if full not in seen:
                seen.add(full)
                parts.append(f"{'=' * 80}\nMSG: {kind}\n" + "\n".join(_FIELDS[full]) + "\n")
                visit(full)

    visit(typename)
    return "".join(parts).encode()


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


# The world frames an output can give orientations in, and their names in /tf (REP-103, REP-105).
WORLDS = {"enu": WORLD, "ned": "world_ned"}
# ENU -> NED: x_ned = y_enu (north), y_ned = x_enu (east), z_ned = -z_enu; 180° about (1, 1, 0)/√2.
ENU_TO_NED = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])


def world_covariance(quat, attitude_std, attitude_cov=None, world: str = "enu") -> np.ndarray:
    """(N, 9) row-major orientation covariance about the output world's x, y, z axes, rad².

    `attitude_cov` (N, 3, 3), when given, is the filter's full covariance about the ENU axes
    (`OrientationEstimate.attitude_cov`, already R Σ_δθ Rᵀ); for `world` "ned" it is turned by
    the ENU-to-NED matrix C (C Σ Cᵀ). Without it, the filter's local 1σ `attitude_std` (N, 3)
    (q_true = q ⊗ Exp(δθ), δθ in the body axes) is taken as diag(σ²) and turned by R, the
    body-to-world matrix of `quat` (N, 4, already in `world`): Σ_world = R diag(σ²) Rᵀ.

    Why the world's axes: robot_localization copies orientation_covariance into the covariance
    of its roll, pitch and yaw state, and for an IMU turns it only by the mounting's yaw
    (`RosFilter::preparePose`, imuData); roll, pitch, yaw are its world-frame angles. A tilted
    sensor's poorly known heading must then appear as yaw variance ([8]), not as the variance of
    whichever body axis happens to be vertical."""
    from estimator import rotation

    quat = np.asarray(quat, dtype=np.float64)
    if attitude_cov is not None and world == "enu":
        # Mostly every row finite: the covariance itself, no copy (a flat check is ~10x cheaper
        # than the row by row one, which only a chunk with a non-finite value needs).
        cov = np.asarray(attitude_cov, dtype=np.float64).reshape(-1, 9)
        if np.isfinite(quat).all() and np.isfinite(cov).all():
            return cov
    out = np.full((quat.shape[0], 9), np.nan)
    if attitude_cov is not None:
        cov = np.asarray(attitude_cov, dtype=np.float64)
        ok = np.all(np.isfinite(quat), axis=1) & np.all(np.isfinite(cov), axis=(1, 2))
        if world != "enu":
            c = rotation.to_matrix(ENU_TO_NED)
            cov = c @ cov @ c.T
        out[ok] = cov[ok].reshape(-1, 9)
        return out
    local = np.asarray(attitude_std, dtype=np.float64) ** 2
    local = local[:, :, None] * np.eye(3)  # diag(σ²) per sample
    ok = np.all(np.isfinite(quat), axis=1) & np.all(np.isfinite(local), axis=(1, 2))
    if np.any(ok):
        r = rotation.to_matrix(quat[ok])
        out[ok] = np.einsum("nij,njk,nlk->nil", r, local[ok], r).reshape(-1, 9)
    return out


def noise_covariances(rate_hz: float, params=None) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) covariances of one gyro sample (rad²/s²) and one accelerometer sample (m²/s⁴)
    at `rate_hz`, from white noise densities (N² · rate: the variance of a sample that averages
    the noise over one period): `params` a `FilterParams` (or anything with its
    `gyro_noise_rad_s_sqrt_hz` and `acc_noise_m_s2_sqrt_hz`), the filter's defaults if None."""
    if params is None:
        from estimator import FilterParams

        params = FilterParams()
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"sample rate must be a positive number of Hz, got {rate_hz!r}")
    gyro = float(params.gyro_noise_rad_s_sqrt_hz) ** 2 * rate_hz
    acc = float(params.acc_noise_m_s2_sqrt_hz) ** 2 * rate_hz
    return np.eye(3) * gyro, np.eye(3) * acc


class RosMessages:
    """The frames, layouts and conversions of our ROS 2 messages, without a file: what
    `McapWriter` writes and the live Foxglove view sends (`encode` gives the CDR bytes).

    `frame_id`: the sensor's frame in every header (REP-145's `imu_link`); `world`: the frame
    orientations are given in, "enu" (REP-103) or "ned" (its `world_ned` frame, the orientation
    and its covariance turned into NED); `gyro_cov`, `acc_cov`: (3, 3) covariance of one gyro
    (rad²/s²) and accelerometer (m²/s⁴) sample (`noise_covariances`), written in both Imu topics;
    without them they are all zeros, "unknown" in sensor_msgs/Imu. `tf`: write `/tf` (the
    estimate as a transform) or not.

    `mounting` (anything `drivers.mounting.parse_mounting` takes, v_body = R v_sensor): the
    samples given are in the body frame; the messages then hold them as the sensor reported them
    (REP-145: `/imu/data_raw` and `/imu/mag` in `frame_id`'s axes, R^T v), the mounting as a
    static transform `base_link -> frame_id` on `/tf_static`, `/tf` as `world -> base_link`,
    and `/imu/data` as REP-145 has it, the orientation of `frame_id` (q_body ⊗ q_mount) with its
    rate and acceleration in `frame_id`'s axes. Readers of a file (`read_mcap`) turn the samples
    back into the body frame with that transform.
    """

    def __init__(
        self,
        frame_id: str = FRAME,
        world: str = "enu",
        gyro_cov=None,
        acc_cov=None,
        tf: bool = True,
        mounting=None,
    ) -> None:
        if world not in WORLDS:
            raise ValueError(f"world frame must be one of {', '.join(WORLDS)}, got {world!r}")
        if not isinstance(frame_id, str) or not frame_id or "\x00" in frame_id:
            raise ValueError(f"frame_id must be a non-empty frame name, got {frame_id!r}")
        self.frame_id = frame_id
        self.world = world
        self.tf = bool(tf)
        self.set_mounting(mounting)
        self._noise: dict[str, np.ndarray] = {}
        self.set_noise_covariances(gyro_cov, acc_cov)

    def set_mounting(self, mounting) -> None:
        """The mounting (None: none) and the layouts that name frames after it; before the first
        message only (a writer that learns it from its first chunk)."""
        frame_id, world_frame = self.frame_id, WORLDS[self.world]
        if mounting is not None and frame_id == BASE:
            raise ValueError(f"frame_id {BASE!r} is the body's frame; name the sensor's frame")
        self._mount = None  # (R sensor-to-body (3, 3), q_mount [w, x, y, z]) with a mounting
        if mounting is not None:
            from drivers.mounting import parse_mounting
            from estimator import rotation

            r = parse_mounting(mounting)
            self._mount = (r, rotation.from_matrix(r))
        body = BASE if self._mount else frame_id
        self._layouts = {
            RAW: ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": frame_id}),
            ESTIMATE: ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": frame_id}),
            MAG: ros_cdr.Layout.build(ros_cdr.MAGNETIC_FIELD, {"frame_id": frame_id}),
            TF: ros_cdr.Layout.build(
                ros_cdr.TF_MESSAGE, {"frame_id": world_frame, "child_frame_id": body}
            ),
            TF_STATIC: ros_cdr.Layout.build(
                ros_cdr.TF_MESSAGE, {"frame_id": BASE, "child_frame_id": frame_id}
            ),
            TRUTH: ros_cdr.Layout.build(ros_cdr.QUATERNION_STAMPED, {"frame_id": world_frame}),
            # the filter's bias is the body's (after mounting)
            BIAS: ros_cdr.Layout.build(ros_cdr.VECTOR3_STAMPED, {"frame_id": body}),
        }

    @property
    def mounted(self) -> bool:
        """True when there is a mounting: `/tf_static` then holds it."""
        return self._mount is not None

    def set_noise_covariances(self, gyro_cov, acc_cov) -> None:
        """The (3, 3) covariances written with the samples from now on (None: all zeros)."""
        noise = {}
        for name, cov in (("angular_velocity", gyro_cov), ("linear_acceleration", acc_cov)):
            if cov is not None:
                cov = np.asarray(cov, dtype=np.float64)
                if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
                    raise ValueError(f"{name} covariance must be a finite (3, 3) array")
                noise[f"{name}_covariance"] = cov.reshape(9)
        self._noise = noise

    def encode(self, topic: str, t_ns, values: dict) -> list[bytes]:
        """One CDR payload per stamp of `t_ns` (N,) for `topic`, from `values` (as `_put`'s)."""
        rows = self._layouts[topic].encode(np.atleast_1d(np.asarray(t_ns, np.int64)), values)
        return [row.tobytes() for row in rows]

    def static_values(self) -> dict:
        """`/tf_static`'s fields: the mounting, base_link -> frame_id (needs a mounting)."""
        return {"quat": self._mount[1][None], "translation": np.zeros(3)}

    def _to_sensor(self, v):
        """(N, 3) body-frame vectors in the sensor's axes: R^T v (row-wise v @ R)."""
        if v is None or self._mount is None:
            return v
        return np.asarray(v, dtype=np.float64) @ self._mount[0]

    def raw_values(self, gyr, acc, mag=None) -> tuple[dict, dict | None]:
        """`/imu/data_raw`'s and `/imu/mag`'s fields (None without mag) from body-frame samples:
        gyr (N, 3) rad/s, acc (N, 3) m/s², mag (N, 3) µT."""
        gyr, acc, mag = self._to_sensor(gyr), self._to_sensor(acc), self._to_sensor(mag)
        cov = np.zeros(9)
        cov[0] = -1.0  # REP 145: orientation not provided
        values = {
            "orientation_covariance": cov,
            "angular_velocity": gyr,
            "linear_acceleration": acc,
        }
        mag_values = None if mag is None else {"magnetic_field": np.asarray(mag) / UT_PER_T}
        return {**values, **self._noise}, mag_values

    def estimate_values(
        self, quat, attitude_std, rate=None, acc=None, attitude_cov=None
    ) -> tuple[dict, np.ndarray]:
        """`/imu/data`'s fields and `/tf`'s quaternion (the body's, in `world`): see
        `McapWriter.write_estimates` for the arguments."""
        quat = self._to_world(np.asarray(quat, dtype=np.float64))
        cov = world_covariance(quat, attitude_std, attitude_cov, self.world)  # world axes
        body_quat = quat
        if self._mount is not None:  # REP-145: the orientation of the sensor's frame
            from estimator import rotation

            quat = rotation.multiply(quat, self._mount[1])
            rate, acc = self._to_sensor(rate), self._to_sensor(acc)
        values = {"quat": quat, "orientation_covariance": cov}
        unknown = np.zeros(9)
        unknown[0] = -1.0
        for name, value in (("angular_velocity", rate), ("linear_acceleration", acc)):
            if value is None:
                values[f"{name}_covariance"] = unknown
            else:
                values[name] = value
                if f"{name}_covariance" in self._noise:
                    values[f"{name}_covariance"] = self._noise[f"{name}_covariance"]
        return values, body_quat

    def _to_world(self, quat: np.ndarray) -> np.ndarray:
        """Body-to-ENU orientations as body-to-`self.world`."""
        if self.world == "enu":
            return quat
        from estimator import rotation

        return rotation.multiply(ENU_TO_NED, quat)


class McapWriter(RosMessages):
    """Streaming writer: call `write_raw` / `write_estimates` per batch, then `close` (or use it as
    a context manager). Messages are packed a batch at a time (`mcap_bulk`); chunks are about
    `chunk_bytes`, and `flush` ends the chunk under way, so a file cut short loses only what came
    after the last flush. `frame_id`, `world`, `gyro_cov`, `acc_cov`, `tf`, `mounting`: as
    `RosMessages`'s (with a mounting, the mounting is `/tf_static`'s one message, before the
    first sample). `workers`, `defer`: `mcap_bulk.BulkWriter`'s (chunks compressed, and with
    `defer` laid out, in that many threads).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        chunk_bytes: int = 1 << 20,
        compression: str = "zstd",
        level: int = 1,
        workers: int = 0,
        durable: bool = True,
        defer: bool = False,
        **frames,
    ) -> None:
        super().__init__(**frames)  # frame_id, world, gyro_cov, acc_cov, tf, mounting
        self.path = os.fspath(path)
        self._writer = mcap_bulk.BulkWriter(
            self.path, "ros2", "orient-imu", chunk_bytes, compression=compression, level=level,
            workers=workers, durable=durable, defer=defer,
        )  # fmt: skip
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._bias_slot = None  # the last 100 ms slot /imu/bias was written in

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            typename = _TYPE_OF[topic]
            if typename not in self._schemas:
                self._schemas[typename] = self._writer.add_schema(
                    typename, "ros2msg", msgdef(typename)
                )
            self._channels[topic] = self._writer.add_channel(topic, "cdr", self._schemas[typename])
        return self._channels[topic]

    def _put(self, topic: str, t_ns: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self._writer.add_encoded(self._channel(topic), t_ns, self._layouts[topic], values)

    def _static(self, t_ns: np.ndarray) -> None:
        """The mounting as `/tf_static` once, before the first sample (readers meet it first)."""
        if self.mounted and TF_STATIC not in self._channels and t_ns.size:
            self._put(TF_STATIC, t_ns[:1], self.static_values())

    def write_raw(self, t_ns, gyr, acc, mag=None, truth_quat=None) -> None:
        """Raw samples: t_ns (N,) int64, gyr (N, 3) rad/s, acc (N, 3) m/s², mag (N, 3) µT, in the
        body frame (the sensor's when there is no mounting)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        self._static(t_ns)
        values, mag_values = self.raw_values(gyr, acc, mag)
        if mag_values is not None:
            self._put(MAG, t_ns, mag_values)
        self._put(RAW, t_ns, values)
        if truth_quat is not None:
            self._put(TRUTH, t_ns, {"quat": self._to_world(np.asarray(truth_quat))})

    def write_estimates(
        self, t_ns, quat, attitude_std, rate=None, acc=None, attitude_cov=None, gyro_bias=None
    ) -> None:
        """Estimates: quat (N, 4) [w, x, y, z], attitude_std (N, 3) rad; rate (N, 3) rad/s, the
        bias-corrected body rate, and acc (N, 3) m/s², the measured specific force, when known;
        attitude_cov (N, 3, 3) rad², the filter's full covariance about the ENU axes
        (`OrientationEstimate.attitude_cov`), when it gives it (else R diag(σ²) Rᵀ);
        gyro_bias (N, 3) rad/s, body frame: `/imu/bias` at 10 Hz (the first sample of each
        100 ms of log time; the bias moves slowly and a plot needs no more).

        As `imu_filter_madgwick` and REP 145 have it, /imu/data carries the rate and acceleration
        beside the orientation; a field not given is marked unknown (covariance[0] = -1) rather
        than left at zeros that a consumer (robot_localization, say) would take for data. The
        orientation covariance is given about the world's axes (`world_covariance`)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        self._static(t_ns)
        values, body_quat = self.estimate_values(quat, attitude_std, rate, acc, attitude_cov)
        self._put(ESTIMATE, t_ns, values)
        if self.tf:
            self._put(TF, t_ns, {"quat": body_quat})
        if gyro_bias is not None and t_ns.size:
            slot = t_ns // BIAS_PERIOD_NS
            keep = np.empty(slot.size, dtype=bool)
            keep[0] = slot[0] != self._bias_slot
            keep[1:] = slot[1:] != slot[:-1]
            self._bias_slot = slot[-1]
            if keep.any():
                self._put(BIAS, t_ns[keep], {"vector": np.asarray(gyro_bias)[keep]})

    def flush(self) -> None:
        """End the chunk under way and push the file to the OS (and the disk unless made with
        `durable=False`): all written so far is readable."""
        self._writer.sync()

    def end_chunk(self) -> None:
        """End the chunk under way without waiting for it: chunks still being compressed are
        written, in order, as they finish (by the next call, `flush` or `close` at the latest)."""
        self._writer.flush_chunk()

    def close(self) -> None:
        self._writer.finish()

    def abandon(self) -> None:
        """Release the file without a summary (after a write error): what was flushed reads."""
        self._writer.abandon()

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# zstd level of `orient replay -o x.mcap`: an estimates file is ~1 kB a sample before compression,
# and compressing it is most of the writing. Level -3 compresses ~1.3x faster than level 1 for a
# file ~13% larger (measured on a 1 kHz replay, benchmarks/replay.py); any zstd reader reads it.
ESTIMATES_LEVEL = -3
# Chunk size of `orient replay -o x.mcap`: a chunk costs Python per topic (its batch, its Message
# Index, a compressor) however big it is, and that Python holds the GIL the replay's other threads
# wait for; 4 MiB chunks (1 MiB for recordings) made a 10-minute MCAP replay 1.53 -> 1.37 s and a
# bag's 1.82 -> 1.50 s, the file the same size. A reader seeking to one message decompresses
# at most 4 MiB (~2 ms); Foxglove and mcap's readers take any chunk size.
ESTIMATES_CHUNK_BYTES = 4 << 20


class EstimatesMcapWriter:
    """Raw samples and estimates a chunk at a time, the MCAP chunk under way ended after each (its
    records laid out and compressed in `workers` threads, written in order as they finish): a
    crash mid-way leaves a file readable up to the last chunk written."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        level: int = ESTIMATES_LEVEL,
        workers: int = 2,
        frame_id: str = FRAME,
        world: str = "enu",
        noise=None,
        tf: bool = True,
    ) -> None:
        """`noise`: the `FilterParams` whose noise densities give the rate and acceleration
        covariances (`noise_covariances`, at the first chunk's rate), the defaults if None;
        `frame_id`, `world`, `tf`: as `McapWriter`'s."""
        # Not `durable`: an estimates file is made again from its log, so it is not fsynced (an
        # fsync a chunk was ~13% of a 10-minute MCAP replay); a crash of the replay still leaves
        # it readable up to the last chunk, which is in the OS's hands. Recordings fsync.
        self._writer = McapWriter(
            path,
            chunk_bytes=ESTIMATES_CHUNK_BYTES,
            level=level,
            workers=workers,
            frame_id=frame_id,
            world=world,
            tf=tf,
            durable=False,
            # the chunks' records laid out in the compressing threads: the arrays of a chunk of
            # the replay are not changed after it is written (the runner makes new ones)
            defer=True,
        )  # opened now: a place we cannot write is said before any work
        self._noise = noise
        self._noise_set = False

    def write(self, recording: Recording, estimate, filtered: Recording | None = None) -> None:
        """`recording` as logged; `filtered`, the samples the filter saw (calibrated), when they
        differ: /imu/data's rate and acceleration are those, as the daemon records them."""
        if not self._noise_set:  # the rate is known with the first chunk
            self._writer.set_noise_covariances(*noise_covariances(_rate_hz(recording), self._noise))
            self._noise_set = True
            if recording.meta.get("mounting") is not None:  # a recording with its /tf_static
                self._writer.set_mounting(recording.meta["mounting"])  # keeps it so
        t_ns = _t_ns(recording)
        self._writer.write_raw(t_ns, recording.gyr, recording.acc, recording.mag, recording.quat)
        seen = recording if filtered is None else filtered
        rate = seen.gyr - estimate.gyro_bias  # the bias is the calibrated gyro's
        self._writer.write_estimates(
            t_ns, estimate.quat, estimate.attitude_std, rate, seen.acc,
            getattr(estimate, "attitude_cov", None),  # the full world covariance, if given
            estimate.gyro_bias,
        )  # fmt: skip
        self._writer.end_chunk()

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> EstimatesMcapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_mcap(
    path: str | os.PathLike[str],
    recording: Recording,
    estimate=None,
    batch: int = 8192,
    frame_id: str = FRAME,
    world: str = "enu",
    noise=None,
    tf: bool = True,
    mounting=None,
) -> None:
    """Write a whole recording (and optionally its estimate) as MCAP, `batch` samples of every
    topic at a time, so a streaming reader finds the topics side by side in the file. `frame_id`,
    `world`, `noise`, `tf`: as `EstimatesMcapWriter`'s; `mounting`: as `McapWriter`'s (the
    recording's samples are then in the body frame)."""
    t_ns = _t_ns(recording)

    def part(a, i, j):
        return None if a is None else a[i:j]

    gyro_cov, acc_cov = noise_covariances(_rate_hz(recording), noise)
    cov = None if estimate is None else getattr(estimate, "attitude_cov", None)
    with McapWriter(
        path, frame_id=frame_id, world=world, gyro_cov=gyro_cov, acc_cov=acc_cov, tf=tf,
        mounting=mounting,
    ) as w:  # fmt: skip
        for i in range(0, len(recording), batch):
            j = min(i + batch, len(recording))
            w.write_raw(
                t_ns[i:j],
                recording.gyr[i:j],
                recording.acc[i:j],
                part(recording.mag, i, j),
                part(recording.quat, i, j),
            )
            if estimate is not None:
                w.write_estimates(
                    t_ns[i:j],
                    estimate.quat[i:j],
                    estimate.attitude_std[i:j],
                    recording.gyr[i:j] - estimate.gyro_bias[i:j],
                    recording.acc[i:j],
                    part(cov, i, j),
                    gyro_bias=estimate.gyro_bias[i:j],
                )


def _rate_hz(recording: Recording) -> float:
    """The recording's nominal rate, else its median sample rate (a log without a nominal one)."""
    if np.isfinite(recording.rate_hz) and recording.rate_hz > 0:
        return float(recording.rate_hz)
    steps = np.diff(recording.t)
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if steps.size == 0:
        return 1.0  # a single sample: any rate; its covariances then say little either way
    return float(1.0 / np.median(steps))


def _t_ns(recording: Recording) -> np.ndarray:
    t_ns = recording.meta.get("t_ns")
    if t_ns is not None and np.shape(t_ns) == recording.t.shape:
        return np.asarray(t_ns, dtype=np.int64)
    t0 = int(recording.meta.get("t0_ns", 0))
    return np.int64(t0) + np.rint(recording.t * 1e9).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _messages(path: str, wanted=None) -> Iterator[tuple[str, str, np.ndarray, object]]:
    """(topic, schema name, log times (N,) int64, payloads) per batch in file order: a whole
    chunk's messages of one topic at a time, as an (N, L) uint8 array when they share one size, else
    a list of bytes. `wanted(topic)` filters early. Stops cleanly at a cut-off tail, with a warning."""
    import struct

    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, DataEnd, Message, Schema

    from replay.formats.mcap_bulk import StreamReader  # skips the Message Index records

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    count = 0
    chunks = 0
    unknown = 0  # messages on a channel the file never declared (skipped)
    with open(path, "rb") as f:
        records = StreamReader(f, emit_chunks=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (
                McapError,
                EOFError,
                ValueError,
                OSError,
                struct.error,
                OverflowError,
                MemoryError,
            ) as exc:  # a record whose length field is damaged: the stream cannot go on
                if count == 0 and not channels:
                    why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                    raise ValueError(
                        f"{path}: not a readable MCAP file (cut off, empty or not MCAP: {why})"
                    ) from exc
                warnings.warn(
                    f"{path}: file ends early (truncated or still being written); read the "
                    f"{count} messages before the cut ({type(exc).__name__}: {exc})",
                    stacklevel=3,
                )
                break
            if isinstance(record, DataEnd):
                break  # the summary after it repeats what was read (and may be the cut part)
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, schemas.get(record.schema_id, ""))
            elif isinstance(record, Message):
                known = channels.get(record.channel_id)
                if known is None:
                    unknown += 1
                    continue
                topic, schema = known
                count += 1
                if wanted is None or wanted(topic):
                    yield topic, schema, np.array([record.log_time], dtype=np.int64), [record.data]
            elif isinstance(record, Chunk):
                chunks += 1
                try:
                    buf, table = mcap_bulk.chunk_records(record)
                    ops = table[:, 0]
                    for row in table[(ops == 0x03) | (ops == 0x04)]:
                        parsed = mcap_bulk.parse_schema_or_channel(
                            buf, int(row[0]), int(row[1]), int(row[2])
                        )
                        if parsed[0] == "schema":
                            schemas[parsed[1]] = parsed[2]
                        else:
                            channels[parsed[1]] = (parsed[2], schemas.get(parsed[3], ""))
                except (ValueError, UnicodeDecodeError) as exc:  # BadChunk, or a bad record in it
                    # One CRC per chunk: corruption is found here, reported, and read past.
                    warnings.warn(
                        f"{path}: chunk {chunks} (log time {record.message_start_time / 1e9:.3f}"
                        f" to {record.message_end_time / 1e9:.3f} s) is corrupt ({exc}); its "
                        "messages are skipped",
                        stacklevel=3,
                    )
                    continue
                messages = table[ops == 0x05]
                ids = messages[:, 3]
                # Mostly one channel a chunk (our writer's batches): no sort nor split for that.
                one = ids.size and ids[0] == ids[-1] and np.all(ids == ids[0])
                for channel_id in ids[:1] if one else np.unique(ids):
                    mine = messages if one else messages[ids == channel_id]
                    known = channels.get(int(channel_id))
                    if known is None:
                        unknown += mine.shape[0]
                        continue
                    topic, schema = known
                    count += mine.shape[0]
                    if wanted is None or wanted(topic):
                        t, payloads = mcap_bulk.message_rows(buf, mine)
                        yield topic, schema, t, payloads
    if unknown:
        warnings.warn(
            f"{path}: {unknown} messages on channels the file never declares; skipped",
            stacklevel=3,
        )


def list_topics(path: str | os.PathLike[str]) -> dict[str, str]:
    """Topic -> message type of every channel in the file (from its summary; ValueError if the
    summary's CRC does not match)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        if summary is not None:
            _check_summary_crc(f, path)
    if summary is None:
        return {}
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def _check_summary_crc(f, path) -> None:
    """The footer's summary_crc covers the summary section and the footer up to the CRC itself
    (0: the writer left it out). `mcap`'s get_summary does not check it."""
    f.seek(-(8 + 4 + 8 + 8 + 9), os.SEEK_END)  # footer record, then the 8-byte magic
    footer = f.read(9 + 8 + 8 + 4)
    start = int.from_bytes(footer[9:17], "little")
    crc = int.from_bytes(footer[25:29], "little")
    if crc == 0 or start == 0:
        return
    end = f.seek(0, os.SEEK_END) - 8 - 4
    f.seek(start)
    if mcap_bulk.crc32(f.read(end - start)) != crc:
        raise ValueError(f"{path}: the MCAP summary section fails its CRC")


def decode_batch(
    typename: str, payloads, fields: tuple[str, ...] | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Stamps (N,) int64 ns and float fields of same-type messages, vectorised where the bytes
    allow it (one layout for the whole batch), else message by message through rosbags.
    `payloads` is an (N, L) uint8 array or a list of bytes; `fields` limits the float fields
    decoded (all of them by default)."""
    if isinstance(payloads, np.ndarray):
        if payloads.shape[0]:
            layout = ros_cdr.layout_of(typename, payloads[0].tobytes())
            if layout is not None and layout.size == payloads.shape[1]:
                return layout.decode(payloads, fields)
        payloads = [row.tobytes() for row in payloads]
    if payloads:
        layout = ros_cdr.layout_of(typename, payloads[0])
        # every payload the layout's size: one pass over the lengths, in C (min and max: two)
        if layout is not None and list(map(len, payloads)).count(layout.size) == len(payloads):
            rows = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(-1, layout.size)
            return layout.decode(rows, fields)
    t, values = _decode_slow(typename, payloads)
    return t, values if fields is None else {k: values[k] for k in fields}


def _decode_slow(typename: str, payloads: list[bytes]):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    fields = {f[1]: f[2] for f in ros_cdr.TYPES[typename] if f[0] == "f64"}
    t = np.empty(len(payloads), dtype=np.int64)
    out = {name: np.empty((len(payloads), n)) for name, n in fields.items()}
    for k, p in enumerate(payloads):
        msg = store.deserialize_cdr(p, typename)
        if typename == "tf2_msgs/msg/TFMessage":
            msg = msg.transforms[0]
        t[k] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        for name in fields:
            out[name][k] = _field(msg, name)
    return t, out


def _field(msg, name: str) -> np.ndarray:
    if name == "quat":
        q = (
            msg.transform.rotation
            if hasattr(msg, "transform")
            else (msg.orientation if hasattr(msg, "orientation") else msg.quaternion)
        )
        return np.array([q.w, q.x, q.y, q.z])
    if name == "translation":
        v = msg.transform.translation
        return np.array([v.x, v.y, v.z])
    value = getattr(msg, name)
    if hasattr(value, "x"):
        return np.array([value.x, value.y, value.z])
    return np.asarray(value, dtype=np.float64)


def pick_topic(path: str, topics: dict[str, str], typename: str, preferred: str, given: str | None):
    """The topic to read for `typename`: `given`, else `preferred`, else the only candidate."""
    candidates = sorted(t for t, ty in topics.items() if ty == typename)
    if given is not None:
        if given not in topics:
            raise ValueError(
                f"{path}: no topic {given!r}; {typename} topics: {candidates or 'none'}"
            )
        if topics[given] and topics[given] != typename:
            raise ValueError(
                f"{path}: topic {given!r} is a {topics[given]}, not a {typename}; "
                f"{typename} topics: {candidates or 'none'}"
            )
        return given
    if preferred in candidates:
        return preferred
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        return None
    raise ValueError(
        f"{path}: several {typename} topics, choose one with --topic: {', '.join(candidates)}"
    )


# The float fields a Recording is made of, per stream (the covariances are not read).
_NEEDED = {
    "imu": ("angular_velocity", "linear_acceleration"),
    "mag": ("magnetic_field",),
    "truth": ("quat",),
}


def _static_mountings(payloads) -> dict[str, np.ndarray]:
    """The rotations (sensor-to-body, (3, 3)) of the `base_link -> FRAME` transforms on
    /tf_static, by FRAME."""
    from rosbags.typesys import Stores, get_typestore

    from estimator import rotation

    store = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    for p in _rows(payloads):
        try:
            msg = store.deserialize_cdr(p, "tf2_msgs/msg/TFMessage")
        except Exception:  # damaged: the samples are read as they are, with a note
            warnings.warn("a /tf_static message does not decode; no mounting applied", stacklevel=3)
            continue
        for tr in msg.transforms:
            r = tr.transform.rotation
            q = np.array([r.w, r.x, r.y, r.z])
            if tr.header.frame_id == BASE and abs(np.linalg.norm(q) - 1.0) < 1e-3:
                out[tr.child_frame_id] = rotation.to_matrix(q / np.linalg.norm(q))
    return out


def _rows(payloads) -> list[bytes]:
    return payloads if isinstance(payloads, list) else [r.tobytes() for r in payloads]


def _frame_of(payloads, typename: str) -> str | None:
    """header.frame_id of the first message of a batch (None if it does not decode)."""
    from rosbags.typesys import Stores, get_typestore

    try:
        first = _rows(payloads[:1])[0]
        return get_typestore(Stores.ROS2_HUMBLE).deserialize_cdr(first, typename).header.frame_id
    except Exception:  # the batch's own decoding below says what is wrong with it
        return None


def read_mcap(
    path: str | os.PathLike[str], topic: str | None = None, mag_topic: str | None = None
) -> Recording:
    """Read raw samples (and mag, truth) from an MCAP file into a Recording."""
    return align.concat(iter_mcap(path, topic, mag_topic))


def iter_mcap(
    path: str | os.PathLike[str],
    topic: str | None = None,
    mag_topic: str | None = None,
    samples: int = 65536,
) -> Iterator[Recording]:
    """The log in Recording chunks of about `samples`, decoded an MCAP chunk at a time: memory
    holds a few chunks, never the whole file."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    try:
        topics = list_topics(path)
    except Exception as exc:  # no summary (cut-off file): discover topics while streaming
        if "CRC" in str(exc):
            warnings.warn(f"{exc}; the topics are taken from the data instead", stacklevel=2)
        topics = {}
    if not topics:
        with warnings.catch_warnings(record=True) as cut:
            warnings.simplefilter("always")
            topics = {tp: schema for tp, schema, _, _ in _messages(path)}
        if not topics and cut:  # cut off before any message: say so, not "no topic"
            raise ValueError(
                f"{path}: the file ends before its first complete chunk: no message to read"
            )
        for w in cut:  # the reading below warns again, where the cut is met
            if not issubclass(w.category, UserWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    imu_topic = pick_topic(path, topics, "sensor_msgs/msg/Imu", RAW, topic)
    if imu_topic is None:
        raise ValueError(f"{path}: no sensor_msgs/msg/Imu topic; topics: {topics or 'none'}")
    mag_name = pick_topic(path, topics, "sensor_msgs/msg/MagneticField", MAG, mag_topic)
    kinds = {imu_topic: ("imu", "sensor_msgs/msg/Imu")}
    if mag_name:
        kinds[mag_name] = ("mag", "sensor_msgs/msg/MagneticField")
    if TRUTH in topics:
        kinds[TRUTH] = ("truth", "geometry_msgs/msg/QuaternionStamped")
    if TF_STATIC in topics:
        kinds[TF_STATIC] = ("static", "tf2_msgs/msg/TFMessage")
    meta = {"source": path, "format": "mcap", "topic": imu_topic}
    aligner = align.Aligner((k for k, _ in kinds.values() if k != "static"), samples, meta)
    count = 0
    # A static transform base_link -> the samples' frame, met before their first message (our
    # recordings write it first): the samples are the sensor's, turned into the body frame here.
    statics: dict[str, np.ndarray] = {}
    mounts: dict[str, np.ndarray | None] = {}  # per stream, fixed at its first batch
    for tp, _, _, payloads in _messages(path, wanted=kinds.__contains__):
        stream, typename = kinds[tp]
        if stream == "static":
            statics.update(_static_mountings(payloads))
            continue
        if stream in ("imu", "mag") and stream not in mounts:
            mounts[stream] = statics.get(_frame_of(payloads, typename)) if statics else None
            if stream == "imu" and mounts[stream] is not None:
                meta["mounting"] = mounts[stream].tolist()
        mount = mounts.get(stream)
        try:
            t_ns, v = decode_batch(typename, payloads, _NEEDED[stream])
        except Exception as exc:  # rosbags' deserialiser on bytes that are not its type
            warnings.warn(
                f"{path}: {len(payloads)} {tp} messages do not decode as {typename} "
                f"({type(exc).__name__}: {exc}); skipped",
                stacklevel=2,
            )
            continue
        if stream == "imu":
            gyr, acc = v["angular_velocity"], v["linear_acceleration"]
            if mount is not None:  # v_body = R v_sensor
                gyr, acc = gyr @ mount.T, acc @ mount.T
            aligner.add("imu", t_ns, gyr, acc)
            count += t_ns.size
        elif stream == "mag":
            mag = v["magnetic_field"] * UT_PER_T
            aligner.add("mag", t_ns, mag if mount is None else mag @ mount.T)
        else:
            aligner.add("truth", t_ns, v["quat"])
        yield from aligner.chunks()
    if count == 0:
        raise ValueError(f"{path}: topic {imu_topic} has no messages")
    yield from aligner.chunks(final=True)


FORMAT = Format(
    "mcap",
    iter_mcap,
    (".mcap",),
    options={"topic": "topic", "mag_topic": "mag_topic"},
    write=write_mcap,
    open_writer=EstimatesMcapWriter,
)
