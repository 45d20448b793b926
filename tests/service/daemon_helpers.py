"""Start `orient daemon` as a real subprocess on private ipc sockets, talk to it, stop it by signal."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from service.client import Control, Subscriber

REPO = Path(__file__).resolve().parents[2]


def write_config(
    path: Path,
    sensor="",
    record="",
    extra="",
    sock_dir=None,
    sensor_table=None,
    publish="",
    control=None,
) -> tuple[str, str]:
    """A simulated-sensor config (or `sensor_table`) with ipc endpoints in `sock_dir` (or the
    `control` endpoint given); returns (pub, control)."""
    sock_dir = Path(sock_dir)
    pub, ctl = f"ipc://{sock_dir}/e.sock", control or f"ipc://{sock_dir}/c.sock"
    if sensor_table is None:
        sensor_table = f'[sensor]\ntype = "simulated"\nduration_s = 20.0\n{sensor}\n'
    path.write_text(
        f"{sensor_table}\n"
        "[publish]\n"
        f'endpoint = "{pub}"\n'
        f'control = "{ctl}"\n'
        "status_interval_s = 0.25\n"
        f"{publish}\n"
        f"{record}\n"
        f"{extra}\n"
    )
    return pub, ctl


def _unit_priority() -> None:
    """Run the daemon at the priority its systemd unit gives it (`Nice=-5`, orient-imu.service),
    so a test on a busy machine sees what a robot sees; unprivileged, it keeps the default."""
    try:
        os.nice(-5)
    except OSError:
        pass


class DaemonProcess:
    """A running daemon; `stop()` sends a signal and returns (exit code, seconds it took)."""

    def __init__(
        self,
        tmp_path: Path,
        sensor="",
        record="",
        extra="",
        env=None,
        prefix=(),
        sensor_table=None,
        publish="",
        control=None,
    ):
        self.sock_dir = Path(tempfile.mkdtemp(prefix="oi-", dir="/tmp"))  # short ipc paths
        self.config = tmp_path / "daemon.toml"
        self.pub, self.ctl = write_config(
            self.config, sensor, record, extra, self.sock_dir, sensor_table, publish, control
        )
        self.stderr_path = tmp_path / "daemon.stderr"
        self.stdout_path = tmp_path / "daemon.stdout"
        cmd = [*prefix, sys.executable, "-m", "service.cli", "daemon", "--config", str(self.config)]
        self.proc = subprocess.Popen(
            cmd,
            stdout=open(self.stdout_path, "w"),
            stderr=open(self.stderr_path, "w"),
            env={**os.environ, **(env or {})},
            cwd=REPO,
            preexec_fn=_unit_priority,
        )
        self.control = Control(self.ctl, timeout=2.0)

    def wait_ready(self, timeout: float = 60.0) -> dict:  # a starved first start is slow
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited {self.proc.returncode}: {self.log()}")
            try:
                self.control.timeout = 0.3
                st = self.control.status()
                if st["samples"] > 0:
                    self.control.timeout = 2.0
                    return st
            except OSError:
                pass
            time.sleep(0.05)
        raise AssertionError(f"daemon not ready in {timeout} s: {self.log()}")

    def status(self) -> dict:
        return self.control.status()

    def wait_status(self, done, timeout: float = 60.0) -> dict:
        """The first status for which `done(status)` holds, polled: a condition to wait for,
        not a time to sleep, so a starved machine makes the test slower, not wrong."""
        end = time.monotonic() + timeout
        while True:
            if self.proc.poll() is not None:
                raise AssertionError(f"daemon exited {self.proc.returncode}: {self.log()}")
            st = self.status()
            if done(st):
                return st
            if time.monotonic() > end:
                raise AssertionError(f"status condition not met in {timeout} s: {st}")
            time.sleep(0.1)

    def subscriber(self, **kw) -> Subscriber:
        return Subscriber(self.pub, **kw)

    def log(self) -> str:
        return self.stderr_path.read_text() if self.stderr_path.exists() else ""

    def stop(self, sig=signal.SIGTERM, timeout: float = 10.0) -> tuple[int, float]:
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        return code, time.monotonic() - t0

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.control.close()
        shutil.rmtree(self.sock_dir, ignore_errors=True)

    def __enter__(self) -> DaemonProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def collect(sub: Subscriber, seconds: float, status: bool = False):
    """(estimate records list, status dicts) received over `seconds`."""
    import numpy as np

    recs, statuses = [], []
    _receive(sub, recs, statuses, time.monotonic() + seconds)
    out = np.concatenate(recs) if recs else None
    return (out, statuses) if status else out


def collect_until(sub: Subscriber, done, timeout: float = 60.0, proc=None, status: bool = False):
    """Estimate records (and, with `status`, status dicts) received until `done(records)` (with
    `status`: `done(records, statuses)`) holds for those so far: it waits for the condition, not
    for a time, so a starved machine only makes it slower. Fails after `timeout` s, or at once if
    the daemon's process `proc` exits."""
    import numpy as np

    recs, statuses = [], []
    end = time.monotonic() + timeout
    checked = 0  # the records the condition was last checked on
    while True:
        if len(recs) > checked:  # a few messages at a time: joining them is not free
            joined = np.concatenate(recs)
            recs, checked = [joined], 1
            if done(joined, statuses) if status else done(joined):
                return (joined, statuses) if status else joined
        if time.monotonic() > end:
            n = sum(len(r) for r in recs)
            raise AssertionError(f"condition not met in {timeout} s ({n} samples received)")
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"daemon exited {proc.returncode} while the test waited")
        _receive(sub, recs, statuses, time.monotonic() + 0.1, stop_when_idle=True)


def _receive(sub: Subscriber, recs: list, statuses: list, until: float, stop_when_idle=False):
    """Append the messages received until the monotonic time `until` to `recs` (estimates) and
    `statuses`; with `stop_when_idle`, stop at the first 0.1 s without one."""
    while time.monotonic() < until:
        got = sub.recv(0.1)
        if got is None:
            if stop_when_idle:
                return
            continue
        kind, value = got
        (recs if kind == "estimate" else statuses).append(value)


def assert_no_sample_lost_but_to_overflow(st: dict, log: str) -> None:
    """No sample dropped, unless the chip's FIFO overflowed while the daemon was starved of CPU
    for longer than the FIFO holds (46 ms for an MPU-9250 with its magnetometer at 500 Hz, on a
    busy machine): the chip lost those, and the daemon must then have logged the overflow while
    running (after `publishing`), so that no loss goes unreported."""
    if st["dropped_samples"]:
        running = log.split("msg=publishing", 1)[-1]
        assert "FIFO overflow" in running, (st["dropped_samples"], log)
