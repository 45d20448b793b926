"""MCAP a batch at a time: whole chunks of messages built and parsed as arrays, not one by one.

The mcap library writes and reads one message per Python call (~5 µs each); a 1 kHz IMU log has
four messages per sample, so an hour took minutes. Here the framing records (header, schemas,
channels, chunks, indexes, statistics, footer) are still the library's own `mcap.records`
classes; only the Message records inside a chunk are laid out by NumPy on the way in, and found by
one compiled pass over the decompressed chunk on the way out. mcap's own reader is the oracle in
the tests.

The file is laid out as the MCAP spec's recommended writer does it: every chunk is followed by one
Message Index record per channel in it (log time and offset of each message); the summary holds the
schemas, channels, Statistics (message count per channel, first and last log time) and a Chunk
Index per chunk pointing at those Message Index records, then Summary Offsets; the Data End and
the Footer carry CRCs. Readers that look messages up by index (rosbags, Foxglove's `@mcap/core`)
need the Message Index records; a file cut off before its summary is made whole by `recover`.
"""

from __future__ import annotations

import collections
import os
import struct
import zlib

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Opcode,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader as _StreamReader
from numba import njit

from replay.formats.packing import store_le
from replay.formats.pools import pool

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, record length, channel, sequence, log, publish


COMPRESSIONS = ("zstd", "lz4", "")


def _compress(compression: str, level: int, data: np.ndarray) -> bytes:
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=level).compress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress(data)
    return data.tobytes()


def _pack(compression: str, level: int, data: np.ndarray) -> tuple[bytes, int]:
    """A chunk's compressed bytes and the CRC-32 of its records (both release the GIL)."""
    return _compress(compression, level, data), crc32(data)


def crc32(data, value: int = 0) -> int:
    """zlib's CRC-32 of `data`; ISA-L's (the same value, ~10x faster) when python-isal is there."""
    return _crc32(data, value)


try:
    from isal.isal_zlib import crc32 as _crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib is the same function
    _crc32 = zlib.crc32


@njit(cache=True, nogil=True)
def _message_heads(out, record, channel, first_sequence, log_time):
    """The heads of `log_time.size` Message records laid `record` bytes apart in the uint8 array
    `out`: opcode, record length, channel, sequence (from `first_sequence`, modulo 2^32), log
    and publish time, little endian. One pass, where NumPy took one strided pass a field."""
    length = np.uint64(record - 9)
    for i in range(log_time.shape[0]):
        p = i * record
        out[p] = 5  # Opcode.MESSAGE
        store_le(out, p + 1, length)
        store_le(out, p + 9, np.uint16(channel))
        store_le(out, p + 11, np.uint32((first_sequence + i) & 0xFFFFFFFF))
        stamp = np.int64(log_time[i])  # 8 bytes whatever the array's integer type
        store_le(out, p + 15, stamp)
        store_le(out, p + 23, stamp)


class _Batch:
    """Message records of one channel, `lo:hi` of a batch given to the writer: their heads
    (sequence numbers from `sequence`, stamps `log_time`) and `size` bytes of data each, laid
    out by `fill(buf, start, stride, lo, hi)`."""

    __slots__ = ("channel", "fill", "hi", "lo", "log_time", "nbytes", "sequence", "size")

    def __init__(self, channel, sequence, log_time, size, fill, lo, hi) -> None:
        self.channel, self.sequence, self.log_time, self.size = channel, sequence, log_time, size
        self.fill, self.lo, self.hi = fill, lo, hi
        self.nbytes = (hi - lo) * (_MESSAGE_HEAD + size)

    def build_into(self, out: np.ndarray) -> None:
        """The records into `out`, flat uint8 of `nbytes`."""
        record = _MESSAGE_HEAD + self.size
        _message_heads(out, record, self.channel, self.sequence, self.log_time)
        self.fill(out, _MESSAGE_HEAD, record, self.lo, self.hi)

    def built(self) -> np.ndarray:
        out = np.empty(self.nbytes, dtype=np.uint8)
        self.build_into(out)
        return out


def _no_data(buf, start, stride, lo, hi) -> None:
    """A `_Batch` fill that leaves the data to the caller."""


def _joined(pieces: list, size: int) -> np.ndarray:
    """A chunk's records as one flat uint8 array of `size` bytes, building the `_Batch`es."""
    if len(pieces) == 1 and isinstance(pieces[0], np.ndarray):
        return pieces[0]
    out = np.empty(size, dtype=np.uint8)
    at = 0
    for piece in pieces:
        n = piece.nbytes if isinstance(piece, _Batch) else piece.size
        if isinstance(piece, _Batch):
            piece.build_into(out[at : at + n])
        else:
            out[at : at + n] = piece
        at += n
    return out


def _build_and_pack(compression: str, level: int, pieces: list, size: int) -> tuple[bytes, int]:
    """`_pack` of the chunk made of `pieces` (in a pool thread: built there when deferred)."""
    return _pack(compression, level, _joined(pieces, size))


def _records(*items) -> bytes:
    builder = RecordBuilder()
    for item in items:
        item.write(builder)
    return builder.end()


class BulkWriter:
    """Writes an MCAP file from batches of same-size messages; chunks of about `chunk_bytes`."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        profile: str,
        library: str,
        chunk_bytes: int = 1 << 20,
        compression: str = "zstd",
        level: int = 1,
        workers: int = 0,
        durable: bool = True,
        defer: bool = False,
    ):
        """`durable`: `sync` and `finish` fsync the file (a recording survives a power cut); else
        they only hand the bytes to the OS, which a crash of this process does not lose.
        `defer` (with `workers`): a chunk's records are laid out in the pool thread that
        compresses it, not in the caller's, so building chunk N+1 overlaps compressing chunk N
        (NumPy's copies and the kernels release the GIL); the arrays given to `add_messages` and
        `add_encoded` must then stay unchanged until the chunk is written (`sync`, `finish`)."""
        if compression not in COMPRESSIONS:
            raise ValueError(
                f"MCAP chunk compression must be one of {COMPRESSIONS}, got {compression!r}"
            )
        self._compression = compression
        self._level = level  # zstd's: 1 is its fast default, negative levels faster still
        self._workers = workers  # threads compressing chunks (0: in the caller's thread)
        self._defer = bool(defer and workers)
        self._durable = durable
        self._inflight: collections.deque = collections.deque()
        self._file = open(path, "wb")  # closed in finish()
        self._offset = 0  # bytes written so far (the file's tell(), which costs a system call)
        self._data_crc = 0  # CRC-32 of the data section so far (the Data End record's)
        self._write(MAGIC + _records(Header(profile=profile, library=library)))
        self._chunk_bytes = chunk_bytes
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        # the pending chunk's records: built uint8 arrays, or `_Batch`es built with the chunk
        self._pending: list = []
        self._pending_bytes = 0
        self._pending_times = [np.iinfo(np.int64).max, np.iinfo(np.int64).min]
        # (channel, log times, offset of the first record in the chunk, record size) per batch
        # of records pending: the chunk's Message Index records are made from these.
        self._pending_index: list[tuple[int, np.ndarray, int, int]] = []
        self._sequence: dict[int, int] = {}
        self._counts: dict[int, int] = {}
        self._times = [np.iinfo(np.int64).max, np.iinfo(np.int64).min]

    def add_schema(self, name: str, encoding: str, data: bytes, ident: int | None = None) -> int:
        self._drain()  # records in the order the sequential writer puts them
        ident = len(self._schemas) + 1 if ident is None else ident
        schema = Schema(id=ident, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write(_records(schema))
        return schema.id

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, ident: int | None = None,
        metadata: dict | None = None,
    ) -> int:  # fmt: skip
        self._drain()
        channel = Channel(
            id=len(self._channels) + 1 if ident is None else ident, topic=topic,
            message_encoding=message_encoding, schema_id=schema_id, metadata=metadata or {},
        )  # fmt: skip
        self._channels.append(channel)
        self._sequence[channel.id] = 0
        self._counts[channel.id] = 0
        self._write(_records(channel))
        return channel.id

    def add_messages(self, channel_id: int, log_time: np.ndarray, payloads: np.ndarray) -> None:
        """`payloads` (N, L) uint8 messages of one channel stamped `log_time` (N,) int64 ns."""
        size = payloads.shape[1]

        def fill(buf, start, stride, lo, hi):
            rows = np.ndarray(
                (hi - lo, size), np.uint8, buffer=buf, offset=start, strides=(stride, 1)
            )
            rows[:] = payloads[lo:hi]

        self._add(channel_id, np.asarray(log_time, dtype=np.int64), size, fill)

    def add_encoded(self, channel_id: int, log_time: np.ndarray, layout, values: dict) -> None:
        """Messages encoded by `layout` (a `ros_cdr.Layout`) from `values` straight into the
        chunk's records: the same bytes as `add_messages(layout.encode(...))`, one copy fewer."""
        log_time = np.asarray(log_time, dtype=np.int64)

        def fill(buf, start, stride, lo, hi):
            part = {k: v if np.ndim(v) < 2 else v[lo:hi] for k, v in values.items()}
            layout.encode_into(buf, start, stride, log_time[lo:hi], part)

        self._add(channel_id, log_time, layout.size, fill)

    def _add(self, channel_id: int, log_time: np.ndarray, size: int, fill) -> None:
        n = log_time.shape[0]
        if n == 0:
            return
        record = _MESSAGE_HEAD + size
        start = 0
        while start < n:
            # As many records as the chunk under way has room for: most chunks are then one
            # batch of records, compressed as they are, without joining pieces.
            room = max(1, (self._chunk_bytes - self._pending_bytes) // record)
            stop = min(start + room, n)
            seq = self._sequence[channel_id]
            self._sequence[channel_id] = seq + (stop - start)
            batch = _Batch(channel_id, seq, log_time[start:stop], size, fill, start, stop)
            self._pending.append(batch if self._defer else batch.built())
            self._pending_index.append(
                (channel_id, log_time[start:stop], self._pending_bytes, record)
            )
            self._pending_bytes += batch.nbytes
            self._pending_times[0] = min(self._pending_times[0], int(log_time[start:stop].min()))
            self._pending_times[1] = max(self._pending_times[1], int(log_time[start:stop].max()))
            if self._pending_bytes + record > self._chunk_bytes:
                self.flush_chunk()
            start = stop
        self._counts[channel_id] += n

    def _message_records(self, channel_id: int, log_time: np.ndarray, size: int) -> np.ndarray:
        """Message records with their heads filled, as flat uint8; the data is the caller's."""
        seq = self._sequence[channel_id]
        self._sequence[channel_id] = seq + log_time.shape[0]
        return _Batch(channel_id, seq, log_time, size, _no_data, 0, log_time.shape[0]).built()

    def flush_chunk(self) -> None:
        """Make what is pending one compressed chunk (a reader can stop after any chunk). With
        `workers`, chunks are compressed in that many threads and written in order as they
        finish; `sync` and `finish` wait for them all."""
        if not self._pending:
            return
        pieces, size = self._pending, self._pending_bytes
        start, end = self._pending_times
        index = self._message_indexes()
        self._pending, self._pending_bytes = [], 0
        self._pending_times = [np.iinfo(np.int64).max, np.iinfo(np.int64).min]
        if not self._workers:
            packed = _pack(self._compression, self._level, _joined(pieces, size))
            self._emit(*packed, size, start, end, index)
            return
        job = pool("mcap-chunks", self._workers).submit(
            _build_and_pack, self._compression, self._level, pieces, size
        )
        self._inflight.append((job, size, start, end, index))
        while self._inflight and (
            self._inflight[0][0].done() or len(self._inflight) > 2 * self._workers
        ):
            self._write_next()

    def _message_indexes(self) -> list[tuple[int, np.ndarray]]:
        """The pending chunk's Message Index entries, per channel in order of first appearance:
        (channel, (N, 2) uint64 of log time and the record's offset in the uncompressed chunk)."""
        parts: dict[int, list[np.ndarray]] = {}
        for channel_id, log_time, first, record in self._pending_index:
            entries = np.empty((log_time.shape[0], 2), dtype="<u8")
            entries[:, 0] = log_time
            entries[:, 1] = first + record * np.arange(log_time.shape[0], dtype=np.uint64)
            parts.setdefault(channel_id, []).append(entries)
        self._pending_index = []
        return [(c, p[0] if len(p) == 1 else np.concatenate(p)) for c, p in parts.items()]

    def _write_next(self) -> None:
        job, size, start, end, index = self._inflight.popleft()
        self._emit(*job.result(), size, start, end, index)

    def _drain(self) -> None:
        """Write every chunk still being compressed, in order."""
        while self._inflight:
            self._write_next()

    def copy_chunk(self, chunk: Chunk, table: np.ndarray) -> None:
        """Write `chunk` as it is (its compressed bytes untouched) with Message Index records made
        from `table`, its records as `chunk_records` finds them: how `recover` re-indexes."""
        self.flush_chunk()
        self._drain()
        messages = table[table[:, 0] == int(Opcode.MESSAGE)]
        index = []
        for channel_id in dict.fromkeys(messages[:, 3].tolist()):
            rows = messages[messages[:, 3] == channel_id]
            entries = np.empty((rows.shape[0], 2), dtype="<u8")
            entries[:, 0] = rows[:, 4]
            entries[:, 1] = rows[:, 1] - 9  # the record starts at its opcode, 9 bytes before
            index.append((channel_id, entries))
            self._counts[channel_id] = self._counts.get(channel_id, 0) + rows.shape[0]
        start, end = chunk.message_start_time, chunk.message_end_time
        if messages.shape[0]:  # the times of what the chunk holds (its head may say 0, 0)
            start, end = int(messages[:, 4].min()), int(messages[:, 4].max())
        self._emit(
            chunk.data, chunk.uncompressed_crc, chunk.uncompressed_size, start, end, index,
            chunk.compression,
        )  # fmt: skip

    def _emit(
        self, compressed: bytes, crc: int, size: int, start: int, end: int, index: list,
        compression: str | None = None,
    ) -> None:  # fmt: skip
        """Write a chunk, its Message Index records after it, and keep its Chunk Index."""
        compression = self._compression if compression is None else compression
        chunk = Chunk(
            compression=compression, data=compressed, message_start_time=start,
            message_end_time=end, uncompressed_crc=crc, uncompressed_size=size,
        )  # fmt: skip
        offset = self._offset
        length = self._write_chunk(chunk)
        index_offsets = {}
        index_start = offset + length
        for channel_id, entries in index:
            index_offsets[channel_id] = self._offset
            self._write_message_index(channel_id, entries)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start, message_end_time=end, chunk_start_offset=offset,
                chunk_length=length, message_index_offsets=index_offsets,
                message_index_length=self._offset - index_start,
                compression=compression, compressed_size=len(compressed),
                uncompressed_size=size,
            )
        )  # fmt: skip
        self._times = [min(self._times[0], start), max(self._times[1], end)]

    def _write_message_index(self, channel_id: int, entries: np.ndarray) -> None:
        """One Message Index record: channel, then (log time, offset) pairs as uint64."""
        body = np.ascontiguousarray(entries, dtype="<u8").view(np.uint8).reshape(-1)
        self._write(
            struct.pack(
                "<BQHI", int(Opcode.MESSAGE_INDEX), 2 + 4 + body.size, channel_id, body.size
            )
        )
        self._write(body)

    def _write(self, data) -> None:
        """Write into the data section, keeping its CRC for the Data End record."""
        self._data_crc = crc32(data, self._data_crc)
        self._file.write(data)
        self._offset += memoryview(data).nbytes

    def _write_chunk(self, chunk: Chunk) -> int:
        """The Chunk record, as `Chunk.write` lays it out, without copying the data; its length."""
        name = chunk.compression.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(chunk.data)
        head = struct.pack(
            f"<BQQQQII{len(name)}sQ", int(Opcode.CHUNK), body, chunk.message_start_time,
            chunk.message_end_time, chunk.uncompressed_size, chunk.uncompressed_crc, len(name),
            name, len(chunk.data),
        )  # fmt: skip
        self._write(head)
        self._write(chunk.data)
        return len(head) + len(chunk.data)

    def sync(self) -> None:
        """Finish the pending chunk and hand the file to the OS (and the disk, if `durable`)."""
        self.flush_chunk()
        self._drain()
        self._file.flush()
        if self._durable:
            os.fsync(self._file.fileno())

    def abandon(self) -> None:
        """Close the file as it is, after a write error: chunks already written stay readable."""
        self._pending, self._pending_bytes, self._pending_index = [], 0, []
        self._inflight.clear()
        if not self._file.closed:
            try:
                self._file.close()
            except OSError:
                pass  # the disk that failed the write may fail the close too

    def finish(self) -> None:
        """Write the summary and the footer; the file is complete afterwards."""
        if self._file.closed:
            return
        self.flush_chunk()
        self._drain()
        data_end = _records(DataEnd(data_section_crc=self._data_crc))
        self._file.write(data_end)
        summary_start = self._offset + len(data_end)
        count = sum(self._counts.values())
        stats = Statistics(
            message_count=count, schema_count=len(self._schemas), channel_count=len(self._channels),
            attachment_count=0, metadata_count=0, chunk_count=len(self._chunk_indexes),
            message_start_time=self._times[0] if count else 0,
            message_end_time=self._times[1] if count else 0,
            channel_message_counts=dict(self._counts),
        )  # fmt: skip
        groups = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
        ]
        summary = b""
        offsets = []
        for opcode, items in groups:
            block = _records(*items) if items else b""
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + len(summary),
                    group_length=len(block),
                )
            )
            summary += block
        offset_start = summary_start + len(summary)
        summary += _records(*offsets)
        head = (
            np.array([int(Opcode.FOOTER)], "u1").tobytes()
            + np.array([8 + 8 + 4, summary_start, offset_start], "<u8").tobytes()
        )
        crc = zlib.crc32(head, zlib.crc32(summary))
        self._file.write(summary)
        self._file.write(
            _records(
                Footer(
                    summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc
                )
            )
        )
        self._file.write(MAGIC)
        self._file.flush()
        if self._durable:
            os.fsync(self._file.fileno())
        self._file.close()


class StreamReader(_StreamReader):
    """mcap's StreamReader that steps over Message Index records instead of parsing them: mcap
    parses each entry in Python (~4 µs), which made reading a file of ours 4.5x slower once its
    chunks had their indexes. A sequential read does not need them; their bytes still pass
    through the reader (and its data section CRC)."""

    def _read_record(self, opcode: int, length: int):
        if opcode == Opcode.MESSAGE_INDEX:
            return None  # the reader skips the record's `length` bytes as padding
        return super()._read_record(opcode, length)


def complete(path: str | os.PathLike[str]) -> bool:
    """Whether the file ends as a finished MCAP does (its footer and closing magic)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() < 2 * len(MAGIC) + 29:  # magics, footer record
                return False
            f.seek(-len(MAGIC) - 29, os.SEEK_END)
            tail = f.read()
    except OSError:
        return False
    return tail[0] == int(Opcode.FOOTER) and tail[-len(MAGIC) :] == MAGIC


def recover(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> dict:
    """Rewrite an MCAP file cut off mid-write (SIGKILL, power cut) as a complete one: every chunk
    up to the first that is cut or fails its CRC, copied as it is, each with its Message Index
    records, then the summary (statistics, chunk indexes) and the footer. Into `out`, else in
    place (written beside it, then renamed over it, so a crash here loses nothing). Also gives an
    older, complete file of ours the Message Index records it lacks. Returns what it kept:
    {"chunks", "messages", "cut": whether anything was left out, "bytes_dropped"}."""
    import struct as _struct

    from mcap.exceptions import McapError
    from mcap.records import DataEnd as _DataEnd
    from mcap.records import Header as _Header
    from mcap.records import Message

    path = os.fspath(path)
    target = os.fspath(out) if out is not None else path
    tmp = target + ".recovering"
    size = os.path.getsize(path)
    cut = True
    kept = len(MAGIC)
    with open(path, "rb") as f:
        records = StreamReader(f, emit_chunks=True).records
        try:
            header = next(records)
        except (McapError, EOFError, ValueError, OSError, _struct.error, StopIteration) as exc:
            raise ValueError(f"{path}: not an MCAP file that can be recovered ({exc})") from None
        if not isinstance(header, _Header):
            raise ValueError(f"{path}: not an MCAP file that can be recovered (no header)")
        writer = BulkWriter(tmp, header.profile, header.library)
        schemas: set[int] = set()
        channels: set[int] = set()
        try:
            while True:
                kept = f.tell()
                try:
                    record = next(records)
                except StopIteration:
                    break
                except (McapError, EOFError, ValueError, OSError, _struct.error):
                    break  # the cut: what came before is kept
                if isinstance(record, _DataEnd):
                    cut = False
                    break
                if isinstance(record, Schema) and record.id not in schemas:
                    schemas.add(record.id)
                    writer.add_schema(record.name, record.encoding, record.data, record.id)
                elif isinstance(record, Channel) and record.id not in channels:
                    channels.add(record.id)
                    writer.add_channel(
                        record.topic, record.message_encoding, record.schema_id, record.id,
                        record.metadata,
                    )  # fmt: skip
                elif isinstance(record, Chunk):
                    buf, table = chunk_records(record)
                    if record.uncompressed_crc and crc32(buf) != record.uncompressed_crc:
                        break  # torn by the cut: neither it nor anything after can be trusted
                    writer.copy_chunk(record, table)
                elif isinstance(record, Message) and record.channel_id in channels:
                    # not in a chunk (not ours): put into one of ours
                    payload = np.frombuffer(record.data, dtype=np.uint8).reshape(1, -1)
                    writer.add_messages(record.channel_id, np.array([record.log_time]), payload)
                # Message Index, Chunk Index, Statistics...: made anew by the writer.
            writer.finish()
        except BaseException:
            writer.abandon()
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    os.replace(tmp, target)
    return {
        "chunks": len(writer._chunk_indexes),
        "messages": sum(writer._counts.values()),
        "cut": cut,
        "bytes_dropped": size - kept if cut else 0,
    }


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _walk(buf, out):
    """Records of a decompressed chunk: out[k] = (opcode, start of body, body length, channel,
    log time); returns how many. Channel and time are filled for messages only."""
    pos = 0
    k = 0
    n = buf.shape[0]
    while pos + 9 <= n and k < out.shape[0]:
        op = buf[pos]
        length = 0
        for i in range(8):
            length |= np.int64(buf[pos + 1 + i]) << (8 * i)
        body = pos + 9
        if length < 0 or body + length > n:
            break
        out[k, 0] = op
        out[k, 1] = body
        out[k, 2] = length
        if op == 0x05 and length >= 22:
            out[k, 3] = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
            t = np.int64(0)
            for i in range(8):
                t |= np.int64(buf[body + 6 + i]) << (8 * i)
            out[k, 4] = t
        else:
            out[k, 3] = -1
            out[k, 4] = 0
        k += 1
        pos = body + length
    return k


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    length = int.from_bytes(buf[pos : pos + 4], "little")
    return buf[pos + 4 : pos + 4 + length].decode(), pos + 4 + length


MAX_CHUNK_BYTES = 1 << 30  # ours are ~1 MiB; a header saying more than this is corrupt


class BadChunk(ValueError):
    """A chunk whose bytes cannot be trusted: it does not decompress, or its CRC or size differ."""


def chunk_records(chunk: Chunk) -> tuple[np.ndarray, np.ndarray]:
    """The decompressed bytes of `chunk` and a table of its records (see `_walk`).

    BadChunk if it does not decompress to `uncompressed_size` bytes whose CRC-32 is
    `uncompressed_crc` (a CRC of 0 means the writer left it out: not checked).
    """
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise BadChunk(f"its header says {chunk.uncompressed_size} bytes (over {MAX_CHUNK_BYTES})")
    try:
        data = _decompressed(chunk)
    except BadChunk:
        raise
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError, MemoryError, ...
        raise BadChunk(
            f"{chunk.compression or 'uncompressed'} data does not decompress: {exc}"
        ) from None
    if len(data) != chunk.uncompressed_size:
        raise BadChunk(f"{len(data)} bytes where its header says {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and crc32(data) != chunk.uncompressed_crc:
        raise BadChunk("CRC-32 mismatch")
    buf = np.frombuffer(data, dtype=np.uint8)
    table = np.empty((max(1, buf.size // 9), 5), dtype=np.int64)  # rows the walk fills
    k = _walk(buf, table)
    return buf, table[:k]


def _decompressed(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise BadChunk(f"compression {chunk.compression[:20]!r} is not supported")
    return data


def parse_schema_or_channel(buf: np.ndarray, op: int, start: int, length: int):
    """A Schema (id, name) or Channel (id, topic, schema id) record found inside a chunk."""
    raw = buf[start : start + length].tobytes()
    ident = int.from_bytes(raw[0:2], "little")
    if op == int(Opcode.SCHEMA):
        name, _ = _string(raw, 2)
        return ("schema", ident, name)
    schema_id = int.from_bytes(raw[2:4], "little")
    topic, _ = _string(raw, 4)
    return ("channel", ident, topic, schema_id)


def message_rows(
    buf: np.ndarray, table: np.ndarray
) -> tuple[np.ndarray, list[bytes]] | tuple[np.ndarray, np.ndarray]:
    """Payloads of the message records in `table`: an (N, L) array when all have one size, else a
    list of bytes objects."""
    data_start = table[:, 1] + 22
    data_len = table[:, 2] - 22
    if data_len.size and np.all(data_len == data_len[0]):
        size = int(data_len[0])
        steps = np.diff(data_start)
        if steps.size == 0 or np.all(steps == steps[0]):
            # Evenly spaced records (one writer's batch): a strided view, decoded in place.
            step = int(steps[0]) if steps.size else size
            view = np.lib.stride_tricks.as_strided(
                buf[data_start[0] :],
                shape=(data_len.size, size),
                strides=(step, 1),
                writeable=False,
            )
            return table[:, 4], view
        idx = data_start[:, None] + np.arange(size)[None, :]
        return table[:, 4], buf[idx]
    return table[:, 4], [
        buf[s : s + n].tobytes() for s, n in zip(data_start, data_len, strict=True)
    ]
