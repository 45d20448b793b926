"""The daemon at 1 kHz simulated input: its CPU use and the read-to-publication latency.

    python benchmarks/daemon.py [--rate 1000] [--seconds 20] [--poll 100] [--record] [--json OUT]

Starts `orient daemon --simulate` as a subprocess (an emulated MPU-6050 on the emulated I2C bus,
real time), subscribes to its PUB socket in this process and, for `--seconds` after a warm-up:

- latency: for every message, this process's receive time minus the `read_ns` the daemon put in
  it (when the driver read the batch from the chip), both CLOCK_MONOTONIC: median and p99 over
  messages; also the daemon's own share (`pub_ns - read_ns`, before ZeroMQ);
- CPU: the daemon process's utime + stime (all its threads, /proc/PID/stat) over the window, as
  a percentage of one core; and how much of it the chip emulator itself took (which a robot
  spends in the kernel's I2C driver instead).

Targets (issue 6): under 15 % of one core, p99 under 2 ms. The machine has 2 cores shared with
other work, so figures vary from run to run; the report prints the load average beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path, and its `drivers.py` would shadow
# the `drivers` package (the import of service.client failed): drop the folder, and put the
# checkout it is in first, so the code measured is this checkout's.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [os.path.dirname(_HERE)] + [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

import numpy as np

from service.client import Control, Subscriber


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    utime, stime = int(fields[11]), int(fields[12])
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


def run(
    rate: float, seconds: float, poll: float, record: bool, nice: int = 0, warmup: float = 3.0
) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        pub, ctl = f"ipc://{tmp}/estimate.sock", f"ipc://{tmp}/control.sock"
        cfg = Path(tmp) / "bench.toml"
        cfg.write_text(
            f'[sensor]\ntype = "simulated"\nrate_hz = {rate}\npoll_hz = {poll}\n'
            f'[publish]\nendpoint = "{pub}"\ncontrol = "{ctl}"\n'
            + (f'[record]\ndir = "{tmp}/rec"\n' if record else "")
        )
        cmd = [sys.executable, "-m", "service.cli", "daemon", "--config", str(cfg)]
        proc = subprocess.Popen(
            [*cmd, "--display", "off"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=(lambda: os.nice(nice)) if nice else None,  # the unit file's Nice=-5
        )
        try:
            with Control(ctl) as c:
                c.wait_ready(30)
                with Subscriber(pub) as sub:
                    end_warm = time.monotonic() + warmup
                    while time.monotonic() < end_warm:
                        sub.recv(1.0)
                    cpu0, wall0 = _cpu_s(proc.pid), time.monotonic()
                    emu0 = c.status().get("emulator_cpu_percent")
                    lat, inside, sizes = [], [], []
                    seqs = []
                    while time.monotonic() - wall0 < seconds:
                        got = sub.recv(1.0)
                        now = time.monotonic_ns()
                        if got is None:
                            raise RuntimeError("the daemon stopped publishing")
                        _, recs = got
                        lat.append(now - int(recs["read_ns"][-1]))
                        inside.append(int(recs["pub_ns"][-1]) - int(recs["read_ns"][-1]))
                        sizes.append(len(recs))
                        seqs.append((int(recs["seq"][0]), int(recs["seq"][-1])))
                    cpu1, wall1 = _cpu_s(proc.pid), time.monotonic()
                    st = c.status()
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
    lat_us = np.array(lat) / 1e3
    inside_us = np.array(inside) / 1e3
    received = sum(b - a + 1 for a, b in seqs)
    expected = seqs[-1][1] - seqs[0][0] + 1
    return {
        "rate_hz": rate,
        "poll_hz": poll,
        "record": record,
        "nice": nice,
        "seconds": round(wall1 - wall0, 2),
        "messages": len(lat),
        "samples_per_message": float(np.mean(sizes)),
        "samples_received": received,
        "samples_missing": expected - received,
        "cpu_percent_one_core": round(100 * (cpu1 - cpu0) / (wall1 - wall0), 2),
        "emulator_cpu_percent": st.get("emulator_cpu_percent", emu0),
        "latency_us": {
            "median": round(float(np.median(lat_us)), 1),
            "p99": round(float(np.percentile(lat_us, 99)), 1),
            "max": round(float(lat_us.max()), 1),
        },
        "in_daemon_us": {
            "median": round(float(np.median(inside_us)), 1),
            "p99": round(float(np.percentile(inside_us, 99)), 1),
        },
        "daemon_rate_hz": st["rate_hz"],
        "dropped_samples": st["dropped_samples"],
        "load_average": os.getloadavg(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0, help="sensor ODR, Hz")
    ap.add_argument("--seconds", type=float, default=20.0, help="measured window")
    ap.add_argument("--poll", type=float, default=100.0, help="FIFO reads per second")
    ap.add_argument("--record", action="store_true", help="also record MCAP")
    ap.add_argument(
        "--nice", type=int, default=0, help="run the daemon at this niceness (-5: as the unit)"
    )
    ap.add_argument("--json", help="write the result here")
    args = ap.parse_args()
    r = run(args.rate, args.seconds, args.poll, args.record, args.nice)
    print(json.dumps(r, indent=2))
    ok_cpu = r["cpu_percent_one_core"] < 15
    ok_lat = r["latency_us"]["p99"] < 2000
    print(
        f"CPU {r['cpu_percent_one_core']:.1f} % of one core, {r['emulator_cpu_percent']} of it "
        f"the chip emulator (target < 15 %: "
        f"{'met' if ok_cpu else 'missed'}); read->publication latency median "
        f"{r['latency_us']['median']:.0f} µs, p99 {r['latency_us']['p99']:.0f} µs "
        f"(in the daemon: median {r['in_daemon_us']['median']:.0f}, p99 "
        f"{r['in_daemon_us']['p99']:.0f} µs) "
        f"(target < 2000 µs: {'met' if ok_lat else 'missed'}); load average "
        f"{r['load_average'][0]:.2f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
