"""The control socket under abuse, over the daemon's real sockets: malformed and split requests,
raw bytes that are not ZeroMQ at all, oversized requests, many clients at once and subscribers
that never read. Afterwards the control socket still answers and no estimate was lost."""

from __future__ import annotations

import json
import logging
import random
import socket
import threading
import time

import numpy as np
import pytest
import zmq

from service.client import Control
from service.config import MAX_REQUEST_BYTES
from service.daemon import Daemon
from service.publish import ControlServer, History
from tests.service.daemon_helpers import DaemonProcess, assert_no_sample_lost_but_to_overflow


def _free_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _raw(kind: int, addr, data: bytes) -> None:
    """Connect a plain stream socket, write `data`, read what comes back for a moment, close."""
    s = socket.socket(kind, socket.SOCK_STREAM)
    s.settimeout(0.3)
    try:
        s.connect(addr)
        s.sendall(data)
        try:
            s.recv(4096)
        except OSError:
            pass
    except OSError:
        pass  # the daemon closing on us is fine
    finally:
        s.close()


def _ping(ctl: Control) -> dict:
    return ctl.request("ping")


def _req(ctx: zmq.Context, endpoint: str) -> zmq.Socket:
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(endpoint)
    return s


class _Reader:
    """A subscriber that keeps every estimate, read on its own thread."""

    def __init__(self, d: DaemonProcess) -> None:
        self.sub = d.subscriber(rcvhwm=1_000_000)
        self.recs: list[np.ndarray] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._drain)
        self.thread.start()

    def _drain(self) -> None:
        while not self.stop.is_set():
            got = self.sub.recv(0.1)
            if got is not None and got[0] == "estimate":
                self.recs.append(got[1])

    def close(self) -> list[np.ndarray]:
        self.stop.set()
        self.thread.join()
        self.sub.close()
        return self.recs


def _seq_and_time_unbroken(recs: np.ndarray, period_ns: float, st: dict, log: str) -> None:
    """Every estimate published reached the subscriber, and none was lost on the way; a gap in
    the samples' times only where the chip's FIFO overflowed while the daemon was starved of CPU
    (the chip lost those samples, and the daemon said so: `assert_no_sample_lost_but_to_overflow`)."""
    seq = recs["seq"].astype(np.int64)
    assert np.all(np.diff(seq) == 1), "the subscriber missed estimates"
    assert_no_sample_lost_but_to_overflow(st, log)
    dt = np.diff(recs["t_ns"].astype(np.int64))
    if not st["dropped_samples"]:
        assert dt.max() < 1.6 * period_ns, f"a gap of {dt.max() / 1e6:.1f} ms between samples"


def test_control_socket_survives_malformed_split_and_raw_input(tmp_path):
    port = _free_tcp_port()
    endpoint = f"tcp://127.0.0.1:{port}"
    with DaemonProcess(tmp_path, control=endpoint) as d:
        d.wait_ready()
        ctx = zmq.Context()
        reader = _Reader(d)
        time.sleep(0.5)
        try:
            # A two-frame request from a REQ: an error reply, and the next request is answered.
            s = _req(ctx, endpoint)
            s.send_multipart([b'{"cmd":"ping"}', b"x"])
            assert s.poll(3000), "no reply to a two-frame request"
            reply = json.loads(s.recv())
            assert reply["ok"] is False and "one frame" in reply["error"]
            s.send(b'{"cmd":"ping"}')
            assert s.poll(3000) and json.loads(s.recv()) == {"ok": True}
            s.close()
            # JSON that is not an object, not JSON, not UTF-8, nested past the recursion limit.
            for bad in (b"[]", b"{", b"\xff\xfe", b"[" * 60_000, b'{"cmd": 5}', b'{"cmd":"x"}'):
                s = _req(ctx, endpoint)
                s.send(bad)
                assert s.poll(3000), f"no reply to {bad[:10]!r}"
                assert json.loads(s.recv())["ok"] is False
                s.close()
            # A DEALER sending frames without the REQ's empty delimiter.
            dl = ctx.socket(zmq.DEALER)
            dl.setsockopt(zmq.LINGER, 0)
            dl.connect(endpoint)
            dl.send_multipart([b"a", b"b", b"c"])
            dl.send(b'{"cmd":"ping"}')
            dl.close()
            # Bytes that are not ZeroMQ: 10 bytes, then random garbage from 30 connections.
            _raw(socket.AF_INET, ("127.0.0.1", port), b"0123456789")
            rng = random.Random(17)
            for _ in range(30):
                n = rng.choice([1, 10, 64, 1000, 70_000])
                _raw(socket.AF_INET, ("127.0.0.1", port), rng.randbytes(n))
            # The ZMTP greeting followed by garbage (gets past the signature check).
            greeting = (
                b"\xff" + b"\0" * 8 + b"\x7f" + b"\x03\x00" + b"NULL" + b"\0" * 16 + b"\0" * 31
            )
            _raw(socket.AF_INET, ("127.0.0.1", port), greeting + rng.randbytes(500))
            time.sleep(0.3)
            st = d.status()
            assert st["publish"]["control_refused"] >= 7
            assert st["publish"]["control_restarts"] == 0
            assert _ping(d.control) == {"ok": True}
            time.sleep(0.5)
        finally:
            recs = reader.close()
            ctx.destroy(linger=0)
        st = d.status()
        code, _ = d.stop()
        assert code == 0
    _seq_and_time_unbroken(np.concatenate(recs), 1e9 / st["sensor"]["odr_hz"], st, d.log())


def test_oversized_requests_many_clients_and_slow_subscribers(tmp_path):
    with DaemonProcess(tmp_path) as d:
        d.wait_ready()
        ctx = zmq.Context()
        reader = _Reader(d)
        slow = [d.subscriber(rcvhwm=1) for _ in range(5)]  # never read
        time.sleep(0.5)
        try:
            # The client refuses to send what the daemon would drop.
            with pytest.raises(ValueError, match="at most"):
                d.control.request("ping", pad="x" * MAX_REQUEST_BYTES)
            # Sent anyway with a raw socket: 3 requests of 20 MB, each dropped unanswered.
            big = b'{"cmd":"ping","pad":"' + b"x" * 20_000_000 + b'"}'
            for _ in range(3):
                s = _req(ctx, d.ctl)
                s.send(big)
                assert not s.poll(300)
                s.close()
            # 60 clients at once, each asking three times.
            answers, errors = [], []

            def client():
                try:
                    with Control(d.ctl, timeout=5.0) as c:
                        for _ in range(3):
                            answers.append(c.request("ping")["ok"])
                except Exception as exc:  # collected for the assertion
                    errors.append(exc)

            threads = [threading.Thread(target=client) for _ in range(60)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            assert not errors and answers == [True] * 180
            time.sleep(0.5)
            assert _ping(d.control) == {"ok": True}
        finally:
            recs = reader.close()
            for s in slow:
                s.close()
            ctx.destroy(linger=0)
        st = d.status()
        assert d.stop()[0] == 0
    assert st["sensor_gaps"] == 0 or st["dropped_samples"]  # a gap only where the FIFO overflowed
    _seq_and_time_unbroken(np.concatenate(recs), 1e9 / st["sensor"]["odr_hz"], st, d.log())


def test_a_dead_control_thread_is_logged_and_restarted(tmp_path, caplog):
    ctx = zmq.Context()
    endpoint = f"ipc://{tmp_path}/c.sock"
    server = ControlServer(ctx, endpoint, lambda: {"samples": 1}, History(8))
    crash = {"on": True}
    serve = server._serve

    def dying(frames):
        if crash["on"]:
            crash["on"] = False
            raise SystemExit("simulated: the thread ends")  # not an Exception: escapes handlers
        serve(frames)

    server._serve = dying
    server.start()
    daemon = Daemon.__new__(Daemon)
    daemon.control, daemon.degraded = server, None
    try:
        with Control(endpoint, timeout=0.5) as c:
            with pytest.raises(OSError):
                c.request("ping")
            server._thread.join(2.0)
            assert not server.alive
            with caplog.at_level(logging.INFO, "orient"):
                assert daemon._watch_control() is True
            assert "control thread died" in caplog.text
            assert "restarting" in caplog.text and server.restarts == 1
            c.timeout = 3.0
            assert c.request("ping") == {"ok": True}
    finally:
        server.stop()
        ctx.destroy(linger=0)
