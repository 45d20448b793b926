"""Leave-one-group-out cross-validation of the constants tuned on BROAD (`broad.py --xval`).

The trials are split into six disjoint groups (rotation, translation, with breaks,
tapping/vibration, stationary magnet, attached magnet; from trials.json). For each group the
tuned constants are chosen on the other groups only, by one fixed procedure: coordinate descent
from the defaults over a small grid (`GRID`), minimising the mean of four ratios to the anchors
on the training trials (causal 6D inclination / VQF, causal 9D total / VQF, offline 6D / offline
VQF, offline 9D / offline VQF; each a mean of per-trial RMSEs). The same procedure on all trials
gives the in-sample choice. Every (constants, trial, mode) result is cached in an SQLite file in
the temp dir, keyed by the estimator's source, so a rerun or a second fold costs nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from estimator import OrientationFilter, smooth
from replay.metrics import rmse_deg

ROOT = Path(__file__).resolve().parents[1]
# ../shared beside the checkout (CI, /work/main) or above a worktree: the nearest one up the tree
BROAD_DIR = next(
    (
        p / "shared" / "data" / "broad"
        for p in ROOT.parents
        if (p / "shared" / "data" / "broad").is_dir()
    ),
    ROOT.parent / "shared" / "data" / "broad",
)
_DEG = math.pi / 180.0

# The constants the README and the history say were set on the BROAD trials, each with a small
# grid around its default (the default is always one of the values).
GRID: dict[str, tuple[float, ...]] = {
    # magnetometer disturbance logic
    "mag_norm_th": (0.05, 0.1, 0.2),
    "mag_dip_th_rad": (5 * _DEG, 10 * _DEG, 20 * _DEG),
    "mag_gate": (9.0, 16.0, 36.0, 100.0),
    "mag_gate_time_s": (10.0, 20.0, 40.0),
    "mag_heading_std_rad": (1.5 * _DEG, 3 * _DEG, 6 * _DEG),
    "mag_corr_time_s": (1.0, 2.0, 4.0),
    "mag_new_field_time_s": (10.0, 20.0, 40.0),
    "mag_max_reject_time_s": (30.0, 60.0, 120.0),
    # rest detection
    "rest_gyr_th_rad_s": (1 * _DEG, 2 * _DEG, 4 * _DEG),
    "rest_acc_th_m_s2": (0.25, 0.5, 1.0),
    "rest_min_time_s": (0.75, 1.5, 3.0),
    # motion prior and gravity gate
    "velocity_std_m_s": (0.075, 0.15, 0.3),
    "position_std_m": (0.15, 0.3, 0.6),
    "acc_gate": (9.0, 25.0, 100.0),
    "gyro_turn_noise_rad_sqrt_rad": (0.001, 0.002, 0.004),
}
QUICK = (
    "mag_norm_th",
    "mag_gate",
    "mag_heading_std_rad",
    "rest_gyr_th_rad_s",
    "velocity_std_m_s",
    "position_std_m",
)

MODES = ("causal 6D", "causal 9D", "offline 6D", "offline 9D")
METRIC = {"6D": "inclination", "9D": "total"}
ANCHOR = {"causal": "VQF", "offline": "offline VQF"}
# a move of the descent must gain more than this (relative) on the objective
MIN_GAIN = 0.002


def fold_of(groups: Sequence[str]) -> str:
    """The cross-validation group of a trial from its trials.json groups (disjoint)."""
    g = set(groups)
    for name, tags in (
        ("with breaks", {"with_breaks"}),
        ("tapping/vibration", {"tapping", "vibration"}),
        ("stationary magnet", {"stationary_magnet"}),
        ("attached magnet", {"attached_magnet"}),
        ("office/mixed", {"office_environment", "mixed"}),
        ("rotation", {"rotation"}),
        ("translation", {"translation"}),
        ("combined", {"combined"}),
    ):
        if g & tags:
            return name
    return "other"


def _fmt(name: str, v: float) -> str:
    if name.endswith("_rad") or name.endswith("_rad_s"):
        return f"{v / _DEG:g}°" + ("/s" if name.endswith("_rad_s") else "")
    return f"{v:g}"


def describe(params: dict[str, float]) -> str:
    """Short text of the non-default constants ("defaults" if none)."""
    return ", ".join(f"{k}={_fmt(k, v)}" for k, v in sorted(params.items())) or "defaults"


def _code_hash() -> str:
    h = hashlib.sha256(np.__version__.encode())
    for p in [*sorted((ROOT / "estimator").rglob("*.py")), ROOT / "replay" / "metrics.py"]:
        h.update(p.read_bytes())
    try:
        import vqf

        h.update(str(getattr(vqf, "__version__", "")).encode())
    except ImportError:  # pragma: no cover
        pass
    return h.hexdigest()[:16]


class Cache:
    """(key -> JSON) in one SQLite file under the temp dir; the key includes the source's hash."""

    def __init__(self, path: Path | None = None) -> None:
        path = path or Path(tempfile.gettempdir()) / "orient-broad-xval.sqlite"
        self.path = path
        self.db = sqlite3.connect(path)
        self.db.execute("CREATE TABLE IF NOT EXISTS r (k TEXT PRIMARY KEY, v TEXT)")
        self.code = _code_hash()

    def key(self, *parts) -> str:
        return hashlib.sha256(json.dumps([self.code, *parts], sort_keys=True).encode()).hexdigest()

    def get(self, key: str):
        row = self.db.execute("SELECT v FROM r WHERE k = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def put(self, key: str, value) -> None:
        self.db.execute("INSERT OR REPLACE INTO r VALUES (?, ?)", (key, json.dumps(value)))
        self.db.commit()


def _ours(rec, mode: str, params: dict[str, float]):
    kind, dim = mode.split()
    mag = rec.mag if dim == "9D" else None
    if kind == "causal":
        return OrientationFilter(**params).update(rec.t, rec.gyr, rec.acc, mag).quat
    return smooth(rec.t, rec.gyr, rec.acc, mag, **params).quat


def _anchor(rec, mode: str):
    from vqf import VQF, offlineVQF

    kind, dim = mode.split()
    mag = rec.mag if dim == "9D" else None
    if kind == "causal":
        f = VQF(1.0 / rec.rate_hz)
        out = (
            f.updateBatch(rec.gyr, rec.acc, mag)
            if mag is not None
            else f.updateBatch(rec.gyr, rec.acc)
        )
    else:
        out = offlineVQF(rec.gyr, rec.acc, mag, 1.0 / rec.rate_hz)
    return out["quat9D"] if mag is not None else out["quat6D"]


class Runner:
    """Per-trial RMSEs of ours (any constants) and of the anchors, through the cache."""

    def __init__(self, recs, cache: Cache, on_run: Callable[[str], None] | None = None) -> None:
        self.recs = recs
        self.cache = cache
        self.on_run = on_run or (lambda _label: None)
        self.ids = [
            f"{r.meta['trial']}:{Path(r.meta['source']).stat().st_size}:{len(r)}" for r in recs
        ]
        self.runs = 0  # filter runs actually made (cache misses)

    def _get(self, key_parts, compute):
        k = self.cache.key(*key_parts)
        v = self.cache.get(k)
        if v is None:
            v = compute()
            self.cache.put(k, v)
            self.runs += 1
        return v

    def ours(self, params: dict[str, float], mode: str, i: int) -> dict[str, float]:
        # a 6D run does not read the magnetometer's constants: one cache entry for all of them
        p = {
            k: float(v)
            for k, v in params.items()
            if mode.endswith("9D") or not k.startswith("mag_")
        }
        rec = self.recs[i]

        def compute():
            self.on_run(f"{mode} {rec.meta['trial'][:28]}")
            return rmse_deg(_ours(rec, mode, p), rec.quat, rec.movement)

        return self._get(("ours", mode, self.ids[i], sorted(p.items())), compute)

    def anchor(self, mode: str, i: int) -> dict[str, float]:
        rec = self.recs[i]

        def compute():
            self.on_run(f"{ANCHOR[mode.split()[0]]} {mode.split()[1]} {rec.meta['trial'][:24]}")
            return rmse_deg(_anchor(rec, mode), rec.quat, rec.movement)

        return self._get(("anchor", mode, self.ids[i]), compute)

    def score(self, params, mode: str, idx: Sequence[int]) -> float:
        m = METRIC[mode.split()[1]]
        return float(np.mean([self.ours(params, mode, i)[m] for i in idx]))

    def anchor_score(self, mode: str, idx: Sequence[int]) -> float:
        m = METRIC[mode.split()[1]]
        return float(np.mean([self.anchor(mode, i)[m] for i in idx]))

    def ratios(self, params, idx: Sequence[int]) -> dict[str, float]:
        return {m: self.score(params, m, idx) / self.anchor_score(m, idx) for m in MODES}

    def objective(self, params, idx: Sequence[int]) -> float:
        return float(np.mean(list(self.ratios(params, idx).values())))


def select(
    runner: Runner,
    idx: Sequence[int],
    names: Sequence[str],
    sweeps: int = 2,
    status: Callable[[str], None] = lambda _s: None,
) -> dict[str, float]:
    """Coordinate descent from the defaults over GRID[names] on the trials `idx`; returns the
    constants that differ from their defaults. A move must gain more than MIN_GAIN."""
    defaults = OrientationFilter().params
    cur: dict[str, float] = {}
    best = runner.objective(cur, idx)
    for sweep in range(sweeps):
        moved = False
        for name in names:
            status(f"sweep {sweep + 1}: {name}")
            for v in GRID[name]:
                trial = dict(cur)
                if math.isclose(v, getattr(defaults, name)):
                    trial.pop(name, None)
                else:
                    trial[name] = v
                if trial == cur:
                    continue
                f = runner.objective(trial, idx)
                if f < best * (1 - MIN_GAIN):
                    best, cur, moved = f, trial, True
        if not moved:
            break
    return cur


def crossvalidate(
    recs, info, quick: bool = False, cache: Cache | None = None
) -> tuple[str, dict[str, dict[str, float]]]:
    """Run the cross-validation; returns the report (markdown tables) and the constants chosen
    per fold ("all trials": the in-sample choice; else the held-out group's name)."""
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    cache = cache or Cache()
    names = [r.meta["trial"] for r in recs]
    folds = [fold_of(info["trials"].get(n, {}).get("groups", [])) for n in names]
    order = list(dict.fromkeys(folds))
    grid_names = list(QUICK if quick else GRID)
    sweeps = 1 if quick else 2
    everything = list(range(len(recs)))

    t0 = time.perf_counter()
    with Progress(
        SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), transient=True
    ) as prog:
        task = prog.add_task("BROAD cross-validation", total=None)
        state = {"fold": "", "step": "", "run": ""}

        def show():
            prog.update(
                task,
                description=f"[{state['fold']}] {state['step']} | runs {runner.runs}: {state['run']}",
            )

        def on_run(label):
            state["run"] = label
            show()

        def status(s):
            state["step"] = s
            show()

        runner = Runner(recs, cache, on_run)
        chosen: dict[str, dict[str, float]] = {}
        state["fold"] = "all trials"
        chosen["all trials"] = select(runner, everything, grid_names, sweeps, status)
        for g in order:
            state["fold"] = f"without {g}"
            train = [i for i in everything if folds[i] != g]
            chosen[g] = select(runner, train, grid_names, sweeps, status)
        # each constant alone (the others at their defaults), chosen per fold the same way
        alone: dict[str, dict[str, dict[str, float]]] = {}
        for n in grid_names:
            state["fold"] = f"{n} alone"
            alone[n] = {"all trials": select(runner, everything, [n], 1, status)}
            for g in order:
                train = [i for i in everything if folds[i] != g]
                alone[n][g] = select(runner, train, [n], 1, status)
    elapsed = time.perf_counter() - t0

    defaults = OrientationFilter().params
    out: list[str] = []
    out.append(
        f"BROAD leave-one-group-out cross-validation: {len(recs)} trials in {len(order)} groups, "
        f"{len(grid_names)} constants, {sweeps} sweep(s) of coordinate descent; {runner.runs} filter "
        f"runs made in {elapsed:.0f} s (the rest from the cache {cache.path})."
    )
    out.append("Objective: the mean of the four ratios to the anchors on the training trials.\n")

    out.append("Constants chosen (blank: the default)\n")
    cols = ["all trials", *order]
    out.append("| constant | grid | default | " + " | ".join(cols) + " |")
    out.append("| --- | --- | --- | " + " | ".join("---" for _ in cols) + " |")
    for n in grid_names:
        grid = " ".join(_fmt(n, v) for v in GRID[n])
        cells = [_fmt(n, chosen[c][n]) if n in chosen[c] else "" for c in cols]
        out.append(
            f"| `{n}` | {grid} | {_fmt(n, getattr(defaults, n))} | " + " | ".join(cells) + " |"
        )

    def cell(params, mode, idx):
        return runner.score(params, mode, idx) / runner.anchor_score(mode, idx)

    out.append(
        "\nPer group: ours / anchor (mean of per-trial RMSE over the group's trials), "
        "defaults | in-sample (chosen on all trials) | cross-validated (chosen without the group)\n"
    )
    out.append("| group | n | " + " | ".join(f"{m} (anchor °)" for m in MODES) + " |")
    out.append("| --- | --- | " + " | ".join("---" for _ in MODES) + " |")
    for g in order:
        idx = [i for i in everything if folds[i] == g]
        cells = []
        for m in MODES:
            a = runner.anchor_score(m, idx)
            d, s, x = (cell(p, m, idx) for p in ({}, chosen["all trials"], chosen[g]))
            cells.append(f"{d:.3f} \\| {s:.3f} \\| **{x:.3f}** ({a:.2f})")
        out.append(f"| {g} | {len(idx)} | " + " | ".join(cells) + " |")

    # pooled: every trial scored with the constants of its own fold
    targets = {"causal 6D": 1.0, "causal 9D": 0.8, "offline 6D": 1.0, "offline 9D": 0.75}
    out.append(
        "\nAll trials (mean of per-trial RMSE, °; each trial cross-validated with its own fold's "
        "constants), ratio to the anchor of the same run\n"
    )
    out.append(
        "| mode | anchor | defaults | in-sample | cross-validated | target | cross-validated meets it |"
    )
    out.append("| --- | --- | --- | --- | --- | --- | --- |")
    pooled_obj = []
    default_obj = []
    for m in MODES:
        a = runner.anchor_score(m, everything)
        d = runner.score({}, m, everything)
        s = runner.score(chosen["all trials"], m, everything)
        key = METRIC[m.split()[1]]
        x = float(np.mean([runner.ours(chosen[folds[i]], m, i)[key] for i in everything]))
        pooled_obj.append(x / a)
        default_obj.append(d / a)
        ok = x / a <= targets[m]
        out.append(
            f"| {m} {key} | {ANCHOR[m.split()[0]]} {a:.3f}° | {d:.3f}° ({d / a:.3f}x) | "
            f"{s:.3f}° ({s / a:.3f}x) | {x:.3f}° ({x / a:.3f}x) | <= {targets[m]:g}x | "
            f"{'yes' if ok else 'NO'} |"
        )
    px, pd = float(np.mean(pooled_obj)), float(np.mean(default_obj))

    def pooled(ch) -> dict[str, float]:
        """Per mode: the mean over all trials of each trial's RMSE with its fold's constants,
        over the anchor's."""
        r = {}
        for m in MODES:
            key = METRIC[m.split()[1]]
            x = np.mean([runner.ours(ch[folds[i]], m, i)[key] for i in everything])
            r[m] = float(x) / runner.anchor_score(m, everything)
        return r

    out.append(
        "\nEach constant alone (the others at their defaults), chosen per fold over its grid: "
        "pooled cross-validated ratios to the anchors, and the objective (defaults: "
        f"{pd:.4f})\n"
    )
    out.append(
        "| constant | in-sample choice | folds moving it | "
        + " | ".join(MODES)
        + " | objective | change supported |"
    )
    out.append("| --- | --- | --- | " + " | ".join("---" for _ in MODES) + " | --- | --- |")
    for n in grid_names:
        ch = alone[n]
        r = pooled(ch)
        obj = float(np.mean(list(r.values())))
        ins = ch["all trials"]
        moved = [g for g in order if ch[g]]
        supported = bool(ins) and obj < pd * (1 - MIN_GAIN)
        out.append(
            f"| `{n}` | {_fmt(n, ins[n]) if ins else 'default'} | "
            f"{', '.join(f'{g}: {_fmt(n, ch[g][n])}' for g in moved) or '-'} | "
            + " | ".join(f"{r[m]:.3f}" for m in MODES)
            + f" | {obj:.4f} | {'yes' if supported else 'no'} |"
        )
    out.append(
        f"\nObjective on all trials: defaults {pd:.4f}, cross-validated procedure {px:.4f}, "
        f"in-sample choice {runner.objective(chosen['all trials'], everything):.4f}."
    )
    if px < pd * (1 - MIN_GAIN) and chosen["all trials"]:
        out.append(
            "The cross-validated score beats the defaults: the in-sample choice is the candidate "
            f"for new defaults: {describe(chosen['all trials'])}."
        )
    else:
        out.append(
            "The cross-validated score does not beat the defaults: no default should change on "
            "this evidence."
        )
    return "\n".join(out), chosen


def throughput(recs, params_sets: dict[str, dict[str, float]], repeat: int = 3) -> str:
    """Samples/s of ours (each constants set) and the anchors, best of `repeat` interleaved
    passes per (filter, mode, trial); ratios to the anchor of the same run."""
    jobs: list[tuple[str, str, Callable]] = []
    for label, p in params_sets.items():
        for m in MODES:
            jobs.append((label, m, lambda rec, m=m, p=p: _ours(rec, m, p)))
    for m in MODES:
        jobs.append((ANCHOR[m.split()[0]], m, lambda rec, m=m: _anchor(rec, m)))
    for _, _m, fn in jobs:  # warm-up: compiled kernels, caches
        fn(recs[0])
    best: dict[tuple[int, int], float] = {}
    for _ in range(max(1, repeat)):
        for j, (_, _, fn) in enumerate(jobs):
            for i, rec in enumerate(recs):
                t = time.perf_counter()
                fn(rec)
                best[(j, i)] = min(time.perf_counter() - t, best.get((j, i), math.inf))
    n = sum(len(r) for r in recs)
    speed = {
        (lab, m): n / sum(best[(j, i)] for i in range(len(recs)))
        for j, (lab, m, _) in enumerate(jobs)
    }
    target = {"causal": 1.5, "offline": 1.0}
    out = [
        f"\nThroughput (best of {repeat} interleaved passes, {n} samples), ratio to the anchor\n",
        "| constants | " + " | ".join(MODES) + " |",
        "| --- | " + " | ".join("---" for _ in MODES) + " |",
    ]
    for lab in params_sets:
        cells = []
        for m in MODES:
            r = speed[(lab, m)] / speed[(ANCHOR[m.split()[0]], m)]
            t = target[m.split()[0]]
            cells.append(
                f"{speed[(lab, m)] / 1e6:.2f} M/s ({r:.2f}x{'' if r >= t else ', < ' + str(t) + 'x'})"
            )
        out.append(f"| {lab} | " + " | ".join(cells) + " |")
    out.append(
        "| anchors | "
        + " | ".join(
            f"{ANCHOR[m.split()[0]]} {speed[(ANCHOR[m.split()[0]], m)] / 1e6:.2f} M/s"
            for m in MODES
        )
        + " |"
    )
    out.append("Targets: causal >= 1.5x VQF, offline >= 1x offline VQF.")
    return "\n".join(out)
