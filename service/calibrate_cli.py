"""`orient calibrate` and `orient noise`: the command-line side of sensor calibration.

    orient calibrate LOG -o calib.toml [--plot DIR] [--sensor-id ID]
        fit the sensor's errors on a recording of the calibration procedure (an initial still
        period, >= 12 varied still poses joined by hand rotations) and write them as TOML
    orient noise LOG [-o params.toml] [--kalibr imu.yaml] [--plot PNG]
        Allan deviation of a long still recording: noise density, bias random walk and
        instability, as filter parameters and as Kalibr's imu.yaml

`add_parsers(subparsers)` registers both on the `orient` parser. User errors raise ValueError
(the CLI prints one line and exits with 2); for a session that cannot be calibrated the full
explanation (poses found, why others were rejected, what to record again) is printed first.
JAX is imported only when `orient calibrate` runs, never by importing this module.
"""

from __future__ import annotations

import math
import os
import sys
from typing import TYPE_CHECKING

import numpy as np

# rich is imported where it is used: `orient --help` builds these parsers without it
if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

__all__ = ["add_parsers", "run_calibrate", "run_noise"]


def add_parsers(subparsers) -> None:
    """Register `calibrate`, `noise` and `delay` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "calibrate",
        help="fit the sensor's errors from a calibration recording",
        description="Fit accelerometer bias/scale/misalignment, gyro bias/scale/misalignment and "
        "magnetometer hard/soft iron from a recording of the calibration procedure: an initial "
        "still period, then at least 12 still poses of 3-5 s each (varied: every face up and "
        "some corners), joined by hand rotations. Writes a versioned TOML.",
    )
    p.add_argument("log", help="the calibration recording (any format `orient replay` reads)")
    p.add_argument("-o", "--output", required=True, help="calibration file to write (.toml)")
    p.add_argument("--plot", metavar="DIR", help="write residual and detection plots (PNG) here")
    p.add_argument("--sensor-id", help="the sensor's id, stored in the file (default: the log's)")
    p.add_argument("--gravity", type=float, default=9.81, help="local gravity, m/s² (default 9.81)")
    p.add_argument("--min-poses", type=int, default=12, help="fewest distinct poses (default 12)")
    p.add_argument(
        "--g-sensitivity",
        action="store_true",
        help="also fit the gyro's sensitivity to acceleration",
    )
    p.add_argument(
        "--posterior",
        choices=("auto", "always", "never"),
        default="auto",
        help="sample the accelerometer posterior with emcee (auto: with fewer than 30 poses)",
    )
    p.add_argument("--no-mag", action="store_true", help="do not calibrate the magnetometer")
    p.add_argument(
        "--min-still", type=float, default=1.0, help="shortest usable pose, s (default 1)"
    )
    p.add_argument(
        "--gyro",
        metavar="FILE",
        help="an imu_tk-style session: LOG is the accelerometer's file and FILE the gyro's, each "
        "a text table 't x y z' (implies --counts unless the values are already SI)",
    )
    p.add_argument(
        "--counts",
        action="store_true",
        help="the log holds raw counts: fit the full scale (counts per m/s² and per rad/s) first, "
        "then the fine errors; the file then corrects counts",
    )
    p.add_argument("--layout", metavar="LAYOUT", help="a CSV's columns and units (as replay's)")
    p.set_defaults(run=run_calibrate)

    n = subparsers.add_parser(
        "noise",
        help="noise parameters from the Allan deviation of a still recording",
        description="Allan deviation (overlapping) per axis of a long still recording (an hour or "
        "more resolves the random walk): white noise density, bias instability and bias random "
        "walk of gyro and accelerometer, with units.",
    )
    n.add_argument("log", help="a still recording")
    n.add_argument("-o", "--output", help="write filter parameters here (.toml)")
    n.add_argument("--kalibr", metavar="YAML", help="write Kalibr's imu.yaml here")
    n.add_argument("--plot", metavar="PNG", help="write the Allan deviation plot here")
    n.add_argument("--rostopic", default="/imu0", help="rostopic written to the Kalibr file")
    n.set_defaults(run=run_noise)

    d = subparsers.add_parser(
        "delay",
        help="the gyro's delay behind a log's reference orientation",
        description="Measure how far the gyro's samples lag the log's reference orientation "
        "(motion capture, a synthetic recording) and the filter's predict_ahead_s that "
        "compensates it. The log must carry a reference (BROAD, or CSV with q_* columns).",
    )
    d.add_argument("log", help="a recording with a reference orientation, in motion")
    d.add_argument("-o", "--output", help="write the filter parameter here (.toml, [filter])")
    d.add_argument("--plot", metavar="PNG", help="write the fit's plot here")
    d.add_argument(
        "--max-delay-ms", type=float, default=50.0, help="search ±this many ms (default 50)"
    )
    d.set_defaults(run=run_delay)


# --------------------------------------------------------------------------------------------
# Shared
# --------------------------------------------------------------------------------------------


def _console() -> Console:
    from rich.console import Console

    return Console(stderr=False, highlight=False)


def _progress(console: Console) -> Progress:
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    return Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    )


def _read(path: str, layout: str | None = None):
    from replay import formats

    if not os.path.exists(path):
        raise ValueError(f"{path}: no such file")
    return formats.read(path, layout=layout)


def _sensor_id(args, rec) -> str:
    if args.sensor_id:
        return args.sensor_id
    for key in ("sensor_id", "device_id", "serial"):
        value = rec.meta.get(key)
        if isinstance(value, str) and value.strip():
            return value
    return "unknown"


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise ValueError("plots need matplotlib: pip install 'orient-imu[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# --------------------------------------------------------------------------------------------
# orient calibrate
# --------------------------------------------------------------------------------------------


def run_calibrate(args) -> int:
    from estimator.calibration.still import CalibrationError
    from replay.calibration_file import save_calibration
    from replay.formats.declared import read_pair

    console = _console()
    with _progress(console) as bar:
        task = bar.add_task(f"reading {args.log}", total=1.0)
        rec = read_pair(args.log, args.gyro) if args.gyro else _read(args.log, args.layout)
        counts = args.counts or (args.gyro is not None and _looks_like_counts(rec))
        full = None
        if rec.mag is not None and not args.no_mag:
            lost = int((~np.isfinite(rec.mag).all(axis=1)).sum())
            if lost:  # only those magnetometer samples are left out, not the IMU's
                console.print(
                    f"magnetometer: {lost:,} of {len(rec):,} samples NaN (left out of its fit; "
                    "the gyro and accelerometer samples are all used)"
                )
        bar.update(task, description="loading JAX and optimistix", completed=0.0)
        from estimator.calibration import fit

        def report(step: str, fraction: float) -> None:
            bar.update(task, description=step, completed=fraction)

        try:
            if counts:
                from dataclasses import replace

                from estimator.calibration.still import fit_full_scale

                bar.update(task, description="fitting the full scale of the counts")
                full = fit_full_scale(rec.t, rec.gyr, rec.acc, args.gravity)
                rec = replace(rec, gyr=full.gyr(rec.gyr), acc=full.acc(rec.acc), mag=None)
                console.print(_full_scale_text(full))
            result = fit.calibrate(
                rec.t,
                rec.gyr,
                rec.acc,
                None if args.no_mag else rec.mag,
                sensor_id=_sensor_id(args, rec),
                gravity_m_s2=args.gravity,
                min_poses=args.min_poses,
                g_sensitivity=args.g_sensitivity,
                posterior=args.posterior,
                detect_options={"min_still_s": args.min_still},
                progress=report,
                source=os.path.basename(args.log),
            )
        except CalibrationError as exc:
            bar.stop()
            from rich.console import Console

            _print_failure(Console(stderr=True, highlight=False), args.log, exc)
            raise ValueError(str(exc)) from None
        bar.update(task, description=f"writing {args.output}", completed=1.0)
        calibration = result.calibration
        if full is not None:  # one file that corrects the counts themselves
            from estimator.calibration.still import compose_full_scale

            calibration = compose_full_scale(calibration, full)
        save_calibration(args.output, calibration)
        if args.plot:
            bar.update(task, description="plotting", completed=0.0)
            written = plot_calibration(result, rec, args.plot)
        else:
            written = []
    _print_result(console, args, result)
    for path in written:
        console.print(f"plot: {path}")
    console.print(f"wrote {args.output} (sensor {result.calibration.sensor_id!r})")
    return 0


def _looks_like_counts(rec) -> bool:
    """Raw counts, not SI: the accelerometer's median norm is far beyond any specific force."""
    return float(np.median(np.linalg.norm(rec.acc, axis=1))) > 1000.0


def _full_scale_text(full) -> str:
    acc = ", ".join(f"{k:.2f}" for k in full.acc_per_m_s2)
    off = ", ".join(f"{k:.1f}" for k in full.acc_offset)
    return (
        f"full scale: accelerometer {acc} counts per m/s² (offset {off}); "
        f"gyro {full.gyr_per_rad_s:.1f} counts per rad/s"
    )


def _print_failure(console: Console, log: str, exc) -> None:
    console.print(f"[bold red]{log}: cannot calibrate[/]")
    for line in exc.details:
        console.print("  " + line)


def _intervals_table(result) -> Table:
    from rich.table import Table

    det = result.detection
    table = Table(title="still intervals", title_justify="left")
    for col in ("", "from s", "to s", "held s", "up", "|a| - g raw", "|a| - g cal", "note"):
        table.add_column(col, justify="right" if col.endswith("s") or "|a|" in col else "left")
    for k, iv in enumerate(det.intervals):
        from estimator.calibration.still import describe_up

        table.add_row(
            f"pose {k + 1}",
            f"{iv.t_start_s:.2f}",
            f"{iv.t_stop_s:.2f}",
            f"{iv.duration_s:.1f}",
            describe_up(iv.up),
            f"{result.acc.residual_before_m_s2[k]:+.4f}",
            f"{result.acc.residual_after_m_s2[k]:+.5f}",
            "used",
        )
    for r in det.rejected:
        table.add_row(
            "", f"{r.t_start_s:.2f}", f"{r.t_stop_s:.2f}", "", "", "", "", f"[red]{r.reason}[/]"
        )
    return table


def _fmt(value: np.ndarray, sigma: np.ndarray | None, scale: float = 1.0) -> str:
    v = np.atleast_1d(np.asarray(value, dtype=float)).ravel() * scale
    if sigma is None:
        return ", ".join(f"{x:+.4g}" for x in v)
    s = np.atleast_1d(np.asarray(sigma, dtype=float)).ravel() * scale
    return ", ".join(
        f"{x:+.4g} ± {e:.2g}" if e > 0 else f"{x:+.4g}" for x, e in zip(v, s, strict=True)
    )


def _print_result(console: Console, args, result) -> None:
    from rich.table import Table

    cal = result.calibration
    console.print(_intervals_table(result))
    for w in result.warnings:
        console.print(f"[yellow]warning:[/] {w}")
    table = Table(title="fitted errors (1σ)", title_justify="left")
    table.add_column("parameter")
    table.add_column("unit")
    table.add_column("value")
    rows: list[tuple[str, str, str, float]] = [
        ("acc_bias_m_s2", "m/s²", "acc bias", 1.0),
        ("acc_scale", "%", "acc scale", 100.0),
        ("acc_misalignment", "mrad", "acc misalignment", 1000.0),
        ("gyro_bias_rad_s", "deg/s", "gyro bias", 180.0 / math.pi),
        ("gyro_scale", "%", "gyro scale", 100.0),
        ("gyro_misalignment", "mrad", "gyro misalignment", 1000.0),
        (
            "gyro_g_sensitivity_rad_s_per_m_s2",
            "deg/s per m/s²",
            "gyro g-sensitivity",
            180 / math.pi,
        ),
        ("mag_hard_iron_ut", "µT", "mag hard iron", 1.0),
        ("mag_soft_iron", "", "mag soft iron", 1.0),
    ]
    for key, unit, label, scale in rows:
        value = getattr(cal, key)
        if value is None:
            continue
        sigma = cal.sigma.get(key)
        if key.endswith("misalignment"):
            off = ~np.eye(3, dtype=bool)
            keep = off & ((sigma > 0) if sigma is not None else off)
            value, sigma = value[keep], None if sigma is None else sigma[keep]
        table.add_row(label, unit, _fmt(value, sigma, scale))
    console.print(table)
    acc, gyro = result.acc, result.gyro
    console.print(
        f"accelerometer: |a| - g rms {np.sqrt(np.mean(acc.residual_before_m_s2**2)):.4f} -> "
        f"{np.sqrt(np.mean(acc.residual_after_m_s2**2)):.5f} m/s² over {acc.residual_after_m_s2.size} poses"
    )
    if gyro.residual_after_rad is not None:
        console.print(
            "gyro: gravity direction misfit per turn rms "
            f"{math.degrees(np.sqrt(np.mean(gyro.residual_before_rad**2))):.3f} -> "
            f"{math.degrees(np.sqrt(np.mean(gyro.residual_after_rad**2))):.4f} deg over "
            f"{gyro.residual_after_rad.size} turns"
        )
    if result.mag is not None:
        m = result.mag
        console.print(
            f"magnetometer: |m| spread {np.std(m.norm_before_ut):.2f} -> {np.std(m.norm_after_ut):.3f} µT "
            f"(field {m.field_ut:.2f} µT) over {m.n_samples} samples"
        )
    if result.posterior is not None:
        p = result.posterior
        console.print(
            f"emcee: {p.n_samples} samples, autocorrelation time <= {np.max(p.tau):.0f} steps, "
            f"effective sample size >= {p.ess_min:.0f}, acceptance {p.acceptance:.2f}"
        )
    t = result.timings_s
    console.print("time: " + ", ".join(f"{k} {v:.2f} s" for k, v in t.items()))


def plot_calibration(result, rec, directory: str) -> list[str]:
    """Detection timeline and residuals before/after, as PNGs in `directory`; returns their paths."""
    plt = _pyplot()
    os.makedirs(directory, exist_ok=True)
    out = []
    det = result.detection

    fig, ax = plt.subplots(2, 1, figsize=(11, 5), sharex=True)
    ax[0].plot(rec.t, np.degrees(np.linalg.norm(rec.gyr - det.gyro_bias_rad_s, axis=1)), lw=0.6)
    ax[0].set_ylabel("|gyro - bias| deg/s")
    ax[1].plot(rec.t, np.linalg.norm(rec.acc, axis=1), lw=0.6)
    ax[1].set_ylabel("|acc| m/s²")
    ax[1].set_xlabel("t s")
    for a in ax:
        for iv in det.intervals:
            a.axvspan(iv.t_start_s, iv.t_stop_s, color="tab:green", alpha=0.2, lw=0)
        for r in det.rejected:
            a.axvspan(r.t_start_s, r.t_stop_s, color="tab:red", alpha=0.2, lw=0)
    ax[0].set_title(
        f"still poses: {len(det.intervals)} used (green), {len(det.rejected)} rejected (red)"
    )
    out.append(_save(fig, plt, directory, "still_intervals.png"))

    fig, ax = plt.subplots(
        1, 2 if result.gyro.residual_after_rad is not None else 1, figsize=(11, 4)
    )
    ax = np.atleast_1d(ax)
    k = np.arange(1, result.acc.residual_after_m_s2.size + 1)
    ax[0].plot(k, result.acc.residual_before_m_s2, "o", label="raw")
    ax[0].plot(k, result.acc.residual_after_m_s2, "s", label="calibrated")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set_xlabel("pose")
    ax[0].set_ylabel("|a| - g  m/s²")
    ax[0].set_title("accelerometer: magnitude misfit per pose")
    ax[0].legend()
    if result.gyro.residual_after_rad is not None:
        g = result.gyro
        ax[1].semilogy(
            np.degrees(g.turn_angle_rad), np.degrees(g.residual_before_rad), "o", label="raw"
        )
        ax[1].semilogy(
            np.degrees(g.turn_angle_rad), np.degrees(g.residual_after_rad), "s", label="calibrated"
        )
        ax[1].set_xlabel("turn path length deg")
        ax[1].set_ylabel("gravity direction misfit deg")
        ax[1].set_title("gyro: misfit per turn between poses")
        ax[1].legend()
    out.append(_save(fig, plt, directory, "residuals.png"))

    if result.mag is not None:
        m = result.mag
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(m.norm_before_ut - np.median(m.norm_before_ut), bins=60, alpha=0.6, label="raw")
        ax.hist(
            m.norm_after_ut - np.median(m.norm_after_ut), bins=60, alpha=0.6, label="calibrated"
        )
        ax.set_xlabel("|m| - median  µT")
        ax.set_title("magnetometer: field magnitude over all orientations")
        ax.legend()
        out.append(_save(fig, plt, directory, "magnetometer.png"))
    return out


def _save(fig, plt, directory: str, name: str) -> str:
    path = os.path.join(directory, name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# orient noise
# --------------------------------------------------------------------------------------------


def run_noise(args) -> int:
    from estimator import allan
    from estimator.calibration.still import detect_still

    console = _console()
    with _progress(console) as bar:
        task = bar.add_task(f"reading {args.log}", total=1.0)
        rec = _read(args.log)
        bar.update(task, description="checking the sensor stayed still")
        det = detect_still(rec.t, rec.gyr, rec.acc, min_still_s=1.0)
        moving = 1.0 - float(np.mean(det.still))
        if moving > 0.05:
            raise ValueError(
                f"{args.log}: the sensor moved during {100 * moving:.0f}% of the recording; the "
                "noise needs a still recording (rest the sensor on a solid surface)"
            )
        bar.update(task, description="Allan deviation", completed=0.3)
        report = allan.noise_report(rec.t, rec.gyr, rec.acc)
        bar.update(task, completed=1.0)
    _print_noise(console, report, rec)
    if args.output:
        _write_text(args.output, noise_toml(report, os.path.basename(args.log)))
        console.print(f"wrote {args.output}")
    if args.kalibr:
        _write_text(args.kalibr, allan.kalibr_yaml(report, args.rostopic))
        console.print(f"wrote {args.kalibr}")
    if args.plot:
        console.print(f"plot: {plot_allan(report, args.plot)}")
    return 0


# --------------------------------------------------------------------------------------------
# orient delay
# --------------------------------------------------------------------------------------------


def run_delay(args) -> int:
    from replay.delay import fit_gyro_delay, suggested_predict_ahead_s

    console = _console()
    with _progress(console) as bar:
        task = bar.add_task(f"reading {args.log}", total=1.0)
        rec = _read(args.log)
        if rec.quat is None:
            raise ValueError(
                f"{args.log}: no reference orientation in the log (q_* columns, BROAD's opt_quat); "
                "the delay is measured against one"
            )
        bar.update(task, description="fitting the gyro delay", completed=0.3)
        fit = fit_gyro_delay(rec.t, rec.gyr, rec.quat, rec.movement, args.max_delay_ms / 1e3)
        bar.update(task, completed=1.0)
    dt = fit.sample_interval_s
    ahead = suggested_predict_ahead_s(fit.delay_s, dt)
    from rich.table import Table

    table = Table(title=f"gyro delay: {args.log}", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    table.add_row(
        "gyro lags the reference by", f"{1e3 * fit.delay_s:.3f} ms ({fit.delay_s / dt:.2f} samples)"
    )
    table.add_row("reference rate pairs used", f"{len(fit.t_rate):,}")
    table.add_row("filter predict_ahead_s", f"{ahead:.6f} (delay − half of {1e3 * dt:.3f} ms)")
    console.print(table)
    if args.output:
        _write_text(
            args.output,
            f"# gyro delay {fit.delay_s:.6f} s behind the reference of {os.path.basename(args.log)}\n"
            f"[filter]\npredict_ahead_s = {ahead:.6f}\n",
        )
        console.print(f"wrote {args.output}")
    if args.plot:
        from replay.plots import delay_plot

        delay_plot(
            fit, rec.t, rec.gyr, args.plot, title=f"gyro delay: {os.path.basename(args.log)}"
        )
        console.print(f"plot: {args.plot}")
    return 0


def _write_text(path: str, text: str) -> None:
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def noise_toml(report, source: str = "") -> str:
    """Filter parameters ([filter], OrientationFilter's names) and the per-axis figures ([allan])."""
    from estimator.calibration.models import toml_value

    lines = [
        "# orient-imu noise parameters from the Allan deviation of a still recording.",
        '# [filter]: OrientationFilter(**tomllib.load(f)["filter"]); the measured values at rest',
        "# (motion, vibration and temperature add to them in use).",
        'format = "orient-imu noise"',
        "version = 1",
        f"source = {toml_value(source)}",
        f"duration_s = {toml_value(report.duration_s)}",
        f"rate_hz = {toml_value(report.rate_hz)}",
        "",
        "[filter]",
    ]
    lines += [f"{k} = {toml_value(v)}" for k, v in report.filter_parameters().items()]
    lines += ["", "[allan]  # per axis x, y, z"]
    lines += [f"{k} = {toml_value(v)}" for k, v in report.per_axis().items()]
    return "\n".join(lines) + "\n"


def _print_noise(console: Console, report, rec) -> None:
    from rich.table import Table

    table = Table(
        title=f"Allan deviation: {report.duration_s:.0f} s at {report.rate_hz:.4g} Hz",
        title_justify="left",
    )
    for col in ("sensor", "axis", "noise density", "bias instability", "bias random walk"):
        table.add_column(col)
    for name, fits, unit in (("gyro", report.gyro, "rad/s"), ("acc", report.acc, "m/s²")):
        for axis, f in zip("xyz", fits, strict=True):
            rw = f"{f.random_walk:.3g} {unit}/√s" + (
                "" if f.random_walk_resolved else " (upper bound)"
            )
            table.add_row(
                name,
                axis,
                f"{f.white_density:.3g} {unit}/√Hz",
                f"{f.bias_instability:.3g} {unit}",
                rw,
            )
    console.print(table)
    if any(not f.random_walk_resolved for f in (*report.gyro, *report.acc)):
        console.print(
            "[yellow]note:[/] no +1/2 slope within the recording for some axes: record longer "
            "(an hour or more) to resolve the random walk; the values shown bound it from above"
        )


def plot_allan(report, path: str) -> str:
    """Allan deviation per axis with the fitted -1/2, 0 and +1/2 slopes; returns the path."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    tau = report.tau_s
    for ax, adev, fits, name, unit in (
        (axes[0], report.gyro_adev, report.gyro, "gyro", "rad/s"),
        (axes[1], report.acc_adev, report.acc, "accelerometer", "m/s²"),
    ):
        for i, (axis, f) in enumerate(zip("xyz", fits, strict=True)):
            (line,) = ax.loglog(tau, adev[:, i], ".", ms=4, label=f"{axis}")
            ax.loglog(tau, f.model(tau), "-", lw=1, color=line.get_color(), alpha=0.7)
        n, k, b = (
            float(np.mean([getattr(f, attr) for f in fits]))
            for attr in ("white_density", "random_walk", "bias_instability")
        )
        ax.loglog(
            tau, n / np.sqrt(tau), "k--", lw=0.8, label=f"N = {n:.3g} {unit}/√Hz (slope -1/2)"
        )
        if k > 0:
            ax.loglog(
                tau, k * np.sqrt(tau / 3), "k:", lw=0.8, label=f"K = {k:.3g} {unit}/√s (slope +1/2)"
            )
        if b > 0:
            ax.axhline(0.664 * b, color="grey", lw=0.8, label=f"B = {b:.3g} {unit} (flat)")
        ax.set_xlabel("τ s")
        ax.set_ylabel(f"Allan deviation {unit}")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    directory = os.path.dirname(os.path.abspath(path))
    return _save(fig, plt, directory, os.path.basename(path))


def _main(argv: list[str] | None = None) -> int:  # pragma: no cover - for running this file alone
    import argparse

    parser = argparse.ArgumentParser(prog="orient")
    add_parsers(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, OSError) as exc:
        print(f"orient {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_main())
