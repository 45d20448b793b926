"""Optional live 3D view: a Foxglove WebSocket server on the loopback, fed by the daemon.

Open Foxglove, "Open connection", `ws://127.0.0.1:PORT` (and, for the ready-made panels, "Import
layout" `docs/foxglove_layout.json`). Topics, all ROS 2 messages (schema encoding `ros2msg`,
message encoding `cdr`, the same bytes the recordings hold, `replay.formats.mcap.RosMessages`):

- `/imu/data` (sensor_msgs/msg/Imu): the estimate, its covariance about the world's axes, the
  bias-corrected rate and the measured acceleration, in `frame_id`'s axes (REP-145);
- `/tf` (tf2_msgs/msg/TFMessage): `world -> base_link`, the body's orientation;
- `/tf_static` (tf2_msgs/msg/TFMessage): the mounting `base_link -> frame_id`, sent again every
  second so a panel opened later has it;
- `/imu/bias` (geometry_msgs/msg/Vector3Stamped): the gyro bias estimate, rad/s, for plots;
- `/imu/orientation` (foxglove.PoseInFrame): the same orientation as a pose arrow.

`frame_id` and the world (ENU or NED) are the recordings' (`[record] frame_id`, `world`). Stamps are
the system (wall) clock, as in the recordings. Off unless asked for (`--foxglove PORT` or
`[publish] foxglove_port`); needs `pip install 'orient-imu[foxglove]'`. Only 127.0.0.1 is ever
bound: the view is for the robot itself or an SSH tunnel, not the network.
"""

from __future__ import annotations

import time

import numpy as np

from replay.formats import mcap

HOST = "127.0.0.1"
RATE_HZ = 60.0  # a display does not need more; the estimate itself goes out on ZeroMQ at full rate
STATIC_EVERY_S = 1.0  # /tf_static again this often: a WebSocket has no latched topics


class FoxgloveView:
    """A Foxglove server of its own (own context, so nothing else is sent to it).

    `frame_id`, `world`, `mounting`, `gyro_cov`, `acc_cov`: as `replay.formats.mcap.RosMessages`'s
    (the mounting defaults to none: identity)."""

    def __init__(
        self,
        port: int,
        rate_hz: float = RATE_HZ,
        frame_id: str = "imu_link",
        world: str = "enu",
        mounting=None,
        gyro_cov=None,
        acc_cov=None,
    ) -> None:
        try:
            import foxglove
            from foxglove.channels import PoseInFrameChannel
        except ImportError as exc:
            raise ValueError(
                "the Foxglove view needs foxglove-sdk: pip install 'orient-imu[foxglove]'"
            ) from exc
        self._ros = mcap.RosMessages(
            frame_id=frame_id,
            world=world,
            gyro_cov=gyro_cov,
            acc_cov=acc_cov,
            mounting=np.eye(3) if mounting is None else mounting,
        )
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="orient-imu", host=HOST, port=port, context=self._ctx
            )
        except Exception as exc:  # the SDK raises its own error when the port is taken
            raise ValueError(f"Foxglove view: cannot listen on {HOST}:{port} ({exc})") from exc

        def ros_channel(topic: str, typename: str):
            schema = foxglove.Schema(name=typename, encoding="ros2msg", data=mcap.msgdef(typename))
            return foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self._ctx)

        self._imu = ros_channel(mcap.ESTIMATE, "sensor_msgs/msg/Imu")
        self._tf = ros_channel(mcap.TF, "tf2_msgs/msg/TFMessage")
        self._static = ros_channel(mcap.TF_STATIC, "tf2_msgs/msg/TFMessage")
        self._bias = ros_channel(mcap.BIAS, "geometry_msgs/msg/Vector3Stamped")
        self._pose = PoseInFrameChannel("/imu/orientation", context=self._ctx)
        self._world_frame = mcap.WORLDS[world]
        self._period = 1.0 / rate_hz
        self._next = self._next_static = 0.0
        self._to_wall = None  # Foxglove lines stamps up with wall time, as the recordings have it

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    def publish(
        self, t_ns: int, quat_wxyz, attitude_std=None, rate=None, acc=None, gyro_bias=None
    ) -> None:
        """The latest estimate, at most `rate_hz` times a second: t_ns (monotonic), quat (4,)
        [w, x, y, z] body to ENU, attitude_std (3,) rad, rate (3,) rad/s bias-corrected, acc (3,)
        m/s², gyro_bias (3,) rad/s, all in the body frame. A call that sends costs ~0.35-0.45 ms
        (NumPy on one-row arrays; measured at load 4 on 2 cores): ~2-3% of a core at 60 Hz."""
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self._period
        q = np.asarray(quat_wxyz, dtype=np.float64)
        if not np.all(np.isfinite(q)):  # not initialised yet (NaN)
            return
        if self._to_wall is None:
            from service.record import monotonic_to_wall

            self._to_wall = monotonic_to_wall(int(t_ns))
        stamp = np.array([int(t_ns) + self._to_wall], dtype=np.int64)
        if now >= self._next_static:
            self._next_static = now + STATIC_EVERY_S
            (payload,) = self._ros.encode(mcap.TF_STATIC, stamp, self._ros.static_values())
            self._static.log(payload, log_time=int(stamp[0]))
        std = np.full((1, 3), np.nan) if attitude_std is None else np.reshape(attitude_std, (1, 3))
        row = None if rate is None else np.reshape(rate, (1, 3))
        acc_row = None if acc is None else np.reshape(acc, (1, 3))
        values, body = self._ros.estimate_values(q[None], std, row, acc_row)
        (payload,) = self._ros.encode(mcap.ESTIMATE, stamp, values)
        self._imu.log(payload, log_time=int(stamp[0]))
        (payload,) = self._ros.encode(mcap.TF, stamp, {"quat": body})
        self._tf.log(payload, log_time=int(stamp[0]))
        if gyro_bias is not None:
            (payload,) = self._ros.encode(
                mcap.BIAS, stamp, {"vector": np.reshape(gyro_bias, (1, 3))}
            )
            self._bias.log(payload, log_time=int(stamp[0]))
        self._log_pose(stamp, body[0])

    def _log_pose(self, stamp, quat_wxyz) -> None:
        from foxglove.messages import Pose, PoseInFrame, Quaternion, Timestamp, Vector3

        w, x, y, z = (float(v) for v in quat_wxyz)
        t = int(stamp[0])
        self._pose.log(
            PoseInFrame(
                timestamp=Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000),
                frame_id=self._world_frame,
                pose=Pose(
                    position=Vector3(x=0.0, y=0.0, z=0.0),
                    orientation=Quaternion(x=x, y=y, z=z, w=w),  # Foxglove stores x, y, z, w
                ),
            )
        )

    def close(self) -> None:
        self._server.stop()
