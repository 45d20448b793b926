"""The simulator: a trajectory, the world's gravity and magnetic field, and a sensor model give a
`Recording` with every true value beside the samples."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from estimator import rotation as rot
from replay.recording import Recording
from replay.synthetic.sensor import (
    CHANNELS,
    STREAM_TIMING,
    SensorModel,
    measure,
    stream_rng,
)
from replay.synthetic.trajectory import AnalyticTrajectory, Trajectory, window

# The world: gravity and the Earth's magnetic field.

GRAVITY_M_S2 = 9.81
GRAVITY_WORLD_M_S2 = np.array([0.0, 0.0, -GRAVITY_M_S2])
MAG_FIELD_UT = 49.0
MAG_DIP_DEG = 60.0


def magnetic_field_enu(total_ut: float, dip_deg: float, declination_deg: float = 0.0) -> np.ndarray:
    """Earth's field in ENU (µT) from its total intensity, dip (positive down) and declination
    (positive east of true north)."""
    dip = math.radians(dip_deg)
    dec = math.radians(declination_deg)
    horizontal = total_ut * math.cos(dip)
    return np.array(
        [horizontal * math.sin(dec), horizontal * math.cos(dec), -total_ut * math.sin(dip)]
    )


MAG_WORLD_UT = magnetic_field_enu(MAG_FIELD_UT, MAG_DIP_DEG)


@dataclass(frozen=True)
class MagneticDisturbance:
    """An extra field during [start_s, end_s], faded in and out over `ramp_s` (C^5 smooth).

    frame "world": a fixed source in the room (the sensor passes a steel cabinet, a magnet);
    frame "body": a source carried with the sensor (a tool, a motor switching on).
    """

    start_s: float
    end_s: float
    field_ut: tuple[float, float, float]
    frame: str = "world"
    ramp_s: float = 0.5

    def __post_init__(self) -> None:
        if self.frame not in ("world", "body"):
            raise ValueError(
                f"MagneticDisturbance.frame must be 'world' or 'body', got {self.frame!r}"
            )
        if not self.end_s > self.start_s:
            raise ValueError("MagneticDisturbance needs end_s > start_s")
        if not self.ramp_s > 0:
            raise ValueError(f"MagneticDisturbance.ramp_s must be > 0, got {self.ramp_s!r}")

    def weight(self, t: np.ndarray) -> np.ndarray:
        return window(self.start_s, self.end_s, self.ramp_s)(np.asarray(t, dtype=float))[0]

    def as_dict(self) -> dict[str, Any]:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "field_ut": list(self.field_ut),
            "frame": self.frame,
            "ramp_s": self.ramp_s,
        }


def check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _hard_iron(value) -> np.ndarray | None:
    if value is None:
        return None
    h = np.asarray(value, dtype=float)
    if h.shape != (3,) or not np.all(np.isfinite(h)):
        raise ValueError(f"mag_hard_iron_ut must be 3 finite numbers (µT), got {value!r}")
    return h


def _soft_iron(value) -> np.ndarray | None:
    if value is None:
        return None
    m = np.asarray(value, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"mag_soft_iron must be a finite 3x3 matrix, got shape {m.shape}")
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12) or np.linalg.eigvalsh(m).min() <= 0:
        raise ValueError("mag_soft_iron must be symmetric positive definite")
    return m


def _robot_magnetics(hard_iron, soft_iron, mag_errors, dtemp, mag_bias) -> dict[str, np.ndarray]:
    """The robot's magnet and steel, and what they add up to through the magnetometer's own gain.

    mag = D R^T m_world + offset + noise (+ body disturbances), with D = M_m(T0) S (at the start
    temperature) and offset = M_m(T) h + b_m(t): what an online hard-iron estimate converges to.
    """
    h = np.zeros(3) if hard_iron is None else hard_iron
    s = np.eye(3) if soft_iron is None else soft_iron
    gain = 1.0 + mag_errors["scale"] + dtemp[:, None] * mag_errors["scale_temp_coeff_per_k"]
    m = mag_errors["misalignment"]
    return {
        "mag_hard_iron_ut": h.copy(),
        "mag_soft_iron": s.copy(),
        "mag_offset_ut": gain * (m @ h) + mag_bias,
        "mag_distortion": ((1.0 + mag_errors["scale"])[:, None] * m) @ s,
    }


def simulate(
    trajectory: Trajectory,
    *,
    duration_s: float,
    rate_hz: float,
    sensor: SensorModel | None = None,
    seed: int = 0,
    mag_world_ut: Sequence[float] | None = None,
    disturbances: Sequence[MagneticDisturbance] = (),
    mag_hard_iron_ut: Sequence[float] | None = None,
    mag_soft_iron: Sequence[Sequence[float]] | None = None,
    mag_gradient_ut_m: Sequence[Sequence[float]] | None = None,
    movement: Callable[[np.ndarray], np.ndarray] | None = None,
    meta: dict[str, Any] | None = None,
) -> Recording:
    """Sample a trajectory through a sensor model.

    Args:
        trajectory: the true motion.
        duration_s: length in seconds; round(duration_s * rate_hz) nominal samples from t = 0.
        rate_hz: nominal output data rate in Hz.
        sensor: error model; None for `SensorModel()` (typical MEMS).
        seed: fixes the sensor errors and the timing (the trajectory is already fixed).
        mag_world_ut: Earth's field in ENU, µT; None for `MAG_WORLD_UT`.
        disturbances: magnetic disturbances added to the field.
        mag_hard_iron_ut: (3,) µT, a field fixed in the body (a magnet or motor on the robot),
            added to what the magnetometer's element sees; None for none.
        mag_soft_iron: (3, 3) symmetric positive definite, near identity: steel on the robot
            distorting the ambient field (Earth and world disturbances) before the hard iron and
            the body-frame disturbances add; None for the identity.
        mag_gradient_ut_m: (3, 3) µT/m, the world field's gradient (row i: ∂B_i/∂(x, y, z),
            ENU): an inhomogeneous field, B(p) = mag_world_ut + G p at the trajectory's position
            p (m; needs an `AnalyticTrajectory` with `position`); None for a uniform field.
        movement: t -> bool mask of the samples a metric scores; None scores all.
        meta: extra entries for `Recording.meta`.
    """
    duration_s = check_positive("duration_s", duration_s)
    rate_hz = check_positive("rate_hz", rate_hz)
    sensor = SensorModel() if sensor is None else sensor
    if not isinstance(sensor, SensorModel):
        raise TypeError(f"sensor must be a SensorModel, got {type(sensor).__name__}")
    m_world0 = MAG_WORLD_UT if mag_world_ut is None else np.asarray(mag_world_ut, dtype=float)
    hard_iron = _hard_iron(mag_hard_iron_ut)
    soft_iron = _soft_iron(mag_soft_iron)
    n = max(round(duration_s * rate_hz), 2)

    # Timing: the recorded t is the instant the sample was taken.
    timing = stream_rng(seed, STREAM_TIMING)
    index = np.arange(n)
    jitter = sensor.timestamp_jitter_std_s * timing.standard_normal(n)
    jitter = np.clip(jitter, -0.45 / rate_hz, 0.45 / rate_hz)
    t = index / rate_hz + jitter
    keep = timing.random(n) >= sensor.drop_probability
    keep[0] = True

    quat, omega, alpha = trajectory.orientation(t)
    # a delayed sensor sees the motion as it was output_delay_s earlier; quat stays the truth at t
    t_seen = t - sensor.output_delay_s
    seen, omega, alpha = (
        trajectory.orientation(t_seen) if sensor.output_delay_s else (quat, omega, alpha)
    )
    lin_acc = np.asarray(trajectory.linear_acceleration(t_seen, seen), dtype=float)
    back = rot.conjugate(seen)
    specific_force = rot.rotate(back, lin_acc - GRAVITY_WORLD_M_S2)

    m_world = np.broadcast_to(m_world0, (n, 3)).copy()
    if mag_gradient_ut_m is not None:
        grad = np.asarray(mag_gradient_ut_m, dtype=float)
        if grad.shape != (3, 3) or not np.all(np.isfinite(grad)):
            raise ValueError(f"mag_gradient_ut_m must be a finite (3, 3) µT/m, got {grad!r}")
        if not (isinstance(trajectory, AnalyticTrajectory) and trajectory.position is not None):
            raise ValueError("mag_gradient_ut_m needs an AnalyticTrajectory with a position")
        m_world += trajectory.position_truth(t_seen)[0] @ grad.T
    m_body_extra = np.zeros((n, 3))
    disturbed = np.zeros(n, dtype=bool)
    for d in disturbances:
        wgt = d.weight(t_seen)
        disturbed |= wgt > 0
        target = m_world if d.frame == "world" else m_body_extra
        target += wgt[:, None] * np.asarray(d.field_ut, dtype=float)
    mag_body = rot.rotate(back, m_world)
    if soft_iron is not None:
        mag_body = mag_body @ soft_iron.T
    mag_body = mag_body + m_body_extra
    if hard_iron is not None:
        mag_body = mag_body + hard_iron

    if sensor.temperature_rise_k != 0:
        temperature = sensor.temperature_start_c + sensor.temperature_rise_k * (
            1.0 - np.exp(-(t - t[0]) / sensor.temperature_time_constant_s)
        )
    else:
        temperature = np.full(n, sensor.temperature_start_c)
    dtemp = temperature - sensor.temperature_start_c

    samples, biases, errors = {}, {}, {}
    for channel, (name, true) in enumerate(
        zip(CHANNELS, (omega, specific_force, mag_body), strict=True)
    ):
        samples[name], biases[name], errors[name] = measure(
            true, sensor.channel_params(name), seed, channel, t, dtemp, rate_hz
        )

    def kept(x):
        return x[keep]

    truth = {
        "sample_index": index[keep],
        "angular_velocity_rad_s": kept(omega),
        "angular_acceleration_rad_s2": kept(alpha),
        "linear_acceleration_world_m_s2": kept(lin_acc),
        "specific_force_m_s2": kept(specific_force),
        "mag_world_ut": kept(m_world),
        "mag_body_ut": kept(mag_body),
        "mag_disturbed": kept(disturbed),
        "temperature_c": kept(temperature),
        "acc_bias_m_s2": kept(biases["acc"]),
        "mag_bias_ut": kept(biases["mag"]),
        **_robot_magnetics(hard_iron, soft_iron, errors["mag"], dtemp[keep], biases["mag"][keep]),
    }
    if isinstance(trajectory, AnalyticTrajectory) and trajectory.position is not None:
        p, v, _ = trajectory.position_truth(t)
        truth["position_world_m"] = kept(p)
        truth["velocity_world_m_s"] = kept(v)
    for name in CHANNELS:
        e = errors[name]
        truth[f"{name}_noise"] = kept(e.pop("noise"))
        for key, value in e.items():
            truth[f"{name}_{key}"] = value

    info: dict[str, Any] = {
        "sensor": sensor.as_dict(),
        "seed": seed,
        "duration_s": duration_s,
        "gravity_world_m_s2": GRAVITY_WORLD_M_S2.tolist(),
        "mag_earth_world_ut": np.asarray(m_world0).tolist(),
        "mag_disturbances": [d.as_dict() for d in disturbances],
        "mag_disturbance_intervals_s": [(d.start_s, d.end_s) for d in disturbances],
        "dropped_samples": int(n - keep.sum()),
        "truth": truth,
    }
    info.update(meta or {})
    t_kept = kept(t)
    return Recording(
        t=t_kept,
        gyr=kept(samples["gyro"]),
        acc=kept(samples["acc"]),
        mag=kept(samples["mag"]),
        quat=kept(quat),
        gyro_bias=kept(biases["gyro"]),
        movement=None if movement is None else np.asarray(movement(t_kept), dtype=bool),
        rate_hz=rate_hz,
        meta=info,
    )
