"""End-to-end replay cost per format: read a log, estimate, write the estimates, against the filter alone.

    python benchmarks/replay.py [--minutes 60] [--rate 1000] [--formats csv,mcap,rosbag] [--repeat 3]

The log is a 1 kHz synthetic recording (a minute of `slow-rotation`, repeated) of the given length,
written once per format outside the timing. Then, per format, in one process: reading alone
(`replay.formats.iter_read`, chunk by chunk), and `orient replay LOG -o OUT` end to end
(`runner.replay_log`: read, check, estimate, write samples and estimates in the same format, bags as
MCAP, score), against the filter alone on arrays in memory. Target: end to end <= 3x the filter.
For the breakdown, reading alone (`iter_read`, every chunk) and writing alone (those chunks and
their estimates through `open_writer`) are timed too; replay overlaps them on threads.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# `replay` package: drop the folder, and put the checkout it is in first, so the code measured is
# this checkout's (not whichever copy of the package happens to be installed).
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [os.path.dirname(_HERE)] + [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

import numpy as np
from rich.console import Console
from rich.table import Table

from estimator import OrientationFilter
from replay import formats, runner, synthetic
from replay.recording import Recording


def make_log(minutes: float, rate_hz: float) -> Recording:
    one = synthetic.generate("slow-rotation", seed=0, duration_s=60.0, rate_hz=rate_hz)
    reps = max(1, math.ceil(minutes))
    n = round(minutes * 60 * rate_hz)
    step = one.t[-1] + 1.0 / rate_hz
    t = (one.t[None, :] + step * np.arange(reps)[:, None]).reshape(-1)[:n]
    tile = lambda a: np.tile(a, (reps, 1))[:n]  # noqa: E731
    return Recording(
        t=t, gyr=tile(one.gyr), acc=tile(one.acc), mag=tile(one.mag), rate_hz=rate_hz,
        meta={"t0_ns": 1_700_000_000_000_000_000},
    )  # fmt: skip


def write_bag(path: Path, rec: Recording) -> None:
    """A ROS 2 bag (sqlite3) of the raw samples, written with rosbags from our CDR bytes."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from replay.formats import mcap, ros_cdr

    store = get_typestore(Stores.ROS2_HUMBLE)
    t_ns = mcap._t_ns(rec)
    cov = np.zeros(9)
    cov[0] = -1.0
    layout = ros_cdr.Layout.build(ros_cdr.IMU, {"frame_id": "imu_link"})
    rows = layout.encode(
        t_ns,
        {
            "orientation_covariance": cov,
            "angular_velocity": rec.gyr,
            "linear_acceleration": rec.acc,
        },
    )
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/imu/data_raw", "sensor_msgs/msg/Imu", typestore=store)
        for stamp, row in zip(t_ns.tolist(), rows, strict=True):
            w.write(conn, stamp, row.tobytes())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="log length (default 60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate Hz (default 1000)")
    parser.add_argument("--formats", default="csv,mcap,rosbag", help="comma-separated formats")
    parser.add_argument("--repeat", type=int, default=1, help="best of this many (default 1)")
    args = parser.parse_args()
    console = Console()
    rec = make_log(args.minutes, args.rate)
    n = len(rec)
    console.print(f"log: {n:,} samples ({args.minutes:g} min at {args.rate:g} Hz)")

    runner.run(rec, progress=False)  # warm: load the compiled kernel from its cache
    filter_s = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        runner.run(rec, progress=False)
        filter_s = min(filter_s, time.perf_counter() - start)

    table = Table(title=f"replay end to end, {n:,} samples")
    for col in ("format", "read s", "write s", "replay -o s", "M samples/s", "replay / filter"):
        table.add_column(col, justify="right")
    table.add_row("filter alone", "", "", f"{filter_s:.2f}", f"{n / filter_s / 1e6:.2f}", "1.00x")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.formats.split(","):
            src = Path(tmp) / {"csv": "log.csv", "mcap": "log.mcap", "rosbag": "bag"}[name]
            with console.status(f"writing the {name} log"):
                if name == "rosbag":
                    write_bag(src, rec)
                else:
                    formats.write(src, rec)
            out = Path(tmp) / ("out.csv" if name == "csv" else "out.mcap")
            # The stages alone, for the breakdown: reading (chunk by chunk), then writing the
            # chunks and their estimates (read and computed outside the timing). Each timing is
            # the best of --repeat, like the filter's.
            read_s = write_s = replay_s = float("inf")
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                count = sum(len(chunk) for chunk in formats.iter_read(src))
                read_s = min(read_s, time.perf_counter() - t0)
            chunks = list(formats.iter_read(src))
            f = OrientationFilter()
            estimates = [f.update(c.t, c.gyr, c.acc, c.mag) for c in chunks]
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                with formats.open_writer(out) as writer:
                    for chunk, est in zip(chunks, estimates, strict=True):
                        writer.write(chunk, est)
                write_s = min(write_s, time.perf_counter() - t0)
                os.remove(out)
            del chunks, estimates
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                replay = runner.replay_log(str(src), output=str(out), progress=False)
                replay_s = min(replay_s, time.perf_counter() - t0)
                os.remove(out)
            assert count == replay.samples == n
            ratio = replay_s / filter_s
            style = "green" if ratio <= 3 else "red"
            table.add_row(
                name, f"{read_s:.2f}", f"{write_s:.2f}", f"{replay_s:.2f}",
                f"{n / replay_s / 1e6:.2f}", f"[{style}]{ratio:.1f}x[/{style}]",
            )  # fmt: skip
    console.print(table)
    console.print("target: total <= 3x the filter alone, for each format")


if __name__ == "__main__":
    main()
