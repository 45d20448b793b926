"""Publishing: the ZeroMQ PUB socket, the recent-estimate history and the control (REP) socket.

The estimation loop only ever calls `Publisher.send` (non-blocking: ZeroMQ queues up to
`send_hwm` messages per subscriber and drops beyond that, so a subscriber that stops reading loses
messages and never stalls estimation) and `History.append` (a ring buffer under a short lock).
The control socket is served on its own thread:

    {"cmd": "status"}                         -> the status dict (as `orient status` shows it)
    {"cmd": "orientation_at", "t_ns": T}      -> {"ok": true, "quat": [w, x, y, z], ...}: SLERP
                                                 between the two estimates around T
    {"cmd": "ping"}                           -> {"ok": true}

Requests and replies are UTF-8 JSON, one frame of at most MAX_REQUEST_BYTES; an error reply is
{"ok": false, "error": "..."}.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import zmq

from estimator import rotation
from service.config import MAX_REQUEST_BYTES
from service.logs import kv

__all__ = ["MAX_REQUEST_BYTES", "ControlServer", "History", "Publisher", "prepare_endpoint"]

log = logging.getLogger("orient.publish")


def prepare_endpoint(endpoint: str) -> None:
    """For ipc://PATH: make the folder and remove a stale socket file, but never a live one (a
    daemon already running there, e.g. the systemd unit's, keeps its socket)."""
    if not endpoint.startswith("ipc://"):
        return
    path = Path(endpoint[len("ipc://") :])
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)  # a new folder: the user's only
    if path.exists() and path.is_socket():
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()  # nobody listens: left behind by a daemon that died
        else:
            raise ValueError(
                f"another orient daemon is listening at {endpoint}; stop it first "
                "(systemctl stop orient-imu) or give this one other endpoints"
            )
        finally:
            probe.close()


def _bound(ctx: zmq.Context, kind: int, endpoint: str, **options) -> zmq.Socket:
    """A socket bound to `endpoint`, or ValueError naming it (the socket closed, so the context
    can still terminate)."""
    sock = ctx.socket(kind)
    try:
        for key, value in options.items():
            sock.setsockopt(getattr(zmq, key), value)
        sock.bind(endpoint)
    except zmq.ZMQError as exc:
        sock.close(linger=0)
        raise ValueError(f"cannot listen at {endpoint}: {exc}") from None
    return sock


class Publisher:
    """The PUB socket of `orient/estimate` and `orient/status` messages."""

    def __init__(self, ctx: zmq.Context, endpoint: str, send_hwm: int = 1000) -> None:
        prepare_endpoint(endpoint)
        self.sock = _bound(ctx, zmq.PUB, endpoint, SNDHWM=send_hwm, LINGER=0)
        self.endpoint = endpoint
        self.sent = 0
        self.would_block = 0

    def send(self, topic: bytes, payload: bytes) -> bool:
        try:
            self.sock.send_multipart((topic, payload), flags=zmq.NOBLOCK, copy=False)
        except zmq.Again:
            self.would_block += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self.sock.close(linger=0)
        if self.endpoint.startswith("ipc://"):
            try:
                os.unlink(self.endpoint[len("ipc://") :])
            except OSError:
                pass


class History:
    """The last `capacity` estimates (t_ns, quat) for "orientation at time t" queries."""

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self._t = np.zeros(self.capacity, np.int64)
        self._q = np.zeros((self.capacity, 4))
        self._n = 0  # total appended
        self._lock = threading.Lock()

    def append(self, t_ns: np.ndarray, quat: np.ndarray) -> None:
        k = t_ns.shape[0]
        if k == 0:
            return
        if k > self.capacity:
            t_ns, quat, k = t_ns[-self.capacity :], quat[-self.capacity :], self.capacity
        with self._lock:
            start = self._n % self.capacity
            first = min(k, self.capacity - start)
            self._t[start : start + first] = t_ns[:first]
            self._q[start : start + first] = quat[:first]
            if first < k:
                self._t[: k - first] = t_ns[first:]
                self._q[: k - first] = quat[first:]
            self._n += k

    def _ordered(self) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            n = min(self._n, self.capacity)
            if self._n <= self.capacity:
                return self._t[:n].copy(), self._q[:n].copy()
            start = self._n % self.capacity
            idx = (start + np.arange(n)) % self.capacity
            return self._t[idx], self._q[idx]

    def at(self, t_ns: int) -> dict:
        """The orientation at `t_ns`: SLERP between the estimates before and after it."""
        t, q = self._ordered()
        ok = np.all(np.isfinite(q), axis=1)
        t, q = t[ok], q[ok]
        if t.shape[0] == 0:
            return {"ok": False, "error": "no estimate yet"}
        span = {"oldest_t_ns": int(t[0]), "newest_t_ns": int(t[-1])}
        if t_ns < t[0]:
            return {"ok": False, "error": "t_ns is older than the history kept", **span}
        if t_ns > t[-1]:
            return {"ok": False, "error": "t_ns is newer than the newest estimate", **span}
        j = int(np.searchsorted(t, t_ns, side="left"))
        if t[j] == t_ns:
            quat, i, gap = q[j], j, 0
        else:
            i = j - 1
            u = (t_ns - t[i]) / (t[j] - t[i])
            quat, gap = rotation.slerp(q[i], q[j], u), int(t[j] - t[i])
        return {
            "ok": True,
            "t_ns": int(t_ns),
            "quat": [float(x) for x in quat],
            "interval_ns": gap,  # spacing of the two estimates interpolated between
            **span,
        }


_MAX_FRAMES = 8  # routing envelope + one request frame, with room for a few relays in between


class ControlServer:
    """The control socket answered on its own thread (status and orientation queries).

    A ROUTER socket, not a REP: a REP socket goes into an error state for good after one bad
    exchange (a request of two frames, a peer gone before the reply), a ROUTER has no state to
    break. Any input gets an error reply or is dropped; nothing ends the thread but `stop()`.
    Frames over MAX_REQUEST_BYTES are refused by ZeroMQ itself (the peer is disconnected), so a
    large request never reaches memory or the JSON decoder, and decoding happens here, never on
    the estimation thread. `alive` says whether the thread runs; `restart()` binds anew.
    """

    def __init__(
        self,
        ctx: zmq.Context,
        endpoint: str,
        status: Callable[[], dict],
        history: History,
    ) -> None:
        prepare_endpoint(endpoint)
        self.endpoint = endpoint
        self._ctx = ctx
        self._status = status
        self._history = history
        self._stop = threading.Event()
        self.answered = 0
        self.refused = 0  # requests answered with an error (malformed, unknown command)
        self.restarts = 0
        # Bound in the caller's thread: a bind error surfaces at start, as one line.
        self.sock = self._bind()
        self._thread = self._new_thread()

    def _bind(self) -> zmq.Socket:
        return _bound(self._ctx, zmq.ROUTER, self.endpoint, LINGER=0, MAXMSGSIZE=MAX_REQUEST_BYTES)

    def _new_thread(self) -> threading.Thread:
        return threading.Thread(target=self._run, name="control", daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def restart(self) -> None:
        """After the thread died: a new socket and thread (ValueError if it cannot bind)."""
        self._thread.join(0.5)
        try:
            self.sock.close(linger=0)
        except zmq.ZMQError:
            pass
        if self.endpoint.startswith("ipc://"):  # our own socket file, left by the closed socket
            try:
                os.unlink(self.endpoint[len("ipc://") :])
            except OSError:
                pass
        self.sock = self._bind()
        self._thread = self._new_thread()
        self.restarts += 1
        self._thread.start()

    def _answer(self, raw: bytes) -> dict:
        try:
            req = json.loads(raw)
        except (ValueError, UnicodeDecodeError, RecursionError):
            return {"ok": False, "error": "request must be UTF-8 JSON"}
        if not isinstance(req, dict):
            return {"ok": False, "error": 'request must be a JSON object like {"cmd": "status"}'}
        cmd = req.get("cmd")
        if cmd == "ping":
            return {"ok": True}
        if cmd == "status":
            return {"ok": True, **self._status()}
        if cmd == "orientation_at":
            t = req.get("t_ns")
            if isinstance(t, bool) or not isinstance(t, int):
                return {"ok": False, "error": "orientation_at needs an integer t_ns"}
            if not -(2**63) <= t < 2**63:
                return {"ok": False, "error": "orientation_at: t_ns must fit in int64 nanoseconds"}
            return self._history.at(t)
        if not isinstance(cmd, str):
            cmd = type(cmd).__name__
        return {
            "ok": False,
            "error": f"unknown cmd {cmd[:40]!r}; known: status, orientation_at, ping",
        }

    def _recv(self) -> list[bytes] | None:
        """One whole multipart message, at most _MAX_FRAMES of it kept (the rest read and
        dropped, so the next message starts clean); None if nothing is waiting."""
        frames: list[bytes] = []
        while True:
            try:
                frame = self.sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                return frames or None
            if len(frames) < _MAX_FRAMES:
                frames.append(frame)
            if not self.sock.getsockopt(zmq.RCVMORE):
                return frames

    def _serve(self, frames: list[bytes]) -> None:
        # From a REQ: [identity, b"", request]; from a DEALER without a delimiter:
        # [identity, request]. The reply goes back with the same envelope.
        try:
            cut = frames.index(b"", 1) + 1
        except ValueError:
            cut = 1
        envelope, body = frames[:cut], frames[cut:]
        if len(body) != 1:
            reply = {"ok": False, "error": f"a request is one frame, got {len(body)}"}
        else:
            try:
                reply = self._answer(body[0])
            except Exception as exc:  # a bug must not leave the REQ peer hanging
                log.exception("control request failed", extra=kv(error=str(exc)))
                reply = {"ok": False, "error": f"internal error: {exc}"}
        if reply.get("ok"):
            self.answered += 1
        else:
            self.refused += 1
        payload = json.dumps(reply, default=json_default).encode()
        try:
            # A peer that is gone or not reading: ROUTER drops the reply, never blocks.
            self.sock.send_multipart([*envelope, payload], flags=zmq.NOBLOCK)
        except zmq.Again:
            pass

    def _run(self) -> None:
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        try:
            while not self._stop.is_set():
                try:
                    if not poller.poll(100):
                        continue
                    frames = self._recv()
                    if frames:
                        self._serve(frames)
                except zmq.ZMQError as exc:
                    if exc.errno in (zmq.ETERM, zmq.ENOTSOCK) or self._stop.is_set():
                        break
                    # E.g. a peer vanishing mid-exchange: this exchange is lost, not the socket.
                    log.warning("control request dropped", extra=kv(error=str(exc)))
        except BaseException as exc:  # logged; the daemon's loop restarts us
            log.exception("control thread died", extra=kv(error=repr(exc)))
            return
        self.sock.close(linger=0)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        if self.endpoint.startswith("ipc://"):
            try:
                os.unlink(self.endpoint[len("ipc://") :])
            except OSError:
                pass


def json_default(o):
    """JSON for the NumPy values in status and replies."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)
