"""What a user would write instead of `orient replay`, with the ecosystem's libraries: the anchors of
`benchmarks/replay.py`, each run as its own process (imports included, as a user runs a script).

    python benchmarks/_ecosystem.py pandas LOG.csv OUT.csv
    python benchmarks/_ecosystem.py rosbags BAG_DIR OUT.mcap
    python benchmarks/_ecosystem.py mcap LOG.mcap OUT.mcap

- pandas: `pandas.read_csv(engine="pyarrow")`, VQF's `updateBatch`, the estimates added as
  columns (quaternion, gyro bias, its sigma) and `DataFrame.to_csv`.
- rosbags: `AnyReader` deserialising every `sensor_msgs/msg/Imu`, VQF, and the estimates written
  as `sensor_msgs/msg/Imu` on `/imu/data` with mcap-ros2-support's `Writer` (zstd chunks).
- mcap: mcap's reader with mcap-ros2-support's decoder, VQF (9D when the log has `/imu/mag`), the
  same writer.

They write less than `orient replay` does (no copy of the raw samples, no `/tf`, no covariance):
any advantage is theirs.
"""

from __future__ import annotations

import sys


def _vqf(t, gyr, acc, mag=None) -> dict:
    import numpy as np
    from vqf import VQF

    ts = float(np.median(np.diff(t)))
    f = VQF(ts)
    out = f.updateBatch(
        np.ascontiguousarray(gyr),
        np.ascontiguousarray(acc),
        None if mag is None else np.ascontiguousarray(mag),
    )
    out["quat"] = out["quat9D"] if mag is not None else out["quat6D"]
    return out


def pandas_pipeline(src: str, out: str) -> None:
    import pandas as pd

    df = pd.read_csv(src, engine="pyarrow")
    t = df["t_ns"].to_numpy() * 1e-9 if "t_ns" in df else df["t"].to_numpy()
    cols = lambda p: df[[f"{p}_x", f"{p}_y", f"{p}_z"]].to_numpy(dtype=float)  # noqa: E731
    mag = cols("mag") if "mag_x" in df else None
    est = _vqf(t, cols("gyr"), cols("acc"), mag)
    for k, name in enumerate("wxyz"):
        df[f"q_{name}"] = est["quat"][:, k]
    for k, name in enumerate("xyz"):
        df[f"bias_{name}"] = est["bias"][:, k]
    df["bias_sigma"] = est["biasSigma"]
    df.to_csv(out, index=False)


def _writer(f):
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    text, _ = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(
        "sensor_msgs/msg/Imu", ros_version=2
    )
    w = Writer(f)
    return w, w.register_msgdef("sensor_msgs/msg/Imu", text)


def _write_estimates(out: str, t_ns, est: dict, frame_id: str = "imu_link") -> None:
    with open(out, "wb") as f:
        w, schema = _writer(f)
        for stamp, q in zip(t_ns.tolist(), est["quat"].tolist(), strict=True):
            msg = {
                "header": {
                    "stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
                    "frame_id": frame_id,
                },
                "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]},
                "orientation_covariance": [0.0] * 9,
                "angular_velocity_covariance": [-1.0] + [0.0] * 8,
                "linear_acceleration_covariance": [-1.0] + [0.0] * 8,
            }
            w.write_message("/imu/data", schema, msg, log_time=stamp, publish_time=stamp)
        w.finish()


def _imu_arrays(msgs):
    """(t_ns, gyr, acc) arrays of (stamp_ns, decoded Imu message) pairs."""
    import numpy as np

    t_ns = np.array([s for s, _ in msgs], dtype=np.int64)
    vec = lambda v: (v.x, v.y, v.z)  # noqa: E731
    gyr = np.array([vec(m.angular_velocity) for _, m in msgs])
    acc = np.array([vec(m.linear_acceleration) for _, m in msgs])
    return t_ns, gyr, acc


def rosbags_pipeline(src: str, out: str) -> None:
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    msgs = []
    with AnyReader([Path(src)]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/Imu"]
        for conn, stamp, raw in reader.messages(connections=conns):
            msgs.append((stamp, reader.deserialize(raw, conn.msgtype)))
    t_ns, gyr, acc = _imu_arrays(msgs)
    _write_estimates(out, t_ns, _vqf(t_ns * 1e-9, gyr, acc))


def mcap_pipeline(src: str, out: str) -> None:
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    imu, mag = [], []
    with open(src, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(
            topics=["/imu/data_raw", "/imu/mag"]
        ):
            if channel.topic == "/imu/data_raw":
                imu.append((message.log_time, decoded))
            else:
                m = decoded.magnetic_field
                mag.append((m.x, m.y, m.z))
    t_ns, gyr, acc = _imu_arrays(imu)
    m = np.array(mag) * 1e6 if len(mag) == len(imu) else None  # tesla -> µT, one per sample
    _write_estimates(out, t_ns, _vqf(t_ns * 1e-9, gyr, acc, m))


PIPELINES = {"pandas": pandas_pipeline, "rosbags": rosbags_pipeline, "mcap": mcap_pipeline}

if __name__ == "__main__":
    name, src, out = sys.argv[1:4]
    PIPELINES[name](src, out)
