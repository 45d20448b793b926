"""Still-interval detection for multi-position calibration, and the checks on what was found.

A calibration session is an initial still period, then still poses joined by hand rotations. Here
we find the poses, say which quiet stretches were not used and why, and whether the poses that
were used are enough (count, spread of gravity over the sphere) - and if not, what to record again.

How a sample is judged still (all per sample, over a centred window of `window_s`):
- the variance of the gyro and of the accelerometer (summed over axes) is at most `threshold`
  times the noise floor. The floor is the variance over the quietest `floor_window_s` stretch of
  the recording (the procedure's initial still period guarantees one), so thresholds follow the
  sensor's own noise rather than fixed numbers;
- the windowed mean rate, less the gyro bias, is under `max_rate_rad_s` (a slow steady turn has
  no gyro variance but still changes the orientation).
A window is only quiet when every sample in it is, so the runs found need no extra trimming.

Quiet "candidates" are found with a loose rate bound (`candidate_rate_rad_s`): stretches where the
sensor was held roughly in place. Each strictly still run of at least `min_still_s` inside one is
a pose; a candidate without one is reported as rejected, with the criterion that failed.

NumPy only: this is on the path of `orient calibrate` before any JAX is imported.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CalibrationError",
    "PoseCoverage",
    "RejectedInterval",
    "StillDetection",
    "StillInterval",
    "check_acc_units",
    "check_gyro_units",
    "describe_up",
    "detect_still",
    "pose_coverage",
    "require_coverage",
]

# Absolute floors of the noise floor (per-axis standard deviations): a perfect sensor reads the
# same value every sample, and a zero floor would make every rounding error "motion".
_GYR_FLOOR_STD_RAD_S = 1e-4
_ACC_FLOOR_STD_M_S2 = 1e-3

# The standard poses: a cube's 6 faces and 8 corners, as the body direction pointing up.
_FACES = np.vstack([np.eye(3), -np.eye(3)])
_CORNERS = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)]) / math.sqrt(3)
STANDARD_POSES = np.vstack([_FACES, _CORNERS])


class CalibrationError(ValueError):
    """The recording cannot be calibrated. `str()` is one line; `details` the full explanation."""

    def __init__(self, message: str, details: list[str] | None = None, detection=None) -> None:
        super().__init__(message)
        self.details = list(details or [])
        self.detection = detection


@dataclass(frozen=True)
class StillInterval:
    """One still pose: samples [start, stop) of the recording.

    acc_mean (3,) m/s² and gyr_mean (3,) rad/s are raw (uncalibrated) means; *_cov_mean (3, 3) the
    covariance of those means assuming white noise (sample covariance / n).
    """

    start: int
    stop: int
    t_start_s: float
    t_stop_s: float
    acc_mean: np.ndarray
    acc_cov_mean: np.ndarray
    gyr_mean: np.ndarray
    gyr_cov_mean: np.ndarray
    mag_mean: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.stop - self.start

    @property
    def duration_s(self) -> float:
        return self.t_stop_s - self.t_start_s

    @property
    def up(self) -> np.ndarray:
        """Unit vector of the raw specific force: the body direction pointing up."""
        return self.acc_mean / np.linalg.norm(self.acc_mean)

    @property
    def centre(self) -> int:
        return (self.start + self.stop - 1) // 2


@dataclass(frozen=True)
class RejectedInterval:
    t_start_s: float
    t_stop_s: float
    reason: str


@dataclass
class StillDetection:
    """What `detect_still` found; `intervals` are the poses in time order."""

    intervals: list[StillInterval]
    rejected: list[RejectedInterval]
    still: np.ndarray  # (N,) bool, the strict criterion per sample
    gyr_floor_var: float  # summed over axes, (rad/s)²
    acc_floor_var: float  # summed over axes, (m/s²)²
    gyro_bias_rad_s: np.ndarray  # rough, from the still samples (for the rate criterion)
    rate_hz: float
    settings: dict[str, float]
    warnings: list[str] = field(default_factory=list)
    initial_still_s: float = 0.0

    def summary_lines(self) -> list[str]:
        lines = []
        for k, iv in enumerate(self.intervals):
            lines.append(
                f"pose {k + 1:2d}: {iv.t_start_s:8.2f}-{iv.t_stop_s:8.2f} s ({iv.duration_s:4.1f} s), "
                f"{describe_up(iv.up)}"
            )
        for r in self.rejected:
            lines.append(f"rejected: {r.t_start_s:8.2f}-{r.t_stop_s:8.2f} s: {r.reason}")
        return lines


def _rate_hz(t: np.ndarray) -> float:
    dt = np.diff(t)
    dt = dt[dt > 0]
    if dt.size == 0:
        raise CalibrationError("the recording has no time span (all timestamps equal)")
    return 1.0 / float(np.median(dt))


def _moving_mean(x: np.ndarray, w: int) -> np.ndarray:
    """Centred moving mean over w samples (shrinking at the ends), x (N, ...)."""
    n = x.shape[0]
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    half = w // 2
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) - half + w, 0, n)
    cnt = (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))
    return (c[hi] - c[lo]) / cnt


def _moving_var(x: np.ndarray, w: int) -> np.ndarray:
    """Centred moving variance of x (N, 3), summed over the axes."""
    xc = x - np.median(x, axis=0)  # centring keeps the running sums well conditioned
    m = _moving_mean(xc, w)
    m2 = _moving_mean(xc * xc, w)
    return np.maximum(m2 - m * m, 0.0).sum(axis=1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _floor(var: np.ndarray, w: int) -> float:
    """Variance of the quietest stretch: the minimum of a w-sample moving mean of `var`."""
    if var.shape[0] <= w:
        return float(np.median(var))
    sm = _moving_mean(var[:, None], w)[w // 2 : var.shape[0] - w // 2, 0]
    return float(np.min(sm))


def _check_arrays(t, gyr, acc, mag):
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 10:
        raise CalibrationError(f"t must have shape (N,) with N >= 10, got {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise CalibrationError("t must be finite and non-decreasing (seconds)")
    out = [t]
    for name, a in (("gyr", gyr), ("acc", acc), ("mag", mag)):
        if a is None:
            out.append(None)
            continue
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (t.shape[0], 3):
            raise CalibrationError(f"{name} must have shape ({t.shape[0]}, 3), got {a.shape}")
        bad = int(np.sum(~np.isfinite(a).all(axis=1)))
        if name == "mag" and bad and t.shape[0] - bad >= 10:
            pass  # a magnetometer sample lost drops only that sample: the fits use the rest
        elif bad:
            raise CalibrationError(
                f"{name} has {bad} non-finite samples; drop them before calibrating"
            )
        out.append(a)
    return out


def detect_still(
    t,
    gyr,
    acc,
    mag=None,
    *,
    window_s: float = 0.5,
    floor_window_s: float = 2.0,
    threshold: float = 4.0,
    min_still_s: float = 1.0,
    max_rate_rad_s: float = 0.015,
    candidate_rate_rad_s: float = 0.2,
) -> StillDetection:
    """Find the still poses of a calibration recording.

    Args:
        t: (N,) s. gyr: (N, 3) rad/s. acc: (N, 3) m/s². mag: (N, 3) µT or None.
        window_s: window of the moving variance and mean, s.
        floor_window_s: length of the quietest stretch that sets the noise floor, s.
        threshold: a sample is still when both variances are at most this times their floor.
        min_still_s: shortest usable pose, s.
        max_rate_rad_s: largest windowed mean rate (less the bias) of a still sample, rad/s
            (raised to 5x the windowed mean's own noise for a noisy gyro).
        candidate_rate_rad_s: stretches slower than this are candidates worth reporting, rad/s.
    """
    t, gyr, acc, mag = _check_arrays(t, gyr, acc, mag)
    rate = _rate_hz(t)
    w = max(5, round(window_s * rate))
    wf = max(w, round(floor_window_s * rate))
    gvar = _moving_var(gyr, w)
    avar = _moving_var(acc, w)
    g_floor = max(_floor(gvar, wf), 3 * _GYR_FLOOR_STD_RAD_S**2)
    a_floor = max(_floor(avar, wf), 3 * _ACC_FLOOR_STD_M_S2**2)
    quiet = (gvar <= threshold * g_floor) & (avar <= threshold * a_floor)
    if not np.any(quiet):
        raise CalibrationError("found no still sample at all: the sensor never rests")
    bias = np.median(gyr[quiet], axis=0)
    gmean = _moving_mean(gyr, w)
    rate_dev = np.linalg.norm(gmean - bias, axis=1)
    # a noisy gyro's windowed mean wanders by ~sqrt(floor / w): never call that a turn
    max_rate_rad_s = max(max_rate_rad_s, 5.0 * math.sqrt(g_floor / w))
    still = quiet & (rate_dev <= max_rate_rad_s)

    min_n = max(2, math.ceil(min_still_s * rate))
    intervals: list[StillInterval] = []
    rejected: list[RejectedInterval] = []
    candidates = _runs(rate_dev <= candidate_rate_rad_s)
    for c0, c1 in candidates:
        if t[c1 - 1] - t[c0] < 0.5 * min_still_s:
            continue  # a turn passing through slow rates, not an attempted pose
        found = False
        longest = 0
        for s0, s1 in _runs(still[c0:c1]):
            s0, s1 = s0 + c0, s1 + c0
            longest = max(longest, s1 - s0)
            if s1 - s0 >= min_n:
                intervals.append(_interval(t, gyr, acc, mag, s0, s1))
                found = True
        if found:
            continue
        gv = float(np.median(gvar[c0:c1])) / g_floor
        av = float(np.median(avar[c0:c1])) / a_floor
        rd = float(np.median(rate_dev[c0:c1]))
        if gv > threshold or av > threshold:
            why = (
                f"moving: gyro variance {gv:.0f}x and accelerometer variance {av:.0f}x the noise "
                f"floor (still means <= {threshold:g}x); rest the sensor on a surface"
            )
        elif rd > max_rate_rad_s:
            why = (
                f"turning slowly at {math.degrees(rd):.2f} deg/s (still means <= "
                f"{math.degrees(max_rate_rad_s):.2f} deg/s)"
            )
        else:
            why = f"still for only {longest / rate:.1f} s (need >= {min_still_s:g} s)"
        rejected.append(RejectedInterval(float(t[c0]), float(t[c1 - 1]), why))
    intervals = _one_per_still_period(t, gyr, acc, mag, intervals, max(2 * window_s, 1.0))

    warnings = []
    initial = 0.0
    if still[0]:
        initial = float(t[_runs(still)[0][1] - 1] - t[0])
    if initial < min_still_s:
        warnings.append(
            "no initial still period: start the recording with the sensor at rest for a few seconds"
        )
    return StillDetection(
        intervals=intervals,
        rejected=rejected,
        still=still,
        gyr_floor_var=g_floor,
        acc_floor_var=a_floor,
        gyro_bias_rad_s=bias,
        rate_hz=rate,
        settings={
            "window_s": window_s,
            "floor_window_s": floor_window_s,
            "threshold": threshold,
            "min_still_s": min_still_s,
            "max_rate_rad_s": max_rate_rad_s,
            "candidate_rate_rad_s": candidate_rate_rad_s,
        },
        warnings=warnings,
        initial_still_s=initial,
    )


# Two still runs whose gravity agrees within this (rad) across a short break are one pose.
_SAME_POSE_RAD = math.radians(1.0)


def _one_per_still_period(t, gyr, acc, mag, intervals, max_gap_s: float) -> list:
    """Still runs of one still period joined: a tap or a twitch shorter than `max_gap_s` splits
    the run, but the sensor did not move to a new pose (gravity within `_SAME_POSE_RAD`, and the
    gyro turned less than that across the break). Two poses counted for one would weigh that
    pose twice and make a "turn" of nothing for the gyro fit. The break's samples stay out."""
    out: list[StillInterval] = []
    dt = np.diff(t, prepend=t[0])
    for iv in sorted(intervals, key=lambda v: v.start):
        if out:
            last = out[-1]
            turn = np.linalg.norm(
                ((gyr[last.stop : iv.start] - last.gyr_mean) * dt[last.stop : iv.start, None]).sum(
                    0
                )
            )
            if (
                iv.t_start_s - last.t_stop_s <= max_gap_s
                and _angle(last.acc_mean, iv.acc_mean) < _SAME_POSE_RAD
                and turn < _SAME_POSE_RAD
            ):
                out[-1] = _joined(t, gyr, acc, mag, last, iv)
                continue
        out.append(iv)
    return out


def _joined(t, gyr, acc, mag, a: StillInterval, b: StillInterval) -> StillInterval:
    """One interval from two runs of one pose: the statistics of both runs' samples, without
    the break between them; start and stop span both."""
    idx = np.r_[a.start : a.stop, b.start : b.stop]
    n = idx.size
    return StillInterval(
        start=a.start,
        stop=b.stop,
        t_start_s=a.t_start_s,
        t_stop_s=b.t_stop_s,
        acc_mean=acc[idx].mean(axis=0),
        acc_cov_mean=np.cov(acc[idx], rowvar=False) / n,
        gyr_mean=gyr[idx].mean(axis=0),
        gyr_cov_mean=np.cov(gyr[idx], rowvar=False) / n,
        mag_mean=None if mag is None else _finite_mean(mag[idx]),
    )


def _finite_mean(v: np.ndarray) -> np.ndarray:
    """The mean of the finite rows of v (N, 3); NaN when none is."""
    ok = np.isfinite(v).all(axis=1)
    return v[ok].mean(axis=0) if ok.any() else np.full(v.shape[1], np.nan)


def _interval(t, gyr, acc, mag, s0: int, s1: int) -> StillInterval:
    n = s1 - s0
    a, g = acc[s0:s1], gyr[s0:s1]
    return StillInterval(
        start=s0,
        stop=s1,
        t_start_s=float(t[s0]),
        t_stop_s=float(t[s1 - 1]),
        acc_mean=a.mean(axis=0),
        acc_cov_mean=np.cov(a, rowvar=False) / n,
        gyr_mean=g.mean(axis=0),
        gyr_cov_mean=np.cov(g, rowvar=False) / n,
        mag_mean=None if mag is None else _finite_mean(mag[s0:s1]),
    )


# --------------------------------------------------------------------------------------------
# Units
# --------------------------------------------------------------------------------------------


def check_acc_units(det: StillDetection, gravity_m_s2: float = 9.81) -> None:
    """Raise CalibrationError when |acc| at rest is not about g in m/s² (g, mg, wrong range)."""
    if not det.intervals:
        return
    norm = float(np.median([np.linalg.norm(iv.acc_mean) for iv in det.intervals]))
    g = gravity_m_s2
    if 0.7 * g <= norm <= 1.3 * g:
        return
    if 0.7 <= norm <= 1.3:
        hint = "looks like g: multiply by 9.80665 to get m/s²"
    elif 700 <= norm <= 1300:
        hint = "looks like mg: multiply by 0.00980665 to get m/s²"
    else:
        hint = "check the unit and the full-scale range setting"
    raise CalibrationError(
        f"the accelerometer reads |a| = {norm:.4g} at rest, expected about {g:g} m/s²: {hint}"
    )


def check_gyro_units(t, gyr, det: StillDetection) -> None:
    """Raise CalibrationError when the gyro's turns disagree with gravity's turns by a unit factor.

    Between two poses the gyro's path length (∫|ω - b| dt, rad) is at least the angle gravity
    turned in the body (it also counts turns about the vertical), and for hand turns at most a
    few times it. Degrees per second read as rad/s make it ~57 times too long.
    """
    t = np.asarray(t, dtype=np.float64)
    gyr = np.asarray(gyr, dtype=np.float64)
    ivs = det.intervals
    bias = np.mean([iv.gyr_mean for iv in ivs], axis=0) if ivs else det.gyro_bias_rad_s
    if np.linalg.norm(bias) > 0.35:
        raise CalibrationError(
            f"the gyro reads {np.linalg.norm(bias):.3g} at rest, implausible in rad/s: if it is in "
            "deg/s multiply by pi/180"
        )
    ratios = []
    for a, b in itertools.pairwise(ivs):
        turn = math.acos(float(np.clip(a.up @ b.up, -1.0, 1.0)))
        if turn < math.radians(20):
            continue
        sl = slice(a.centre, b.centre + 1)
        w = np.linalg.norm(gyr[sl] - bias, axis=1)
        path = float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t[sl])))
        ratios.append(path / turn)
    if len(ratios) < 3:
        return
    r = float(np.median(ratios))
    if r > 15.0:
        raise CalibrationError(
            f"the gyro's turns are {r:.0f}x the turns of gravity between poses: the gyro looks like "
            "deg/s, not rad/s (multiply by pi/180)"
        )
    if r < 0.5:
        raise CalibrationError(
            f"the gyro's turns are only {r:.2f}x the turns of gravity between poses: wrong gyro unit "
            "or scale (expected rad/s)"
        )


# --------------------------------------------------------------------------------------------
# Pose coverage
# --------------------------------------------------------------------------------------------


def describe_up(u: np.ndarray) -> str:
    """Which body direction points up, e.g. '+z up' or '-x+y+z up (corner)'."""
    u = np.asarray(u, dtype=float)
    u = u / np.linalg.norm(u)
    names = "xyz"
    k = int(np.argmax(np.abs(u)))
    if abs(u[k]) > math.cos(math.radians(25)):
        return f"{'+' if u[k] > 0 else '-'}{names[k]} up"
    parts = "".join(f"{'+' if u[i] > 0 else '-'}{names[i]}" for i in range(3) if abs(u[i]) > 0.35)
    return f"{parts} up"


@dataclass(frozen=True)
class PoseCoverage:
    n_poses: int
    n_distinct: int  # directions at least `separation_deg` apart
    min_eigenvalue: float  # of mean(u uᵀ): 1/3 for a uniform spread, 0 when all in a plane
    missing: list[str]  # standard poses far from every recorded one
    covered_signs: dict[str, bool]  # "+x", "-x", ...: some pose within 60° of that axis up


def pose_coverage(ups: np.ndarray, separation_deg: float = 15.0) -> PoseCoverage:
    ups = np.asarray(ups, dtype=float).reshape(-1, 3)
    if ups.shape[0] == 0:
        return PoseCoverage(0, 0, 0.0, [describe_up(p) for p in STANDARD_POSES], {})
    ups = ups / np.linalg.norm(ups, axis=1, keepdims=True)
    distinct: list[np.ndarray] = []
    cos_sep = math.cos(math.radians(separation_deg))
    for u in ups:
        if all(u @ d < cos_sep for d in distinct):
            distinct.append(u)
    scatter = ups.T @ ups / ups.shape[0]
    signs = {}
    for i, name in enumerate("xyz"):
        signs["+" + name] = bool(np.max(ups[:, i]) > 0.5)
        signs["-" + name] = bool(np.min(ups[:, i]) < -0.5)
    missing = [
        describe_up(p) for p in STANDARD_POSES if np.max(ups @ p) < math.cos(math.radians(30))
    ]
    return PoseCoverage(
        n_poses=int(ups.shape[0]),
        n_distinct=len(distinct),
        min_eigenvalue=float(np.linalg.eigvalsh(scatter)[0]),
        missing=missing,
        covered_signs=signs,
    )


def require_coverage(det: StillDetection, min_poses: int = 12) -> PoseCoverage:
    """Raise CalibrationError, saying what to record again, unless the poses are enough and varied."""
    cov = pose_coverage(np.array([iv.up for iv in det.intervals]).reshape(-1, 3))
    problems = []
    if cov.n_distinct < min_poses:
        problems.append(
            f"found {cov.n_distinct} distinct still poses (need >= {min_poses}, held >= "
            f"{det.settings['min_still_s']:g} s each)"
        )
    unseen = [k for k, v in cov.covered_signs.items() if not v]
    if unseen and cov.n_poses:
        problems.append("no pose with " + ", ".join(f"{s} up" for s in unseen))
    if cov.n_poses and cov.min_eigenvalue < 0.08:
        problems.append("the poses' gravity directions lie nearly in one plane")
    if not problems:
        return cov
    need = max(min_poses - cov.n_distinct, 0)
    advice = (
        f"record again: an initial still period, then >= {min_poses} still poses of 3-5 s each, "
        "joined by hand rotations"
    )
    if need and cov.n_distinct:
        advice += f" (at least {need} more distinct poses)"
    if cov.missing and cov.n_poses:
        advice += "; include: " + ", ".join(cov.missing[: max(need, 6)])
    details = [*det.summary_lines(), *det.warnings, *problems, advice]
    raise CalibrationError("; ".join(problems) + "; " + advice, details=details, detection=det)


# --------------------------------------------------------------------------------------------
# Raw counts: the full scale, before the fine fit
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FullScale:
    """Counts to SI, per axis: `si = (counts - offset) / per_unit` (acc per m/s², gyro per rad/s).

    A first, coarse step (as imu_tk starts from): the fine fit then finds the residual scale,
    misalignment and bias in SI, and `compose` folds both into one counts calibration."""

    acc_offset: np.ndarray
    acc_per_m_s2: np.ndarray
    gyr_offset: np.ndarray
    gyr_per_rad_s: float

    def acc(self, counts: np.ndarray) -> np.ndarray:
        return (counts - self.acc_offset) / self.acc_per_m_s2

    def gyr(self, counts: np.ndarray) -> np.ndarray:
        return (counts - self.gyr_offset) / self.gyr_per_rad_s


def _quiet_runs(t, acc, gyr, window_s=0.5, threshold=4.0, min_s=1.0):
    """[start, stop) runs where the accelerometer and gyro variances are near their floors:
    unit-free (ratios to the sensor's own noise), so they work on counts."""
    rate = _rate_hz(t)
    w = max(5, round(window_s * rate))
    avar, gvar = _moving_var(acc, w), _moving_var(gyr, w)
    wf = max(w, round(2.0 * rate))
    quiet = (avar <= threshold * max(_floor(avar, wf), 1e-12)) & (
        gvar <= threshold * max(_floor(gvar, wf), 1e-12)
    )
    return [(a, b) for a, b in _runs(quiet) if t[b - 1] - t[a] >= min_s]


def fit_full_scale(t, gyr, acc, gravity_m_s2: float = 9.81) -> FullScale:
    """The counts-to-SI full scale of an uncalibrated session (t (N,) s, gyr and acc (N, 3) counts).

    Accelerometer: an axis-aligned ellipsoid through the still poses' means (|a| = g at rest).
    Gyro: its offset is the initial still period's mean; its scale makes the gyro's rotation
    between consecutive poses carry gravity from one pose's view of it to the next's.
    """
    t = np.asarray(t, dtype=np.float64)
    gyr = np.asarray(gyr, dtype=np.float64)
    acc = np.asarray(acc, dtype=np.float64)
    runs = _quiet_runs(t, acc, gyr)
    if len(runs) < 6:
        raise CalibrationError(
            f"found {len(runs)} still poses in the raw counts (need >= 6 to fit the full scale)"
        )
    means = np.array([acc[a:b].mean(axis=0) for a, b in runs])
    # Axis-aligned ellipsoid, centre c, semi-axes k: sum(((x - c) / k)²) = 1, linear in
    # p0 x² + p1 y² + p2 z² + p3 x + p4 y + p5 z = 1 once the means are moved near the origin
    # and scaled to about 1 (offsets of 2**15 counts would make the design ill-conditioned).
    mid = 0.5 * (means.max(axis=0) + means.min(axis=0))
    size = float(np.max(np.abs(means - mid)))
    x = (means - mid) / size
    p, *_ = np.linalg.lstsq(np.column_stack([x**2, x]), np.ones(len(x)), rcond=None)
    if np.any(p[:3] <= 0):
        raise CalibrationError("the still poses' accelerometer means do not lie on an ellipsoid")
    c = -p[3:] / (2 * p[:3])
    r2 = 1 + np.sum(p[:3] * c**2)
    centre = mid + c * size
    per_unit = np.sqrt(r2 / p[:3]) * size / gravity_m_s2  # counts per m/s², per axis
    a0, b0 = runs[0]
    offset = gyr[a0:b0].mean(axis=0)
    up = (means - centre) / per_unit
    per_rad_s = _gyro_scale(t, gyr - offset, runs, up)
    return FullScale(centre, per_unit, offset, per_rad_s)


def _gyro_scale(t, gyr0, runs, up) -> float:
    """Counts per rad/s: the scale whose integrated turns best carry gravity between poses."""
    from estimator import rotation

    pairs = [(runs[k][1], runs[k + 1][0], up[k], up[k + 1]) for k in range(len(runs) - 1)]
    pairs = [p for p in pairs if _angle(p[2], p[3]) > math.radians(20.0)]
    if len(pairs) < 3:
        raise CalibrationError("too few turns between the still poses to fit the gyro's scale")
    dt = np.diff(t, prepend=t[0])
    # The turns side by side, padded with no rotation: one step per sample of the longest turn.
    longest = max(j - i + 1 for i, j, _, _ in pairs)
    steps = np.zeros((len(pairs), longest, 3))
    for n, (i, j, _, _) in enumerate(pairs):
        steps[n, : j - i + 1] = gyr0[i : j + 1] * dt[i : j + 1, None]
    u0 = np.array([p[2] for p in pairs])[:, None, :]
    u1 = np.array([p[3] / np.linalg.norm(p[3]) for p in pairs])[:, None, :]

    def miss(per: np.ndarray) -> np.ndarray:
        """Mean angle (rad) between each pose's gravity and the one before carried by the gyro."""
        q = rotation.identity((len(pairs), per.size))
        for k in range(longest):  # the body's rotation, sample by sample
            q = rotation.multiply(q, rotation.exp(steps[:, k, None, :] / per[None, :, None]))
        seen = rotation.rotate(rotation.conjugate(q), np.broadcast_to(u0, (*q.shape[:2], 3)))
        cos = np.sum(seen * u1, axis=-1) / np.linalg.norm(seen, axis=-1)
        return np.arccos(np.clip(cos, -1.0, 1.0)).mean(axis=0)

    grid = np.geomspace(1.0, 1e6, 61)  # counts per rad/s: any 16-bit gyro's range and more
    best = grid[int(np.argmin(miss(grid)))]
    fine = best * np.geomspace(0.8, 1.25, 81)
    errors = miss(fine)
    k = int(np.argmin(errors))
    if errors[k] > math.radians(10.0):
        raise CalibrationError(
            f"no gyro scale carries gravity between the poses (best miss "
            f"{math.degrees(errors[k]):.1f}°): are the gyro and accelerometer the same sensor's?"
        )
    return float(fine[k])


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))


def compose_full_scale(cal, full: FullScale):
    """One calibration of the raw counts: `full` (counts to SI) followed by `cal` (fitted in SI).

    The model stays the module's (`estimator.calibration.models`): with K the counts per unit,
    counts = K diag(1 + s) M x + K b + offset, so the scale becomes K (1 + s) - 1 and the bias
    K b + offset, both in counts (the field names keep their SI units; `fit["units"]` says
    "counts"). `apply_calibration` on counts then gives rad/s and m/s²."""
    from dataclasses import replace

    k_acc, k_gyr = np.asarray(full.acc_per_m_s2), float(full.gyr_per_rad_s)
    sigma = dict(cal.sigma)
    for name, k in (("acc_scale", k_acc), ("acc_bias_m_s2", k_acc), ("gyro_scale", k_gyr),
                    ("gyro_bias_rad_s", k_gyr)):  # fmt: skip
        if name in sigma:
            sigma[name] = np.asarray(sigma[name]) * k
    gsens = cal.gyro_g_sensitivity_rad_s_per_m_s2
    return replace(
        cal,
        acc_scale=k_acc * (1.0 + cal.acc_scale) - 1.0,
        acc_bias_m_s2=k_acc * cal.acc_bias_m_s2 + full.acc_offset,
        gyro_scale=k_gyr * (1.0 + cal.gyro_scale) - 1.0,
        gyro_bias_rad_s=k_gyr * cal.gyro_bias_rad_s + full.gyr_offset,
        gyro_g_sensitivity_rad_s_per_m_s2=None if gsens is None else k_gyr * gsens,
        sigma=sigma,
        fit=dict(
            cal.fit,
            units="counts",
            full_scale_acc_counts_per_m_s2=k_acc.tolist(),
            full_scale_gyro_counts_per_rad_s=k_gyr,
        ),
    )
