"""Scalar quaternion helpers for the compiled kernels: plain floats in, tuples out, no allocation.

Conventions: Hamilton product, [w, x, y, z], body-to-world; angles in rad.
"""

from __future__ import annotations

import math

from numba import njit

# Below this rotation angle (rad) the exponential map uses its Taylor series: the truncation error
# (x^10 terms) is under 1e-17, and the series avoids sin/cos on the hot path.
_SERIES_ANGLE = 0.1


@njit(cache=True, inline="always")
def qmul(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product a ⊗ b."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@njit(cache=True, inline="always")
def qexp(rx, ry, rz):
    """Exp of a rotation vector (rad): returns (w, x, y, z) and the angle (rad)."""
    th2 = rx * rx + ry * ry + rz * rz
    if th2 < _SERIES_ANGLE * _SERIES_ANGLE:
        h2 = 0.25 * th2  # (angle/2)^2
        c = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0 - h2 * (1.0 / 720.0 - h2 / 40320.0)))
        # sin(h)/h / 2 with h = angle/2
        s = 0.5 * (
            1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0 - h2 * (1.0 / 5040.0 - h2 / 362880.0)))
        )
        return c, s * rx, s * ry, s * rz, math.sqrt(th2)
    th = math.sqrt(th2)
    s = math.sin(0.5 * th) / th
    return math.cos(0.5 * th), s * rx, s * ry, s * rz, th


@njit(cache=True, inline="always")
def qrenorm(w, x, y, z):
    """Renormalise a quaternion that is already within ~1e-12 of unit length (no sqrt needed)."""
    k = 1.5 - 0.5 * (w * w + x * x + y * y + z * z)
    return w * k, x * k, y * k, z * k


@njit(cache=True, inline="always")
def qnormalize(w, x, y, z):
    """Normalise a quaternion of any non-zero length."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


@njit(cache=True, inline="always")
def qrotmat(w, x, y, z):
    """Rotation matrix (row-major 9-tuple) of a unit quaternion: v_world = R v_body."""
    xx = x * x
    yy = y * y
    zz = z * z
    xy = x * y
    xz = x * z
    yz = y * z
    wx = w * x
    wy = w * y
    wz = w * z
    return (
        1.0 - 2.0 * (yy + zz),
        2.0 * (xy - wz),
        2.0 * (xz + wy),
        2.0 * (xy + wz),
        1.0 - 2.0 * (xx + zz),
        2.0 * (yz - wx),
        2.0 * (xz - wy),
        2.0 * (yz + wx),
        1.0 - 2.0 * (xx + yy),
    )


@njit(cache=True, inline="always")
def jl_coeffs(th):
    """Coefficients (a, b) of the left Jacobian J_l(φ) = I + a[φ]x + b[φ]x², for angle th = |φ| (rad)."""
    th2 = th * th
    if th < _SERIES_ANGLE:
        a = 0.5 - th2 * (1.0 / 24.0 - th2 * (1.0 / 720.0 - th2 / 40320.0))
        b = 1.0 / 6.0 - th2 * (1.0 / 120.0 - th2 * (1.0 / 5040.0 - th2 / 362880.0))
        return a, b
    return (1.0 - math.cos(th)) / th2, (th - math.sin(th)) / (th2 * th)


@njit(cache=True, inline="always")
def tilt_quat(ax, ay, az):
    """Shortest rotation taking the body vector a to world +z (tilt only, zero heading about +z)."""
    # Scaled by the largest component first: the squares of a 1e-200 vector underflow to 0.
    m = max(abs(ax), abs(ay), abs(az))
    if not m > 0.0 or m == math.inf:  # no direction (zero, NaN or infinite): level
        return 1.0, 0.0, 0.0, 0.0
    ax, ay, az = ax / m, ay / m, az / m
    n = math.sqrt(ax * ax + ay * ay + az * az)
    ux = ax / n
    uy = ay / n
    uz = az / n
    # q = [1 + u·ez, u x ez] normalised; u x ez = (uy, -ux, 0)
    w = 1.0 + uz
    if w < 1e-9:  # upside down: rotate by pi about body x
        return 0.0, 1.0, 0.0, 0.0
    return qnormalize(w, uy, -ux, 0.0)
