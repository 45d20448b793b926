"""`orient daemon` as a real process: its socket, its recordings, its signals."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from estimator import OrientationFilter, rotation
from replay.formats.mcap import read_mcap
from service.message import Status
from service.record import read_estimates, replay_segment

from .daemon_helpers import (
    REPO,
    DaemonProcess,
    assert_no_sample_lost_but_to_overflow,
    collect,
    collect_until,
)

RATE = 'rate_hz = 500.0\nchip = "mpu9250"\nscenario = "slow-rotation"'


def _mcaps(d):
    return sorted(d.glob("*.mcap"))


def test_publishes_estimates_answers_queries_and_stops_on_sigterm(tmp_path):
    rec_dir = tmp_path / "rec"
    with DaemonProcess(tmp_path, sensor=RATE, record=f'[record]\ndir = "{rec_dir}"') as d:
        st = d.wait_ready()
        assert st["sensor"]["chip"] == "MPU-9250" and st["sensor"]["has_mag"]
        with d.subscriber(status=True) as sub:
            recs, statuses = collect_until(
                sub, lambda r, s: len(r) > 700 and len(s) > 0, proc=d.proc, status=True
            )
        # Every sample, in order, none lost, each a unit quaternion with a recent time.
        assert len(recs) > 700
        assert np.all(np.diff(recs["seq"].astype(np.int64)) == 1)
        assert np.all(np.diff(recs["t_ns"]) > 0)
        period = np.median(np.diff(recs["t_ns"]))
        assert period == pytest.approx(2e6, rel=0.05)
        assert np.allclose(np.linalg.norm(recs["quat"], axis=1), 1.0, atol=1e-9)
        assert np.all(recs["read_ns"] >= recs["t_ns"]) and np.all(recs["pub_ns"] >= recs["read_ns"])
        assert np.all(recs["attitude_std"] > 0) and not np.any(
            recs["flags"] & Status.NOT_INITIALISED
        )
        assert statuses and statuses[-1]["state"] == "ok"

        # The rate is counted over one status interval: on a starved machine an interval can end
        # with samples still in the chip's FIFO (the next one has them), so it is read until one
        # interval was not starved; a wrong rate would never match.
        rates = []
        for _ in range(8):
            st = d.status()
            rates.append(st["rate_hz"])
            if st["rate_hz"] == pytest.approx(500, rel=0.05):
                break
            time.sleep(0.6)
        assert st["rate_hz"] == pytest.approx(500, rel=0.05), rates
        assert st["io_errors"] == 0
        assert_no_sample_lost_but_to_overflow(st, d.log())
        assert set(st) >= {
            "uptime_s",
            "gyro_bias_rad_s",
            "attitude_std_rad",
            "recording",
            "cpu_percent",
        }
        assert st["recording"]["state"] == "recording"

        # Orientation at a time between two published estimates: SLERP between them.
        i = len(recs) - 50
        t_mid = int(recs["t_ns"][i]) + int((recs["t_ns"][i + 1] - recs["t_ns"][i]) * 0.3)
        q = d.control.orientation_at(t_mid)
        u = (t_mid - recs["t_ns"][i]) / (recs["t_ns"][i + 1] - recs["t_ns"][i])
        expect = rotation.slerp(recs["quat"][i], recs["quat"][i + 1], u)
        assert rotation.angle(q, expect) < 1e-9
        assert np.allclose(d.control.orientation_at(int(recs["t_ns"][i])), recs["quat"][i])
        with pytest.raises(ValueError, match="older"):
            d.control.orientation_at(int(recs["t_ns"][0]) - 60 * 10**9)

        # The terminal commands against the live daemon.
        env_cmd = [sys.executable, "-m", "service.cli"]
        out = subprocess.run(
            [*env_cmd, "listen", "--endpoint", d.pub, "-n", "3"],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr
        lines = out.stdout.strip().splitlines()
        assert len(lines) == 3 and all("yaw" in x and "q=[w" in x for x in lines)
        out = subprocess.run(
            [*env_cmd, "status", "--control", d.ctl],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr
        for word in ("rate", "dropped samples", "gyro bias", "attitude 1σ", "I/O errors", "uptime"):
            assert word in out.stdout

        code, took = d.stop(signal.SIGTERM)
        assert code == 0, d.log()
        assert took < 2.0
    # Finalised: the file has its summary, reads without a truncation warning.
    (path,) = _mcaps(rec_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rec = read_mcap(path)
    assert len(rec) > 700 and rec.mag is not None


def test_replay_of_the_recording_reproduces_the_live_estimates(tmp_path):
    rec_dir = tmp_path / "rec"
    with DaemonProcess(tmp_path, sensor=RATE, record=f'[record]\ndir = "{rec_dir}"') as d:
        d.wait_ready()
        with d.subscriber() as sub:
            live = collect(sub, 2.0)
        code, _ = d.stop(signal.SIGINT)
        assert code == 0, d.log()
    (path,) = _mcaps(rec_dir)
    written = read_estimates(path)
    rec = read_mcap(path)
    # Replay as `orient replay` does (a fresh filter with the parameters the daemon ran with, from
    # the sidecar, and the file's own time origin), in another chunking than the FIFO bursts.
    params = json.loads(path.with_suffix(".segment.json").read_text())["filter_state"]["params"]
    # the simulated MPU-9250 at 500 Hz, default low-pass rate/4 -> nearest 92 Hz (DLPF_CFG 2,
    # 3.9 ms in RM-MPU-9250A): the daemon predicts that far ahead, less half a sample interval
    assert params["predict_ahead_s"] == pytest.approx(3.9e-3 - 0.5 / 500.0)
    f = OrientationFilter(**params)
    parts = [
        f.update(
            rec.t[i : i + 777], rec.gyr[i : i + 777], rec.acc[i : i + 777], rec.mag[i : i + 777]
        )
        for i in range(0, len(rec), 777)
    ]
    quat = np.concatenate([p.quat for p in parts])
    np.testing.assert_array_equal(written["t_ns"], rec.meta["t_ns"])
    assert np.max(np.abs(quat - written["quat"])) < 1e-12
    std = np.concatenate([p.attitude_std for p in parts])
    assert np.max(np.abs(std - written["attitude_std"])) < 1e-12
    # And the live messages are those very estimates.
    # (The file is stamped with the wall clock; the live messages with the daemon's monotonic one.)
    idx = np.searchsorted(written["monotonic_ns"], live["t_ns"])
    assert np.all(written["monotonic_ns"][idx] == live["t_ns"])
    offset = written["t_ns"][0] - written["monotonic_ns"][0]
    assert abs(int(written["t_ns"][-1]) - time.time_ns()) < 60e9  # wall time, not since boot
    assert (
        offset
        == json.loads(path.with_suffix(".segment.json").read_text())["clock"][
            "monotonic_to_wall_ns"
        ]
    )
    assert np.max(np.abs(written["quat"][idx] - live["quat"])) < 1e-12
    # `orient replay` runs on it.
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "replay", str(path)],
        capture_output=True, text=True, timeout=120, cwd=REPO,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "final gyro bias" in out.stdout
    assert "filter parameters from the daemon's recording" in out.stdout


def test_rotated_segments_each_replay_exactly_from_their_sidecar(tmp_path):
    rec_dir = tmp_path / "rec"
    record = f'[record]\ndir = "{rec_dir}"\nrotate_s = 1.0\nflush_s = 0.25'
    with DaemonProcess(tmp_path, sensor=RATE, record=record) as d:
        d.wait_ready()
        d.wait_status(
            lambda st: st["recording"]["files"] >= 3 and st["recording"]["samples"] > 1000
        )
        assert d.stop()[0] == 0, d.log()
    paths = _mcaps(rec_dir)
    assert len(paths) >= 3
    total = 0
    last_t = None
    for p in paths:
        side = json.loads(p.with_suffix(".segment.json").read_text())
        assert side["format"] == "orient-imu segment" and side["sensor"]["chip"] == "MPU-9250"
        est, t_ns = replay_segment(p, chunk=333)
        written = read_estimates(p)
        np.testing.assert_array_equal(t_ns, written["t_ns"])
        assert np.max(np.abs(est.quat - written["quat"])) < 1e-12
        if last_t is not None:
            assert t_ns[0] > last_t  # segments continue one another
        last_t = t_ns[-1]
        total += len(t_ns)
    assert total > 1000


def test_recording_survives_sigkill_up_to_its_last_flush(tmp_path):
    rec_dir = tmp_path / "rec"
    with DaemonProcess(tmp_path, sensor=RATE, record=f'[record]\ndir = "{rec_dir}"') as d:
        d.wait_ready()
        # Killed once the daemon has said it flushed at least 1,000 samples: a flush after the
        # status that counted them (its file size grew), however long a starved machine takes.
        counted = d.wait_status(lambda st: st["recording"]["samples"] >= 1000)
        flushed = d.wait_status(lambda st: st["recording"]["bytes"] > counted["recording"]["bytes"])
        d.proc.kill()
        d.proc.wait()
    (path,) = _mcaps(rec_dir)
    assert path.stat().st_size >= flushed["recording"]["bytes"]  # what was flushed is there
    with pytest.warns(UserWarning, match="ends early"):
        rec = read_mcap(path)
    assert len(rec) >= counted["recording"]["samples"]
    est = read_estimates(path)
    assert len(est["t_ns"]) >= counted["recording"]["samples"]


def test_simulate_flag_prints_a_live_line(tmp_path):
    import selectors

    sock = tmp_path / "s"
    cmd = [
        sys.executable, "-m", "service.cli", "daemon", "--simulate", "--scenario", "static",
        "--endpoint", f"ipc://{sock}e", "--control", f"ipc://{sock}c",
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO
    )
    lines = []
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        end = time.monotonic() + 60
        while len([x for x in lines if "yaw" in x]) < 2 and time.monotonic() < end:
            if sel.select(timeout=1.0):
                lines.append(proc.stdout.readline())
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    lines = [x for x in lines + out.splitlines() if "yaw" in x]
    assert lines and "error vs truth" in lines[-1] and "Hz" in lines[-1]
    assert "level=info" in err and "sensor ready" in err


def test_the_first_live_line_comes_with_the_first_estimate(tmp_path):
    # Not a display period later: it is the line a user waits for. Its rate is not measured yet
    # (a status interval of 30 s here, so a starved machine cannot measure it first).
    import selectors

    cfg = tmp_path / "d.toml"
    cfg.write_text("[publish]\nstatus_interval_s = 30\n")
    sock = tmp_path / "s"
    cmd = [
        sys.executable, "-m", "service.cli", "daemon", "--simulate", "--config", str(cfg),
        "--endpoint", f"ipc://{sock}e", "--control", f"ipc://{sock}c",
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO
    )
    first = None
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        end = time.monotonic() + 60
        while first is None and time.monotonic() < end:
            if sel.select(timeout=1.0):
                line = proc.stdout.readline()
                first = line if "yaw" in line else None
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert first is not None, "no live line within 60 s"
    assert "... Hz" in first and " 0.0 Hz" not in first, first


def test_predict_ahead_follows_the_chip_delay_unless_configured():
    from service.daemon import predict_ahead_for

    desc = {"odr_hz": 200.0, "config": {"gyro_delay_s": 4.8e-3}}
    assert predict_ahead_for({}, desc) == pytest.approx(4.8e-3 - 2.5e-3)
    assert predict_ahead_for({"predict_ahead_s": 0.0}, desc) is None  # the [filter] table wins
    assert predict_ahead_for({}, {"odr_hz": 200.0, "config": {"gyro_delay_s": None}}) is None
    assert predict_ahead_for({}, {"odr_hz": 200.0, "config": None}) is None  # CAN: no chip config


def test_saturation_is_counted_in_the_status_logged_and_shown(tmp_path):
    # ~550 °/s peaks on a ±250 °/s gyro: the driver flags samples at the rail (2048).
    sensor = 'scenario = "fast-rotation"\nrate_hz = 500.0\ngyro_range_dps = 250.0'
    with DaemonProcess(tmp_path, sensor=sensor) as d:
        st = d.wait_ready()
        end = time.monotonic() + 15.0
        while st["saturated_samples"] == 0 and time.monotonic() < end:
            time.sleep(0.2)
            st = d.status()
        assert st["saturated_samples"] > 0, d.log()
        with d.subscriber() as sub:
            recs = collect(sub, 1.5)
        after = d.status()
        flagged = int(np.count_nonzero(recs["flags"] & Status.SATURATED))
        # The count is of the samples the subscriber sees flagged (it saw 1.5 s of them).
        assert 0 < flagged <= after["saturated_samples"] - st["saturated_samples"] + 50
        out = subprocess.run(
            [sys.executable, "-m", "service.cli", "status", "--control", d.ctl],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert "at a range limit (±250 °/s, ±16 g" in out.stdout, out.stdout
        # The live line (once a second here) is marked while saturation is recent.
        end = time.monotonic() + 5.0
        while "[SATURATED: " not in d.stdout_path.read_text() and time.monotonic() < end:
            time.sleep(0.2)
        assert d.stop()[0] == 0, d.log()
    warnings_ = [x for x in d.log().splitlines() if "sensor saturated" in x]
    # The first at once, then at most one every 10 s: one in a run this short.
    assert len(warnings_) == 1, d.log()
    line = warnings_[0]
    assert "level=warning" in line and "gyro_range_dps / accel_range_g" in line
    assert "gyro_range_dps=250.0" in line and "peak_gyro_dps=250.1" in line  # 32767 / 131 LSB
    shown = [x for x in d.stdout_path.read_text().splitlines() if "[SATURATED: " in x]
    assert shown and "tilt error vs truth" in shown[0], d.stdout_path.read_text()[-2000:]


def test_saturation_warnings_are_rate_limited_with_the_count_since_the_last(monkeypatch, caplog):
    import service.daemon as sd
    from service.config import DaemonConfig

    now = [100.0]
    monkeypatch.setattr(sd.time, "monotonic", lambda: now[0])
    d = sd.Daemon(DaemonConfig())
    d.sensor_desc = {"config": {"gyro_range_rad_s": np.deg2rad(250), "accel_range_m_s2": 156.9}}
    gyr, acc = np.full((4, 3), np.deg2rad(250.1)), np.zeros((4, 3))

    def batch(t, n_sat):
        now[0] = t
        d._count_saturated(np.arange(4) < n_sat, gyr, acc)
        return [r for r in caplog.records if r.name == "orient.daemon"]

    with caplog.at_level("WARNING", logger="orient.daemon"):
        assert batch(100.0, 0) == []
        logged = batch(100.5, 3)  # the first: at once
        assert len(logged) == 1 and logged[0].fields["samples"] == 3
        assert "raise [sensor] gyro_range_dps / accel_range_g" in logged[0].getMessage()
        assert logged[0].fields["gyro_range_dps"] == 250.0
        assert len(batch(103.0, 4)) == 1 and len(batch(110.0, 2)) == 1  # within 10 s: counted
        assert len(batch(110.4, 0)) == 1
        logged = batch(110.6, 0)  # 10 s on, nothing new in this batch: the 6 still owed
        assert len(logged) == 2 and logged[1].fields["samples"] == 6
        assert logged[1].fields["total"] == 9
        assert len(batch(125.0, 0)) == 2  # nothing owed: silent
    assert d.saturated_samples == 9


def test_bmi088_accelerometer_at_the_configured_address_is_read(monkeypatch):
    import drivers.errors
    from drivers.emulated import BMI088AccelModel, BMI088GyroModel, EmulatedBus, Motion
    from drivers.errors import ChipNotFound
    from service.config import parse_config
    from service.daemon import open_sensor

    acc = (1.0, -2.0, 9.5)
    bus = EmulatedBus()
    bus.add(BMI088GyroModel(Motion.still(acc=acc)))
    bus.add(BMI088AccelModel(Motion.still(acc=acc), address=0x19))  # SDO1 high
    monkeypatch.setattr(drivers.errors, "open_i2c_bus", lambda number: bus)
    table = {"type": "i2c", "chip": "bmi088", "rate_hz": 200.0}

    cfg = parse_config({"sensor": {**table, "accel_address": 0x19}})
    driver, _, desc = open_sensor(cfg)
    assert desc["address"] == 0x68 and desc["accel_address"] == 0x19
    bus.clock.advance(0.05)
    b = driver.read()
    assert len(b) > 3
    np.testing.assert_allclose(b.acc, np.tile(acc, (len(b), 1)), atol=0.01)
    driver.close()
    # Without the key the driver looks at 0x18, where nothing answers, and says which device.
    with pytest.raises(ChipNotFound, match=r"0x18.*accelerometer"):
        open_sensor(parse_config({"sensor": table}))


def test_the_hard_iron_estimate_learns_a_magnet_on_the_robot(tmp_path):
    # on by default in the daemon too (loaded with the other kernels when cached, as here): on
    # the `hard-iron` scenario (a magnet on the robot, turned about every axis) it declares the
    # magnet, converges to the generator's exact offset, and the status says so
    from replay import synthetic

    sensor = 'rate_hz = 200.0\nchip = "mpu9250"\nscenario = "hard-iron"'
    truth = synthetic.generate("hard-iron", seed=0).meta["truth"]["mag_offset_ut"][-1]

    def learned(st):
        hi = st["mag_hard_iron"]
        return bool(hi) and hi.get("h") is not None and np.linalg.norm(hi["h"] - truth) < 3.0

    with DaemonProcess(tmp_path, sensor=sensor) as d:
        st = d.wait_ready()
        assert st["mag_hard_iron"] is not None and not st["mag_hard_iron"].get("loading")
        st = d.wait_status(learned, timeout=120)
        hi = st["mag_hard_iron"]
        assert hi["converged"] and hi["heading_resets"] >= 1
        assert np.all(np.abs(np.array(hi["h"]) - truth) < 3 * np.array(hi["std"]) + 0.5)
        out = subprocess.run(
            [sys.executable, "-m", "service.cli", "status", "--control", d.ctl],
            capture_output=True, text=True, timeout=120, cwd=REPO,
        )  # fmt: skip
        assert out.returncode == 0 and "converged" in out.stdout, out.stdout
        assert d.stop()[0] == 0, d.log()


def test_the_hard_iron_estimate_joins_once_its_kernel_is_compiled(monkeypatch):
    # a first start: the kernel is not in numba's cache, so the filter starts without the
    # estimate, another process compiles it, and the estimator (seeded as the filter's was)
    # joins at a later batch, once
    from estimator import hard_iron
    from estimator.calibration.models import Calibration
    from service.daemon import HardIronWhenReady

    cal = Calibration(mag_hard_iron_ut=np.array([1.0, 2.0, 3.0]), mag_soft_iron=np.eye(3))
    f = OrientationFilter(calibration=cal)
    est = f.hard_iron
    assert est is not None and np.allclose(est.prior, 0.0)  # calibrated: a residual of 0
    monkeypatch.setattr(hard_iron, "kernel_is_cached", lambda: False)
    six = OrientationFilter()  # a chip without a magnetometer: nothing to compile, nothing joins
    assert HardIronWhenReady(six, has_mag=False).pending is None and six.hard_iron is not None
    join = HardIronWhenReady(f)
    monkeypatch.undo()  # the loading thread asks the real cache once the process is done
    assert f.hard_iron is None and join.pending is est
    assert join.ready.wait(120), "the kernel never became ready"
    assert join.poll(f) and f.hard_iron is est
    assert not join.poll(f) and f.hard_iron is est
    # cached: nothing to wait for, the filter keeps its estimator
    g = OrientationFilter()
    assert HardIronWhenReady(g).pending is None and g.hard_iron is not None
