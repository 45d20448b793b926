"""Robustness sweep: our filter against VQF on synthetic recordings with exact truth.

One row per condition, each varying one thing from a base recording: the motion (BROAD-like:
slow and fast rotation, rotation with translation, with breaks, tapping, vibration), the sensor grade (consumer to
industrial noise and bias), the rate (50-1000 Hz), the timing (jitter, dropped samples, gaps),
magnetic disturbances fixed in the world or carried by the body, and a magnet on the robot (hard
and soft iron). Every filter runs at its defaults, in this one process, on the same recordings.

Scores: inclination RMSE of the 6D (gyro + accelerometer) runs and heading RMSE of the 9D runs, in
degrees, over the recording's `movement` samples (after the first full turn on the magnet
scenarios, `meta["first_turn_end_s"]`); a row's figure is the mean over its seeds of the per-seed
RMSE, and the table shows ours / VQF with both figures. VQF takes one fixed sample time: it gets
1 / rate_hz and the samples as they come, with no knowledge of jitter or gaps.

    PYTHONPATH=$PWD python3 benchmarks/robustness.py            # 3 seeds a row, ~2-4 min
    PYTHONPATH=$PWD python3 benchmarks/robustness.py --quick    # 1 seed, 20 s recordings
    PYTHONPATH=$PWD python3 benchmarks/robustness.py --markdown docs/benchmarks/robustness.md
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import _markdown
from drivers.units import G as G0
from estimator import OrientationFilter, smooth
from estimator.filter import HARD_IRON_DEFAULT
from replay import synthetic
from replay.metrics import rmse_deg
from replay.recording import Recording

DEG = math.pi / 180.0

# Sensor grades. "typical" is the generator's default (ICM-20948 / BMI088 class). "consumer" is a
# low-cost part used as it comes (an MPU-6050-class gyro offset of several °/s, noisier
# accelerometer, a magnetometer with a rough calibration); "industrial" an ADIS-class unit.
GRADES = {
    "consumer": synthetic.SensorModel(
        gyro_noise_density_rad_s_sqrt_hz=0.03 * DEG,
        gyro_bias_sigma_rad_s=3.0 * DEG,
        gyro_bias_random_walk_rad_s_sqrt_s=5e-5,
        gyro_scale_sigma_fraction=0.01,
        gyro_misalignment_sigma_rad=0.01,
        acc_noise_density_m_s2_sqrt_hz=400e-6 * G0,
        acc_bias_sigma_m_s2=0.3,
        acc_scale_sigma_fraction=0.01,
        acc_misalignment_sigma_rad=0.01,
        mag_noise_density_ut_sqrt_hz=0.1,
        mag_bias_sigma_ut=5.0,
        mag_scale_sigma_fraction=0.03,
    ),
    "typical": synthetic.SensorModel(),
    "industrial": synthetic.SensorModel(
        gyro_noise_density_rad_s_sqrt_hz=0.003 * DEG,
        gyro_bias_sigma_rad_s=0.05 * DEG,
        gyro_bias_random_walk_rad_s_sqrt_s=2e-6,
        gyro_scale_sigma_fraction=0.0005,
        gyro_misalignment_sigma_rad=0.0005,
        acc_noise_density_m_s2_sqrt_hz=25e-6 * G0,
        acc_bias_sigma_m_s2=0.005,
        acc_scale_sigma_fraction=0.0005,
        acc_misalignment_sigma_rad=0.0005,
        mag_noise_density_ut_sqrt_hz=0.01,
        mag_bias_sigma_ut=0.5,
        mag_scale_sigma_fraction=0.002,
    ),
}


@dataclass(frozen=True)
class Row:
    """One condition: a scenario's plan, changed by `edit`, sampled at `rate_hz` by `grade`."""

    label: str
    group: str
    scenario: str
    rate_hz: float | None = None  # None: the scenario's default
    grade: str = "typical"
    sensor_changes: tuple[tuple[str, float], ...] = ()
    edit: Callable[[synthetic.Plan], synthetic.Plan] | None = None
    gaps: int = 0  # spans of 0.2-1 s cut out of the recording after sampling
    magnet_removed: bool = False  # the magnetometer corrected with the true magnet (a floor)
    hard_iron: bool = HARD_IRON_DEFAULT  # ours with its online hard-iron estimate (the default: on)


def _only(frame: str):
    def edit(p: synthetic.Plan) -> synthetic.Plan:
        kept = tuple(d for d in p.disturbances if d.frame == frame)
        return dataclasses.replace(p, disturbances=kept)

    return edit


ROWS = (
    Row("slow rotation", "motion", "slow-rotation"),
    Row("fast rotation", "motion", "fast-rotation"),
    Row("rotation + translation", "motion", "translation"),
    Row("vibration (1 kHz)", "motion", "vibration"),
    Row("gimbal lock", "motion", "gimbal-lock"),
    Row("with breaks", "motion", "breaks"),
    Row("tapping (400 Hz)", "motion", "tapping"),
    Row("consumer grade", "sensor", "translation", grade="consumer"),
    Row("industrial grade", "sensor", "translation", grade="industrial"),
    Row("vibration, consumer", "sensor", "vibration", grade="consumer"),
    Row("50 Hz", "rate", "translation", rate_hz=50.0),
    Row("100 Hz", "rate", "translation", rate_hz=100.0),
    Row("400 Hz", "rate", "translation", rate_hz=400.0),
    Row("1000 Hz", "rate", "translation", rate_hz=1000.0),
    Row("fast rotation, 100 Hz", "rate", "fast-rotation", rate_hz=100.0),
    Row("jitter 0.3/rate", "timing", "translation", sensor_changes=(("timestamp_jitter_std_s", 1.5e-3),)),
    Row("2 % dropped", "timing", "translation", sensor_changes=(("drop_probability", 0.02),)),
    Row("5 gaps of 0.2-1 s", "timing", "translation", gaps=5),
    Row("world-frame disturbances", "magnetic", "magnetic-disturbance", edit=_only("world")),
    Row("body-fixed transients", "magnetic", "magnetic-disturbance", edit=_only("body")),
    Row("hard iron, tumbling", "magnet", "hard-iron"),
    Row("hard + soft iron, tumbling", "magnet", "hard-soft-iron"),
    Row("hard iron, ground robot", "magnet", "ground-hard-iron"),
    Row("hard + soft iron, ground", "magnet", "ground-hard-soft-iron"),
    Row("tumbling, true magnet removed", "magnet", "hard-soft-iron", magnet_removed=True),
    Row("ground, true magnet removed", "magnet", "ground-hard-soft-iron", magnet_removed=True),
    Row("hard iron, tumbling, hard_iron=False", "magnet", "hard-iron", hard_iron=False),
    Row("hard + soft iron, tumbling, hard_iron=False", "magnet", "hard-soft-iron", hard_iron=False),
    Row("hard iron, ground, hard_iron=False", "magnet", "ground-hard-iron", hard_iron=False),
    Row("hard + soft iron, ground, hard_iron=False", "magnet", "ground-hard-soft-iron", hard_iron=False),
)  # fmt: skip


def _cut_gaps(rec: Recording, count: int, seed: int) -> Recording:
    """The recording with `count` spans of 0.2-1 s removed after its initial rest."""
    rng = np.random.default_rng([seed, 99])
    keep = np.ones(rec.t.size, dtype=bool)
    span = rec.t[-1] - 4.0
    for start in np.sort(rng.uniform(4.0, 4.0 + span * 0.9, count)):
        keep &= ~((rec.t >= start) & (rec.t < start + rng.uniform(0.2, 1.0)))
    fields = ("t", "gyr", "acc", "mag", "quat", "gyro_bias", "movement")
    cut = {f: getattr(rec, f)[keep] for f in fields if getattr(rec, f) is not None}
    return dataclasses.replace(rec, **cut, meta={**rec.meta, "gap_samples": int((~keep).sum())})


def _remove_magnet(rec: Recording) -> Recording:
    """mag through the inverse of the true distortion after the true offset: what a perfect
    hard- and soft-iron estimate would hand the filter."""
    truth = rec.meta["truth"]
    mag = np.linalg.solve(truth["mag_distortion"], (rec.mag - truth["mag_offset_ut"]).T).T
    return dataclasses.replace(rec, mag=mag)


def make_recording(row: Row, seed: int, duration_s: float | None) -> Recording:
    p = synthetic.plan(row.scenario, seed=seed, duration_s=duration_s)
    if row.edit is not None:
        p = row.edit(p)
    sensor = GRADES[row.grade].replace(**dict(row.sensor_changes))
    rec = p.record(seed=seed, rate_hz=row.rate_hz, sensor=sensor)
    if row.magnet_removed:
        rec = _remove_magnet(rec)
    return _cut_gaps(rec, row.gaps, seed) if row.gaps else rec


def _ours(rec: Recording, hard_iron: bool = HARD_IRON_DEFAULT) -> dict[str, np.ndarray]:
    """Ours at the defaults; with hard_iron, the 9D runs learn the magnet online (the mode for a
    robot known to carry one: docs/filter.md)."""
    return {
        "causal 6D": OrientationFilter().update(rec.t, rec.gyr, rec.acc).quat,
        "causal 9D": OrientationFilter(hard_iron=hard_iron)
        .update(rec.t, rec.gyr, rec.acc, rec.mag)
        .quat,
        "offline 6D": smooth(rec.t, rec.gyr, rec.acc).quat,
        "offline 9D": smooth(rec.t, rec.gyr, rec.acc, rec.mag, hard_iron=hard_iron).quat,
    }


def _vqf(rec: Recording) -> dict[str, np.ndarray]:
    from vqf import VQF, offlineVQF

    ts = 1.0 / rec.rate_hz
    gyr, acc, mag = (np.ascontiguousarray(x, dtype=float) for x in (rec.gyr, rec.acc, rec.mag))
    causal = VQF(ts).updateBatch(gyr, acc, mag)
    offline = offlineVQF(gyr, acc, mag, ts)
    return {
        "causal 6D": causal["quat6D"],
        "causal 9D": causal["quat9D"],
        "offline 6D": offline["quat6D"],
        "offline 9D": offline["quat9D"],
    }


COLUMNS = (
    ("causal incl", "causal 6D", "inclination"),
    ("causal heading", "causal 9D", "heading"),
    ("offline incl", "offline 6D", "inclination"),
    ("offline heading", "offline 9D", "heading"),
)


def score(rec: Recording, hard_iron: bool = HARD_IRON_DEFAULT) -> dict[str, dict[str, float]]:
    """{column: {"ours": RMSE °, "vqf": RMSE °}} for one recording (ours' 9D runs with its
    hard-iron estimate if hard_iron)."""
    scored = np.ones(rec.t.size, dtype=bool) if rec.movement is None else rec.movement.copy()
    heading_scored = scored & (rec.t >= rec.meta.get("first_turn_end_s", -math.inf))
    runs = {"ours": _ours(rec, hard_iron), "vqf": _vqf(rec)}
    out = {}
    for column, run, kind in COLUMNS:
        mask = heading_scored if kind == "heading" else scored
        out[column] = {who: rmse_deg(q[run], rec.quat, mask)[kind] for who, q in runs.items()}
    return out


def sweep(rows, seeds: int, duration_s: float | None, progress=None) -> list[dict]:
    results = []
    for row in rows:
        per_seed = []
        for seed in range(seeds):
            if progress is not None:
                progress(f"{row.label}, seed {seed}")
            per_seed.append(score(make_recording(row, seed, duration_s), row.hard_iron))
        entry = {"label": row.label, "group": row.group, "scenario": row.scenario, "seeds": seeds}
        for column, _, _ in COLUMNS:
            ours = float(np.mean([s[column]["ours"] for s in per_seed]))
            vqf = float(np.mean([s[column]["vqf"] for s in per_seed]))
            entry[column] = {"ours": ours, "vqf": vqf, "ratio": ours / vqf}
        results.append(entry)
    return results


def _cell(c: dict) -> str:
    ratio = f"{c['ratio']:.2f}"
    if c["ratio"] > 1.0:
        ratio = f"[bold red]{ratio}[/]"
    return f"{ratio} ({c['ours']:.2f}/{c['vqf']:.2f})"


def render(results: list[dict], title: str):
    from rich.table import Table

    table = Table(title=title, caption="ours / VQF (ours° / VQF°); red: ours loses")
    table.add_column("group")
    table.add_column("condition")
    for column, _, _ in COLUMNS:
        table.add_column(column, justify="right")
    for r in results:
        table.add_row(r["group"], r["label"], *(_cell(r[c]) for c, _, _ in COLUMNS))
    return table


def markdown(results: list[dict]) -> str:
    """The table as Markdown, a loss in bold (the README's table is this output)."""

    def cell(c: dict) -> str:
        text = f"{c['ratio']:.2f} ({c['ours']:.2f}/{c['vqf']:.2f})"
        return f"**{text}**" if c["ratio"] > 1.0 else text

    lines = [
        "| group | condition | " + " | ".join(c for c, _, _ in COLUMNS) + " |",
        "| --- | --- |" + " ---: |" * len(COLUMNS),
    ]
    for r in results:
        cells = " | ".join(cell(r[c]) for c, _, _ in COLUMNS)
        lines.append(f"| {r['group']} | {r['label']} | {cells} |")
    return "\n".join(lines) + "\n"


def losses(results: list[dict]) -> list[str]:
    return [
        f"{r['label']}: {c} {r[c]['ratio']:.2f}"
        for r in results
        for c, _, _ in COLUMNS
        if r[c]["ratio"] > 1.0
    ]


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1 seed a row, 20 s recordings")
    parser.add_argument("--seeds", type=int, default=None, help="seeds a row (default 3)")
    parser.add_argument("--rows", default="", help="only rows whose label contains this text")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    _markdown.add_option(parser)
    args = parser.parse_args(argv)

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 3)
    if seeds < 1:
        parser.error("--seeds must be >= 1")
    duration = 20.0 if args.quick else None
    rows = [r for r in ROWS if args.rows.lower() in r.label.lower()]
    if not rows:
        parser.error(f"no row's label contains {args.rows!r}")
    console = Console()
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=True,
    ) as bar:
        task = bar.add_task("starting", total=len(rows) * seeds)
        started = [False]

        def step(text: str) -> None:
            if started[0]:
                bar.advance(task)
            started[0] = True
            bar.update(task, description=text)

        results = sweep(rows, seeds, duration, step)
        bar.advance(task)
    length = "20 s" if duration else "default-length"
    console.print(render(results, f"Robustness: ours / VQF, {seeds} seed(s), {length} recordings"))
    lost = losses(results)
    console.print(f"ours loses (ratio > 1) in {len(lost)} of {len(results) * len(COLUMNS)} cells:")
    for line in lost:
        console.print(f"  {line}")
    if args.json is not None:
        args.json.write_text(json.dumps({"seeds": seeds, "duration_s": duration, "rows": results}))
    if args.markdown is not None:
        length = "20 s" if duration else "default-length (60 s)"
        head = f"*{seeds} seed(s) a row, {length} recordings; ours / VQF (ours° / VQF°), bold: ours loses*"
        lost_text = f"Ours loses (ratio > 1) in {len(lost)} of {len(results) * len(COLUMNS)} cells"
        lost_text += ":\n\n" + "\n".join(f"- {line}" for line in lost) if lost else "."
        _markdown.write(args.markdown, [head + "\n\n" + markdown(results).rstrip(), lost_text])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
