"""`orient listen` and `orient status`: the daemon seen from a terminal."""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from drivers.units import G
from service.client import Control, DaemonUnavailable, Subscriber
from service.message import Status

__all__ = ["format_status", "listen", "show_status"]


def _hard_iron(hi) -> str:
    """The learned magnetometer offset with its 1σ (the magnetometer's unit), or why not."""
    if not hi:
        return "off"
    if hi.get("loading"):
        return "waiting for its kernel (a first start compiles it in another process)"
    if hi["h"] is None:
        return "no magnetometer sample yet"
    h = ", ".join(f"{v:+.2f}±{s:.2f}" for v, s in zip(hi["h"], hi["std"], strict=True))
    state = "converged" if hi["converged"] else "learning (turn the robot)"
    return f"[{h}] {state}"


def _flag_names(flags: int) -> str:
    names = [s.name.lower() for s in Status if flags & s and s.name]
    return ",".join(names)


def listen(endpoint: str | None, count: int | None, timeout: float, refresh_s: float) -> int:
    """Print the live orientation: yaw/pitch/roll (intrinsic ZYX) and the quaternion.

    Only fresh samples are shown: the rotation code is loaded before subscribing (messages would
    queue while it loads), and what queued while a line was printed is skipped to the newest.
    """
    from estimator import rotation  # imported (and its kernel loaded) before subscribing

    rotation.to_euler(np.array([1.0, 0.0, 0.0, 0.0]), "ZYX", degrees=True)
    tty = sys.stdout.isatty()
    shown = 0
    last = 0.0
    with Subscriber(endpoint) as sub:
        while count is None or shown < count:
            got = _newest(sub, timeout)
            if got is None:
                if shown == 0:
                    raise DaemonUnavailable(
                        f"no estimates from {sub.endpoint} in {timeout:g} s: is `orient daemon` running?"
                    )
                print(f"\nno estimates for {timeout:g} s", file=sys.stderr)
                return 1
            _, recs = got
            now = time.monotonic()
            if count is None and now - last < refresh_s:
                continue
            last = now
            r = recs[-1]
            yaw, pitch, roll = rotation.to_euler(
                r["quat"], "ZYX", degrees=True, suppress_warnings=True
            )
            w, x, y, z = r["quat"]
            latency_ms = (time.monotonic_ns() - int(r["read_ns"])) / 1e6
            line = (
                f"t={int(r['t_ns']) / 1e9:12.3f}s  yaw {yaw:8.2f}°  pitch {pitch:7.2f}°  "
                f"roll {roll:8.2f}°  q=[w {w:+.4f}, x {x:+.4f}, y {y:+.4f}, z {z:+.4f}]  "
                f"seq {int(r['seq'])}  {latency_ms:5.2f} ms"
            )
            flags = int(r["flags"]) & ~int(Status.REST)
            if flags:
                line += f"  [{_flag_names(flags)}]"
            if tty and count is None:
                sys.stdout.write("\r" + line + "\x1b[K")
                sys.stdout.flush()
            else:
                print(line, flush=True)
            shown += 1
    return 0


def _newest(sub: Subscriber, timeout: float):
    """The next estimate message, or the newest of those already queued (None on timeout, s)."""
    got = None
    while True:
        nxt = sub.recv(timeout if got is None else 0.0)
        if nxt is None:
            return got
        if nxt[0] == "estimate":
            got = nxt


def _vec(v, scale=1.0, fmt="{:+.4f}") -> str:
    if v is None:
        return "-"
    return " ".join(fmt.format(x * scale) for x in v)


def _saturated(count: int | None, chip: dict) -> str:
    """Samples at a range limit, with the ranges the chip was set to (what to raise)."""
    if count is None:
        return "-"
    ranges = []
    if chip.get("gyro_range_rad_s"):
        ranges.append(f"±{np.rad2deg(chip['gyro_range_rad_s']):g} °/s")
    if chip.get("accel_range_m_s2"):
        ranges.append(f"±{chip['accel_range_m_s2'] / G:.3g} g")
    text = f"{count:,} samples"
    if count and ranges:
        text += f" at a range limit ({', '.join(ranges)}: raise gyro_range_dps / accel_range_g)"
    elif ranges:
        text += f" (ranges {', '.join(ranges)})"
    return text


def format_status(st: dict) -> str:
    """The status dict as a few aligned lines."""
    rec = st.get("recording")
    sensor = st.get("sensor") or {}
    pub = st.get("publish") or {}
    lat = st.get("read_to_publish_us") or {}
    rows = [
        (
            "state",
            st["state"] + (f" ({st['degraded_reason']})" if st.get("degraded_reason") else ""),
        ),
        ("uptime", f"{st['uptime_s']:.1f} s (pid {st['pid']})"),
        (
            "sensor",
            f"{sensor.get('chip')} ({sensor.get('type')}), ODR {sensor.get('odr_hz', 0):g} Hz"
            + (", with magnetometer" if sensor.get("has_mag") else ""),
        ),
        ("rate", f"{st['rate_hz']:.1f} Hz, {st['samples']:,} samples"),
        (
            "dropped samples",
            f"{st['dropped_samples']:,} in {st['sensor_gaps']:,} gaps; stalls {st['stalls']}",
        ),
        ("I/O errors", f"{st['io_errors']} (failed after retries: {st['io_failures']})"),
        ("saturated", _saturated(st.get("saturated_samples"), sensor.get("config") or {})),
        (
            "last sample",
            "-"
            if st["last_sample_age_s"] is None
            else f"{st['last_sample_age_s'] * 1e3:.0f} ms ago",
        ),
        ("orientation q", _vec(st.get("quat"))),
        ("yaw pitch roll °", _vec(st.get("euler_zyx_deg"), fmt="{:+.2f}")),
        ("gyro bias °/s", _vec(st.get("gyro_bias_rad_s"), np.rad2deg(1.0), "{:+.3f}")),
        ("attitude 1σ °", _vec(st.get("attitude_std_rad"), np.rad2deg(1.0), "{:.3f}")),
        ("mag hard iron", _hard_iron(st.get("mag_hard_iron"))),
        ("at rest", str(st.get("rest"))),
        ("read->publish", f"median {lat.get('median')} µs, p99 {lat.get('p99')} µs"),
        ("CPU", f"{st['cpu_percent']:.1f} % of one core"),
        ("publishing", f"{pub.get('endpoint')} ({pub.get('messages')} messages)"),
        ("control", str(pub.get("control"))),
    ]
    if rec is None:
        rows.append(("recording", "off"))
    else:
        text = f"{rec['state']}: {rec['file']} ({rec['samples']:,} samples, {rec['files']} files)"
        if rec.get("error"):
            text += f"; error: {rec['error']}"
        if rec.get("dropped_batches"):
            text += f"; {rec['dropped_batches']} batches not recorded (disk too slow)"
        rows.append(("recording", text))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def show_status(endpoint: str | None, as_json: bool, timeout: float) -> int:
    with Control(endpoint, timeout=timeout) as ctl:
        st = ctl.status()
    if as_json:
        print(json.dumps(st, indent=2))
    else:
        print(format_status(st))
    return 0 if st["state"] == "ok" else 1
