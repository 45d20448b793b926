"""Replay of many logs: in parallel processes here, or on an existing Dask cluster.

Each log is one task, `replay_one(path, options)`, which reads, checks, estimates, writes and
returns a plain-data summary. The filter is deterministic, so the results do not depend on where
a task ran: processes, a Dask cluster and a plain loop give identical numbers.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from replay import formats

OUTPUT_MARK = ".estimate"  # many-log outputs are named LOG.estimate.csv / .mcap


@dataclass(frozen=True)
class ReplayOptions:
    """What `orient replay` was asked to do, as plain data (it crosses process boundaries)."""

    offline: bool = False
    use_mag: bool = True
    format: str | None = None
    topic: str | None = None
    mag_topic: str | None = None
    can_layout: str | None = None  # j1939, mm710 or a .dbc file
    can_signals: str | None = None  # for a .dbc: gyr.x=MSG.SIG,...
    calibration: str | None = None  # a calibration TOML to apply before estimating
    sensor_id: str | None = None  # refuse a calibration made for another sensor...
    force_calibration: bool = False  # ...unless forced
    filter_params: tuple = ()  # (name, value) pairs for OrientationFilter
    output: str | None = None  # a file for one log; a folder for many
    output_suffix: str = ".csv"
    plot: str | None = None  # a PNG for one log; a folder for many
    layout: str | None = None  # a declared CSV layout: a built-in, a .toml or key=value; ...
    instance: int | None = None  # ulog / ardupilot: which IMU instance
    mag_instance: int | None = None  # ulog / ardupilot: which magnetometer instance
    frame_id: str = "imu_link"  # MCAP outputs: the sensor's frame in every header
    world: str = "enu"  # MCAP outputs: orientations in "enu" or "ned"
    tf: bool = True  # MCAP outputs: /tf, the estimate as a transform


def expand(inputs: list[str]) -> list[str]:
    """Logs named by the arguments: files, globs, bag or EuRoC folders, and folders of logs."""
    import glob

    found: list[str] = []
    for item in inputs:
        matches = sorted(glob.glob(item)) if any(c in item for c in "*?[") else [item]
        # A folder of logs may hold an earlier run's outputs: those are not logs to replay.
        matches = [
            m for m in matches if not Path(m).name.endswith(OUTPUT_MARK + Path(m).suffix)
        ] or matches
        if not matches:
            raise FileNotFoundError(f"{item}: no file matches")
        for m in matches:
            p = Path(m)
            if p.is_dir() and not _is_single_log(p):
                found.extend(
                    str(c) for c in sorted(p.iterdir())
                    if (c.suffix.lower() in formats.SUFFIXES and not c.stem.endswith(OUTPUT_MARK))
                    or (c.is_dir() and _is_single_log(c))
                )  # fmt: skip
            else:
                found.append(m)
    return found


def _is_single_log(p: Path) -> bool:
    try:
        formats.detect(p)
        return True
    except ValueError:
        return False


def _reader_args(options: ReplayOptions) -> dict:
    """What `runner.replay_log` passes the format's reader, from the options."""
    from replay.formats.can_log import layout_from_spec

    can_layout = None
    if options.can_layout or options.can_signals:
        can_layout = layout_from_spec(options.can_layout, options.can_signals)
    return {
        "format": options.format,
        "topic": options.topic,
        "mag_topic": options.mag_topic,
        "can_layout": can_layout,
        "reader_options": {
            k: getattr(options, k)
            for k in ("layout", "instance", "mag_instance")
            if getattr(options, k) is not None
        },
    }


def starts_with_mag(path: str, options: ReplayOptions, samples: int = 4096) -> bool:
    """Whether the log's first `samples` have a magnetometer, read as the replay will read them
    (a first run compiles the hard-iron estimate's kernel only then). A log the reader refuses
    raises its error here, before any compile; its warnings are left to the replay."""
    import warnings

    args = _reader_args(options)
    reader = args.pop("reader_options")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chunks = formats.iter_read(path, samples=samples, **args, **reader)
        try:
            first = next(iter(chunks), None)
        finally:
            close = getattr(chunks, "close", None)
            if close is not None:
                close()
    return first is not None and first.mag is not None


def replay_one(
    path: str,
    options: ReplayOptions,
    output: str | None = None,
    plot: str | None = None,
    progress: bool = False,
    threads: bool = True,
):
    """Replay one log (streaming, see `runner.replay_log`); returns (summary dict, LogReplay).
    `progress`: a bar on a terminal (a single log; many logs have their own bar); `threads`:
    read ahead and write behind in threads (`runner.replay_log`)."""
    from replay import runner

    calibrate = None
    if options.calibration:
        calibrate = runner.calibration_from(
            options.calibration,
            options.sensor_id,
            options.force_calibration,
            dict(options.filter_params),
        )
    replay = runner.replay_log(
        path,
        offline=options.offline,
        use_mag=options.use_mag,
        output=output,
        calibrate=calibrate,
        params=dict(options.filter_params),
        progress=progress,
        threads=threads,
        mcap_options={"frame_id": options.frame_id, "world": options.world, "tf": options.tf},
        **_reader_args(options),
    )
    if plot:
        from replay import plots

        plots.replay_plot(replay, plot, title=Path(path).name)
    summary = {
        "log": path,
        "samples": replay.samples,
        "duration_s": replay.duration_s,
        "samples_per_s": replay.samples_per_s,
        "errors_deg": replay.errors_deg,
        "final_gyro_bias_rad_s": replay.final_bias.tolist(),
        "acc_bias_prior": replay.acc_bias_prior and replay.acc_bias_prior.as_dict(),
        "skipped": replay.skipped,
        "non_finite": replay.non_finite,
        "notes": replay.notes,
        "output": output,
    }
    return summary, replay


def _task(
    path: str, options: ReplayOptions, output: str | None, plot: str | None, threads: bool = True
) -> dict:
    try:
        return replay_one(path, options, output, plot, threads=threads)[0]
    except (ValueError, OSError) as exc:
        return {"log": path, "error": str(exc)}
    except Exception as exc:  # one broken log must not take the batch down: report it
        return {"log": path, "error": f"{type(exc).__name__}: {exc}"}


def replay_many(
    paths: list[str], options: ReplayOptions, jobs: int | None = None, dask: str | None = None
) -> list[dict]:
    """Summaries of every log, in the order given; a failing log is reported, not fatal."""
    out_dir = Path(options.output) if options.output else None
    plot_dir = Path(options.plot) if options.plot else None
    for d in (out_dir, plot_dir):
        if d is not None:
            d.mkdir(parents=True, exist_ok=True)
    names = _unique_stems(paths)
    args = [
        (
            p,
            options,
            str(out_dir / f"{names[p]}{OUTPUT_MARK}{options.output_suffix}") if out_dir else None,
            str(plot_dir / f"{names[p]}.png") if plot_dir else None,
        )
        for p in paths
    ]
    results: dict[str, dict] = {}
    columns = (TextColumn("[bold]replay"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, transient=True) as bar:
        task = bar.add_task("logs", total=len(paths))
        if dask:
            from distributed import Client
            from distributed import as_completed as dask_completed

            with Client(dask) as client:
                futures = [client.submit(_task, *a, pure=False) for a in args]
                for fut in dask_completed(futures):
                    r = fut.result()
                    results[r["log"]] = r
                    bar.advance(task)
        else:
            # here, not at the top: one log's replay (most runs) needs no multiprocessing
            from concurrent.futures import ProcessPoolExecutor, as_completed

            cores = os.cpu_count() or 1
            # One worker more than cores: a worker is single-threaded (below), so one a core
            # leaves a core idle whenever a worker waits (its file, its next log, the tail of
            # the batch) and, on a shared machine, gets a smaller share of the cores than one
            # long log's replay with its reader, checker and writer threads.
            jobs = jobs or min(len(paths), cores + 1)
            # one process a core already keeps every core busy: threads in each would only
            # take turns with the other processes (and cost a hand-over per chunk)
            threads = jobs < cores
            _warm_before_fork(options, paths)
            with ProcessPoolExecutor(max_workers=jobs, initializer=_keep_freed_memory) as pool:
                # the largest logs first, so that the last to finish is a short one
                futures = [pool.submit(_task, *a, threads) for a in _largest_first(args)]
                for fut in as_completed(futures):
                    r = fut.result()
                    results[r["log"]] = r
                    bar.advance(task)
    return [results[p] for p in paths]


def _largest_first(args: list[tuple]) -> list[tuple]:
    """The tasks `args` ((path, ...) each) by the size of their log on disk, largest first (a
    folder's files summed; a log that cannot be read counts as empty, its task reports it).
    Handed out in this order, the workers finish together: a long log left for last would keep
    one worker busy while the others have nothing left."""

    def size(path: str) -> int:
        try:
            p = Path(path)
            if p.is_dir():
                return sum(c.stat().st_size for c in p.iterdir() if c.is_file())
            return p.stat().st_size
        except OSError:
            return 0

    sizes = {a[0]: size(a[0]) for a in args}
    return sorted(args, key=lambda a: -sizes[a[0]])  # stable: equal sizes keep their order


def _warm_before_fork(options: ReplayOptions, paths: list[str]) -> None:
    """Do here, once, before the workers are forked from this process, what every worker would
    otherwise do on its first log: import the formats (the registry imports every format's module
    on first use, and the readers their libraries) and load the compiled kernels of the reader,
    the checks, the filter and the writer (~0.3-0.4 s of a core per worker otherwise). A replay
    of a two-second synthetic log, written in the batch's output format, in a scratch folder."""
    import multiprocessing

    if multiprocessing.get_context().get_start_method() != "fork":  # the pool's context
        return  # spawned workers import afresh: nothing loaded here would reach them
    import tempfile

    import numpy as np

    from estimator import rotation
    from replay import runner
    from replay.recording import Recording

    runner.warm_up(dict(options.filter_params))
    rotation.to_matrix(rotation.exp(np.zeros((1, 3))))
    try:
        formats.detect(paths[0])  # imports every format's module, and finds the first log's
    except (ValueError, OSError, IndexError):
        pass  # that log's task will say what is wrong with it
    n = 400
    t = np.arange(n) / 200.0
    still = np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)), np.tile([20.0, 0.0, -40.0], (n, 1))
    rec = Recording(t=t, gyr=still[0], acc=still[1], mag=still[2], rate_hz=200.0)
    with tempfile.TemporaryDirectory(prefix="orient-warm-") as tmp:
        log = os.path.join(tmp, f"warm{options.output_suffix}")
        try:
            formats.write(log, rec)
            runner.replay_log(
                log, output=log + options.output_suffix, progress=False, threads=False
            )
        except (ValueError, OSError):
            pass  # a warm-up only: the logs' own replays report any problem


def _keep_freed_memory() -> None:
    """In a worker (glibc only): keep the memory a log's replay freed for the next log's arrays.
    By default glibc gives arrays over its adaptive threshold their own mmap and trims the free
    top of the heap, so each log's chunk, estimates and output text (~20 MB a one-minute log)
    came back from the kernel a page fault per 4 kB: ~5,000 faults a log, 3-4x the long log's
    faults per sample and ~10% of a batch's CPU (mostly system time), where one long log reuses
    the same memory chunk after chunk."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc: its allocator has its own policy
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    mallopt(m_mmap_threshold, 32 << 20)  # arrays up to 32 MB from the heap, not fresh mmaps
    mallopt(m_trim_threshold, 512 << 20)  # and up to 512 MB of free heap kept, not trimmed


def _unique_stems(paths: list[str]) -> dict[str, str]:
    stems: dict[str, str] = {}
    seen: dict[str, int] = {}
    for p in paths:
        stem = Path(p).stem
        n = seen.get(stem, 0)
        seen[stem] = n + 1
        stems[p] = stem if n == 0 else f"{stem}-{n}"
    return stems


def print_table(summaries: list[dict], console: Console | None = None) -> None:
    """One row per log: samples, speed, errors against truth where known, or the error."""
    console = console or Console()
    table = Table(title=f"replay of {len(summaries)} logs")
    for col in ("log", "samples", "M samples/s", "total °", "heading °", "incl. °", "note"):
        table.add_column(col, justify="left" if col in ("log", "note") else "right")
    for s in summaries:
        if "error" in s:
            table.add_row(Path(s["log"]).name, "", "", "", "", "", "[red]failed, see below[/red]")
            continue
        e = s["errors_deg"] or {}
        table.add_row(
            Path(s["log"]).name,
            f"{s['samples']:,}",
            f"{s['samples_per_s'] / 1e6:.2f}",
            *(f"{e[k]:.3f}" if k in e else "-" for k in ("total", "heading", "inclination")),
            "; ".join(s["notes"])[:60],
        )
    console.print(table)
    for s in summaries:
        if "error" in s:  # in full, not squeezed into a column: it names the line to fix
            console.print(f"[red]error[/red] {s['log']}: {s['error']}", soft_wrap=True)


def write_json(path: str, summaries: list[dict], options: ReplayOptions) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"options": asdict(options), "logs": summaries}, f, indent=2)
