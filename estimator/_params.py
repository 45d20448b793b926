"""Tunable parameters of the filter (units in the names), their validation, and the kernel's vector."""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields

import numpy as np

from . import _layout as L

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class FilterParams:
    """Defaults for a typical consumer MEMS IMU (one set for every BROAD trial).

    Sensor noise
        gyro_noise_rad_s_sqrt_hz: gyro white noise density.
        gyro_bias_rw_rad_s_sqrt_s: gyro bias random walk.
        gyro_bias_init_std_rad_s: prior 1σ of the initial bias.
        gyro_bias_max_rad_s: the bias estimate is clipped to ±this per axis: a property of the
            sensor (its datasheet's zero-rate offset over temperature, or the configuration);
            the default, 10 °/s, covers the MEMS gyros we know uncalibrated (EuRoC's ADIS16448
            has 4.5 °/s on z). Time spent at the bound is counted and flagged, never silent.
        gyro_turn_noise_rad_sqrt_rad: attitude random walk per √(rad turned), from gyro scale and
            misalignment errors (≈ relative error × 1 rad).
        gyro_scale_std_fraction, gyro_scale_tau_s: 1σ of the residual gyro scale error and its
            correlation time; enter as an attitude noise of density 2 σ² τ |ω|² (rad²/s), so the
            gyro is trusted less while it turns fast. Off (0) by default: on BROAD (a gyro with a
            small scale error, accelerometers disturbed by centripetal acceleration in fast turns)
            it measured far worse; for an uncalibrated gyro at spin rates (synthetic `spin`, typical
            MEMS, 9D) 0.003 with τ = 1 s cut the heading error from ~33° to ~6°.
        acc_noise_m_s2_sqrt_hz: accelerometer white noise density.
        acc_bias_init_std_m_s2, acc_bias_rw_m_s2_sqrt_s: accelerometer bias prior and random walk
            (observable while the sensor turns; an unestimated bias reads as a tilt error). Off (0)
            by default: on BROAD it measured worse, the residual there is not a constant bias.
        acc_bias_unmodelled_std_m_s2: 1σ of the accelerometer bias the filter does not estimate
            (while the bias states are off). It sets where a still sensor's tilt converges (the
            accelerometer's vertical, off by bias/g), so it is added to the reported tilt 1σ as
            a consider term (P itself and the estimate are unchanged). 0.1 m/s² (0.6°): typical
            consumer MEMS uncalibrated (the synthetic SensorModel's figure); set it from
            `orient calibrate`'s residual once calibrated.
    Motion model (what makes gravity observable during motion)
        velocity_std_m_s: stationary 1σ of horizontal velocity (Ornstein-Uhlenbeck prior).
        velocity_tau_s: its correlation time.
        position_std_m: stationary 1σ of horizontal position about a slowly moving centre
            (Ornstein-Uhlenbeck prior): hand-held or mounted motion stays within a working volume,
            so a sustained horizontal acceleration reads as tilt error, not as travel.
        position_tau_s: its correlation time (how long the sensor may stay displaced).
        motion_adapt_tau_s: time constant of the motion-intensity estimate: the velocity and
            position priors' variances are scaled by the low-passed excess of their innovations
            (covariance matching, floored at 1), so a sensor carried faster or farther than
            velocity_std_m_s / position_std_m widens its priors rather than reading the motion
            as tilt. 0 turns it off.
        motion_adapt_max: the largest factor on those variances (16: σ up to 4x).
        zupt_velocity_std_m_s: 1σ of the zero-velocity update while at rest.
        acc_gate: Mahalanobis² beyond which the velocity-prior update is down-weighted.
    Re-levelling (recovery from a large error)
        relevel_gate: Mahalanobis² (2 dof) of the angle between the estimated vertical and the
            low-passed accelerometer's, against the filter's tilt variance plus the low-pass's
            noise, beyond which a quiet sensor counts as disagreeing.
        relevel_min_angle_rad: disagreements below this angle never count (an accelerometer's
            uncalibrated bias is of this order; the gravity updates close such gaps themselves).
        relevel_time_s: how long the disagreement must last while at rest before the tilt is
            reset to the accelerometer's vertical (heading kept) and its covariance re-opened.
    Rest detection
        rest_filter_tau_s, rest_gyr_th_rad_s, rest_acc_th_m_s2, rest_min_time_s;
        rest_bias_floor_rad_s: floor of the zero-rate update's 1σ.
        rest_noise_factor, rest_noise_tau_s: the thresholds adapt to the sensor's noise: each is
            at least rest_noise_factor × the white-noise variance measured from successive
            samples (½|x_k − x_{k−1}|², low-passed with rest_noise_tau_s; slow motion hardly moves
            it), so a noisy sensor at rest still counts as at rest; the zero-rate update's
            variance uses the same measured noise.
        rest_dir_th_rad: how far the low-passed accelerometer may turn while the sensor counts
            as still (raised to what its noise explains): a slow turn about a horizontal axis is
            not rest, whatever its rate. (A slow turn about the vertical is, to a gyro and an
            accelerometer, a bias: the gyro bias bound is the only guard.)
    Magnetometer (heading only)
        mag_heading_std_rad, mag_corr_time_s: residual heading disturbance and its correlation time.
        mag_heading_unmodelled_std_rad: 1σ of the magnetometer's constant heading error (residual
            hard/soft iron after calibration: a bias b on a horizontal field B_h turns the heading
            by b/B_h, the same every block, so averaging does not shrink it). Added to the reported
            heading variance as a consider term once the heading came from the magnetometer (P and
            the estimate are unchanged). 0.04 rad (2.3°): the synthetic SensorModel's 2 µT on its
            24.5 µT horizontal field is 4.7° for a still sensor, about half that on average over a
            turning one's headings (the body-fixed error turns with it); set it from the
            calibration's residual.
        mag_norm_th (relative), mag_dip_th_rad: disturbance thresholds against the accepted field.
        mag_ref_tau_s: time constant of the accepted field's norm/dip.
        mag_new_field_time_s, mag_new_min_gyr_rad_s: accept a new field after it stays consistent
            this long while rotating at least this fast.
        mag_min_undisturbed_time_s, mag_max_reject_time_s, mag_reject_factor: recovery logic.
        mag_gate, mag_gate_time_s: consistency gate on the change of the heading innovation
            against its low-pass (time constant mag_corr_time_s), in units of its variance
            (σ²/2 for the magnetometer's correlated heading error, plus what the gyro may have
            drifted since the last accepted update), and how long it may hold the heading on the
            gyro. It catches disturbances that turn the field without changing its norm or dip.
        mag_gate_turn_fraction: heading error per angle turned that the gate allows the gyro
            (scale and misalignment errors add up coherently in turns, not as a random walk).
    Timing and robustness
        predict_ahead_s: the output orientation is predicted this far past each sample's timestamp
            with the current bias-corrected rate (the state itself is not moved). It compensates
            a sensor whose samples lag their timestamps (the output filter's group delay,
            transport delay): set it to that delay minus half the sample interval, because the
            integration already takes a gyro sample as the mean rate over the interval ending at
            its timestamp. `replay.delay.gyro_delay` measures the delay against a reference.
            Negative values predict backwards. 0 (default) trusts the timestamps.
        update_period_s: covariance and correction rate.
        max_gap_s: longer sample spacings are gaps (no integration, covariance widened).
        gap_rate_std_rad_s: assumed unknown rotation rate during a gap.
        gyro_range_rad_s, acc_range_m_s2: samples at or beyond these are saturated and skipped.
        init_tilt_std_rad, init_heading_std_rad: prior 1σ after initialisation.
        heading_var_max_rad2: cap on the (unobservable in 6D) heading variance.
    """

    gyro_noise_rad_s_sqrt_hz: float = 0.007 * _DEG
    gyro_bias_rw_rad_s_sqrt_s: float = 0.0005 * _DEG
    gyro_bias_init_std_rad_s: float = 0.5 * _DEG
    gyro_bias_max_rad_s: float = 10.0 * _DEG
    gyro_turn_noise_rad_sqrt_rad: float = 0.002
    gyro_scale_std_fraction: float = 0.0
    gyro_scale_tau_s: float = 1.0
    acc_noise_m_s2_sqrt_hz: float = 0.003
    acc_bias_init_std_m_s2: float = 0.0
    acc_bias_rw_m_s2_sqrt_s: float = 0.0
    acc_bias_unmodelled_std_m_s2: float = 0.1
    velocity_std_m_s: float = 0.3
    velocity_tau_s: float = 0.2
    position_std_m: float = 0.3
    position_tau_s: float = 5.0
    zupt_velocity_std_m_s: float = 0.03
    acc_gate: float = 25.0
    rest_filter_tau_s: float = 0.5
    rest_gyr_th_rad_s: float = 2.0 * _DEG
    rest_acc_th_m_s2: float = 0.5
    rest_min_time_s: float = 1.5
    rest_bias_floor_rad_s: float = 0.005 * _DEG
    rest_noise_factor: float = 10.0
    rest_noise_tau_s: float = 2.0
    rest_dir_th_rad: float = 0.3 * _DEG
    mag_heading_std_rad: float = 3.0 * _DEG
    mag_heading_unmodelled_std_rad: float = 0.04
    mag_corr_time_s: float = 2.0
    mag_norm_th: float = 0.1
    mag_dip_th_rad: float = 10.0 * _DEG
    mag_ref_tau_s: float = 20.0
    mag_new_field_time_s: float = 20.0
    mag_new_min_gyr_rad_s: float = 20.0 * _DEG
    mag_min_undisturbed_time_s: float = 0.5
    mag_max_reject_time_s: float = 60.0
    mag_reject_factor: float = 2.0
    mag_gate: float = 16.0
    mag_gate_time_s: float = 20.0
    mag_gate_turn_fraction: float = 0.01
    update_period_s: float = 0.06
    max_gap_s: float = 0.25
    gap_rate_std_rad_s: float = 1.0
    gyro_range_rad_s: float = 2000.0 * _DEG
    acc_range_m_s2: float = 16.0 * 9.80665
    init_tilt_std_rad: float = 5.0 * _DEG
    init_heading_std_rad: float = 10.0 * _DEG
    heading_var_max_rad2: float = 1.0
    predict_ahead_s: float = 0.0
    motion_adapt_tau_s: float = 5.0
    motion_adapt_max: float = 16.0
    relevel_gate: float = 25.0
    relevel_min_angle_rad: float = 1.5 * _DEG
    relevel_time_s: float = 0.5

    def __post_init__(self) -> None:
        positive = {
            "velocity_tau_s",
            "position_std_m",
            "position_tau_s",
            "update_period_s",
            "max_gap_s",
            "rest_filter_tau_s",
            "mag_ref_tau_s",
            "gyro_range_rad_s",
            "acc_range_m_s2",
            "acc_gate",
            "mag_gate",
            "heading_var_max_rad2",
            "velocity_std_m_s",
            "zupt_velocity_std_m_s",
            "mag_heading_std_rad",
            "motion_adapt_max",
            "relevel_gate",
            "rest_noise_tau_s",
        }
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real) or math.isnan(v):
                raise ValueError(f"{f.name} must be a number, got {v!r}")
            v = float(v)  # NumPy scalars (np.float32(0.5), np.int64(25)) are numbers too
            object.__setattr__(self, f.name, v)
            if math.isinf(v) and f.name not in ("gyro_range_rad_s", "acc_range_m_s2"):
                raise ValueError(f"{f.name} must be finite, got {v!r}")
            if v < 0 and f.name != "predict_ahead_s":
                raise ValueError(f"{f.name} must be >= 0, got {v!r}")
            if f.name in positive and not v > 0:
                raise ValueError(f"{f.name} must be > 0, got {v!r}")
        if abs(self.predict_ahead_s) > self.max_gap_s:
            raise ValueError(
                f"predict_ahead_s must be within ±max_gap_s ({self.max_gap_s} s), "
                f"got {self.predict_ahead_s!r}"
            )
        if self.motion_adapt_max < 1.0:
            raise ValueError(f"motion_adapt_max must be >= 1, got {self.motion_adapt_max!r}")
        if self.mag_reject_factor < 1.0:
            raise ValueError(f"mag_reject_factor must be >= 1, got {self.mag_reject_factor!r}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def vector(self) -> np.ndarray:
        """The kernel's parameter vector (float64, length NPARAM)."""
        p = np.zeros(L.NPARAM)
        p[L.P_GYR_NOISE] = self.gyro_noise_rad_s_sqrt_hz
        p[L.P_BIAS_RW] = self.gyro_bias_rw_rad_s_sqrt_s
        p[L.P_BIAS_INIT] = self.gyro_bias_init_std_rad_s
        p[L.P_BIAS_MAX] = self.gyro_bias_max_rad_s
        p[L.P_GYR_SCALE_STD] = self.gyro_turn_noise_rad_sqrt_rad
        p[L.P_ACC_NOISE] = self.acc_noise_m_s2_sqrt_hz
        p[L.P_GYR_SCALE_RATE] = 2.0 * self.gyro_scale_std_fraction**2 * self.gyro_scale_tau_s
        p[L.P_ACC_BIAS_INIT] = self.acc_bias_init_std_m_s2
        p[L.P_ACC_BIAS_RW] = self.acc_bias_rw_m_s2_sqrt_s
        p[L.P_ACC_BIAS_UNMODELLED] = self.acc_bias_unmodelled_std_m_s2
        p[L.P_VEL_STD] = self.velocity_std_m_s
        p[L.P_VEL_TAU] = self.velocity_tau_s
        p[L.P_POS_STD] = self.position_std_m
        p[L.P_POS_TAU] = self.position_tau_s
        p[L.P_ZUPT_STD] = self.zupt_velocity_std_m_s
        p[L.P_ACC_GATE] = self.acc_gate
        p[L.P_REST_TAU] = self.rest_filter_tau_s
        p[L.P_REST_GYR_TH] = self.rest_gyr_th_rad_s
        p[L.P_REST_ACC_TH] = self.rest_acc_th_m_s2
        p[L.P_REST_MIN_T] = self.rest_min_time_s
        p[L.P_REST_BIAS_FLOOR] = self.rest_bias_floor_rad_s
        p[L.P_MAG_HEADING_STD] = self.mag_heading_std_rad
        p[L.P_MAG_HEADING_UNMODELLED] = self.mag_heading_unmodelled_std_rad
        p[L.P_MAG_CORR_T] = self.mag_corr_time_s
        p[L.P_MAG_NORM_TH] = self.mag_norm_th
        p[L.P_MAG_DIP_TH] = self.mag_dip_th_rad
        p[L.P_MAG_REF_TAU] = self.mag_ref_tau_s
        p[L.P_MAG_NEW_T] = self.mag_new_field_time_s
        p[L.P_MAG_NEW_MIN_GYR] = self.mag_new_min_gyr_rad_s
        p[L.P_MAG_MIN_UNDIST_T] = self.mag_min_undisturbed_time_s
        p[L.P_MAG_MAX_REJECT_T] = self.mag_max_reject_time_s
        p[L.P_MAG_REJECT_FACTOR] = self.mag_reject_factor
        p[L.P_MAG_GATE] = self.mag_gate
        p[L.P_MAG_GATE_T] = self.mag_gate_time_s
        p[L.P_MAG_GATE_TURN] = self.mag_gate_turn_fraction
        p[L.P_UPDATE_PERIOD] = self.update_period_s
        p[L.P_MAX_GAP] = self.max_gap_s
        p[L.P_GAP_RATE_STD] = self.gap_rate_std_rad_s
        p[L.P_GYR_RANGE] = self.gyro_range_rad_s
        p[L.P_ACC_RANGE] = self.acc_range_m_s2
        p[L.P_INIT_TILT_STD] = self.init_tilt_std_rad
        p[L.P_INIT_HEADING_STD] = self.init_heading_std_rad
        p[L.P_HEADING_VAR_MAX] = self.heading_var_max_rad2
        p[L.P_PREDICT_AHEAD] = self.predict_ahead_s
        p[L.P_ADAPT_TAU] = self.motion_adapt_tau_s
        p[L.P_ADAPT_MAX] = self.motion_adapt_max
        p[L.P_RELEVEL_GATE] = self.relevel_gate
        p[L.P_RELEVEL_MIN_ANGLE] = self.relevel_min_angle_rad
        p[L.P_RELEVEL_T] = self.relevel_time_s
        p[L.P_REST_NOISE_FACTOR] = self.rest_noise_factor
        p[L.P_REST_NOISE_TAU] = self.rest_noise_tau_s
        p[L.P_REST_DIR_TH] = self.rest_dir_th_rad
        return p


def make_params(params: dict) -> FilterParams:
    """FilterParams from keyword overrides; unknown names raise TypeError listing the valid ones."""
    names = {f.name for f in fields(FilterParams)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise TypeError(f"unknown filter parameter(s) {unknown}; valid: {sorted(names)}")
    return FilterParams(**params)
