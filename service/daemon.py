"""`orient daemon`: the estimation loop on the robot.

    driver.read() -> calibration -> OrientationFilter.update (the compiled kernel, one chunk per
    FIFO burst) -> PUB socket + history (+ recorder queue)

One thread polls the sensor at `poll_hz` and does all of the above; nothing on it waits for a
consumer (ZeroMQ drops for slow subscribers, the recorder has a bounded queue, the control socket
has its own thread). SIGTERM / SIGINT end the loop; the recording is finalised and the process
exits 0 within 2 s. Under systemd (Type=notify) it sends READY=1 once the sensor is initialised
and WATCHDOG=1 from the loop.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
from collections import deque
from dataclasses import asdict, is_dataclass

import numpy as np
import zmq

from drivers.batch import Flags
from drivers.units import G
from estimator import OrientationFilter, rotation
from service import kernels, message
from service.config import DaemonConfig
from service.logs import kv, setup_logging
from service.message import ESTIMATE_DTYPE, Status
from service.notify import Notifier
from service.publish import ControlServer, History, Publisher, json_default

__all__ = ["Daemon", "open_sensor", "run"]

log = logging.getLogger("orient.daemon")

_U32 = {s: np.uint32(int(s)) for s in Status}
_GAP = np.uint16(Flags.GAP)
_SATURATED = np.uint16(Flags.SATURATED)
DISPLAY_TTY_S = 0.1  # refresh of the live line on a terminal
DISPLAY_LINE_S = 1.0  # one line a second when stdout is not a terminal
SATURATION_LOG_S = 10.0  # saturation warnings: the first at once, then at most one this often
SATURATION_SHOW_S = 1.0  # the live line's [SATURATED] marker stays this long after the last one
CONTROL_CHECK_S = 0.5  # how often the loop checks that the control thread is alive


def load_calibration(cfg: DaemonConfig):
    """A function (gyr, acc, mag) -> corrected, or None without a calibration file.

    The filter's own `calibrated`: samples at the rail in the raw readings stay skipped.
    """
    path = cfg.calibration.file
    if path is None:
        return None
    from estimator.filter import calibrated
    from replay.calibration_file import load_calibration as _load

    try:
        cal = _load(path, cfg.calibration.sensor_id, cfg.calibration.force)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a calibration file ({exc})") from None
    params = OrientationFilter(**cfg.filter).params

    def apply(gyr, acc, mag):
        return calibrated(cal, params, gyr, acc, mag)

    apply.calibration = cal  # seeds the filter's hard-iron estimate
    return apply


def open_sensor(cfg: DaemonConfig):
    """(driver, simulated source or None, description dict). Touches the hardware."""
    s = cfg.sensor
    if s.type == "simulated":
        from service.simulate import build_simulated

        driver, source = build_simulated(s, cfg.mounting)
    elif s.type == "i2c":
        from drivers.errors import open_i2c_bus
        from drivers.i2c import REGISTRY

        cls = REGISTRY[s.chip].driver
        bus = open_i2c_bus(s.bus)
        # The BMI088's accelerometer is a second device; the config allows the key for it only.
        extra = {} if s.accel_address is None else {"accel_address": s.accel_address}
        driver = cls(
            bus,
            s.address,
            **extra,
            odr_hz=s.rate_hz,
            gyro_range_rad_s=np.deg2rad(s.gyro_range_dps),
            accel_range_m_s2=s.accel_range_g * G,
            lpf_hz=s.lpf_hz,
            mounting=cfg.mounting,
            retries=s.retries,
        )
        source = None
    else:  # can
        from drivers.can import CanImu

        driver = CanImu.open(
            _can_layout(s),
            interface=s.interface,
            channel=s.channel,
            mounting=cfg.mounting,
            **({} if s.interface in ("virtual", "udp_multicast") else {"bitrate": s.bitrate}),
        )
        source = None
    chip_cfg = getattr(driver, "config", None)
    odr = getattr(chip_cfg, "odr_hz", None) or s.rate_hz
    desc = {
        "type": s.type,
        "chip": (
            f"CAN {s.layout} on {s.interface}:{s.channel}"
            if s.type == "can"
            else getattr(driver, "chip_name", type(driver).__name__)
        ),
        "address": getattr(driver, "address", None),
        **({"accel_address": driver.accel_address} if hasattr(driver, "accel_address") else {}),
        "odr_hz": float(odr),
        "has_mag": bool(driver.has_mag),
        "config": _plain(chip_cfg),
    }
    if s.type == "simulated":
        desc["scenario"] = s.scenario
    return driver, source, desc


def _can_layout(s):
    from drivers.can import REGISTRY

    return REGISTRY[s.layout].from_spec(
        s.dbc_file and str(s.dbc_file), dict(s.signals), source_address=s.source_address
    )


def _plain(obj):
    if obj is None:
        return None
    if is_dataclass(obj):
        return json.loads(json.dumps(asdict(obj), default=str))
    return str(obj)


class Daemon:
    """The estimation loop and everything around it. `run()` returns the exit code."""

    def __init__(self, cfg: DaemonConfig, display: str = "auto") -> None:
        self.cfg = cfg.with_endpoints()
        self.display = display
        self._stop = False
        self.start_mono = time.monotonic()
        self.notifier = Notifier()
        # Counters the status reports (written by the loop, read by the control thread).
        self.samples = 0
        self.dropped_samples = 0
        self.sensor_gaps = 0
        self.out_of_order = 0
        self.hard_iron_join: HardIronWhenReady | None = None  # set once the loop starts
        self.read_errors = 0
        self.saturated_samples = 0  # samples the driver flagged SATURATED (a rail reached)
        self._sat_unlogged = 0  # of those, not yet in a log warning
        self._sat_peak = [0.0, 0.0]  # their largest axis |gyro| rad/s and |acc| m/s²
        self._next_sat_log = 0.0
        self._last_sat_mono: float | None = None
        self.seq = 0
        self.last_sample_mono: float | None = None
        self._last_rec = None
        self._reopens = 0
        self.degraded: str | None = "starting"
        self.stalls = 0
        self.rate_hz = 0.0
        self.rate_measured = False  # rate_hz is 0 until the first status interval
        self.cpu_percent = 0.0
        self.emulator_cpu_percent = None  # simulated: the emulated chip's share of cpu_percent
        self._latency_ns: deque[int] = deque(maxlen=2000)
        self._t0_ns: int | None = None
        self._last_t_ns: int | None = None

    # -- status --------------------------------------------------------------------------------

    @property
    def last_est(self) -> dict | None:
        r = self._last_rec
        if r is None:
            return None
        q = r["quat"]
        return {
            "t_ns": int(r["t_ns"]),
            "quat": q.tolist(),
            "euler_zyx_deg": rotation.to_euler(
                q, "ZYX", degrees=True, suppress_warnings=True
            ).tolist(),
            "gyro_bias": r["gyro_bias"].tolist(),
            "attitude_std": r["attitude_std"].tolist(),
            "rest": bool(r["flags"] & _U32[Status.REST]),
            "flags": int(r["flags"]),
        }

    def status(self) -> dict:
        now = time.monotonic()
        st = getattr(self.driver, "stats", None)
        regs = getattr(getattr(self.driver, "_regs", None), "stats", None)
        lat = np.array(self._latency_ns, dtype=np.float64)
        est = self.last_est or {}
        return {
            "state": "degraded" if self.degraded else "ok",
            "degraded_reason": self.degraded,
            "pid": os.getpid(),
            "uptime_s": round(now - self.start_mono, 3),
            "sensor": self.sensor_desc,
            "rate_hz": round(self.rate_hz, 2),
            "samples": self.samples,
            "dropped_samples": self.dropped_samples,
            "sensor_gaps": self.sensor_gaps,
            "out_of_order_samples": self.out_of_order,
            "stalls": self.stalls,
            "saturated_samples": self.saturated_samples,
            "last_sample_age_s": None
            if self.last_sample_mono is None
            else round(now - self.last_sample_mono, 4),
            "io_errors": self._io_errors(st, regs),
            "io_failures": int(getattr(st, "bus_failures", 0)) + self.read_errors,
            "driver": _plain(st),
            "quat": est.get("quat"),
            "euler_zyx_deg": est.get("euler_zyx_deg"),
            "gyro_bias_rad_s": est.get("gyro_bias"),
            "attitude_std_rad": est.get("attitude_std"),
            "mag_hard_iron": self._hard_iron_status(),
            "rest": est.get("rest"),
            "t_ns": est.get("t_ns"),
            "filter_counts": self.filter.counts,
            "read_to_publish_us": {
                "median": round(float(np.median(lat)) / 1e3, 1) if lat.size else None,
                "p99": round(float(np.percentile(lat, 99)) / 1e3, 1) if lat.size else None,
            },
            "cpu_percent": round(self.cpu_percent, 2),
            "emulator_cpu_percent": None
            if self.emulator_cpu_percent is None
            else round(self.emulator_cpu_percent, 2),
            "publish": {
                "endpoint": self.publisher.endpoint,
                "control": self.control.endpoint,
                "messages": self.publisher.sent,
                "dropped": self.publisher.would_block,
                "control_answered": self.control.answered,
                "control_refused": self.control.refused,
                "control_restarts": self.control.restarts,
            },
            "recording": None if self.recorder is None else self.recorder.info(),
        }

    def _io_errors(self, st, regs) -> int:
        """Failed transfers, each retry counted (I2C), or receive errors and bus-offs (CAN)."""
        if regs is not None:
            return int(regs.errors)
        n = sum(int(getattr(st, k, 0)) for k in ("recv_errors", "bus_off", "error_frames"))
        return n + self.read_errors

    # -- life ----------------------------------------------------------------------------------

    def _on_signal(self, signum, frame) -> None:
        self._stop = True

    def run(self) -> int:
        cfg = self.cfg
        setup_logging(cfg.service.log_format, cfg.service.log_level)
        # Other threads (control, recorder) hand the GIL back within 0.5 ms, not the default 5.
        sys.setswitchinterval(0.0005)
        # First of all, so that a stop during the start (compiling takes a while) is clean too.
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        calibrate = load_calibration(cfg)  # a bad file is a config error: before the hardware
        if cfg.record.dir is not None:
            from service.record import check_dir

            problem = check_dir(cfg.record.dir)
            if problem:
                log.error("record dir unusable", extra=kv(error=problem))
                print(f"orient daemon: [record] dir: {problem}", file=sys.stderr)
                return 2
        log.info("starting", extra=kv(config=cfg.source))  # the config is good
        self.filter = OrientationFilter(**cfg.filter)
        if not self._load_kernels():
            log.info("stopped before the sensor was opened")
            return 0
        from drivers.errors import DriverError

        try:
            self.driver, self.source, self.sensor_desc = open_sensor(cfg)
        except DriverError as exc:
            log.error("sensor start failed", extra=kv(error=str(exc)))
            print(f"orient daemon: sensor: {exc}", file=sys.stderr)
            return 1
        log.info("sensor ready", extra=kv(**{k: v for k, v in self.sensor_desc.items()}))
        self._filter_for_sensor(calibrate)
        self.period_ns = 1e9 / self.sensor_desc["odr_hz"]
        self.ctx = zmq.Context(io_threads=1)
        self.publisher = self.control = self.recorder = self.view = None
        try:
            self.publisher = Publisher(self.ctx, cfg.publish.endpoint, cfg.publish.send_hwm)
            cap = int(cfg.publish.history_s * self.sensor_desc["odr_hz"] * 1.2) + 64
            self.history = History(cap)
            self.control = ControlServer(self.ctx, cfg.publish.control, self.status, self.history)
            self.control.start()
            if cfg.publish.foxglove_port:
                from service.foxglove_view import FoxgloveView
                from service.record import noise_of

                self.view = FoxgloveView(
                    cfg.publish.foxglove_port,
                    frame_id=cfg.record.frame_id,
                    world=cfg.record.world,
                    mounting=self._mounting_matrix(),
                    **noise_of(self.filter.params, self.sensor_desc["odr_hz"]),
                )
                log.info("foxglove view", extra=kv(url=self.view.url))
            if cfg.record.dir is not None:
                from service.record import Recorder

                self.recorder = Recorder(cfg.record)
                self.recorder.start()
            self.faults = None
            if self.source is not None and cfg.sensor.faults:
                from service.simulate import FaultSchedule

                self.faults = FaultSchedule(cfg.sensor.faults, self.source, self.recorder)
            log.info(
                "publishing",
                extra=kv(endpoint=self.publisher.endpoint, control=self.control.endpoint),
            )
            self.notifier.ready(f"estimating from {self.sensor_desc['chip']}")
            try:
                self.filter.seed_hard_iron(getattr(calibrate, "calibration", None))
                self.hard_iron_join = HardIronWhenReady(self.filter, self.sensor_desc["has_mag"])
                code = self._loop(calibrate)
            except Exception as exc:
                log.exception("estimation loop failed", extra=kv(error=str(exc)))
                code = 1
        finally:
            self._shutdown()
        return code

    def _hard_iron_status(self) -> dict | None:
        """The estimate's status; {"loading": True} while it waits for its kernel; None if off."""
        if self.filter is not None and self.filter.hard_iron is not None:
            return self.filter.hard_iron.status
        join = self.hard_iron_join
        return {"loading": True} if join is not None and join.pending is not None else None

    def _filter_for_sensor(self, calibrate) -> None:
        """The filter for the opened sensor: the [filter] table with the sensor's
        accelerometer-bias prior (`acc_bias_prior_for`) and, unless the table sets it or it is
        refused, the compensation of its datasheet gyro delay (`predict_ahead_for`). The status's
        sensor entry says which prior, from where, and the delay compensated."""
        cfg = self.cfg
        prior = acc_bias_prior_for(cfg, calibrate, self.sensor_desc)
        kw = {**cfg.filter, "acc_bias_unmodelled_std_m_s2": prior.std_m_s2}
        ahead = predict_ahead_for(cfg.filter, self.sensor_desc)
        self.filter = None
        if ahead is not None:
            try:
                self.filter = OrientationFilter(**kw, predict_ahead_s=ahead)
                self.sensor_desc["predict_ahead_s"] = ahead
                log.info("gyro delay compensated", extra=kv(predict_ahead_s=ahead))
            except ValueError as exc:  # e.g. a max_gap_s shorter than the delay
                log.warning("gyro delay not compensated", extra=kv(error=str(exc)))
        if self.filter is None:
            self.filter = OrientationFilter(**kw)
        self.sensor_desc["acc_bias_prior"] = prior.as_dict()
        log.info("accelerometer bias prior", extra=kv(**prior.as_dict()))

    def _load_kernels(self) -> bool:
        """Load (on a first start: compile) the compiled kernels before the sensor is opened, so
        the first batch is not late; False if a stop was asked meanwhile (`service.kernels.load`:
        progress on stderr, SIGINT/SIGTERM answered at once instead of when the compiler is done)."""
        from estimator import lanes

        show = self.display == "on" or (
            self.display == "auto" and (sys.stderr.isatty() or self.cfg.sensor.type == "simulated")
        )
        show = show and not lanes.run_is_cached()  # loading takes ~1 s: no "compiling" line then

        def work(helpers: list) -> None:
            _compile_in_lanes(self.cfg.sensor, helpers)
            _warm_up(self.cfg.filter, self.cfg.sensor)

        took = kernels.load(
            work, "orient daemon", show,
            "first start only: ~20 s on 2 free cores; later starts load them in ~1 s",
            stopped=lambda: self._stop,
        )  # fmt: skip
        if took is None:
            return False
        log.info("kernels ready", extra=kv(load_s=round(took, 2)))
        return True

    def _shutdown(self) -> None:
        t0 = time.monotonic()
        self.notifier.stopping()
        try:
            self.driver.close()
        except Exception as exc:  # closing is best effort
            log.warning("driver close failed", extra=kv(error=str(exc)))
        if self.recorder is not None:
            self.recorder.stop(timeout=1.2)
        if self.control is not None:
            self.control.stop()
        if self.publisher is not None:
            self.publisher.close()
        if self.view is not None:
            self.view.close()
        self.ctx.destroy(linger=0)  # closes what is left (never waits, even after a failed start)
        if self.display != "off" and sys.stdout.isatty():
            sys.stdout.write("\n")
        log.info(
            "stopped",
            extra=kv(samples=self.samples, shutdown_s=round(time.monotonic() - t0, 3)),
        )
        self.notifier.close()

    # -- the loop ------------------------------------------------------------------------------

    def _loop(self, calibrate) -> int:
        cfg = self.cfg
        poll_s = 1.0 / cfg.sensor.poll_hz
        stall_s = cfg.service.stall_s
        status_s = cfg.publish.status_interval_s
        wd_s = self.notifier.watchdog_s / 2 if self.notifier.watchdog_s else None
        tty = sys.stdout.isatty()
        show = self.display == "on" or (
            self.display == "auto" and (tty or cfg.sensor.type == "simulated")
        )
        display_s = DISPLAY_TTY_S if tty else DISPLAY_LINE_S
        now = time.monotonic()
        next_poll = now
        next_status = now + status_s
        next_wd = now
        next_display = now + display_s
        shown_live = False
        last_status_samples, last_status_t, last_cpu = 0, now, time.process_time()
        last_emu_ns = 0
        self.last_sample_mono = now
        from drivers.errors import DriverError

        failing = 0  # reads failed in a row
        next_check, control_ok = now + CONTROL_CHECK_S, True
        next_fail_log = now
        while not self._stop:
            if self.faults is not None:
                self.faults.poll()
            try:
                batch = self.driver.read()
            except (DriverError, OSError) as exc:
                self.read_errors += 1
                failing += 1
                batch = None
                if time.monotonic() >= next_fail_log:  # at most a line a second, with the count
                    log.error("sensor read failed", extra=kv(error=str(exc), in_a_row=failing))
                    next_fail_log = time.monotonic() + 1.0
                # Back off (10 ms doubling to 0.5 s) on errors the driver did not recover from,
                # e.g. an adapter gone (ENODEV): no busy loop, and the next poll tries again.
                next_poll = max(next_poll, time.monotonic() + min(0.5, 0.01 * 2 ** (failing - 1)))
            else:
                if failing:
                    log.info("sensor reads again", extra=kv(after_failures=failing))
                failing, next_fail_log = 0, time.monotonic()
            now = time.monotonic()
            if batch is not None and len(batch):
                self._process(batch, calibrate)
                self.last_sample_mono = now
                if self.degraded:
                    log.info("sensor data back", extra=kv(after=self.degraded))
                    self.degraded = None
            elif now - self.last_sample_mono > stall_s and self.degraded is None:
                self.stalls += 1
                self.degraded = f"no data for {now - self.last_sample_mono:.2f} s"
                log.warning(
                    "sensor stalled", extra=kv(stalled_s=round(now - self.last_sample_mono, 3))
                )
                self._publish_status()
            elif self.degraded == "starting" and now - self.start_mono > 5.0:
                self.degraded = "no data since start"
            if now >= next_check:
                control_ok = self._watch_control()
                next_check = now + CONTROL_CHECK_S
            if wd_s is not None and now >= next_wd and control_ok:
                # A control socket that is down and cannot be bound again stops the pings:
                # systemd's watchdog then restarts the whole daemon.
                self.notifier.watchdog()
                next_wd = now + wd_s
            if now >= next_status:
                dt = now - last_status_t
                self.rate_hz = (self.samples - last_status_samples) / dt
                self.rate_measured = True
                cpu = time.process_time()
                self.cpu_percent = 100.0 * (cpu - last_cpu) / dt
                if self.source is not None:
                    emu_ns = self.source.bus.cpu_ns
                    self.emulator_cpu_percent = 100.0 * (emu_ns - last_emu_ns) / 1e9 / dt
                    last_emu_ns = emu_ns
                last_status_samples, last_status_t, last_cpu = self.samples, now, cpu
                self._publish_status()
                next_status = now + status_s
            # the first estimate is shown as soon as it exists (not up to a second later):
            # it is the line a user waits for; then one every display_s
            if show and (now >= next_display or (not shown_live and self._estimating())):
                self._show(tty)
                shown_live = shown_live or self._estimating()
                next_display = now + display_s
            next_poll += poll_s
            delay = next_poll - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -poll_s:
                next_poll = time.monotonic()  # fell behind: do not try to catch up in a burst
        log.info("stop requested")
        return 0

    def _watch_control(self) -> bool:
        """Restart the control thread if it died (logged); False while it cannot be restarted."""
        ctl = self.control
        if ctl.alive:
            return True
        log.error("control socket thread died; restarting it", extra=kv(endpoint=ctl.endpoint))
        try:
            ctl.restart()
        except Exception as exc:  # any failure to bind again is the same to us
            log.error("control socket restart failed", extra=kv(error=str(exc)))
            self.degraded = self.degraded or "control socket down"
            return False
        log.info("control socket restarted", extra=kv(restarts=ctl.restarts))
        return True

    def _process(self, batch, calibrate) -> None:
        t_ns = batch.t_ns
        gyr, acc, mag = batch.gyr, batch.acc, batch.mag
        dflags = batch.flags
        last = self._last_t_ns if self._last_t_ns is not None else np.iinfo(np.int64).min
        before = np.maximum.accumulate(np.concatenate([[last], t_ns[:-1]]))
        if np.any(t_ns <= before):
            # The filter's time must increase strictly (and so must the recording's, or no
            # replay takes it): a sample at or before one already used is dropped, counted.
            keep = t_ns > before
            self.out_of_order += int((~keep).sum())
            if not keep.any():
                return
            t_ns, gyr, acc, dflags = t_ns[keep], gyr[keep], acc[keep], dflags[keep]
            mag = None if mag is None else mag[keep]
        self._count_saturated((dflags & _SATURATED) != 0, gyr, acc)
        if calibrate is not None:
            gyr, acc, mag = calibrate(gyr, acc, mag)
        n = t_ns.shape[0]
        rec = self.recorder
        if self.hard_iron_join is not None and self.hard_iron_join.poll(self.filter):
            if rec is not None and self._t0_ns is not None:
                rec.rotate_due.set()  # a new segment from here: its sidecar holds the estimate
        if self._t0_ns is None:
            self._t0_ns = int(t_ns[0])
            if rec is not None:
                rec.submit_segment(self.filter.state, self._t0_ns, self._segment_meta())
        elif rec is not None and rec.rotate_due.is_set():
            rec.rotate_due.clear()
            rec.submit_segment(self.filter.state, self._t0_ns, self._segment_meta())
        t = (t_ns - np.int64(self._t0_ns)).astype(np.float64) / 1e9
        est = self.filter.update(t, gyr, acc, mag)
        rate = gyr - est.gyro_bias

        # Lost samples: spacing well beyond the chip's period (FIFO overflow, reset, stall).
        prev = self._last_t_ns if self._last_t_ns is not None else int(t_ns[0])
        dt = np.empty(n)
        dt[0] = t_ns[0] - prev
        dt[1:] = t_ns[1:] - t_ns[:-1]
        lost = np.rint(dt * (1.0 / self.period_ns)) - 1.0
        big = lost >= 2.0
        gap = big | ((dflags & _GAP) != 0)
        if big.any():
            self.dropped_samples += int(lost[big].sum())
        self.sensor_gaps += int(np.count_nonzero(gap))
        self._last_t_ns = int(t_ns[-1])

        flags = message.wire_flags(est.flags, est.rest, dflags)
        reopens = getattr(getattr(self.driver, "stats", None), "reopens", 0)
        if reopens != self._reopens:  # a CAN interface reopened (bus-off) since the last batch
            self._reopens = reopens
            flags[0] |= _U32[Status.RECOVERED] | _U32[Status.SENSOR_GAP]
        if gap.any():
            flags[gap] |= _U32[Status.SENSOR_GAP]
        if not est.quat[-1, 0] == est.quat[-1, 0] or not est.quat[0, 0] == est.quat[0, 0]:
            flags[np.isnan(est.quat[:, 0])] |= _U32[Status.NOT_INITIALISED]
        if rec is not None and rec.failed:
            flags |= _U32[Status.RECORDING_FAILED]

        out = np.empty(n, ESTIMATE_DTYPE)
        out["version"] = message.VERSION
        out["reserved"] = 0
        out["flags"] = flags
        out["seq"] = np.arange(self.seq, self.seq + n, dtype=np.uint64)
        out["t_ns"] = t_ns
        out["read_ns"] = batch.host_time_ns
        out["quat"] = est.quat
        out["rate"] = rate
        out["gyro_bias"] = est.gyro_bias
        out["attitude_std"] = est.attitude_std
        pub_ns = time.monotonic_ns()
        out["pub_ns"] = pub_ns
        self.publisher.send(message.TOPIC, out.data)
        self._latency_ns.append(pub_ns - batch.host_time_ns)
        self.seq += n
        self.samples += n
        self.history.append(t_ns, est.quat)
        if self.view is not None:
            self.view.publish(
                int(t_ns[-1]), est.quat[-1], est.attitude_std[-1], rate[-1], acc[-1],
                est.gyro_bias[-1],
            )  # fmt: skip
        if rec is not None:
            rec.submit(t_ns, gyr, acc, mag, est.quat, est.attitude_std, rate)
        self._last_rec = out[-1]  # the status and the display derive their fields from it

    def _count_saturated(self, sat: np.ndarray, gyr: np.ndarray, acc: np.ndarray) -> None:
        """Count a batch's saturated samples (`sat`, bool (N,)); warn the first time, then at
        most every SATURATION_LOG_S with the count since the last warning.

        With the filter's default gyro_range_rad_s / acc_range_m_s2 (2000 °/s, 16 g: wider than
        a chip set to less) these samples are used as clipped: the estimate degrades instead of
        going blind, and this warning is how the operator hears of it.
        """
        now = time.monotonic()
        if sat.any():
            count = int(np.count_nonzero(sat))
            self.saturated_samples += count
            self._sat_unlogged += count
            # The largest axis values say which of the two sensors is at its rail.
            peak = self._sat_peak
            peak[0] = max(peak[0], float(np.nanmax(np.abs(gyr[sat]), initial=0.0)))
            peak[1] = max(peak[1], float(np.nanmax(np.abs(acc[sat]), initial=0.0)))
            self._last_sat_mono = now
        if self._sat_unlogged and now >= self._next_sat_log:
            self._log_saturation(now)

    def _log_saturation(self, now: float) -> None:
        cfg = self.sensor_desc.get("config") or {}
        fields = {"samples": self._sat_unlogged, "total": self.saturated_samples}
        if cfg.get("gyro_range_rad_s"):
            fields["gyro_range_dps"] = round(float(np.rad2deg(cfg["gyro_range_rad_s"])), 1)
        if cfg.get("accel_range_m_s2"):
            fields["accel_range_g"] = round(cfg["accel_range_m_s2"] / G, 2)
        fields["peak_gyro_dps"] = round(float(np.rad2deg(self._sat_peak[0])), 1)
        fields["peak_accel_g"] = round(self._sat_peak[1] / G, 2)
        log.warning(
            "sensor saturated: the gyro or accelerometer is at its range limit, the orientation "
            "is degraded; raise [sensor] gyro_range_dps / accel_range_g",
            extra=kv(**fields),
        )
        self._sat_unlogged, self._sat_peak = 0, [0.0, 0.0]
        self._next_sat_log = now + SATURATION_LOG_S

    def _mounting_matrix(self) -> list:
        from drivers.mounting import parse_mounting

        return parse_mounting(self.cfg.mounting).tolist()

    def _segment_meta(self) -> dict:
        cal = self.cfg.calibration.file
        return {
            "sensor": self.sensor_desc,
            "calibration": None if cal is None else str(cal),
            "mounting": _plain(self.cfg.mounting) if self.cfg.mounting is not None else None,
            "mounting_matrix": self._mounting_matrix(),  # v_body = R v_sensor; /tf_static too
            "note": "/imu/data_raw: calibrated samples in the sensor's axes (before mounting); "
            "the mounting is /tf_static base_link -> frame_id",
        }

    def _publish_status(self) -> None:
        try:
            payload = json.dumps(self.status(), default=json_default).encode()
        except Exception as exc:  # a status bug must not end estimation
            log.exception("status failed", extra=kv(error=str(exc)))
            return
        self.publisher.send(message.STATUS_TOPIC, payload)

    def _estimating(self) -> bool:
        """Whether the filter has given an orientation (it has none before a usable
        accelerometer sample)."""
        r = self._last_rec
        return r is not None and bool(np.isfinite(r["quat"]).all())

    def _show(self, tty: bool) -> None:
        est = self.last_est
        if est is None:
            line = f"orient daemon: waiting for samples ({self.degraded or 'ok'})"
        else:
            yaw, pitch, roll = est["euler_zyx_deg"]
            w, x, y, z = est["quat"]
            bias = np.rad2deg(est["gyro_bias"])
            std = np.rad2deg(est["attitude_std"])
            line = (
                f"t={time.monotonic() - self.start_mono:7.1f}s  yaw {yaw:7.2f}°  pitch {pitch:6.2f}°  "
                f"roll {roll:7.2f}°  q=[{w:+.3f} {x:+.3f} {y:+.3f} {z:+.3f}]  "
                f"bias {bias[0]:+.2f} {bias[1]:+.2f} {bias[2]:+.2f} °/s  "
                f"1σ {max(std):.2f}°  "
                + (f"{self.rate_hz:6.1f} Hz" if self.rate_measured else "   ... Hz")
            )
            if self.source is not None:
                from replay.metrics import error_angles

                err = error_angles(np.asarray([est["quat"]]), self.source.truth(est["t_ns"])[None])
                if self.sensor_desc["has_mag"]:
                    line += f"  error vs truth {np.rad2deg(err['total'][0]):5.2f}°"
                else:  # without a magnetometer the heading is free: compare the tilt
                    line += f"  tilt error vs truth {np.rad2deg(err['inclination'][0]):5.2f}°"
            if self.degraded:
                line += f"  [DEGRADED: {self.degraded}]"
            last_sat = self._last_sat_mono
            if last_sat is not None and time.monotonic() - last_sat < SATURATION_SHOW_S:
                line += f"  [SATURATED: {self.saturated_samples} samples]"
            if self.recorder is not None and self.recorder.failed:
                line += "  [recording failed]"
        try:
            if tty:
                sys.stdout.write("\r" + line + "\x1b[K")
            else:
                sys.stdout.write(line + "\n")
            sys.stdout.flush()
        except (BlockingIOError, BrokenPipeError):
            pass


def acc_bias_prior_for(cfg: DaemonConfig, calibrate, desc: dict):
    """The opened sensor's accelerometer-bias prior (`replay.sensor_prior`): the [filter]
    table's, the calibration file's, the chip's datasheet figure, or the default. A simulated
    sensor gets the default: its errors are the synthetic model's, not its chip's datasheet's."""
    from replay import sensor_prior

    chip = None if cfg.sensor.type == "simulated" else desc.get("chip")
    return sensor_prior.resolve(
        cfg.filter,
        getattr(calibrate, "calibration", None),
        None,
        chip=chip,
        calibration_source=cfg.calibration.file,
    )


def predict_ahead_for(filter_params: dict, desc: dict) -> float | None:
    """The filter's predict_ahead_s for the opened sensor: its datasheet gyro delay less half a
    sample interval, unless the [filter] table sets it (None: keep the filter as configured)."""
    delay = (desc.get("config") or {}).get("gyro_delay_s")
    if "predict_ahead_s" in filter_params or delay is None:
        return None
    from replay.delay import suggested_predict_ahead_s

    return suggested_predict_ahead_s(delay, 1.0 / float(desc["odr_hz"]))


class HardIronWhenReady:
    """The online hard-iron estimate, in the filter from the first sample when its kernel is in
    numba's cache (`_warm_up` loaded it), else once compiled.

    Compiling it is ~17 CPU-s, which a first start (or the first after an update of its sources)
    would add before its first live line, or, at the first batch, as a stall the chip's FIFO
    overflows in. So then the filter starts without it (its output is the same until the estimate
    declares a magnet: `estimator.hard_iron`), a second process compiles the kernel into the cache,
    a thread here loads it (~0.5 s; the loop keeps running), and `poll`, called before each batch,
    hands the estimator (seeded as the filter's was) to the filter: it starts from that batch."""

    def __init__(self, filt: OrientationFilter, has_mag: bool = True) -> None:
        import threading

        from estimator import hard_iron

        self.pending = None
        self.ready = threading.Event()
        if filt.hard_iron is None or not has_mag or hard_iron.kernel_is_cached():
            return  # off, never called (no magnetometer), or loaded by `_warm_up`
        self.pending, filt.hard_iron = filt.hard_iron, None
        log.info("hard-iron estimate waits for its kernel (compiled in another process)")
        threading.Thread(target=self._load, name="orient-hard-iron", daemon=True).start()

    def _load(self) -> None:
        from estimator import hard_iron

        try:
            # a compile in this process would hold the GIL for seconds
            kernels.wait(kernels.compile_hard_iron([]))
            if not hard_iron.kernel_is_cached():
                raise RuntimeError("the compiling process left no kernel in numba's cache")
            hard_iron.warm()
        except Exception as exc:  # the filter goes on without the estimate
            log.warning("hard-iron estimate unavailable", extra=kv(error=str(exc)))
            return
        self.ready.set()

    def poll(self, filt: OrientationFilter) -> bool:
        """Hand the estimator to the filter if its kernel is loaded; True when it joins now."""
        if self.pending is None or not self.ready.is_set():
            return False
        filt.hard_iron, self.pending = self.pending, None
        log.info("hard-iron estimate joined")
        return True


def _warm_up(params: dict, sensor=None) -> None:
    """Load the compiled kernels now, so the first real batch is not late: the filter's, the
    hard-iron estimate's if cached (else `HardIronWhenReady`), and, for a simulated sensor, the
    rotation kernels its scenario and the live line's error use."""
    from estimator import hard_iron

    if hard_iron.kernel_is_cached():  # ~0.5 s (which chips have a magnetometer shows on opening)
        hard_iron.warm()
    f = OrientationFilter(**params, hard_iron=False)
    t = np.array([0.0, 0.005])
    g = np.zeros((2, 3))
    a = np.tile([0.0, 0.0, 9.81], (2, 1))
    f.update(t, g, a, None)
    f.update(t + 0.01, g, a, np.tile([20.0, 0.0, -40.0], (2, 1)))
    if sensor is not None and sensor.type == "simulated":
        warm_simulated(sensor.scenario, sensor.seed)


def warm_simulated(scenario: str, seed: int) -> None:
    """Load (or compile) the rotation kernels a simulated sensor's scenario and the live line's
    error use; none of them is the filter's."""
    from replay import synthetic
    from replay.metrics import error_angles

    rec = synthetic.generate(scenario, seed=seed, duration_s=1.0)
    error_angles(rec.quat[:1], rec.quat[1:2])  # as the live line and the truth beside it
    rotation.to_euler(rec.quat[0], "ZYX", degrees=True)
    rotation.slerp(rec.quat[0], rec.quat[1], 0.5)
    rotation.conjugate(rotation.from_matrix(np.eye(3)))  # the mounting


def _compile_in_lanes(sensor, helpers: list) -> None:
    """On a first start: the filter's kernel in two processes at once
    (`service.kernels.compile_in_lanes`); the second then compiles, for a simulated sensor, the
    rotation kernels (`warm_simulated`). Nothing on a later start."""
    simulated = sensor is not None and sensor.type == "simulated"
    kernels.compile_in_lanes(
        helpers,
        then="from service.daemon import warm_simulated as w; "
        "sys.argv[1] and w(sys.argv[1], int(sys.argv[2]))",
        args=(sensor.scenario, str(sensor.seed)) if simulated else ("", "0"),
    )


def run(cfg: DaemonConfig, display: str = "auto") -> int:
    return Daemon(cfg, display).run()
