"""Faults the daemon survives, each injected into a real daemon process."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import zmq

from replay.formats.mcap import read_mcap
from service.message import Status
from service.record import clock_offset

from .daemon_helpers import (
    DaemonProcess,
    assert_no_sample_lost_but_to_overflow,
    collect,
    collect_until,
)

SENSOR = 'rate_hz = 500.0\nchip = "mpu9250"\nscenario = "slow-rotation"\n'


def _recorded_ns(path) -> np.ndarray:
    """The samples' stamps in a recording, on the daemon's monotonic clock (the live messages'):
    the file holds wall-clock stamps, the sidecar beside it the offset."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(read_mcap(path).meta["t_ns"]) - clock_offset(path)


def _contiguous(recs) -> bool:
    return bool(np.all(np.diff(recs["seq"].astype(np.int64)) == 1))


def _after_recoveries(recs, count: int) -> int:
    """The samples published after the `count`-th flagged as a recovery (0 before it)."""
    recovered = np.flatnonzero(recs["flags"] & Status.RECOVERED)
    return len(recs) - recovered[count - 1] if len(recovered) >= count else 0


def test_i2c_errors_and_a_chip_reset_mid_run(tmp_path):
    faults = (
        "[[sensor.faults]]\nat_s = 0.8\nkind = 'i2c_errors'\ncount = 9\n"
        "[[sensor.faults]]\nat_s = 1.8\nkind = 'chip_reset'\n"
    )
    rec_dir = tmp_path / "rec"
    with DaemonProcess(
        tmp_path, sensor=SENSOR + faults, record=f'[record]\ndir = "{rec_dir}"'
    ) as d:
        # Subscribed before the daemon starts: a slow start cannot hide the faults from it.
        with d.subscriber() as sub:
            recs = collect_until(sub, lambda r: _after_recoveries(r, 2) > 300, proc=d.proc)
        st = d.status()
        assert d.stop()[0] == 0, d.log()
    # Both faults seen, counted and recovered from; every estimate still published.
    assert st["io_errors"] >= 9
    assert st["driver"]["reinits"] >= 2 and st["driver"]["resets_detected"] >= 1
    assert st["dropped_samples"] > 0 and st["sensor_gaps"] >= 2
    assert _contiguous(recs)
    recovered = np.flatnonzero(recs["flags"] & Status.RECOVERED)
    assert len(recovered) >= 2
    assert np.all(recs["flags"][recovered] & Status.SENSOR_GAP)
    after = recs[recovered[-1] :]
    assert len(after) > 300  # estimating again, at the rate
    assert np.all(np.isfinite(after["quat"]))
    assert np.median(np.diff(after["t_ns"])) == pytest.approx(2e6, rel=0.05)
    log = d.log()
    assert "re-initialising" in log and "level=warning" in log
    # Nothing recorded before (or after) the faults is lost.
    (path,) = sorted(rec_dir.glob("*.mcap"))
    recorded = _recorded_ns(path)
    assert np.isin(recs["t_ns"], recorded).all()


def _back_after_stall(recs, statuses) -> bool:
    """The stall seen (a >1.3 s step in the samples' stamps), 300 samples after it, and the
    status back to ok after a degraded one."""
    dt = np.diff(recs["t_ns"])
    states = [s["state"] for s in statuses]
    if not len(dt) or dt.max() < 1.3e9 or "degraded" not in states:
        return False
    return len(recs) - (int(np.argmax(dt)) + 1) > 300 and "ok" in states[states.index("degraded") :]


def test_a_stalled_sensor_degrades_the_status_and_recovers(tmp_path):
    faults = "[[sensor.faults]]\nat_s = 0.5\nkind = 'stall'\nduration_s = 1.6\n"
    with DaemonProcess(tmp_path, sensor=SENSOR + faults, extra="[service]\nstall_s = 1.0") as d:
        with d.subscriber(status=True) as sub:  # before the start: it sees the stall begin
            recs, statuses = collect_until(sub, _back_after_stall, proc=d.proc, status=True)
        st = d.status()
        assert d.stop()[0] == 0, d.log()
    states = [s["state"] for s in statuses]
    assert "degraded" in states
    first_bad = states.index("degraded")
    assert "ok" in states[first_bad:]  # back when the data came back
    bad = statuses[first_bad]
    assert "no data" in bad["degraded_reason"] and bad["last_sample_age_s"] >= 1.0
    assert st["state"] == "ok" and st["stalls"] == 1
    dt = np.diff(recs["t_ns"])
    k = int(np.argmax(dt))
    assert 1.3e9 < dt[k] < 2.2e9  # the stall, in the samples' own times
    assert recs["flags"][k + 1] & Status.SENSOR_GAP and recs["flags"][k + 1] & Status.FILTER_GAP
    assert len(recs) - (k + 1) > 300
    assert "sensor stalled" in d.log() and "sensor data back" in d.log()


def _no_holes(t, recs, minimum, log):
    """The recording holds exactly the samples published over the span both saw, in order. A
    gap in time (beyond 3 periods) is allowed only where the chip's FIFO overflowed while the
    daemon was starved of CPU and it logged so: the chip lost those samples, not the daemon."""
    assert len(t) > minimum
    assert np.all(np.diff(t) > 0)
    both = (max(t[0], recs["t_ns"][0]), min(t[-1], recs["t_ns"][-1]))
    published = recs["t_ns"][(recs["t_ns"] >= both[0]) & (recs["t_ns"] <= both[1])]
    assert published.size, "the subscriber saw none of the recorded span"
    np.testing.assert_array_equal(t[(t >= both[0]) & (t <= both[1])], published)
    if np.max(np.diff(t)) >= 3 * 2e6:
        assert "FIFO overflow" in log.split("msg=publishing", 1)[-1], np.max(np.diff(t))


def _after_failure(recs) -> int:
    """How many samples were published after the first flagged as recorded no more."""
    failed = np.flatnonzero(recs["flags"] & Status.RECORDING_FAILED)
    return len(recs) - failed[0] if len(failed) else 0


def test_a_full_disk_stops_the_recording_not_the_estimation(tmp_path):
    """A real full file system: a 96 KiB tmpfs in a private mount namespace. Nothing here depends
    on the machine's speed: the disk holds what it holds (a slow, starved daemon flushes smaller
    chunks, so fewer samples fit), the test waits for the failure and the samples after it rather
    than for a time, and the rate is read from the samples' own stamps."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1)")
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a mount namespace here: {probe.stderr.decode().strip()}")
    rec_dir = tmp_path / "small"
    rec_dir.mkdir()
    mount = 'mount -t tmpfs -o size=96k tmpfs "$0" && exec "$@"'
    with DaemonProcess(
        tmp_path,
        sensor=SENSOR,
        record=f'[record]\ndir = "{rec_dir}"\nflush_s = 0.2',
        prefix=("unshare", "-m", "sh", "-c", mount, str(rec_dir)),
    ) as d:
        # Subscribed before the daemon has started: it sees the samples from the first on.
        with d.subscriber() as sub:
            recs = collect_until(sub, lambda r: _after_failure(r) >= 300, proc=d.proc)
        st = d.status()
        # The tmpfs lives in the daemon's namespace: read it through /proc/PID/root.
        inside = f"/proc/{d.proc.pid}/root{rec_dir}"
        disk = os.statvfs(inside)
        (name,) = [p for p in os.listdir(inside) if p.endswith(".mcap")]
        copy = tmp_path / name
        shutil.copy(f"{inside}/{name}", copy)
        side = Path(name).with_suffix(".segment.json").name
        shutil.copy(f"{inside}/{side}", tmp_path / side)
        assert d.stop()[0] == 0, d.log()
    log = d.log()
    # The recording stopped at the full disk, said so, and the disk is full: what it holds is
    # what fitted, at whatever rate the daemon got to flush.
    assert "recording stopped" in log
    assert st["recording"]["state"] == "failed"
    assert "No space left on device" in st["recording"]["error"]
    assert disk.f_bavail * disk.f_frsize < 16 * 1024, disk
    # The estimation went on: every sample published, flagged from the failure on, at the
    # sensor's rate in the samples' own stamps (500 Hz), with finite estimates.
    assert _contiguous(recs)
    failed = np.flatnonzero(recs["flags"] & Status.RECORDING_FAILED)
    assert failed[0] > 0  # recording, unflagged, before the disk filled
    assert np.all(recs["flags"][failed[0] :] & Status.RECORDING_FAILED)
    assert np.all(np.isfinite(recs["quat"][failed[0] :]))
    assert np.median(np.diff(recs["t_ns"][failed[0] :])) == pytest.approx(2e6, rel=0.01)
    assert st["recording"]["samples"] > 0 and st["samples"] >= len(recs)
    # Nothing flushed before the disk filled is lost: the file reads, from the recording's first
    # sample, exactly the samples published over its span, without holes.
    recorded = _recorded_ns(copy)
    assert recorded[0] <= recs["t_ns"][failed[0]] and recorded[-1] < recs["t_ns"][failed[0]]
    _no_holes(recorded, recs, minimum=1, log=log)


def test_an_injected_write_error_stops_the_recording_and_keeps_what_was_flushed(tmp_path):
    rec_dir = tmp_path / "rec"
    faults = "[[sensor.faults]]\nat_s = 1.5\nkind = 'disk_full'\n"
    with DaemonProcess(
        tmp_path, sensor=SENSOR + faults, record=f'[record]\ndir = "{rec_dir}"\nflush_s = 0.2'
    ) as d:
        with d.subscriber() as sub:  # before the start: it sees every sample the file holds
            recs = collect_until(sub, lambda r: _after_failure(r) >= 100, proc=d.proc)
        st = d.status()
        assert d.stop()[0] == 0, d.log()
    assert st["recording"]["state"] == "failed" and "No space left" in st["recording"]["error"]
    assert _contiguous(recs)
    (path,) = sorted(rec_dir.glob("*.mcap"))
    # Everything up to the last flush before the fault (1.5 s after start, flushed every 0.2 s:
    # how many samples that is depends on how much CPU the daemon got). The status's `bytes` is
    # the file's size at its last flush: a daemon starved for the whole 1.5 s flushed nothing, and
    # its file then says so in one line rather than reading as an empty recording.
    flushed = st["recording"]["bytes"]
    if not flushed:
        with pytest.raises(ValueError, match="ends before its first complete chunk"):
            _recorded_ns(path)
        return
    assert path.stat().st_size >= flushed
    recorded = _recorded_ns(path)
    assert recorded[-1] < recs["t_ns"][np.flatnonzero(recs["flags"] & Status.RECORDING_FAILED)[0]]
    _no_holes(recorded, recs, minimum=1, log=d.log())


def test_a_subscriber_that_stops_reading_stalls_nothing(tmp_path):
    # A small per-subscriber queue in the daemon, so the stuck one overflows it within the test.
    with DaemonProcess(tmp_path, sensor=SENSOR, extra="", publish="send_hwm = 20") as d:
        d.wait_ready()
        ctx = zmq.Context()
        stuck = ctx.socket(zmq.SUB)
        stuck.setsockopt(zmq.RCVHWM, 5)
        stuck.setsockopt(zmq.RCVBUF, 4096)
        stuck.setsockopt(zmq.SUBSCRIBE, b"")
        stuck.connect(d.pub)
        try:
            time.sleep(0.2)
            with d.subscriber(status=True) as sub:
                recs, statuses = collect_until(
                    sub, lambda r, s: len(r) > 1300 and len(s) > 4, proc=d.proc, status=True
                )
            st = d.status()
            got = 0
            while stuck.poll(0):
                stuck.recv_multipart()
                got += 1
        finally:
            stuck.close(linger=0)
            ctx.term()
        assert d.stop()[0] == 0, d.log()
        log = d.log()
    assert _contiguous(recs) and len(recs) > 1300  # the reading subscriber got everything
    # at the sensor's rate, in the samples' own stamps (the status's rate is counted over a
    # quarter-second interval: on a starved machine one can end with samples still in the FIFO)
    assert np.median(np.diff(recs["t_ns"])) == pytest.approx(2e6, rel=0.01)
    assert_no_sample_lost_but_to_overflow(st, log)
    sent = len(recs) / 5 + len(statuses)  # 100 messages/s of 5 samples, statuses 4/s
    assert got < 0.8 * sent  # the stuck one lost messages instead of holding anything up
    assert st["read_to_publish_us"]["median"] < 5000


def test_sigint_and_sigterm_both_exit_0_quickly(tmp_path):
    for sig in (signal.SIGINT, signal.SIGTERM):
        with DaemonProcess(
            tmp_path, sensor=SENSOR, record=f'[record]\ndir = "{tmp_path}/r{sig}"'
        ) as d:
            d.wait_ready()
            code, took = d.stop(sig)
            assert code == 0 and took < 2.0, d.log()


SETUP = "ip link set lo up multicast on && ip route add 224.0.0.0/4 dev lo"


def _netns_works() -> bool:
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    probe = subprocess.run(["unshare", "-n", "sh", "-c", SETUP], capture_output=True, timeout=20)
    return probe.returncode == 0


@pytest.mark.skipif(not _netns_works(), reason="needs root, unshare and ip for a private netns")
def test_can_bus_off_reopens_the_interface_and_keeps_estimating(tmp_path):
    pytest.importorskip("msgpack")  # python-can's udp_multicast needs it
    sensor_can = (
        '[sensor]\ntype = "can"\ninterface = "udp_multicast"\nchannel = "239.74.163.2"\n'
        'layout = "j1939"\nrate_hz = 200.0\n'
    )
    # The daemon and a CAN sender share a private network namespace; the ipc sockets (files)
    # are reachable from here.
    # The bus-off is sent only once the daemon is ready and we listen (the trigger file), so a slow
    # start on a loaded machine cannot make it arrive before anyone reads the bus.
    trigger = tmp_path / "send-bus-off"
    sender = f"{sys.executable} -m tests.service._can_sender {trigger} 4"
    script = f'{SETUP} && ({sender} &) && exec "$@"'
    with DaemonProcess(
        tmp_path, prefix=("unshare", "-n", "sh", "-c", script, "sh"), sensor_table=sensor_can
    ) as d:
        d.wait_ready()
        with d.subscriber() as sub:
            collect(sub, 0.5)
            trigger.touch()
            recs = collect_until(sub, lambda r: _after_recoveries(r, 1) > 100, proc=d.proc)
        st = d.status()
        assert d.stop()[0] == 0, d.log()
    assert st["driver"]["bus_off"] >= 1 and st["driver"]["reopens"] >= 1
    assert "bus-off" in d.log()
    assert _contiguous(recs)
    back = np.flatnonzero(recs["flags"] & Status.RECOVERED)
    assert len(back) >= 1 and np.all(recs["flags"][back] & Status.SENSOR_GAP)
    assert len(recs) - back[-1] > 100  # estimating again after the reopen
    assert np.all(np.isfinite(recs["quat"][back[-1] :]))
