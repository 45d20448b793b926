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
from collections import namedtuple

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
    P_MIS_INIT,
    P_POS_STD,
    P_POS_TAU,
    P_PREDICT_AHEAD,
    P_RELEVEL_GATE,
    P_RELEVEL_INFLATE_T,
    P_RELEVEL_MIN_ANGLE,
    P_RELEVEL_SPEED,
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
    P_TILT_CONS_T,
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
    R_SW,
    R_T,
    X_B,
    X_BA,
    X_M,
    X_P,
    X_V,
)
from ._scalar import jl_coeffs, qexp, qmul, qnormalize, qrenorm, qrotmat, tilt_quat
from .params import G

# The state dimension in use at the defaults (the accelerometer bias off, the gyro misalignment on:
# `nx_used`). The covariance loops run over nx, known only at run time; their innermost loops have
# a second copy for this value with the bound a constant, which the compiler unrolls (BROAD causal
# 6D: ~10 % faster overall). The same operations in the same order: the same bits either way.
_NX_DEFAULT = NX - 3


@kernel(inline="always")
def _p_times(st, h, src, dst, nx):
    """h[dst:dst+nx] ← P h[src:src+nx], by P's rows (P is symmetric): one contiguous pass per
    nonzero entry of the sparse row (measurement and transition rows have a few)."""
    for i in range(nx):
        h[dst + i] = 0.0
    for j in range(nx):
        hj = h[src + j]
        if hj != 0.0:
            if nx == _NX_DEFAULT:
                for i in range(_NX_DEFAULT):
                    h[dst + i] += st.P[j, i] * hj
            else:
                for i in range(nx):
                    h[dst + i] += st.P[j, i] * hj


@kernel
def _update_1(st, x, h, y, r, tilt_ok, nx, ph_ready):
    """Scalar Kalman update y = h·x + v, var(v) = r, on the error mean x (NX) and st.P.

    h holds the measurement row in h[:NX]; h[NX:] is scratch for P h (ph_ready: it holds P h
    already). If tilt_ok is False the gain
    on φx, φy is zeroed (heading-only correction); if tilt_ok is False or st.mis_held, the gain on
    the gyro misalignment is zeroed (it is then a consider state: `_hold_misalignment`). Returns y²/S.
    """
    if not ph_ready:
        _p_times(st, h, 0, NX, nx)
    sv = r
    hx = 0.0
    if nx == _NX_DEFAULT:
        for i in range(_NX_DEFAULT):
            sv += h[i] * h[NX + i]
            hx += h[i] * x[i]
    else:
        for i in range(nx):
            sv += h[i] * h[NX + i]
            hx += h[i] * x[i]
    if not sv > 0.0:
        return 0.0
    innov = y - hx
    inv = 1.0 / sv
    # Gains zeroed on a set Z of states (φx, φy and the misalignment if not tilt_ok; the
    # misalignment while held):
    # K = D Ph/S, D = diag(i ∉ Z). Joseph's P − K(Ph)ᵀ − (Ph)Kᵀ + K Kᵀ S, written out, is
    # P_ij − Ph_i Ph_j / S unless both i and j are in Z, where P_ij stays: the optimal update
    # everywhere but on Z × Z, exact for any such gain, and no dearer than the plain update.
    held = st.mis_held or not tilt_ok
    t0 = 0 if tilt_ok else 2
    for i in range(nx):
        ki = h[NX + i] * inv
        if i < t0 or (held and X_M <= i < X_M + 3):
            for j in range(nx):
                if not (j < t0 or (held and X_M <= j < X_M + 3)):
                    st.P[i, j] -= ki * h[NX + j]
        else:
            if nx == _NX_DEFAULT:
                for j in range(_NX_DEFAULT):
                    st.P[i, j] -= ki * h[NX + j]
            else:
                for j in range(nx):
                    st.P[i, j] -= ki * h[NX + j]
            x[i] += ki * innov
    return innov * innov / sv


@kernel
def _init_covariance(st, p, heading_known):
    for i in range(NX):
        for j in range(NX):
            st.P[i, j] = 0.0
    tv = p[P_INIT_TILT_STD] ** 2
    st.P[0, 0] = tv
    st.P[1, 1] = tv
    # Without a magnetometer the heading is zero by definition at start: no uncertainty about it.
    st.P[2, 2] = p[P_INIT_HEADING_STD] ** 2 if heading_known else 1e-12
    bv = p[P_BIAS_INIT] ** 2
    for k in range(3):
        st.P[X_B + k, X_B + k] = bv
    vv = p[P_VEL_STD] ** 2
    st.P[X_V, X_V] = vv
    st.P[X_V + 1, X_V + 1] = vv
    av = p[P_ACC_BIAS_INIT] ** 2
    mv = p[P_MIS_INIT] ** 2
    for k in range(3):
        st.P[X_BA + k, X_BA + k] = av
        st.P[X_M + k, X_M + k] = mv
    pv = p[P_POS_STD] ** 2
    st.P[X_P, X_P] = pv
    st.P[X_P + 1, X_P + 1] = pv
    # the tilt consider term starts as a still sensor's (its rows are seeded at the first block)
    c = tilt_consider_var(p)
    st.tilt_consider[0] = c
    st.tilt_consider[1] = c
    st.tilt_consider[2] = 0.0
    st.tilt_consider_fresh = True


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
def _start_rw(st, blk):
    """blk.int_rw ← −R at the block's start: since dR/dt = R [ω]×, the misalignment's transition
    ∫R [ω]× dt over the block is R_end − R_start, added at the end (`_propagate`), with nothing
    summed per sample."""
    r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    for a in range(3):
        for b in range(3):
            blk.int_rw[a, b] = -r[3 * a + b]


@kernel
def _reset_block(st, blk):
    """Open a new block at the state's attitude."""
    blk.time_s = 0.0
    for k in range(3):
        blk.int_rf[k] = 0.0
        blk.int2_rf[k] = 0.0
        blk.rest_gyr_sum[k] = 0.0
        blk.mag_sum[k] = 0.0
    for i in range(3):
        for j in range(3):
            blk.int_r[i, j] = 0.0
    _start_rw(st, blk)
    blk.rest_gyr_count = 0
    blk.rest_gyr_s = 0.0
    blk.acc_count = 0
    blk.turned = 0.0
    blk.turned_sq = 0.0
    blk.mag_count = 0
    blk.quiet_beyond_bound = False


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
def _propagate(st, blk, p, x, nx):
    """φ' = φ − S δb − W δm over the block (S = ∫R dt, W = ∫R [ω]× dt: the bias's and the gyro
    misalignment's transitions); add process noise. (x is zero here.)"""
    T = blk.time_s
    r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    for a in range(3):
        for b in range(3):
            blk.int_rw[a, b] += r[3 * a + b]  # now R_end − R_start = ∫R [ω]× dt
    if _hold_misalignment(st, T):
        # held (in motion), the misalignment is a consider state for what gravity sees: its
        # transition's heading row (world z) is dropped. Not learned there, its only role is to
        # widen the attitude's covariance where the estimate may be off by it; a heading off by
        # up to 2 |m| sin(θ/2) adds nothing that matters to the heading's own variance (6D:
        # unbounded; 9D: the magnetometer's consider, 2.3°), but the heading-tilt correlation it
        # would build through the shared m lets the magnetometer move the tilt and gravity the
        # heading (BROAD causal 9D 1.905° with the row, 1.865° without; 6D 0.691° -> 0.688°).
        # Dropped in the record too, so that a smoother run with the states is the same model.
        for b in range(3):
            blk.int_rw[2, b] = 0.0
    _tilt_consider_lowpass(st, p, T, r)
    # rows φ: M = Φ P  (only rows 0..2 change): M_φ· = P_φ· − S P_b· − W P_m·
    for i in range(3):
        si0 = blk.int_r[i, 0]
        si1 = blk.int_r[i, 1]
        si2 = blk.int_r[i, 2]
        wi0 = blk.int_rw[i, 0]
        wi1 = blk.int_rw[i, 1]
        wi2 = blk.int_rw[i, 2]
        if nx == _NX_DEFAULT:
            for j in range(_NX_DEFAULT):
                st.P[i, j] -= si0 * st.P[X_B, j] + si1 * st.P[X_B + 1, j] + si2 * st.P[X_B + 2, j]
                st.P[i, j] -= wi0 * st.P[X_M, j] + wi1 * st.P[X_M + 1, j] + wi2 * st.P[X_M + 2, j]
        else:
            for j in range(nx):
                st.P[i, j] -= si0 * st.P[X_B, j] + si1 * st.P[X_B + 1, j] + si2 * st.P[X_B + 2, j]
                st.P[i, j] -= wi0 * st.P[X_M, j] + wi1 * st.P[X_M + 1, j] + wi2 * st.P[X_M + 2, j]
    # columns φ: P' = M Φ^T: M_·φ − M_·b S^T − M_·m W^T
    for j in range(3):
        sj0 = blk.int_r[j, 0]
        sj1 = blk.int_r[j, 1]
        sj2 = blk.int_r[j, 2]
        wj0 = blk.int_rw[j, 0]
        wj1 = blk.int_rw[j, 1]
        wj2 = blk.int_rw[j, 2]
        if nx == _NX_DEFAULT:
            for i in range(_NX_DEFAULT):
                st.P[i, j] -= st.P[i, X_B] * sj0 + st.P[i, X_B + 1] * sj1 + st.P[i, X_B + 2] * sj2
                st.P[i, j] -= st.P[i, X_M] * wj0 + st.P[i, X_M + 1] * wj1 + st.P[i, X_M + 2] * wj2
        else:
            for i in range(nx):
                st.P[i, j] -= st.P[i, X_B] * sj0 + st.P[i, X_B + 1] * sj1 + st.P[i, X_B + 2] * sj2
                st.P[i, j] -= st.P[i, X_M] * wj0 + st.P[i, X_M + 1] * wj1 + st.P[i, X_M + 2] * wj2
    # scale/misalignment errors: attitude variance grows with the angle turned (rad² per rad)
    # and a scale error s makes a rate error s ω, coloured (correlation time τ_s): as white noise
    # of density 2 σ_s² τ_s |ω|², which matters at spin rates (0.3 % of 1300 °/s is 4 °/s)
    qphi, qb, qv, qp, qa = process_noise(p, T, blk.turned, blk.turned_sq)
    for k in range(3):
        st.P[k, k] += qphi
        st.P[X_B + k, X_B + k] += qb
    st.P[X_V, X_V] += qv
    st.P[X_V + 1, X_V + 1] += qv
    st.P[X_P, X_P] += qp
    st.P[X_P + 1, X_P + 1] += qp
    for k in range(3):
        st.P[X_BA + k, X_BA + k] += qa


@kernel
def _tilt_consider_lowpass(st, p, T, r):
    """The unmodelled accelerometer bias's tilt covariance st.tilt_consider (world xx, yy, xy,
    rad²) = σ²/g² M Mᵀ, M = the world x, y rows of R low-passed over tilt_consider_time_s (a bias
    b, fixed in the body, tilts the estimate by its horizontal world projection averaged over the
    tilt's memory: a still sensor keeps all of it, a turning one averages it out). A state saved
    before this term (its rows zero, not fresh) keeps the constant σ²/g². T: the block's s;
    r: R of st.quat (row-major 9-tuple, the caller's)."""
    m = st.tilt_consider_rows
    if st.tilt_consider_fresh:
        for a in range(2):
            for b in range(3):
                m[a, b] = r[3 * a + b]
        st.tilt_consider_fresh = False
    elif m[0, 0] == 0.0 and m[0, 1] == 0.0 and m[0, 2] == 0.0:
        return
    al = 1.0 - math.exp(-T / p[P_TILT_CONS_T])
    for a in range(2):
        for b in range(3):
            m[a, b] += al * (r[3 * a + b] - m[a, b])
    c = tilt_consider_var(p)
    st.tilt_consider[0] = c * (m[0, 0] ** 2 + m[0, 1] ** 2 + m[0, 2] ** 2)
    st.tilt_consider[1] = c * (m[1, 0] ** 2 + m[1, 1] ** 2 + m[1, 2] ** 2)
    st.tilt_consider[2] = c * (m[0, 0] * m[1, 0] + m[0, 1] * m[1, 1] + m[0, 2] * m[1, 2])


@kernel
def _hold_misalignment(st, T):
    """Whether this block's corrections may move the gyro-misalignment estimate (st.mis_held).

    Only a block throughout which the sensor was quiet (below the rest detector's thresholds:
    steady, whatever its rate) teaches it. In motion, an acceleration the priors do not explain
    reads as tilt, and where it comes with the turn (a swing) it is a misalignment's signature:
    on BROAD's translation trials the estimate ran to 5° against a prior of 0.5°. There it is a
    consider state: its covariance still widens the tilt's (`_propagate` drops its heading
    row), but it is not updated. T: the block's duration, s. Returns st.mis_held."""
    # (with no uncertainty left in it, as in a state saved before these states, there is
    # nothing to hold: the plain update then gives what it gave before, to the bit)
    pm = st.P[X_M, X_M] + st.P[X_M + 1, X_M + 1] + st.P[X_M + 2, X_M + 2]
    st.mis_held = st.rest_quiet_s < T and pm > 0.0
    return st.mis_held


@kernel
def _rows_transition(st, x, h, ra, rb, nx):
    """Apply Φ = I + G to the error mean x and covariance, where G is nonzero only in rows ra, rb.

    h[:NX] holds row ra of G and h[NX:2*NX] row rb; neither may have entries in columns ra, rb
    (so the in-place update is exact); h[2*NX:4*NX] is scratch.
    """
    g0 = 0.0
    g1 = 0.0
    if nx == _NX_DEFAULT:
        for j in range(_NX_DEFAULT):
            g0 += h[j] * x[j]
            g1 += h[NX + j] * x[j]
    else:
        for j in range(nx):
            g0 += h[j] * x[j]
            g1 += h[NX + j] * x[j]
    x[ra] += g0
    x[rb] += g1
    # P' = Φ P Φᵀ through u = G P (rows ra, rb of the product, kept in h[2*NX:4*NX]): with P
    # symmetric and G free of columns ra, rb, P'[ra, j] = P[ra, j] + u0_j for every other j
    # (and its mirror), and the 2x2 block at (ra, rb) adds G P Gᵀ: one pass per nonzero of G
    _p_times(st, h, 0, 2 * NX, nx)
    _p_times(st, h, NX, 3 * NX, nx)
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    if nx == _NX_DEFAULT:
        for k in range(_NX_DEFAULT):
            s00 += h[k] * h[2 * NX + k]
            s01 += h[NX + k] * h[2 * NX + k]
            s11 += h[NX + k] * h[3 * NX + k]
    else:
        for k in range(nx):
            s00 += h[k] * h[2 * NX + k]
            s01 += h[NX + k] * h[2 * NX + k]
            s11 += h[NX + k] * h[3 * NX + k]
    paa = st.P[ra, ra] + 2.0 * h[2 * NX + ra] + s00
    pab = st.P[ra, rb] + h[2 * NX + rb] + h[3 * NX + ra] + s01
    pbb = st.P[rb, rb] + 2.0 * h[3 * NX + rb] + s11
    if nx == _NX_DEFAULT:
        for j in range(_NX_DEFAULT):
            if j != ra and j != rb:
                a = st.P[ra, j] + h[2 * NX + j]
                b = st.P[rb, j] + h[3 * NX + j]
                st.P[ra, j] = a
                st.P[j, ra] = a
                st.P[rb, j] = b
                st.P[j, rb] = b
    else:
        for j in range(nx):
            if j != ra and j != rb:
                a = st.P[ra, j] + h[2 * NX + j]
                b = st.P[rb, j] + h[3 * NX + j]
                st.P[ra, j] = a
                st.P[j, ra] = a
                st.P[rb, j] = b
                st.P[j, rb] = b
    st.P[ra, ra] = paa
    st.P[ra, rb] = pab
    st.P[rb, ra] = pab
    st.P[rb, rb] = pbb


@kernel
def _horizontal_rows(blk, h, off, ax, ay, az, cv, iv, ca, ci, kba):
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
        h[off + X_BA + k] = -kba * blk.int_r[0, k]
        h[off + NX + X_BA + k] = -kba * blk.int_r[1, k]


@kernel
def _prior_pair(st, blk, p, x, h, y0, y1, r, nx, factor, adapt):
    """The two horizontal components of a trajectory-prior pseudo-measurement 0 = h·x_true − w,
    var(w) = r each: rows in h[:NX] and h[2*NX:3*NX] (h[NX:2*NX] and h[3*NX:4*NX] are scratch).

    With `adapt`, the variance is scaled by `factor` estimated from the innovations (covariance
    matching: the low-passed excess of e² over h P hᵀ, relative to r, floored at 1): a sensor
    that moves harder than the prior says widens its prior instead of reading the motion as
    tilt. Without, by `factor` as given (motion_adapt on).
    Gated jointly (Mahalanobis², 2 dof); beyond the gate the noise is inflated (Huber-like) rather
    than the update dropped, so a long acceleration cannot run the kinematic states away.
    Returns (True if down-weighted, the updated factor).
    """
    # S = H P Hᵀ through P h0, P h1 (in the scratch h[NX:2*NX], h[3*NX:4*NX])
    _p_times(st, h, 0, NX, nx)
    _p_times(st, h, 2 * NX, 3 * NX, nx)
    s00 = 0.0
    s01 = 0.0
    s11 = 0.0
    if nx == _NX_DEFAULT:
        for j in range(_NX_DEFAULT):
            s00 += h[j] * h[NX + j]
            s01 += h[j] * h[3 * NX + j]
            s11 += h[2 * NX + j] * h[3 * NX + j]
    else:
        for j in range(nx):
            s00 += h[j] * h[NX + j]
            s01 += h[j] * h[3 * NX + j]
            s11 += h[2 * NX + j] * h[3 * NX + j]
    hx0 = 0.0
    hx1 = 0.0
    if nx == _NX_DEFAULT:
        for j in range(_NX_DEFAULT):
            hx0 += h[j] * x[j]
            hx1 += h[2 * NX + j] * x[j]
    else:
        for j in range(nx):
            hx0 += h[j] * x[j]
            hx1 += h[2 * NX + j] * x[j]
    e0 = y0 - hx0
    e1 = y1 - hx1
    tau = p[P_ADAPT_TAU]
    if tau > 0.0 and r > 0.0 and not adapt:
        r *= factor
    elif tau > 0.0 and r > 0.0:
        beta = 1.0 - math.exp(-blk.time_s / tau)
        excess = (0.5 * (e0 * e0 + e1 * e1 - s00 - s11)) / r
        # the estimate is kept within [0, max] so that one violent push cannot wind it up
        # for minutes after (it recovers within a few time constants)
        factor = min(max(factor + beta * (excess - factor), 0.0), p[P_ADAPT_MAX])
        r *= max(factor, 1.0)
    s00 += r
    s11 += r
    det = s00 * s11 - s01 * s01
    if not det > 0.0:
        return False, factor
    d2 = (s11 * e0 * e0 - 2.0 * s01 * e0 * e1 + s00 * e1 * e1) / det
    gate = p[P_ACC_GATE]
    down = d2 > gate
    if down:
        r += (d2 / gate - 1.0) * 0.5 * (s00 + s11)
    _update_1(st, x, h, y0, r, True, nx, True)  # P h0 is in h[NX:2*NX] (above)
    if nx == _NX_DEFAULT:
        for j in range(_NX_DEFAULT):
            h[j] = h[2 * NX + j]
    else:
        for j in range(nx):
            h[j] = h[2 * NX + j]
    _update_1(st, x, h, y1, r, True, nx, False)
    return down, factor


@kernel
def _mag_update(st, blk, p, x, h, rest_gyr_norm, nx):
    """Heading-only magnetometer update from the block mean world-frame field, with disturbance logic."""
    T = blk.time_s
    st.mag_turned_since_update += blk.turned
    n = blk.mag_count
    mx = blk.mag_sum[0] / n
    my = blk.mag_sum[1] / n
    mz = blk.mag_sum[2] / n
    norm = math.sqrt(mx * mx + my * my + mz * mz)
    if not norm > 0.0:
        return 0
    dip = math.asin(max(-1.0, min(1.0, -mz / norm)))
    flags = 0
    nth = p[P_MAG_NORM_TH]
    dth = p[P_MAG_DIP_TH]
    kref = 1.0 - math.exp(-T / p[P_MAG_REF_TAU])
    if st.mag_ref_norm <= 0.0:  # first field seen: take it as the reference
        st.mag_ref_norm = norm
        st.mag_ref_dip = dip
        st.mag_disturbed = False
        st.mag_undisturbed_s = p[P_MAG_MIN_UNDIST_T]
    ok_now = (abs(norm - st.mag_ref_norm) < nth * st.mag_ref_norm) and (
        abs(dip - st.mag_ref_dip) < dth
    )
    if ok_now:
        st.mag_undisturbed_s += T
        if st.mag_undisturbed_s >= p[P_MAG_MIN_UNDIST_T]:
            st.mag_disturbed = False
            st.mag_ref_norm += kref * (norm - st.mag_ref_norm)
            st.mag_ref_dip += kref * (dip - st.mag_ref_dip)
    else:
        st.mag_undisturbed_s = 0.0
        st.mag_disturbed = True
    # A new homogeneous field (moved to another room) is accepted once it has stayed consistent
    # while the sensor rotated: a disturbance fixed to the body would not survive rotation. The
    # evidence is the angle turned, not the time: mag_new_field_time_s at mag_new_min_gyr_rad_s,
    # a tenth of it at ten times that rate. (Counted in seconds, a fast-turning sensor whose
    # field norm sits a few % off its resting value held its heading on the gyro for 20 s: BROAD
    # 08 drifted to 11° with mag_norm_th = 0.05, which is what the cross-validation then chose.)
    cn = st.mag_candidate_norm
    if cn > 0.0 and abs(norm - cn) < nth * cn and abs(dip - st.mag_candidate_dip) < dth:
        wmin = p[P_MAG_NEW_MIN_GYR]
        if rest_gyr_norm >= wmin:
            st.mag_candidate_s += T * (rest_gyr_norm / wmin if wmin > 0.0 else 1.0)
        st.mag_candidate_norm += kref * (norm - cn)
        st.mag_candidate_dip += kref * (dip - st.mag_candidate_dip)
        if st.mag_disturbed and st.mag_candidate_s >= p[P_MAG_NEW_T]:
            st.mag_ref_norm = st.mag_candidate_norm
            st.mag_ref_dip = st.mag_candidate_dip
            st.mag_disturbed = False
            st.mag_undisturbed_s = p[P_MAG_MIN_UNDIST_T]
    else:
        st.mag_candidate_s = 0.0
        st.mag_candidate_norm = norm
        st.mag_candidate_dip = dip

    corr = p[P_MAG_CORR_T]
    r = p[P_MAG_HEADING_STD] ** 2 * max(1.0, corr / T)
    if st.mag_disturbed:
        flags |= FLAG_MAG_DISTURBED
        if st.mag_rejected_s <= p[P_MAG_MAX_REJECT_T]:
            st.mag_rejected_s += T
            return flags | FLAG_MAG_REJECTED
        r *= p[P_MAG_REJECT_FACTOR] ** 2
    else:
        st.mag_rejected_s = max(st.mag_rejected_s - p[P_MAG_REJECT_FACTOR] * T, 0.0)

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
    st.mag_rate_lp += kl * (blk.turned / T - st.mag_rate_lp)
    turn = p[P_MAG_GATE_TURN] * (st.mag_rate_lp * corr + st.mag_turned_since_update)
    dd = d - st.mag_innovation_lp
    grown = max(st.P[2, 2] - st.mag_heading_var_after, 0.0)
    tol = 0.5 * sig2 + grown + turn * turn
    if dd * dd > p[P_MAG_GATE] * tol and st.mag_gated_s < p[P_MAG_GATE_T]:
        st.mag_gated_s += T
        return flags | FLAG_MAG_REJECTED
    if st.mag_gated_s >= p[P_MAG_GATE_T]:
        st.mag_innovation_lp = (
            d  # the hold ran out: take the present disagreement as the new baseline
        )
    st.mag_gated_s = 0.0
    st.mag_innovation_lp += kl * (d - st.mag_innovation_lp)
    _update_1(st, x, h, y, r, False, nx, False)
    st.mag_heading_var_after = st.P[2, 2]
    st.mag_turned_since_update = 0.0
    return flags


@kernel
def rec_size(nx):
    return R_DX + nx + nx * (nx + 1) // 2


@kernel
def _store_packed(st, rec, off, nx):
    k = off
    for i in range(nx):
        for j in range(i, nx):
            rec[k] = st.P[i, j]
            k += 1


@kernel
def _rec_begin(blk, rec, rec_n, i, nx):
    """Open record rec_n[0] for the block ending at sample i: its integrals and the propagated P."""
    r = rec_n[0]
    if r >= rec.shape[0]:
        return
    row = rec[r]
    row[R_IDX] = i
    row[R_BREAK] = 1.0 if rec_n[1] != 0 else 0.0
    rec_n[1] = 0
    row[R_T] = blk.time_s
    for a in range(3):
        for b in range(3):
            row[R_SI + 3 * a + b] = blk.int_r[a, b]
            row[R_SW + 3 * a + b] = blk.int_rw[a, b]
    for k in range(3):
        row[R_A + k] = blk.int_rf[k]
        row[R_A2 + k] = blk.int2_rf[k]
    row[R_ROT] = blk.turned
    row[R_ROT2] = blk.turned_sq


@kernel
def _rec_end(st, rec, rec_n, x, nx):
    """Close the open record: the injected error and the covariance after the block."""
    r = rec_n[0]
    if r >= rec.shape[0]:
        return
    row = rec[r]
    for k in range(nx):
        row[R_DX + k] = x[k]
    _store_packed(st, row, R_DX + nx, nx)
    rec_n[0] = r + 1
    if r + 1 < rec.shape[0]:
        rec[r + 1, R_GINFL] = 0.0


@kernel
def nx_used(p):
    # with the accelerometer bias off its rows/columns of P are exactly zero: skip them, and the
    # gyro misalignment's too when it is off as well (no prior: its rows stay zero)
    if p[P_ACC_BIAS_INIT] > 0.0 or p[P_ACC_BIAS_RW] > 0.0:
        return NX
    return NX - 3 if p[P_MIS_INIT] > 0.0 else NX - 6


# ---- the block update: covariance work and corrections, once per `update_period_s`


@kernel
def _block_update(st, blk, cache, p, x, h, rec, rec_n, want_rec, i):
    """Propagate the covariance over the block that just ended at sample i, correct it with
    gravity, the block's kinematics, rest and the magnetometer, inject the error into the nominal
    state and, if a quiet accelerometer says the tilt is far off, re-level. Sets st.last_flags."""
    T = blk.time_s
    if not T > 0.0:
        _reset_block(st, blk)
        return
    nx = nx_used(p)
    for k in range(NX):
        x[k] = 0.0
    steady, f0, f1, f2 = _steady_gravity(st, blk, p, T)
    _propagate(st, blk, p, x, nx)
    if want_rec:
        _rec_begin(blk, rec, rec_n, i, nx)
    flags = 0
    if blk.acc_count > 0:
        flags |= _gravity_update(st, blk, p, x, h, T, nx)
    _advance_kinematics(st, blk, x, h, T, nx)
    if st.at_rest and blk.rest_gyr_count > 0:
        _rest_update(st, blk, p, x, h, nx)
    if blk.mag_count > 0:
        g0 = st.rest_gyr_lowpass[0]
        g1 = st.rest_gyr_lowpass[1]
        g2 = st.rest_gyr_lowpass[2]
        flags |= _mag_update(st, blk, p, x, h, math.sqrt(g0 * g0 + g1 * g1 + g2 * g2), nx)
    flags |= _inject(st, blk, p, x, T)
    _condition_covariance(st, p, nx)
    if _tilt_consistency(st, blk, cache, p, T, steady, f0, f1, f2):
        # the tilt's covariance was re-opened: the velocity/position states were integrated with
        # the wrong tilt, and the smoother does not smooth across (the gyro may not have seen
        # what moved the tilt)
        _restart_horizontal(st, p)
        rec_n[1] = 1
    _store_std(st, p)
    if want_rec:
        _rec_end(st, rec, rec_n, x, nx)
    if _relevel(st, cache, p, T, nx):
        flags |= FLAG_RELEVELED
        _store_std(st, p)
        rec_n[1] = 1  # the nominal tilt jumped: the smoother does not smooth across it
    st.last_flags = flags
    _reset_block(st, blk)


@kernel
def _gravity_update(st, blk, p, x, h, T, nx):
    """The gravity information: the velocity and position priors as pseudo-measurements of the
    block's integrated specific force. Returns FLAG_ACC_REJECTED if either was down-weighted."""
    flags = 0
    ax = blk.int_rf[0]
    ay = blk.int_rf[1]
    az = blk.int_rf[2]
    T2 = blk.int2_rf[0]
    T2y = blk.int2_rf[1]
    T2z = blk.int2_rf[2]
    # --- velocity prior: 0 = (1 − e) v + Δv_true − w, Δv_true = A − [A]x φ − (∫R dt) δba
    e = math.exp(-T / p[P_VEL_TAU])
    r = p[P_VEL_STD] ** 2 * (1.0 - e * e) + p[P_ACC_NOISE] ** 2 * T
    _horizontal_rows(blk, h, 2 * NX, ax, ay, az, 0.0, 0, 1.0 - e, X_V, 1.0)
    _rows_to_front(h, nx)
    y0 = -((1.0 - e) * st.velocity[0] + ax)
    y1 = -((1.0 - e) * st.velocity[1] + ay)
    down, st.velocity_prior_factor = _prior_pair(
        st, blk, p, x, h, y0, y1, r, nx, st.velocity_prior_factor, True
    )
    if down:
        flags |= FLAG_ACC_REJECTED
    # --- position prior: 0 = (1 − e_p) p + v T + Δp_true − w_p,
    # Δp_true = A2 − [A2]x φ − (∬R dt²) δba, with ∬R dt² ≈ (∫R dt) T/2
    ep = math.exp(-T / p[P_POS_TAU])
    rp = p[P_POS_STD] ** 2 * (1.0 - ep * ep) + p[P_ACC_NOISE] ** 2 * T * T * T / 3.0
    _horizontal_rows(blk, h, 2 * NX, T2, T2y, T2z, T, X_V, 1.0 - ep, X_P, 0.5 * T)
    _rows_to_front(h, nx)
    y0 = -((1.0 - ep) * st.position[0] + st.velocity[0] * T + T2)
    y1 = -((1.0 - ep) * st.position[1] + st.velocity[1] * T + T2y)
    # The position prior's own innovations cannot see how far the carrier ranges (per block
    # they are its displacement, which the prior's variance covers; the excursion shows only as
    # (1 − e_p) p), and the velocity prior's see a smooth 0.3 m/s travel as no excess (BROAD
    # 32). The range a velocity process implies does: σ_p² ≈ σ_v² τ_v τ_p, with σ_v² the
    # estimated velocity's |v|², rising at once and decaying over motion_adapt_tau_s (a start
    # from rest widens it before the travel reads as tilt: with a plain low-pass the synthetic
    # ground robot's heading went 0.87° → 1.19°); kept within [1/max, max] x position_std_m²
    # (motion_adapt_max), so a still sensor's prior tightens as a moving one's widens.
    fp = 1.0
    tau = p[P_ADAPT_TAU]
    if tau > 0.0:
        vv = (st.velocity[0] ** 2 + st.velocity[1] ** 2) * p[P_VEL_TAU] * p[P_POS_TAU]
        fp = st.position_prior_factor
        g = vv / p[P_POS_STD] ** 2
        fp = g if g > fp else fp + (1.0 - math.exp(-T / tau)) * (g - fp)
        fp = min(fp, p[P_ADAPT_MAX])
        st.position_prior_factor = fp
        fp = max(fp, 1.0 / p[P_ADAPT_MAX])
    down, _ = _prior_pair(st, blk, p, x, h, y0, y1, rp, nx, fp, False)
    if down:
        flags |= FLAG_ACC_REJECTED
    return flags


@kernel
def _rows_to_front(h, nx):
    """Move the two rows `_horizontal_rows` wrote at h[2*NX:4*NX] to h[:NX] and h[2*NX:3*NX]."""
    for j in range(nx):
        h[j] = h[2 * NX + j]
        h[2 * NX + j] = h[3 * NX + j]


@kernel
def _advance_kinematics(st, blk, x, h, T, nx):
    """Position then velocity over the block (position uses the start velocity), with their
    transitions on the error mean and covariance."""
    ax = blk.int_rf[0]
    ay = blk.int_rf[1]
    az = blk.int_rf[2]
    T2 = blk.int2_rf[0]
    T2y = blk.int2_rf[1]
    T2z = blk.int2_rf[2]
    st.position[0] += st.velocity[0] * T + T2
    st.position[1] += st.velocity[1] * T + T2y
    _horizontal_rows(blk, h, 0, T2, T2y, T2z, T, X_V, 0.0, 0, 0.5 * T)
    _rows_transition(st, x, h, X_P, X_P + 1, nx)
    st.velocity[0] += ax
    st.velocity[1] += ay
    _horizontal_rows(blk, h, 0, ax, ay, az, 0.0, 0, 0.0, 0, 1.0)
    _rows_transition(st, x, h, X_V, X_V + 1, nx)


@kernel
def _rest_update(st, blk, p, x, h, nx):
    """At rest: the block's mean gyro reading is the bias, and the velocity is zero."""
    gt = blk.rest_gyr_s
    gn = blk.rest_gyr_count
    # the block mean's variance per axis: from the noise density, or from the measured
    # per-sample noise (gyr_noise_var sums three axes) if that is larger
    rb = max(p[P_GYR_NOISE] ** 2 / gt, st.gyr_noise_var / (3.0 * gn), p[P_REST_BIAS_FLOOR] ** 2)
    # The detector flags rest from deviations against low-passes, so a motion that starts
    # smoothly is still "rest" for its first few tenths of a second; that block's mean is then
    # the bias plus a real rate. With a quiet gyro (rb tiny) the update would take it as the
    # bias, with a 1σ that the magnetometer needs minutes to undo (industrial grade: 0.1 °/s
    # on z, heading 4x VQF's). So the block mean is tested against the bias estimate's
    # variance plus rb (Mahalanobis², 3 dof) and beyond rest_gate down-weighted (Huber-like,
    # as the gravity priors): a real bias change still gets through, a rotation does not.
    d2 = 0.0
    sm = 0.0
    for k in range(3):
        sk = st.P[X_B + k, X_B + k] + rb
        e = blk.rest_gyr_sum[k] / gn - st.gyro_bias[k]
        d2 += e * e / sk
        sm += sk
    gate = p[P_REST_GATE]
    if d2 > gate:
        rb += (d2 / gate - 1.0) * sm / 3.0
    for k in range(3):
        for j in range(nx):
            h[j] = 0.0
        h[X_B + k] = 1.0
        _update_1(st, x, h, blk.rest_gyr_sum[k] / gn - st.gyro_bias[k], rb, True, nx, False)
    rz = p[P_ZUPT_STD] ** 2
    for k in range(2):
        for j in range(nx):
            h[j] = 0.0
        h[X_V + k] = 1.0
        _update_1(st, x, h, -st.velocity[k], rz, True, nx, False)


@kernel
def _inject(st, blk, p, x, T):
    """Move the error mean x into the nominal state (the bias within its bound). Returns
    FLAG_BIAS_AT_BOUND if the bias is held at the bound (or quiet but turning beyond it)."""
    dq = qexp(x[0], x[1], x[2])
    q = qmul(dq[0], dq[1], dq[2], dq[3], st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    q = qnormalize(q[0], q[1], q[2], q[3])
    st.quat[0] = q[0]
    st.quat[1] = q[1]
    st.quat[2] = q[2]
    st.quat[3] = q[3]
    bmax = p[P_BIAS_MAX]
    at_bound = False
    for k in range(3):
        b_new = max(-bmax, min(bmax, st.gyro_bias[k] + x[X_B + k]))
        x[X_B + k] = b_new - st.gyro_bias[k]
        st.gyro_bias[k] = b_new
        at_bound |= abs(b_new) >= bmax
    # quiet, but turning steadily faster than the bound: a bias beyond the bound (or a steady
    # rotation the gyro alone cannot tell from one); not estimated, but not silent either
    at_bound |= blk.quiet_beyond_bound
    st.velocity[0] += x[X_V]
    st.velocity[1] += x[X_V + 1]
    st.position[0] += x[X_P]
    st.position[1] += x[X_P + 1]
    for k in range(3):
        st.acc_bias[k] += x[X_BA + k]
        # within the linearisation's reach (a gyro turned by more is a mounting error)
        st.gyro_misalign[k] = max(-_MIS_MAX, min(_MIS_MAX, st.gyro_misalign[k] + x[X_M + k]))
    if at_bound:
        # a bias held at its bound is wrong by the excess: counted and flagged, never silent
        st.bias_at_bound_s += T
        return FLAG_BIAS_AT_BOUND
    return 0


_MIS_MAX = 0.1  # rad (5.7°): the bound of the gyro-misalignment estimate


@kernel
def _condition_covariance(st, p, nx):
    """Keep P symmetric and the unobservable heading (6D) within heading_var_max_rad2."""
    for i in range(nx):
        for j in range(i + 1, nx):
            a = 0.5 * (st.P[i, j] + st.P[j, i])
            st.P[i, j] = a
            st.P[j, i] = a
    hv = st.P[2, 2]
    hmax = p[P_HEADING_VAR_MAX]
    if hv > hmax:
        f = math.sqrt(hmax / hv)
        for j in range(nx):
            st.P[2, j] *= f
            st.P[j, 2] *= f


@kernel
def _restart_horizontal(st, p):
    """Forget the horizontal velocity and position (after a gap, or a re-levelling: they were
    integrated without, or with the wrong, attitude): zero, uncorrelated, at their priors."""
    for k in (X_V, X_V + 1, X_P, X_P + 1):
        for j in range(NX):
            st.P[k, j] = 0.0
            st.P[j, k] = 0.0
    for k in range(2):
        st.P[X_V + k, X_V + k] = p[P_VEL_STD] ** 2
        st.P[X_P + k, X_P + k] = p[P_POS_STD] ** 2
        st.velocity[k] = 0.0
        st.position[k] = 0.0


@kernel
def _steady_gravity(st, blk, p, T):
    """(steady, f) for the block that just ended, before its corrections: f = its mean specific
    force in the body frame (m/s², less the bias estimate; from ∫R f dt with the block's own R);
    steady if the gyro hardly turned (Σ|ω − b| dt under rest_gyr_th_rad_s × T) and the
    accelerometer held (its last sample, and the mean's norm against g, within the rest
    threshold of the mean)."""
    if not (blk.acc_count > 0 and blk.turned < p[P_REST_GYR_TH] * T):
        return False, 0.0, 0.0, 0.0
    r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    w0 = blk.int_rf[0] / T
    w1 = blk.int_rf[1] / T
    w2 = blk.int_rf[2] / T
    f0 = r[0] * w0 + r[3] * w1 + r[6] * w2
    f1 = r[1] * w0 + r[4] * w1 + r[7] * w2
    f2 = r[2] * w0 + r[5] * w1 + r[8] * w2
    d0 = st.prev_acc[0] - st.acc_bias[0] - f0
    d1 = st.prev_acc[1] - st.acc_bias[1] - f1
    d2 = st.prev_acc[2] - st.acc_bias[2] - f2
    nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    tha = max(p[P_REST_ACC_TH] ** 2, p[P_REST_NOISE_FACTOR] * st.acc_noise_var)
    steady = d0 * d0 + d1 * d1 + d2 * d2 < tha and (nf - G) ** 2 < tha and nf > 0.0
    return steady, f0, f1, f2


@kernel
def _tilt_consistency(st, blk, cache, p, T, steady, f0, f1, f2):
    """A consistency test of the tilt against the accelerometer, once per block, after its
    corrections (`_tilt_disagreement`), and the reported 1σ's cover of what it saw
    (`_report_disagreement`). Returns True if it raised the tilt covariance."""
    raised, ux, uy, ang = _tilt_disagreement(st, blk, cache, p, T, steady, f0, f1, f2)
    _report_disagreement(st, p, ux, uy, ang)
    return raised


@kernel
def _report_disagreement(st, p, ux, uy, ang):
    """st.relevel_report (world xx, yy, xy, rad²): what the reported attitude covariance adds so
    that its variance about the disagreement's horizontal axis (ux, uy) is at least ang² (rad).

    The gain waits for evidence that a disagreement is a tilt error and not a motion
    (`relevel_speed_change_m_s`); the report does not: an estimate that a quiet accelerometer
    contradicts beyond its uncertainty is off by up to ang as far as anyone can tell, and the 1σ
    says so at once. Only the outputs read it (the 1σ, the covariance; not P, so never the
    gain). ang = 0: no significant disagreement, nothing added."""
    st.relevel_report[0] = 0.0
    st.relevel_report[1] = 0.0
    st.relevel_report[2] = 0.0
    if not ang > 0.0:
        return
    if ux == 0.0 and uy == 0.0:
        ux = 1.0  # upside down exactly: any horizontal axis
    cxx, cyy, cxy = _tilt_consider_terms(st, tilt_consider_var(p))
    pu = ux * ux * (st.P[0, 0] + cxx) + 2.0 * ux * uy * (st.P[0, 1] + cxy)
    pu += uy * uy * (st.P[1, 1] + cyy)
    add = ang * ang - pu
    if add > 0.0:
        st.relevel_report[0] = add * ux * ux
        st.relevel_report[1] = add * uy * uy
        st.relevel_report[2] = add * ux * uy


@kernel
def _tilt_disagreement(st, blk, cache, p, T, steady, f0, f1, f2):
    """The consistency test proper. Returns (raised, ux, uy, ang): True if it raised the tilt
    covariance, and the significant disagreement seen (a steady block's, else the quiet
    low-pass's): its horizontal world axis and angle, rad (ang = 0: none).

    T: the block's duration, s; steady, f: `_steady_gravity`'s. The gravity information reaches
    the tilt through linearised velocity/position priors, whose pull vanishes (upside down:
    reverses) for large errors, so an estimate far off can stay there with a small covariance.
    Two tests, each against the filter's tilt variance plus its reference's noise
    (Mahalanobis², 2 dof), beyond relevel_gate and relevel_min_angle_rad: while the sensor is
    quiet (below the rest thresholds), the low-passed accelerometer's vertical (a disagreement
    that the low-pass's lag behind a turn could explain does not count); in a steady block, the
    block's mean specific force, which needs no settling. While either disagrees, relevel_disagree_s
    accrues (`_relevel` resets the tilt once it and the quiet have lasted relevel_time_s). Once
    it has lasted relevel_inflate_time_s, and the steady blocks' disagreement read as a linear
    acceleration has changed the speed by more than relevel_speed_change_m_s (st.relevel_dv, m/s:
    before that, a motion explains it), and a steady block disagrees, the tilt variance about
    the horizontal axis of that block's disagreement is raised to the angle² (covariance matching
    on the one innovation), so that the reported 1σ covers the error as soon as it is evident;
    the caller restarts the velocity/position states (integrated with the wrong tilt). While the
    disagreement lasts, the block test is against the noise alone: the raised variance answers
    the disagreement, it is no evidence against it.
    """
    ptilt = 0.5 * (st.P[0, 0] + st.P[1, 1])
    quiet_dis = False
    qang = 0.0
    qx = 0.0
    qy = 0.0
    if st.rest_quiet_s > 0.0:
        ok, v0, v1, qang, lag, var = _lp_vertical(st, cache, p)
        var += ptilt
        quiet_dis = (
            ok
            and qang > p[P_RELEVEL_MIN_ANGLE]
            and qang * qang > p[P_RELEVEL_GATE] * var
            and lag < 0.5 * qang
        )
        hq = math.sqrt(v0 * v0 + v1 * v1)
        if hq > 0.0:
            qx = v1 / hq  # v × e_z, as `_level_onto`
            qy = -v0 / hq
    ang = 0.0
    var = 0.0
    ux = 0.0
    uy = 0.0
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    nw = 0.0
    if steady:
        r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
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
        var = max(p[P_ACC_NOISE] ** 2 / T, st.acc_noise_var / (3.0 * blk.acc_count)) / (nw * nw)
        if st.relevel_disagree_s <= 0.0:
            var += ptilt
    block_dis = steady and ang > p[P_RELEVEL_MIN_ANGLE] and ang * ang > p[P_RELEVEL_GATE] * var
    if block_dis or quiet_dis:
        st.relevel_disagree_s += T
    else:
        st.relevel_disagree_s = 0.0
        for k in range(3):
            st.relevel_dv[k] = 0.0
        return False, 0.0, 0.0, 0.0
    if not block_dis:
        return False, qx, qy, qang
    # Read as motion (the estimate right), the disagreement is the world acceleration
    # w − |w| e_z (its direction only: an accelerometer scale error is no motion). A steady
    # block hardly turns, so it holds no centripetal part to speak of (under 2 °/s × 2 m/s =
    # 0.07 m/s², 0.4°): only a linear acceleration explains it, and that changes the speed by
    # its integral. The disagreement is evidence against the tilt only once that speed change is
    # beyond what the carrier makes (relevel_speed_change_m_s): a quiet sensor off by θ gets
    # there after relevel_speed_change_m_s / (2 g sin θ/2) s, a robot's speed ramp never.
    st.relevel_dv[0] += w0 * T
    st.relevel_dv[1] += w1 * T
    st.relevel_dv[2] += (w2 - nw) * T
    dv2 = st.relevel_dv[0] ** 2 + st.relevel_dv[1] ** 2 + st.relevel_dv[2] ** 2
    if not dv2 > p[P_RELEVEL_SPEED] ** 2:
        return False, ux, uy, ang
    if st.relevel_disagree_s < p[P_RELEVEL_INFLATE_T]:
        return False, ux, uy, ang
    pu = ux * ux * st.P[0, 0] + 2.0 * ux * uy * st.P[0, 1] + uy * uy * st.P[1, 1]
    add = ang * ang - pu
    if not add > 0.0:
        return False, ux, uy, ang
    st.P[0, 0] += add * ux * ux
    st.P[0, 1] += add * ux * uy
    st.P[1, 0] += add * ux * uy
    st.P[1, 1] += add * uy * uy
    return True, ux, uy, ang


@kernel
def _lp_vertical(st, cache, p):
    """The low-passed accelerometer's vertical (body frame, less its bias estimate) seen in the
    world frame through the estimate: (ok, v0, v1, angle from +z rad, lag rad, var rad²). lag: how
    far the low-pass may trail a turn (rate less the bias estimate × τ); var: the low-pass's noise
    per axis over g²."""
    a0 = st.rest_acc_lowpass[0] - st.acc_bias[0]
    a1 = st.rest_acc_lowpass[1] - st.acc_bias[1]
    a2 = st.rest_acc_lowpass[2] - st.acc_bias[2]
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    if not na > 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    v0 = (r[0] * a0 + r[1] * a1 + r[2] * a2) / na
    v1 = (r[3] * a0 + r[4] * a1 + r[5] * a2) / na
    v2 = (r[6] * a0 + r[7] * a1 + r[8] * a2) / na
    ang = math.acos(max(-1.0, min(1.0, v2)))
    al = cache.rest_alpha
    var = max(
        p[P_ACC_NOISE] ** 2 / (2.0 * p[P_REST_TAU]), st.acc_noise_var / 3.0 * al / (2.0 - al)
    ) / (na * na)
    # a turning sensor's low-pass lags its vertical by about rate × τ (the rate less the bias
    # estimate, which may be off by up to the bound before the first rest: a large error still
    # counts)
    w0 = st.rest_gyr_lowpass[0] - st.gyro_bias[0]
    w1 = st.rest_gyr_lowpass[1] - st.gyro_bias[1]
    w2 = st.rest_gyr_lowpass[2] - st.gyro_bias[2]
    lag = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * p[P_REST_TAU]
    return True, v0, v1, ang, lag, var


@kernel
def _relevel(st, cache, p, T, nx):
    """Recovery from a large error: reset the tilt to a quiet accelerometer's vertical.

    T: the block's duration, s. Once the sensor has been quiet (below the rest thresholds) for
    relevel_time_s (about the low-pass's settling) and the tilt has disagreed with the
    accelerometer as long (`_tilt_consistency`), the attitude is rotated about a horizontal axis
    onto the low-passed accelerometer's vertical (heading kept), the attitude covariance
    re-opened to the initial prior, and the velocity/position states (integrated with the wrong
    tilt) restarted. Returns True if it re-levelled.
    """
    if st.relevel_disagree_s < p[P_RELEVEL_T] or st.rest_quiet_s < p[P_RELEVEL_T]:
        # not quiet that long (full rest, rest_min_time_s, is not waited for), or no disagreement
        return False
    ok, v0, v1, ang, lag, _ = _lp_vertical(st, cache, p)
    if not (ok and ang > p[P_RELEVEL_MIN_ANGLE] and lag < 0.5 * ang):
        return False
    _level_onto(st, p, v0, v1, ang)
    return True


@kernel
def _level_onto(st, p, v0, v1, ang):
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
    q = qmul(
        math.cos(0.5 * ang), ux * sh, uy * sh, 0.0, st.quat[0], st.quat[1], st.quat[2], st.quat[3]
    )
    q = qnormalize(q[0], q[1], q[2], q[3])
    for k in range(4):
        st.quat[k] = q[k]
    hv = st.P[2, 2]
    for k in range(3):
        for j in range(NX):
            st.P[k, j] = 0.0
            st.P[j, k] = 0.0
    _restart_horizontal(st, p)
    tv = p[P_INIT_TILT_STD] ** 2
    st.P[0, 0] = tv
    st.P[1, 1] = tv
    # the heading was integrated through the wrong attitude too, but a turn about a horizontal
    # axis by ang moves it by far less than ang: re-opening it to init_heading_std_rad made the
    # next magnetometer blocks re-take it through the just-reset tilt (the ground robot, issue 13)
    st.P[2, 2] = min(max(hv, ang * ang), p[P_HEADING_VAR_MAX])
    st.velocity_prior_factor = 0.0
    st.position_prior_factor = 0.0
    st.relevel_disagree_s = 0.0
    for k in range(3):
        st.relevel_dv[k] = 0.0
        st.relevel_report[k] = 0.0  # the tilt is on the accelerometer's vertical now
    st.relevels += 1


@kernel
def _store_std(st, p):
    """1σ of the local error δθ = R^T φ: sqrt(diag(R^T (P_φφ + C) R)), C = the unmodelled
    accelerometer bias's tilt variance on world x, y (`tilt_consider_var`), an observed tilt
    disagreement's cover (st.relevel_report) and, once the heading came from the magnetometer,
    its constant heading error on world z."""
    r = qrotmat(st.quat[0], st.quat[1], st.quat[2], st.quat[3])
    c = tilt_consider_var(p)
    cxx, cyy, cxy = st.tilt_consider[0], st.tilt_consider[1], st.tilt_consider[2]
    moving = cxx != 0.0 or cyy != 0.0  # else a state saved before the term: the constant one
    ch = heading_consider_var(p) * st.heading_from_mag
    for i in range(3):
        if moving:
            acc = cxx * r[i] * r[i] + cyy * r[3 + i] * r[3 + i] + 2.0 * cxy * r[i] * r[3 + i]
            acc += ch * r[6 + i] * r[6 + i]
        else:
            acc = c * (r[i] * r[i] + r[3 + i] * r[3 + i]) + ch * r[6 + i] * r[6 + i]
        # an observed disagreement's cover (`_report_disagreement`)
        acc += st.relevel_report[0] * r[i] * r[i] + st.relevel_report[1] * r[3 + i] * r[3 + i]
        acc += 2.0 * st.relevel_report[2] * r[i] * r[3 + i]
        for j in range(3):
            rji = r[3 * j + i]
            for k in range(3):
                acc += rji * r[3 * k + i] * st.P[j, k]
        st.attitude_std[i] = math.sqrt(max(acc, 0.0))


@kernel(inline="always")
def _tilt_consider_terms(st, c):
    """The unmodelled accelerometer bias's tilt variance on world x, y as (xx, yy, xy), rad²: the
    low-pass that follows the motion (st.tilt_consider), or, in a state saved before that term
    (all zero), the constant c (`tilt_consider_var`). `_store_std` reads the same two cases."""
    if st.tilt_consider[0] != 0.0 or st.tilt_consider[1] != 0.0:
        return st.tilt_consider[0], st.tilt_consider[1], st.tilt_consider[2]
    return c, c, 0.0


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
    1σ but not in P, once the heading came from the magnetometer (st.heading_from_mag)."""
    return p[P_MAG_HEADING_UNMODELLED] ** 2


@njit(cache=True, inline="always")
def _write_cov(out_cov, i, st, cv, ch):
    """out_cov[i] = the attitude error's covariance about the world's x, y, z (ENU) axes, rad²,
    packed (xx, yy, zz, xy, xz, yz): P_φφ (φ is world-aligned: q_true = Exp(φ) ⊗ q, so this is
    R Σ_δθ Rᵀ of the local error) plus the unmodelled accelerometer bias's tilt variance cv on x, y
    and, once the heading came from the magnetometer (st.heading_from_mag), its constant error ch on z,
    and an observed tilt disagreement's cover st.relevel_report (`_report_disagreement`)."""
    cxx, cyy, cxy = _tilt_consider_terms(st, cv)
    out_cov[i, 0] = st.P[0, 0] + cxx + st.relevel_report[0]
    out_cov[i, 1] = st.P[1, 1] + cyy + st.relevel_report[1]
    out_cov[i, 2] = st.P[2, 2] + ch * st.heading_from_mag
    out_cov[i, 3] = st.P[0, 1] + cxy + st.relevel_report[2]
    out_cov[i, 4] = st.P[0, 2]
    out_cov[i, 5] = st.P[1, 2]


@njit(cache=True, inline="always")
def _write_q(out_q, i, q0, q1, q2, q3, st, lead):
    """out_q[i] = q, predicted `lead` s past the timestamp with the last valid gyro sample less
    the bias (a sensor delay's compensation; the state itself is not moved)."""
    if lead != 0.0:
        e0, e1, e2, e3, _ = qexp(
            (st.last_good_gyr[0] - st.gyro_bias[0]) * lead,
            (st.last_good_gyr[1] - st.gyro_bias[1]) * lead,
            (st.last_good_gyr[2] - st.gyro_bias[2]) * lead,
        )
        q0, q1, q2, q3 = qmul(q0, q1, q2, q3, e0, e1, e2, e3)
    out_q[i, 0] = q0
    out_q[i, 1] = q1
    out_q[i, 2] = q2
    out_q[i, 3] = q3


# ---- the per-sample update

# the last block's flags that every sample until the next block carries
_STICKY = FLAG_MAG_REJECTED | FLAG_MAG_DISTURBED | FLAG_ACC_REJECTED | FLAG_BIAS_AT_BOUND

# The rest detector's parameters, read from p once per chunk and passed by value: an array
# argument of a compiled (not inlined) function is reference-counted around every call
# (NRT_incref/NRT_decref, atomic), which per sample cost more than the step itself; records,
# scalars and tuples are not.
RestParams = namedtuple(
    "RestParams", "tau noise_tau gyr_th2 acc_th2 noise_factor dir_th min_t bias_max"
)


@kernel
def rest_params(p):
    return RestParams(
        p[P_REST_TAU],
        p[P_REST_NOISE_TAU],
        p[P_REST_GYR_TH] ** 2,
        p[P_REST_ACC_TH] ** 2,
        p[P_REST_NOISE_FACTOR],
        p[P_REST_DIR_TH],
        p[P_REST_MIN_T],
        p[P_BIAS_MAX],
    )


@kernel(nogil=True)  # the replay's reader and writer threads run while it does
def run(p, f, t, gyr, acc, mag, has_mag, out, rec, rec_n, want_rec):
    """Process one chunk of samples, carrying the filter in f (a 1-element array of
    `_layout.FILTER_DTYPE`: its state, block sums, cache and scratch) in place.

    t (N,) s; gyr (N,3) rad/s; acc (N,3) m/s²; mag (N,3) any unit (ignored unless has_mag);
    out: the output arrays (quat (N,4), gyro bias (N,3) rad/s, 1σ (N,3) rad, world covariance
    (N,6) rad² (`_write_cov`), rest (N,) bool, flags (N,) uint8);
    If want_rec (the smoother), one record per block goes to rec (rows of rec_size(nx)); rec_n
    (int64, 3) holds the number written, a pending chain cut, and the first sample whose heading
    came from the magnetometer (min with what it holds). The causal path passes a dummy.
    The nominal attitude is carried in q0..q3 (and its matrix r) between the block updates.
    """
    st = f[0].state  # records: references into f, so writes land there
    blk = f[0].block
    cache = f[0].cache
    out_q, out_b, out_std, out_cov, out_rest, out_flags = out
    grange = p[P_GYR_RANGE]
    arange = p[P_ACC_RANGE]
    period = p[P_UPDATE_PERIOD]
    max_gap = p[P_MAX_GAP]
    rp = rest_params(p)
    lead = p[P_PREDICT_AHEAD]
    cv = tilt_consider_var(p)
    ch = heading_consider_var(p)
    x, h = f[0].work.x, f[0].work.h
    q0, q1, q2, q3 = st.quat[0], st.quat[1], st.quat[2], st.quat[3]
    r = qrotmat(q0, q1, q2, q3)
    for i in range(t.shape[0]):
        gx, gy, gz = gyr[i, 0], gyr[i, 1], gyr[i, 2]
        fx, fy, fz = acc[i, 0], acc[i, 1], acc[i, 2]
        mx, my, mz = (mag[i, 0], mag[i, 1], mag[i, 2]) if has_mag else (0.0, 0.0, 0.0)
        g_ok, a_ok, m_ok, flags = _check(
            st, grange, arange, gx, gy, gz, fx, fy, fz, has_mag, mx, my, mz
        )
        if not st.initialised:
            if a_ok:
                q0, q1, q2, q3 = _start(st, blk, p, t[i], fx, fy, fz, m_ok, mx, my, mz, i, rec_n)
                r = qrotmat(q0, q1, q2, q3)
            _before_start(
                st, p, out, i, q0, q1, q2, q3, a_ok, flags, rec, rec_n, want_rec, lead, cv, ch
            )
            continue
        if has_mag and m_ok and not st.heading_from_mag:
            q0, q1, q2, q3 = _heading_start(st, blk, p, q0, q1, q2, q3, mx, my, mz, i, rec_n)
            r = qrotmat(q0, q1, q2, q3)
        dt = _advance_time(st, t[i])
        dt_int = dt  # the time integrated: none across a gap
        if dt > max_gap:
            # the 1σ stored at the gap is about the current attitude (q0..q3), not st.quat's
            # (as of the last block end or chunk end): else it would depend on the chunking
            _store_q(st, q0, q1, q2, q3)
            _gap(st, p, dt, rec_n)
            flags |= FLAG_GAP
            dt_int = 0.0
        if dt_int > 0.0:
            if g_ok:
                q0, q1, q2, q3 = _integrate_gyro(st, blk, r, q0, q1, q2, q3, gx, gy, gz, dt_int)
                r = qrotmat(q0, q1, q2, q3)
            else:
                _hold_attitude(st, blk, p, r, dt_int, rec, rec_n, want_rec)
            _integrate_force(st, blk, r, fx, fy, fz, a_ok, dt_int)
        if g_ok and a_ok:
            _detect_rest(st, blk, cache, rp, gx, gy, gz, fx, fy, fz, dt, dt_int)
        if m_ok:
            _accumulate_mag(blk, r, mx, my, mz)
        if blk.time_s >= period:
            # the block's covariance work and corrections, on the state's q
            _store_q(st, q0, q1, q2, q3)
            _block_update(st, blk, cache, p, x, h, rec, rec_n, want_rec, i)
            q0, q1, q2, q3 = st.quat[0], st.quat[1], st.quat[2], st.quat[3]
            r = qrotmat(q0, q1, q2, q3)
            flags |= st.last_flags
        else:
            flags |= st.last_flags & _STICKY
        _output(out_q, out_b, out_std, out_cov, i, st, q0, q1, q2, q3, lead, cv, ch)
        out_rest[i] = st.at_rest
        out_flags[i] = flags
    _store_q(st, q0, q1, q2, q3)


@kernel
def _before_start(st, p, out, i, q0, q1, q2, q3, a_ok, flags, rec, rec_n, want_rec, lead, cv, ch):
    """Sample i's outputs until the filter has started (a_ok: at this sample, q0..q3 from
    `_start`); a separate kernel, since it runs only for the first samples: compiled beside
    `run`, not with it."""
    out_q, out_b, out_std, out_cov, out_rest, out_flags = out
    if a_ok:
        if want_rec:
            _rec_start(st, p, rec, rec_n, i)
        _output(out_q, out_b, out_std, out_cov, i, st, q0, q1, q2, q3, lead, cv, ch)
    else:
        _output_none(out_q, out_b, out_std, out_cov, i, st)
    out_rest[i] = False
    out_flags[i] = flags


@kernel(inline="llvm")
def _check(st, grange, arange, gx, gy, gz, fx, fy, fz, has_mag, mx, my, mz):
    """Which of the sample's gyro, acc and mag readings are usable (finite, within range, not
    all zero): counts the skipped ones and holds the last good gyro. Returns (g_ok, a_ok, m_ok,
    flags). grange, arange: the gyro's and accelerometer's range (rad/s, m/s²)."""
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
    if has_mag:
        m_ok = (
            mx - mx == 0.0
            and my - my == 0.0
            and mz - mz == 0.0
            and (mx != 0.0 or my != 0.0 or mz != 0.0)
        )
        if not m_ok:
            st.skipped_mag += 1
            flags |= FLAG_SKIPPED
    if g_ok:
        # the output prediction's rate: held over skipped samples
        st.last_good_gyr[0] = gx
        st.last_good_gyr[1] = gy
        st.last_good_gyr[2] = gz
    else:
        st.skipped_gyr += 1
        flags |= FLAG_SKIPPED
    if not a_ok:
        st.skipped_acc += 1
        flags |= FLAG_SKIPPED
    return g_ok, a_ok, m_ok, flags


@kernel
def _start(st, blk, p, ti, fx, fy, fz, m_ok, mx, my, mz, i, rec_n):
    """The first usable accelerometer sample: the tilt from it, the heading from the
    magnetometer if it has a sample too (else zero), the initial covariance. Returns q."""
    qq = tilt_quat(fx, fy, fz)
    heading = False
    if m_ok:
        qq = _heading_from_mag(qq[0], qq[1], qq[2], qq[3], mx, my, mz)
        heading = True
    q0, q1, q2, q3 = qnormalize(qq[0], qq[1], qq[2], qq[3])
    st.initialised = True
    st.heading_from_mag = heading
    if heading:
        rec_n[2] = min(rec_n[2], i)
    st.time = ti
    _init_covariance(st, p, heading)
    st.velocity[0] = 0.0
    st.velocity[1] = 0.0
    st.position[0] = 0.0
    st.position[1] = 0.0
    _store_q(st, q0, q1, q2, q3)
    _reset_block(st, blk)
    _store_std(st, p)
    r = qrotmat(q0, q1, q2, q3)
    st.world_force[0] = r[0] * fx + r[1] * fy + r[2] * fz
    st.world_force[1] = r[3] * fx + r[4] * fy + r[5] * fz
    st.world_force[2] = r[6] * fx + r[7] * fy + r[8] * fz
    return q0, q1, q2, q3


@kernel(inline="always")
def _advance_time(st, ti):
    """dt since the last sample, s (0 for a repeated stamp); the state's time moves to ti."""
    dt = ti - st.time
    st.time = ti
    if not dt > 0.0:
        dt = 0.0
    return dt


@kernel(inline="llvm")
def _integrate_gyro(st, blk, r, q0, q1, q2, q3, gx, gy, gz, dt):
    """q ← q ⊗ Exp(ω dt), ω = (I + [m]×)(ω_meas − b) (m: the gyro's misalignment), with the
    block's ∫R dt and angles turned (∫R [ω]× dt is R_end − R_start: `_start_rw`). Returns q."""
    ux = gx - st.gyro_bias[0]
    uy = gy - st.gyro_bias[1]
    uz = gz - st.gyro_bias[2]
    m0 = st.gyro_misalign[0]
    m1 = st.gyro_misalign[1]
    m2 = st.gyro_misalign[2]
    wx = ux + m1 * uz - m2 * uy
    wy = uy + m2 * ux - m0 * uz
    wz = uz + m0 * uy - m1 * ux
    rx = wx * dt
    ry = wy * dt
    rz = wz * dt
    dq0, dq1, dq2, dq3, th = qexp(rx, ry, rz)
    # ∫ R dt over the step = R J_l(r) dt, J_l = (1 − b θ²) I + a [r]x + b r r^T
    ca, cb = jl_coeffs(th)
    c0 = (1.0 - cb * th * th) * dt
    ca *= dt
    cb *= dt
    for row in range(3):
        r0 = r[3 * row]
        r1 = r[3 * row + 1]
        r2 = r[3 * row + 2]
        # row of R [r]x is (row × r); row of R r r^T is (row·r) r^T
        dot = r0 * rx + r1 * ry + r2 * rz
        k0 = r1 * rz - r2 * ry
        k1 = r2 * rx - r0 * rz
        k2 = r0 * ry - r1 * rx
        blk.int_r[row, 0] += c0 * r0 + ca * k0 + cb * dot * rx
        blk.int_r[row, 1] += c0 * r1 + ca * k1 + cb * dot * ry
        blk.int_r[row, 2] += c0 * r2 + ca * k2 + cb * dot * rz
    q0, q1, q2, q3 = qmul(q0, q1, q2, q3, dq0, dq1, dq2, dq3)
    q0, q1, q2, q3 = qrenorm(q0, q1, q2, q3)
    blk.turned += th
    blk.turned_sq += (wx * wx + wy * wy + wz * wz) * dt
    return q0, q1, q2, q3


@kernel
def _hold_attitude(st, blk, p, r, dt, rec, rec_n, want_rec):
    """An unusable gyro sample: the rotation over this step is unknown, so it is treated like a
    short gap (orientation held, attitude variance widened)."""
    gv = (p[P_GAP_RATE_STD] * dt) ** 2
    for k in range(3):
        st.P[k, k] += gv
    if want_rec and rec_n[0] < rec.shape[0]:
        rec[rec_n[0], R_GINFL] += gv
    for a in range(3):
        for b in range(3):
            blk.int_r[a, b] += r[3 * a + b] * dt


@kernel(inline="llvm")
def _integrate_force(st, blk, r, fx, fy, fz, a_ok, dt):
    """The block's time and its ∫R f dt and ∬R f dt², the world specific force held over an
    unusable accelerometer sample."""
    blk.time_s += dt
    if a_ok:
        cx = fx - st.acc_bias[0]
        cy = fy - st.acc_bias[1]
        cz = fz - st.acc_bias[2]
        aw0 = r[0] * cx + r[1] * cy + r[2] * cz
        aw1 = r[3] * cx + r[4] * cy + r[5] * cz
        aw2 = r[6] * cx + r[7] * cy + r[8] * cz
        st.world_force[0] = aw0
        st.world_force[1] = aw1
        st.world_force[2] = aw2
        blk.acc_count += 1
    # block ∬ R f dt² with the specific force held over the step (as for ∫ R f dt)
    hd = 0.5 * dt * dt
    blk.int2_rf[0] += blk.int_rf[0] * dt + st.world_force[0] * hd
    blk.int2_rf[1] += blk.int_rf[1] * dt + st.world_force[1] * hd
    blk.int2_rf[2] += blk.int_rf[2] * dt + st.world_force[2] * hd
    blk.int_rf[0] += st.world_force[0] * dt
    blk.int_rf[1] += st.world_force[1] * dt
    blk.int_rf[2] += st.world_force[2] * dt


@kernel(inline="llvm")
def _detect_rest(st, blk, cache, rp, gx, gy, gz, fx, fy, fz, dt, dt_int):
    """Rest detection: deviations from 1st-order low-passes (exact for any dt), thresholds
    raised to the measured noise; at rest the gyro is summed for the block's bias update.
    dt_int, not dt, counts as time spent still: the time across a gap was not seen.
    rp: `RestParams`."""
    if not st.rest_lowpass_seeded:
        _set3(st.rest_gyr_lowpass, gx, gy, gz)
        _set3(st.rest_acc_lowpass, fx, fy, fz)
        _set3(st.prev_gyr, gx, gy, gz)
        _set3(st.prev_acc, fx, fy, fz)
        _set3(st.rest_acc_anchor, fx, fy, fz)
        st.rest_anchor_s = 0.0
        st.rest_lowpass_seeded = True
    if dt != cache.dt:
        cache.dt = dt
        cache.rest_alpha = 1.0 - math.exp(-dt / rp.tau)
        cache.noise_alpha = 1.0 - math.exp(-dt / rp.noise_tau)
    # white-noise variance from successive differences (var(x_k − x_{k−1}) = 2σ² for white
    # noise; smooth motion adds only its rate of change × dt, tiny at IMU rates)
    an = cache.noise_alpha
    d2 = (gx - st.prev_gyr[0]) ** 2 + (gy - st.prev_gyr[1]) ** 2 + (gz - st.prev_gyr[2]) ** 2
    st.gyr_noise_var += an * (0.5 * d2 - st.gyr_noise_var)
    d2 = (fx - st.prev_acc[0]) ** 2 + (fy - st.prev_acc[1]) ** 2 + (fz - st.prev_acc[2]) ** 2
    st.acc_noise_var += an * (0.5 * d2 - st.acc_noise_var)
    st.prev_gyr[0] = gx
    st.prev_gyr[1] = gy
    st.prev_gyr[2] = gz
    st.prev_acc[0] = fx
    st.prev_acc[1] = fy
    st.prev_acc[2] = fz
    kn = rp.noise_factor
    thg = max(rp.gyr_th2, kn * st.gyr_noise_var)
    tha = max(rp.acc_th2, kn * st.acc_noise_var)
    al = cache.rest_alpha
    l0 = st.rest_gyr_lowpass[0] + al * (gx - st.rest_gyr_lowpass[0])
    l1 = st.rest_gyr_lowpass[1] + al * (gy - st.rest_gyr_lowpass[1])
    l2 = st.rest_gyr_lowpass[2] + al * (gz - st.rest_gyr_lowpass[2])
    st.rest_gyr_lowpass[0] = l0
    st.rest_gyr_lowpass[1] = l1
    st.rest_gyr_lowpass[2] = l2
    dg = (gx - l0) ** 2 + (gy - l1) ** 2 + (gz - l2) ** 2
    m0 = st.rest_acc_lowpass[0] + al * (fx - st.rest_acc_lowpass[0])
    m1 = st.rest_acc_lowpass[1] + al * (fy - st.rest_acc_lowpass[1])
    m2 = st.rest_acc_lowpass[2] + al * (fz - st.rest_acc_lowpass[2])
    st.rest_acc_lowpass[0] = m0
    st.rest_acc_lowpass[1] = m1
    st.rest_acc_lowpass[2] = m2
    da = (fx - m0) ** 2 + (fy - m1) ** 2 + (fz - m2) ** 2
    quiet = dg < thg and da < tha
    if not quiet:
        st.rest_quiet_s = 0.0
        st.at_rest = False
        st.rest_anchor_s = 0.0
    else:
        # dt_int, not dt: the time across a gap was not seen to be still
        st.rest_quiet_s += dt_int
        # still also means the accelerometer's direction holds (a slow turn about a
        # horizontal axis is quiet but not still): against an anchor, within a threshold
        # raised to what the low-pass's noise explains (its variance ≈ σ² α/(2 − α))
        dd = (
            (m0 - st.rest_acc_anchor[0]) ** 2
            + (m1 - st.rest_acc_anchor[1]) ** 2
            + (m2 - st.rest_acc_anchor[2]) ** 2
        )
        thd = (rp.dir_th * math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)) ** 2
        thd = max(thd, kn * st.acc_noise_var * al / (2.0 - al))
        if st.rest_anchor_s == 0.0 or dd > thd:
            st.rest_acc_anchor[0] = m0
            st.rest_acc_anchor[1] = m1
            st.rest_acc_anchor[2] = m2
            st.rest_anchor_s = 1e-9  # anchored now
            st.at_rest = False
        else:
            st.rest_anchor_s += dt_int
        still = st.rest_quiet_s >= rp.min_t and st.rest_anchor_s >= rp.min_t
        bmax = rp.bias_max
        if abs(l0) > bmax or abs(l1) > bmax or abs(l2) > bmax:
            # still, but reading a rate beyond the bias bound: not used as rest
            st.at_rest = False
            if still:
                blk.quiet_beyond_bound = True
        elif still:
            st.at_rest = True
    if st.at_rest:
        blk.rest_gyr_sum[0] += gx
        blk.rest_gyr_sum[1] += gy
        blk.rest_gyr_sum[2] += gz
        blk.rest_gyr_count += 1
        blk.rest_gyr_s += dt_int


@kernel(inline="llvm")
def _accumulate_mag(blk, r, mx, my, mz):
    """The magnetometer sample in the world frame, summed for the block's heading update."""
    blk.mag_sum[0] += r[0] * mx + r[1] * my + r[2] * mz
    blk.mag_sum[1] += r[3] * mx + r[4] * my + r[5] * mz
    blk.mag_sum[2] += r[6] * mx + r[7] * my + r[8] * mz
    blk.mag_count += 1


@kernel(inline="always")
def _set3(v, a, b, c):
    v[0] = a
    v[1] = b
    v[2] = c


@kernel(inline="always")
def _store_q(st, q0, q1, q2, q3):
    st.quat[0] = q0
    st.quat[1] = q1
    st.quat[2] = q2
    st.quat[3] = q3


@kernel(inline="llvm")
def _output(out_q, out_b, out_std, out_cov, i, st, q0, q1, q2, q3, lead, cv, ch):
    """Sample i's outputs: q predicted `lead` s ahead, the bias, 1σ and covariance."""
    _write_q(out_q, i, q0, q1, q2, q3, st, lead)
    for k in range(3):
        out_b[i, k] = st.gyro_bias[k]
        out_std[i, k] = st.attitude_std[k]
    _write_cov(out_cov, i, st, cv, ch)


@kernel(inline="llvm")
def _output_none(out_q, out_b, out_std, out_cov, i, st):
    """Sample i's outputs before the start: no orientation yet (NaN), the bias."""
    for k in range(4):
        out_q[i, k] = np.nan
    for k in range(3):
        out_b[i, k] = st.gyro_bias[k]
        out_std[i, k] = np.nan
    for k in range(6):
        out_cov[i, k] = np.nan


@kernel
def _rec_start(st, p, rec, rec_n, i):
    """Smoother record 0: the initial prior (no transition before it)."""
    if rec_n[0] >= rec.shape[0]:
        return
    nxu = nx_used(p)
    row = rec[rec_n[0]]
    for k in range(rec.shape[1]):
        row[k] = 0.0
    row[R_IDX] = i
    row[R_BREAK] = 1.0
    _store_packed(st, row, R_DX + nxu, nxu)
    rec_n[0] += 1
    rec_n[1] = 0
    if rec_n[0] < rec.shape[0]:
        rec[rec_n[0], R_GINFL] = 0.0


@kernel
def _heading_start(st, blk, p, q0, q1, q2, q3, mx, my, mz, i, rec_n):
    """The first magnetometer sample after a 6D start: take the heading from it. Returns q."""
    q = _heading_from_mag(q0, q1, q2, q3, mx, my, mz)
    # the jump is no turn of the gyro's: the block's R_end − R_start keeps only what it turned
    ra = qrotmat(q0, q1, q2, q3)
    rb = qrotmat(q[0], q[1], q[2], q[3])
    for a in range(3):
        for b in range(3):
            blk.int_rw[a, b] += ra[3 * a + b] - rb[3 * a + b]
    st.heading_from_mag = True
    rec_n[2] = min(rec_n[2], i)
    st.P[2, 2] = p[P_INIT_HEADING_STD] ** 2
    rec_n[1] = 1  # the nominal heading jumped: the smoother does not smooth across it
    return q


@kernel
def _gap(st, p, dt, rec_n):
    """A gap of dt s (> max_gap_s): nothing is known about the motion in it, so widen the
    attitude's covariance, restart velocity, position and the rest detector."""
    gv = min((p[P_GAP_RATE_STD] * dt) ** 2, 4.0)
    for k in range(3):
        st.P[k, k] += gv
    _restart_horizontal(st, p)
    st.rest_quiet_s = 0.0
    st.at_rest = False
    st.rest_lowpass_seeded = False  # the low-passes restart from this sample: a gap is not rest
    st.gaps += 1
    rec_n[1] = 1  # velocity and position were reset: the smoother does not smooth across
    _store_std(st, p)
