"""The named scenarios: motions (and magnetic surroundings) drawn from a seed, for `generate`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from estimator import rotation as rot
from replay.recording import Recording
from replay.synthetic.sensor import DEG, STREAM_MOTION, SensorModel, stream_rng
from replay.synthetic.simulator import (
    MAG_FIELD_UT,
    MagneticDisturbance,
    check_positive,
    simulate,
)
from replay.synthetic.trajectory import (
    AXIS,
    AnalyticTrajectory,
    Bump,
    Const,
    Factor,
    Fn,
    Pulse,
    Ramp,
    Sines,
    Step,
    Trajectory,
    Warp,
    lift,
    pausing_clock,
    window,
)

_REST_S = 2.0  # every moving scenario starts still, as BROAD's trials do
_RAMP_S = 2.0  # and fades its motion in over this long


@dataclass
class Plan:
    """A scenario's motion and magnetic surroundings, before a sensor samples them (`plan`).

    Change a field with `dataclasses.replace` (another disturbance, a magnet on the robot) and
    sample it with `record`, to compose motions and surroundings the registry does not name.
    """

    trajectory: Trajectory
    disturbances: tuple[MagneticDisturbance, ...] = ()
    moving_from_s: float | None = _REST_S  # None: the metric scores every sample
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    hard_iron_ut: np.ndarray | None = None  # (3,) µT, fixed in the body: a magnet on the robot
    soft_iron: np.ndarray | None = None  # (3, 3) symmetric, near identity: steel on the robot
    mag_gradient_ut_m: np.ndarray | None = None  # (3, 3) µT/m: an inhomogeneous world field
    duration_s: float = 0.0  # s, set by `plan`
    rate_hz: float = 0.0  # Hz, the scenario's default, set by `plan`

    def record(
        self, seed: int = 0, rate_hz: float | None = None, sensor: SensorModel | None = None
    ) -> Recording:
        """Sample the plan through a sensor model (None: `SensorModel()`) at rate_hz (None:
        the scenario's default); `seed` fixes the sensor's errors and timing."""
        rate_hz = self.rate_hz if rate_hz is None else rate_hz
        moving_from = self.moving_from_s
        return simulate(
            self.trajectory,
            duration_s=self.duration_s,
            rate_hz=rate_hz,
            sensor=sensor,
            seed=int(seed),
            disturbances=self.disturbances,
            mag_hard_iron_ut=self.hard_iron_ut,
            mag_soft_iron=self.soft_iron,
            mag_gradient_ut_m=self.mag_gradient_ut_m,
            movement=None if moving_from is None else (lambda t: t >= moving_from),
            meta=self.meta,
        )


def _wander(
    rng: np.random.Generator,
    peak_rate_rad_s: float,
    f_lo: float,
    f_hi: float,
    n_terms: int = 3,
    t_on: float = _REST_S,
    ramp_s: float = _RAMP_S,
) -> Fn:
    """A band-limited random angle: n sines whose rates add up to peak_rate, faded in at t_on."""
    freqs = rng.uniform(f_lo, f_hi, n_terms)
    phases = rng.uniform(0.0, 2.0 * np.pi, n_terms)
    rates = peak_rate_rad_s * rng.dirichlet(np.ones(n_terms))
    amps = rates / (2.0 * np.pi * freqs)
    return Step(t_on, t_on + ramp_s) * Sines(amps, freqs, phases, t0=t_on)


def _start_pose(rng: np.random.Generator, max_tilt_rad: float = 10 * DEG) -> np.ndarray:
    """(yaw, pitch, roll) of a random heading and a small tilt."""
    return np.array([rng.uniform(-np.pi, np.pi), *rng.uniform(-max_tilt_rad, max_tilt_rad, 2)])


def _ypr_chain(ypr0: np.ndarray, yaw: Fn | float, pitch: Fn | float, roll: Fn | float):
    """Intrinsic ZYX (roll-pitch-yaw, DESIGN's 'ZYX'): q = Rz(yaw) Ry(pitch) Rx(roll)."""
    return [
        (AXIS["z"], lift(yaw) + ypr0[0]),
        (AXIS["y"], lift(pitch) + ypr0[1]),
        (AXIS["x"], lift(roll) + ypr0[2]),
    ]


def _gentle(rng, peak_deg_s: float, f_lo=0.03, f_hi=0.25):
    ypr0 = _start_pose(rng)
    return ypr0, _ypr_chain(
        ypr0,
        _wander(rng, peak_deg_s * DEG, f_lo, f_hi),
        _wander(rng, 0.6 * peak_deg_s * DEG, f_lo, f_hi),
        _wander(rng, 0.6 * peak_deg_s * DEG, f_lo, f_hi),
    )


def _static(rng, duration_s):
    ypr0 = _start_pose(rng, 20 * DEG)
    quat = rot.from_euler(ypr0, "ZYX")
    return Plan(
        AnalyticTrajectory([(0.0, [quat])]),
        moving_from_s=None,
        meta={"euler_zyx_rad": ypr0.tolist()},
    )


def _slow_rotation(rng, duration_s):
    _, chain = _gentle(rng, 30.0)
    return Plan(AnalyticTrajectory([(0.0, chain)]))


def _fast_rotation(rng, duration_s):
    ypr0 = _start_pose(rng)
    chain = _ypr_chain(
        ypr0,
        _wander(rng, 400 * DEG, 0.3, 1.5, 4),
        _wander(rng, 250 * DEG, 0.3, 1.5, 4),
        _wander(rng, 400 * DEG, 0.3, 1.5, 4),
    )
    return Plan(AnalyticTrajectory([(0.0, chain)]))


def _gimbal_lock(rng, duration_s):
    # Pitch swings ±(110..125)° with a 16..20 s period: it passes +90° and -90° every cycle
    # (the first time about 3 s after the motion starts), with yaw and roll moving too.
    ypr0 = np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0])
    amp = rng.uniform(110, 125) * DEG
    freq = 1.0 / rng.uniform(16.0, 20.0)
    pitch = Step(_REST_S, _REST_S + 1.0) * Sines(amp, freq, 0.0, t0=_REST_S)
    chain = _ypr_chain(
        ypr0, _wander(rng, 20 * DEG, 0.03, 0.15), pitch, _wander(rng, 20 * DEG, 0.03, 0.15)
    )
    return Plan(
        AnalyticTrajectory([(0.0, chain)]),
        meta={"pitch_amplitude_rad": amp, "pitch_frequency_hz": freq},
    )


def _spin(rng, duration_s):
    # A top: the body spins about its z axis, up to 1200..1400 °/s, while that axis nutates by a
    # few degrees; spins up over 2 s after the rest, down over the last 3 s if there is time.
    rate = rng.uniform(1200, 1400) * DEG
    up0, up1 = _REST_S, _REST_S + 2.0
    spin = rate * Ramp(up0, up1)
    if duration_s >= 12.0:
        spin = spin - rate * Ramp(duration_s - 4.0, duration_s - 1.0)
    chain = [
        rot.from_euler(np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0]), "ZYX"),
        (AXIS["y"], _wander(rng, 30 * DEG, 0.3, 0.8, 2)),
        (AXIS["x"], _wander(rng, 30 * DEG, 0.3, 0.8, 2)),
        (AXIS["z"], spin),
    ]
    return Plan(AnalyticTrajectory([(0.0, chain)]), meta={"spin_rate_rad_s": rate})


def _translation(rng, duration_s):
    # Rest-to-rest moves (0.5..1.2 m in 0.8..1.3 s: peaks of 3..21 m/s²) alternating with shakes
    # (±3..8 cm at 1.5..3 Hz for 2..4 s: peaks of 3..28 m/s²), while the sensor turns slowly.
    _, chain = _gentle(rng, 15.0)
    axes: list[Fn] = [Const(0.0), Const(0.0), Const(0.0)]
    bursts = []
    t0 = _REST_S + 2.0
    kind = 0
    while True:
        az = rng.uniform(-np.pi, np.pi)
        el = rng.uniform(-0.4, 0.4)
        direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        if kind == 0:
            length, span = rng.uniform(0.5, 1.2), rng.uniform(0.8, 1.3)
            shape: Fn = length * Step(t0, t0 + span)
        else:
            amp, freq, span = rng.uniform(0.03, 0.08), rng.uniform(1.5, 3.0), rng.uniform(2.0, 4.0)
            shape = amp * window(t0, t0 + span, 0.4) * Sines(1.0, freq, 0.0, t0=t0)
        if t0 + span > duration_s:
            break
        axes = [axes[k] + direction[k] * shape for k in range(3)]
        bursts.append(
            {
                "start_s": t0,
                "end_s": t0 + span,
                "kind": ("move", "shake")[kind],
                "direction": direction.tolist(),
            }
        )
        t0 += span + rng.uniform(2.5, 5.0)
        kind = 1 - kind
    return Plan(
        AnalyticTrajectory([(0.0, chain)], position=axes),
        meta={
            "translation_bursts": bursts,
            "translation_intervals_s": [(b["start_s"], b["end_s"]) for b in bursts],
        },
    )


def _gradient(rng, lo_ut_m: float, hi_ut_m: float) -> np.ndarray:
    """(3, 3) µT/m: a random gradient of a source-free field (symmetric and traceless, as
    curl B = 0 and div B = 0 make it), of Frobenius norm uniform in [lo, hi]."""
    a = rng.standard_normal((3, 3))
    g = 0.5 * (a + a.T)
    g -= np.trace(g) / 3.0 * np.eye(3)
    return g * (rng.uniform(lo_ut_m, hi_ut_m) / np.linalg.norm(g))


def _inhomogeneous(rng, duration_s):
    # The translation scenario's turns, moves and shakes, walked through a room whose field
    # changes by 2..6 µT per metre (steel in the floor and walls): the field the body sees
    # moves with its position, with no magnet on the body.
    plan = _translation(rng, duration_s)
    grad = _gradient(rng, 2.0, 6.0)
    return dataclasses.replace(
        plan, mag_gradient_ut_m=grad, meta={**plan.meta, "mag_gradient_ut_m": grad.tolist()}
    )


def _vibration(rng, duration_s):
    # A motor-driven platform: slow turns, body-axis acceleration tones (25..150 Hz, 0.5..2 m/s²
    # each) and small angular tones (15..45 Hz, up to ~25 °/s), all starting at the end of the rest.
    _, chain = _gentle(rng, 10.0)
    on = Step(_REST_S, _REST_S + 1.0)
    for axis in "xyz":
        freqs = rng.uniform(15, 45, 2)
        rates = rng.uniform(3, 12, 2) * DEG
        chain.append(
            (
                AXIS[axis],
                on
                * Sines(
                    rates / (2 * np.pi * freqs), freqs, rng.uniform(0, 2 * np.pi, 2), t0=_REST_S
                ),
            )
        )
    vib = [
        on * Sines(rng.uniform(0.5, 2.0, 3), rng.uniform(25, 150, 3), rng.uniform(0, 2 * np.pi, 3))
        for _ in range(3)
    ]
    return Plan(AnalyticTrajectory([(0.0, chain)], body_vibration=vib))


def _breaks(rng, duration_s):
    # BROAD's "with breaks": turns about all axes (slow-rotation's, twice as fast) that stop
    # where they are for 2..5 s (halting and restarting over 0.5 s) after every 4..10 s of motion.
    _, chain = _gentle(rng, 40.0)
    pauses, t = [], _REST_S + _RAMP_S + rng.uniform(4.0, 10.0)
    while True:
        span = rng.uniform(2.0, 5.0)
        if t + span > duration_s - 1.0:
            break
        pauses.append((t, t + span))
        t += span + rng.uniform(4.0, 10.0)
    clock = pausing_clock(pauses, 0.5)
    warped = [f if isinstance(f, np.ndarray) else (f[0], Warp(f[1], clock)) for f in chain]
    still = [(0.0, _REST_S)] + [(a + 0.5, b - 0.5) for a, b in pauses]
    return Plan(AnalyticTrajectory([(0.0, warped)]), meta={"still_intervals_s": still})


def _tapping(rng, duration_s):
    # BROAD's tapping: slow turns, and bursts of 3..10 taps on the case, 0.15..0.5 s apart, every
    # 3..6 s: each a 10..30 ms acceleration bump of 20..100 m/s² along a random body direction.
    # The taps shake the accelerometer only (a real one also jolts the gyro a little).
    _, chain = _gentle(rng, 15.0)
    axes: list[Fn] = [Const(0.0), Const(0.0), Const(0.0)]
    taps, t = [], _REST_S + _RAMP_S + rng.uniform(0.5, 2.0)
    while t + 2.0 < duration_s:
        for _ in range(rng.integers(3, 11)):
            width, peak = rng.uniform(0.01, 0.03), rng.uniform(20.0, 100.0)
            direction = rng.standard_normal(3)
            direction /= np.linalg.norm(direction)
            bump = Bump(t, t + width)
            axes = [axes[k] + float(peak * direction[k]) * bump for k in range(3)]
            taps.append((t, t + width))
            t += rng.uniform(0.15, 0.5)
        t += rng.uniform(3.0, 6.0)
    traj = AnalyticTrajectory([(0.0, chain)], body_vibration=axes)
    return Plan(traj, meta={"tap_intervals_s": taps})


def _magnetic_disturbance(rng, duration_s):
    # Slow turns; from 8 s, disturbances of 10..40 µT lasting 3..8 s with 0.3..1 s fades, 3..8 s
    # apart: fixed in the world (a steel cabinet, a magnet), every third one carried with the body.
    _, chain = _gentle(rng, 20.0)
    events = []
    t0 = 8.0
    while True:
        span, ramp = rng.uniform(3.0, 8.0), rng.uniform(0.3, 1.0)
        strength = rng.uniform(10.0, 40.0)
        direction = rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        if t0 + span > duration_s:
            break
        frame = "body" if len(events) % 3 == 2 else "world"
        events.append(
            MagneticDisturbance(t0, t0 + span, tuple((strength * direction).tolist()), frame, ramp)
        )
        t0 += span + rng.uniform(3.0, 8.0)
    return Plan(AnalyticTrajectory([(0.0, chain)]), disturbances=tuple(events))


def _calibration_poses() -> np.ndarray:
    """Body-frame 'up' directions: the 6 faces and the 8 corners of a cube (14 poses)."""
    faces = np.vstack([np.eye(3), -np.eye(3)])
    corners = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)]) / np.sqrt(3)
    return np.vstack([faces, corners])


def _align_up(up_body: np.ndarray) -> np.ndarray:
    """A quaternion whose rotation takes the body vector up_body to world +z."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up_body, z)
    s, c = np.linalg.norm(axis), float(up_body @ z)
    if s < 1e-12:
        return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1.0, 0, 0])
    return rot.from_rotvec(axis / s * math.atan2(s, c))


def _calibration(rng, duration_s):
    # A 4 s still start (level), then the 14 cube poses in a seeded order (a random heading and up
    # to 5° of tilt each) held still 2.5..4 s, joined by 1.5..3 s hand turns: the geodesic with a
    # smooth step plus a sideways wobble of up to 8°. The whole schedule takes ~80 s. A shorter
    # duration squeezes the holds and turns (down to 0.6x, so 14 poses fit from ~52 s on) and
    # then cuts the schedule; a longer one repeats the poses in new orders.
    rest = 4.0
    start = rot.from_euler(np.array([rng.uniform(-np.pi, np.pi), 0.0, 0.0]), "ZYX")
    ups = _calibration_poses()
    steps = []  # (target orientation, turn s, hold s, wobble axis, wobble rad)
    natural = rest
    while True:
        for k in rng.permutation(len(ups)):
            tilt = rng.uniform(-5, 5, 2) * DEG
            q_pose = rot.multiply(
                rot.from_euler(np.array([rng.uniform(-np.pi, np.pi), tilt[0], tilt[1]]), "ZYX"),
                _align_up(ups[k]),
            )
            turn_s, hold_s = rng.uniform(1.5, 3.0), rng.uniform(2.5, 4.0)
            wobble_axis = rng.standard_normal(3)
            wobble_axis /= np.linalg.norm(wobble_axis)
            steps.append((q_pose, turn_s, hold_s, wobble_axis, rng.uniform(-8, 8) * DEG))
            natural += turn_s + hold_s
        if duration_s is None or natural >= duration_s:
            break
    squeeze = 1.0
    if duration_s is not None:
        first_cycle = sum(turn + hold for _, turn, hold, _, _ in steps[: len(ups)])
        if rest + first_cycle > duration_s:
            squeeze = max(0.6, (duration_s - rest) / first_cycle)

    segments: list[tuple[float, list[Factor]]] = [(0.0, [start])]
    still = [(0.0, rest)]
    poses = [start]
    t, q_prev = rest, start
    limit = math.inf if duration_s is None else duration_s
    for q_pose, turn_s, hold_s, wobble_axis, wobble in steps:
        if t >= limit:
            break
        turn_s, hold_s = squeeze * turn_s, squeeze * hold_s
        delta = rot.to_rotvec(rot.multiply(rot.conjugate(q_prev), q_pose))
        angle = float(np.linalg.norm(delta))
        axis = delta / angle if angle > 0 else AXIS["z"]
        segments.append(
            (
                t,
                [
                    q_prev,
                    (axis, angle * Step(t, t + turn_s)),
                    (wobble_axis, wobble * Bump(t, t + turn_s)),
                ],
            )
        )
        q_end = rot.multiply(q_prev, rot.from_rotvec(axis * angle))
        segments.append((t + turn_s, [q_end]))
        if t + turn_s < limit:
            still.append((t + turn_s, min(t + turn_s + hold_s, limit)))
            poses.append(q_end)
        t += turn_s + hold_s
        q_prev = q_end
    plan = Plan(
        AnalyticTrajectory(segments),
        moving_from_s=rest,
        meta={"still_intervals_s": still, "poses": np.array(poses), "schedule_squeeze": squeeze},
    )
    return plan, t if duration_s is None else duration_s


# --- A magnet and steel on the robot (hard and soft iron), for scoring a hard-iron estimator ---

_HARD_IRON_RATIO = (0.3, 3.0)  # |h| / |Earth field|
_SOFT_IRON_SPREAD = 0.1  # the soft-iron matrix's eigenvalues are 1 ± up to this


def _turn(t_on: float, angle_rad: float, rate_rad_s: float, ramp_s: float):
    """A turn by angle_rad about one axis at a constant |rate_rad_s|, its rate ramped up and down
    over ramp_s. Returns (angle fn, rate fn, end s)."""
    rate = math.copysign(rate_rad_s, angle_rad)
    t_off = t_on + angle_rad / rate
    angle = rate * (Ramp(t_on, t_on + ramp_s) - Ramp(t_off, t_off + ramp_s))
    rate_fn = rate * (Step(t_on, t_on + ramp_s) - Step(t_off, t_off + ramp_s))
    return angle, rate_fn, t_off + ramp_s


def _full_turn(rng, t_on: float, lo_deg_s: float, hi_deg_s: float):
    """A full turn (±360°) at a random constant rate, ramped over 1.5 s: (angle, rate, end s)."""
    sign = float(rng.choice([-1.0, 1.0]))
    return _turn(t_on, sign * 2.0 * np.pi, float(rng.uniform(lo_deg_s, hi_deg_s)) * DEG, 1.5)


def _magnet(rng, soft: bool) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A body-fixed hard iron of 0.3-3x the Earth field in a uniformly random direction and,
    if `soft`, a symmetric soft-iron matrix V diag(1 + e) V^T, e in ±0.1, V a random rotation.
    Returns (Plan fields, meta)."""
    ratio = rng.uniform(*_HARD_IRON_RATIO)
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    out: dict[str, Any] = {"hard_iron_ut": ratio * MAG_FIELD_UT * direction}
    meta: dict[str, Any] = {"hard_iron_ratio": ratio}
    if soft:
        v, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        eig = 1.0 + rng.uniform(-_SOFT_IRON_SPREAD, _SOFT_IRON_SPREAD, 3)
        m = (v * eig) @ v.T
        out["soft_iron"] = 0.5 * (m + m.T)  # exactly symmetric
        meta["soft_iron_eigenvalues"] = np.sort(eig).tolist()
    return out, meta


def _tumbling(rng, duration_s):
    # A robot picked up and turned about every axis: a full turn about the vertical at
    # 45..90 °/s first, while pitch and roll wander by tens of degrees (0.05..0.25 Hz, up to
    # 30 °/s each) and heading keeps wandering after the turn.
    ypr0 = _start_pose(rng)
    turn, _, turn_end = _full_turn(rng, _REST_S, 45.0, 90.0)
    chain = _ypr_chain(
        ypr0,
        turn + _wander(rng, 30 * DEG, 0.03, 0.2),
        _wander(rng, 30 * DEG, 0.05, 0.25),
        _wander(rng, 30 * DEG, 0.05, 0.25),
    )
    return AnalyticTrajectory([(0.0, chain)]), turn_end, {}


def _ground(rng, duration_s):
    # A wheeled robot on a flat floor (its IMU tilted by up to 2° on its mount): a full turn on
    # the spot at 30..60 °/s, then drives of 3..8 s at 0.3..1.5 m/s (1..2 s speed ramps) with
    # turns of 30..180° at 20..60 °/s (0.5 s rate ramps), some on the spot, some while driving.
    # It turns about the vertical only; the body acceleration is the drive's, forward v' and
    # centripetal v ψ'.
    q_mount = rot.from_euler(np.array([0.0, *rng.uniform(-2, 2, 2) * DEG]), "ZYX")
    yaw, yaw_rate, turn_end = _full_turn(rng, _REST_S, 30.0, 60.0)
    yaw = yaw + float(rng.uniform(-np.pi, np.pi))
    speed: Fn = Const(0.0)
    accel: Fn = Const(0.0)
    t = turn_end + 1.0
    while True:
        drive, v = float(rng.uniform(3.0, 8.0)), float(rng.uniform(0.3, 1.5))
        ramp = float(rng.uniform(1.0, 2.0))
        if t + drive > duration_s:
            break
        up, down = (t, t + ramp), (t + drive - ramp, t + drive)
        speed = speed + v * (Step(*up) - Step(*down))
        accel = accel + v * (Pulse(*up) - Pulse(*down))
        angle = float(rng.uniform(30, 180) * DEG * rng.choice([-1.0, 1.0]))
        rate = float(rng.uniform(20, 60)) * DEG
        span = abs(angle) / rate
        on_the_spot = rng.random() < 0.5
        t_turn = t + drive + 0.5 if on_the_spot else max(t, t + 0.5 * (drive - span))
        turn, turn_rate, end = _turn(t_turn, angle, rate, 0.5)
        yaw, yaw_rate = yaw + turn, yaw_rate + turn_rate
        t = max(t + drive, end) + float(rng.uniform(0.5, 2.0))
    vehicle = (accel, speed * yaw_rate, Const(0.0))  # forward, left, up (m/s²)
    to_sensor = rot.to_matrix(rot.conjugate(q_mount))
    body = [
        sum((float(to_sensor[i, j]) * vehicle[j] for j in range(3)), Const(0.0)) for i in range(3)
    ]
    traj = AnalyticTrajectory([(0.0, [(AXIS["z"], yaw), q_mount])], body_vibration=body)
    return traj, turn_end, {"mount_quat": q_mount.tolist()}


def _with_magnet(motion, soft: bool):
    def build(rng, duration_s):
        traj, turn_end, meta = motion(rng, duration_s)
        magnet, magnet_meta = _magnet(rng, soft)
        meta = {**meta, **magnet_meta, "first_turn_end_s": turn_end}
        return Plan(traj, meta=meta, **magnet)

    return build


@dataclass(frozen=True)
class _Scenario:
    description: str
    duration_s: float | None  # None: the scenario's own schedule decides
    rate_hz: float
    build: Callable[..., Any]


_REGISTRY: dict[str, _Scenario] = {
    "static": _Scenario("still, at a random heading and tilt up to 20°", 60.0, 200.0, _static),
    "slow-rotation": _Scenario(
        "smooth turns about all axes, ~20 °/s typical, peaks up to ~120 °/s",
        60.0,
        200.0,
        _slow_rotation,
    ),
    "fast-rotation": _Scenario(
        "band-limited turns about all axes, 0.3-1.5 Hz, up to ~400 °/s", 60.0, 400.0, _fast_rotation
    ),
    "gimbal-lock": _Scenario(
        "pitch swings through +90° and -90° while yaw and roll move", 60.0, 200.0, _gimbal_lock
    ),
    "spin": _Scenario(
        "spins up to 1200-1400 °/s about body z with nutation, at 1 kHz", 20.0, 1000.0, _spin
    ),
    "translation": _Scenario(
        "slow turns with linear-acceleration bursts: moves and shakes", 60.0, 200.0, _translation
    ),
    "inhomogeneous-field": _Scenario(
        "translation's turns and moves through a field with a 2-6 µT/m gradient, no magnet",
        60.0,
        200.0,
        _inhomogeneous,
    ),
    "vibration": _Scenario(
        "slow turns with 15-150 Hz linear and angular vibration, at 1 kHz", 30.0, 1000.0, _vibration
    ),
    "breaks": _Scenario(
        "turns about all axes that stop where they are for 2-5 s every 4-10 s", 60.0, 200.0, _breaks
    ),
    "tapping": _Scenario(
        "slow turns with bursts of 20-100 m/s² taps on the case, 10-30 ms each, at 400 Hz",
        60.0,
        400.0,
        _tapping,
    ),
    "magnetic-disturbance": _Scenario(
        "slow turns with 10-40 µT disturbance intervals (world and body fixed)",
        60.0,
        200.0,
        _magnetic_disturbance,
    ),
    "calibration": _Scenario(
        "still start, then 14 still poses (cube faces and corners) joined by hand turns",
        None,
        200.0,
        _calibration,
    ),
    "hard-iron": _Scenario(
        "turned about every axis (a full turn first) with a body-fixed magnet of 0.3-3x the Earth field",
        60.0,
        200.0,
        _with_magnet(_tumbling, soft=False),
    ),
    "hard-soft-iron": _Scenario(
        "hard-iron's motion and magnet, plus a soft-iron distortion (eigenvalues 1 ± 0.1)",
        60.0,
        200.0,
        _with_magnet(_tumbling, soft=True),
    ),
    "ground-hard-iron": _Scenario(
        "a wheeled robot turning about the vertical only (a full turn first), body-fixed magnet",
        60.0,
        200.0,
        _with_magnet(_ground, soft=False),
    ),
    "ground-hard-soft-iron": _Scenario(
        "ground-hard-iron's motion and magnet, plus a soft-iron distortion",
        60.0,
        200.0,
        _with_magnet(_ground, soft=True),
    ),
}

SCENARIOS: dict[str, str] = {name: s.description for name, s in _REGISTRY.items()}
"""Scenario name -> short description, for `generate`."""


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    return int(seed)


def _spec(scenario: str) -> _Scenario:
    if scenario not in _REGISTRY:
        raise ValueError(f"unknown scenario {scenario!r}; known: {', '.join(_REGISTRY)}")
    return _REGISTRY[scenario]


def plan(scenario: str, seed: int = 0, duration_s: float | None = None) -> Plan:
    """A named scenario's motion and surroundings drawn from `seed`, not yet sampled.

    `generate(scenario, seed, ...)` is `plan(scenario, seed, ...).record(seed, ...)`.
    """
    spec = _spec(scenario)
    seed = _check_seed(seed)
    if duration_s is not None:
        duration_s = check_positive("duration_s", duration_s)
    motion_rng = stream_rng(seed, STREAM_MOTION)
    if spec.duration_s is None:
        built, duration_s = spec.build(motion_rng, duration_s)
    else:
        duration_s = spec.duration_s if duration_s is None else duration_s
        built = spec.build(motion_rng, duration_s)
    meta = {"scenario": scenario, "description": spec.description, **built.meta}
    return dataclasses.replace(built, meta=meta, duration_s=duration_s, rate_hz=spec.rate_hz)


def generate(
    scenario: str,
    seed: int = 0,
    duration_s: float | None = None,
    rate_hz: float | None = None,
    sensor: SensorModel | None = None,
) -> Recording:
    """A named synthetic recording with exact ground truth, deterministic by seed.

    Args:
        scenario: one of `SCENARIOS`.
        seed: any non-negative int; the same seed gives the same recording.
        duration_s: seconds; None for the scenario's default (`calibration`: its whole schedule).
        rate_hz: nominal sample rate in Hz; None for the scenario's default.
        sensor: error model; None for the typical MEMS `SensorModel()`, `SensorModel.ideal()`
            for noiseless samples.

    Returns:
        A Recording with t, gyr (rad/s), acc (m/s²), mag (µT), the true quat and gyro_bias,
        movement (the samples after the initial rest; None for `static`) and meta (scenario,
        seed, sensor as a dict, and `meta["truth"]` with every other true value).
    """
    _spec(scenario)
    _check_seed(seed)
    if duration_s is not None:
        check_positive("duration_s", duration_s)
    if rate_hz is not None:
        rate_hz = check_positive("rate_hz", rate_hz)
    return plan(scenario, seed, duration_s).record(seed, rate_hz, sensor)
