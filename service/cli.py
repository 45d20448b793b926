"""The `orient` command line: one entry point, one subcommand per job.

    orient demo [SCENARIO]            the estimator live on a simulated IMU, with a running display
    orient synth SCENARIO -o FILE     write a synthetic recording with exact ground truth
    orient replay LOG... [-o OUT]     run the estimator over recorded logs and summarise them
    orient daemon --simulate | --config FILE.toml
                                      the robot daemon: estimate, publish (ZeroMQ), record (MCAP)
    orient listen                     print the daemon's live orientation
    orient status                     the daemon's rate, dropped samples, bias, errors, uptime
    orient recover FILE.mcap...       make recordings cut off mid-write whole (summary, indexes)
    orient calibrate LOG -o calib.toml    fit the sensor's errors (JAX, optimistix, emcee)
    orient noise LOG                  Allan deviation: noise density, bias random walk
    orient delay LOG                  the gyro's delay behind a reference, and its compensation

Library errors about the user's input (ValueError, OSError) become one line on stderr and exit
code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["main"]

# Building the parser imports nothing heavy: `orient --help` and `orient status` start about as
# fast as Python with NumPy, and each subcommand imports what it uses in its `_run_X`. What a
# parser needs from a heavy module (the scenario names live beside the simulator, which imports the
# estimator and its compiled kernels) is read only when that subcommand's arguments are checked or
# its help is printed.


class _Scenarios:
    """The synthetic scenarios' names, as argparse `choices`, imported on first use."""

    def _names(self) -> list[str]:
        from replay.synthetic import SCENARIOS

        return sorted(SCENARIOS)

    def __contains__(self, name) -> bool:
        return name in self._names()

    def __iter__(self):
        return iter(self._names())


def _scenarios_epilog() -> str:
    from replay.synthetic import SCENARIOS

    return "scenarios: " + "; ".join(f"{k}: {v}" for k, v in SCENARIOS.items())


class _Parser(argparse.ArgumentParser):
    """A subcommand's parser whose epilog may be a function, called only when help is printed."""

    def format_help(self) -> str:
        if callable(self.epilog):
            self.epilog = self.epilog()
        return super().format_help()


def _add_synth(sub) -> None:
    p = sub.add_parser(
        "synth",
        help="write a synthetic recording with exact ground truth",
        description="Write a synthetic IMU recording (CSV: t, gyr_*, acc_*, mag_*, truth q_*).",
        epilog=_scenarios_epilog,
    )
    p.add_argument("scenario", choices=_Scenarios(), metavar="SCENARIO")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, help="output file (.csv)")
    p.add_argument("--duration", type=float, default=None, help="seconds (scenario default)")
    p.add_argument("--rate", type=float, default=None, help="output data rate in Hz")
    p.set_defaults(run=_run_synth)


def _run_synth(args) -> int:
    from replay import formats, synthetic

    rec = synthetic.generate(
        args.scenario, seed=args.seed, duration_s=args.duration, rate_hz=args.rate
    )
    formats.write(args.output, rec)
    print(
        f"wrote {args.output}: {args.scenario}, seed {args.seed}, {len(rec)} samples, "
        f"{rec.t[-1] - rec.t[0]:.1f} s at {rec.rate_hz:g} Hz"
    )
    return 0


def _add_replay(sub) -> None:
    from replay.formats import REGISTRY as FORMATS

    p = sub.add_parser(
        "replay",
        help="run the estimator over recorded logs",
        description="Run the orientation filter over one log (or many, in parallel) and print a "
        "summary, with errors against ground truth when the log has it. Formats: CSV, EuRoC, "
        "MCAP, ROS 1 / ROS 2 bags, BROAD HDF5, CAN logs, PX4 ULog, ArduPilot DataFlash, any CSV "
        "with --layout (chosen by suffix and content, or --format).",
    )
    p.add_argument(
        "logs", nargs="+", metavar="LOG", help="log files, globs, bag folders or folders of logs"
    )
    p.add_argument("-o", "--output", help="estimates (.csv or .mcap); with many logs, a folder")
    p.add_argument("--offline", action="store_true", help="use the smoother (past and future)")
    p.add_argument("--no-mag", action="store_true", help="ignore the magnetometer (6D)")
    p.add_argument("--calibration", metavar="FILE", help="calibration TOML to apply first")
    p.add_argument("--sensor-id", help="refuse a calibration made for another sensor")
    p.add_argument(
        "--force-calibration", action="store_true", help="apply it even if made for another sensor"
    )
    p.add_argument(
        "--filter",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an OrientationFilter parameter, repeatable (e.g. position_std_m=0.5); to reproduce a "
        "daemon's estimates, give its [filter] section's values",
    )
    p.add_argument("--plot", metavar="PNG", help="plot of the replay; with many logs, a folder")
    p.add_argument(
        "--format",
        choices=FORMATS.choices(),
        metavar="FORMAT",
        help="log format: %(choices)s (default: from the suffix)",
    )
    p.add_argument("--topic", help="Imu topic to read (mcap, bags)")
    p.add_argument("--mag-topic", help="MagneticField topic to read (mcap, bags)")
    p.add_argument(
        "--can-layout", metavar="LAYOUT", help="CAN logs: j1939 (default), mm710 or FILE.dbc"
    )
    p.add_argument(
        "--can-signals", metavar="MAP", help="with a .dbc: gyr.x=MSG.SIGNAL,...,acc.z=MSG.SIGNAL"
    )
    p.add_argument(
        "--layout",
        metavar="LAYOUT",
        help="a CSV's columns and units: xio-fusion, x-imu, FILE.toml or 'time=COL; time_unit=ms; "
        "gyr=X,Y,Z; gyr_unit=deg/s; acc=X,Y,Z; acc_unit=g; mag=X,Y,Z; mag_unit=uT' (docs/replay.md)",
    )
    p.add_argument("--instance", type=int, help="ulog / ardupilot: the IMU instance to read")
    p.add_argument("--mag-instance", type=int, help="ulog / ardupilot: the magnetometer instance")
    p.add_argument("--jobs", type=int, default=None, help="parallel processes for many logs")
    p.add_argument("--dask", metavar="SCHEDULER", help="run on this Dask scheduler instead")
    p.add_argument("--summary", metavar="JSON", help="write the results as JSON here")
    p.add_argument(
        "--suffix", default=".csv", choices=(".csv", ".mcap"), help="output type for many logs"
    )
    p.add_argument("--frame-id", help="MCAP output: the sensor's frame_id (default imu_link)")
    p.add_argument(
        "--world", choices=("enu", "ned"), help="MCAP output: orientations in ENU (default) or NED"
    )
    p.add_argument("--no-tf", action="store_true", help="MCAP output: leave out /tf")
    p.set_defaults(run=_run_replay)


def _filter_params(pairs: list[str]) -> tuple:
    """`NAME=VALUE` strings as (name, float or bool) pairs, checked against OrientationFilter's
    fields (a switch takes true/false)."""
    from estimator import OrientationFilter
    from estimator.params import migrated, parse_value

    out = []
    for item in pairs:
        name, sep, value = item.partition("=")
        try:
            out.append((name.strip(), parse_value(name.strip(), value)))
        except ValueError:
            sep = ""
        if not sep:
            raise ValueError(
                f"--filter takes NAME=VALUE with a number (units in the name) or, for a switch, "
                f"true/false, got {item!r}"
            )
    try:
        OrientationFilter(**dict(out))
    except TypeError as exc:  # an unknown name: the message lists the valid ones
        raise ValueError(f"--filter: {exc}") from None
    # with the switches the old spellings imply, so that they win over a recording's sidecar too
    return tuple(migrated(dict(out), warn=False).items())


def _recorded_params(paths: list[str]) -> tuple:
    """The filter parameters the daemon ran with, from the recordings' `.segment.json` sidecars
    (so a replay reproduces the live estimates), when every log has one and they agree; else ()."""
    import json
    from pathlib import Path

    from estimator import OrientationFilter
    from estimator.params import migrated

    found = {}
    for p in paths:
        side = Path(p).with_suffix(".segment.json")
        if not side.is_file():
            if found:
                print(f"note: {p} has no .segment.json: the daemon's parameters are not used")
            return ()
        try:
            params = dict(json.loads(side.read_text())["filter_state"]["params"])
            params = migrated(params, warn=False)  # a sidecar written before the switches
            OrientationFilter(**params)  # from another version, or edited: not usable
        except Exception as exc:
            print(f"note: {side}: its filter parameters are not usable ({exc}); defaults used")
            return ()
        found[p] = tuple(sorted(params.items()))
    if len(set(found.values())) > 1:
        print("note: the recordings' sidecars disagree on the filter parameters; defaults used")
        return ()
    if not found:
        return ()
    print(
        "note: filter parameters from the daemon's recording (.segment.json); --filter overrides them"
    )
    return next(iter(found.values()))


def _run_replay(args) -> int:
    from service.fast_start import blas_without_scipy_linalg

    blas_without_scipy_linalg()  # before the first kernel: 0.3-0.5 s less per replay
    from replay import batch, runner

    paths = batch.expand(args.logs)
    if not paths:  # an empty folder, or a folder named like a log (x.csv/)
        raise ValueError(f"{', '.join(args.logs)}: a folder with no log in it to replay")
    for what in ("output", "plot"):  # a folder that is not there fails now, not after the replay
        target = getattr(args, what)
        if (
            target
            and len(paths) == 1
            and not os.path.isdir(os.path.dirname(os.path.abspath(target)))
        ):
            flag = "--plot" if what == "plot" else "-o"
            raise ValueError(f"{flag} {target}: no folder {os.path.dirname(target)!r}")
    if args.plot and len(paths) == 1:  # a picture type matplotlib cannot write: now, not after
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        suffix = os.path.splitext(args.plot)[1].lower().lstrip(".")
        if suffix not in kinds:
            raise ValueError(
                f"--plot {args.plot}: {suffix or '(no suffix)'!r} is not a picture type; "
                f"use one of {', '.join(sorted(kinds))}"
            )
    many = len(paths) > 1 or len(args.logs) > 1 or any(c in args.logs[0] for c in "*?[")
    frames = {"--frame-id": args.frame_id, "--world": args.world, "--no-tf": args.no_tf or None}
    given = [flag for flag, value in frames.items() if value is not None]
    mcap_out = (
        (args.suffix == ".mcap") if many else str(args.output or "").lower().endswith(".mcap")
    )
    if given and not mcap_out:
        raise ValueError(
            f"{', '.join(given)}: only for an MCAP output (-o OUT.mcap, --suffix .mcap)"
        )
    if args.frame_id is not None and (not args.frame_id.strip() or "\x00" in args.frame_id):
        raise ValueError(f"--frame-id: a frame name is needed, got {args.frame_id!r}")
    # the daemon's own parameters first (a replay then reproduces the live estimates), --filter on top
    params = tuple({**dict(_recorded_params(paths)), **dict(_filter_params(args.filter))}.items())
    options = batch.ReplayOptions(
        offline=args.offline,
        use_mag=not args.no_mag,
        format=args.format,
        topic=args.topic,
        mag_topic=args.mag_topic,
        can_layout=args.can_layout,
        can_signals=args.can_signals,
        calibration=args.calibration,
        filter_params=params,
        sensor_id=args.sensor_id,
        force_calibration=args.force_calibration,
        output=args.output,
        output_suffix=args.suffix,
        plot=args.plot,
        layout=args.layout,
        instance=args.instance,
        mag_instance=args.mag_instance,
        frame_id=args.frame_id or "imu_link",
        world=args.world or "enu",
        tf=not args.no_tf,
    )
    if many and args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    from service import kernels

    # a first run: the kernels compiled in several processes, with progress
    # one log: its first samples say whether it has a magnetometer (and a log the reader
    # refuses is said before any compile); many logs: any may have one
    has_mag = None if many else (lambda: batch.starts_with_mag(paths[0], options))
    kernels.before_estimating("orient replay", dict(params), not args.no_mag, has_mag)
    if not many:
        summary, replay = batch.replay_one(paths[0], options, args.output, args.plot, progress=True)
        for note in summary["notes"]:
            print(f"note: {note}")
        runner.print_summary(replay, title=paths[0])
        for what in ("output", "plot"):
            if getattr(args, what):
                print(f"wrote {getattr(args, what)}")
        summaries = [summary]
    else:
        summaries = batch.replay_many(paths, options, jobs=args.jobs, dask=args.dask)
        batch.print_table(summaries)
    if args.summary:
        batch.write_json(args.summary, summaries, options)
        print(f"wrote {args.summary}")
    failed = [s for s in summaries if "error" in s]
    return 1 if failed else 0


def _add_demo(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="the estimator live on a simulated IMU (no hardware)",
        description="Feed a simulated IMU to the estimator in small chunks, as the daemon does, "
        "with a live display, then compare with the exact ground truth.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="slow-rotation",
        choices=_Scenarios(),
        metavar="SCENARIO",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--duration", type=float, default=30.0, help="seconds of motion (default 30)")
    p.add_argument(
        "--speed", type=float, default=5.0, help="times real time; 0 = as fast as possible"
    )
    p.set_defaults(run=_run_demo)


def _run_demo(args) -> int:
    from service import demo, kernels

    kernels.before_estimating("orient demo", {})  # a first run: compiled, with progress
    return demo.run(args.scenario, args.seed, args.duration, args.speed)


def _add_daemon(sub) -> None:
    from drivers.i2c import REGISTRY as I2C_CHIPS

    p = sub.add_parser(
        "daemon",
        help="the robot daemon: estimate live, publish over ZeroMQ, record MCAP",
        description="Read the IMU, run the filter on every FIFO burst, publish the orientation "
        "on a ZeroMQ PUB socket and record to MCAP. With --simulate, an emulated chip on an "
        "emulated I2C bus measures a synthetic scenario in real time (no hardware). Stops "
        "cleanly on SIGTERM or Ctrl-C.",
    )
    p.add_argument("--config", metavar="FILE.toml", help="configuration (see docs/daemon.md)")
    p.add_argument(
        "--simulate", action="store_true", help="an emulated chip instead of the configured sensor"
    )
    p.add_argument("--scenario", choices=_Scenarios(), metavar="NAME", help="simulated motion")
    p.add_argument("--seed", type=int, help="simulated scenario's seed")
    p.add_argument(
        "--chip",
        choices=I2C_CHIPS.choices(),
        metavar="CHIP",
        help="simulated chip: %(choices)s (default mpu6050)",
    )
    p.add_argument("--rate", type=float, metavar="HZ", help="sensor output data rate, Hz")
    p.add_argument("--record", metavar="DIR", help="record MCAP files into DIR")
    p.add_argument("--endpoint", help="PUB endpoint (ipc://PATH or tcp://127.0.0.1:PORT)")
    p.add_argument(
        "--foxglove",
        type=int,
        metavar="PORT",
        help="live 3D view: a Foxglove WebSocket server on 127.0.0.1:PORT (needs [foxglove])",
    )
    p.add_argument("--control", help="control (REQ/REP) endpoint")
    p.add_argument(
        "--display",
        choices=("auto", "on", "off"),
        default="auto",
        help="live line on stdout (auto: on a terminal, or when simulating)",
    )
    p.add_argument("--check", action="store_true", help="validate the config and exit")
    p.set_defaults(run=_run_daemon)


def _daemon_config(args):
    from dataclasses import replace
    from pathlib import Path

    from service.config import DaemonConfig, SensorConfig, load_config, parse_config

    if args.config is None and not args.simulate:
        raise ValueError("give --config FILE.toml, or --simulate for an emulated sensor")
    cfg = load_config(args.config) if args.config else DaemonConfig()
    sensor = cfg.sensor
    if args.simulate and sensor.type != "simulated":
        sensor = replace(SensorConfig(), poll_hz=sensor.poll_hz)
    if not args.simulate and args.config is None:
        raise ValueError("--config is needed without --simulate")
    overrides = {
        "scenario": args.scenario,
        "seed": args.seed,
        "chip": args.chip,
        "rate_hz": args.rate,
    }
    given = {k: v for k, v in overrides.items() if v is not None}
    if given:
        if sensor.type != "simulated" and set(given) - {"rate_hz"}:
            raise ValueError("--scenario, --seed and --chip apply to --simulate")
        table = {"type": sensor.type, **given}
        # Validate the overrides as if they were in the file (same messages, same checks).
        checked = parse_config({"sensor": table}, source="command line").sensor
        sensor = replace(sensor, **{k: getattr(checked, k) for k in given})
    publish, record = cfg.publish, cfg.record
    if args.endpoint or args.control:
        checked = parse_config(
            {
                "publish": {
                    k: v for k, v in (("endpoint", args.endpoint), ("control", args.control)) if v
                }
            },
            source="command line",
        ).publish
        publish = replace(
            publish,
            endpoint=checked.endpoint or publish.endpoint,
            control=checked.control or publish.control,
        )
    if args.foxglove is not None:
        port = parse_config({"publish": {"foxglove_port": args.foxglove}}, source="--foxglove")
        publish = replace(publish, foxglove_port=port.publish.foxglove_port)
    if args.record:
        record = replace(record, dir=Path(args.record).resolve())
    return replace(cfg, sensor=sensor, publish=publish, record=record)


def _run_daemon(args) -> int:
    from service.fast_start import blas_without_scipy_linalg, numba_messages_plain

    numba_messages_plain()
    blas_without_scipy_linalg()  # before the first kernel
    cfg = _daemon_config(args)
    from service import daemon

    if args.check:
        daemon.load_calibration(cfg)  # the file must be a calibration for this sensor, too
        if cfg.record.dir is not None:
            from service.record import check_dir

            problem = check_dir(cfg.record.dir, create=False)
            if problem:
                print(f"orient daemon: [record] dir: {problem}", file=sys.stderr)
                return 2
        print(f"config {cfg.source}: ok ({cfg.sensor.type} sensor)")
        return 0

    return daemon.run(cfg, display=args.display)


def _add_listen(sub) -> None:
    p = sub.add_parser(
        "listen",
        help="print the daemon's live orientation",
        description="Subscribe to the daemon and print yaw, pitch, roll (intrinsic ZYX, degrees) "
        "and the quaternion [w, x, y, z], with the read-to-receive latency.",
    )
    p.add_argument("--endpoint", help="the daemon's PUB endpoint (default: the ipc socket)")
    p.add_argument("-n", "--count", type=int, help="print this many samples, then exit")
    p.add_argument("--timeout", type=float, default=3.0, help="give up after this many silent s")
    p.add_argument("--refresh", type=float, default=0.1, help="display refresh, s")
    p.set_defaults(run=_run_listen)


def _run_listen(args) -> int:
    from service import status

    return status.listen(args.endpoint, args.count, args.timeout, args.refresh)


def _add_status(sub) -> None:
    p = sub.add_parser(
        "status",
        help="the daemon's rate, dropped samples, bias, uncertainty, I/O errors and uptime",
        description="Ask the running daemon over its control socket. Exit code 0 when it is "
        "healthy, 1 when degraded, 2 when no daemon answers.",
    )
    p.add_argument("--control", help="the daemon's control endpoint (default: the ipc socket)")
    p.add_argument("--json", action="store_true", help="the raw status as JSON")
    p.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for an answer")
    p.set_defaults(run=_run_status)


def _run_status(args) -> int:
    from service import status

    return status.show_status(args.control, args.json, args.timeout)


def _add_recover(sub) -> None:
    p = sub.add_parser(
        "recover",
        help="make MCAP recordings cut off mid-write (SIGKILL, power cut) whole again",
        description="Rewrite each file with every chunk up to its last flush, its message "
        "indexes and a summary, so that indexed readers (rosbags, Foxglove) read all of it. "
        "In place (the file is replaced only once the new one is complete), or into --out-dir.",
    )
    p.add_argument("files", nargs="+", help="MCAP files")
    p.add_argument("--out-dir", help="write the recovered files here instead of in place")
    p.set_defaults(run=_run_recover)


def _run_recover(args) -> int:
    from service.record import recover

    return recover(args.files, args.out_dir)


def build_parser() -> argparse.ArgumentParser:
    """The `orient` parser with every subcommand (imports none of the heavy packages)."""
    from service import __version__

    parser = argparse.ArgumentParser(
        prog="orient", description="IMU orientation: estimate, replay, simulate."
    )
    parser.add_argument("--version", action="version", version=f"orient {__version__}")
    sub = parser.add_subparsers(
        dest="command", required=True, metavar="COMMAND", parser_class=_Parser
    )
    _add_demo(sub)
    _add_synth(sub)
    _add_replay(sub)
    _add_daemon(sub)
    _add_listen(sub)
    _add_status(sub)
    _add_recover(sub)
    from service.calibrate_cli import add_parsers as _add_calibration

    _add_calibration(sub)  # calibrate, noise, delay
    return parser


# Optional parts: the top-level module -> the extra that installs it (pyproject.toml).
_EXTRAS = {
    "matplotlib": "plot",
    "jax": "calibration",
    "jaxlib": "calibration",
    "optimistix": "calibration",
    "equinox": "calibration",
    "emcee": "calibration",
    "foxglove": "foxglove",
    "dask": "dask",
    "distributed": "dask",
}


def _stop_quietly_while_starting(process: bool) -> None:
    """Until the daemon installs its own handler (after its imports, ~1 s): a SIGTERM then is a
    stop asked for before anything started, so exit 0, not killed by the signal. In the program
    itself (`process`) the exit is immediate: an exception raised from the handler can land
    inside an extension module's import (NumPy's C core importing datetime), which turns it into
    an ImportError traceback; nothing is open yet that an immediate exit could lose."""
    import signal

    def stop(signum, frame):
        if not process:
            raise SystemExit(0)
        for stream in (sys.stdout, sys.stderr):  # no import here: one may be under way
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(0)

    signal.signal(signal.SIGTERM, stop)


def main(argv: list[str] | None = None) -> int:
    """The `orient` console script: run one subcommand; returns its exit code (2: bad input)."""
    if (sys.argv[1:] if argv is None else argv)[:1] == ["daemon"]:
        _stop_quietly_while_starting(process=argv is None)
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt:
        return 130
    # the program itself, not a caller's main([...]): no interpreter teardown once all is written
    if argv is None and args.command in _EXIT_NOW:
        _exit_now(_run_guarded(args))
    return _run_guarded(args)


# Commands whose process ends with `_exit_now`: each closes every file it wrote before returning
# (replay: the outputs, the plot, the JSON summary; its threads and worker processes are joined;
# demo writes nothing, and a Ctrl-C while it compiles leaves the compiling thread to the exit).
_EXIT_NOW = ("daemon", "replay", "demo")


def _exit_now(code: int) -> None:
    """End the process once the command has returned: everything is closed and flushed by then,
    and the interpreter's own teardown (freeing the scenario, numba's and LLVM's objects) took
    3-6 s for the daemon on a busy machine, which a `systemctl stop` or a Ctrl-C would wait for,
    and 0.3-0.6 s of a 2-minute log's 2 s `orient replay` (a fifth of its fixed cost)."""
    import logging

    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _run_guarded(args) -> int:
    try:
        return args.run(args)
    except (ValueError, OSError) as exc:
        print(f"orient {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = _EXTRAS.get((exc.name or "").partition(".")[0])
        if extra is None:
            raise
        print(
            f"orient {args.command}: error: this needs {exc.name}, which is in the optional "
            f"'{extra}' part: pip install 'orient-imu[{extra}]'",
            file=sys.stderr,
        )
        return 2
    except Exception as exc:
        import zmq  # an endpoint string ZeroMQ refuses (listen/status --endpoint) is the user's

        if not isinstance(exc, zmq.ZMQError):
            raise
        print(f"orient {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the daemon's Ctrl-C is its normal stop, at any moment
        return 0 if args.command == "daemon" else 130


if __name__ == "__main__":
    sys.exit(main())
