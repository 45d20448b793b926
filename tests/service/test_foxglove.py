"""The optional Foxglove live view: a real daemon, a real WebSocket client on the loopback."""

import base64
import json
import socket
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.service.daemon_helpers import DaemonProcess

pytest.importorskip("foxglove")
websocket = pytest.importorskip("websocket")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_daemon_serves_the_orientation_to_foxglove(tmp_path):
    port = free_port()
    d = DaemonProcess(tmp_path, publish=f"foxglove_port = {port}")
    try:
        d.wait_ready()
        ws = websocket.create_connection(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], timeout=5
        )
        try:
            info = json.loads(ws.recv())
            assert info["op"] == "serverInfo" and info["name"] == "orient-imu"
            channels = {}
            while {"/tf", "/imu/orientation"} - set(channels):
                msg = json.loads(ws.recv())
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            assert channels["/tf"]["schemaName"] == "tf2_msgs/msg/TFMessage"
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [{"id": 7, "channelId": channels["/tf"]["id"]}],
                    }
                )
            )
            frames = 0
            while frames < 5:  # binary MessageData: opcode 1, then our subscription id
                data = ws.recv()
                if isinstance(data, bytes) and data[0] == 1:
                    assert int.from_bytes(data[1:5], "little") == 7
                    assert b"base_link" in data and b"world" in data
                    frames += 1
        finally:
            ws.close()
    finally:
        code, _ = d.stop()
    assert code == 0


def test_the_view_only_listens_on_the_loopback():
    from service.foxglove_view import HOST, FoxgloveView

    view = FoxgloveView(0)
    try:
        assert HOST == "127.0.0.1" and view.url.startswith("ws://127.0.0.1:")
        with socket.create_connection(("127.0.0.1", view.port), timeout=2):
            pass
    finally:
        view.close()


TOPICS = ("/imu/data", "/tf", "/tf_static", "/imu/bias")
MOUNT = Rotation.from_euler("ZYX", [-50.0, 15.0, 160.0], degrees=True)


def decoders(channels: dict) -> dict:
    """Per topic, a decoder built by mcap-ros2-support from the schema the server advertised."""
    from mcap_ros2._dynamic import generate_dynamic

    out = {}
    for topic in TOPICS:
        c = channels[topic]
        assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg", c
        text = c["schema"]
        if isinstance(text, str) and "/msg/" not in text and text.startswith(("AA", "Ag")):
            text = base64.b64decode(text).decode()  # binary schemas come base64'd in JSON
        out[topic] = generate_dynamic(c["schemaName"], text)[c["schemaName"]]
    return out


def test_the_view_sends_ros2_imu_tf_and_the_mounting(tmp_path):
    """A mounted sensor, a NED world and a frame_id: the frames decoded over loopback, from the
    advertised ros2msg schemas, match scipy's rotations and the daemon's own estimate."""
    port = free_port()
    matrix = ", ".join(str(row) for row in MOUNT.as_matrix().tolist())
    d = DaemonProcess(
        tmp_path,
        publish=f"foxglove_port = {port}",
        extra=f'[mounting]\nmatrix = [{matrix}]\n[record]\nframe_id = "imu_front"\nworld = "ned"',
    )
    got: dict[str, list] = {t: [] for t in TOPICS}
    try:
        d.wait_ready()
        ws = websocket.create_connection(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], timeout=5
        )
        try:
            channels = {}
            while set(TOPICS) - set(channels):
                msg = ws.recv()
                if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                    channels.update({c["topic"]: c for c in json.loads(msg)["channels"]})
            decode = decoders(channels)
            subs = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(TOPICS)]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            end = time.monotonic() + 30
            while (min(len(v) for v in got.values()) < 3) and time.monotonic() < end:
                data = ws.recv()
                if isinstance(data, bytes) and data[0] == 1:
                    topic = TOPICS[int.from_bytes(data[1:5], "little")]
                    log_time = int.from_bytes(data[5:13], "little")
                    got[topic].append((log_time, decode[topic](data[13:])))
        finally:
            ws.close()
    finally:
        code, _ = d.stop()
    assert code == 0
    assert min(len(v) for v in got.values()) >= 3, {t: len(v) for t, v in got.items()}
    # Stamps: the system clock (ns since 1970), header.stamp equal to the log time.
    for topic, items in got.items():
        for log_time, m in items:
            header = m.transforms[0].header if topic.startswith("/tf") else m.header
            assert header.stamp.sec * 1_000_000_000 + header.stamp.nanosec == log_time
            assert abs(log_time / 1e9 - time.time()) < 120
    (_, static) = got["/tf_static"][0]
    (tr,) = static.transforms
    assert (tr.header.frame_id, tr.child_frame_id) == ("base_link", "imu_front")
    q = tr.transform.rotation
    assert (Rotation.from_quat([q.x, q.y, q.z, q.w]) * MOUNT.inv()).magnitude() < 1e-12
    # /imu/data is the sensor frame's orientation in NED = /tf's body orientation ⊗ the mounting,
    # checked on a pair sent together (same stamp).
    tf = {t: m.transforms[0] for t, m in got["/tf"]}
    pairs = [(tf[t], m) for t, m in got["/imu/data"] if t in tf]
    assert pairs
    for body, imu in pairs:
        assert (body.header.frame_id, body.child_frame_id) == ("world_ned", "base_link")
        assert imu.header.frame_id == "imu_front"
        b, s = body.transform.rotation, imu.orientation
        expect = Rotation.from_quat([b.x, b.y, b.z, b.w]) * MOUNT
        assert (Rotation.from_quat([s.x, s.y, s.z, s.w]) * expect.inv()).magnitude() < 1e-9
        cov = np.reshape(imu.orientation_covariance, (3, 3))
        assert np.all(np.diag(cov) > 0) and np.allclose(cov, cov.T)
        assert imu.angular_velocity_covariance[0] > 0  # from the noise densities, not unknown
    bias = np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in got["/imu/bias"]])
    assert np.all(np.isfinite(bias)) and np.all(np.abs(bias) < 0.2)  # rad/s
