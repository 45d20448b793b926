"""The per-sample recursion of the error-state filter, compiled once and shared by live and offline paths.

Model (all SI, world ENU, body-to-world quaternion q, R = R(q)):
  nominal   q ← q ⊗ Exp((ω_meas − b) dt)  every sample (exact exponential map)
  error     R_true = Exp(φ) R,  φ = R δθ  (δθ: local right error; the covariance is carried in these
            world-aligned coordinates because the attitude block of the transition is then exactly I)
            φ' = φ − (∫R dt) δb,   ∫R dt over a step = R J_l(ω dt) dt  (exact)
  velocity  horizontal world velocity v: kinematic v' = v + Σ(R f − g e_z) dt, and an Ornstein-Uhlenbeck
            prior v(t+T) = e^{−T/τ} v(t) + w.  Linear acceleration is therefore the derivative of a bounded
            velocity, not white noise: its low-frequency content vanishes, which is what lets tilt be read
            from the accelerometer during sustained motion.
  position  horizontal world position p: kinematic p' = p + v T + ∬(R f) dt², and an Ornstein-Uhlenbeck
            prior p(t+T) = e^{−T/τp} p(t) + w: the sensor stays within a working volume, so a tilt error,
            which makes the doubly integrated acceleration grow as ½ g φ t², is seen within seconds
            even when the velocity prior alone (whose information on a constant tilt grows only
            linearly in time) would take tens of seconds.
  acc bias  optional body-frame accelerometer bias states (prior 0 by default = off).
  adaptive  the velocity and position priors' variances follow the motion's intensity: a low-passed
            covariance-matching estimate from their own innovations, bounded to [1, max].
  output    q, predicted predict_ahead_s past the timestamp with the last valid rate (a sensor's
            delay compensated); the state itself is not moved.
Covariance work (propagation and all measurement updates) runs once per block of `update_period_s`;
the per-sample path only integrates and accumulates, which keeps it at a few hundred flops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._jit_cache import kernel
from ._layout import (
    FLAG_ACC_REJECTED,
    FLAG_BIAS_AT_BOUND,
    FLAG_GAP,
    FLAG_MAG_DISTURBED,
    FLAG_MAG_REJECTED,
    FLAG_RELEVELED,
    FLAG_SKIPPED,
    NX,
    P_ACC_BIAS_INIT,
    P_ACC_BIAS_RW,
    P_ACC_BIAS_UNMODELLED,
    P_ACC_GATE,
    P_ACC_NOISE,
    P_ACC_RANGE,
    P_ADAPT_MAX,
    P_ADAPT_TAU,
    P_BIAS_INIT,
    P_BIAS_MAX,
    P_BIAS_RW,
    P_GAP_RATE_STD,
    P_GYR_NOISE,
    P_GYR_RANGE,
    P_GYR_SCALE_RATE,
    P_GYR_SCALE_STD,
    P_HEADING_VAR_MAX,
    P_INIT_HEADING_STD,
    P_INIT_TILT_STD,
    P_MAG_CORR_T,
    P_MAG_DIP_TH,
    P_MAG_GATE,
    P_MAG_GATE_T,
    P_MAG_GATE_TURN,
    P_MAG_HEADING_STD,
    P_MAG_HEADING_UNMODELLED,
    P_MAG_MAX_REJECT_T,
    P_MAG_MIN_UNDIST_T,
    P_MAG_NEW_MIN_GYR,
    P_MAG_NEW_T,
    P_MAG_NORM_TH,
    P_MAG_REF_TAU,
    P_MAG_REJECT_FACTOR,
    P_MAX_GAP,
    P_POS_STD,
    P_POS_TAU,
    P_PREDICT_AHEAD,
    P_RELEVEL_GATE,
    P_RELEVEL_INFLATE_T,
    P_RELEVEL_MIN_ANGLE,
    P_RELEVEL_T,
    P_REST_ACC_TH,
    P_REST_BIAS_FLOOR,
    P_REST_DIR_TH,
    P_REST_GATE,
    P_REST_GYR_TH,
    P_REST_MIN_T,
    P_REST_NOISE_FACTOR,
    P_REST_NOISE_TAU,
    P_REST_TAU,
    P_UPDATE_PERIOD,
    P_VEL_STD,
    P_VEL_TAU,
    P_ZUPT_STD,
    R_A,
    R_A2,
    R_BREAK,
    R_DX,
    R_GINFL,
    R_IDX,
    R_ROT,
    R_ROT2,
    R_SI,
    R_T,
    S_A,
    S_A2,
    S_ALP,
    S_ALP0,
    S_ALPHA,
    S_AN,
    S_AN2,
    S_APREV,
    S_AW,
    S_B,
    S_BA,
    S_BCLIP_T,
    S_BT,
    S_DIR_T,
    S_DTC,
    S_FLAGS,
    S_GLP,
    S_GN,
    S_GN2,
    S_GOOD,
    S_GPREV,
    S_GS,
    S_GT,
    S_HINIT,
    S_INIT,
    S_KP,
    S_KV,
    S_LP_INIT,
    S_MCAND_D,
    S_MCAND_N,
    S_MCAND_T,
    S_MDIST,
    S_MDLP,
    S_MGATE_T,
    S_MN,
    S_MPHH,
    S_MREF_D,
    S_MREF_N,
    S_MREJ_T,
    S_MROT,
    S_MROTH,
    S_MS,
    S_MUND_T,
    S_NALPHA,
    S_NGAP,
    S_NRELEVEL,
    S_NSKIP_A,
    S_NSKIP_G,
    S_NSKIP_M,
    S_P,
    S_PP,
    S_Q,
    S_QBEYOND,
    S_RELEVEL_T,
    S_REST,
    S_REST_T,
    S_ROT,
    S_ROT2,
    S_SI,
    S_STD,
    S_T,
    S_V,
    X_B,
    X_BA,
    X_P,
    X_V,
)
from ._scalar import jl_coeffs, qexp, qmul, qnormalize, qrenorm, qrotmat, tilt_quat
from .params import G


@njit(cache=True, inline="always")
def _pidx(i, j):
    return S_P + i * NX + j


@kernel
def _update_1(s, x, h, y, r, tilt_ok, nx):
    """Scalar Kalman update y = h·x + v, var(v) = r, on the error mean x (NX) and P inside s.

    h holds the measurement row in h[:NX]; h[NX:] is scratch for P h. If tilt_ok is False the gain
    on φx, φy is zeroed (heading-only correction) and P is updated in Joseph form, which stays
    correct for any gain. Returns y²/S.
    """
    for i in range(nx):
        a = 0.0
        for j in range(nx):
            hj = h[j]
            if hj != 0.0:
                a += s[_pidx(i, j)] * hj
        h[NX + i] = a
    sv = r
    hx = 0.0
    for i in range(nx):
        sv += h[i] * h[NX + i]
        hx += h[i] * x[i]
    if not sv > 0.0:
        return 0.0
    innov = y - hx
    inv = 1.0 / sv
    if tilt_ok:
        for i in range(nx):
            ki = h[NX + i] * inv
            for j in range(nx):
                s[_pidx(i, j)] -= ki * h[NX + j]
            x[i] += ki * innov
    else:
        # K = Ph/S with K[φx] = K[φy] = 0;  Joseph: P' = P − K(Ph)^T − (Ph)K^T + K K^T S
        for i in range(nx):
            ki = 0.0 if i < 2 else h[NX + i] * inv
            pi = h[NX + i]
            for j in range(nx):
                kj = 0.0 if j < 2 else h[NX + j] * inv
                s[_pidx(i, j)] += -ki * h[NX + j] - pi * kj + ki * kj * sv
            x[i] += ki * innov
    return innov * innov / sv


@kernel
def _init_covariance(s, p, heading_known):
    for i in range(NX * NX):
        s[S_P + i] = 0.0
    tv = p[P_INIT_TILT_STD] ** 2
    s[_pidx(0, 0)] = tv
    s[_pidx(1, 1)] = tv
    # Without a magnetometer the heading is zero by definition at start: no uncertainty about it.
    s[_pidx(2, 2)] = p[P_INIT_HEADING_STD] ** 2 if heading_known else 1e-12
    bv = p[P_BIAS_INIT] ** 2
    for k in range(3):
        s[_pidx(X_B + k, X_B + k)] = bv
    vv = p[P_VEL_STD] ** 2
    s[_pidx(X_V, X_V)] = vv
    s[_pidx(X_V + 1, X_V + 1)] = vv
    av = p[P_ACC_BIAS_INIT] ** 2
    for k in range(3):
        s[_pidx(X_BA + k, X_BA + k)] = av
    pv = p[P_POS_STD] ** 2
    s[_pidx(X_P, X_P)] = pv
    s[_pidx(X_P + 1, X_P + 1)] = pv


@kernel
def _heading_from_mag(q0, q1, q2, q3, mx, my, mz):
    """Rotate q about world z so that the horizontal world-frame field points north (+y)."""
    r = qrotmat(q0, q1, q2, q3)
    wx = r[0] * mx + r[1] * my + r[2] * mz
    wy = r[3] * mx + r[4] * my + r[5] * mz
    if wx * wx + wy * wy <= 0.0:
        return q0, q1, q2, q3
    ang = math.atan2(wx, wy)  # rotating by +ang about z brings the field onto +y
    c = math.cos(0.5 * ang)
    sn = math.sin(0.5 * ang)
    return qmul(c, 0.0, 0.0, sn, q0, q1, q2, q3)


@kernel
def _reset_block(s):
    s[S_BT] = 0.0
    for k in range(3):
        s[S_A + k] = 0.0
        s[S_A2 + k] = 0.0
        s[S_GS + k] = 0.0
        s[S_MS + k] = 0.0
    for k in range(9):
        s[S_SI + k] = 0.0
    s[S_GN] = 0.0
    s[S_GT] = 0.0
    s[S_AN] = 0.0
    s[S_ROT] = 0.0
    s[S_ROT2] = 0.0
    s[S_MN] = 0.0
    s[S_QBEYOND] = 0.0


@kernel
def process_noise(p, T, rot, rot2):
    """Diagonal process noise over a block of T s in which the gyro turned rot rad (Σ|ω|dt) and
    Σ|ω|²dt = rot2: (attitude, gyro bias, velocity, position, accelerometer bias) per axis.

    Scale/misalignment errors: attitude variance grows with the angle turned (rad² per rad), and a
    scale error s makes a rate error s ω, coloured (correlation time τ_s): as white noise of
    density 2 σ_s² τ_s |ω|², which matters at spin rates (0.3 % of 1300 °/s is 4 °/s).
    Shared by the forward pass and the smoother's backward pass (which recomputes P_a from it).
    """
    qphi = p[P_GYR_NOISE] ** 2 * T + p[P_GYR_SCALE_STD] ** 2 * rot + p[P_GYR_SCALE_RATE] * rot2
    qb = p[P_BIAS_RW] ** 2 * T
    qv = p[P_ACC_NOISE] ** 2 * T
    qp = qv * T * T / 3.0
    qa = p[P_ACC_BIAS_RW] ** 2 * T
    return qphi, qb, qv, qp, qa


@kernel
def _propagate(s, p, x, nx):
    """φ' = φ − S δb over the block; add process noise. (x is zero here.)"""
    T = s[S_BT]
    # rows φ: M = Φ P  (only rows 0..2 change): M_φ· = P_φ· − S P_b·
    for i in range(3):
        si0 = s[S_SI + 3 * i]
        si1 = s[S_SI + 3 * i + 1]
        si2 = s[S_SI + 3 * i + 2]
        for j in range(nx):
            s[_pidx(i, j)] -= si0 * s[_pidx(3, j)] + si1 * s[_pidx(4, j)] + si2 * s[_pidx(5, j)]
    # columns φ: P' = M Φ^T: M_·φ − M_·b S^T
    for j in range(3):
        sj0 = s[S_SI + 3 * j]
        sj1 = s[S_SI + 3 * j + 1]
        sj2 = s[S_SI + 3 * j + 2]
        for i in range(nx):
            s[_pidx(i, j)] -= s[_pidx(i, 3)] * sj0 + s[_pidx(i, 4)] * sj1 + s[_pidx(i, 5)] * sj2
    # scale/misalignment errors: attitude variance grows with the angle turned (rad² per rad)
    # and a scale error s makes a rate error s ω, coloured (correlation time τ_s): as white noise
    # of density 2 σ_s² τ_s |ω|², which matters at spin rates (0.3 % of 1300 °/s is 4 °/s)
    qphi, qb, qv, qp, qa = process_noise(p, T, s[S_ROT], s[S_ROT2])
    for k in range(3):
        s[_pidx(k, k)] += qphi
        s[_pidx(X_B + k, X_B + k)] += qb
    s[_pidx(X_V, X_V)] += qv
    s[_pidx(X_V + 1, X_V + 1)] += qv
    s[_pidx(X_P, X_P)] += qp
    s[_pidx(X_P + 1, X_P + 1)] += qp
    for k in range(3):
        s[_pidx(X_BA + k, X_BA + k)] += qa


@kernel
def _rows_transition(s, x, h, ra, rb, nx):
    """Apply Φ = I + G to the error mean x and covariance, where G is nonzero only in rows ra, rb.

    h[:NX] holds row ra of G and h[NX:2*NX] row rb; neither may have entries in columns ra, rb
    (so the in-place update is exact).
    """
    g0 = 0.0
    g1 = 0.0
    for j in range(nx):
        g0 += h[j] * x[j]
        g1 += h[NX + j] * x[j]
    x[ra] += g0
    x[rb] += g1
    # rows: M = Φ P  (the rows used on the right are not ra, rb, so in-place is safe)
    for k in range(nx):
        hk0 = h[k]
        hk1 = h[NX + k]
        if hk0 == 0.0 and hk1 == 0.0:
            continue
        for j in range(nx):
            pk = s[_pidx(k, j)]
            s[_pidx(ra, j)] += hk0 * pk
            s[_pidx(rb, j)] += hk1 * pk
    # columns: P' = M Φ^T
    for i in range(nx):
        a0 = 0.0
        a1 = 0.0
        for k in range(nx):
            hk0 = h[k]
            hk1 = h[NX + k]
            if hk0 != 0.0 or hk1 != 0.0:
                mk = s[_pidx(i, k)]
                a0 += hk0 * mk
                a1 += hk1 * mk
        s[_pidx(i, ra)] += a0
        s[_pidx(i, rb)] += a1


@kernel
def _horizontal_rows(s, h, off, ax, ay, az, cv, iv, ca, ci, kba):
    """Fill h[off:off+NX] and h[off+NX:off+2*NX] with the x and y rows of a horizontal kinematic
    quantity: −[A]x φ (A = the block's integrated world specific force), cv at column iv + axis,
    ca at column ci + axis, and kba × (∫R dt) rows on the accelerometer bias."""
    for j in range(2 * NX):
        h[off + j] = 0.0
    # −(A×φ)_x = Az φy − Ay φz ;  −(A×φ)_y = −Az φx + Ax φz
    h[off + 1] = az
    h[off + 2] = -ay
    h[off + NX + 0] = -az
    h[off + NX + 2] = ax
    if cv != 0.0:
        h[off + iv] = cv
        h[off + NX + iv + 1] = cv
    if ca != 0.0:
        h[off + ci] = ca
        h[off + NX + ci + 1] = ca
    for k in range(3):
        h[off + X_BA + k] = -kba * s[S_SI + k]
        h[off + NX + X_BA + k] = -kba * s[S_SI + 3 + k]


@kernel
def _prior_pair(s, p, x, h, y0, y1, r, nx, ks):
    """The two horizontal components of a trajectory-prior pseudo-measurement 0 = h·x_true − w,
    var(w) = r each: rows in h[:NX] and h[2*NX:3*NX] (h[NX:2*NX] is scratch).

    The variance is scaled by a factor in s[ks] estimated from the innovations (covariance
    matching: the low-passed excess of e² over h P hᵀ, relative to r, floored at 1): a sensor that
    moves harder than the prior says widens its prior instead of reading the motion as tilt.
    Gated jointly (Mahalanobis², 2 dof); beyond the gate the noise is inflated (Huber-like) rather
    than the update dropped, so a long acceleration cannot run the kinematic states away.
    Returns True if down-weighted.
    """
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    for i in range(nx):
        hi0 = h[i]
        hi1 = h[2 * NX + i]
        if hi0 == 0.0 and hi1 == 0.0:
            continue
        a0 = 0.0
        a1 = 0.0
        for j in range(nx):
            hj0 = h[j]
            hj1 = h[2 * NX + j]
            if hj0 != 0.0 or hj1 != 0.0:
                pij = s[_pidx(i, j)]
                a0 += pij * hj0
                a1 += pij * hj1
        s00 += hi0 * a0
        s01 += hi0 * a1
        s11 += hi1 * a1
    hx0 = 0.0
    hx1 = 0.0
    for j in range(nx):
        hx0 += h[j] * x[j]
        hx1 += h[2 * NX + j] * x[j]
    e0 = y0 - hx0
    e1 = y1 - hx1
    tau = p[P_ADAPT_TAU]
    if tau > 0.0 and r > 0.0:
        beta = 1.0 - math.exp(-s[S_BT] / tau)
        excess = (0.5 * (e0 * e0 + e1 * e1 - s00 - s11)) / r
        # the estimate is kept within [0, max] so that one violent push cannot wind it up
        # for minutes after (it recovers within a few time constants)
        s[ks] = min(max(s[ks] + beta * (excess - s[ks]), 0.0), p[P_ADAPT_MAX])
        r *= max(s[ks], 1.0)
    s00 += r
    s11 += r
    det = s00 * s11 - s01 * s01
    if not det > 0.0:
        return False
    d2 = (s11 * e0 * e0 - 2.0 * s01 * e0 * e1 + s00 * e1 * e1) / det
    gate = p[P_ACC_GATE]
    down = d2 > gate
    if down:
        r += (d2 / gate - 1.0) * 0.5 * (s00 + s11)
    _update_1(s, x, h, y0, r, True, nx)
    for j in range(nx):
        h[j] = h[2 * NX + j]
    _update_1(s, x, h, y1, r, True, nx)
    return down


@kernel
def _mag_update(s, p, x, h, rest_gyr_norm, nx):
    """Heading-only magnetometer update from the block mean world-frame field, with disturbance logic."""
    T = s[S_BT]
    s[S_MROTH] += s[S_ROT]
    n = s[S_MN]
    mx = s[S_MS] / n
    my = s[S_MS + 1] / n
    mz = s[S_MS + 2] / n
    norm = math.sqrt(mx * mx + my * my + mz * mz)
    if not norm > 0.0:
        return 0
    dip = math.asin(max(-1.0, min(1.0, -mz / norm)))
    flags = 0
    nth = p[P_MAG_NORM_TH]
    dth = p[P_MAG_DIP_TH]
    kref = 1.0 - math.exp(-T / p[P_MAG_REF_TAU])
    if s[S_MREF_N] <= 0.0:  # first field seen: take it as the reference
        s[S_MREF_N] = norm
        s[S_MREF_D] = dip
        s[S_MDIST] = 0.0
        s[S_MUND_T] = p[P_MAG_MIN_UNDIST_T]
    ok_now = (abs(norm - s[S_MREF_N]) < nth * s[S_MREF_N]) and (abs(dip - s[S_MREF_D]) < dth)
    if ok_now:
        s[S_MUND_T] += T
        if s[S_MUND_T] >= p[P_MAG_MIN_UNDIST_T]:
            s[S_MDIST] = 0.0
            s[S_MREF_N] += kref * (norm - s[S_MREF_N])
            s[S_MREF_D] += kref * (dip - s[S_MREF_D])
    else:
        s[S_MUND_T] = 0.0
        s[S_MDIST] = 1.0
    # A new homogeneous field (moved to another room) is accepted once it has stayed consistent
    # while the sensor rotated: a disturbance fixed to the body would not survive rotation.
    cn = s[S_MCAND_N]
    if cn > 0.0 and abs(norm - cn) < nth * cn and abs(dip - s[S_MCAND_D]) < dth:
        if rest_gyr_norm >= p[P_MAG_NEW_MIN_GYR]:
            s[S_MCAND_T] += T
        s[S_MCAND_N] += kref * (norm - cn)
        s[S_MCAND_D] += kref * (dip - s[S_MCAND_D])
        if s[S_MDIST] > 0.0 and s[S_MCAND_T] >= p[P_MAG_NEW_T]:
            s[S_MREF_N] = s[S_MCAND_N]
            s[S_MREF_D] = s[S_MCAND_D]
            s[S_MDIST] = 0.0
            s[S_MUND_T] = p[P_MAG_MIN_UNDIST_T]
    else:
        s[S_MCAND_T] = 0.0
        s[S_MCAND_N] = norm
        s[S_MCAND_D] = dip

    corr = p[P_MAG_CORR_T]
    r = p[P_MAG_HEADING_STD] ** 2 * max(1.0, corr / T)
    if s[S_MDIST] > 0.0:
        flags |= FLAG_MAG_DISTURBED
        if s[S_MREJ_T] <= p[P_MAG_MAX_REJECT_T]:
            s[S_MREJ_T] += T
            return flags | FLAG_MAG_REJECTED
        r *= p[P_MAG_REJECT_FACTOR] ** 2
    else:
        s[S_MREJ_T] = max(s[S_MREJ_T] - p[P_MAG_REJECT_FACTOR] * T, 0.0)

    y = math.atan2(mx, my)  # heading error φz that brings the field onto north
    # wrap the innovation around the current error mean
    d = y - x[2]
    if d > math.pi:
        y -= 2.0 * math.pi
    elif d < -math.pi:
        y += 2.0 * math.pi
    for j in range(nx):
        h[j] = 0.0
    h[2] = 1.0
    d = y - x[2]
    # Consistency gate on the change of the heading innovation. A slowly building filter heading
    # error (gyro scale errors in fast turns) moves the innovation slowly and is followed by its
    # low-pass; a disturbance that turns the horizontal field, even one that keeps its norm and
    # dip, moves it within its onset (about a second). For the magnetometer's correlated heading
    # error (σ, correlation time τ) and a low-pass with the same τ, the change d − d_lp has
    # variance σ²/2; while the heading is held on the gyro, the filter's heading variance grows
    # by what the gyro may have drifted, so the magnetometer is re-admitted once the
    # disagreement is within what the gyro can explain, or after mag_gate_time_s (then at its
    # normal weight, no jump: the filter's own heading may be what was wrong).
    # (r above is the white-noise equivalent of the correlated error: right for the gain, but as
    # a gate it let through anything under ~70°, so such a disturbance dragged the heading.)
    # The gyro's scale and misalignment errors turn into heading error in proportion to the angle
    # turned (coherently, not as a random walk): over the low-pass window (τ) and since the last
    # accepted update, up to mag_gate_turn_fraction × the angle turned.
    sig2 = p[P_MAG_HEADING_STD] ** 2
    kl = 1.0 - math.exp(-T / corr)
    s[S_MROT] += kl * (s[S_ROT] / T - s[S_MROT])
    turn = p[P_MAG_GATE_TURN] * (s[S_MROT] * corr + s[S_MROTH])
    dd = d - s[S_MDLP]
    grown = max(s[_pidx(2, 2)] - s[S_MPHH], 0.0)
    tol = 0.5 * sig2 + grown + turn * turn
    if dd * dd > p[P_MAG_GATE] * tol and s[S_MGATE_T] < p[P_MAG_GATE_T]:
        s[S_MGATE_T] += T
        return flags | FLAG_MAG_REJECTED
    if s[S_MGATE_T] >= p[P_MAG_GATE_T]:
        s[S_MDLP] = d  # the hold ran out: take the present disagreement as the new baseline
    s[S_MGATE_T] = 0.0
    s[S_MDLP] += kl * (d - s[S_MDLP])
    _update_1(s, x, h, y, r, False, nx)
    s[S_MPHH] = s[_pidx(2, 2)]
    s[S_MROTH] = 0.0
    return flags


@kernel
def rec_size(nx):
    return R_DX + nx + nx * (nx + 1) // 2


@kernel
def _store_packed(s, rec, off, nx):
    k = off
    for i in range(nx):
        for j in range(i, nx):
            rec[k] = s[_pidx(i, j)]
            k += 1


@kernel
def _rec_begin(s, rec, rec_n, i, nx):
    """Open record rec_n[0] for the block ending at sample i: its integrals and the propagated P."""
    r = rec_n[0]
    if r >= rec.shape[0]:
        return
    row = rec[r]
    row[R_IDX] = i
    row[R_BREAK] = 1.0 if rec_n[1] != 0 else 0.0
    rec_n[1] = 0
    row[R_T] = s[S_BT]
    for k in range(9):
        row[R_SI + k] = s[S_SI + k]
    for k in range(3):
        row[R_A + k] = s[S_A + k]
        row[R_A2 + k] = s[S_A2 + k]
    row[R_ROT] = s[S_ROT]
    row[R_ROT2] = s[S_ROT2]


@kernel
def _rec_end(s, rec, rec_n, x, nx):
    """Close the open record: the injected error and the covariance after the block."""
    r = rec_n[0]
    if r >= rec.shape[0]:
        return
    row = rec[r]
    for k in range(nx):
        row[R_DX + k] = x[k]
    _store_packed(s, row, R_DX + nx, nx)
    rec_n[0] = r + 1
    if r + 1 < rec.shape[0]:
        rec[r + 1, R_GINFL] = 0.0


@kernel
def nx_used(p):
    # with the accelerometer bias off its rows/columns of P are exactly zero: skip them
    return NX if (p[P_ACC_BIAS_INIT] > 0.0 or p[P_ACC_BIAS_RW] > 0.0) else NX - 3


# ---- the block update: covariance work and corrections, once per `update_period_s`


@kernel
def _block_update(s, p, x, h, rec, rec_n, want_rec, i):
    """Propagate the covariance over the block that just ended at sample i, correct it with
    gravity, the block's kinematics, rest and the magnetometer, inject the error into the nominal
    state and, if a quiet accelerometer says the tilt is far off, re-level. Sets S_FLAGS."""
    T = s[S_BT]
    if not T > 0.0:
        _reset_block(s)
        return
    nx = nx_used(p)
    for k in range(NX):
        x[k] = 0.0
    steady, f0, f1, f2 = _steady_gravity(s, p, T)
    _propagate(s, p, x, nx)
    if want_rec:
        _rec_begin(s, rec, rec_n, i, nx)
    flags = 0
    if s[S_AN] > 0.0:
        flags |= _gravity_update(s, p, x, h, T, nx)
    _advance_kinematics(s, x, h, T, nx)
    if s[S_REST] > 0.0 and s[S_GN] > 0.0:
        _rest_update(s, p, x, h, nx)
    if s[S_MN] > 0.0:
        g0 = s[S_GLP]
        g1 = s[S_GLP + 1]
        g2 = s[S_GLP + 2]
        flags |= _mag_update(s, p, x, h, math.sqrt(g0 * g0 + g1 * g1 + g2 * g2), nx)
    flags |= _inject(s, p, x, T)
    _condition_covariance(s, p, nx)
    if _tilt_consistency(s, p, T, steady, f0, f1, f2):
        # the tilt's covariance was re-opened: the velocity/position states were integrated with
        # the wrong tilt, and the smoother does not smooth across (the gyro may not have seen
        # what moved the tilt)
        _restart_horizontal(s, p)
        rec_n[1] = 1
    _store_std(s, p)
    if want_rec:
        _rec_end(s, rec, rec_n, x, nx)
    if _relevel(s, p, T, nx):
        flags |= FLAG_RELEVELED
        _store_std(s, p)
        rec_n[1] = 1  # the nominal tilt jumped: the smoother does not smooth across it
    s[S_FLAGS] = flags
    _reset_block(s)


@kernel
def _gravity_update(s, p, x, h, T, nx):
    """The gravity information: the velocity and position priors as pseudo-measurements of the
    block's integrated specific force. Returns FLAG_ACC_REJECTED if either was down-weighted."""
    flags = 0
    ax = s[S_A]
    ay = s[S_A + 1]
    az = s[S_A + 2]
    T2 = s[S_A2]
    T2y = s[S_A2 + 1]
    T2z = s[S_A2 + 2]
    # --- velocity prior: 0 = (1 − e) v + Δv_true − w, Δv_true = A − [A]x φ − (∫R dt) δba
    e = math.exp(-T / p[P_VEL_TAU])
    r = p[P_VEL_STD] ** 2 * (1.0 - e * e) + p[P_ACC_NOISE] ** 2 * T
    _horizontal_rows(s, h, 2 * NX, ax, ay, az, 0.0, 0, 1.0 - e, X_V, 1.0)
    _rows_to_front(h, nx)
    y0 = -((1.0 - e) * s[S_V] + ax)
    y1 = -((1.0 - e) * s[S_V + 1] + ay)
    if _prior_pair(s, p, x, h, y0, y1, r, nx, S_KV):
        flags |= FLAG_ACC_REJECTED
    # --- position prior: 0 = (1 − e_p) p + v T + Δp_true − w_p,
    # Δp_true = A2 − [A2]x φ − (∬R dt²) δba, with ∬R dt² ≈ (∫R dt) T/2
    ep = math.exp(-T / p[P_POS_TAU])
    rp = p[P_POS_STD] ** 2 * (1.0 - ep * ep) + p[P_ACC_NOISE] ** 2 * T * T * T / 3.0
    _horizontal_rows(s, h, 2 * NX, T2, T2y, T2z, T, X_V, 1.0 - ep, X_P, 0.5 * T)
    _rows_to_front(h, nx)
    y0 = -((1.0 - ep) * s[S_PP] + s[S_V] * T + T2)
    y1 = -((1.0 - ep) * s[S_PP + 1] + s[S_V + 1] * T + T2y)
    if _prior_pair(s, p, x, h, y0, y1, rp, nx, S_KP):
        flags |= FLAG_ACC_REJECTED
    return flags


@kernel
def _rows_to_front(h, nx):
    """Move the two rows `_horizontal_rows` wrote at h[2*NX:4*NX] to h[:NX] and h[2*NX:3*NX]."""
    for j in range(nx):
        h[j] = h[2 * NX + j]
        h[2 * NX + j] = h[3 * NX + j]


@kernel
def _advance_kinematics(s, x, h, T, nx):
    """Position then velocity over the block (position uses the start velocity), with their
    transitions on the error mean and covariance."""
    ax = s[S_A]
    ay = s[S_A + 1]
    az = s[S_A + 2]
    T2 = s[S_A2]
    T2y = s[S_A2 + 1]
    T2z = s[S_A2 + 2]
    s[S_PP] += s[S_V] * T + T2
    s[S_PP + 1] += s[S_V + 1] * T + T2y
    _horizontal_rows(s, h, 0, T2, T2y, T2z, T, X_V, 0.0, 0, 0.5 * T)
    _rows_transition(s, x, h, X_P, X_P + 1, nx)
    s[S_V] += ax
    s[S_V + 1] += ay
    _horizontal_rows(s, h, 0, ax, ay, az, 0.0, 0, 0.0, 0, 1.0)
    _rows_transition(s, x, h, X_V, X_V + 1, nx)


@kernel
def _rest_update(s, p, x, h, nx):
    """At rest: the block's mean gyro reading is the bias, and the velocity is zero."""
    gt = s[S_GT]
    gn = s[S_GN]
    # the block mean's variance per axis: from the noise density, or from the measured
    # per-sample noise (S_GN2 sums three axes) if that is larger
    rb = max(p[P_GYR_NOISE] ** 2 / gt, s[S_GN2] / (3.0 * gn), p[P_REST_BIAS_FLOOR] ** 2)
    # A consistency gate on the later blocks of a rest (an earlier block of it already taught
    # the bias): the detector sees a turn start only once the gyro's deviation from its low-pass
    # passes its threshold, so a rest's last blocks may hold the start of a turn about the
    # vertical, which to a gyro is a bias. Beyond rest_gate (Mahalanobis², 3 dof, against the
    # bias's variance plus the block mean's) the block's noise is inflated (Huber-like, as the
    # gravity update's), so such a block moves the bias by a few σ at most, while a bias that
    # really changed is still followed within a few blocks. (The first block of a rest is never
    # gated: a large bias at the first rest must be learnt there.)
    if min(s[S_REST_T], s[S_DIR_T]) - gt >= p[P_REST_MIN_T] + p[P_UPDATE_PERIOD]:
        d2 = 0.0
        sm = 0.0
        for k in range(3):
            sk = s[_pidx(X_B + k, X_B + k)] + rb
            e = s[S_GS + k] / gn - s[S_B + k] - x[X_B + k]
            d2 += e * e / sk
            sm += sk / 3.0
        gate = p[P_REST_GATE]
        if d2 > gate:
            rb += (d2 / gate - 1.0) * sm
    for k in range(3):
        for j in range(nx):
            h[j] = 0.0
        h[X_B + k] = 1.0
        _update_1(s, x, h, s[S_GS + k] / gn - s[S_B + k], rb, True, nx)
    rz = p[P_ZUPT_STD] ** 2
    for k in range(2):
        for j in range(nx):
            h[j] = 0.0
        h[X_V + k] = 1.0
        _update_1(s, x, h, -s[S_V + k], rz, True, nx)


@kernel
def _inject(s, p, x, T):
    """Move the error mean x into the nominal state (the bias within its bound). Returns
    FLAG_BIAS_AT_BOUND if the bias is held at the bound (or quiet but turning beyond it)."""
    dq = qexp(x[0], x[1], x[2])
    q = qmul(dq[0], dq[1], dq[2], dq[3], s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
    q = qnormalize(q[0], q[1], q[2], q[3])
    s[S_Q] = q[0]
    s[S_Q + 1] = q[1]
    s[S_Q + 2] = q[2]
    s[S_Q + 3] = q[3]
    bmax = p[P_BIAS_MAX]
    at_bound = False
    for k in range(3):
        b_new = max(-bmax, min(bmax, s[S_B + k] + x[X_B + k]))
        x[X_B + k] = b_new - s[S_B + k]
        s[S_B + k] = b_new
        at_bound |= abs(b_new) >= bmax
    # quiet, but turning steadily faster than the bound: a bias beyond the bound (or a steady
    # rotation the gyro alone cannot tell from one); not estimated, but not silent either
    at_bound |= s[S_QBEYOND] > 0.0
    s[S_V] += x[X_V]
    s[S_V + 1] += x[X_V + 1]
    s[S_PP] += x[X_P]
    s[S_PP + 1] += x[X_P + 1]
    for k in range(3):
        s[S_BA + k] += x[X_BA + k]
    if at_bound:
        # a bias held at its bound is wrong by the excess: counted and flagged, never silent
        s[S_BCLIP_T] += T
        return FLAG_BIAS_AT_BOUND
    return 0


@kernel
def _condition_covariance(s, p, nx):
    """Keep P symmetric and the unobservable heading (6D) within heading_var_max_rad2."""
    for i in range(nx):
        for j in range(i + 1, nx):
            a = 0.5 * (s[_pidx(i, j)] + s[_pidx(j, i)])
            s[_pidx(i, j)] = a
            s[_pidx(j, i)] = a
    hv = s[_pidx(2, 2)]
    hmax = p[P_HEADING_VAR_MAX]
    if hv > hmax:
        f = math.sqrt(hmax / hv)
        for j in range(nx):
            s[_pidx(2, j)] *= f
            s[_pidx(j, 2)] *= f


@kernel
def _restart_horizontal(s, p):
    """Forget the horizontal velocity and position (after a gap, or a re-levelling: they were
    integrated without, or with the wrong, attitude): zero, uncorrelated, at their priors."""
    for k in (X_V, X_V + 1, X_P, X_P + 1):
        for j in range(NX):
            s[_pidx(k, j)] = 0.0
            s[_pidx(j, k)] = 0.0
    for k in range(2):
        s[_pidx(X_V + k, X_V + k)] = p[P_VEL_STD] ** 2
        s[_pidx(X_P + k, X_P + k)] = p[P_POS_STD] ** 2
        s[S_V + k] = 0.0
        s[S_PP + k] = 0.0


@kernel
def _steady_gravity(s, p, T):
    """(steady, f) for the block that just ended, before its corrections: f = its mean specific
    force in the body frame (m/s², less the bias estimate; from ∫R f dt with the block's own R);
    steady if the gyro hardly turned (Σ|ω − b| dt under rest_gyr_th_rad_s × T) and the
    accelerometer held (its last sample, and the mean's norm against g, within the rest
    threshold of the mean)."""
    if not (s[S_AN] > 0.0 and s[S_ROT] < p[P_REST_GYR_TH] * T):
        return False, 0.0, 0.0, 0.0
    r = qrotmat(s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
    w0 = s[S_A] / T
    w1 = s[S_A + 1] / T
    w2 = s[S_A + 2] / T
    f0 = r[0] * w0 + r[3] * w1 + r[6] * w2
    f1 = r[1] * w0 + r[4] * w1 + r[7] * w2
    f2 = r[2] * w0 + r[5] * w1 + r[8] * w2
    d0 = s[S_APREV] - s[S_BA] - f0
    d1 = s[S_APREV + 1] - s[S_BA + 1] - f1
    d2 = s[S_APREV + 2] - s[S_BA + 2] - f2
    nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    tha = max(p[P_REST_ACC_TH] ** 2, p[P_REST_NOISE_FACTOR] * s[S_AN2])
    steady = d0 * d0 + d1 * d1 + d2 * d2 < tha and (nf - G) ** 2 < tha and nf > 0.0
    return steady, f0, f1, f2


@kernel
def _tilt_consistency(s, p, T, steady, f0, f1, f2):
    """A consistency test of the tilt against the accelerometer, once per block, after its
    corrections. Returns True if it raised the tilt covariance.

    T: the block's duration, s; steady, f: `_steady_gravity`'s. The gravity information reaches
    the tilt through linearised velocity/position priors, whose pull vanishes (upside down:
    reverses) for large errors, so an estimate far off can stay there with a small covariance.
    Two tests, each against the filter's tilt variance plus its reference's noise
    (Mahalanobis², 2 dof), beyond relevel_gate and relevel_min_angle_rad: while the sensor is
    quiet (below the rest thresholds), the low-passed accelerometer's vertical (a disagreement
    that the low-pass's lag behind a turn could explain does not count); in a steady block, the
    block's mean specific force, which needs no settling. While either disagrees, S_RELEVEL_T
    accrues (`_relevel` resets the tilt once it and the quiet have lasted relevel_time_s). Once
    it has lasted relevel_inflate_time_s and a steady block disagrees, the tilt variance about
    the horizontal axis of that block's disagreement is raised to the angle² (covariance matching
    on the one innovation), so that the reported 1σ covers the error as soon as it is evident;
    the caller restarts the velocity/position states (integrated with the wrong tilt). While the
    disagreement lasts, the block test is against the noise alone: the raised variance answers
    the disagreement, it is no evidence against it.
    """
    ptilt = 0.5 * (s[_pidx(0, 0)] + s[_pidx(1, 1)])
    quiet_dis = False
    if s[S_REST_T] > 0.0:
        ok, _, _, ang, lag, var = _lp_vertical(s, p)
        var += ptilt
        quiet_dis = (
            ok
            and ang > p[P_RELEVEL_MIN_ANGLE]
            and ang * ang > p[P_RELEVEL_GATE] * var
            and lag < 0.5 * ang
        )
    ang = 0.0
    var = 0.0
    ux = 0.0
    uy = 0.0
    if steady:
        r = qrotmat(s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
        w0 = r[0] * f0 + r[1] * f1 + r[2] * f2
        w1 = r[3] * f0 + r[4] * f1 + r[5] * f2
        w2 = r[6] * f0 + r[7] * f1 + r[8] * f2
        nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        ang = math.acos(max(-1.0, min(1.0, w2 / nw)))
        hn = math.sqrt(w0 * w0 + w1 * w1)
        if hn > 0.0:
            # the error is a rotation about the horizontal axis (w × e_z)/|…|
            ux = w1 / hn
            uy = -w0 / hn
        # per-axis variance of the block mean's direction, rad²
        var = max(p[P_ACC_NOISE] ** 2 / T, s[S_AN2] / (3.0 * s[S_AN])) / (nw * nw)
        if s[S_RELEVEL_T] <= 0.0:
            var += ptilt
    block_dis = steady and ang > p[P_RELEVEL_MIN_ANGLE] and ang * ang > p[P_RELEVEL_GATE] * var
    if block_dis or quiet_dis:
        s[S_RELEVEL_T] += T
    else:
        s[S_RELEVEL_T] = 0.0
        return False
    if not block_dis or s[S_RELEVEL_T] < p[P_RELEVEL_INFLATE_T]:
        return False
    pu = ux * ux * s[_pidx(0, 0)] + 2.0 * ux * uy * s[_pidx(0, 1)] + uy * uy * s[_pidx(1, 1)]
    add = ang * ang - pu
    if not add > 0.0:
        return False
    s[_pidx(0, 0)] += add * ux * ux
    s[_pidx(0, 1)] += add * ux * uy
    s[_pidx(1, 0)] += add * ux * uy
    s[_pidx(1, 1)] += add * uy * uy
    return True


@kernel
def _lp_vertical(s, p):
    """The low-passed accelerometer's vertical (body frame, less its bias estimate) seen in the
    world frame through the estimate: (ok, v0, v1, angle from +z rad, lag rad, var rad²). lag: how
    far the low-pass may trail a turn (rate less the bias estimate × τ); var: the low-pass's noise
    per axis over g²."""
    a0 = s[S_ALP] - s[S_BA]
    a1 = s[S_ALP + 1] - s[S_BA + 1]
    a2 = s[S_ALP + 2] - s[S_BA + 2]
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if not na > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    r = qrotmat(s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
    v0 = (r[0] * a0 + r[1] * a1 + r[2] * a2) / na
    v1 = (r[3] * a0 + r[4] * a1 + r[5] * a2) / na
    v2 = (r[6] * a0 + r[7] * a1 + r[8] * a2) / na
    ang = math.acos(max(-1.0, min(1.0, v2)))
    al = s[S_ALPHA]
    var = max(p[P_ACC_NOISE] ** 2 / (2.0 * p[P_REST_TAU]), s[S_AN2] / 3.0 * al / (2.0 - al)) / (
        na * na
    )
    # a turning sensor's low-pass lags its vertical by about rate × τ (the rate less the bias
    # estimate, which may be off by up to the bound before the first rest: a large error still
    # counts)
    w0 = s[S_GLP] - s[S_B]
    w1 = s[S_GLP + 1] - s[S_B + 1]
    w2 = s[S_GLP + 2] - s[S_B + 2]
    lag = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * p[P_REST_TAU]
    return True, v0, v1, ang, lag, var


@kernel
def _relevel(s, p, T, nx):
    """Recovery from a large error: reset the tilt to a quiet accelerometer's vertical.

    T: the block's duration, s. Once the sensor has been quiet (below the rest thresholds) for
    relevel_time_s (about the low-pass's settling) and the tilt has disagreed with the
    accelerometer as long (`_tilt_consistency`), the attitude is rotated about a horizontal axis
    onto the low-passed accelerometer's vertical (heading kept), the attitude covariance
    re-opened to the initial prior, and the velocity/position states (integrated with the wrong
    tilt) restarted. Returns True if it re-levelled.
    """
    if s[S_RELEVEL_T] < p[P_RELEVEL_T] or s[S_REST_T] < p[P_RELEVEL_T]:
        # not quiet that long (full rest, rest_min_time_s, is not waited for), or no disagreement
        return False
    ok, v0, v1, ang, lag, _ = _lp_vertical(s, p)
    if not (ok and ang > p[P_RELEVEL_MIN_ANGLE] and lag < 0.5 * ang):
        return False
    _level_onto(s, p, v0, v1, ang)
    return True


@kernel
def _level_onto(s, p, v0, v1, ang):
    """Rotate the attitude by ang about the horizontal axis that takes the measured up
    (v0, v1, cos ang) onto +z, re-open the attitude covariance and restart the horizontal states."""
    # axis v × e_z = (v1, −v0, 0), horizontal
    hn = math.sqrt(v0 * v0 + v1 * v1)
    ux = 1.0
    uy = 0.0
    if hn > 1e-12:
        ux = v1 / hn
        uy = -v0 / hn
    sh = math.sin(0.5 * ang)
    q = qmul(math.cos(0.5 * ang), ux * sh, uy * sh, 0.0, s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
    q = qnormalize(q[0], q[1], q[2], q[3])
    for k in range(4):
        s[S_Q + k] = q[k]
    hv = s[_pidx(2, 2)]
    for k in range(3):
        for j in range(NX):
            s[_pidx(k, j)] = 0.0
            s[_pidx(j, k)] = 0.0
    _restart_horizontal(s, p)
    tv = p[P_INIT_TILT_STD] ** 2
    s[_pidx(0, 0)] = tv
    s[_pidx(1, 1)] = tv
    # the heading was integrated through the wrong attitude too
    s[_pidx(2, 2)] = min(max(hv, p[P_INIT_HEADING_STD] ** 2), p[P_HEADING_VAR_MAX])
    s[S_KV] = 0.0
    s[S_KP] = 0.0
    s[S_RELEVEL_T] = 0.0
    s[S_NRELEVEL] += 1.0


@kernel
def _store_std(s, p):
    """1σ of the local error δθ = R^T φ: sqrt(diag(R^T (P_φφ + C) R)), C = the unmodelled
    accelerometer bias's tilt variance on world x, y (`tilt_consider_var`) and, once the heading
    came from the magnetometer, its constant heading error on world z."""
    r = qrotmat(s[S_Q], s[S_Q + 1], s[S_Q + 2], s[S_Q + 3])
    c = tilt_consider_var(p)
    ch = heading_consider_var(p) * s[S_HINIT]
    for i in range(3):
        acc = c * (r[i] * r[i] + r[3 + i] * r[3 + i]) + ch * r[6 + i] * r[6 + i]
        for j in range(3):
            rji = r[3 * j + i]
            for k in range(3):
                acc += rji * r[3 * k + i] * s[_pidx(j, k)]
        s[S_STD + i] = math.sqrt(max(acc, 0.0))


@kernel
def tilt_consider_var(p):
    """rad² per world horizontal axis: the tilt error an unestimated accelerometer bias leaves
    (bias/g), reported in the 1σ but not in P; 0 while the accelerometer-bias states are on."""
    if p[P_ACC_BIAS_INIT] > 0.0 or p[P_ACC_BIAS_RW] > 0.0:
        return 0.0
    return (p[P_ACC_BIAS_UNMODELLED] / G) ** 2


@kernel
def heading_consider_var(p):
    """rad² on world z: the magnetometer's constant heading error (residual iron), reported in the
    1σ but not in P, once the heading came from the magnetometer (S_HINIT)."""
    return p[P_MAG_HEADING_UNMODELLED] ** 2


@njit(cache=True, inline="always")
def _write_cov(out_cov, i, s, cv, ch):
    """out_cov[i] = the attitude error's covariance about the world's x, y, z (ENU) axes, rad²,
    packed (xx, yy, zz, xy, xz, yz): P_φφ (φ is world-aligned: q_true = Exp(φ) ⊗ q, so this is
    R Σ_δθ Rᵀ of the local error) plus the unmodelled accelerometer bias's tilt variance cv on x, y
    and, once the heading came from the magnetometer (S_HINIT = 1), its constant error ch on z."""
    out_cov[i, 0] = s[_pidx(0, 0)] + cv
    out_cov[i, 1] = s[_pidx(1, 1)] + cv
    out_cov[i, 2] = s[_pidx(2, 2)] + ch * s[S_HINIT]
    out_cov[i, 3] = s[_pidx(0, 1)]
    out_cov[i, 4] = s[_pidx(0, 2)]
    out_cov[i, 5] = s[_pidx(1, 2)]


@njit(cache=True, inline="always")
def _write_q(out_q, i, q0, q1, q2, q3, s, lead):
    """out_q[i] = q, predicted `lead` s past the timestamp with the last valid gyro sample less
    the bias (a sensor delay's compensation; the state itself is not moved)."""
    if lead != 0.0:
        e0, e1, e2, e3, _ = qexp(
            (s[S_GOOD] - s[S_B]) * lead,
            (s[S_GOOD + 1] - s[S_B + 1]) * lead,
            (s[S_GOOD + 2] - s[S_B + 2]) * lead,
        )
        q0, q1, q2, q3 = qmul(q0, q1, q2, q3, e0, e1, e2, e3)
    out_q[i, 0] = q0
    out_q[i, 1] = q1
    out_q[i, 2] = q2
    out_q[i, 3] = q3


# ---- the per-sample update


@kernel
def run(p, s, x, h, t, gyr, acc, mag, has_mag, out, rec, rec_n, want_rec):
    """Process one chunk of samples, carrying the filter state in s (NSTATE) in place.

    t (N,) s; gyr (N,3) rad/s; acc (N,3) m/s²; mag (N,3) any unit (ignored unless has_mag);
    out: the output arrays (quat (N,4), gyro bias (N,3) rad/s, 1σ (N,3) rad, world covariance
    (N,6) rad² (`_write_cov`), rest (N,) bool, flags (N,) uint8);
    x: scratch of length NX (error mean); h: scratch of length 4*NX.
    If want_rec (the smoother), one record per block goes to rec (rows of rec_size(nx)); rec_n
    (int64, 3) holds the number written, a pending chain cut, and the first sample whose heading
    came from the magnetometer (min with what it holds). The causal path passes a dummy.
    """
    out_q, out_b, out_std, out_cov, out_rest, out_flags = out
    n = t.shape[0]
    grange = p[P_GYR_RANGE]
    arange = p[P_ACC_RANGE]
    period = p[P_UPDATE_PERIOD]
    max_gap = p[P_MAX_GAP]
    tau_rest = p[P_REST_TAU]
    th_g2 = p[P_REST_GYR_TH] ** 2
    th_a2 = p[P_REST_ACC_TH] ** 2
    bmax = p[P_BIAS_MAX]
    lead = p[P_PREDICT_AHEAD]
    cv = tilt_consider_var(p)
    ch = heading_consider_var(p)
    q0 = s[S_Q]
    q1 = s[S_Q + 1]
    q2 = s[S_Q + 2]
    q3 = s[S_Q + 3]
    r = qrotmat(q0, q1, q2, q3)
    for i in range(n):
        ti = t[i]
        gx = gyr[i, 0]
        gy = gyr[i, 1]
        gz = gyr[i, 2]
        fx = acc[i, 0]
        fy = acc[i, 1]
        fz = acc[i, 2]
        flags = 0
        # x − x == 0 is False for NaN and ±inf
        g_ok = (
            gx - gx == 0.0
            and gy - gy == 0.0
            and gz - gz == 0.0
            and abs(gx) < grange
            and abs(gy) < grange
            and abs(gz) < grange
        )
        a_ok = (
            fx - fx == 0.0
            and fy - fy == 0.0
            and fz - fz == 0.0
            and abs(fx) < arange
            and abs(fy) < arange
            and abs(fz) < arange
            and (fx != 0.0 or fy != 0.0 or fz != 0.0)
        )
        m_ok = False
        mx = 0.0
        my = 0.0
        mz = 0.0
        if has_mag:
            mx = mag[i, 0]
            my = mag[i, 1]
            mz = mag[i, 2]
            m_ok = (
                mx - mx == 0.0
                and my - my == 0.0
                and mz - mz == 0.0
                and (mx != 0.0 or my != 0.0 or mz != 0.0)
            )
            if not m_ok:
                s[S_NSKIP_M] += 1.0
                flags |= FLAG_SKIPPED
        if g_ok:
            # the output prediction's rate: held over skipped samples
            s[S_GOOD] = gx
            s[S_GOOD + 1] = gy
            s[S_GOOD + 2] = gz
        else:
            s[S_NSKIP_G] += 1.0
            flags |= FLAG_SKIPPED
        if not a_ok:
            s[S_NSKIP_A] += 1.0
            flags |= FLAG_SKIPPED

        if s[S_INIT] == 0.0:
            if a_ok:
                qq = tilt_quat(fx, fy, fz)
                heading = False
                if m_ok:
                    qq = _heading_from_mag(qq[0], qq[1], qq[2], qq[3], mx, my, mz)
                    heading = True
                q0, q1, q2, q3 = qnormalize(qq[0], qq[1], qq[2], qq[3])
                s[S_INIT] = 1.0
                s[S_HINIT] = 1.0 if heading else 0.0
                if heading:
                    rec_n[2] = min(rec_n[2], i)
                s[S_T] = ti
                _init_covariance(s, p, heading)
                _reset_block(s)
                s[S_V] = 0.0
                s[S_V + 1] = 0.0
                s[S_PP] = 0.0
                s[S_PP + 1] = 0.0
                s[S_Q] = q0
                s[S_Q + 1] = q1
                s[S_Q + 2] = q2
                s[S_Q + 3] = q3
                _store_std(s, p)
                r = qrotmat(q0, q1, q2, q3)
                s[S_AW] = r[0] * fx + r[1] * fy + r[2] * fz
                s[S_AW + 1] = r[3] * fx + r[4] * fy + r[5] * fz
                s[S_AW + 2] = r[6] * fx + r[7] * fy + r[8] * fz
                for k in range(3):
                    out_b[i, k] = s[S_B + k]
                    out_std[i, k] = s[S_STD + k]
                _write_cov(out_cov, i, s, cv, ch)
                _write_q(out_q, i, q0, q1, q2, q3, s, lead)
                if want_rec:
                    _rec_start(s, p, rec, rec_n, i)
            else:
                for k in range(4):
                    out_q[i, k] = np.nan
                for k in range(3):
                    out_b[i, k] = s[S_B + k]
                    out_std[i, k] = np.nan
                for k in range(6):
                    out_cov[i, k] = np.nan
            out_rest[i] = False
            out_flags[i] = flags
            continue

        if has_mag and m_ok and s[S_HINIT] == 0.0:
            q0, q1, q2, q3 = _heading_start(s, p, q0, q1, q2, q3, mx, my, mz, i, rec_n)
            r = qrotmat(q0, q1, q2, q3)

        dt = ti - s[S_T]
        s[S_T] = ti
        if not dt > 0.0:
            dt = 0.0
        if dt > max_gap:
            _gap(s, p, dt, rec_n)
            flags |= FLAG_GAP
            dt_int = 0.0
        else:
            dt_int = dt
        if dt_int > 0.0:
            if g_ok:
                wx = gx - s[S_B]
                wy = gy - s[S_B + 1]
                wz = gz - s[S_B + 2]
                rx = wx * dt_int
                ry = wy * dt_int
                rz = wz * dt_int
                dq0, dq1, dq2, dq3, th = qexp(rx, ry, rz)
                # ∫ R dt over the step = R J_l(r) dt, J_l = (1 − b θ²) I + a [r]x + b r r^T
                ca, cb = jl_coeffs(th)
                c0 = (1.0 - cb * th * th) * dt_int
                ca *= dt_int
                cb *= dt_int
                for row in range(3):
                    r0 = r[3 * row]
                    r1 = r[3 * row + 1]
                    r2 = r[3 * row + 2]
                    # row of R [r]x is (row × r); row of R r r^T is (row·r) r^T
                    dot = r0 * rx + r1 * ry + r2 * rz
                    s[S_SI + 3 * row] += c0 * r0 + ca * (r1 * rz - r2 * ry) + cb * dot * rx
                    s[S_SI + 3 * row + 1] += c0 * r1 + ca * (r2 * rx - r0 * rz) + cb * dot * ry
                    s[S_SI + 3 * row + 2] += c0 * r2 + ca * (r0 * ry - r1 * rx) + cb * dot * rz
                q0, q1, q2, q3 = qmul(q0, q1, q2, q3, dq0, dq1, dq2, dq3)
                q0, q1, q2, q3 = qrenorm(q0, q1, q2, q3)
                s[S_ROT] += th
                s[S_ROT2] += (wx * wx + wy * wy + wz * wz) * dt_int
                r = qrotmat(q0, q1, q2, q3)
            else:
                # unknown rotation over this step: treat it like a short gap (orientation held)
                gv = (p[P_GAP_RATE_STD] * dt_int) ** 2
                for k in range(3):
                    s[_pidx(k, k)] += gv
                if want_rec and rec_n[0] < rec.shape[0]:
                    rec[rec_n[0], R_GINFL] += gv
                for k in range(9):
                    s[S_SI + k] += r[k] * dt_int
            s[S_BT] += dt_int
            if a_ok:
                cx = fx - s[S_BA]
                cy = fy - s[S_BA + 1]
                cz = fz - s[S_BA + 2]
                aw0 = r[0] * cx + r[1] * cy + r[2] * cz
                aw1 = r[3] * cx + r[4] * cy + r[5] * cz
                aw2 = r[6] * cx + r[7] * cy + r[8] * cz
                s[S_AW] = aw0
                s[S_AW + 1] = aw1
                s[S_AW + 2] = aw2
                s[S_AN] += 1.0
            # block ∬ R f dt² with the specific force held over the step (as for ∫ R f dt)
            hd = 0.5 * dt_int * dt_int
            s[S_A2] += s[S_A] * dt_int + s[S_AW] * hd
            s[S_A2 + 1] += s[S_A + 1] * dt_int + s[S_AW + 1] * hd
            s[S_A2 + 2] += s[S_A + 2] * dt_int + s[S_AW + 2] * hd
            s[S_A] += s[S_AW] * dt_int
            s[S_A + 1] += s[S_AW + 1] * dt_int
            s[S_A + 2] += s[S_AW + 2] * dt_int
        # --- rest detection: deviations from 1st-order low-passes (exact for any dt)
        if g_ok and a_ok:
            if s[S_LP_INIT] == 0.0:
                for k in range(3):
                    s[S_GLP + k] = gyr[i, k]
                    s[S_ALP + k] = acc[i, k]
                    s[S_GPREV + k] = gyr[i, k]
                    s[S_APREV + k] = acc[i, k]
                    s[S_ALP0 + k] = acc[i, k]
                s[S_DIR_T] = 0.0
                s[S_LP_INIT] = 1.0
            if dt != s[S_DTC]:
                s[S_DTC] = dt
                s[S_ALPHA] = 1.0 - math.exp(-dt / tau_rest)
                s[S_NALPHA] = 1.0 - math.exp(-dt / p[P_REST_NOISE_TAU])
            # white-noise variance from successive differences (var(x_k − x_{k−1}) = 2σ² for white
            # noise; smooth motion adds only its rate of change × dt, tiny at IMU rates)
            an = s[S_NALPHA]
            d2 = (gx - s[S_GPREV]) ** 2 + (gy - s[S_GPREV + 1]) ** 2 + (gz - s[S_GPREV + 2]) ** 2
            s[S_GN2] += an * (0.5 * d2 - s[S_GN2])
            d2 = (fx - s[S_APREV]) ** 2 + (fy - s[S_APREV + 1]) ** 2 + (fz - s[S_APREV + 2]) ** 2
            s[S_AN2] += an * (0.5 * d2 - s[S_AN2])
            s[S_GPREV] = gx
            s[S_GPREV + 1] = gy
            s[S_GPREV + 2] = gz
            s[S_APREV] = fx
            s[S_APREV + 1] = fy
            s[S_APREV + 2] = fz
            kn = p[P_REST_NOISE_FACTOR]
            thg = max(th_g2, kn * s[S_GN2])
            tha = max(th_a2, kn * s[S_AN2])
            al = s[S_ALPHA]
            l0 = s[S_GLP] + al * (gx - s[S_GLP])
            l1 = s[S_GLP + 1] + al * (gy - s[S_GLP + 1])
            l2 = s[S_GLP + 2] + al * (gz - s[S_GLP + 2])
            s[S_GLP] = l0
            s[S_GLP + 1] = l1
            s[S_GLP + 2] = l2
            dg = (gx - l0) ** 2 + (gy - l1) ** 2 + (gz - l2) ** 2
            m0 = s[S_ALP] + al * (fx - s[S_ALP])
            m1 = s[S_ALP + 1] + al * (fy - s[S_ALP + 1])
            m2 = s[S_ALP + 2] + al * (fz - s[S_ALP + 2])
            s[S_ALP] = m0
            s[S_ALP + 1] = m1
            s[S_ALP + 2] = m2
            da = (fx - m0) ** 2 + (fy - m1) ** 2 + (fz - m2) ** 2
            quiet = dg < thg and da < tha
            if not quiet:
                s[S_REST_T] = 0.0
                s[S_REST] = 0.0
                s[S_DIR_T] = 0.0
            else:
                # dt_int, not dt: the time across a gap was not seen to be still
                s[S_REST_T] += dt_int
                # still also means the accelerometer's direction holds (a slow turn about a
                # horizontal axis is quiet but not still): against an anchor, within a threshold
                # raised to what the low-pass's noise explains (its variance ≈ σ² α/(2 − α))
                dd = (m0 - s[S_ALP0]) ** 2 + (m1 - s[S_ALP0 + 1]) ** 2 + (m2 - s[S_ALP0 + 2]) ** 2
                thd = (p[P_REST_DIR_TH] * math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)) ** 2
                thd = max(thd, kn * s[S_AN2] * al / (2.0 - al))
                if s[S_DIR_T] == 0.0 or dd > thd:
                    s[S_ALP0] = m0
                    s[S_ALP0 + 1] = m1
                    s[S_ALP0 + 2] = m2
                    s[S_DIR_T] = 1e-9  # anchored now
                    s[S_REST] = 0.0
                else:
                    s[S_DIR_T] += dt_int
                still = s[S_REST_T] >= p[P_REST_MIN_T] and s[S_DIR_T] >= p[P_REST_MIN_T]
                if abs(l0) > bmax or abs(l1) > bmax or abs(l2) > bmax:
                    # still, but reading a rate beyond the bias bound: not used as rest
                    s[S_REST] = 0.0
                    if still:
                        s[S_QBEYOND] = 1.0
                elif still:
                    s[S_REST] = 1.0
            if s[S_REST] > 0.0:
                s[S_GS] += gx
                s[S_GS + 1] += gy
                s[S_GS + 2] += gz
                s[S_GN] += 1.0
                s[S_GT] += dt_int
        # --- magnetometer in the world frame
        if m_ok:
            s[S_MS] += r[0] * mx + r[1] * my + r[2] * mz
            s[S_MS + 1] += r[3] * mx + r[4] * my + r[5] * mz
            s[S_MS + 2] += r[6] * mx + r[7] * my + r[8] * mz
            s[S_MN] += 1.0
        # --- block end: covariance work and corrections
        if s[S_BT] >= period:
            s[S_Q] = q0
            s[S_Q + 1] = q1
            s[S_Q + 2] = q2
            s[S_Q + 3] = q3
            _block_update(s, p, x, h, rec, rec_n, want_rec, i)
            q0 = s[S_Q]
            q1 = s[S_Q + 1]
            q2 = s[S_Q + 2]
            q3 = s[S_Q + 3]
            r = qrotmat(q0, q1, q2, q3)
            flags |= int(s[S_FLAGS])
        else:
            flags |= int(s[S_FLAGS]) & (
                FLAG_MAG_REJECTED | FLAG_MAG_DISTURBED | FLAG_ACC_REJECTED | FLAG_BIAS_AT_BOUND
            )
        _write_q(out_q, i, q0, q1, q2, q3, s, lead)
        out_b[i, 0] = s[S_B]
        out_b[i, 1] = s[S_B + 1]
        out_b[i, 2] = s[S_B + 2]
        out_std[i, 0] = s[S_STD]
        out_std[i, 1] = s[S_STD + 1]
        out_std[i, 2] = s[S_STD + 2]
        _write_cov(out_cov, i, s, cv, ch)
        out_rest[i] = s[S_REST] > 0.0
        out_flags[i] = flags
    s[S_Q] = q0
    s[S_Q + 1] = q1
    s[S_Q + 2] = q2
    s[S_Q + 3] = q3


@kernel
def _rec_start(s, p, rec, rec_n, i):
    """Smoother record 0: the initial prior (no transition before it)."""
    if rec_n[0] >= rec.shape[0]:
        return
    nxu = nx_used(p)
    row = rec[rec_n[0]]
    for k in range(rec.shape[1]):
        row[k] = 0.0
    row[R_IDX] = i
    row[R_BREAK] = 1.0
    _store_packed(s, row, R_DX + nxu, nxu)
    rec_n[0] += 1
    rec_n[1] = 0
    if rec_n[0] < rec.shape[0]:
        rec[rec_n[0], R_GINFL] = 0.0


@kernel
def _heading_start(s, p, q0, q1, q2, q3, mx, my, mz, i, rec_n):
    """The first magnetometer sample after a 6D start: take the heading from it. Returns q."""
    q = _heading_from_mag(q0, q1, q2, q3, mx, my, mz)
    s[S_HINIT] = 1.0
    rec_n[2] = min(rec_n[2], i)
    s[_pidx(2, 2)] = p[P_INIT_HEADING_STD] ** 2
    rec_n[1] = 1  # the nominal heading jumped: the smoother does not smooth across it
    return q


@kernel
def _gap(s, p, dt, rec_n):
    """A gap of dt s (> max_gap_s): nothing is known about the motion in it, so widen the
    attitude's covariance, restart velocity, position and the rest detector."""
    gv = min((p[P_GAP_RATE_STD] * dt) ** 2, 4.0)
    for k in range(3):
        s[_pidx(k, k)] += gv
    _restart_horizontal(s, p)
    s[S_REST_T] = 0.0
    s[S_REST] = 0.0
    s[S_LP_INIT] = 0.0  # the low-passes restart from this sample: a gap is not rest
    s[S_NGAP] += 1.0
    rec_n[1] = 1  # velocity and position were reset: the smoother does not smooth across
    _store_std(s, p)
