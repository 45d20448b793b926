"""The causal exponential-map error-state orientation filter (the live and the replay path)."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from . import _layout as L
from ._estimate import OrientationEstimate
from ._kernel import run as _run
from .hard_iron import HardIronEstimator
from .params import FilterParams, make_params

HARD_IRON_DEFAULT = True
# off by default: with the norm test it declares no magnet on BROAD (the output is then the same
# as without it), but it costs 9D throughput (1.42-1.48x VQF with it, 1.5x is the target: docs/
# filter.md, "A magnet on the robot")

_STATE_VERSION = 6
# version 6 saves the fields by name (`_layout.SAVED`); versions 2-5 saved a flat vector,
# restored by offset: where the covariance started in each (the slots before it that a version
# lacked start at 0; version 5's layout is `_layout.V5_LAYOUT`)
_OLD_S_P = {2: 76, 3: 80, 4: 85, 5: L.V5_COVARIANCE_AT}


def check_inputs(t, gyr, acc, mag):
    """Validate and convert inputs: t (N,) s, gyr/acc/mag (N, 3). Raises ValueError naming the argument."""
    if np.iscomplexobj(t):
        raise ValueError("t must be real seconds, got a complex array")
    t = np.ascontiguousarray(t, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"t must have shape (N,) in seconds, got shape {t.shape}")
    n = t.shape[0]
    if not np.all(np.isfinite(t)):
        raise ValueError("t must be finite (seconds)")
    if n > 1 and np.any(np.diff(t) < 0):
        raise ValueError("t must be non-decreasing (seconds)")
    out = [t]
    for name, arr in (("gyr", gyr), ("acc", acc), ("mag", mag)):
        if arr is None:
            out.append(None)
            continue
        if np.iscomplexobj(arr):
            raise ValueError(f"{name} must be real numbers, got a complex array")
        a = np.ascontiguousarray(arr, dtype=np.float64)
        if a.shape != (n, 3):
            raise ValueError(f"{name} must have shape ({n}, 3) to match t, got shape {a.shape}")
        out.append(a)
    return out


def checked_calibration(calibration):
    """`calibration` if it is a Calibration (or None); else TypeError saying what to pass."""
    if calibration is not None:
        from estimator.calibration.models import Calibration

        if not isinstance(calibration, Calibration):
            raise TypeError(
                "calibration must be an estimator.calibration.Calibration (read a file with "
                f"replay.calibration_file.load_calibration), got {type(calibration).__name__}"
            )
    return calibration


def calibrated(calibration, params: FilterParams, gyr, acc, mag):
    """`apply_calibration`, keeping samples saturated in the raw readings skipped (NaN): a value
    at the rail is no measurement, and scaled by the calibration it would no longer look like one."""
    from estimator.calibration.models import apply_calibration

    g_rail = np.any(np.abs(gyr) >= params.gyro_range_rad_s, axis=1)
    a_rail = np.any(np.abs(acc) >= params.acc_range_m_s2, axis=1)
    gyr, acc, mag = apply_calibration(calibration, gyr, acc, mag)
    gyr[g_rail] = np.nan
    acc[a_rail] = np.nan
    return gyr, acc, mag


class OrientationFilter:
    """Causal orientation filter: gyro integration corrected by gravity and, if given, the magnetometer.

    `OrientationFilter(**params)` takes the fields of `estimator.FilterParams` (units in their
    names; features switch with booleans, e.g. `motion_adapt=False`), and
    `calibration=`, an `estimator.calibration.Calibration` (from `orient calibrate`, read with
    `replay.calibration_file.load_calibration`) applied to every raw sample before it is used.
    Feed samples with `update`; chunks of any size give the same result as one call on their
    concatenation. `state` is plain data (dicts, lists, floats) that `load_state` restores (the
    calibration is configuration, not state: pass it again).

    `hard_iron` (default `HARD_IRON_DEFAULT`): learn the magnetometer's body-frame offset online
    (`estimator.hard_iron`) and subtract it before the field is used; True, False, or a dict of
    `HardIronParams` fields. A calibration with a magnetometer part seeds it.
    """

    def __init__(
        self, calibration=None, hard_iron=HARD_IRON_DEFAULT, **params: float | bool
    ) -> None:
        self.calibration = checked_calibration(calibration)
        self.hard_iron = make_hard_iron(hard_iron, self.calibration)
        self.params: FilterParams = make_params(params)
        self._p = self.params.vector()
        self._f = _initial_filter()
        self._dummy_rec = np.zeros((1, 1))
        self._dummy_rec_n = np.zeros(3, dtype=np.int64)

    def update(self, t, gyr, acc, mag=None) -> OrientationEstimate:
        """Process samples.

        Args:
            t: (N,) s, non-decreasing and not before the previous call's last sample.
            gyr: (N, 3) rad/s. acc: (N, 3) m/s² (specific force). mag: (N, 3) any unit, or None.
                Raw values when the filter has a calibration: it is applied here.
        Returns:
            OrientationEstimate for these N samples.
        """
        t, gyr, acc, mag = check_inputs(t, gyr, acc, mag)
        if self.calibration is not None:
            gyr, acc, mag = calibrated(self.calibration, self.params, gyr, acc, mag)
        st = self._st
        if t.shape[0] and st["initialised"] and t[0] < st["time"]:
            raise ValueError(
                f"t must continue after the previous chunk (last t = {st['time']!r} s), got {t[0]!r}"
            )
        if self.hard_iron is None or mag is None:
            return self._run(t, gyr, acc, mag)
        hi = self.hard_iron.update(t, gyr, mag, acc)
        if self.hard_iron.detected or self.hard_iron.prior_nonzero:
            mag = mag - hi.h
        # else the offset in use was the prior 0 throughout (a declaration is for good)
        # where the hard-iron estimate converged away from what the heading was taken with, the
        # heading is taken afresh from the corrected field (the chunk is split there: the same
        # result as any other chunking)
        cuts = [0, *(np.flatnonzero(hi.reset) + 1).tolist(), t.shape[0]]
        parts = []
        for a, b in itertools.pairwise(cuts):
            if a > 0:
                _retake_heading(self._f[0], self.params)
            if b > a:
                parts.append(self._run(t[a:b], gyr[a:b], acc[a:b], mag[a:b]))
        est = parts[0] if len(parts) == 1 else _join(parts)
        est.mag_hard_iron, est.mag_hard_iron_std = raw_hard_iron(self.calibration, hi.h, hi.std)
        return est

    def _run(self, t, gyr, acc, mag, rec=None, rec_n=None) -> OrientationEstimate:
        """Run the kernel; with rec/rec_n (the smoother) it also writes one record per block."""
        n = t.shape[0]
        est = OrientationEstimate(
            quat=np.empty((n, 4)),
            gyro_bias=np.empty((n, 3)),
            attitude_std=np.empty((n, 3)),
            attitude_cov_packed=np.empty((n, 6)),
            rest=np.empty(n, dtype=bool),
            flags=np.empty(n, dtype=np.uint8),
        )
        if n == 0:
            return est
        has_mag = mag is not None
        mag_arr = mag if has_mag else acc  # any (N, 3) array: not read when has_mag is False
        want_rec = rec is not None
        _run(
            self._p,
            self._f,
            t,
            gyr,
            acc,
            mag_arr,
            has_mag,
            (
                est.quat,
                est.gyro_bias,
                est.attitude_std,
                est.attitude_cov_packed,
                est.rest,
                est.flags,
            ),
            rec if want_rec else self._dummy_rec,
            rec_n if want_rec else self._dummy_rec_n,
            want_rec,
        )
        return est

    @property
    def _st(self) -> np.void:
        """The filter's state proper (a record viewing `self._f`; writes land there)."""
        return self._f[0]["state"]

    @property
    def quat(self) -> np.ndarray:
        """(4,) current orientation [w, x, y, z] body to ENU (NaN before initialisation)."""
        if not self._st["initialised"]:
            return np.full(4, np.nan)
        return self._st["quat"].copy()

    @property
    def gyro_bias(self) -> np.ndarray:
        """(3,) rad/s current gyro bias estimate."""
        return self._st["gyro_bias"].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(16, 16) error covariance over [φ (world-aligned attitude, rad), δb (rad/s), δv_xy (m/s),
        δp_xy (m), δm (the gyro's misalignment, rad), δb_acc (m/s²)]."""
        return self._st["P"].copy()

    @property
    def gyro_misalignment(self) -> np.ndarray:
        """(3,) rad: the estimated small rotation of the gyro's axes against the accelerometer's
        (the rate used is ω + m × ω, ω less the bias)."""
        return self._st["gyro_misalign"].copy()

    @property
    def counts(self) -> dict[str, int | float]:
        """Numbers of skipped gyro/acc/mag samples, of gaps and of re-levellings so far, and the
        seconds the gyro-bias estimate spent at its bound (`bias_at_bound_s`; nonzero: the
        bound `gyro_bias_max_rad_s` is too tight for this sensor)."""
        st = self._st
        return {
            **{k: int(st[k]) for k in ("skipped_gyr", "skipped_acc", "skipped_mag", "gaps")},
            "relevels": int(st["relevels"]),
            "bias_at_bound_s": round(float(st["bias_at_bound_s"]), 3),
        }

    @property
    def bias_at_bound_s(self) -> float:
        """Seconds the gyro-bias estimate has spent at ±gyro_bias_max_rad_s (any axis) so far.

        Nonzero means the bound is too tight for this sensor (the estimate is wrong by the
        excess): raise `gyro_bias_max_rad_s` to the datasheet's zero-rate offset, or calibrate."""
        return float(self._st["bias_at_bound_s"])

    def seed_hard_iron(self, calibration) -> None:
        """Seed the hard-iron estimate for samples already corrected by `calibration` (as the
        daemon and `orient replay --calibration` do): residual 0 with the calibration's 1σ."""
        calibration = checked_calibration(calibration)
        if self.hard_iron is not None and calibration is not None and calibration.has_mag:
            self.hard_iron.seed(*calibration_seed(calibration))

    @property
    def mag_hard_iron(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(h (3,), 1σ (3,)) the current hard-iron estimate in the magnetometer's raw unit, or
        None with `hard_iron=False` (NaN before the first magnetometer sample)."""
        if self.hard_iron is None:
            return None
        h, std = raw_hard_iron(self.calibration, self.hard_iron.h[None], self.hard_iron.std[None])
        return h[0], std[0]

    @property
    def state(self) -> dict[str, Any]:
        """Everything that changes, as plain data (JSON-serialisable): the fields by name."""
        out = {
            "version": _STATE_VERSION,
            "params": self.params.to_dict(),
            "fields": state_fields(self._f),
        }
        # None when off (a state without the key takes the default: older releases wrote none)
        out["hard_iron"] = None if self.hard_iron is None else self.hard_iron.state
        return out

    @state.setter
    def state(self, value: dict[str, Any]) -> None:
        self.load_state(value)

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore a `state` dict (also restores the parameters it was saved with)."""
        if not isinstance(state, dict) or state.get("version") not in (*_OLD_S_P, _STATE_VERSION):
            raise ValueError(
                f"state must be a dict saved by OrientationFilter.state (version {_STATE_VERSION})"
            )
        data = "fields" if state["version"] == _STATE_VERSION else "vector"
        missing = [k for k in ("params", data) if k not in state]
        if missing:
            raise ValueError(f"state is missing {missing}; save it with OrientationFilter.state")
        if data == "fields":
            values = field_values(state["fields"])
        else:
            values = _migrated_values(state["vector"], _OLD_S_P[state["version"]])
        if not isinstance(state["params"], dict):
            raise ValueError("state['params'] must be a dict of filter parameters")
        try:
            # a state saved before the switches (0 for "off") migrates without a warning
            params = make_params(dict(state["params"]), warn=False)
        except TypeError as exc:  # an unknown parameter name
            raise ValueError(f"state['params']: {exc}") from None
        check_state_values(values, params.vector())
        if "hard_iron" not in state:
            # saved by a release that wrote no key when off: the default (a fresh estimate, from
            # the calibration's prior, that changes nothing until it declares a magnet, if on)
            hard_iron = make_hard_iron(HARD_IRON_DEFAULT, self.calibration)
        elif state["hard_iron"] is None:
            hard_iron = None
        else:
            hard_iron = HardIronEstimator()
            hard_iron.load_state(state["hard_iron"])
        self.hard_iron = hard_iron
        self.params = params
        self._p = self.params.vector()
        self._f = filter_record(values)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> OrientationFilter:
        f = cls()
        f.load_state(state)
        return f


def make_hard_iron(hard_iron, calibration) -> HardIronEstimator | None:
    """The hard-iron estimator for `hard_iron` (bool or a dict of HardIronParams fields), seeded
    by a calibration's magnetometer part: residual 0 (the calibration already removed its offset)
    with the calibration's 1σ (at least 1% of its field)."""
    if hard_iron is False or hard_iron is None:
        return None
    if hard_iron is True:
        hard_iron = {}
    if not isinstance(hard_iron, dict):
        raise TypeError(
            f"hard_iron must be True, False or a dict of HardIronParams, got {hard_iron!r}"
        )
    try:
        est = HardIronEstimator(**hard_iron)
    except TypeError as exc:
        raise TypeError(f"hard_iron: {exc}") from None
    if calibration is not None and calibration.has_mag:
        est.seed(*calibration_seed(calibration))
    return est


def calibration_seed(calibration) -> tuple[np.ndarray, np.ndarray]:
    """(h (3,), 1σ (3,)): the hard-iron prior in a calibration's corrected field: 0 (it
    removed its offset) with its 1σ, at least 1% of the field it found (0.5 µT if unrecorded)."""
    fit = calibration.fit if isinstance(calibration.fit, dict) else {}
    field = float(fit.get("mag_field_ut") or 0.0)
    sigma = calibration.sigma.get("mag_hard_iron_ut")
    std = np.zeros(3) if sigma is None else np.asarray(sigma, dtype=float)
    inv = np.linalg.inv(calibration.mag_soft_iron)
    std = np.sqrt((inv**2) @ std**2)  # the raw offset's 1σ carried into the corrected field
    return np.zeros(3), np.maximum(std, 0.01 * field if field > 0 else 0.5)


def raw_hard_iron(calibration, h, std):
    """The learned offset h (N, 3) (in the calibrated field) as an offset of the raw readings,
    with its 1σ: the calibration's offset + soft_iron · h."""
    if calibration is None or not calibration.has_mag:
        return h, std
    s = calibration.mag_soft_iron
    return calibration.mag_hard_iron_ut + h @ s.T, np.sqrt((std**2) @ (s**2).T)


def _retake_heading(f: np.void, params: FilterParams) -> None:
    """Make the kernel take its heading (and its field reference) afresh from the next
    magnetometer sample, as after a 6D start: the field it saw so far was corrected by a wrong
    hard iron. f is the filter record (`_layout.FILTER_DTYPE`)."""
    st = f["state"]
    # the horizontal velocity and position were integrated with the old heading, and the
    # heading's correlations belong to it: kept, the zero-velocity prior pulls the new heading
    # back towards the old one (a ground robot 65° off stayed 52° off for 20 s)
    cov = st["P"]
    for k in (L.X_V, L.X_V + 1, L.X_P, L.X_P + 1):
        cov[k, :] = 0.0
        cov[:, k] = 0.0
    cov[L.X_V, L.X_V] = cov[L.X_V + 1, L.X_V + 1] = params.velocity_std_m_s**2
    cov[L.X_P, L.X_P] = cov[L.X_P + 1, L.X_P + 1] = params.position_std_m**2
    st["velocity"] = 0.0
    st["position"] = 0.0
    h22 = cov[L.X_PHI + 2, L.X_PHI + 2]
    cov[L.X_PHI + 2, :] = 0.0
    cov[:, L.X_PHI + 2] = 0.0
    cov[L.X_PHI + 2, L.X_PHI + 2] = h22
    # the open block's field sum holds samples corrected by the old offset: the first block
    # after the cut would take its norm and dip as the reference, and with a magnet of about the
    # Earth field's size every later block would look disturbed until mag_new_field_time_s
    blk = f["block"]
    blk["mag_sum"] = 0.0
    blk["mag_count"] = 0
    st["heading_from_mag"] = False
    for name in ("mag_ref_norm", "mag_candidate_norm", "mag_candidate_s", "mag_innovation_lp",
                 "mag_gated_s", "mag_rejected_s"):  # fmt: skip
        st[name] = 0.0


def _join(parts: list[OrientationEstimate]) -> OrientationEstimate:
    from dataclasses import fields

    return OrientationEstimate(
        *(
            None if getattr(parts[0], f.name) is None
            else np.concatenate([getattr(p, f.name) for p in parts])
            for f in fields(OrientationEstimate)
        )
    )  # fmt: skip


_FLAGS = {"initialised": "initialised", "heading_from_mag": "heading initialised",
          "at_rest": "at rest", "rest_lowpass_seeded": "rest low-passes seeded",
          "mag_disturbed": "field disturbed", "block_quiet_beyond_bound": "quiet beyond the bound"}  # fmt: skip


def _kind(saved: str) -> str:
    """numpy's kind of a saved field in the record: 'f' float, 'i' count, 'b' flag."""
    sec, name, _ = L.SAVED[saved]
    return L.FILTER_DTYPE[sec][name].base.kind


def _width(saved: str) -> int:
    return int(np.prod(L.SAVED[saved][2], dtype=int))


def state_fields(f: np.ndarray) -> dict[str, float | int | list[float]]:
    """The filter record `f` (`_layout.FILTER_DTYPE`, 1 element) as {saved name: number, or a
    flat row-major list for a field of several values}; counts and flags as ints."""
    out: dict[str, float | int | list[float]] = {}
    for saved, (sec, name, shape) in L.SAVED.items():
        v = f[0][sec][name]
        if shape:
            out[saved] = [float(a) for a in np.ravel(v)]
        else:
            out[saved] = int(v) if _kind(saved) in "ib" else float(v)
    return out


def field_values(fields: Any) -> dict[str, np.ndarray]:
    """{saved name: float64 array (width,)} from `state_fields`' dict. A field it lacks (saved
    before that field existed) starts at 0, and then the rest detector re-seeds and its cached
    coefficients are recomputed; an unknown name or a wrong length is refused, naming the field."""
    if not isinstance(fields, dict):
        raise ValueError("state['fields'] must be a dict of field name to number or list")
    unknown = sorted(set(fields) - set(L.SAVED))
    if unknown:
        raise ValueError(f"state['fields'] has unknown field(s) {unknown}")
    values = {}
    for name in L.SAVED:
        n = _width(name)
        if name not in fields:
            values[name] = np.zeros(n)
            continue
        try:
            v = np.asarray(fields[name], dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"state field '{name}' must be numbers") from None
        if name == "covariance" and v.shape == (L.OLD_NX * L.OLD_NX,):
            v = L.expanded_covariance(v)  # saved before the misalignment states
        if v.shape != ((n,) if n > 1 else ()):
            want = "a number" if n == 1 else f"a list of {n} numbers"
            raise ValueError(f"state field '{name}' must be {want}, got shape {v.shape}")
        values[name] = v.reshape(n)
    if len(fields) < len(L.SAVED):
        _restart_caches(values)
    return values


def _migrated_values(value: Any, old_s_p: int) -> dict[str, np.ndarray]:
    """A version 2-5 flat vector by saved name, read in version 5's layout (`_layout.V5_LAYOUT`):
    the slots its version lacked (all just before the covariance) start at 0."""
    try:
        vec = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise ValueError("state['vector'] must be a list of numbers") from None
    new_s_p = L.V5_COVARIANCE_AT
    migrated = old_s_p != new_s_p and vec.shape == (old_s_p + L.OLD_NX * L.OLD_NX,)
    if migrated:
        vec = np.concatenate([vec[:old_s_p], np.zeros(new_s_p - old_s_p), vec[old_s_p:]])
    if vec.shape != (L.V5_LENGTH,):
        raise ValueError(f"state['vector'] must have length {L.V5_LENGTH}, got shape {vec.shape}")
    values = {}
    at = 0
    for name, n in L.V5_LAYOUT:
        values[name] = vec[at : at + n].copy()
        at += n
    values["covariance"] = L.expanded_covariance(values["covariance"])
    for name in L.SAVED.keys() - values.keys():  # fields added after version 5 start at 0
        values[name] = np.zeros(_width(name))
    if migrated:
        _restart_caches(values)
    return values


def _restart_caches(values: dict[str, np.ndarray]) -> None:
    values["cache_dt"][:] = -1.0  # recompute the cached low-pass coefficients (new ones among them)
    values["rest_lowpass_seeded"][:] = (
        0.0  # re-seed the rest detector's low-passes and noise estimate
    )


def filter_record(values: dict[str, np.ndarray]) -> np.ndarray:
    """The kernel's filter record (1 element of `_layout.FILTER_DTYPE`) from checked values."""
    f = np.zeros(1, L.FILTER_DTYPE)
    for saved, (sec, name, shape) in L.SAVED.items():
        f[0][sec][name] = values[saved].reshape(shape)
    return f


def check_state_values(values: dict[str, np.ndarray], p: np.ndarray) -> None:
    """Refuse state values that no filter run can produce, naming the field: every value finite,
    a unit quaternion, a symmetric positive semi-definite covariance, the gyro bias within the
    parameters' gyro_bias_max_rad_s (`p`, the parameter vector), 0/1 flags and whole
    non-negative counts."""
    for name, v in values.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            where = name if v.size == 1 else f"{name}[{bad[0]}]"
            raise ValueError(f"state has {bad.size} non-finite values (first in field '{where}')")
    q = values["quat"]
    norm = float(np.sqrt(q @ q))
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"state quaternion must be a unit [w, x, y, z], got |q| = {norm:.9g}")
    cov = values["covariance"].reshape(L.NX, L.NX)
    scale = max(1.0, float(np.abs(cov).max()))
    if np.abs(cov - cov.T).max() > 1e-9 * scale:
        raise ValueError("state covariance must be symmetric")
    low = float(np.linalg.eigvalsh(cov).min())
    if low < -1e-9 * scale:
        raise ValueError(
            f"state covariance must be positive semi-definite, smallest eigenvalue {low:.3g}"
        )
    bias = float(np.abs(values["gyro_bias"]).max())
    if bias > p[L.P_BIAS_MAX] * (1 + 1e-9):
        raise ValueError(
            f"state gyro bias {bias:.3g} rad/s is beyond gyro_bias_max_rad_s {p[L.P_BIAS_MAX]:.3g}"
        )
    if np.any(values["attitude_std"] < 0):
        raise ValueError("state attitude 1σ must be >= 0 rad")
    for name in L.SAVED:
        v = float(values[name][0])
        if _kind(name) == "b" and v not in (0.0, 1.0):
            raise ValueError(f"state flag '{_FLAGS[name]}' must be 0 or 1, got {v:g}")
        if _kind(name) == "i" and name != "block_flags" and (v < 0 or v != np.floor(v)):
            raise ValueError(f"state count {name} must be a whole number >= 0, got {v:g}")
    flags = float(values["block_flags"][0])
    if not (0 <= flags < 256 and flags == np.floor(flags)):
        raise ValueError(f"state block_flags must be FLAG_* bits (0 to 255), got {flags:g}")


def _initial_filter() -> np.ndarray:
    f = np.zeros(1, L.FILTER_DTYPE)
    f[0]["state"]["quat"][0] = 1.0
    f[0]["cache"]["dt"] = -1.0
    return f
