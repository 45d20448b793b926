"""A replica of PX4's Q attitude estimator (`attitude_estimator_q`), for the benchmarks only.

The log `px4_sample.ulg` (PX4 `fd483321`, early 2017, `SYS_MC_EST_GROUP` 1) carries this
estimator's `vehicle_attitude`; to judge our filter against it we need to know how wrong it is
itself, so we rerun its published algorithm on inputs whose truth we know (benchmarks/_nees_q.py).
Written from the algorithm's description, in our own words. Per IMU sample, in PX4's frames (body
FRD, world NED, quaternion [w, x, y, z] body to world):

- the gyro and the accelerometer pass a 2nd-order Butterworth low-pass (30 Hz, designed for
  250 Hz, as that firmware's `LowPassFilter2p(250, 30)`, zero initial state; the log shows it: its
  `vehicle_attitude` rates minus the low-passed gyro stay within 0.002-0.02 °/s of a constant
  where the raw gyro's differ by 0.04 °/s at rest and 4-6 °/s in the turns);
- initialisation on the first sample: world down = −a/|a|, north = the magnetometer's part
  orthogonal to it, east = down × north, then the declination turned in about the world's z;
- a correction rate `corr` (body frame, rad/s): the magnetometer's heading error about the world's
  z (the field's world image's atan2(y, x) minus the declination), weight ATT_W_MAG, times up to 10
  above 50 °/s of spin; plus the accelerometer's: (world down seen in the body) × (a − a_pos)/|…|,
  weight ATT_W_ACC (a_pos: with ATT_ACC_COMP, the change of the GPS velocity between its last two
  fixes over their interval, turned into the body with the attitude of the sample the new fix
  arrives at and held until the next; none in this log, whose position estimate never has a
  valid horizontal velocity);
- below 0.175 rad/s of spin the gyro-bias estimate integrates the correction, gain ATT_W_GYRO_BIAS,
  each axis clipped to ±ATT_BIAS_MAX;
- the quaternion is integrated with (gyro + bias + corr), q += ½ q ⊗ (0, ω) dt, and normalised;
  dt is the time since the previous sample, at most 0.02 s (the first 1e-5 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

# PX4's unset relative stamp in sensor_combined (INT32_MAX): the sensor gave nothing new
_RELATIVE_INVALID = 2147483647


@dataclass(frozen=True)
class QParams:
    """The Q estimator's parameters (PX4 names; rad/s, rad, 1/s)."""

    w_acc: float = 0.2  # ATT_W_ACC
    w_mag: float = 0.1  # ATT_W_MAG
    w_gyro_bias: float = 0.1  # ATT_W_GYRO_BIAS
    bias_max: float = 0.05  # ATT_BIAS_MAX, rad/s
    mag_decl: float = 0.0  # ATT_MAG_DECL, rad
    acc_comp: bool = True  # ATT_ACC_COMP: subtract the GPS velocity's acceleration
    acc_lp_hz: float = 30.0  # the firmware's accelerometer low-pass (0: none)
    gyr_lp_hz: float = 30.0  # and the gyro's
    acc_lp_rate_hz: float = 250.0  # the rate it was designed for

    @classmethod
    def from_ulog_parameters(cls, p: dict) -> QParams:
        """From a ULog's initial parameters (pyulog's `initial_parameters`; ATT_MAG_DECL in °)."""
        d = cls()
        return cls(
            w_acc=float(p.get("ATT_W_ACC", d.w_acc)),
            w_mag=float(p.get("ATT_W_MAG", d.w_mag)),
            w_gyro_bias=float(p.get("ATT_W_GYRO_BIAS", d.w_gyro_bias)),
            bias_max=float(p.get("ATT_BIAS_MAX", d.bias_max)),
            mag_decl=math.radians(float(p.get("ATT_MAG_DECL", 0.0))),
            acc_comp=bool(p.get("ATT_ACC_COMP", 1)),
        )


@numba.njit(cache=True)
def _run(dt, gyr, acc, mag, vel, vel_t, w_acc, w_mag, w_b, b_max, decl, sign, q0, b0):
    n = gyr.shape[0]
    out = np.empty((n, 4))
    bias_out = np.empty((n, 3))
    # initialisation (first sample): rows of the body-to-world matrix are north, east, down
    kx, ky, kz = -acc[0, 0], -acc[0, 1], -acc[0, 2]
    kn = math.sqrt(kx * kx + ky * ky + kz * kz)
    kx, ky, kz = kx / kn, ky / kn, kz / kn
    mk = mag[0, 0] * kx + mag[0, 1] * ky + mag[0, 2] * kz
    ix, iy, iz = mag[0, 0] - kx * mk, mag[0, 1] - ky * mk, mag[0, 2] - kz * mk
    inn = math.sqrt(ix * ix + iy * iy + iz * iz)
    ix, iy, iz = ix / inn, iy / inn, iz / inn
    jx, jy, jz = ky * iz - kz * iy, kz * ix - kx * iz, kx * iy - ky * ix
    r = np.array([[ix, iy, iz], [jx, jy, jz], [kx, ky, kz]])
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        qw, qx = 0.25 * s, (r[2, 1] - r[1, 2]) / s
        qy, qz = (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        qw, qx = (r[2, 1] - r[1, 2]) / s, 0.25 * s
        qy, qz = (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        qw, qx = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s
        qy, qz = 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        qw, qx = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s
        qy, qz = (r[1, 2] + r[2, 1]) / s, 0.25 * s
    # the declination, a turn about the world's z applied on the world side
    cw, sz = math.cos(decl / 2), math.sin(decl / 2)
    qw, qx, qy, qz = cw * qw - sz * qz, cw * qx - sz * qy, cw * qy + sz * qx, cw * qz + sz * qw
    bx, by, bz = b0[0], b0[1], b0[2]
    if np.all(np.isfinite(q0)):  # a given state instead (an estimator that ran before)
        qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    out[0] = (qw, qx, qy, qz)
    bias_out[0] = (bx, by, bz)
    px = py = pz = 0.0  # the acceleration from the GPS velocity, body frame (held between fixes)
    vx0 = vy0 = vz0 = 0.0
    v_t0 = 0.0
    for t in range(1, n):
        h = dt[t]
        gx, gy, gz = gyr[t, 0], gyr[t, 1], gyr[t, 2]
        spin = math.sqrt(gx * gx + gy * gy + gz * gz)
        # body-to-world matrix of q
        r00 = 1 - 2 * (qy * qy + qz * qz)
        r01 = 2 * (qx * qy - qw * qz)
        r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz)
        r11 = 1 - 2 * (qx * qx + qz * qz)
        r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        # magnetometer: heading error of the field's world image, fed back about the world's z
        mx, my, mz = mag[t, 0], mag[t, 1], mag[t, 2]
        ex = r00 * mx + r01 * my + r02 * mz
        ey = r10 * mx + r11 * my + r12 * mz
        err = math.atan2(ey, ex) - decl
        err = (err + math.pi) % (2 * math.pi) - math.pi
        gain = w_mag * (min(spin / 0.873, 10.0) if spin > 0.873 else 1.0)
        # world (0, 0, -err) in the body frame: the third row of the matrix, times -err
        cx, cy, cz = -err * r20 * gain, -err * r21 * gain, -err * r22 * gain
        # a new GPS velocity: its change since the previous one, into the body with this q
        if not (vel[t, 0] == vel[t, 0]):  # NaN: none valid and recent, compensation off
            px = py = pz = vx0 = vy0 = vz0 = v_t0 = 0.0
        elif vel_t[t] != v_t0:
            if v_t0 != 0.0:
                h_v = vel_t[t] - v_t0
                wx_, wy_, wz_ = (
                    (vel[t, 0] - vx0) / h_v,
                    (vel[t, 1] - vy0) / h_v,
                    (vel[t, 2] - vz0) / h_v,
                )
                px = r00 * wx_ + r10 * wy_ + r20 * wz_
                py = r01 * wx_ + r11 * wy_ + r21 * wz_
                pz = r02 * wx_ + r12 * wy_ + r22 * wz_
            vx0, vy0, vz0, v_t0 = vel[t, 0], vel[t, 1], vel[t, 2], vel_t[t]
        # accelerometer: world down seen in the body, crossed with the measured direction less
        # the GPS acceleration
        ax, ay, az = acc[t, 0] - px, acc[t, 1] - py, acc[t, 2] - pz
        an = math.sqrt(ax * ax + ay * ay + az * az)
        ax, ay, az = ax / an, ay / an, az / an
        cx += sign * w_acc * (r21 * az - r22 * ay)
        cy += sign * w_acc * (r22 * ax - r20 * az)
        cz += sign * w_acc * (r20 * ay - r21 * ax)
        if spin < 0.175:
            bx = min(max(bx + cx * w_b * h, -b_max), b_max)
            by = min(max(by + cy * w_b * h, -b_max), b_max)
            bz = min(max(bz + cz * w_b * h, -b_max), b_max)
        wx, wy, wz = gx + bx + cx, gy + by + cy, gz + bz + cz
        # q += ½ q ⊗ (0, ω) dt
        dw = -qx * wx - qy * wy - qz * wz
        dx = qw * wx + qy * wz - qz * wy
        dy = qw * wy - qx * wz + qz * wx
        dz = qw * wz + qx * wy - qy * wx
        qw, qx, qy, qz = qw + 0.5 * h * dw, qx + 0.5 * h * dx, qy + 0.5 * h * dy, qz + 0.5 * h * dz
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw / qn, qx / qn, qy / qn, qz / qn
        out[t] = (qw, qx, qy, qz)
        bias_out[t] = (bx, by, bz)
    return out, bias_out


def lowpass(x: np.ndarray, hz: float, rate_hz: float = 250.0, settled: bool = False) -> np.ndarray:
    """The firmware's sensor low-pass (2nd-order Butterworth at `hz` for `rate_hz`), causal; x (N,
    3). From a zero state (the firmware's start), or `settled` on the first sample (a filter that
    ran before). hz <= 0: x unchanged."""
    if hz <= 0:
        return x
    from scipy.signal import butter, lfilter, lfilter_zi

    b, a = butter(2, hz / (rate_hz / 2))
    if not settled:
        return lfilter(b, a, x, axis=0)
    return lfilter(b, a, x, axis=0, zi=lfilter_zi(b, a)[:, None] * x[:1])[0]


def q_estimator(
    t: np.ndarray,
    gyr: np.ndarray,
    acc: np.ndarray,
    mag: np.ndarray | None,
    p: QParams = QParams(),
    *,
    vel: np.ndarray | None = None,
    vel_t: np.ndarray | None = None,
    q0: np.ndarray | None = None,
    bias0: np.ndarray | None = None,
    _acc_sign: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The Q estimator's attitude (N, 4; body FRD to NED, w first) and its gyro-bias estimate (N,
    3, rad/s, added to the low-passed gyro) on t (N,) s, gyr (N, 3) rad/s, acc (N, 3) m/s², mag (N, 3) any
    unit (None: no magnetometer, weight 0), all in the body FRD frame. vel (N, 3) m/s NED, vel_t
    (N,) s: with ATT_ACC_COMP, the latest GPS velocity at each sample and its stamp (NaN rows: none
    valid and recent, as PX4's eph < 5 m and 20 ms checks would say; default: none). q0, bias0: the state at the
    first sample (an estimator that had run before; default: initialised from the first sample's
    accelerometer and magnetometer, bias 0; with q0 the low-passes start settled too). `_acc_sign` −1 flips the
    accelerometer correction (a plainly wrong replica, for the tests)."""
    t = np.asarray(t, float)
    dt = np.empty_like(t)
    dt[0] = 1e-5
    dt[1:] = np.clip(np.diff(t), 1e-5, 0.02)
    w_mag = p.w_mag
    if mag is None:
        mag, w_mag = np.tile([1.0, 0.0, 0.0], (len(t), 1)), 0.0
    settled = q0 is not None
    a = lowpass(np.asarray(acc, float), p.acc_lp_hz, p.acc_lp_rate_hz, settled)
    g = lowpass(np.asarray(gyr, float), p.gyr_lp_hz, p.acc_lp_rate_hz, settled)
    if vel is None or not p.acc_comp:
        vel, vel_t = np.full((len(t), 3), np.nan), np.zeros(len(t))
    return _run(
        dt,
        np.ascontiguousarray(g),
        np.ascontiguousarray(a),
        np.ascontiguousarray(mag, dtype=float),
        np.ascontiguousarray(vel, dtype=float),
        np.ascontiguousarray(vel_t, dtype=float),
        p.w_acc,
        w_mag,
        p.w_gyro_bias,
        p.bias_max,
        p.mag_decl,
        _acc_sign,
        np.full(4, np.nan) if q0 is None else np.asarray(q0, float),
        np.zeros(3) if bias0 is None else np.asarray(bias0, float),
    )


# body FLU <-> FRD and world ENU <-> NED: y and z flip in the body, x and y swap and z flips in the
# world (both proper rotations, so the algorithm is the same in either pair of frames)
FLIP = np.array([1.0, -1.0, -1.0])


def ned_frd_to_enu_flu(q: np.ndarray) -> np.ndarray:
    """(N, 4) body-FRD-to-NED quaternions [w, x, y, z] as body-FLU-to-ENU ones."""
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(np.asarray(q)[:, [1, 2, 3, 0]])
    ned_to_enu = Rotation.from_matrix([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    flu_to_frd = Rotation.from_matrix(np.diag(FLIP))
    return (ned_to_enu * r * flu_to_frd).as_quat()[:, [3, 0, 1, 2]]


def q_estimator_flu(t, gyr, acc, mag, p: QParams = QParams(), **kw) -> np.ndarray:
    """`q_estimator` on our frames: inputs body FLU, output (N, 4) body FLU to ENU."""
    m = None if mag is None else mag * FLIP
    q, _ = q_estimator(t, gyr * FLIP, acc * FLIP, m, p, **kw)
    return ned_frd_to_enu_flu(q)
