"""Offline orientation: the forward filter plus a Rauch-Tung-Striebel pass on the full error state."""

from __future__ import annotations

import math

import numpy as np

from ._backward_pass import rts
from ._estimate import OrientationEstimate
from ._kernel import nx_used, rec_size
from .filter import (
    HARD_IRON_DEFAULT,
    OrientationFilter,
    calibrated,
    check_inputs,
    checked_calibration,
    make_hard_iron,
    raw_hard_iron,
)


def smooth(
    t, gyr, acc, mag=None, calibration=None, hard_iron=HARD_IRON_DEFAULT, **params: float
) -> OrientationEstimate:
    """Non-causal estimate from the whole recording.

    Runs the causal filter's kernel forward once, storing per correction block (every
    `update_period_s`) the covariances and transition integrals of the full error state (attitude,
    gyro bias, velocity, position, and the accelerometer bias if enabled); then a compiled
    Rauch-Tung-Striebel backward pass over those blocks smooths the whole error state, so the bias
    and the motion states carry future information back to the attitude. The correction is
    interpolated between block ends. Extra memory: one record of 95 doubles per block of
    `update_period_s` (0.06 s): about 63 bytes per sample at 200 Hz, 127 at 100 Hz (134 doubles
    with estimate_gyro_misalignment on).

    Args:
        t: (N,) s, as `OrientationFilter.update`.
        gyr: (N, 3) rad/s.
        acc: (N, 3) m/s².
        mag: (N, 3) in any consistent unit, or None.
        calibration: as `OrientationFilter`'s.
        hard_iron: as `OrientationFilter`'s. Offline the hard iron is estimated over the whole
            log first and its final value (a constant offset fixed to the body) subtracted from
            every sample, if a magnet was declared and that offset explains the field's norm
            over the whole log (`HardIronEstimator.whole_log_offset`); else nothing is.
        **params: `FilterParams` fields.
    """
    t, gyr, acc, mag = check_inputs(t, gyr, acc, mag)
    n = t.shape[0]
    # The gyro misalignment is a consider state wherever the forward pass holds it (in motion),
    # and the RTS pass over consider states misweights the heading (BROAD offline 9D 1.41° →
    # 1.84° with it on at 0.5°): the smoother leaves it off unless asked.
    params.setdefault("estimate_gyro_misalignment", False)
    fwd = OrientationFilter(hard_iron=False, **params)
    if checked_calibration(calibration) is not None:
        gyr, acc, mag = calibrated(calibration, fwd.params, gyr, acc, mag)
    hi = make_hard_iron(hard_iron, calibration) if mag is not None else None
    if hi is not None:
        hi.update(t, gyr, mag, acc)
        h = np.broadcast_to(hi.h, (n, 3))
        std = np.broadcast_to(hi.std, (n, 3))
        # the final estimate is subtracted from every sample only if the same offset held over
        # the whole log (a magnet on for part of it would be subtracted where it was not);
        # otherwise the prior is, and is reported, its 1σ carrying its distance from the estimate
        if np.all(np.isfinite(h[:1])):
            if not hi.whole_log_offset:
                h0 = hi.prior
                std = np.broadcast_to(np.sqrt(hi.std**2 + (hi.h - h0) ** 2), (n, 3))
                h = np.broadcast_to(h0, (n, 3))
            if np.any(h[0]):
                mag = mag - h
    est = _smooth(fwd, t, gyr, acc, mag)
    if hi is not None:
        est.mag_hard_iron, est.mag_hard_iron_std = (
            np.ascontiguousarray(a) for a in raw_hard_iron(calibration, h, std)
        )
    return est


def _smooth(fwd, t, gyr, acc, mag):
    n = t.shape[0]
    if n == 0:
        return fwd._run(t, gyr, acc, mag)
    nx = int(nx_used(fwd._p))
    # a block ends once its integrated time reaches update_period_s, so this bounds the count
    n_rec = min(n, math.ceil((t[-1] - t[0]) / fwd.params.update_period_s) + 2)
    rec = np.empty((n_rec, int(rec_size(nx))))
    rec_n = np.array([0, 0, n], dtype=np.int64)  # count, pending cut, first magnetometer heading
    est = fwd._run(t, gyr, acc, mag, rec, rec_n)
    rts(fwd._p, rec, int(rec_n[0]), nx, t, est.quat, est.gyro_bias, est.attitude_std,
        est.attitude_cov_packed, int(rec_n[2]),
    )  # fmt: skip
    return est
