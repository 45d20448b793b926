"""Stages of a replay overlapped on threads: the reader ahead of the filter, the writer behind it.

Reading (decompression, parsing), the filter and writing (formatting, compression, CRCs, the
disk) each take a core's worth of time on a long log; much of it runs without the GIL (zstd, lz4,
zlib.crc32, pyarrow, file I/O, numba kernels compiled `nogil`), so two threads beside the filter's
make a replay faster on two cores. Order is kept: the chunks come out of `Prefetch` in the order
the reader made them, and `BackgroundWriter` writes them in the order given, so the output is the
same bytes as the sequential loop's. Queues are bounded (`depth` chunks), so memory stays bounded.

An exception in the reader reaches the consumer where the failing chunk would have been; one in
the writer reaches the caller at its next `write` or at `close`. `close` writes every chunk handed
over before it (so after an error in the consumer the output holds all chunks before it, as in the
sequential loop) and then closes the writer.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator

_END = object()


class Prefetch:
    """Iterate `source` in a thread, `depth` items ahead of the consumer."""

    def __init__(self, source: Iterable, depth: int = 2, name: str = "replay-reader") -> None:
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._source = source
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        items = iter(self._source)
        try:
            for item in items:
                if not self._put((True, item)):
                    return
            self._put((True, _END))
        except BaseException as exc:  # handed to the consumer, raised there
            self._put((False, exc))
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()

    def _put(self, entry) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def __iter__(self) -> Iterator:
        while True:
            ok, item = self._queue.get()
            if not ok:
                raise item
            if item is _END:
                return
            yield item

    def close(self) -> None:
        """Stop the reader (it closes its source) and wait for it."""
        self._stop.set()
        while self._thread.is_alive():
            try:
                self._queue.get(timeout=0.1)
            except queue.Empty:
                pass
        self._thread.join()


class BackgroundWriter:
    """`writer.write(*args)` calls made in a thread, in order, `depth` calls behind at most."""

    def __init__(self, writer, depth: int = 2) -> None:
        self._writer = writer
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None  # raised once, at the next write or close
        self._failed = False
        self._thread = threading.Thread(target=self._run, name="replay-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            args = self._queue.get()
            if args is _END:
                return
            if self._failed:
                continue  # after a failed write, later chunks are dropped
            try:
                self._writer.write(*args)
            except BaseException as exc:
                self._error, self._failed = exc, True

    def write(self, *args) -> None:
        if self._error is not None:
            self._raise()
        self._queue.put(args)

    def close(self) -> None:
        """Write what was handed over, close the writer; raise the writing error, if any."""
        if self._thread.is_alive():
            self._queue.put(_END)
            self._thread.join()
        try:
            self._writer.close()
        finally:
            if self._error is not None:
                self._raise()

    def _raise(self) -> None:
        error, self._error = self._error, None
        raise error
