"""Frames as a ROS user sets them: `frame_id`, ENU/NED and `/tf` as options of `orient replay` and
of the daemon's `[record]` table; daemon recordings hold the samples in the sensor's axes (REP-145)
with the mounting as `/tf_static` `base_link -> frame_id`. Files read by rosbags' AnyReader and
mcap's own reader; the truth from scipy."""

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from replay.formats import mcap
from service.cli import main
from service.config import ConfigError, parse_config
from service.record import read_estimates, replay_segment

from .daemon_helpers import DaemonProcess

STORE = get_typestore(Stores.ROS2_HUMBLE)
# A mounting about no principal axis, so that a transposed or inverted matrix shows.
MOUNT = Rotation.from_euler("ZYX", [35.0, -20.0, 110.0], degrees=True)


def by_topic(path) -> dict[str, list]:
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=STORE) as reader:
        for c, _, raw in reader.messages(reader.connections):
            out.setdefault(c.topic, []).append(reader.deserialize(raw, c.msgtype))
    return out


def xyzw(q) -> np.ndarray:
    return np.array([q.x, q.y, q.z, q.w])


def vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


@pytest.fixture(scope="module")
def mounted_recording(tmp_path_factory):
    """A daemon run with a mounting and `[record] frame_id`, `world = "ned"`, `tf = false`."""
    tmp = tmp_path_factory.mktemp("frames")
    rec_dir = tmp / "rec"
    matrix = ", ".join(str(row) for row in MOUNT.as_matrix().tolist())
    record = (
        f'[record]\ndir = "{rec_dir}"\nframe_id = "imu_front"\nworld = "ned"\ntf = false\n'
        f"[mounting]\nmatrix = [{matrix}]"
    )
    sensor = 'rate_hz = 200.0\nchip = "mpu9250"\nscenario = "slow-rotation"'
    with DaemonProcess(tmp, sensor=sensor, record=record) as d:
        d.wait_ready()
        d.wait_status(lambda st: st["recording"]["samples"] > 300)  # not a time: a count
        assert d.stop()[0] == 0, d.log()
    (path,) = sorted(rec_dir.glob("*.mcap"))
    return path


def test_the_mounting_is_a_static_transform_base_link_to_the_sensor(mounted_recording):
    msgs = by_topic(mounted_recording)
    assert "/tf" not in msgs  # tf = false
    (static,) = msgs["/tf_static"]
    (tr,) = static.transforms
    assert (tr.header.frame_id, tr.child_frame_id) == ("base_link", "imu_front")
    got = Rotation.from_quat(xyzw(tr.transform.rotation))
    assert (got * MOUNT.inv()).magnitude() < 1e-12
    assert np.all(vec(tr.transform.translation) == 0.0)
    # mcap's own reader finds the same transform, through the file's index.
    with open(mounted_recording, "rb") as f:
        ((_, _, m),) = list(make_reader(f).iter_messages(topics=["/tf_static"]))
    again = STORE.deserialize_cdr(m.data, "tf2_msgs/msg/TFMessage").transforms[0]
    assert np.array_equal(xyzw(again.transform.rotation), xyzw(tr.transform.rotation))


def test_raw_samples_are_the_sensors_and_the_orientation_is_the_sensor_frames(mounted_recording):
    msgs = by_topic(mounted_recording)
    raw, est = msgs["/imu/data_raw"], msgs["/imu/data"]
    assert len(raw) > 200 and len(raw) == len(est)
    assert {m.header.frame_id for m in raw + est} == {"imu_front"}
    acc = np.array([vec(m.linear_acceleration) for m in raw])
    gyr = np.array([vec(m.angular_velocity) for m in raw])
    # REP-145: /imu/data is the orientation of imu_front in the world (NED here), so it turns
    # the sensor's own specific force into the world's: up, i.e. -z in NED, 9.81 m/s².
    q = Rotation.from_quat(np.array([xyzw(m.orientation) for m in est]))
    up = q[100:].apply(acc[100:])  # after the filter settled
    np.testing.assert_allclose(np.median(up, axis=0), [0.0, 0.0, -9.81], atol=0.5)
    # The samples the filter used are the body's: MOUNT applied to the sensor's (our reader
    # applies /tf_static), and the rate in /imu/data is in the sensor's axes like the raw one.
    body = mcap.read_mcap(mounted_recording)
    np.testing.assert_allclose(body.acc, MOUNT.apply(acc), atol=1e-12)
    np.testing.assert_allclose(body.gyr, MOUNT.apply(gyr), atol=1e-12)
    np.testing.assert_allclose(body.meta["mounting"], MOUNT.as_matrix(), atol=1e-12)
    # In the body frame (the sensor frame's orientation less the mounting) the same holds.
    body_q = q * MOUNT.inv()
    np.testing.assert_allclose(
        np.median(body_q[100:].apply(body.acc[100:]), axis=0), [0.0, 0.0, -9.81], atol=0.5
    )


def test_a_mounted_recording_replays_to_the_live_estimates(mounted_recording):
    est, _ = replay_segment(mounted_recording)
    live = read_estimates(mounted_recording)  # the body's orientation, from the sensor frame's
    ned = Rotation.from_quat(mcap.ENU_TO_NED[[1, 2, 3, 0]])
    replayed = ned * Rotation.from_quat(est.quat[:, [1, 2, 3, 0]])
    err = (Rotation.from_quat(live["quat"][:, [1, 2, 3, 0]]) * replayed.inv()).magnitude()
    assert err.max() < 1e-9


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "rec.csv"
    assert main(["synth", "slow-rotation", "--seed", "2", "-o", str(path), "--duration", "4"]) == 0
    return path


def test_replay_frame_id_world_and_no_tf(log, tmp_path):
    enu, ned = tmp_path / "enu.mcap", tmp_path / "ned.mcap"
    assert main(["replay", str(log), "-o", str(enu)]) == 0
    assert (
        main(
            [
                "replay",
                str(log),
                "-o",
                str(ned),
                "--frame-id",
                "cam_imu",
                "--world",
                "ned",
                "--no-tf",
            ]
        )
        == 0
    )
    a, b = by_topic(enu), by_topic(ned)
    assert "/tf" in a and "/tf" not in b
    assert {m.header.frame_id for m in b["/imu/data"] + b["/imu/data_raw"]} == {"cam_imu"}
    assert {m.header.frame_id for m in a["/imu/data"]} == {"imu_link"}
    assert a["/tf"][0].transforms[0].header.frame_id == "world"
    # NED's orientation is ENU's seen from NED axes: x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu.
    enu_to_ned = Rotation.from_matrix([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    qa = Rotation.from_quat([xyzw(m.orientation) for m in a["/imu/data"]])
    qb = Rotation.from_quat([xyzw(m.orientation) for m in b["/imu/data"]])
    assert ((enu_to_ned * qa) * qb.inv()).magnitude().max() < 1e-9
    assert truth_frame(b) == "world_ned" and truth_frame(a) == "world"


def truth_frame(msgs) -> str:
    return msgs["/imu/truth"][0].header.frame_id


@pytest.mark.parametrize(
    "extra", [["--frame-id", "x"], ["--world", "ned"], ["--no-tf"]], ids=["frame", "world", "tf"]
)
def test_frame_options_need_an_mcap_output(log, tmp_path, capsys, extra):
    assert main(["replay", str(log), "-o", str(tmp_path / "out.csv"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and extra[0] in err and "MCAP" in err


@pytest.mark.parametrize(
    "table, words",
    [
        ({"world": "up"}, ["[record] world", "'enu'", "'ned'"]),
        ({"frame_id": "base_link"}, ["[record] frame_id", "body"]),
        ({"frame_id": "imu link"}, ["[record] frame_id", "frame name"]),
        ({"frame_id": 3}, ["[record] frame_id", "string"]),
        ({"tf": "yes"}, ["[record] tf", "true or false"]),
        ({"frame": "x"}, ["[record] frame", "frame_id"]),
    ],
)
def test_record_frame_keys_are_checked(table, words):
    with pytest.raises(ConfigError) as exc:
        parse_config({"sensor": {"type": "simulated"}, "record": table}, source="d.toml")
    msg = str(exc.value)
    for w in words:
        assert w in msg, msg


def test_record_frame_keys_in_check(tmp_path, capsys):
    p = tmp_path / "d.toml"
    p.write_text('[sensor]\ntype = "simulated"\n[record]\nframe_id = "imu_front"\nworld = "ned"\n')
    assert main(["daemon", "--config", str(p), "--check"]) == 0
    cfg = parse_config({"record": {"frame_id": "imu_front", "world": "ned", "tf": False}})
    assert (cfg.record.frame_id, cfg.record.world, cfg.record.tf) == ("imu_front", "ned", False)
    p.write_text('[sensor]\ntype = "simulated"\n[record]\nworld = "down"\n')
    assert main(["daemon", "--config", str(p), "--check"]) == 2
    assert "[record] world" in capsys.readouterr().err


@pytest.mark.parametrize("child", ["imu_link", "laser"])
def test_a_foreign_bags_static_transform_applies_only_to_the_imus_frame(tmp_path, child):
    """A file written by mcap-ros2-support: /tf_static base_link -> `child` before the samples.
    Only a transform to the Imu's own frame turns its samples into the body frame."""
    from mcap_ros2.writer import Writer

    rot = Rotation.from_euler("xyz", [10.0, 80.0, -30.0], degrees=True)
    x, y, z, w = rot.as_quat()
    path = tmp_path / f"{child}.mcap"
    rng = np.random.default_rng(3)
    gyr, acc = rng.normal(size=(20, 3)), rng.normal(size=(20, 3)) + np.array([0, 0, 9.81])
    with open(path, "wb") as f:
        out = Writer(f)
        imu = out.register_msgdef(
            "sensor_msgs/msg/Imu", mcap.msgdef("sensor_msgs/msg/Imu").decode()
        )
        tf = out.register_msgdef(
            "tf2_msgs/msg/TFMessage", mcap.msgdef("tf2_msgs/msg/TFMessage").decode()
        )
        header = {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "base_link"}
        transform = {
            "translation": {"x": 0.1, "y": 0.0, "z": 0.2},
            "rotation": {"x": x, "y": y, "z": z, "w": w},
        }
        msg = {"transforms": [{"header": header, "child_frame_id": child, "transform": transform}]}
        out.write_message("/tf_static", tf, msg, log_time=1_000_000_000)
        for k in range(20):
            t = 1_000_000_000 + (k + 1) * 10_000_000
            stamp = {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}
            body = {
                "header": {"stamp": stamp, "frame_id": "imu_link"},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,
                "angular_velocity": dict(zip("xyz", gyr[k], strict=True)),
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": dict(zip("xyz", acc[k], strict=True)),
                "linear_acceleration_covariance": [0.0] * 9,
            }
            out.write_message("/imu/data_raw", imu, body, log_time=t)
        out.finish()
    back = mcap.read_mcap(path)
    if child == "imu_link":
        np.testing.assert_allclose(back.gyr, rot.apply(gyr), atol=1e-12)
        np.testing.assert_allclose(back.acc, rot.apply(acc), atol=1e-12)
    else:  # the laser's mounting is not the IMU's
        np.testing.assert_array_equal(back.gyr, gyr)
        assert "mounting" not in back.meta


def test_a_replay_of_a_mounted_recording_keeps_the_sensors_axes(mounted_recording, tmp_path):
    out = tmp_path / "again.mcap"
    assert main(["replay", str(mounted_recording), "-o", str(out)]) == 0
    a, b = by_topic(mounted_recording), by_topic(out)
    (tr,) = b["/tf_static"][0].transforms
    assert (tr.header.frame_id, tr.child_frame_id) == ("base_link", "imu_link")
    got = Rotation.from_quat(xyzw(tr.transform.rotation))
    assert (got * MOUNT.inv()).magnitude() < 1e-12
    raw_a = np.array([vec(m.linear_acceleration) for m in a["/imu/data_raw"]])
    raw_b = np.array([vec(m.linear_acceleration) for m in b["/imu/data_raw"]])
    np.testing.assert_allclose(raw_b, raw_a, atol=1e-12)
