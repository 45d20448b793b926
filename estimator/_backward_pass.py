"""Compiled Rauch-Tung-Striebel backward pass over the forward filter's per-block records.

The forward kernel (`_kernel.run` with records on) stores per correction block: P⁺ (after the block),
the injected error mean dx and the block integrals that define the transitions; P_a (after
propagation, before the block's updates) is recomputed from P⁺ of the block before with the same
process noise (`_kernel.process_noise`), so it costs no memory. Within a block the error state evolves as

    P⁺_{k}  --F1, Q-->  P_a  --(velocity/position prior updates)-->  --F23 (no noise)-->
            --(rest, magnetometer updates)-->  P⁺_{k+1}  (then dx_{k+1} is injected)

with F1 = I − (∫R dt) on (φ rows, δb columns) and − (∫R [ω]× dt) on (φ rows, δm columns) and F23 the kinematic velocity/position transition. An
update does not change the smoothed estimate of the state it acts on, so the backward step over a
block is: x_c = e_{k+1} + dx_{k+1} (smoothed error relative to the forward nominal before injection),
x_a = F23⁻¹ x_c, e_k = C x_a with C = P⁺_k F1ᵀ P_a⁻¹, and P^s_k = P⁺_k + C (F23⁻¹ P^s_{k+1} F23⁻ᵀ − P_a) Cᵀ.
Inside a block the smoothed correction is interpolated linearly in time between the block ends
(the Brownian-bridge mean of a random walk), and applied as q ← Exp(φ) ⊗ q (φ world-aligned).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit_cache import kernel
from ._kernel import heading_consider_var, process_noise, tilt_consider_var
from ._layout import (
    P_TILT_CONS_T,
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
from ._scalar import qexp, qmul, qnormalize, qrotmat


@kernel
def _unpack(row, off, nx, out):
    k = off
    for i in range(nx):
        for j in range(i, nx):
            v = row[k]
            out[i, j] = v
            out[j, i] = v
            k += 1


@kernel
def _finv(row, nx, F):
    """F23⁻¹ = (I − G2)(I − G3) = I − G2 − G3 + G2 G3 (G2: position rows, G3: velocity rows)."""
    for i in range(nx):
        for j in range(nx):
            F[i, j] = 0.0
        F[i, i] = 1.0
    T = row[R_T]
    ax = row[R_A]
    ay = row[R_A + 1]
    az = row[R_A + 2]
    bx = row[R_A2]
    by = row[R_A2 + 1]
    bz = row[R_A2 + 2]
    # velocity rows: −G3, G3 = [−[A]x rows x, y ; −(∫R dt) on the acc bias]
    F[X_V, 1] = -az
    F[X_V, 2] = ay
    F[X_V + 1, 0] = az
    F[X_V + 1, 2] = -ax
    # position rows: −G2 + T G3 (G2 G3 = T × the velocity rows of G3)
    F[X_P, 1] = -bz + T * az
    F[X_P, 2] = by - T * ay
    F[X_P + 1, 0] = bz - T * az
    F[X_P + 1, 2] = -bx + T * ax
    F[X_P, X_V] = -T
    F[X_P + 1, X_V + 1] = -T
    if nx > X_BA:
        for k in range(3):
            s0 = row[R_SI + k]
            s1 = row[R_SI + 3 + k]
            F[X_V, X_BA + k] = s0
            F[X_V + 1, X_BA + k] = s1
            F[X_P, X_BA + k] = 0.5 * T * s0 - T * s0
            F[X_P + 1, X_BA + k] = 0.5 * T * s1 - T * s1


@kernel
def _propagated(p, row, Pp, nx, F, tmp, out):
    """P_a = F1 (P⁺ + attitude inflation of unusable gyro samples) F1ᵀ + Q: what the forward
    pass's _propagate computed at the start of this record's block (F, tmp: scratch)."""
    for i in range(nx):
        for j in range(nx):
            F[i, j] = 0.0
            tmp[i, j] = Pp[i, j]
        F[i, i] = 1.0
    g = row[R_GINFL]
    for k in range(3):
        tmp[k, k] += g
        for j in range(3):
            F[k, X_B + j] = -row[R_SI + 3 * k + j]
            if nx > X_M:
                F[k, X_M + j] = -row[R_SW + 3 * k + j]
    # out = F tmp, then F out Fᵀ's second half, via tmp
    for i in range(nx):
        for j in range(nx):
            a = 0.0
            for k in range(nx):
                a += F[i, k] * tmp[k, j]
            out[i, j] = a
    for i in range(nx):
        for j in range(nx):
            tmp[i, j] = out[i, j]
    for i in range(nx):
        for j in range(i, nx):
            a = 0.0
            for k in range(nx):
                a += tmp[i, k] * F[j, k]
            out[i, j] = a
            out[j, i] = a
    qphi, qb, qv, qp, qa = process_noise(p, row[R_T], row[R_ROT], row[R_ROT2])
    for k in range(3):
        out[k, k] += qphi
        out[X_B + k, X_B + k] += qb
    out[X_V, X_V] += qv
    out[X_V + 1, X_V + 1] += qv
    out[X_P, X_P] += qp
    out[X_P + 1, X_P + 1] += qp
    if nx > X_BA:
        for k in range(3):
            out[X_BA + k, X_BA + k] += qa


@kernel
def _sandwich(A, P, nx, tmp, out):
    """out = A P Aᵀ."""
    for i in range(nx):
        for j in range(nx):
            a = 0.0
            for k in range(nx):
                a += A[i, k] * P[k, j]
            tmp[i, j] = a
    for i in range(nx):
        for j in range(i, nx):
            a = 0.0
            for k in range(nx):
                a += tmp[i, k] * A[j, k]
            out[i, j] = a
            out[j, i] = a


@kernel
def _cholesky(A, nx, L):
    """Lower Cholesky factor of A; a pivot that vanishes (an unobservable, zero-variance direction)
    leaves a zero column, which the solve treats as "no information" (pseudo-inverse)."""
    for j in range(nx):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if d > 1e-18 * max(A[j, j], 1e-300):
            ljj = math.sqrt(d)
            L[j, j] = ljj
            for i in range(j + 1, nx):
                a = A[i, j]
                for k in range(j):
                    a -= L[i, k] * L[j, k]
                L[i, j] = a / ljj
        else:
            L[j, j] = 0.0
            for i in range(j + 1, nx):
                L[i, j] = 0.0
        for i in range(j):
            L[i, j] = 0.0


@kernel
def _solve(L, nx, v):
    """v ← A⁻¹ v in place, A = L Lᵀ (zero pivots skipped)."""
    for i in range(nx):
        if L[i, i] == 0.0:
            v[i] = 0.0
            continue
        a = v[i]
        for k in range(i):
            a -= L[i, k] * v[k]
        v[i] = a / L[i, i]
    for i in range(nx - 1, -1, -1):
        if L[i, i] == 0.0:
            v[i] = 0.0
            continue
        a = v[i]
        for k in range(i + 1, nx):
            a -= L[k, i] * v[k]
        v[i] = a / L[i, i]


@kernel
def _local_std(q, i, P, out, tc, ch):
    """out = sqrt(diag(Rᵀ (P_φφ + C) R)) with R = R(q[i]), C = the tilt consider covariance tc[i]
    (world xx, yy, xy: `tilt_consider_two_sided`) and ch on z (where the heading came from the
    magnetometer, heading_consider_var)."""
    r = qrotmat(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
    cxx = tc[i, 0]
    cyy = tc[i, 1]
    cxy = tc[i, 2]
    for c in range(3):
        r0 = r[c]
        r1 = r[3 + c]
        r2 = r[6 + c]
        v = (
            cxx * r0 * r0
            + cyy * r1 * r1
            + 2.0 * cxy * r0 * r1
            + ch * r2 * r2
            + (
                r0 * (P[0, 0] * r0 + P[0, 1] * r1 + P[0, 2] * r2)
                + r1 * (P[1, 0] * r0 + P[1, 1] * r1 + P[1, 2] * r2)
                + r2 * (P[2, 0] * r0 + P[2, 1] * r1 + P[2, 2] * r2)
            )
        )
        out[c] = math.sqrt(max(v, 0.0))


@kernel
def _world_cov(P, cov, i, tc, ch):
    """cov[i] = P_φφ + C, packed (xx, yy, zz, xy, xz, yz): the attitude error's covariance about
    the world's axes, rad² (as the kernel's `_write_cov`; C: tc[i] on x, y and ch on z)."""
    cov[i, 0] = P[0, 0] + tc[i, 0]
    cov[i, 1] = P[1, 1] + tc[i, 1]
    cov[i, 2] = P[2, 2] + ch
    cov[i, 3] = 0.5 * (P[0, 1] + P[1, 0]) + tc[i, 2]
    cov[i, 4] = 0.5 * (P[0, 2] + P[2, 0])
    cov[i, 5] = 0.5 * (P[1, 2] + P[2, 1])


@kernel
def _apply(q, b, i, p0, p1, p2, b0, b1, b2):
    dq = qexp(p0, p1, p2)
    w, x, y, z = qmul(dq[0], dq[1], dq[2], dq[3], q[i, 0], q[i, 1], q[i, 2], q[i, 3])
    w, x, y, z = qnormalize(w, x, y, z)
    q[i, 0] = w
    q[i, 1] = x
    q[i, 2] = y
    q[i, 3] = z
    b[i, 0] += b0
    b[i, 1] += b1
    b[i, 2] += b2


@kernel
def tilt_consider_two_sided(p, t, q):
    """(N, 3) rad²: the unmodelled accelerometer bias's tilt covariance (world xx, yy, xy) for the
    smoother, σ²/g² M Mᵀ with M the world x, y rows of R(q) low-passed over tilt_consider_time_s
    both ways (the mean of a forward and a backward exponential low-pass: a two-sided kernel, as
    the smoothed tilt averages the bias over past and future). t (N,) s; q (N, 4), NaN before
    the start (skipped)."""
    n = t.shape[0]
    out = np.zeros((n, 3))
    c = tilt_consider_var(p)
    tau = p[P_TILT_CONS_T]
    m = np.zeros((n, 6))
    for way in range(2):
        seeded = False
        prev_t = 0.0
        acc = np.zeros(6)
        for k in range(n):
            i = k if way == 0 else n - 1 - k
            if not (q[i, 0] == q[i, 0]):
                continue
            r = qrotmat(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
            if not seeded:
                for j in range(6):
                    acc[j] = r[j]
                seeded = True
            else:
                al = 1.0 - math.exp(-abs(t[i] - prev_t) / tau)
                for j in range(6):
                    acc[j] += al * (r[j] - acc[j])
            prev_t = t[i]
            for j in range(6):
                m[i, j] += 0.5 * acc[j]
    for i in range(n):
        out[i, 0] = c * (m[i, 0] ** 2 + m[i, 1] ** 2 + m[i, 2] ** 2)
        out[i, 1] = c * (m[i, 3] ** 2 + m[i, 4] ** 2 + m[i, 5] ** 2)
        out[i, 2] = c * (m[i, 0] * m[i, 3] + m[i, 1] * m[i, 4] + m[i, 2] * m[i, 5])
    return out


@kernel
def rts(p, rec, nrec, nx, t, q, b, std, cov, ih):
    """Smooth the forward estimate (q (N,4), b (N,3), std (N,3), cov (N,6) packed world covariance,
    overwritten) with nrec records; p is the filter's parameter vector; from sample ih on, the
    heading came from the magnetometer (its consider term applies)."""
    if nrec < 1:
        return
    # from the forward estimate: the smoothed one differs by a fraction of a degree, which moves
    # this attenuation by nothing that matters
    tc = tilt_consider_two_sided(p, t, q)
    chm = heading_consider_var(p)
    off_pp = R_DX + nx
    Ps = np.empty((nx, nx))
    Pn = np.empty((nx, nx))
    Pa = np.empty((nx, nx))
    Pp = np.empty((nx, nx))
    Psa = np.empty((nx, nx))
    F = np.empty((nx, nx))
    L = np.empty((nx, nx))
    C = np.empty((nx, nx))
    tmp = np.empty((nx, nx))
    e = np.zeros(nx)
    ep = np.zeros(nx)
    xc = np.zeros(nx)
    xa = np.zeros(nx)
    v = np.zeros(nx)
    sd = np.zeros(3)
    _unpack(rec[nrec - 1], off_pp, nx, Ps)
    for r in range(nrec - 1, 0, -1):
        row = rec[r]
        prev = rec[r - 1]
        i1 = int(row[R_IDX])
        i0 = int(prev[R_IDX])
        # the block's last sample carries the forward estimate after injection: correct it by e
        ch = chm if i1 >= ih else 0.0
        _local_std(q, i1, Ps, sd, tc, ch)
        for c in range(3):
            std[i1, c] = sd[c]
        _world_cov(Ps, cov, i1, tc, ch)
        _apply(q, b, i1, e[0], e[1], e[2], e[X_B], e[X_B + 1], e[X_B + 2])
        for k in range(nx):
            xc[k] = e[k] + row[R_DX + k]
        _unpack(prev, off_pp, nx, Pp)
        if row[R_BREAK] != 0.0:
            for k in range(nx):
                ep[k] = 0.0
            for i in range(nx):
                for j in range(nx):
                    Pn[i, j] = Pp[i, j]
        else:
            _finv(row, nx, F)
            for i in range(nx):
                a = 0.0
                for k in range(nx):
                    a += F[i, k] * xc[k]
                xa[i] = a
            _sandwich(F, Ps, nx, tmp, Psa)
            _propagated(p, row, Pp, nx, F, tmp, Pa)
            _cholesky(Pa, nx, L)
            # C = P⁺_k F1ᵀ P_a⁻¹; row i of C is P_a⁻¹ (row i of P⁺_k F1ᵀ)
            for i in range(nx):
                for j in range(nx):
                    v[j] = Pp[i, j]
                for a_ in range(3):
                    v[a_] -= (
                        Pp[i, X_B] * row[R_SI + 3 * a_]
                        + Pp[i, X_B + 1] * row[R_SI + 3 * a_ + 1]
                        + Pp[i, X_B + 2] * row[R_SI + 3 * a_ + 2]
                    )
                    if nx > X_M:
                        v[a_] -= (
                            Pp[i, X_M] * row[R_SW + 3 * a_]
                            + Pp[i, X_M + 1] * row[R_SW + 3 * a_ + 1]
                            + Pp[i, X_M + 2] * row[R_SW + 3 * a_ + 2]
                        )
                _solve(L, nx, v)
                for j in range(nx):
                    C[i, j] = v[j]
            # the gyro misalignment is not smoothed (a consider state here): the forward pass
            # learns it in quiet blocks only, and back through motion it would run as it does
            # forward (`_kernel._hold_misalignment`)
            for i in range(X_M, min(X_M + 3, nx)):
                for j in range(nx):
                    C[i, j] = 0.0
            for i in range(nx):
                a = 0.0
                for k in range(nx):
                    a += C[i, k] * xa[k]
                ep[i] = a
            for i in range(nx):
                for j in range(nx):
                    Psa[i, j] -= Pa[i, j]
            _sandwich(C, Psa, nx, tmp, Pn)
            for i in range(nx):
                for j in range(nx):
                    Pn[i, j] += Pp[i, j]
        # interior samples: linear interpolation of the correction between the block ends
        ch = chm if i0 >= ih else 0.0
        _local_std(q, i0, Pn, sd, tc, ch)
        t0 = t[i0]
        span = t[i1] - t0
        for i in range(i0 + 1, i1):
            u = (t[i] - t0) / span if span > 0.0 else 1.0
            w0 = 1.0 - u
            _apply(
                q,
                b,
                i,
                w0 * ep[0] + u * xc[0],
                w0 * ep[1] + u * xc[1],
                w0 * ep[2] + u * xc[2],
                w0 * ep[X_B] + u * xc[X_B],
                w0 * ep[X_B + 1] + u * xc[X_B + 1],
                w0 * ep[X_B + 2] + u * xc[X_B + 2],
            )
            for c in range(3):
                std[i, c] = sd[c]
            _world_cov(Pn, cov, i, tc, ch if i >= ih else 0.0)
        for k in range(nx):
            e[k] = ep[k]
        for i in range(nx):
            for j in range(nx):
                Ps[i, j] = Pn[i, j]
    i0 = int(rec[0, R_IDX])
    ch = chm if i0 >= ih else 0.0
    _local_std(q, i0, Ps, sd, tc, ch)
    for c in range(3):
        std[i0, c] = sd[c]
    _world_cov(Ps, cov, i0, tc, ch)
    _apply(q, b, i0, e[0], e[1], e[2], e[X_B], e[X_B + 1], e[X_B + 2])
