"""The estimate both the causal filter and the smoother return."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ._layout import (
    FLAG_ACC_REJECTED,
    FLAG_BIAS_AT_BOUND,
    FLAG_GAP,
    FLAG_MAG_DISTURBED,
    FLAG_MAG_REJECTED,
    FLAG_RELEVELED,
    FLAG_SKIPPED,
)

# Row-major 3x3 from a packed covariance's columns (xx, yy, zz, xy, xz, yz).
_UNPACK = np.array([0, 3, 4, 3, 1, 5, 4, 5, 2])


class FilterFlag(enum.IntFlag):
    """The filter's per-sample bits in `OrientationEstimate.flags` by name: the kernel's FLAG_*
    values themselves (the daemon's wire carries them as the low byte of its status bits)."""

    ACC_REJECTED = FLAG_ACC_REJECTED
    MAG_REJECTED = FLAG_MAG_REJECTED
    MAG_DISTURBED = FLAG_MAG_DISTURBED
    SKIPPED = FLAG_SKIPPED
    GAP = FLAG_GAP
    BIAS_AT_BOUND = FLAG_BIAS_AT_BOUND
    RELEVELED = FLAG_RELEVELED


@dataclass
class OrientationEstimate:
    """Per-sample orientation estimate.

    Attributes:
        quat: (N, 4) [w, x, y, z], body to ENU world; NaN before the first usable accelerometer sample.
        gyro_bias: (N, 3) rad/s, estimated gyroscope bias (body frame).
        attitude_std: (N, 3) rad, 1σ of the local error δθ (q_true = q ⊗ Exp(δθ)).
        rest: (N,) bool, rest detected.
        flags: (N,) uint8 bit set, see the boolean properties below.
        attitude_cov_packed: (N, 6) rad², the attitude error's covariance about the world's
            (ENU) x, y, z axes, packed (xx, yy, zz, xy, xz, yz); `attitude_cov` unpacks it.
        mag_hard_iron: (N, 3) the magnetometer's body-frame hard-iron offset in its raw unit
            (`estimator.hard_iron`; with a calibration, its offset plus the residual learned
            online), subtracted before the filter used the field; None without a magnetometer
            or with `hard_iron=False`. NaN before the first magnetometer sample.
        mag_hard_iron_std: (N, 3) its 1σ, same unit (None likewise).
    """

    quat: np.ndarray
    gyro_bias: np.ndarray
    attitude_std: np.ndarray
    rest: np.ndarray
    flags: np.ndarray
    attitude_cov_packed: np.ndarray
    mag_hard_iron: np.ndarray | None = None
    mag_hard_iron_std: np.ndarray | None = None

    @property
    def attitude_cov(self) -> np.ndarray:
        """(N, 3, 3) rad²: the attitude error's full covariance about the world's (ENU) x, y, z
        axes, Σ_world = R Σ_δθ Rᵀ with R the body-to-world matrix of `quat` and Σ_δθ that of the
        local error (q_true = q ⊗ Exp(δθ)); equivalently that of φ in q_true = Exp(φ) ⊗ q. These
        are the axes of robot_localization's roll, pitch, yaw (sensor_msgs/Imu
        orientation_covariance, REP-145): in 6D the unobservable heading's growing variance is
        [2, 2] whatever the tilt. The unestimated accelerometer bias's tilt variance (the consider
        term of `attitude_std`) is included on x and y. NaN before initialisation."""
        c = np.asarray(self.attitude_cov_packed)
        # One gather, row-major 3x3 from the packed columns (xx, yy, zz, xy, xz, yz); a
        # strided write per element took ~4x as long on a replay's 65,536-sample chunks.
        return c[:, _UNPACK].reshape(-1, 3, 3)

    @property
    def acc_rejected(self) -> np.ndarray:
        """(N,) bool: the gravity (velocity-prior) update was down-weighted as an outlier."""
        return (self.flags & FLAG_ACC_REJECTED) != 0

    @property
    def mag_rejected(self) -> np.ndarray:
        """(N,) bool: the heading update was skipped (disturbed field or innovation gate)."""
        return (self.flags & FLAG_MAG_REJECTED) != 0

    @property
    def mag_disturbed(self) -> np.ndarray:
        """(N,) bool: the field's norm or dip disagrees with the accepted reference."""
        return (self.flags & FLAG_MAG_DISTURBED) != 0

    @property
    def skipped(self) -> np.ndarray:
        """(N,) bool: a non-finite or saturated value in this sample was skipped."""
        return (self.flags & FLAG_SKIPPED) != 0

    @property
    def gap(self) -> np.ndarray:
        """(N,) bool: a gap longer than max_gap_s ended at this sample."""
        return (self.flags & FLAG_GAP) != 0

    @property
    def bias_at_bound(self) -> np.ndarray:
        """(N,) bool: the gyro-bias estimate was held at ±gyro_bias_max_rad_s on some axis (the
        bound is too tight for this sensor, or the estimate was pushed there by a wrong tilt)."""
        return (self.flags & FLAG_BIAS_AT_BOUND) != 0

    @property
    def releveled(self) -> np.ndarray:
        """(N,) bool: the tilt was reset to the quiet accelerometer's vertical at this sample."""
        return (self.flags & FLAG_RELEVELED) != 0

    def __len__(self) -> int:
        return self.quat.shape[0]
