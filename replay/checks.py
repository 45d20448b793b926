"""Sanity checks a recording must pass before it is estimated: clear errors, not wrong results.

`check(rec, source)` raises ValueError naming the file, the sample index and the problem for
timestamps that repeat or go back, and for detectable unit mistakes (accelerometer in g or mg,
gyroscope in °/s); it returns warnings for what the filter survives (non-finite samples).
"""

from __future__ import annotations

import numpy as np

from estimator import rotation
from replay.recording import Recording

G = 9.80665


def check(
    rec: Recording, source: str = "", first_sample: int = 0, previous_t: float | None = None
) -> list[str]:
    """Raise ValueError on unusable input; return a list of warnings for survivable problems.

    When rec is a chunk of a log: `first_sample` is the index of its first sample in the log, and
    `previous_t` (s) the time of the sample before it, which rec's first must come after.
    """
    where = source or rec.meta.get("source", "recording")
    _check_time(rec.t, where, first_sample, previous_t)
    notes = []
    finite = {}
    for name in ("gyr", "acc", "mag"):
        value = getattr(rec, name)
        if value is None:
            continue
        finite[name] = np.all(np.isfinite(value), axis=1)
        bad = ~finite[name]
        if np.any(bad):
            first = int(np.argmax(bad)) + first_sample
            notes.append(
                f"{where}: {int(bad.sum())} samples with non-finite {name} (first at sample "
                f"{first}); the filter skips them"
            )
    acc_norm = np.linalg.norm(rec.acc, axis=1)  # once, for both unit checks
    _check_acc_units(acc_norm, where)
    _check_gyr_units(rec, where, acc_norm, finite["gyr"] & finite["acc"])
    return notes


def _check_time(t: np.ndarray, where: str, first_sample: int, previous_t: float | None) -> None:
    if not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise ValueError(f"{where}: sample {k + first_sample}: timestamp is not finite")
    if previous_t is not None and t.size:  # the chunk before ended at previous_t
        t = np.concatenate([[previous_t], t])
        first_sample -= 1
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        kind = "repeats the previous one" if dt[k - 1] == 0 else "goes back in time"
        raise ValueError(
            f"{where}: sample {k + first_sample}: timestamp {float(t[k])!r} s {kind} "
            f"({float(t[k - 1])!r} s at "
            f"sample {k - 1 + first_sample}); timestamps must increase strictly"
        )


def _check_acc_units(acc_norm: np.ndarray, where: str) -> None:
    norm = acc_norm[np.isfinite(acc_norm)]
    if norm.size == 0:
        raise ValueError(f"{where}: no finite accelerometer sample")
    median = float(np.median(norm))
    # Gravity dominates any IMU recording: the median norm sits near 1 g whatever the motion.
    if 0.5 < median < 1.5:
        raise ValueError(
            f"{where}: acc looks like it is in g (median |acc| = {median:.3f}); the accelerometer "
            f"must be in m/s² (multiply by {G})"
        )
    if 500 < median < 1500:
        raise ValueError(
            f"{where}: acc looks like it is in mg (median |acc| = {median:.1f}); the accelerometer "
            f"must be in m/s² (multiply by {G / 1000})"
        )
    if not 3.0 < median < 30.0:
        raise ValueError(
            f"{where}: median |acc| = {median:.3g}, far from gravity (9.81 m/s²); the accelerometer "
            "must be in m/s²"
        )


def _check_gyr_units(rec: Recording, where: str, acc_norm: np.ndarray, ok: np.ndarray) -> None:
    """°/s read as rad/s turns rotations 57x too fast; the accelerometer's view of gravity tells.

    Between quasi-still moments (|acc| near g), the gyro's rotation must carry the first gravity
    direction onto the second. Try both unit readings and keep the one that explains it.
    `acc_norm` is |acc| per sample, `ok` where both gyr and acc are finite.
    """
    gyr, acc, t = rec.gyr, rec.acc, rec.t
    fast = np.nanpercentile(np.linalg.norm(gyr, axis=1), 99) if len(t) else 0.0
    if fast > 40.0:  # 2300 °/s: beyond every MEMS range, so these are degrees
        raise ValueError(
            f"{where}: gyr reaches {fast:.0f} rad/s (99th percentile), beyond any MEMS gyro; it "
            "looks like °/s: the gyroscope must be in rad/s (multiply by π/180)"
        )
    if ok.sum() < 100 or not np.all(ok):
        return
    still = np.abs(acc_norm - G) < 0.05 * G
    idx = np.flatnonzero(still)
    step = max(1, round(0.2 * rec.rate_hz)) if np.isfinite(rec.rate_hz) else 20
    idx = idx[:: max(1, step)]
    if idx.size < 3:
        return
    dt = np.diff(t, prepend=t[0])
    increments = gyr * dt[:, None]
    cumulative = np.cumsum(increments, axis=0)  # small-step sum: good enough to tell 1x from 57x
    residual = {}
    a0, a1 = acc[idx[:-1]], acc[idx[1:]]
    cos_tilt = np.sum(a0 * a1, axis=1) / (np.linalg.norm(a0, axis=1) * np.linalg.norm(a1, axis=1))
    tilt = np.arccos(np.clip(cos_tilt, -1.0, 1.0))
    moved = tilt > np.deg2rad(2.0)
    if moved.sum() < 5 or np.sum(tilt[moved]) < np.deg2rad(30.0):
        return  # too little rotation seen to judge
    for label, scale in (("rad/s", 1.0), ("°/s", np.pi / 180.0)):
        rv = (cumulative[idx[1:]] - cumulative[idx[:-1]]) * scale
        # Body frame: gravity seen at the end = R(rv)^T gravity at the start.
        predicted = rotation.rotate(rotation.conjugate(rotation.exp(rv)), a0)
        cos = np.sum(predicted * a1, axis=1) / (
            np.linalg.norm(predicted, axis=1) * np.linalg.norm(a1, axis=1)
        )
        residual[label] = float(np.median(np.arccos(np.clip(cos[moved], -1, 1))))
    if residual["°/s"] < 0.3 * residual["rad/s"]:
        raise ValueError(
            f"{where}: gyr looks like it is in °/s: read as rad/s it turns gravity "
            f"{np.rad2deg(residual['rad/s']):.0f}° off the accelerometer's view, read as °/s only "
            f"{np.rad2deg(residual['°/s']):.1f}°; the gyroscope must be in rad/s (multiply by π/180)"
        )
