"""Readers and writers of recordings, one module per log format, behind one interface.

`read(path, format=None, topic=None, ...)` and `write(path, recording, estimate=None)` pick the
format from `format` or else the path: its suffix, and for shared suffixes (`.csv`) and folders a
look inside. Every format is one entry of `REGISTRY` (below) pointing at its module, which is
imported only when the format is used, so `orient` starts without numba, pyulog or pymavlink.

| format | paths | module |
| --- | --- | --- |
| `csv` | `*.csv` with our header (`t`/`t_ns`, `gyr_*`, `acc_*`, ...) | `csv` |
| `euroc` | EuRoC `imu0/data.csv` (header `#timestamp`), or its `mav0` / sequence folder | `euroc` |
| `mcap` | `*.mcap`: ours, a rosbag2 MCAP, or any ros2-profile MCAP with an Imu topic | `mcap` |
| `rosbag` | ROS 1 `*.bag`; ROS 2 bag folders (metadata.yaml) and their `*.db3` | `rosbag` |
| `broad` | BROAD trials `*.hdf5` / `*.h5`, with their optical ground truth | `replay.broad` |
| `can` | CAN logs `*.blf`, `*.asc`, `*.trc`, `*.log`, python-can's `*.csv`; `can_layout=` | `can_log` |
| `ulog` | PX4 ULog `*.ulg` (pyulog): sensor_combined / sensor_gyro+accel, sensor_mag, EKF2 | `ulog` |
| `ardupilot` | ArduPilot DataFlash `*.bin` (pymavlink's DFReader): IMU, MAG, ATT | `ardupilot` |
| `declared` | any CSV with a `layout=` (columns and units), or an x-io header it recognises | `declared` |

A new format is one module with an `iter_*(path, samples=..., **options)` generator of
`Recording` chunks, plus one `Format(...)` line in `REGISTRY`.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from replay.recording import Recording


@dataclass(frozen=True)
class Format:
    """One log format: where its reader lives and which paths are its own.

    `reader` is "module:function", a generator `f(path, samples=..., **options)` of Recording
    chunks. `suffixes` are the format's own; `shared` are suffixes it shares with others (`.csv`),
    which it takes only when `sniff` ("module:function" or a callable of a Path) finds it inside
    the file, as it does for folders when `folders`. `options` maps the keyword names `read`
    accepts to the reader's (e.g. `can_layout` -> `layout`).
    """

    name: str
    reader: str
    suffixes: tuple[str, ...] = ()
    shared: tuple[str, ...] = ()
    sniff: str | Callable[[Path], bool] | None = None
    options: dict[str, str] = field(default_factory=dict)
    folders: bool = False

    def iter(self, path, samples: int, options: dict) -> Iterator[Recording]:
        kwargs = {self.options[k]: v for k, v in options.items() if v is not None}
        return _resolve(self.reader)(path, samples=samples, **kwargs)

    def claims(self, path: Path) -> bool:
        sniff = _resolve(self.sniff) if isinstance(self.sniff, str) else self.sniff
        return bool(sniff(path))


def _resolve(spec: str) -> Callable:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _rosbag_storage(p: Path) -> bool:
    """A ROS 2 bag folder, or the MCAP storage file inside one (read with its metadata)."""
    return (p / "metadata.yaml").exists() if p.is_dir() else (p.parent / "metadata.yaml").exists()


_TOPIC = {"topic": "topic", "mag_topic": "mag_topic"}
_INSTANCE = {"instance": "instance", "mag_instance": "mag_instance"}

# The sniffing formats are asked in this order; a path none of them claims goes to its suffix's
# owner.
REGISTRY: tuple[Format, ...] = (
    Format("csv", "replay.formats.csv:iter_csv", (".csv",)),
    Format("euroc", "replay.formats.euroc:iter_euroc", shared=(".csv",),
           sniff="replay.formats.euroc:is_euroc", folders=True),
    Format("mcap", "replay.formats.mcap:iter_mcap", (".mcap",), options=_TOPIC),
    Format("rosbag", "replay.formats.rosbag:iter_bag", (".bag", ".db3"), (".mcap",),
           _rosbag_storage, _TOPIC, folders=True),
    Format("broad", "replay.broad:iter_broad", (".hdf5", ".h5")),
    Format("can", "replay.formats.can_log:iter_can", (".blf", ".asc", ".trc", ".log"),
           (".csv",), "replay.formats.can_log:is_can_csv", {"can_layout": "layout"}),
    Format("ulog", "replay.formats.ulog:iter_ulog", (".ulg",), options=_INSTANCE),
    Format("ardupilot", "replay.formats.ardupilot:iter_dataflash", (".bin",), options=_INSTANCE),
    Format("declared", "replay.formats.declared:iter_declared", (), (".csv", ".txt"),
           "replay.formats.declared:is_known", {"layout": "layout"}),
)  # fmt: skip
_BY_NAME = {f.name: f for f in REGISTRY}
_OPTIONS = sorted({k for f in REGISTRY for k in f.options})

FORMATS = tuple(_BY_NAME)
WRITABLE = ("csv", "mcap")
SUFFIXES = tuple(dict.fromkeys(s for f in REGISTRY for s in f.suffixes))
"""The file suffixes `read` understands (lower case, with the dot)."""


def detect(path: str | os.PathLike[str]) -> str:
    """The format name of `path`, from its suffix and, where that is not enough, its content."""
    p = Path(path)
    if p.is_dir():
        for f in REGISTRY:
            if f.folders and f.claims(p):
                return f.name
        raise ValueError(
            f"{p}: a folder that is neither a ROS 2 bag (metadata.yaml) nor EuRoC (mav0/imu0)"
        )
    suffix = p.suffix.lower()
    if suffix in (".csv", ".txt") and p.exists():
        from replay.formats.textlines import check_text_file

        # the look inside a text log reads a line: refuse a device or a binary file first
        check_text_file(p)
    for f in REGISTRY:
        if suffix in f.shared and f.claims(p):
            return f.name
    for f in REGISTRY:
        if suffix in f.suffixes:
            return f.name
    raise ValueError(
        f"{p}: unsupported recording format {suffix or '(no suffix)'!r}; supported: "
        f"{', '.join(SUFFIXES)} files, ROS 2 bag and EuRoC folders (or name one with format=)"
    )


def read(
    path: str | os.PathLike[str],
    format: str | None = None,
    topic: str | None = None,
    mag_topic: str | None = None,
    can_layout=None,
    **options,
) -> Recording:
    """Read a whole recording. `topic` / `mag_topic` choose among several Imu / MagneticField
    topics (mcap, rosbag); `can_layout` decodes CAN logs (see `can_log.layout_from_spec`);
    `layout` declares a CSV's columns and units (`declared.layout_from_spec`); `instance` /
    `mag_instance` pick a multi-instance sensor (ulog, ardupilot)."""
    name = _format_of(path, format, options)
    options.update(topic=topic, mag_topic=mag_topic, can_layout=can_layout)
    _check_options(path, name, options)
    if name == "csv":  # the careful reader: it keeps unknown columns' names in meta
        from replay.formats.csv import read_csv

        _exists(path)
        return read_csv(path)
    from replay.formats.align import concat

    return concat(iter_read(path, format=name, **options))


def iter_read(
    path: str | os.PathLike[str],
    format: str | None = None,
    topic: str | None = None,
    mag_topic: str | None = None,
    samples: int = 65536,
    can_layout=None,
    **options,
) -> Iterator[Recording]:
    """The recording in consecutive chunks of about `samples`: memory stays bounded by a few
    chunks however long the log. Times are seconds since the log's first stamp in every chunk.
    The options are `read`'s."""
    name = _format_of(path, format, options)
    _exists(path)
    options.update(topic=topic, mag_topic=mag_topic, can_layout=can_layout)
    _check_options(path, name, options)
    return _BY_NAME[name].iter(path, samples, options)


def _format_of(path, format: str | None, options: dict) -> str:
    if format:
        return _check_format(format)
    if options.get("layout") is not None:  # a declared layout says what the file is
        return "declared"
    return detect(path)


def _check_options(path, name: str, options: dict) -> None:
    """Each given option must be one the format takes: a silently ignored one is a wrong result."""
    for key, value in options.items():
        if key not in _OPTIONS:
            raise TypeError(f"unknown reader option {key}=; known: {', '.join(_OPTIONS)}")
        if value is None or key in _BY_NAME[name].options:
            continue
        takers = " and ".join(f.name for f in REGISTRY if key in f.options)
        if key == "can_layout":
            raise ValueError(f"{os.fspath(path)}: a CAN layout applies to CAN logs, not {name}")
        raise ValueError(f"{os.fspath(path)}: {key}= applies to {takers} logs, not {name}")


def _exists(path) -> None:
    if not os.path.exists(path):
        raise FileNotFoundError(f"{os.fspath(path)}: no such file or directory")


def write(
    path: str | os.PathLike[str], recording: Recording, estimate=None, format: str | None = None
) -> None:
    """Write a recording, with the estimate beside it when given (CSV columns or MCAP topics)."""
    if _writable(path, format) == "csv":
        from replay.formats.csv import write_csv, write_estimates_csv

        if estimate is None:
            write_csv(path, recording)
        else:
            write_estimates_csv(path, recording, estimate)
    else:
        from replay.formats.mcap import write_mcap

        write_mcap(path, recording, estimate)


def open_writer(path: str | os.PathLike[str], format: str | None = None, **mcap_options):
    """A writer of recordings with their estimates, chunk by chunk: `w.write(recording, estimate)`
    per chunk, then `w.close()` (or `with`). Each chunk reaches the disk before the next.
    `mcap_options` (`frame_id`, `world`, `tf`) go to an MCAP writer; a CSV has no frames."""
    try:
        if _writable(path, format) == "csv":
            from replay.formats.csv import EstimatesCsvWriter

            return EstimatesCsvWriter(path)
        from replay.formats.mcap import EstimatesMcapWriter

        return EstimatesMcapWriter(path, **mcap_options)
    except OSError as exc:
        raise unwritable(path, exc) from None


def unwritable(path, exc: OSError) -> ValueError:
    """The error for an output file that cannot be created (`-o` names a place we cannot write)."""
    return ValueError(f"{os.fspath(path)}: cannot write the output there ({exc.strerror or exc})")


def _writable(path, format: str | None) -> str:
    """The format to write `path` in (`format`, else its suffix); one of WRITABLE or ValueError."""
    name = (
        _check_format(format)
        if format
        else {".csv": "csv", ".mcap": "mcap"}.get(Path(path).suffix.lower())
    )
    if name not in WRITABLE:
        raise ValueError(
            f"{os.fspath(path)}: unsupported recording format {Path(path).suffix or '(no suffix)'!r} "
            "for writing; supported: .csv, .mcap"
        )
    return name


def _check_format(name: str) -> str:
    if name not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {name!r}")
    return name
