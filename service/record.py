"""Recording the daemon's samples and estimates to MCAP, on a thread of its own.

The estimation loop hands each batch to `Recorder.submit` (a bounded queue, never a wait); the
recorder thread writes it with `replay.formats.mcap.McapWriter`, finishes the open chunk and
fsyncs every `flush_s` (<= 1 s), so after SIGKILL or a power cut the file reads back up to its last
flush. Files rotate by size or age into `orient-YYYYmmddTHHMMSS-NNNN.mcap`.

What is recorded is what the filter consumed, in REP-145's frames: `/imu/data_raw` (and
`/imu/mag`) hold the calibrated samples in the sensor's axes (before mounting), the mounting is
`/tf_static` `base_link -> frame_id`, `/imu/data` the estimate (the sensor frame's orientation)
and `/tf` (`world -> base_link`, optional) the body's. Beside each file, a
`.segment.json` sidecar holds the filter's state just before the file's first sample and the time
origin the daemon fed the filter (`t0_ns`), so any segment replays to the live estimates exactly
(`replay_segment`); the first segment of a run also replays exactly with plain `orient replay`.

A failing disk (ENOSPC, EIO, ...) stops the recording with an error in the status and the log;
estimation and publishing go on, and what was flushed before stays readable.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.batch import join_fields
from service.config import RecordConfig
from service.logs import kv

__all__ = ["Recorder", "read_estimates", "recover", "replay_segment"]

log = logging.getLogger("orient.record")

SIDECAR_FORMAT = "orient-imu segment"


@dataclass
class _Segment:
    """Open a new file: the filter state before its first sample and the time origin."""

    filter_state: dict
    t0_ns: int
    meta: dict


@dataclass
class _Batch:
    t_ns: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray | None
    quat: np.ndarray
    attitude_std: np.ndarray
    rate: np.ndarray


def _imu_covariances(seg: _Segment) -> dict:
    """The rate and acceleration covariances of one sample (`mcap.noise_covariances`), from the
    noise densities the filter runs with and the sensor's output rate; none when either is
    missing from the segment (the Imu messages then say "unknown", all zeros)."""
    from types import SimpleNamespace

    params = (seg.filter_state or {}).get("params") or {}
    rate = ((seg.meta or {}).get("sensor") or {}).get("odr_hz")
    names = ("gyro_noise_rad_s_sqrt_hz", "acc_noise_m_s2_sqrt_hz")
    if rate is None or not all(n in params for n in names):
        return {}
    return noise_of(SimpleNamespace(**params), rate)


def noise_of(params, rate_hz) -> dict:
    """`gyro_cov` and `acc_cov` (`mcap.noise_covariances`) of `params` at `rate_hz`."""
    from replay.formats.mcap import noise_covariances

    gyro_cov, acc_cov = noise_covariances(float(rate_hz), params)
    return {"gyro_cov": gyro_cov, "acc_cov": acc_cov}


def monotonic_to_wall(t_ns: int) -> int:
    """What to add to stamps in the clock of `t_ns` (a sample's) to make them wall-clock time:
    time.time_ns() - time.monotonic_ns() for a host-monotonic stamp; 0 when the stamp is wall
    time already (a CAN interface that stamps frames with the system clock)."""
    mono, wall = time.monotonic_ns(), time.time_ns()
    return 0 if abs(t_ns - wall) < abs(t_ns - mono) else wall - mono


def clock_offset(path) -> int:
    """A recording's `monotonic_to_wall_ns` (its sidecar's), 0 for files without one."""
    side = Path(path).with_suffix(".segment.json")
    if not side.is_file():
        return 0
    return int((json.loads(side.read_text()).get("clock") or {}).get("monotonic_to_wall_ns", 0))


def check_dir(directory: Path, create: bool = True) -> str | None:
    """Why recordings cannot be written into `directory` (made if missing), or None if they can:
    asked before the daemon touches the hardware, so a wrong `[record] dir` is one line at start.
    Without `create` nothing is made or written (`orient daemon --check`): the directory, or the
    nearest folder above it that exists, must be a folder this process may write to."""
    if not create:
        existing = directory
        while not existing.exists() and existing != existing.parent:
            existing = existing.parent
        if not existing.is_dir():
            return f"{directory}: cannot write recordings there ({existing} is not a folder)"
        if not os.access(existing, os.W_OK | os.X_OK):
            return f"{directory}: cannot write recordings there ({existing} is not writable)"
        return None
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / f".orient-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        return f"{directory}: cannot write recordings there ({reason})"
    return None


class Recorder:
    """Writes batches to rotating MCAP files on its own thread; never blocks the caller."""

    def __init__(self, cfg: RecordConfig) -> None:
        self.cfg = cfg
        self.dir = Path(cfg.dir)
        self._q: queue.Queue = queue.Queue(maxsize=cfg.queue_batches)
        self.rotate_due = threading.Event()
        self.state = "starting"
        self.error: str | None = None
        self.files: list[str] = []
        self.dropped_batches = 0
        self.samples_written = 0
        self.bytes_written = 0
        self.inject_enospc = False  # fault hook: the next write fails as on a full disk
        self._writer = None
        self._opened_at = 0.0
        self._last_flush = 0.0
        self._pending: list[_Batch] = []
        self._seq = 0
        # Added to the samples' stamps in the files: header.stamp and log_time are the system
        # (wall) clock, as ROS 2 and Foxglove expect; fixed for a run at its first file, so the
        # monotonic stamp is exactly `stamp - offset` (the sidecar's `clock`).
        self._clock_offset: int | None = None
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)

    # -- the estimation loop's side ---------------------------------------------------------

    def start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self.state = "recording"
        self._thread.start()

    @property
    def failed(self) -> bool:
        return self.state == "failed"

    def submit_segment(self, filter_state: dict, t0_ns: int, meta: dict) -> None:
        self._put(_Segment(filter_state, t0_ns, meta))

    def submit(self, t_ns, gyr, acc, mag, quat, attitude_std, rate) -> None:
        self._put(_Batch(t_ns, gyr, acc, mag, quat, attitude_std, rate))

    def _put(self, item) -> None:
        if self.state != "recording":
            return
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped_batches += 1

    def stop(self, timeout: float = 1.5) -> None:
        """Write what is queued, finalise the file (its summary), and end the thread."""
        if not self._thread.is_alive():
            return
        try:
            self._q.put(None, timeout=timeout)
        except queue.Full:
            pass
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.error("recorder did not finish in time; the file ends at its last flush")

    def info(self) -> dict:
        return {
            "state": self.state,
            "error": self.error,
            "dir": str(self.dir),
            "file": self.files[-1] if self.files else None,
            "files": len(self.files),
            "samples": self.samples_written,
            "bytes": self.bytes_written,
            "dropped_batches": self.dropped_batches,
            "queued": self._q.qsize(),
        }

    # -- the recorder thread -------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            timeout = max(0.01, self._last_flush + self.cfg.flush_s - time.monotonic())
            try:
                item = self._q.get(timeout=timeout)
            except queue.Empty:
                item = ...
            if item is None:
                self._close(final=True)
                return
            if self.state != "recording":
                continue  # failed: drain and drop
            try:
                if isinstance(item, _Segment):
                    self._write_pending()
                    self._open(item)
                elif isinstance(item, _Batch):
                    self._pending.append(item)
                now = time.monotonic()
                if self._writer is not None and now - self._last_flush >= self.cfg.flush_s:
                    self._write_pending()
                    self._flush()
                    self._check_rotation(now)
            except OSError as exc:
                self._fail(exc)
            except Exception as exc:  # a bug must not kill the thread silently: fail loudly
                log.exception("recorder failed")
                self._fail(OSError(f"recorder failed: {type(exc).__name__}: {exc}"))

    def _fault(self) -> None:
        if self.inject_enospc:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC) + " (injected fault)")

    def _open(self, seg: _Segment) -> None:
        from replay.formats.mcap import McapWriter

        self._close()
        self._seq += 1
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        path = self.dir / f"orient-{stamp}-{self._seq:04d}.mcap"
        sidecar = path.with_suffix(".segment.json")
        self._fault()
        doc = {
            "format": SIDECAR_FORMAT,
            "version": 1,
            "file": path.name,
            "segment": self._seq,
            "previous": Path(self.files[-1]).name if self.files else None,
            "t0_ns": int(seg.t0_ns),
            "filter_state": seg.filter_state,
            **seg.meta,
        }
        if self._clock_offset is None:
            self._clock_offset = monotonic_to_wall(int(seg.t0_ns))
        doc["clock"] = {
            "stamps": "system clock (wall), ns since the Unix epoch: header.stamp and log_time",
            "monotonic_to_wall_ns": self._clock_offset,
            "note": "the daemon's own (monotonic) stamp of a message is its stamp minus this",
        }
        tmp = sidecar.with_suffix(".tmp")
        with open(tmp, "w", encoding="utf-8") as f:  # durable before the MCAP that needs it
            f.write(json.dumps(doc))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, sidecar)
        self._writer = McapWriter(
            path,
            frame_id=self.cfg.frame_id,
            world=self.cfg.world,
            tf=self.cfg.tf,
            # the samples are the body's: the file keeps the sensor's, and the mounting on /tf_static
            mounting=(seg.meta or {}).get("mounting_matrix") or np.eye(3),
            **_imu_covariances(seg),
        )
        self._opened_at = time.monotonic()
        self.files.append(str(path))
        log.info("recording", extra=kv(file=str(path), segment=self._seq))

    def _write_pending(self) -> None:
        """Write the batches gathered since the last flush as one: a FIFO burst is ~10 samples,
        and packing a few hundred at once costs a fraction of packing them one burst at a time
        (the estimation thread waits less for the GIL). Nothing is durable before the flush
        anyway, so this changes no guarantee."""
        pending, self._pending = self._pending, []
        if self._writer is None or not pending:
            return
        self._fault()

        cat = join_fields(pending, ("t_ns", "gyr", "rate", "acc", "mag", "quat", "attitude_std"))
        t_ns = cat["t_ns"] + np.int64(self._clock_offset or 0)
        gyr, rate, acc = cat["gyr"], cat["rate"], cat["acc"]
        self._writer.write_raw(t_ns, gyr, acc, cat["mag"])
        self._writer.write_estimates(
            t_ns, cat["quat"], cat["attitude_std"], rate, acc, gyro_bias=gyr - rate
        )
        self.samples_written += len(t_ns)

    def _flush(self) -> None:
        self._fault()
        self._writer.flush()  # ends the chunk under way and fsyncs
        self._last_flush = time.monotonic()
        self.bytes_written = os.path.getsize(self._writer.path)

    def _check_rotation(self, now: float) -> None:
        too_big = self.bytes_written >= self.cfg.rotate_mb * 1e6
        too_old = now - self._opened_at >= self.cfg.rotate_s
        if (too_big or too_old) and not self.rotate_due.is_set():
            self.rotate_due.set()  # the loop answers with a _Segment carrying the filter state

    def _close(self, final: bool = False) -> None:
        try:
            self._write_pending()
        except OSError as exc:
            self._fail(exc)
        w, self._writer = self._writer, None
        if w is None:
            return
        try:
            self._fault()
            w.close()
            self.bytes_written = os.path.getsize(w.path)
            log.info("recording closed", extra=kv(file=w.path, bytes=self.bytes_written))
        except OSError as exc:
            self._fail(exc)
        if final and self.state == "recording":
            self.state = "stopped"

    def _fail(self, exc: OSError) -> None:
        self.state = "failed"
        self.error = f"{exc.strerror or exc} (errno {exc.errno})" if exc.errno else str(exc)
        log.error(
            "recording stopped: estimation and publishing go on",
            extra=kv(
                error=self.error,
                file=exc.filename or (self.files[-1] if self.files else None) or str(self.dir),
            ),
        )
        w, self._writer = self._writer, None
        if w is not None:  # release the descriptor; what was flushed before reads
            w.abandon()


# ---------------------------------------------------------------------------------------------
# Reading back
# ---------------------------------------------------------------------------------------------


def read_estimates(path) -> dict[str, np.ndarray]:
    """The `/imu/data` estimates of a recording (also a cut-off one): t_ns (wall clock, as in the
    file), monotonic_ns (the daemon's clock, from the sidecar), quat, attitude_std, rate."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message

    from replay.formats.mcap import ESTIMATE, decode_batch
    from replay.formats.mcap_bulk import StreamReader  # skips the Message Index records

    payloads: list[bytes] = []
    channel = None
    with open(path, "rb") as f:
        records = StreamReader(f).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except (McapError, EOFError, ValueError, OSError):
                break  # cut off: keep what came before
            if isinstance(rec, Channel) and rec.topic == ESTIMATE:
                channel = rec.id
            elif isinstance(rec, Message) and rec.channel_id == channel:
                payloads.append(rec.data)
    t_ns, v = decode_batch("sensor_msgs/msg/Imu", payloads)
    # The covariance is about the world's axes (R Σ Rᵀ); the filter's 1σ is about the body's.
    from estimator import rotation

    side = Path(path).with_suffix(".segment.json")
    mount = None
    if side.is_file():
        mount = json.loads(side.read_text()).get("mounting_matrix")
    if mount is not None:  # /imu/data is the sensor frame's: back to the body's (q_s ⊗ q̄_mount)
        m = np.asarray(mount, dtype=np.float64)
        v["quat"] = rotation.multiply(v["quat"], rotation.conjugate(rotation.from_matrix(m)))
        v["angular_velocity"] = v["angular_velocity"] @ m.T
    cov = v["orientation_covariance"].reshape(-1, 3, 3)
    r = rotation.to_matrix(v["quat"])
    std = np.sqrt(np.einsum("nji,njk,nki->ni", r, cov, r))
    return {
        "t_ns": t_ns,  # the file's stamps: wall clock
        "monotonic_ns": t_ns - np.int64(clock_offset(path)),  # the daemon's own
        "quat": v["quat"],
        "attitude_std": std,
        "rate": v["angular_velocity"],
    }


def replay_segment(path, chunk: int = 4096):
    """Re-run the filter over one recorded segment from its sidecar's state: the estimates the
    daemon computed live, to rounding (`OrientationEstimate`, and the samples' t_ns)."""
    import warnings

    from estimator import OrientationFilter
    from replay.formats.mcap import read_mcap
    from replay.runner import join_estimates

    path = Path(path)
    side = json.loads(path.with_suffix(".segment.json").read_text())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a cut-off file says so; we read what is there
        rec = read_mcap(path)
    t_ns = np.asarray(rec.meta["t_ns"], dtype=np.int64)
    offset = np.int64((side.get("clock") or {}).get("monotonic_to_wall_ns", 0))
    t = (t_ns - offset - np.int64(side["t0_ns"])).astype(np.float64) / 1e9
    f = OrientationFilter.from_state(side["filter_state"])
    parts = []
    for i in range(0, len(t), chunk):
        j = min(i + chunk, len(t))
        mag = None if rec.mag is None else rec.mag[i:j]
        parts.append(f.update(t[i:j], rec.gyr[i:j], rec.acc[i:j], mag))
    return join_estimates(parts), t_ns


# ---------------------------------------------------------------------------------------------
# Recovering a file cut off mid-write
# ---------------------------------------------------------------------------------------------


def recover(paths, out_dir=None, echo=print) -> int:
    """Make recordings cut off by SIGKILL or a power cut whole (`replay.formats.mcap_bulk.recover`):
    each keeps every chunk up to its last flush and gets the summary indexed readers need
    (rosbags, Foxglove). In place, or into `out_dir`. Returns the exit code: 0, or 1 when a file
    had nothing that could be kept."""
    from replay.formats import mcap_bulk

    code = 0
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    for path in map(Path, paths):
        if not path.is_file():
            raise ValueError(f"{path}: no such file")
        if mcap_bulk.complete(path) and out_dir is None:
            note = "complete already; re-indexed"
        else:
            note = None
        target = Path(out_dir) / path.name if out_dir is not None else path
        kept = mcap_bulk.recover(path, target)
        if kept["messages"] == 0:
            code = 1
        if note is None:
            note = (
                f"cut off: {kept['bytes_dropped']} bytes after the last complete chunk left out"
                if kept["cut"]
                else "complete"
            )
        echo(f"{target}: {kept['messages']} messages in {kept['chunks']} chunks ({note})")
    return code
