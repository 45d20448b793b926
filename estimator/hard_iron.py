"""Online hard-iron estimate: the magnetometer's constant body-frame offset, learned from the gyro.

Model (body frame, any magnetometer unit): m_b = f + h + noise, with f = Rᵀ m_w the field of the
world (Earth's, plus whatever is fixed in the room) seen in the body frame and h a constant
offset carried with the body (a magnet, a motor, a steel part near the sensor). Over the gyro's
rotation R_Δ (body k+1 to body k) f turns with the body, f_{k+1} = R_Δᵀ f_k, while h does not:
that is what separates them, independently of the orientation, the world field's direction and the
accelerometer. Once the body has turned about two axes all of h is observable; a robot that only
turns about its vertical sees h's horizontal components, which are the ones heading needs.

A 6-state linear Kalman filter on x = [f, h] runs once per block of `period_s`: per sample only
the relative rotation R_0k (body k to the block's first body frame) is integrated and Σ R_0k and
Σ R_0k m_k accumulated, since R_0k (m_k − h) = f_0 for every k of the block; the block mean
ȳ = f_0 + Ā h is one measurement with noise σ²/n (plus a floor for soft iron and scale errors).
Between blocks f ← R_Δᵀ f (exact) with a random walk for a changing world field, h with a much
slower one. A block whose innovation fails a χ² gate is skipped (a passing magnet or a steel beam
changes f in a way the rotation does not explain); after `reject_time_s` of such blocks f is
re-taken from the measurement, keeping h. The scale of every tolerance is the norm of the first
sample (the unit is the user's).

Until a magnet is declared the offset in use is the prior (the output is as without the
estimate). Declared needs, besides a converged estimate away from the prior, a size no
calibration residual has (`detect_norm_rel` of the field) and that the estimate explains why the
field's norm changes with orientation (`norm_ratio`: |m − h| constant where |m| is not); an
inhomogeneous world field moved through shifts the estimate by a few µT but passes neither.

`HardIronEstimator` is plain data around a compiled per-chunk kernel; `OrientationFilter` and
`smooth` feed it and subtract its estimate from the magnetometer before the filter sees it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from ._jit_cache import kernel
from ._scalar import qmul, qrotmat

# ---- state vector slots
_INIT = 0  # 1 once the first magnetometer sample set the scale
_T = 1  # s, time of the last sample
_G = 2  # 3: last valid gyro sample (held over skipped ones), rad/s
_Q = 5  # 4: relative rotation body-now -> block's first body frame, [w, x, y, z]
_A = 9  # 9: Σ R_0k over the block's valid magnetometer samples (row-major)
_B = 18  # 3: Σ R_0k m_k
_N = 21  # valid magnetometer samples in the block
_BT = 22  # s integrated in the block
_ACC = 23  # 3: Σ acc over the block (the vertical, for the convergence test)
_CLOSED = 26  # 1: the block was closed; the next sample propagates and opens a new one
_X = 27  # 6: [f, h]
_P = 33  # 36: covariance of [f, h]
_CONV = 69  # 1 once h is converged (horizontal 1σ below conv_fraction of the horizontal field)
_HREF = 70  # 3: the h the heading was last taken with
_REJ_T = 73  # s of consecutive gated blocks
_SCALE = 74  # norm of the first magnetometer sample (the unit's scale)
_NREJ = 75  # gated blocks so far
_NRESET = 76  # heading resets asked of the filter so far
_LASTOK = 77  # 1 if the last block passed the gate
_REF_N = 78  # low-passed |f| of accepted blocks since convergence (0: none yet)
_REF_D = 79  # low-passed angle of f below the horizontal (dip), rad
_FINE = 80  # 1 once the heading was taken afresh with a converged estimate (after a detection)
_QUIET_T = 81  # s since the last gated block
_RETAKE_T = 82  # s since f was last re-taken (large before the first)
_H0 = 83  # 3: the prior h (the seed, or 0)
_HOUT = 86  # 3: the offset in use (`_offset_in_use`)
# moments over the accepted blocks of u = mean |m_k|² and y = mean m_k (the block's raw samples),
# for the norm test (`_norm_ratio`): [Σw, Σw u, Σw u², Σw y (3), Σw y yᵀ (9), Σw u y (3)]; over the
# last ref_time_s, and over the whole log. mean |m_k − h|² = u − 2 hᵀy + |h|² is |f|² (+ noise) in
# every block for the right h however much the block turned; the rotated block mean ȳ = f_0 + A h
# is not (A = mean R_0k ≠ I: at 250 °/s its |ȳ − h| varied with orientation as much as a magnet
# makes |m| vary, and hid the magnet with 0.2 s blocks)
_MOM = 89  # 18: windowed (weights decay with ref_time_s)
_MOMC = 107  # 18: cumulative
_NMOM = 18
_STD = 125  # 3: the reported 1σ as of the last block (`_reported_std`; 0: not yet computed)
_TL = 128  # s: block time of the last sample taken into the sums (−1: none yet)
_PEND = 129  # 3: rotation vector (rad) integrated since q was last brought up to date
_MSUM = 132  # 4: Σ m_k (3) and Σ |m_k|² over the block's valid magnetometer samples (raw)
_NS = 136
_NS_V1 = 82  # a state saved before _RETAKE_T, _H0 and _HOUT: completed on load
_NS_V2 = 89  # a state saved before the moments, _STD and _TL: they start empty on load
_NS_V3 = 129  # a state saved before _PEND and _MSUM: nothing pending, the block's norm sums empty

_NW = 7  # 6×6 scratch planes for the per-block algebra (`_close_block`, `_propagate`)
# s: the sums take a sample at most this often (~100 Hz: BROAD's 286 Hz every 3rd, 400 Hz every
# 4th, 1 kHz every 10th): the block model R_0k (m_k − h) = f_0 holds for any subset, the block's
# noise is mostly the floor (floor_rel, not averaged), and the sums are the per-sample cost; the
# rotation is still integrated over every sample. On the hard-iron scenarios (8 seeds, 0.1 s
# blocks) every sample up to 200 Hz, ~150 Hz and ~100 Hz gave the same heading (1.92°, 1.87°,
# 1.87° mean of the rows)
_SUM_DT = 0.009  # 90% of 10 ms, so that 200 Hz with jitter takes every 2nd
_NEVER = 1e9  # s: the _RETAKE_T of a state that never re-took f

# ---- parameter vector slots
_P_PERIOD = 0
_P_NOISE = 1
_P_FLOOR = 2
_P_H0 = 3
_P_HRW = 4
_P_FRW = 5
_P_GATE = 6
_P_REJ_T = 7
_P_CONV = 8
_P_RESET = 9
_P_GAP = 10
_P_REF_T = 11
_P_REF_N = 12
_P_REF_D = 13
_P_DETECT = 14
_P_QUIET_T = 15
_P_SOFT = 16
_P_DET_NORM = 17
_P_NORM_RATIO = 18
_NP = 19


@dataclass(frozen=True)
class HardIronParams:
    """Tunables of `HardIronEstimator`. Fields ending in `_rel` are fractions of the norm of the
    first magnetometer sample (so any unit works).

    period_s: block length of the Kalman update, s.
    noise_rel: 1σ white noise of one magnetometer sample.
    floor_rel: 1σ per block that no averaging removes (soft iron, scale, misalignment).
    h_init_rel: prior 1σ of each component of h (without a calibration).
    h_walk_rel: random walk of h, per √s.
    f_walk_rel: random walk of the world field in the body frame, per √s (an inhomogeneous
        field moved through, and the gyro bias, rad/s × field).
    gate: χ² (3 degrees of freedom) bound on a block's innovation.
    reject_time_s: after this long of gated blocks the world field is re-taken (moved to another
        field), keeping h.
    conv_fraction: h counts as converged once its 1σ across the vertical (the part that moves
        heading) is below this fraction of the horizontal field (0.026: 1.5° of heading).
    reset_fraction: on detection (and later whenever h moved this far since), the filter is
        asked to take its heading afresh from the corrected field if h differs across the
        vertical from the h it used by more than this fraction of the horizontal field (0.15:
        8.5°; smaller changes pass the filter's own heading gate and are followed by it).
    max_gap_s: a longer gap between samples restarts the block and forgets f.
    detect_fraction: a magnet is declared (the estimate used instead of the prior, the heading
        taken afresh) once h's 1σ across the vertical is below this fraction of the horizontal
        field and h is reset_fraction away from the prior; until then the filter sees the field
        corrected by the prior only. Used from early on (0.1: ~6°), refined from then on.
    quiet_time_s: no heading reset within this long after a gated block (the field changed in
        a way the rotation does not explain: a disturbance may still be on).
    soft_rel: 1σ of the soft iron and scale error the model leaves out, per element. E f (E the
        soft iron, f the world field in the body) is the same whenever the body is back in the
        same orientation, so it does not average away over blocks: it biases h by up to this
        fraction of the field and enters the reported 1σ as a consider term (not P).
    detect_norm_rel: a magnet is declared only if the estimate is at least this far from the
        prior (|h − h₀|, relative to |f|): larger than what a sensor's own calibration residual
        and an indoor field's inhomogeneity make of it (a few µT, ≤ ~0.1 of the field), and half
        the smallest magnet it is meant for (0.3× the field).
    norm_ratio: ... and only if subtracting the estimate makes the field's squared norm over the
        accepted blocks of the last ref_time_s this much less variable than subtracting the
        prior (variance ratio): a body-fixed offset is what makes |m| change with orientation,
        and |m − h| is then constant; a field that changes with position does not collapse so.
        Offline the estimate is used only if the same holds over the whole log.
    ref_time_s, ref_norm_th, ref_dip_th_rad: the reset needs a block whose corrected field
        agrees in norm (relative) and dip with their low-pass (this time constant) over the
        accepted blocks since convergence: a world-fixed disturbance (which the estimate rightly
        takes as the field) must not become the filter's heading reference.
    """

    period_s: float = 0.1
    noise_rel: float = 0.01
    floor_rel: float = 0.01
    h_init_rel: float = 2.0
    h_walk_rel: float = 1e-4
    f_walk_rel: float = 0.01
    gate: float = 25.0
    reject_time_s: float = 1.0
    conv_fraction: float = 0.026
    reset_fraction: float = 0.25
    max_gap_s: float = 0.5
    ref_time_s: float = 20.0
    ref_norm_th: float = 0.08
    ref_dip_th_rad: float = 0.14
    detect_fraction: float = 0.1
    quiet_time_s: float = 4.0
    soft_rel: float = 0.02
    detect_norm_rel: float = 0.15
    norm_ratio: float = 0.25

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"hard-iron parameter {f.name} must be a finite number, got {v!r}")
            if v <= 0:
                raise ValueError(f"hard-iron parameter {f.name} must be > 0, got {v!r}")

    def vector(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=np.float64)


assert len(fields(HardIronParams)) == _NP


@dataclass
class HardIronEstimate:
    """Per-sample output: h (N, 3) the offset to subtract (`HardIronEstimator.h`) in the
    magnetometer's unit, its 1σ (N, 3) (`HardIronEstimator.std`: the estimate's, plus the soft
    iron's consider term and the distance of the offset in use from the estimate), and `reset`
    (N,) bool, the samples after which the filter should take its heading afresh."""

    h: np.ndarray
    std: np.ndarray
    reset: np.ndarray


class HardIronEstimator:
    """Causal body-frame hard-iron estimate from gyro (rad/s) and magnetometer (any unit).

    `seed` sets a prior (from `orient calibrate`'s magnetometer offset); `update` processes a
    chunk (chunks of any size give the same result); `state` / `load_state` save and restore.
    """

    def __init__(self, **params: float) -> None:
        self.params = HardIronParams(**params)
        self._p = self.params.vector()
        self._s = np.zeros(_NS)
        self._s[_Q] = 1.0
        self._s[_RETAKE_T] = _NEVER
        self._seed: tuple[np.ndarray, np.ndarray] | None = None

    def seed(self, h, std) -> None:
        """Prior h (3,) and its 1σ (3,) in the magnetometer's unit, before the first sample."""
        h = np.asarray(h, dtype=np.float64).reshape(-1)
        std = np.broadcast_to(np.asarray(std, dtype=np.float64), (3,)).copy()
        if h.shape != (3,) or not (np.all(np.isfinite(h)) and np.all(np.isfinite(std))):
            raise ValueError(
                f"hard-iron seed must be a finite (3,) offset and 1σ, got {h!r}, {std!r}"
            )
        if np.any(std <= 0):
            raise ValueError(f"hard-iron seed 1σ must be > 0, got {std!r}")
        if self._s[_INIT] > 0:
            raise ValueError("seed the hard-iron estimate before its first sample")
        self._seed = (h, std)

    def update(self, t, gyr, mag, acc) -> HardIronEstimate:
        """t (N,) s; gyr, mag, acc (N, 3) (already checked and calibrated). NaN samples are skipped."""
        n = t.shape[0]
        out = HardIronEstimate(np.empty((n, 3)), np.empty((n, 3)), np.zeros(n, dtype=bool))
        if self._seed is not None and not self._s[_INIT]:
            h, std = self._seed
            self._s[_X + 3 : _X + 6] = h
            self._s[_HREF : _HREF + 3] = h
            self._s[_H0 : _H0 + 3] = h
            self._s[_HOUT : _HOUT + 3] = h
            p = np.zeros((6, 6))
            p[3:, 3:] = np.diag(std**2)
            self._s[_P : _P + 36] = p.ravel()
            self._s[_INIT] = -1.0  # seeded, scale not yet set
        _run(self._p, self._s, t, gyr, mag, acc, out.h, out.std, out.reset)
        return out

    @property
    def h(self) -> np.ndarray:
        """(3,) the offset in use: the prior until the estimate converged away from it (by
        reset_fraction of the horizontal field: a magnet found), then the estimate along the
        directions the rotation made known and the prior along the others (NaN before the
        first magnetometer sample)."""
        return _offset_of(self._s)

    @property
    def std(self) -> np.ndarray:
        """(3,) the 1σ of `h`'s error as of the last block: the estimate's own (P), the soft
        iron's consider term (soft_rel × the field) and, while the prior is in use, its
        distance from the estimate."""
        return _std_of(self._p, self._s)

    @property
    def detected(self) -> bool:
        """True once a magnet was declared (the estimate is in use, not the prior)."""
        return bool(self._s[_NRESET] > 0)

    @property
    def prior(self) -> np.ndarray:
        """(3,) the prior offset (the seed, or 0)."""
        if self._seed is not None and not self._s[_INIT] > 0:
            return self._seed[0].copy()
        return self._s[_H0 : _H0 + 3].copy()

    @property
    def prior_nonzero(self) -> bool:
        """True if the prior offset (a seed) is not 0."""
        if self._seed is not None and np.any(self._seed[0]):
            return True
        return bool(np.any(self._s[_H0 : _H0 + 3]))

    @property
    def norm_ratio(self) -> float:
        """Var mean|m − h|² / Var mean|m − h₀|² over every accepted block so far (the mean over a
        block's samples m, h the estimate, h₀ the prior): how much of the field norm's spread the
        estimate explains over the whole log (1 with no spread yet)."""
        return float(_norm_ratio(self._s, _MOMC))

    @property
    def whole_log_offset(self) -> bool:
        """True if the final estimate may be subtracted from every sample of the log (offline):
        a magnet was declared, and the estimate collapses the field norm's spread over all of
        it (`norm_ratio` below the bound), i.e. the same offset held from start to end."""
        return self.detected and self.norm_ratio < self.params.norm_ratio

    @property
    def converged(self) -> bool:
        return bool(self._s[_CONV])

    @property
    def status(self) -> dict[str, Any]:
        """h, its 1σ (lists, the magnetometer's unit), converged, gated blocks and heading resets,
        all from one copy of the state (the daemon reads this from another thread than the one
        updating it: read field by field, h could be from before a block and the count after)."""
        s = self._s.copy()
        started = s[_INIT] > 0
        return {
            "h": [float(v) for v in _offset_of(s)] if started else None,
            "std": [float(v) for v in _std_of(self._p, s)] if started else None,
            "converged": bool(s[_CONV]),
            "gated_blocks": int(s[_NREJ]),
            "heading_resets": int(s[_NRESET]),
        }

    @property
    def state(self) -> dict[str, Any]:
        """Plain data (JSON-serialisable)."""
        out: dict[str, Any] = {"params": asdict(self.params), "vector": [float(v) for v in self._s]}
        if self._seed is not None:
            out["seed"] = [self._seed[0].tolist(), self._seed[1].tolist()]
        return out

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore a `state` dict; ValueError naming the field if it is not one."""
        if not isinstance(state, dict) or "vector" not in state or "params" not in state:
            raise ValueError("hard_iron state must be a dict with 'params' and 'vector'")
        if not isinstance(state["params"], dict):
            raise ValueError("hard_iron state['params'] must be a dict")
        try:
            params = HardIronParams(**state["params"])
        except TypeError as exc:
            raise ValueError(f"hard_iron state['params']: {exc}") from None
        try:
            vec = np.asarray(state["vector"], dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError("hard_iron state['vector'] must be a list of numbers") from None
        if vec.shape == (_NS_V1,):
            # no re-take on record; the prior was the seed (or 0); the offset in use as then
            seed0 = state.get("seed")
            h0 = np.zeros(3) if seed0 is None else np.asarray(seed0[0], dtype=np.float64)
            use = _X + 3 if vec[_NRESET] > 0 else _HREF
            vec = np.concatenate([vec, [_NEVER], h0, vec[use : use + 3]])
        if vec.shape == (_NS_V2,):
            vec = np.concatenate([vec, np.zeros(_NS_V3 - _NS_V2)])  # the norm test starts afresh
        if vec.shape == (_NS_V3,):
            vec = np.concatenate([vec, np.zeros(_NS - _NS_V3)])
        if vec.shape != (_NS,):
            raise ValueError(f"hard_iron state['vector'] must have length {_NS}, got {vec.shape}")
        if not np.all(np.isfinite(vec)):
            raise ValueError("hard_iron state['vector'] must be finite")
        p = vec[_P : _P + 36].reshape(6, 6)
        if np.abs(p - p.T).max() > 1e-9 * max(1.0, np.abs(p).max()):
            raise ValueError("hard_iron state covariance must be symmetric")
        if np.linalg.eigvalsh(p).min() < -1e-9 * max(1.0, np.abs(p).max()):
            raise ValueError("hard_iron state covariance must be positive semi-definite")
        seed = state.get("seed")
        self.params = params
        self._p = params.vector()
        self._s = vec.copy()
        self._seed = (
            None if seed is None else (np.asarray(seed[0], float), np.asarray(seed[1], float))
        )


def _offset_of(s: np.ndarray) -> np.ndarray:
    """`HardIronEstimator.h` of the state vector s."""
    if s[_INIT] <= 0:
        return np.full(3, np.nan)
    return s[_HOUT : _HOUT + 3].copy()


def _std_of(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """`HardIronEstimator.std` of the state vector s (parameters p)."""
    if s[_INIT] <= 0:
        return np.full(3, np.nan)
    if np.any(s[_STD : _STD + 3]):
        return s[_STD : _STD + 3].copy()  # as in the last sample's output
    out = np.empty(3)
    _reported_std(p, s, out)
    return out


def warm() -> None:
    """Load (or compile) the estimator's kernel for the argument types the filter calls it with."""
    t = np.array([0.0, 0.01])
    HardIronEstimator().update(t, np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 3)))


def kernel_is_cached() -> bool:
    """Whether numba's cache holds the estimator's kernel (`warm` then loads it in ~1 s; else it
    compiles it, ~17 CPU-s), without loading it."""
    from numba import typeof

    from .lanes import is_cached

    v, m = np.zeros(1), np.zeros((1, 3))
    args = (v, v, v, m, m, m, m, m, np.zeros(1, dtype=bool))
    return is_cached(_run, tuple(typeof(a) for a in args))


# ---- the compiled kernel


@kernel
def _qmat(q0, q1, q2, q3, r):
    """r (3, 3) ← R(q)."""
    r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2] = qrotmat(
        q0, q1, q2, q3
    )


@kernel(inline="llvm")
def _turn(q0, q1, q2, q3, ex, ey, ez):
    """q ⊗ Exp(e) for a rotation vector e (rad); cos(θ/2) and sin(θ/2)/θ by their series below
    0.1 rad, to θ⁴ (next terms < 1e-10; no renormalisation: q restarts at 1 every block).
    Not `_scalar.qexp`: its longer series and the angle it also returns cost ~3 ns a sample on
    BROAD here, 5 % of the estimator, for digits a 0.1 s block does not use."""
    e2 = ex * ex + ey * ey + ez * ez
    if e2 < 0.01:
        cc = 1.0 - e2 * (0.125 - e2 / 384.0)
        kk = 0.5 - e2 * (1.0 / 48.0 - e2 / 3840.0)
    else:
        ang = math.sqrt(e2)
        cc = math.cos(0.5 * ang)
        kk = math.sin(0.5 * ang) / ang
    return qmul(q0, q1, q2, q3, cc, kk * ex, kk * ey, kk * ez)


@kernel
def _open_block(s):
    s[_Q] = 1.0
    for k in range(1, 4):
        s[_Q + k] = 0.0
    for k in range(3):
        s[_PEND + k] = 0.0
    for k in range(4):
        s[_MSUM + k] = 0.0
    for k in range(9):
        s[_A + k] = 0.0
    for k in range(3):
        s[_B + k] = 0.0
        s[_ACC + k] = 0.0
    s[_N] = 0.0
    s[_BT] = 0.0
    s[_CLOSED] = 0.0
    s[_TL] = -1.0


@kernel
def _propagate(s, p, r, w):
    """End of a block: f ← Rᵀ f with R (3, 3) the block's rotation, P ← F P Fᵀ + Q with
    F = diag(Rᵀ, I): P_ff ← Rᵀ P_ff R + Q_f, P_fh ← Rᵀ P_fh, P_hh ← P_hh + Q_h (in s, in place)."""
    T = s[_BT]
    f0 = r[0, 0] * s[_X] + r[1, 0] * s[_X + 1] + r[2, 0] * s[_X + 2]
    f1 = r[0, 1] * s[_X] + r[1, 1] * s[_X + 1] + r[2, 1] * s[_X + 2]
    f2 = r[0, 2] * s[_X] + r[1, 2] * s[_X + 1] + r[2, 2] * s[_X + 2]
    s[_X], s[_X + 1], s[_X + 2] = f0, f1, f2
    a = w[6]  # a[i, j] = (Rᵀ P[:3, :])[i, j], j over all 6 columns
    for i in range(3):
        r0, r1, r2 = r[0, i], r[1, i], r[2, i]
        for j in range(6):
            a[i, j] = r0 * s[_P + j] + r1 * s[_P + 6 + j] + r2 * s[_P + 12 + j]
    sc2 = _field_scale(s) ** 2
    qf = p[_P_FRW] ** 2 * sc2 * T
    qh = p[_P_HRW] ** 2 * sc2 * T
    for i in range(3):
        for j in range(i, 3):
            v = a[i, 0] * r[0, j] + a[i, 1] * r[1, j] + a[i, 2] * r[2, j]
            s[_P + 6 * i + j] = v
            s[_P + 6 * j + i] = v
        s[_P + 7 * i] += qf
        for j in range(3, 6):
            s[_P + 6 * i + j] = a[i, j]
            s[_P + 6 * j + i] = a[i, j]
        s[_P + 7 * (3 + i)] += qh


@kernel
def _field_scale(s):
    """The world field's norm as now estimated (|f|), within [0.1, 1] × the first sample's norm:
    the scale of the noise, the soft-iron floor and the random walks."""
    f = math.sqrt(s[_X] ** 2 + s[_X + 1] ** 2 + s[_X + 2] ** 2)
    return min(max(f, 0.1 * s[_SCALE]), s[_SCALE])


@kernel
def _inv3(a, out):
    """out (3, 3) ← a⁻¹."""
    out[0, 0] = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    out[0, 1] = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    out[0, 2] = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    out[1, 0] = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    out[1, 1] = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    out[1, 2] = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    out[2, 0] = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    out[2, 1] = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    out[2, 2] = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    inv_det = 1.0 / (a[0, 0] * out[0, 0] + a[0, 1] * out[1, 0] + a[0, 2] * out[2, 0])
    for i in range(3):
        for j in range(3):
            out[i, j] *= inv_det


@kernel
def _consider_h(K):
    """Zero h's rows of the gain (a Schmidt update: f learns, h and its variance stay; the
    Joseph form keeps P right for any gain). For the blocks within quiet_time_s of a re-take of f:
    a magnet or steel carried with the body for a few seconds is, while it is on, the same as a
    change of h, and learning it would leave its share in h once it is gone. Counted from the
    last re-take of f (a second of gated blocks), not from any gated block: single blocks gated
    in fast turns (a magnetometer a few ms late, BROAD) must not stop h from learning."""
    for i in range(3, 6):
        for j in range(3):
            K[i, j] = 0.0


@kernel
def _one_minus_exp(x):
    """1 − e^(−x) for x ≥ 0, by its series where x < 0.05 (x is a block over 20 s: 0.0025)."""
    if x < 0.05:
        return x * (1.0 - x * (0.5 - x * (1.0 / 6.0 - x / 24.0)))
    return 1.0 - math.exp(-x)


@kernel
def _add_moments(s, base, decay):
    """Fold the block's u = mean |m_k|² and y = mean m_k (from s[_MSUM:]) into the moments at
    s[base:] after weighting the old by decay."""
    n = s[_N]
    if not s[_MSUM + 3] > 0.0:
        return  # a state restored from before _MSUM, mid-block
    u = s[_MSUM + 3] / n
    y = (s[_MSUM] / n, s[_MSUM + 1] / n, s[_MSUM + 2] / n)
    for k in range(_NMOM):
        s[base + k] *= decay
    s[base] += 1.0
    s[base + 1] += u
    s[base + 2] += u * u
    for i in range(3):
        s[base + 3 + i] += y[i]
        s[base + 15 + i] += u * y[i]
        for j in range(3):
            s[base + 6 + 3 * i + j] += y[i] * y[j]


@kernel
def _norm_spread(s, base, h0, h1, h2):
    """The variance over blocks of u − 2 hᵀy (a block's mean |m_k − h|² less the constant |h|²)
    from the moments at s[base:]."""
    w = s[base]
    if not w > 0.0:
        return 0.0
    eu = s[base + 1] / w
    var = s[base + 2] / w - eu * eu
    h = (h0, h1, h2)
    for i in range(3):
        ei = s[base + 3 + i] / w
        var -= 4.0 * h[i] * (s[base + 15 + i] / w - eu * ei)
        for j in range(3):
            var += 4.0 * h[i] * h[j] * (s[base + 6 + 3 * i + j] / w - ei * s[base + 3 + j] / w)
    return max(var, 0.0)


@kernel(python=True)
def _norm_ratio(s, base):
    """Var mean|m − ĥ|² / Var mean|m − h₀|² over the blocks of the moments at s[base:] (ĥ the
    estimate, h₀ the prior):
    small when the estimate explains why the field's norm changed with orientation; 1 if
    there is no spread to explain."""
    v0 = _norm_spread(s, base, s[_H0], s[_H0 + 1], s[_H0 + 2])
    if not v0 > 0.0:
        return 1.0
    return _norm_spread(s, base, s[_X + 3], s[_X + 4], s[_X + 5]) / v0


@kernel
def _close_block(s, p, w):
    """Kalman update with the block mean; returns 1 if the filter should retake its heading."""
    n = s[_N]
    s[_CLOSED] = 1.0
    if n < 1.0:
        return 0
    sc = _field_scale(s)
    # views of the scratch w (`_NW`): no allocation per block
    A = w[0, :3, :3]  # the mean rotation: ȳ = f + A h
    y = w[0, 3, :3]
    nu = w[0, 4, :3]
    inv_n = 1.0 / n
    for i in range(3):
        for j in range(3):
            A[i, j] = s[_A + 3 * i + j] * inv_n
        y[i] = s[_B + i] * inv_n
    for i in range(3):
        nu[i] = y[i] - s[_X + i] - (A[i, 0] * s[_X + 3] + A[i, 1] * s[_X + 4] + A[i, 2] * s[_X + 5])
    x = s[_X : _X + 6]  # views of s: written in place
    P = s[_P : _P + 36].reshape(6, 6)
    rr = (p[_P_NOISE] * sc) ** 2 / n + (p[_P_FLOOR] * sc) ** 2  # R = rr I
    # P Hᵀ (6, 3) and S = H P Hᵀ + R with H = [I, A], written out
    PHt = w[1, :, :3]
    for i in range(6):
        for j in range(3):
            PHt[i, j] = P[i, j] + P[i, 3] * A[j, 0] + P[i, 4] * A[j, 1] + P[i, 5] * A[j, 2]
    S = w[2, :3, :3]
    for i in range(3):
        for j in range(3):
            S[i, j] = PHt[i, j] + A[i, 0] * PHt[3, j] + A[i, 1] * PHt[4, j] + A[i, 2] * PHt[5, j]
        S[i, i] += rr
    Si = w[2, 3:, :3]
    _inv3(S, Si)
    d2 = 0.0
    for i in range(3):
        d2 += nu[i] * (Si[i, 0] * nu[0] + Si[i, 1] * nu[1] + Si[i, 2] * nu[2])
    if d2 > p[_P_GATE]:
        s[_QUIET_T] = 0.0
        s[_NREJ] += 1.0
        s[_REJ_T] += s[_BT]
        s[_LASTOK] = 0.0
        if s[_REJ_T] >= p[_P_REJ_T]:
            # the world field changed: re-take f from this block given h, keep h
            cross = w[4, :3, :3]  # −A P_hh, the new f's covariance with h
            for i in range(3):
                x[i] = y[i] - (A[i, 0] * x[3] + A[i, 1] * x[4] + A[i, 2] * x[5])
                for j in range(3):
                    cross[i, j] = -(
                        A[i, 0] * P[3, 3 + j] + A[i, 1] * P[4, 3 + j] + A[i, 2] * P[5, 3 + j]
                    )
            for i in range(3):
                for j in range(3):
                    # P_ff = R + A P_hh Aᵀ = R − cross Aᵀ
                    P[i, j] = -(
                        cross[i, 0] * A[j, 0] + cross[i, 1] * A[j, 1] + cross[i, 2] * A[j, 2]
                    )
                    P[i, 3 + j] = cross[i, j]
                    P[3 + j, i] = cross[i, j]
                P[i, i] += rr
            s[_REJ_T] = 0.0
            s[_RETAKE_T] = 0.0
        else:
            s[_RETAKE_T] += s[_BT]
        return 0
    s[_REJ_T] = 0.0
    s[_LASTOK] = 1.0
    _add_moments(s, _MOM, 1.0 - _one_minus_exp(s[_BT] / p[_P_REF_T]))
    if s[_QUIET_T] >= p[_P_QUIET_T]:
        # the whole log's test leaves out the blocks soon after a gated one: a world-fixed
        # disturbance a second long is re-taken as the field and accepted from then on
        _add_moments(s, _MOMC, 1.0)
    s[_QUIET_T] += s[_BT]
    s[_RETAKE_T] += s[_BT]
    K = w[3, :, :3]
    for i in range(6):
        for j in range(3):
            K[i, j] = PHt[i, 0] * Si[0, j] + PHt[i, 1] * Si[1, j] + PHt[i, 2] * Si[2, j]
    if s[_RETAKE_T] < p[_P_QUIET_T]:
        _consider_h(K)
    for i in range(6):
        x[i] += K[i, 0] * nu[0] + K[i, 1] * nu[1] + K[i, 2] * nu[2]
    if s[_RETAKE_T] < p[_P_QUIET_T]:
        # the Schmidt gain: P ← P − K Mᵀ − M Kᵀ + K S Kᵀ with M = P Hᵀ (the Joseph form
        # (I − K H) P (I − K H)ᵀ + K R Kᵀ multiplied out, right for any gain)
        KS = w[4, :, :3]
        for i in range(6):
            for j in range(3):
                KS[i, j] = K[i, 0] * S[0, j] + K[i, 1] * S[1, j] + K[i, 2] * S[2, j]
        for i in range(6):
            for j in range(i, 6):
                v = P[i, j]
                for m in range(3):
                    v += KS[i, m] * K[j, m] - K[i, m] * PHt[j, m] - PHt[i, m] * K[j, m]
                P[i, j] = v
                P[j, i] = v
    else:
        # the optimal gain K = M S⁻¹: the same reduces to P − K Mᵀ (upper triangle, mirrored)
        for i in range(6):
            for j in range(i, 6):
                v = P[i, j] - (K[i, 0] * PHt[j, 0] + K[i, 1] * PHt[j, 1] + K[i, 2] * PHt[j, 2])
                P[i, j] = v
                P[j, i] = v
    # convergence, judged across the vertical (the part of h that moves heading)
    g0, g1, g2 = s[_ACC], s[_ACC + 1], s[_ACC + 2]
    gn = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    if not gn > 0.0:
        return 0
    g0, g1, g2 = g0 / gn, g1 / gn, g2 / gn
    # f across the vertical, and h's variance across it: tr(Π P_hh Π) = tr P_hh − gᵀ P_hh g
    fg = x[0] * g0 + x[1] * g1 + x[2] * g2
    fh0, fh1, fh2 = x[0] - fg * g0, x[1] - fg * g1, x[2] - fg * g2
    fhn = math.sqrt(fh0 * fh0 + fh1 * fh1 + fh2 * fh2)
    if not fhn > 0.0:
        return 0
    gg = (g0, g1, g2)
    var_h = 0.0
    for i in range(3):
        var_h += P[3 + i, 3 + i]
        for j in range(3):
            var_h -= gg[i] * P[3 + i, 3 + j] * gg[j]
    if var_h < (p[_P_CONV] * fhn) ** 2:
        s[_CONV] = 1.0
    if var_h >= (p[_P_DETECT] * fhn) ** 2 and s[_NRESET] == 0.0:
        return 0  # too uncertain yet to tell a magnet from the prior
    fn = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    dip = math.asin(max(-1.0, min(1.0, -fg / fn)))
    if s[_REF_N] <= 0.0:
        s[_REF_N] = fn
        s[_REF_D] = dip
    agree = abs(fn - s[_REF_N]) < p[_P_REF_N] * s[_REF_N] and abs(dip - s[_REF_D]) < p[_P_REF_D]
    k = _one_minus_exp(s[_BT] / p[_P_REF_T])
    s[_REF_N] += k * (fn - s[_REF_N])
    s[_REF_D] += k * (dip - s[_REF_D])
    u0 = x[3] - s[_HREF]
    u1 = x[4] - s[_HREF + 1]
    u2 = x[5] - s[_HREF + 2]
    ug = u0 * g0 + u1 * g1 + u2 * g2
    u0, u1, u2 = u0 - ug * g0, u1 - ug * g1, u2 - ug * g2
    dhn = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    # a reset on detection (early, rough) and once more when converged: between the two the
    # estimate moves enough for the filter to judge the corrected field disturbed
    fine = s[_CONV] > 0.0 and s[_NRESET] > 0.0 and s[_FINE] == 0.0
    if s[_CONV] > 0.0 and s[_NRESET] == 0.0:
        s[_FINE] = 1.0  # converged before any detection: the reset below is the fine one
    moved = dhn > p[_P_RESET] * fhn and math.sqrt(var_h) < 0.5 * dhn
    if s[_QUIET_T] < p[_P_QUIET_T]:
        return 0  # the field changed in a way the rotation does not explain a moment ago
    if s[_NRESET] == 0.0 and not agree:
        # the reference was started with a rougher estimate: restart it with this field
        s[_REF_N] = fn
        s[_REF_D] = dip
        agree = True
    if s[_NRESET] == 0.0 and moved:
        # a magnet only where the offset is larger than a calibration residual and it is what
        # makes the field's norm change with orientation (not a field that changes with place)
        e0, e1, e2 = x[3] - s[_H0], x[4] - s[_H0 + 1], x[5] - s[_H0 + 2]
        far = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) >= p[_P_DET_NORM] * fn
        if not far or _norm_ratio(s, _MOM) >= p[_P_NORM_RATIO]:
            return 0
    if (moved or fine) and agree:
        if fine:
            s[_FINE] = 1.0
        for i in range(3):
            s[_HREF + i] = x[3 + i]
        s[_NRESET] += 1.0
        return 1
    return 0


@kernel
def _offset_in_use(s, p):
    """s[_HOUT] ← the offset the filter subtracts: the prior until a magnet is detected; then
    the offset of the last heading retake (HREF) plus the estimate's move since, along the
    directions the rotation has made known (P_hh's eigenvalues below (conv_fraction × |f|)²).
    Along the others (the vertical of a robot that only turns about it) the estimate wanders with
    f's random walk, f + h being all that is seen: the corrected field's norm and dip would wander
    with it and look disturbed to the filter, so they stay as they were at the retake."""
    if s[_NRESET] == 0.0:
        for k in range(3):
            s[_HOUT + k] = s[_HREF + k]
        return
    P = s[_P : _P + 36].reshape(6, 6)
    Phh = np.empty((3, 3))
    d = np.empty(3)
    for i in range(3):
        d[i] = s[_X + 3 + i] - s[_HREF + i]
        for j in range(3):
            Phh[i, j] = 0.5 * (P[3 + i, 3 + j] + P[3 + j, 3 + i])
    lam, v = np.linalg.eigh(Phh)
    th = (p[_P_CONV] * _field_scale(s)) ** 2
    out = np.zeros(3)
    for e in range(3):
        if lam[e] < th:
            c = v[0, e] * d[0] + v[1, e] * d[1] + v[2, e] * d[2]
            for k in range(3):
                out[k] += c * v[k, e]
    for k in range(3):
        s[_HOUT + k] = s[_HREF + k] + out[k]


@kernel(python=True)  # also read by HardIron.std
def _reported_std(p, s, out):
    """out (3,) ← the 1σ of the offset in use, per axis: √(P_hh + c² + d²). c = soft_rel × |f| is
    the consider term for the soft iron the model leaves out (its bias on h is the same on every
    return to an orientation, so the per-block floor in R averages it away from P); d is the
    offset in use minus the estimate (non-zero while the prior is kept): that offset's bias."""
    c2 = (p[_P_SOFT] * _field_scale(s)) ** 2
    for k in range(3):
        d = s[_HOUT + k] - s[_X + 3 + k]
        out[k] = math.sqrt(max(s[_P + (3 + k) * 7], 0.0) + c2 + d * d)


@kernel(inline="always")  # a call of its own costs ~4 ns a sample on BROAD (its array arguments)
def _block_end(s, p, w):
    """A block's end: its Kalman update, then the offset in use (`_offset_in_use`), which follows
    every update; 1 if the filter should take its heading afresh."""
    reset = _close_block(s, p, w)
    _offset_in_use(s, p)
    return reset


@kernel
def _flush(s, q0, q1, q2, q3, a, b0, b1, b2, nm, c0, c1, c2, bt, l0, l1, l2, l3):
    """The open block's running sums (held in `_run`'s locals) into s."""
    s[_MSUM], s[_MSUM + 1], s[_MSUM + 2], s[_MSUM + 3] = l0, l1, l2, l3
    s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3] = q0, q1, q2, q3
    for k in range(9):
        s[_A + k] = a[k]
    s[_B], s[_B + 1], s[_B + 2] = b0, b1, b2
    s[_N] = nm
    s[_ACC], s[_ACC + 1], s[_ACC + 2] = c0, c1, c2
    s[_BT] = bt


@kernel(python=True)
def _run(p, s, t, gyr, mag, acc, out_h, out_std, out_reset):
    n = t.shape[0]
    r = np.empty((3, 3))
    std = s[_STD : _STD + 3]  # a view: the 1σ is state, so any chunking gives the same output
    w = np.empty((_NW, 6, 6))
    stale = std[0] == 0.0 and std[1] == 0.0 and std[2] == 0.0
    # the open block's sums and the held rate live in locals here (s is written where a block
    # closes and at the end): per sample this is most of the estimator's cost
    q0, q1, q2, q3 = s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3]
    e0, e1, e2 = s[_PEND], s[_PEND + 1], s[_PEND + 2]
    l0, l1, l2, l3 = s[_MSUM], s[_MSUM + 1], s[_MSUM + 2], s[_MSUM + 3]
    a00, a01, a02 = s[_A], s[_A + 1], s[_A + 2]
    a10, a11, a12 = s[_A + 3], s[_A + 4], s[_A + 5]
    a20, a21, a22 = s[_A + 6], s[_A + 7], s[_A + 8]
    b0, b1, b2 = s[_B], s[_B + 1], s[_B + 2]
    nm = s[_N]
    c0, c1, c2 = s[_ACC], s[_ACC + 1], s[_ACC + 2]
    bt = s[_BT]
    tl = s[_TL]
    tp, w0, w1, w2 = s[_T], s[_G], s[_G + 1], s[_G + 2]  # last time and held rate
    h0, h1, h2 = s[_HOUT], s[_HOUT + 1], s[_HOUT + 2]
    av = np.empty(9)
    for i in range(n):
        ti = t[i]
        gx, gy, gz = gyr[i, 0], gyr[i, 1], gyr[i, 2]
        g_ok = gx - gx == 0.0 and gy - gy == 0.0 and gz - gz == 0.0
        mx, my, mz = mag[i, 0], mag[i, 1], mag[i, 2]
        m_ok = mx - mx == 0.0 and my - my == 0.0 and mz - mz == 0.0
        m_ok = m_ok and (mx != 0.0 or my != 0.0 or mz != 0.0)
        opened = False
        reset = False
        if s[_INIT] <= 0.0:
            if m_ok:
                sc = math.sqrt(mx * mx + my * my + mz * mz)
                s[_SCALE] = sc
                if s[_INIT] == 0.0:  # no seed: prior h = 0 with h_init_rel × scale
                    for k in range(36):
                        s[_P + k] = 0.0
                    for k in range(3):
                        s[_X + 3 + k] = 0.0
                        s[_HREF + k] = 0.0
                        s[_H0 + k] = 0.0
                        s[_HOUT + k] = 0.0
                        s[_P + (3 + k) * 7] = (p[_P_H0] * sc) ** 2
                # f from the first sample given the prior h
                for k in range(3):
                    s[_X + k] = mag[i, k] - s[_X + 3 + k]
                    for j in range(3):
                        s[_P + k * 6 + j] = s[_P + (3 + k) * 6 + 3 + j]
                        s[_P + k * 6 + 3 + j] = -s[_P + (3 + k) * 6 + 3 + j]
                        s[_P + (3 + k) * 6 + j] = -s[_P + (3 + k) * 6 + 3 + j]
                    s[_P + k * 7] += (p[_P_NOISE] * sc) ** 2
                s[_INIT] = 1.0
                s[_QUIET_T] = 0.0  # a disturbance may be on from the start
                tp = ti
                if g_ok:
                    w0, w1, w2 = gx, gy, gz
                _open_block(s)
                opened = True
                h0, h1, h2 = s[_HOUT], s[_HOUT + 1], s[_HOUT + 2]
            else:
                for k in range(3):
                    out_h[i, k] = np.nan
                    out_std[i, k] = np.nan
                out_reset[i] = False
                continue
        else:
            dt = ti - tp
            tp = ti
            if not dt > 0.0:
                dt = 0.0
            if dt > p[_P_GAP]:
                # nothing is known of the rotation in a gap: forget f, keep h
                if s[_CLOSED] == 0.0:
                    q0, q1, q2, q3 = _turn(q0, q1, q2, q3, e0, e1, e2)
                    e0 = e1 = e2 = 0.0
                    av[0], av[1], av[2] = a00, a01, a02
                    av[3], av[4], av[5] = a10, a11, a12
                    av[6], av[7], av[8] = a20, a21, a22
                    _flush(s, q0, q1, q2, q3, av, b0, b1, b2, nm, c0, c1, c2, bt, l0, l1, l2, l3)
                    # its declaration counts as at any block's end (before, the offset in use
                    # and the filter's retake waited for the next block, which never came)
                    reset = _block_end(s, p, w) == 1
                    h0, h1, h2 = s[_HOUT], s[_HOUT + 1], s[_HOUT + 2]
                big = (2.0 * s[_SCALE]) ** 2
                for k in range(3):
                    for j in range(6):
                        s[_P + 6 * k + j] = 0.0
                        s[_P + 6 * j + k] = 0.0
                    s[_P + 7 * k] = big
                _open_block(s)
                opened = True
                stale = True
            else:
                # the rotation over dt with the held rate (that of the previous valid sample),
                # summed as a rotation vector and turned into q only where q is read (a sample
                # taken into the sums, a block's end): over those few ms the rate's change of
                # axis is what the sum leaves out, ~θ²/2 ≈ 1e-4 rad at 1,000 °/s
                e0 += w0 * dt
                e1 += w1 * dt
                e2 += w2 * dt
                bt += dt
                if s[_CLOSED] > 0.0:
                    s[_BT] = bt
                    q0, q1, q2, q3 = _turn(q0, q1, q2, q3, e0, e1, e2)
                    _qmat(q0, q1, q2, q3, r)
                    _propagate(s, p, r, w)
                    _open_block(s)
                    opened = True
            if g_ok:
                w0, w1, w2 = gx, gy, gz
        if opened:
            q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
            e0 = e1 = e2 = 0.0
            l0 = l1 = l2 = l3 = 0.0
            a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
            b0 = b1 = b2 = 0.0
            nm = 0.0
            c0 = c1 = c2 = 0.0
            bt = 0.0
            tl = -1.0
        ax, ay, az = acc[i, 0], acc[i, 1], acc[i, 2]
        a_ok = ax - ax == 0.0 and ay - ay == 0.0 and az - az == 0.0
        if (m_ok or a_ok) and bt - tl >= _SUM_DT:
            # R(q), the rotation body-now -> the block's first body frame
            tl = bt
            q0, q1, q2, q3 = _turn(q0, q1, q2, q3, e0, e1, e2)
            e0 = e1 = e2 = 0.0
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = qrotmat(q0, q1, q2, q3)
            if m_ok:
                a00 += r00
                a01 += r01
                a02 += r02
                a10 += r10
                a11 += r11
                a12 += r12
                a20 += r20
                a21 += r21
                a22 += r22
                b0 += r00 * mx + r01 * my + r02 * mz
                b1 += r10 * mx + r11 * my + r12 * mz
                b2 += r20 * mx + r21 * my + r22 * mz
                nm += 1.0
                l0 += mx
                l1 += my
                l2 += mz
                l3 += mx * mx + my * my + mz * mz
            if a_ok:
                # the vertical in the block's first frame, for the convergence test
                c0 += r00 * ax + r01 * ay + r02 * az
                c1 += r10 * ax + r11 * ay + r12 * az
                c2 += r20 * ax + r21 * ay + r22 * az
        if bt >= p[_P_PERIOD]:
            q0, q1, q2, q3 = _turn(q0, q1, q2, q3, e0, e1, e2)
            e0 = e1 = e2 = 0.0
            av[0], av[1], av[2] = a00, a01, a02
            av[3], av[4], av[5] = a10, a11, a12
            av[6], av[7], av[8] = a20, a21, a22
            _flush(s, q0, q1, q2, q3, av, b0, b1, b2, nm, c0, c1, c2, bt, l0, l1, l2, l3)
            reset = _block_end(s, p, w) == 1
            h0, h1, h2 = s[_HOUT], s[_HOUT + 1], s[_HOUT + 2]
            stale = True
        if reset:  # the output starts all False
            out_reset[i] = True
        # the offset in use: the prior until the estimate has converged away from it (a magnet
        # found), then the estimate. An estimate still learning would drag the heading around,
        # and one that stays near the prior is within the bias the model's errors give it
        if stale:
            # the reported 1σ is updated where a block closes (and at the start and after gaps)
            _reported_std(p, s, std)
            stale = False
        out_h[i, 0], out_h[i, 1], out_h[i, 2] = h0, h1, h2
        out_std[i, 0], out_std[i, 1], out_std[i, 2] = std[0], std[1], std[2]
    av[0], av[1], av[2] = a00, a01, a02
    av[3], av[4], av[5] = a10, a11, a12
    av[6], av[7], av[8] = a20, a21, a22
    _flush(s, q0, q1, q2, q3, av, b0, b1, b2, nm, c0, c1, c2, bt, l0, l1, l2, l3)
    s[_TL] = tl
    s[_PEND], s[_PEND + 1], s[_PEND + 2] = e0, e1, e2
    s[_T], s[_G], s[_G + 1], s[_G + 2] = tp, w0, w1, w2
