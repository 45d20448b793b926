"""A text log's complete lines: what a recorder killed mid-write leaves at the end is held back."""

from __future__ import annotations

import errno
import io
import os
import stat

_SNIFF = 1 << 16  # bytes looked at for a NUL at the head of a text log
_BLOCK = 1 << 20  # bytes read at a time when looking for where a zero-filled tail starts


def check_text_file(path, what: str = "text") -> None:
    """Refuse early, in one line, what would make a text reader's memory grow without bound:
    not a regular file (/dev/zero linked as a log, a pipe), NUL bytes in the first 64 kB (a
    binary file), or a zero-filled tail (a power cut on a preallocated file: the reader would
    take it for one endless line). Reads at most 64 kB plus the zeros, 1 MB at a time."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except OSError:
        return  # the reader says what is wrong with the path
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: not a regular file (a device or a pipe), not a {what} log")
    with open(path, "rb") as f:
        head = f.read(_SNIFF)
        nul = head.find(b"\0")
        if nul >= 0 and head[nul:].strip(b"\0"):  # NULs with text after them: binary
            raise ValueError(f"{path}: not a {what} file (a NUL byte at byte {nul})")
        end = _text_end(f, st.st_size)
    if end < st.st_size:
        raise ValueError(
            f"{path}: the last {st.st_size - end} bytes are zeros, from byte {end} (a power cut "
            f"on a preallocated file?); cut them off (truncate -s {end} FILE) and read it again"
        )


def _data_end(f, size: int) -> int:
    """The end of the last region the file system holds data for: beyond it a sparse file is
    a hole, zeros that need not be read (`size` where SEEK_DATA/SEEK_HOLE are not there)."""
    if not hasattr(os, "SEEK_DATA"):
        return size
    fd, pos, end = f.fileno(), 0, 0
    try:
        while pos < size:
            pos = os.lseek(fd, pos, os.SEEK_DATA)
            end = pos = os.lseek(fd, pos, os.SEEK_HOLE)
    except OSError as exc:
        if exc.errno != errno.ENXIO:  # not supported here: read it all
            return size
        # ENXIO: no data after pos (none at all if it is the first region)
    return min(end, size)


def _text_end(f, size: int) -> int:
    """Where the run of NUL bytes that ends the file starts (`size` if it ends in text)."""
    end = _data_end(f, size)
    while end > 0:
        start = max(0, end - _BLOCK)
        f.seek(start)
        block = f.read(end - start).rstrip(b"\0")
        if block:
            return start + len(block)
        end = start
    return 0


class CompleteLines(io.TextIOBase):
    """The lines of the text file `f`, counted (`lines`); a last line without its end of line is
    kept in `cut` instead of handed out, so no reader parses half a record. A file object (for
    python-can's readers) and an iterator of lines (for `np.loadtxt`): consecutive reads, or
    `loadtxt(..., max_rows=n)` calls, continue where the last stopped."""

    def __init__(self, f) -> None:
        super().__init__()
        self._f = f
        self.lines = 0  # complete lines handed out so far
        self.cut = ""  # the unterminated last line, if any
        self._it = self._read()  # one iterator: every read continues it

    def _read(self):
        for line in self._f:
            if not line.endswith("\n"):
                self.cut = line
                return
            self.lines += 1
            yield line

    def readable(self) -> bool:
        return True

    def __iter__(self):
        return self._it

    def __next__(self) -> str:
        return next(self._it)

    def readline(self, size: int = -1) -> str:
        return next(self._it, "")

    def close(self) -> None:
        self._f.close()
        super().close()
