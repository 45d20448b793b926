"""The estimate both the causal filter and the smoother return."""

from __future__ import annotations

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


@dataclass
class OrientationEstimate:
    """Per-sample orientation estimate.

    Attributes:
        quat: (N, 4) [w, x, y, z], body to ENU world; NaN before the first usable accelerometer sample.
        gyro_bias: (N, 3) rad/s, estimated gyroscope bias (body frame).
        attitude_std: (N, 3) rad, 1σ of the local error δθ (q_true = q ⊗ Exp(δθ)).
        rest: (N,) bool, rest detected.
        flags: (N,) uint8 bit set, see the boolean properties below.
    """

    quat: np.ndarray
    gyro_bias: np.ndarray
    attitude_std: np.ndarray
    rest: np.ndarray
    flags: np.ndarray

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
