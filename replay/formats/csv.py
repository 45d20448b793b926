"""Recordings as CSV: one header row, then one sample per row.

The layout is a contract (other tools write and read it):

| columns | unit | |
| --- | --- | --- |
| `t` or `t_ns` | seconds (float) or nanoseconds (int64) | required, one of them (or both) |
| `gyr_x,gyr_y,gyr_z` | rad/s, body frame | required |
| `acc_x,acc_y,acc_z` | m/s², specific force | required |
| `mag_x,mag_y,mag_z` | any consistent unit (µT from our generator) | optional |
| `q_w,q_x,q_y,q_z` | true orientation, body to ENU world | optional truth |
| `bias_x,bias_y,bias_z` | rad/s, true gyro bias | optional truth |
| `movement` | 0 or 1: the samples a metric scores | optional |

Column order does not matter and unknown columns are ignored (their names are kept in
`meta["ignored_columns"]`). Floats are written so they read back bit for bit (`numtext`); an
empty cell in an optional float column reads as NaN. `t_ns` is parsed as int64 directly, never
through float64: the exact stamps are kept in `meta["t_ns"]` and `Recording.t` is seconds since the
first stamp (`meta["t0_ns"]`), since float64 seconds cannot hold nanoseconds since 1970.
"""

from __future__ import annotations

import csv
import os
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from replay.formats import Format, numtext
from replay.formats.textlines import check_text_file
from replay.recording import Recording

__all__ = [
    "EstimatesCsvWriter",
    "RowText",
    "iter_csv",
    "read_csv",
    "write_csv",
    "write_estimates_csv",
]

_GYR = ("gyr_x", "gyr_y", "gyr_z")
_ACC = ("acc_x", "acc_y", "acc_z")
_OPTIONAL = {  # Recording attribute -> its columns
    "mag": ("mag_x", "mag_y", "mag_z"),
    "quat": ("q_w", "q_x", "q_y", "q_z"),
    "gyro_bias": ("bias_x", "bias_y", "bias_z"),
}
_MOVEMENT = "movement"
_BOOL = {"0": False, "1": True, "false": False, "true": True}
_CHUNK_ROWS = 65536
# Threads formatting a chunk's rows (the compiled formatter runs without the GIL).
WORKERS = 2
_NP_TYPES = {"float": np.float64, "int": np.int64, "bool": np.int8}


def _numpy(column, dtype) -> np.ndarray:
    """A pyarrow column of fixed-width numbers as a NumPy array, nulls as NaN (floats only have
    them here), read from its buffers: pyarrow's `to_numpy` imports pandas when it is installed,
    seconds once per process, which a replay of a short log would mostly spend on that."""
    arr = column.combine_chunks()
    n = len(arr)
    if n == 0:
        return np.empty(0, dtype)
    validity, data = arr.buffers()[:2]
    width = np.dtype(dtype).itemsize
    values = np.frombuffer(data, dtype=dtype, count=n, offset=arr.offset * width).copy()
    if arr.null_count:
        bits = np.unpackbits(np.frombuffer(validity, np.uint8), bitorder="little")
        values[bits[arr.offset : arr.offset + n] == 0] = np.nan
    return values


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def _exact_t_ns(recording: Recording) -> np.ndarray | None:
    """The int64 stamps in meta, if they are still the ones `recording.t` came from."""
    t_ns = recording.meta.get("t_ns")
    if t_ns is None:
        return None
    t_ns = np.asarray(t_ns)
    if t_ns.dtype.kind not in "iu" or t_ns.shape != recording.t.shape:
        return None
    t0 = int(recording.meta.get("t0_ns", t_ns[0] if t_ns.size else 0))
    if not np.array_equal(_seconds(t_ns.astype(np.int64), t0), recording.t):
        return None
    return t_ns.astype(np.int64)


def _seconds(t_ns: np.ndarray, t0_ns: int) -> np.ndarray:
    # The subtraction is exact in int64; only the (rounded) division touches floats.
    return (t_ns - np.int64(t0_ns)).astype(np.float64) / 1e9


def write_csv(
    path: str | os.PathLike[str], recording: Recording, *, time_column: str = "auto", extra=()
) -> None:
    """Write `recording` as CSV at `path` (see the module docstring for the layout).

    Args:
        path: the file to create or overwrite.
        recording: what to write; mag, quat, gyro_bias and movement only if not None.
        time_column: "t" (seconds, repr), "t_ns" (int64 nanoseconds) or "auto": `t_ns` when
            `meta["t_ns"]` holds the exact stamps `t` was made from (a CSV or log read with
            t_ns), else `t`. "t_ns" without such stamps writes meta["t0_ns"] (default 0) plus
            round(t * 1e9).
        extra: more `(column names, (N, k) array)` pairs, appended after the standard columns.
    """
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a Recording, got {type(recording).__name__}")
    if time_column not in ("auto", "t", "t_ns"):
        raise ValueError(f"time_column must be 'auto', 't' or 't_ns', got {time_column!r}")
    exact = _exact_t_ns(recording)
    if time_column == "auto":
        time_column = "t" if exact is None else "t_ns"
    if time_column == "t_ns" and exact is None:
        if not np.all(np.isfinite(recording.t)):
            raise ValueError("cannot write t_ns: t has non-finite values")
        t0 = int(recording.meta.get("t0_ns", 0))
        exact = np.int64(t0) + np.rint(recording.t * 1e9).astype(np.int64)

    columns: list[tuple[tuple[str, ...], np.ndarray]] = [
        (_GYR, recording.gyr),
        (_ACC, recording.acc),
    ]
    for attr, names in _OPTIONAL.items():
        value = getattr(recording, attr)
        if value is not None:
            columns.append((names, value))
    _write_table(path, recording, time_column, exact, columns + list(extra))


def write_estimates_csv(path: str | os.PathLike[str], recording: Recording, estimate) -> None:
    """The input columns plus the estimate: `q_w..q_z` (estimate, body to ENU), `bias_x..z`
    (estimated gyro bias, rad/s), `std_x..z` (attitude 1σ, rad), `rest` and `flags`.

    In such a file `q_*` and `bias_*` hold the estimate; the truth, if the input had one, moves
    to `true_q_*` and `true_bias_*`.
    """
    with EstimatesCsvWriter(path) as w:
        w.write(recording, estimate)


class EstimatesCsvWriter:
    """Writes `write_estimates_csv`'s layout a chunk at a time; each chunk is flushed, so a crash
    leaves the rows written so far readable."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._file = None
        self._input_columns: list[str] | None = None  # set when the rows are copied verbatim
        self._buffers: list = []  # the formatter's text arrays, used again for every chunk

    def write(self, recording: Recording, estimate, filtered: Recording | None = None) -> None:
        """`recording`'s rows as logged, then the estimate's cells (`filtered`, the calibrated
        samples the filter saw, is not written: the estimate columns carry what came of it)."""
        estimates = [
            (_OPTIONAL["quat"], estimate.quat),
            (_OPTIONAL["gyro_bias"], estimate.gyro_bias),
            (("std_x", "std_y", "std_z"), estimate.attitude_std),
            (("rest",), estimate.rest.astype(np.float64)),
            (("flags",), estimate.flags.astype(np.float64)),
        ]
        first = self._file is None
        if first:
            try:  # opened at the first chunk: an output is not touched if reading fails first
                self._file = open(self.path, "wb")  # closed in close()
            except OSError as exc:
                from replay.formats import unwritable

                raise unwritable(self.path, exc) from None
            rows = recording.meta.get("csv_rows")
            if isinstance(rows, RowText) and rows.holds(recording):
                # A CSV log: its rows copied as they are, the estimate appended after them.
                self._input_columns = list(recording.meta["columns"])
                truth = {c: "true_" + c for c in (*_OPTIONAL["quat"], *_OPTIONAL["gyro_bias"])}
                names = [truth.get(c, c) for c in self._input_columns]
                names += [c for cols, _ in estimates for c in cols]
                self._file.write((",".join(names) + "\n").encode())
        if self._input_columns is not None:
            rows = recording.meta.get("csv_rows")
            new = [value for _, value in estimates]
            if isinstance(rows, RowText) and rows.holds(recording):
                parts = numtext.row_parts(
                    new, prefix=rows.text, starts=rows.starts, ends=rows.ends, workers=WORKERS,
                    buffers=self._buffers,
                )  # fmt: skip
            else:  # a chunk without its text (read again by the careful reader): same columns
                parts = numtext.row_parts(
                    [*_input_cells(recording, self._input_columns), *new], workers=WORKERS,
                    buffers=self._buffers,
                )  # fmt: skip
            for part in parts:
                self._file.write(part)
            self._file.flush()
            return
        extra = []
        if recording.quat is not None:
            extra.append((tuple("true_" + c for c in _OPTIONAL["quat"]), recording.quat))
        if recording.gyro_bias is not None:
            extra.append((tuple("true_" + c for c in _OPTIONAL["gyro_bias"]), recording.gyro_bias))
        columns = [(_GYR, recording.gyr), (_ACC, recording.acc)]
        if recording.mag is not None:
            columns.append((_OPTIONAL["mag"], recording.mag))
        exact = _exact_t_ns(recording)
        _write_rows(
            self._file,
            recording,
            "t" if exact is None else "t_ns",
            exact,
            columns + extra + [(names, v.reshape(len(v), -1)) for names, v in estimates],
            header=first,
            buffers=self._buffers,
        )
        self._file.flush()

    def close(self) -> None:
        if self._file is not None and not self._file.closed:
            self._file.close()

    def __enter__(self) -> EstimatesCsvWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _input_cells(recording: Recording, names: list[str]) -> list[np.ndarray]:
    """The columns `names` of a CSV log, from the samples read (the same values as the text)."""
    groups = {c: (attr, i) for attr, cols in _OPTIONAL.items() for i, c in enumerate(cols)}
    groups.update({c: ("gyr", i) for i, c in enumerate(_GYR)})
    groups.update({c: ("acc", i) for i, c in enumerate(_ACC)})
    cells = []
    for c in names:
        if c == "t":
            cells.append(recording.t)
        elif c == "t_ns":
            cells.append(np.asarray(recording.meta["t_ns"], dtype=np.int64))
        elif c == _MOVEMENT:
            cells.append(recording.movement)
        else:
            attr, i = groups[c]
            cells.append(getattr(recording, attr)[:, i])
    return cells


def _write_table(path, recording: Recording, time_column: str, exact, columns) -> None:
    with open(path, "wb") as f:
        _write_rows(f, recording, time_column, exact, columns, header=True)


def _write_rows(
    f, recording: Recording, time_column: str, exact, columns, header: bool, buffers=None
) -> None:
    """Header (if asked) and rows into the binary file `f`, `_CHUNK_ROWS` rows a formatting pass
    (`numtext`: every float reads back bit for bit), into the arrays of `buffers` (a list kept
    by the caller; one of its own if None) used again for every pass."""
    buffers = [] if buffers is None else buffers
    names: list[str] = [time_column]
    for cols, _ in columns:
        names.extend(cols)
    floats = np.hstack([value for _, value in columns])
    movement = recording.movement
    if movement is not None:
        names.append(_MOVEMENT)
    if header:
        f.write((",".join(names) + "\n").encode())
    for start in range(0, len(recording), _CHUNK_ROWS):
        stop = min(start + _CHUNK_ROWS, len(recording))
        clock = recording.t[start:stop] if time_column == "t" else exact[start:stop]
        cells = [clock, floats[start:stop]]
        if movement is not None:
            cells.append(movement[start:stop])
        for part in numtext.row_parts(cells, workers=WORKERS, buffers=buffers):
            f.write(part)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def partial_tail(path, width: int) -> bool:
    """True when the file ends in a row cut short (no line end, fewer than `width` cells): what a
    writer killed mid-row leaves. That row is dropped with a warning; every other short row is an
    error."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - (1 << 16)))
        tail = f.read()
    if not tail or tail.endswith(b"\n"):
        return False
    last = tail.rsplit(b"\n", 1)[-1]
    return bool(last.strip()) and last.count(b",") + 1 < width


def _warn_partial(path) -> None:
    warnings.warn(
        f"{os.fspath(path)}: the file ends in a partial row (truncated or still being written); "
        "read the complete rows before it",
        stacklevel=3,
    )


def _rows(
    path: str, reader: Iterator[list[str]], width: int, cut_tail: bool = False
) -> Iterator[tuple[list[list[str]], list[int]]]:
    """Chunks of data rows and their line numbers; blank lines are skipped. With `cut_tail`
    (`partial_tail`), a short last row is dropped with a warning."""
    chunk: list[list[str]] = []
    lines: list[int] = []
    for row in reader:
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != width:
            if cut_tail and next(reader, None) is None:
                _warn_partial(path)
                break
            raise ValueError(
                f"{path}, line {reader.line_num}: expected {width} cells like the header, got {len(row)}"
            )
        chunk.append(row)
        lines.append(reader.line_num)
        if len(chunk) == _CHUNK_ROWS:
            yield chunk, lines
            chunk, lines = [], []
    if chunk:
        yield chunk, lines


def _bad_cell(
    path: str, column: str, cells: Sequence[str], lines: Sequence[int], parse, expected: str
):
    for cell, line in zip(cells, lines, strict=True):
        try:
            parse(cell)
        except (ValueError, OverflowError, KeyError):
            shown = cell if cell.strip() else "(empty)"
            if len(shown) > 40:  # a cell of 100 kB of zeros is not shown whole
                shown = f"{shown[:40]}... ({len(cell)} characters)"
            return ValueError(f"{path}, line {line}, column {column}: {shown!r} is not {expected}")
    return ValueError(f"{path}, column {column}: a cell is not {expected}")


def _parse_float(cell: str) -> float:
    return float(cell)


def _parse_int(cell: str) -> int:
    value = int(cell)
    if not -(2**63) <= value < 2**63:
        raise OverflowError(cell)
    return value


def _parse_bool(cell: str) -> bool:
    return _BOOL[cell.strip().lower()]


def _convert(path, column, cells, lines, kind: str, optional: bool) -> np.ndarray:
    strings = np.array(cells, dtype=str)
    if kind == "float":
        if optional:
            strings = np.where(np.char.strip(strings) == "", "nan", strings)
        try:
            return strings.astype(np.float64)
        except ValueError:
            raise _bad_cell(path, column, cells, lines, _parse_float, "a number") from None
    if kind == "int":
        try:
            values = strings.astype(np.int64)
        except (ValueError, OverflowError):
            raise _bad_cell(
                path, column, cells, lines, _parse_int, "an int64 (nanoseconds)"
            ) from None
        return values
    try:
        return np.array([_parse_bool(c) for c in cells], dtype=bool)
    except KeyError:
        raise _bad_cell(path, column, cells, lines, _parse_bool, "0 or 1") from None


def _fast_columns(path, header: list[str], skip_lines: int, wanted) -> dict[str, np.ndarray] | None:
    """All columns through `numpy.loadtxt` (C speed) when every column is one we know; None when
    anything is off (an empty or bad cell, a ragged row, no rows), so the checking path can say
    exactly where."""
    if set(header) != set(wanted):
        return None
    types = {"float": np.float64, "int": np.int64, "bool": np.int8}
    dtype = np.dtype([(c, types[wanted[c][0]]) for c in header])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            table = np.loadtxt(
                path,
                delimiter=",",
                skiprows=skip_lines,
                dtype=dtype,
                comments=None,
                quotechar='"',
                ndmin=1,
                encoding="utf-8",
            )
    except (ValueError, OverflowError):
        return None
    if table.size == 0:
        return None
    columns = {c: np.ascontiguousarray(table[c]) for c in header}
    if _MOVEMENT in columns:
        flags = columns[_MOVEMENT]
        if not np.all((flags == 0) | (flags == 1)):
            return None
        columns[_MOVEMENT] = flags.astype(bool)
    return columns


def _checked_columns(
    name: str, reader, width: int, wanted
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """All wanted columns, cell by cell with the csv module; errors name the line and column.
    Also returns the line number of each data row."""
    parts: dict[str, list[np.ndarray]] = {c: [] for c in wanted}
    line_numbers: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
    for chunk, lines in _rows(name, reader, width, partial_tail(name, width)):
        for column, (kind, optional, i) in wanted.items():
            cells = [row[i] for row in chunk]
            parts[column].append(_convert(name, column, cells, lines, kind, optional))
        line_numbers.append(np.asarray(lines, dtype=np.int64))
    dtypes = {"float": np.float64, "int": np.int64, "bool": bool}
    columns = {
        c: np.concatenate(parts[c]) if parts[c] else np.zeros(0, dtype=dtypes[wanted[c][0]])
        for c in wanted
    }
    return columns, np.concatenate(line_numbers)


def _time_problem(columns: dict[str, np.ndarray]) -> tuple[int, str, str] | None:
    """(row, column, what) of the first sample whose time is not finite or does not increase."""
    if "t" in columns:
        t = columns["t"]
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            return int(bad[0]), "t", "time is not finite"
    name = "t_ns" if "t_ns" in columns else "t"
    bad = np.flatnonzero(~(np.diff(columns[name]) > 0))
    if bad.size:
        return int(bad[0]) + 1, name, "time does not strictly increase"
    return None


def _parse_header(name: str, reader) -> tuple[list[str], int, dict, dict, dict]:
    """The header row checked: (header, its line, optional groups, column kinds, wanted columns)."""
    header = None
    for row in reader:
        if row and any(cell.strip() for cell in row):
            header = [cell.strip() for cell in row]
            break
    if header is None:
        raise ValueError(f"{name}: empty file, expected a header row")
    header_line = reader.line_num
    dupes = sorted({h for h in header if header.count(h) > 1})
    if dupes:
        raise ValueError(f"{name}: duplicate column(s) {', '.join(dupes)}")
    have = set(header)

    missing = [c for c in (*_GYR, *_ACC) if c not in have]
    if "t" not in have and "t_ns" not in have:
        missing.insert(0, "t or t_ns")
    if missing:
        raise ValueError(
            f"{name}: missing required column(s) {', '.join(missing)} (header: {','.join(header)})"
        )
    groups = {}
    for attr, names in _OPTIONAL.items():
        truth = tuple("true_" + c for c in names)
        if attr != "mag" and all(c in have for c in truth):
            # An estimates file (`orient replay -o x.csv`): q_* / bias_* are the estimate there,
            # the truth is true_q_* / true_bias_*.
            groups[attr] = truth
            continue
        present = [c for c in names if c in have]
        if present and len(present) != len(names):
            absent = [c for c in names if c not in have]
            raise ValueError(
                f"{name}: incomplete column group, has {','.join(present)} "
                f"but not {','.join(absent)}"
            )
        if present:
            groups[attr] = names

    # column -> (kind, empty cell allowed (NaN), position)
    kinds: dict[str, tuple[str, bool]] = {c: ("float", False) for c in (*_GYR, *_ACC)}
    if "t" in have:
        kinds["t"] = ("float", False)
    if "t_ns" in have:
        kinds["t_ns"] = ("int", False)
    for names in groups.values():
        kinds.update({c: ("float", True) for c in names})
    if _MOVEMENT in have:
        kinds[_MOVEMENT] = ("bool", False)
    wanted = {c: (*kinds[c], header.index(c)) for c in kinds}
    return header, header_line, groups, kinds, wanted


def _text_only(fn):
    """A binary file given as CSV: say so, naming the file, not 'utf-8 codec can't decode'."""
    import functools
    import inspect

    def refuse(path, exc):
        return ValueError(
            f"{os.fspath(path)}: not a text CSV file ({exc.reason} at byte {exc.start})"
        )

    def too_long(path, exc):  # csv's field_size_limit (131,072 characters)
        return ValueError(f"{os.fspath(path)}: not a CSV recording ({exc})")

    if inspect.isgeneratorfunction(fn):

        @functools.wraps(fn)
        def gen(path, *args, **kwargs):
            check_text_file(path, "CSV")
            try:
                yield from fn(path, *args, **kwargs)
            except UnicodeDecodeError as exc:
                raise refuse(path, exc) from None
            except csv.Error as exc:
                raise too_long(path, exc) from None

        return gen

    @functools.wraps(fn)
    def call(path, *args, **kwargs):
        check_text_file(path, "CSV")
        try:
            return fn(path, *args, **kwargs)
        except UnicodeDecodeError as exc:
            raise refuse(path, exc) from None
        except csv.Error as exc:
            raise too_long(path, exc) from None

    return call


@_text_only
def read_csv(path: str | os.PathLike[str]) -> Recording:
    """Read a CSV recording (layout in the module docstring).

    Raises:
        ValueError: naming the file and the column (and line) when a required column is missing,
            an optional group is incomplete, a row has the wrong number of cells, a cell is not a
            number (t_ns: not an integer), or time is not finite or does not strictly increase.
    """
    name = os.fspath(path)
    with open(path, newline="", encoding="utf-8-sig") as f:  # -sig: tolerate a BOM
        reader = csv.reader(f)
        header, header_line, groups, kinds, wanted = _parse_header(name, reader)
        columns = _fast_columns(path, header, header_line, kinds)
        if columns is None or _time_problem(columns) is not None:
            f.seek(0)
            reader = csv.reader(f)
            for _ in range(header_line):
                next(reader)
            columns, lines = _checked_columns(name, reader, len(header), wanted)
            problem = _time_problem(columns) if len(lines) else None
            if problem is not None:
                row, column, what = problem
                raise ValueError(f"{name}, line {int(lines[row])}, column {column}: {what}")
    return _recording(name, header, groups, wanted, columns)


@_text_only
def iter_csv(path: str | os.PathLike[str], samples: int = 65536) -> Iterator[Recording]:
    """The recording in consecutive chunks of up to `samples` rows, memory bounded by a chunk.

    Times are seconds since the first stamp of the file (`meta["t0_ns"]` with `t_ns`). Rows are
    cut from the bytes and parsed by pyarrow (multi-threaded, correctly rounded like `float`);
    each chunk keeps its rows' text (`meta["csv_rows"]`) so an estimates file copies the input
    cells verbatim. A file the fast parser cannot take (a bad or quoted cell, a ragged row, a
    blank line) is read whole by `read_csv` instead, whose error names the line and column.
    """
    name = os.fspath(path)
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header, header_line, groups, kinds, wanted = _parse_header(name, reader)
    t0_ns = None
    last = None
    done = 0
    for text, starts, ends, columns in _blocks(path, header, header_line, kinds, samples):
        if columns is None:
            # The careful reader names the line and column of a bad cell; a file it accepts
            # (an empty optional cell is NaN by the layout) goes on from its rows.
            yield from _rest_of(read_csv(path), done, samples)
            return
        clock = "t_ns" if "t_ns" in columns else "t"
        if last is not None and not columns[clock][0] > last:
            read_csv(path)
            raise ValueError(f"{name}: time does not strictly increase across rows")
        last = columns[clock][-1]
        if _time_problem(columns) is not None:
            read_csv(path)
            raise ValueError(f"{name}: time does not strictly increase")
        if "t_ns" in columns and t0_ns is None:
            t0_ns = int(columns["t_ns"][0])
        rec = _recording(name, header, groups, wanted, columns, t0_ns)
        rec.meta["csv_rows"] = RowText(text, starts, ends, rec)
        yield rec
        done += starts.size


class RowText:
    """The text of a chunk's data rows: row i is `text[starts[i]:ends[i]]` (no line end), valid
    for `recording` as it was read (the writer checks its arrays are still those)."""

    def __init__(self, text: np.ndarray, starts: np.ndarray, ends: np.ndarray, recording) -> None:
        self.text, self.starts, self.ends = text, starts, ends
        self._arrays = _arrays(recording)

    def holds(self, recording: Recording) -> bool:
        """True if `recording`'s samples are still the ones these rows spell."""
        mine = _arrays(recording)
        return len(mine) == len(self._arrays) and all(
            a is b for a, b in zip(mine, self._arrays, strict=True)
        )


def _arrays(rec: Recording) -> tuple:
    return (rec.t, rec.gyr, rec.acc, rec.mag, rec.quat, rec.gyro_bias, rec.movement)


_BLOCK_BYTES = 1 << 22


def _blocks(path, header: list[str], header_line: int, kinds, samples: int):
    """(text, row starts, row ends, columns) per `samples` data rows; columns None where pyarrow
    refuses the rows (the caller falls back to the careful reader)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    types = {"float": pa.float64(), "int": pa.int64(), "bool": pa.int8()}
    read_options = pacsv.ReadOptions(column_names=header, block_size=1 << 24)
    parse_options = pacsv.ParseOptions(quote_char=False, newlines_in_values=False)
    known = [c for c in header if c in kinds]  # other columns: kept as text in the rows only
    convert = pacsv.ConvertOptions(
        include_columns=known,
        column_types={c: types[kinds[c][0]] for c in known},
        null_values=[""],
        strings_can_be_null=False,
        quoted_strings_can_be_null=False,
    )
    cut_tail = partial_tail(path, len(header))
    with open(path, "rb") as f:
        for _ in range(header_line):
            f.readline()
        # Each chunk's rows are read into a buffer of their own (it becomes the chunk's text,
        # no copy); only the partial row after the chunk's last is carried to the next buffer.
        carry = np.zeros(0, np.uint8)
        carry_lines = np.zeros(0, np.int64)  # the newlines in carry
        guess = _BLOCK_BYTES  # bytes a chunk takes, from the last one
        eof = False
        while True:
            buf = np.empty(max(guess, carry.size + _BLOCK_BYTES), dtype=np.uint8)
            buf[: carry.size] = carry
            filled, lines = carry.size, carry_lines
            while lines.size < samples and not eof:
                if filled + _BLOCK_BYTES > buf.size:
                    grown = np.empty(2 * buf.size, dtype=np.uint8)
                    grown[:filled] = buf[:filled]
                    buf = grown
                got = f.readinto(memoryview(buf)[filled : filled + _BLOCK_BYTES])
                eof = not got
                if got:
                    # NumPy, not a compiled kernel: the parse needs no numba (whose first use in a
                    # process costs ~0.3 s, overlapped with this parse by `runner.replay_log`)
                    found = np.flatnonzero(buf[filled : filled + got] == 10) + filled
                    lines = np.concatenate([lines, found])
                    filled += got
            if not filled:
                return
            if lines.size >= samples:
                cut = int(lines[samples - 1]) + 1
                newlines = lines[:samples]
                carry, carry_lines = buf[cut:filled].copy(), lines[samples:] - cut
            else:  # the end of the file
                cut, newlines = filled, lines
                carry, carry_lines = buf[:0], lines[:0]
                if cut_tail:  # a writer killed mid-row: the rows before it are good
                    _warn_partial(path)
                    cut = int(lines[-1]) + 1 if lines.size else 0
                    if not cut:
                        return
            guess = int(cut * 1.05) + _BLOCK_BYTES
            block = text = buf[:cut]
            starts = np.concatenate([[0], newlines + 1]).astype(np.int64)
            ends = np.append(newlines, cut).astype(np.int64)
            if starts[-1] == cut:  # the block ends in a newline: no row after it
                starts, ends = starts[:-1], ends[:-1]
            # A row ends before its newline, and before a carriage return (CRLF files).
            cr = (ends > starts) & (text[np.maximum(ends - 1, 0)] == 13)
            ends = ends - cr
            try:
                table = pacsv.read_csv(
                    pa.py_buffer(block),
                    read_options=read_options,
                    parse_options=parse_options,
                    convert_options=convert,
                )
            except pa.ArrowInvalid:
                yield text, starts, ends, None
                return
            if table.num_rows != starts.size:  # a blank line: the careful reader skips it
                yield text, starts, ends, None
                return
            columns = {}
            for c in known:
                column = table.column(c)
                optional = kinds[c][1]
                if column.null_count and not optional:
                    yield text, starts, ends, None
                    return
                columns[c] = _numpy(column, _NP_TYPES[kinds[c][0]])
            if _MOVEMENT in columns:
                flags = columns[_MOVEMENT]
                if not np.all((flags == 0) | (flags == 1)):
                    yield text, starts, ends, None
                    return
                columns[_MOVEMENT] = flags.astype(bool)
            yield text, starts, ends, columns


def _rest_of(rec: Recording, start: int, samples: int) -> Iterator[Recording]:
    """Chunks of `rec` from sample `start` on."""
    from dataclasses import replace

    for i in range(start, len(rec), samples):
        j = min(i + samples, len(rec))

        def part(a, i=i, j=j):
            return None if a is None else a[i:j]

        meta = dict(rec.meta)
        if "t_ns" in meta:
            meta["t_ns"] = rec.meta["t_ns"][i:j]
        yield replace(
            rec, t=rec.t[i:j], gyr=rec.gyr[i:j], acc=rec.acc[i:j], mag=part(rec.mag),
            quat=part(rec.quat), gyro_bias=part(rec.gyro_bias), movement=part(rec.movement), meta=meta,
        )  # fmt: skip


def _recording(name, header, groups, wanted, columns, t0_ns: int | None = None) -> Recording:
    meta: dict[str, Any] = {
        "source": name,
        "format": "csv",
        "columns": header,
        "ignored_columns": [c for c in header if c not in wanted],
    }
    if "t_ns" in columns:
        t_ns = columns["t_ns"]
        t0 = t0_ns if t0_ns is not None else (int(t_ns[0]) if t_ns.size else 0)
        meta["t_ns"] = t_ns
        meta["t0_ns"] = t0
        t = columns["t"] if "t" in columns else _seconds(t_ns, t0)
    else:
        t = columns["t"]

    def stack(names: Sequence[str]) -> np.ndarray:
        return np.stack([columns[c] for c in names], axis=-1)

    dt = np.diff(t)
    return Recording(
        t=t,
        gyr=stack(_GYR),
        acc=stack(_ACC),
        mag=stack(groups["mag"]) if "mag" in groups else None,
        quat=stack(groups["quat"]) if "quat" in groups else None,
        gyro_bias=stack(groups["gyro_bias"]) if "gyro_bias" in groups else None,
        movement=columns[_MOVEMENT] if _MOVEMENT in columns else None,
        rate_hz=float(1.0 / np.median(dt)) if dt.size else float("nan"),
        meta=meta,
    )


def _write(path, recording: Recording, estimate=None) -> None:
    if estimate is None:
        write_csv(path, recording)
    else:
        write_estimates_csv(path, recording, estimate)


def _open_writer(path, **_mcap_options) -> EstimatesCsvWriter:
    return EstimatesCsvWriter(path)  # a CSV has no frames: MCAP's frame options do not apply


# The careful whole-file reader keeps unknown columns' names in meta.
FORMAT = Format("csv", iter_csv, (".csv",), whole=read_csv, write=_write, open_writer=_open_writer)
