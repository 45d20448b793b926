"""Clean files of every format the project reads, written by the real writers (ours, rosbags,
python-can, h5py), small enough to mutate a few hundred times a minute.

`build(fmt, folder)` -> (path to read, path of the file to mutate inside it)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from replay import synthetic

READERS = (
    "csv",
    "mcap",
    "mcap-raw",
    "euroc",
    "rosbag1",
    "ros2-sqlite3",
    "ros2-mcap",
    "broad",
    "can",
)
LOADERS = ("config", "calibration", "state")
FORMATS = READERS + LOADERS


def _rec():
    return synthetic.generate("slow-rotation", seed=4, duration_s=2.0, rate_hz=100)


def sample_calibration():
    """A calibration with every part set (mag and a sigma), as `orient calibrate` writes one."""
    from estimator.calibration.models import Calibration

    return Calibration(
        sensor_id="imu-7",
        gyro_bias_rad_s=np.array([0.01, -0.02, 0.003]),
        mag_hard_iron_ut=np.array([12.0, -3.0, 40.0]),
        mag_soft_iron=np.array([[1.05, 0.01, 0.0], [0.01, 0.97, 0.02], [0.0, 0.02, 1.01]]),
        sigma={"gyro_bias_rad_s": np.array([1e-4, 1e-4, 2e-4])},
    )


def _ros_messages(store, rec, ros1=False):
    from tests.replay.test_formats import ros_messages

    return ros_messages(store, rec, frame="imu", ros1=ros1)[1]


def build(fmt: str, folder: Path) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rec = _rec()
    if fmt == "csv":
        from replay.formats.csv import write_csv

        path = folder / "rec.csv"
        write_csv(path, rec)
        return path, path
    if fmt in ("mcap", "mcap-raw"):
        from replay.formats import mcap

        path = folder / "rec.mcap"
        t_ns = mcap._t_ns(rec)
        comp = "zstd" if fmt == "mcap" else ""
        with mcap.McapWriter(path, chunk_bytes=1 << 14, compression=comp) as w:
            for i in range(0, len(rec), 50):
                j = i + 50
                w.write_raw(t_ns[i:j], rec.gyr[i:j], rec.acc[i:j], rec.mag[i:j], rec.quat[i:j])
        return path, path
    if fmt == "euroc":
        imu = folder / "seq" / "mav0" / "imu0"
        imu.mkdir(parents=True)
        t_ns = 1_403_636_579_758_555_392 + np.rint(rec.t * 1e9).astype(np.int64)
        with open(imu / "data.csv", "w") as f:
            f.write("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],")
            f.write("a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n")
            for k in range(len(rec)):
                f.write(
                    f"{t_ns[k]},"
                    + ",".join(repr(float(v)) for v in (*rec.gyr[k], *rec.acc[k]))
                    + "\n"
                )
        return folder / "seq", imu / "data.csv"
    if fmt == "rosbag1":
        from rosbags.rosbag1 import Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC)
        path = folder / "rec.bag"
        with Writer(path) as w:
            imu_c = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
            mag_c = w.add_connection("/mag", "sensor_msgs/msg/MagneticField", typestore=store)
            for ns, imu, mag in _ros_messages(store, rec, ros1=True):
                w.write(imu_c, ns, store.serialize_ros1(imu, "sensor_msgs/msg/Imu"))
                w.write(mag_c, ns, store.serialize_ros1(mag, "sensor_msgs/msg/MagneticField"))
        return path, path
    if fmt in ("ros2-sqlite3", "ros2-mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        bag = folder / "bag"
        plugin = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
        with Writer(bag, version=8, storage_plugin=plugin) as w:
            imu_c = w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
            mag_c = w.add_connection("/mag", "sensor_msgs/msg/MagneticField", typestore=store)
            for ns, imu, mag in _ros_messages(store, rec):
                w.write(imu_c, ns, store.serialize_cdr(imu, "sensor_msgs/msg/Imu"))
                w.write(mag_c, ns, store.serialize_cdr(mag, "sensor_msgs/msg/MagneticField"))
        storage = next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
        return bag, storage
    if fmt == "broad":
        import h5py

        path = folder / "trial.hdf5"
        with h5py.File(path, "w") as f:
            f["imu_gyr"], f["imu_acc"], f["imu_mag"] = rec.gyr, rec.acc, rec.mag
            f["opt_quat"] = rec.quat
            f["movement"] = np.ones(len(rec), dtype=bool)
            f.attrs["sampling_rate"] = 100.0
        return path, path
    if fmt == "can":
        import can

        from tests.drivers._can_frames import accs, ari

        path = folder / "run.asc"
        gyr = np.rad2deg(rec.gyr)
        with can.Logger(str(path)) as log:
            for k in range(len(rec)):
                t = float(1_700_000_000.0 + rec.t[k])
                log.on_message_received(ari(*map(float, gyr[k]), t))
                log.on_message_received(accs(*map(float, rec.acc[k]), t + 0.0002))
        return path, path
    if fmt == "config":
        path = folder / "daemon.toml"
        path.write_text(
            '[sensor]\ntype = "simulated"\nduration_s = 20.0\npoll_hz = 100.0\n\n'
            '[publish]\nendpoint = "ipc:///tmp/x/e.sock"\ncontrol = "ipc:///tmp/x/c.sock"\n'
            "send_hwm = 1000\nhistory_s = 10.0\nstatus_interval_s = 1.0\n\n"
            "[filter]\ngyro_noise_rad_s_sqrt_hz = 0.0002\n\n[service]\nstall_s = 1.0\n"
        )
        return path, path
    if fmt == "calibration":
        from replay.calibration_file import save_calibration

        path = folder / "cal.toml"
        cal = sample_calibration()
        save_calibration(path, cal)
        return path, path
    if fmt == "state":
        from estimator import OrientationFilter

        f = OrientationFilter()
        f.update(rec.t, rec.gyr, rec.acc, rec.mag)
        path = folder / "state.json"
        path.write_text(json.dumps(f.state))
        return path, path
    raise ValueError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
