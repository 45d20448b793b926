"""The Foxglove layout shipped in docs/: well formed, and every message path of its plots names
a topic and fields that our MCAP files hold (decoded by rosbags, not by our reader)."""

import json
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from estimator import OrientationFilter
from replay import synthetic
from replay.formats import mcap

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove_layout.json"


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    return leaves(node["first"]) + leaves(node["second"])


def first_messages(path) -> dict:
    out = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for c, _, raw in reader.messages(reader.connections):
            out.setdefault(c.topic, reader.deserialize(raw, c.msgtype))
    return out


def test_the_layout_opens_on_our_files(tmp_path):
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    kinds = {pid.split("!")[0] for pid in panels}
    assert kinds == {"3D", "Plot"}
    rec = synthetic.generate("slow-rotation", seed=0, duration_s=2.0)
    est = OrientationFilter().update(rec.t, rec.gyr, rec.acc, rec.mag)
    path = tmp_path / "x.mcap"
    mcap.write_mcap(path, rec, est)
    msgs = first_messages(path)
    paths = [
        p["value"] for pid, cfg in panels.items() if pid.startswith("Plot") for p in cfg["paths"]
    ]
    assert {p.split(".")[0] for p in paths} == {"/imu/data", "/imu/bias"}
    for value in paths:
        topic, *fields = value.split(".")
        obj = msgs[topic]
        for name in fields:
            if name.startswith("@"):
                break
            obj = getattr(obj, name)
        if "@rpy" in value:  # a quaternion
            assert {"x", "y", "z", "w"} <= set(dir(obj)), value
        else:
            assert isinstance(obj, float) and np.isfinite(obj), value
    # The frames the 3D panel lists are the ones /tf puts under the world.
    tf = msgs["/tf"].transforms[0]
    frames = {k.split(":", 1)[1] for k in panels["3D!orient"]["transforms"]}
    assert {tf.header.frame_id, tf.child_frame_id} <= frames
    assert panels["3D!orient"]["layers"]["grid"]["frameId"] == tf.header.frame_id
