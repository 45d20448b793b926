"""End-to-end replay cost per format: read a log, estimate, write the estimates, against the filter alone.

    python benchmarks/replay.py [--minutes 60] [--rate 1000] [--formats csv,mcap,rosbag] [--repeat 3]
    python benchmarks/replay.py --ecosystem 2,10,60[:RUNS] [--repeat 3]
    python benchmarks/replay.py --many 100 [--repeat 3]

The log is a 1 kHz synthetic recording (a minute of `slow-rotation`, repeated) of the given length,
written once per format outside the timing. Then, per format, in one process: reading alone
(`replay.formats.iter_read`, chunk by chunk), and `orient replay LOG -o OUT` end to end
(`runner.replay_log`: read, check, estimate, write samples and estimates in the same format, bags as
MCAP, score), against the filter alone on arrays in memory, and against the floor (below).
Target (issue 16): end to end <= 1.5x the floor on the 60-minute log, for every format.
For the breakdown, reading alone (`iter_read`, every chunk) and writing alone (those chunks and
their estimates through `open_writer`) are timed too; replay overlaps them on threads.

The floor is what the libraries alone take for the steps no replay can skip, on the same files, with
no Python per message: csv, pyarrow's parse of the input; mcap, zstd decompressing the input's
chunks and compressing the output's (at the replay's level); the bag, sqlite fetching the rows and
zstd compressing the output; for all, writing the output's bytes to a file. (Formatting the CSV's
estimate cells is left out: no library formats them faster than ours, so it has no floor.) Those CPU-seconds and the filter's, spread perfectly over every core
(but a single-threaded library call on one), are the least time a replay of that format can take.

With `--stages`, a second table gives CPU-seconds (every thread's, `time.process_time`) per
stage, each run alone in one thread: reading, the checks, the filter, writing (formatting or
encoding, compressing, the file), then `replay -o` (threads) and the floor's library calls, on
one thread; their ratio moves less with the machine's load than the wall-clock one.

With `--ecosystem`, `orient replay LOG -o OUT` runs against what a user would write instead, each
as a whole process (`_ecosystem.py`: pandas/pyarrow + VQF + `to_csv` on CSV; rosbags' AnyReader +
VQF + mcap-ros2-support's writer on a ROS 2 bag; mcap's reader + VQF + that writer on MCAP).
Targets: ours >= 3x faster than the pandas pipeline and >= 5x than the rosbags one, at every length.
Each length runs `--repeat` times (at least 3), but a log of 30 minutes or more once (an hour's
rosbags pipeline takes minutes), unless given as MINUTES:RUNS; a progress bar says which run.
"""

from __future__ import annotations

import argparse
import contextlib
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

from benchmarks import _markdown
from benchmarks.startup import compile_bytecode
from estimator import OrientationFilter
from replay import formats, runner, synthetic
from replay.recording import Recording

FLOOR_TARGET = 1.5  # replay / floor, on the 60-minute log (issue 16)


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


def mcap_chunks(path: Path):
    """The Chunk records of an MCAP file, compressed as they are in it."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        return [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]


def decompress_s(chunks, clock=time.perf_counter) -> float:
    """zstd's time to decompress `chunks`, in this thread (`clock`: time.process_time for CPU s)."""
    import zstandard

    start = clock()
    for c in chunks:
        zstandard.ZstdDecompressor().decompress(c.data, max_output_size=c.uncompressed_size)
    return clock() - start


def compress_s(chunks, clock=time.perf_counter) -> float:
    """zstd's time to compress the records of `chunks` again at the replay's level, in this thread."""
    import zstandard

    from replay.formats.mcap import ESTIMATES_LEVEL

    records = [
        zstandard.ZstdDecompressor().decompress(c.data, max_output_size=c.uncompressed_size)
        for c in chunks
    ]
    start = clock()
    for r in records:
        zstandard.ZstdCompressor(level=ESTIMATES_LEVEL).compress(r)
    return clock() - start


def sqlite_s(bag: Path, clock=time.perf_counter) -> float:
    """sqlite's time to fetch the bag's rows in stamp order (what any reader of it must do)."""
    import sqlite3

    db = sqlite3.connect(next(bag.glob("*.db3")).absolute().as_uri() + "?mode=ro", uri=True)
    try:
        start = clock()
        rows = db.execute("SELECT data FROM messages ORDER BY timestamp")
        while rows.fetchmany(4096):
            pass
        return clock() - start
    finally:
        db.close()


def pyarrow_s(path: Path) -> tuple[float, float]:
    """pyarrow's parse of the CSV: (wall s with its threads, CPU s on one thread)."""
    import pyarrow.csv as pacsv

    start = time.perf_counter()
    pacsv.read_csv(path)
    wall = time.perf_counter() - start
    start = time.perf_counter()
    pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=False))
    return wall, time.perf_counter() - start


def file_write_s(out: Path, clock=time.perf_counter) -> float:
    """The time to write the bytes of `out`, already in memory, to a new file beside it."""
    data = out.read_bytes()
    copy = out.with_suffix(".floor")
    start = clock()
    copy.write_bytes(data)
    elapsed = clock() - start
    copy.unlink()
    return elapsed


def floor_s(name: str, src: Path, out: Path, filter_s: float, repeat: int) -> float:
    """The least time a replay of `src` into `out` can take (see the module's docstring)."""
    cores = os.cpu_count() or 1
    best = float("inf")
    for _ in range(repeat):
        if name == "csv":
            wall, cpu = pyarrow_s(src)
            single, total = min(wall, cpu), cpu
        else:
            first = decompress_s(mcap_chunks(src)) if name == "mcap" else sqlite_s(src)
            single, total = first, first + compress_s(mcap_chunks(out))
        total += file_write_s(out)
        best = min(best, max(single, filter_s, (total + filter_s) / cores))
    return best


def _cpu(job) -> float:
    """CPU-seconds (every thread of this process) that `job()` takes."""
    start = time.process_time()
    job()
    return time.process_time() - start


def floor_cpu(name: str, src: Path, out: Path, filter_cpu: float) -> float:
    """The floor's steps (see `floor_s`) in CPU-seconds, each on one thread, and the filter's."""
    import pyarrow.csv as pacsv

    cpu = time.process_time
    if name == "csv":
        options = pacsv.ReadOptions(use_threads=False)
        first, second = _cpu(lambda: pacsv.read_csv(src, read_options=options)), 0.0
    else:
        first = decompress_s(mcap_chunks(src), cpu) if name == "mcap" else sqlite_s(src, cpu)
        second = compress_s(mcap_chunks(out), cpu)
    return first + second + file_write_s(out, cpu) + filter_cpu


def stage_cpu(src: Path, out: Path, repeat: int) -> dict[str, float]:
    """CPU-seconds of each stage of a replay of `src` alone (best of `repeat`): read, checks,
    filter, write (into `out`); then `replay -o` with its threads, and its wall-clock seconds."""
    from replay import checks

    best: dict[str, float] = {}
    for _ in range(repeat):
        took = {}
        start = time.process_time()
        chunks = list(formats.iter_read(src, samples=runner.CHUNK))
        took["read"] = time.process_time() - start
        start = time.process_time()
        first, previous = 0, None
        for c in chunks:
            checks.check(c, str(src), first_sample=first, previous_t=previous)
            first, previous = first + len(c), c.t[-1]
        took["checks"] = time.process_time() - start
        f = OrientationFilter()
        start = time.process_time()
        estimates = [f.update(c.t, c.gyr, c.acc, c.mag) for c in chunks]
        took["filter"] = time.process_time() - start
        start = time.process_time()
        with formats.open_writer(out) as writer:
            for chunk, est in zip(chunks, estimates, strict=True):
                writer.write(chunk, est)
        took["write"] = time.process_time() - start
        del chunks, estimates
        start, wall = time.process_time(), time.perf_counter()
        runner.replay_log(str(src), output=str(out), progress=False)
        took["replay"] = time.process_time() - start
        took["replay wall"] = time.perf_counter() - wall
        best = {k: min(best.get(k, float("inf")), v) for k, v in took.items()}
    return best


def stages_table(rows: list[tuple[str, dict[str, float], float]], n: int) -> Table:
    """The `--stages` table from (format, `stage_cpu`'s figures, `floor_cpu`) rows."""
    table = Table(title=f"CPU-seconds per stage, each alone, {n:,} samples")
    columns = ("format", "read", "checks", "filter", "write", "stages", "replay -o CPU",
               "replay -o wall s", "floor CPU", "replay / floor (CPU)")  # fmt: skip
    for col in columns:
        table.add_column(col, justify="right")
    for name, cpu, floor in rows:
        summed = sum(cpu[k] for k in ("read", "checks", "filter", "write"))
        table.add_row(
            name, *(f"{cpu[k]:.2f}" for k in ("read", "checks", "filter", "write")),
            f"{summed:.2f}", f"{cpu['replay']:.2f}", f"{cpu['replay wall']:.2f}", f"{floor:.2f}",
            f"{cpu['replay'] / floor:.1f}x",
        )  # fmt: skip
    return table


class _WithoutIndexes:
    """The MCAP writer as it was before its files were complete: no Message Index records after
    the chunks and no data section CRC (everything else the same), to measure what those cost."""

    def __enter__(self):
        from replay.formats.mcap_bulk import BulkWriter

        self._saved = BulkWriter._message_indexes, BulkWriter._write
        BulkWriter._message_indexes = lambda w: w._pending_index.clear() or []

        def plain_write(w, data):  # the bytes and the offset, no CRC
            w._file.write(data)
            w._offset += memoryview(data).nbytes

        BulkWriter._write = plain_write
        return self

    def __exit__(self, *exc):
        from replay.formats.mcap_bulk import BulkWriter

        BulkWriter._message_indexes, BulkWriter._write = self._saved


def index_cost(src: Path, out: Path, repeat: int) -> dict[str, tuple[float, float]]:
    """Writing the estimates MCAP of `src` (its chunks and their estimates, as `replay -o` does),
    and `replay -o` end to end, each with the complete writer and without Message Indexes and
    data CRC, taken in turns: {"write" | "replay": (best s complete, best s without)}."""
    chunks = list(formats.iter_read(src))
    f = OrientationFilter()
    estimates = [f.update(c.t, c.gyr, c.acc, c.mag) for c in chunks]

    def write():
        with formats.open_writer(out) as writer:
            for chunk, est in zip(chunks, estimates, strict=True):
                writer.write(chunk, est)

    def replay():
        runner.replay_log(str(src), output=str(out), progress=False)

    best = {}
    for name, job in (("write", write), ("replay", replay)):
        times = {True: float("inf"), False: float("inf")}
        for _ in range(repeat):
            for complete in (True, False):
                with contextlib.nullcontext() if complete else _WithoutIndexes():
                    t0 = time.perf_counter()
                    job()
                    times[complete] = min(times[complete], time.perf_counter() - t0)
                os.remove(out)
        best[name] = (times[True], times[False])
    return best


def _process_s(cmd: list[str]) -> float:
    """Wall seconds of `cmd` as a whole process (imports included); it must succeed."""
    import subprocess

    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - start


LONG_MINUTES = 30.0  # a log this long or longer is run once unless its runs are given


def ecosystem_lengths(text: str, repeat: int) -> list[tuple[float, int]]:
    """`--ecosystem`'s "2,10,60" or "2,10:5,60:1" as (minutes, runs) pairs: a length alone gets
    `repeat` runs, or one from `LONG_MINUTES` on (the ecosystem's pipelines take minutes there)."""
    lengths = []
    for item in text.split(","):
        minutes, _, runs = item.strip().partition(":")
        try:
            m = float(minutes)
            n = int(runs) if runs else (1 if m >= LONG_MINUTES else repeat)
        except ValueError:
            raise ValueError(f"--ecosystem: {item!r} is not MINUTES or MINUTES:RUNS") from None
        if not (m > 0 and n >= 1):
            raise ValueError(f"--ecosystem: {item!r} needs minutes > 0 and runs >= 1")
        lengths.append((m, n))
    return lengths


def _size(path: Path) -> int:
    """Bytes in a file or a folder (a bag)."""
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size if path.exists() else 0


def ecosystem(
    lengths: list[tuple[float, int]],
    rate_hz: float,
    console,
    wanted=("csv", "rosbag", "mcap"),
) -> Table:
    """`orient replay LOG -o OUT` against what a user would write instead (`_ecosystem.py`), both
    as whole processes, in turn (A B A B ...: a busy machine slows both alike); medians of the
    runs given per length. Each format's log and outputs are deleted once its row is measured
    (an hour's bag and its outputs take a few GB); the most they took at once is printed."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    pairs = (("csv", "pandas", "log.csv", "out.csv"), ("rosbag", "rosbags", "bag", "out.mcap"),
             ("mcap", "mcap", "log.mcap", "out.mcap"))  # fmt: skip
    pairs = [p for p in pairs if p[0] in wanted]
    targets = {"pandas": 3.0, "rosbags": 5.0, "mcap": None}
    eco = [sys.executable, os.path.join(_HERE, "_ecosystem.py")]
    compile_bytecode()
    orient = [sys.executable, "-m", "service.cli", "replay"]
    table = Table(title="orient replay against the ecosystem's pipeline (whole processes, medians)")
    for col in ("log", "format", "runs", "ours s", "pipeline", "theirs s", "theirs / ours",
                "target"):  # fmt: skip
        table.add_column(col, justify="right")
    steps = sum(len(pairs) * (1 + 2 * runs) for _, runs in lengths)
    most = 0
    with Progress(
        TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(), console=console, transient=True,
    ) as progress:  # fmt: skip
        task = progress.add_task("ecosystem", total=steps)
        for minutes, runs in lengths:
            rec = make_log(minutes, rate_hz)
            for fmt, name, src_name, out_name in pairs:
                with tempfile.TemporaryDirectory() as tmp:
                    src, out = Path(tmp) / src_name, Path(tmp) / out_name
                    theirs_out = out.with_name("theirs" + out.suffix)
                    progress.update(task, description=f"{minutes:g} min {fmt}: writing the log")
                    write_bag(src, rec) if fmt == "rosbag" else formats.write(src, rec)
                    progress.advance(task)
                    ours, theirs = [], []
                    for k in range(runs):
                        progress.update(task, description=f"{minutes:g} min {fmt}: orient replay, "
                                        f"run {k + 1} of {runs}")  # fmt: skip
                        ours.append(_process_s([*orient, str(src), "-o", str(out)]))
                        progress.advance(task)
                        progress.update(task, description=f"{minutes:g} min {fmt}: {name}, run "
                                        f"{k + 1} of {runs}")  # fmt: skip
                        theirs.append(_process_s([*eco, name, str(src), str(theirs_out)]))
                        progress.advance(task)
                    used = _size(src) + _size(out) + _size(theirs_out)
                    most = max(most, used)
                    console.print(f"{minutes:g} min {fmt}: log and outputs {used / 1e9:.2f} GB "
                                  "on disk, deleted")  # fmt: skip
                ratio = float(np.median(np.array(theirs) / np.array(ours)))
                goal = targets[name]
                style = "green" if goal is None or ratio >= goal else "red"
                table.add_row(
                    f"{minutes:g} min", fmt, f"{runs}", f"{np.median(ours):.2f}", name,
                    f"{np.median(theirs):.2f}", f"[{style}]{ratio:.1f}x[/{style}]",
                    "-" if goal is None else f">= {goal:g}x",
                )  # fmt: skip
            del rec
    console.print(table)
    console.print(f"disk: at most {most / 1e9:.2f} GB at once (one format's log and outputs)")
    return table


def _process_wall_cpu(cmd: list[str]) -> tuple[float, float]:
    """(wall s, CPU s: user + system of the process and its children) of `cmd`; it must succeed."""
    import subprocess

    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)  # the usage of its whole tree (workers included)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return wall, usage.ru_utime + usage.ru_stime


def many_logs(count: int, rate_hz: float, repeat: int, console, fmt: str = "csv") -> Table:
    """`orient replay DIR -o OUTDIR` over `count` one-minute logs against `orient replay LOG -o OUT`
    on one log of `count` minutes (the same samples), both as whole processes, in turn; medians.
    Target (issue 16): the many short logs no slower per sample than the one long log.

    Both runs may use every core: the folder's with one worker process more than cores (each on
    one thread), the long log's with its reader, checks and writer threads. The target is on wall
    time (what a user waits for). CPU time (user + system, workers included) is shown beside it:
    on a loaded machine the wall ratio also measures how much of the cores the scheduler gives
    each (a process with more runnable threads gets more), the CPU ratio only the work done."""
    orient = [sys.executable, "-m", "service.cli", "replay"]
    compile_bytecode()
    one = make_log(1.0, rate_hz)
    long = make_log(float(count), rate_hz)
    suffix = {"csv": ".csv", "mcap": ".mcap"}[fmt]
    table = Table(title=f"{count} one-minute logs against one {count}-minute log ({fmt}, medians)")
    for col in ("logs", "samples", "wall s", "µs / sample", "per sample vs the long log",
                "target", "CPU s", "CPU vs the long log"):  # fmt: skip
        table.add_column(col, justify="right")
    with tempfile.TemporaryDirectory() as tmp:
        logs, outs = Path(tmp) / "logs", Path(tmp) / "outs"
        logs.mkdir()
        with console.status(f"writing {count} one-minute logs and one {count}-minute log"):
            formats.write(logs / f"log000{suffix}", one)
            for i in range(1, count):  # the same minute under other names: the cost is the same
                os.link(logs / f"log000{suffix}", logs / f"log{i:03d}{suffix}")
            formats.write(Path(tmp) / f"long{suffix}", long)
        short, long_ = [], []
        for k in range(repeat):
            with console.status(f"run {k + 1} of {repeat}: {count} short logs, then the long one"):
                short.append(_process_wall_cpu([*orient, str(logs), "-o", str(outs)]))
                long_.append(_process_wall_cpu([*orient, str(Path(tmp) / f"long{suffix}"), "-o",
                                                str(Path(tmp) / f"out{suffix}")]))  # fmt: skip
        n = len(long)
        (short_s, short_cpu), (long_s, long_cpu) = np.array(short).T, np.array(long_).T
        ratio = float(np.median(short_s / long_s))
        cpu_ratio = float(np.median(short_cpu / long_cpu))
        style = "green" if ratio <= 1.0 else "red"
        table.add_row(f"{count} x 1 min", f"{len(one) * count:,}", f"{np.median(short_s):.2f}",
                      f"{np.median(short_s) / (len(one) * count) * 1e6:.2f}",
                      f"[{style}]{ratio:.2f}x[/{style}]", "<= 1x",
                      f"{np.median(short_cpu):.2f}", f"{cpu_ratio:.2f}x")  # fmt: skip
        table.add_row(f"1 x {count} min", f"{n:,}", f"{np.median(long_s):.2f}",
                      f"{np.median(long_s) / n * 1e6:.2f}", "1.00x", "",
                      f"{np.median(long_cpu):.2f}", "1.00x")  # fmt: skip
    console.print(table)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="log length (default 60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate Hz (default 1000)")
    parser.add_argument("--formats", default="csv,mcap,rosbag", help="comma-separated formats")
    parser.add_argument("--repeat", type=int, default=1, help="best of this many (default 1)")
    parser.add_argument(
        "--index-cost", action="store_true",
        help="also time writing the estimates MCAP with and without its Message Index records",
    )  # fmt: skip
    parser.add_argument(
        "--stages", action="store_true",
        help="also CPU-seconds per stage (read, checks, filter, write) and of the floor's calls",
    )  # fmt: skip
    parser.add_argument(
        "--ecosystem",
        metavar="MINUTES[:RUNS],...",
        help="instead: orient replay against the ecosystem's pipelines on logs of these lengths "
        f"(runs: --repeat, at least 3, or 1 from {LONG_MINUTES:g} minutes on)",
    )
    parser.add_argument(
        "--many", type=int, metavar="N",
        help="instead: N one-minute logs in a folder against one N-minute log (csv)",
    )  # fmt: skip
    _markdown.add_option(parser)
    args = parser.parse_args()
    console = Console(width=max(Console().width, 120))
    if args.many is not None:
        if args.many < 1:
            parser.error(f"--many must be a number of logs >= 1, got {args.many}")
        table = many_logs(args.many, args.rate, max(args.repeat, 3), console)
        _markdown.write(args.markdown, [table])
        return
    if args.ecosystem:
        try:
            lengths = ecosystem_lengths(args.ecosystem, max(args.repeat, 3))
        except ValueError as exc:
            parser.error(str(exc))
        table = ecosystem(lengths, args.rate, console, args.formats.split(","))
        _markdown.write(args.markdown, [table])
        return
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
    columns = ("format", "read s", "write s", "replay -o s", "M samples/s", "replay / filter",
               "floor s", "floor / filter", "replay / floor")  # fmt: skip
    for col in columns:
        table.add_column(col, justify="right")
    table.add_row("filter alone", "", "", f"{filter_s:.2f}", f"{n / filter_s / 1e6:.2f}", "1.00x")
    stage_rows = []
    filter_cpu = min(_cpu(lambda: runner.run(rec, progress=False)) for _ in range(3))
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
            with console.status(f"the libraries' floor for {name}"):
                floor = floor_s(name, src, out, filter_s, args.repeat)
            if args.stages:
                with console.status(f"CPU-seconds per stage for {name}"):
                    cpu = stage_cpu(src, out, args.repeat)
                    least = min(floor_cpu(name, src, out, filter_cpu) for _ in range(args.repeat))
                    stage_rows.append((name, cpu, least))
            os.remove(out)
            if name == "mcap" and args.index_cost:
                with console.status("the MCAP writer with and without message indexes"):
                    cost = index_cost(src, out, max(3, args.repeat))
            assert count == replay.samples == n
            over_floor = replay_s / floor
            style = "green" if over_floor <= FLOOR_TARGET else "red"
            table.add_row(
                name, f"{read_s:.2f}", f"{write_s:.2f}", f"{replay_s:.2f}",
                f"{n / replay_s / 1e6:.2f}", f"{replay_s / filter_s:.1f}x",
                f"{floor:.2f}", f"{floor / filter_s:.1f}x", f"[{style}]{over_floor:.1f}x[/{style}]",
            )  # fmt: skip
    console.print(table)
    stages = stages_table(stage_rows, n) if args.stages else None
    if stages is not None:
        console.print(stages)
    if args.index_cost and "mcap" in args.formats.split(","):
        for what, (indexed_s, plain_s) in cost.items():
            console.print(
                f"MCAP {what}: {indexed_s:.2f} s with Message Index records and the data CRC, "
                f"{plain_s:.2f} s without (as before): {indexed_s / plain_s:.3f}x"
            )
    console.print(
        target
        := f"target (issue 16, on the 60-minute log): replay <= {FLOOR_TARGET:g}x the floor, "
        "for each format (it replaced <= 3x the filter alone, which the floor itself exceeds)"
    )
    console.print(
        f"floor: the libraries' own time for the steps no replay can skip (pyarrow's parse; zstd; "
        f"sqlite's fetch; writing the output's bytes) and the filter, spread over "
        f"{os.cpu_count()} cores"
    )
    items = [f"log: {n:,} samples ({args.minutes:g} min)", table, target]
    _markdown.write(args.markdown, items + ([stages] if stages is not None else []))


if __name__ == "__main__":
    main()
