"""The PX4 sample log's tilt NEES against PX4's attitude, and what that NEES should be.

The log's `vehicle_attitude` is PX4's Q attitude estimator's (a complementary filter on the same
IMU), so ours − it is not our error: it holds the reference's own error (noise through a 5 s
filter, its lag in the turns, its gyro-bias estimate), minus what both share (the accelerometer's
bias: both converge onto the same vertical; the same noise samples). Its expected size is modelled
here, with every input from the log or from PX4's published algorithm, decided before looking at
the resulting NEES:

- the reference: `benchmarks/_px4_q.py`'s replica of the Q estimator with the log's parameters
  (ATT_*), validated on the log itself (`replica_vs_log`);
- the motion (truth): our offline estimate of the log (6D, the log's accelerometer-bias prior); the
  true body rate is its increments (sample k's gyro turns t[k-1] → t[k], as both filters integrate);
  the true specific force is R_trueᵀ (g e_z + a), a = the log's own non-gravity acceleration
  R_true f_meas − g e_z, zero-phase low-passed at 5 Hz (2nd-order Butterworth, both ways: what is
  left of the sensor's noise in it is 4 % of its variance); g the quiet accelerometer's median
  norm; the field R_trueᵀ m_world, m_world the quiet median of the PX4 attitude's world image of
  the magnetometer;
- the sensor: white noise per axis at this log's low-frequency noise density (gyro,
  accelerometer: the spread of 1 s means in the quiet stretches, times √1 s; it is 1.5-1.9x the
  per-sample spread's density, so the noise is not white at the sample rate and the band the
  filters' errors live in, below 1 Hz, is what counts), the magnetometer at its per-sample spread;
  a constant gyro bias, PX4's own estimate at the log's start (its rates minus the low-passed
  gyro); a constant accelerometer bias drawn per seed from the sensor's prior
  (`replay.sensor_prior`: the log's 0.0236 m/s² per axis);
- the replica's state at the log's start: PX4 had run since boot (the log's first stamp, 112.6 s),
  so the replica runs that long on the still truth of the first sample (same noise, same biases)
  before the log's samples; ours starts with the log, as it does on the real log.

Per seed, ours (causal and offline, the real run's parameters) and the replica run on the
synthesised samples; d = ours − replica in tilt at the reference's stamps, exactly as on the real
log. The expectation of the real comparison's NEES is mean over seeds and stamps of
dᵀ Σ_real⁻¹ d / 2 (= tr(Σ⁻¹ E[d dᵀ]) / 2 averaged), Σ_real the covariance the real run reported
at that stamp; the check is observed / expected in [0.5, 2]. Second: the observed d against
E[d dᵀ] itself (the seeds' mean, smoothed over 1 s of stamps).

Not modelled: noise that is not white below 1 Hz (vibration in the turns above the quiet level),
scale and misalignment errors, the accelerometer's bias changing with temperature, the truth's
own error (our offline estimate is smooth but not the real motion: a motion like this one, not
this one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmarks._px4_q import FLIP, QParams, lowpass, ned_frd_to_enu_flu, q_estimator
from estimator import OrientationFilter, rotation, smooth
from replay.metrics import tilt_error

EZ = np.array([0.0, 0.0, 1.0])


@dataclass
class PX4Log:
    """The log as the Q estimator saw it. FRD/NED arrays as logged; t (N,) s from the first
    sample; boot_s: that sample's time since boot; ref (M, 4) body FRD to NED at the IMU samples
    `ref_i` (M,) whose stamps equal the reference's; rates (M, 3) its published rates."""

    t: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray
    ref_i: np.ndarray
    ref: np.ndarray
    rates: np.ndarray
    params: QParams
    boot_s: float


def load(path: Path) -> PX4Log:
    from pyulog import ULog

    u = ULog(str(path), ["sensor_combined", "vehicle_attitude"])
    sc = u.get_dataset("sensor_combined").data
    va = u.get_dataset("vehicle_attitude").data

    def stack(d, f, n=3):
        return np.stack([d[f.format(k)] for k in range(n)], 1).astype(float)

    i = np.clip(np.searchsorted(sc["timestamp"], va["timestamp"]), 0, len(sc["timestamp"]) - 1)
    same = sc["timestamp"][i] == va["timestamp"]  # published on that sample: the same stamp
    return PX4Log(
        t=(sc["timestamp"] - sc["timestamp"][0]) * 1e-6,
        gyr=stack(sc, "gyro_rad[{}]"),
        acc=stack(sc, "accelerometer_m_s2[{}]"),
        mag=stack(sc, "magnetometer_ga[{}]"),
        ref_i=i[same],
        ref=stack(va, "q[{}]", 4)[same],
        rates=np.stack([va[k] for k in ("rollspeed", "pitchspeed", "yawspeed")], 1)[same],
        params=QParams.from_ulog_parameters(u.initial_parameters),
        boot_s=float(sc["timestamp"][0]) * 1e-6,
    )


def px4_start_state(log: PX4Log) -> tuple[int, np.ndarray, np.ndarray]:
    """(IMU index, attitude, gyro bias) of the Q estimator at its first logged attitude: the bias
    is its published rates minus the low-passed gyro, median over 0.1-1 s after (the bias moves
    by under 0.005 °/s in that second; the first stamps' low-pass state is not known)."""
    p = log.params
    g_lp = lowpass(log.gyr, p.gyr_lp_hz, p.acc_lp_rate_hz, settled=True)
    t_ref = log.t[log.ref_i]
    k = (t_ref > t_ref[0] + 0.1) & (t_ref < t_ref[0] + 1.0)
    bias = np.median(log.rates[k] - g_lp[log.ref_i[k]], axis=0)
    return int(log.ref_i[0]), log.ref[0], bias


def _down(q: np.ndarray) -> np.ndarray:
    """World z seen in the body (the third row of the body-to-world matrix), (N, 3)."""
    w, x, y, z = np.asarray(q).T
    return np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 1)


def _deg(a, b) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, 1), -1.0, 1.0)))


def replica_vs_log(log: PX4Log, params: QParams | None = None, frd: bool = True, **kw) -> dict:
    """The replica started from PX4's state at its first logged attitude, against the log's
    `vehicle_attitude` after it: tilt difference RMS, p95, max (°) overall and RMS per 10 s, and
    the yaw difference's RMS. `frd` False feeds it the FLU samples (a wrong frame, for tests)."""
    p = params or log.params
    s0, q0, b0 = px4_start_state(log)
    flip = 1.0 if frd else FLIP
    kw = {"bias0": b0, **kw}
    q, _ = q_estimator(
        log.t[s0:], log.gyr[s0:] * flip, log.acc[s0:] * flip, log.mag[s0:] * flip, p, q0=q0, **kw
    )
    j = log.ref_i - s0
    tilt = _deg(_down(q[j]), _down(log.ref))

    def yaw(x):
        w, a, b, c = x.T
        return np.arctan2(2 * (w * c + a * b), 1 - 2 * (b * b + c * c))

    dyaw = np.degrees((yaw(q[j]) - yaw(log.ref) + math.pi) % (2 * math.pi) - math.pi)
    tt = log.t[log.ref_i] - log.t[s0]
    per10 = [
        float(np.sqrt(np.mean(tilt[(tt >= a) & (tt < a + 10)] ** 2)))
        for a in np.arange(0, tt[-1], 10.0)
    ]
    return {
        "rms": float(np.sqrt(np.mean(tilt**2))),
        "p95": float(np.percentile(tilt, 95)),
        "max": float(tilt.max()),
        "per10": per10,
        "yaw_rms": float(np.sqrt(np.mean(dyaw**2))),
        "n": len(tilt),
    }


# ----------------------------------------------------------------------------- the model


def _quiet(t: np.ndarray, gyr: np.ndarray, acc: np.ndarray) -> np.ndarray:
    from benchmarks import real_logs as rl

    return rl.quiet_mask(rl.Log("px4", t, gyr, acc))


def noise_densities(t, x, quiet, block_s: float = 1.0) -> np.ndarray:
    """(3,) unit/√Hz: the spread of consecutive `block_s` means inside quiet stretches (their
    difference / √2, so a slow drift drops out) times √block_s."""
    dt = float(np.median(np.diff(t)))
    n = max(round(block_s / dt), 1)
    starts = [s for s in range(0, len(t) - n, n) if quiet[s : s + n].all()]
    means = np.array([x[s : s + n].mean(0) for s in starts])
    consecutive = np.diff(starts) == n
    d = np.diff(means, axis=0)[consecutive] / math.sqrt(2)
    return np.sqrt(np.mean(d**2, axis=0)) * math.sqrt(n * dt)


@dataclass
class Truth:
    """A motion in our frames (body FLU, world ENU): t (N,), q (N, 4), gyr (N, 3) rad/s (the
    true rate, sample k turning t[k-1] → t[k]), acc (N, 3) m/s² (true specific force), mag (N,
    3) gauss (true field)."""

    t: np.ndarray
    q: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray


def truth_from(t, q_true, acc_meas, mag_meas, q_ref_enu, quiet) -> Truth:
    """The motion of `q_true` (our offline estimate), with the log's own low-passed non-gravity
    acceleration and its field (see the module's docstring)."""
    from scipy.signal import butter, filtfilt

    dq = rotation.multiply(rotation.conjugate(q_true[:-1]), q_true[1:])
    w = rotation.to_rotvec(dq) / np.diff(t)[:, None]
    gyr = np.vstack([w[:1], w])
    g = float(np.median(np.linalg.norm(acc_meas[quiet], axis=1)))
    a_world = rotation.rotate(q_true, acc_meas) - g * EZ
    rate = (len(t) - 1) / (t[-1] - t[0])
    b, a = butter(2, 5.0 / (rate / 2))
    a_world = filtfilt(b, a, a_world, axis=0)
    acc = rotation.rotate(rotation.conjugate(q_true), g * EZ + a_world)
    m_world = np.median(rotation.rotate(q_ref_enu[quiet], mag_meas[quiet]), axis=0)
    mag = rotation.rotate(rotation.conjugate(q_true), np.broadcast_to(m_world, (len(t), 3)))
    return Truth(t, q_true, gyr, acc, mag)


@dataclass
class Sensor:
    """Noise densities (3,) of the gyro (rad/s/√Hz), accelerometer (m/s²/√Hz), the magnetometer's
    per-sample 1σ (3,) gauss, the gyro bias (3,) rad/s, constant, or (N, 3) per sample of the
    truth, and the accelerometer-bias prior 1σ m/s², all body FLU."""

    gyr_density: np.ndarray
    acc_density: np.ndarray
    mag_std: np.ndarray
    gyr_bias: np.ndarray
    acc_bias_std: float


def synthesise(truth: Truth, s: Sensor, rng, acc_bias=None, t=None, sl=slice(None)):
    """(gyr, acc, mag) samples of `truth` (rows `sl`) with white noise at the sensor's densities
    on the time base `t` (default truth.t), the gyro bias and `acc_bias` (3,) added."""
    t = truth.t[sl] if t is None else t
    n = len(t)
    dt = float(np.median(np.diff(t)))
    ab = np.zeros(3) if acc_bias is None else acc_bias
    gb = s.gyr_bias if s.gyr_bias.ndim == 1 else s.gyr_bias[sl]
    gyr = truth.gyr[sl] + gb + rng.standard_normal((n, 3)) * s.gyr_density / math.sqrt(dt)
    acc = truth.acc[sl] + ab + rng.standard_normal((n, 3)) * s.acc_density / math.sqrt(dt)
    mag = truth.mag[sl] + rng.standard_normal((n, 3)) * s.mag_std
    return gyr, acc, mag


def _still(truth: Truth, k: int, seconds: float) -> Truth:
    """`seconds` of the truth's sample k held still (the replica's time since boot)."""
    dt = float(np.median(np.diff(truth.t)))
    n = round(seconds / dt)
    rep = lambda x: np.repeat(x[k : k + 1], n, axis=0)  # noqa: E731
    return Truth(np.arange(n) * dt, rep(truth.q), np.zeros((n, 3)), rep(truth.acc), rep(truth.mag))


def run_seed(
    truth: Truth,
    sensor: Sensor,
    params: QParams,
    boot_s: float,
    ref_i,
    seed: int,
    prior: float,
    acc_bias=None,
):
    """One draw on the stamps ref_i: {"causal"/"offline": {"d": (M, 3) ours − replica tilt, "e":
    (M, 3) ours' tilt error, "cov": ours' covariance (M, 3, 3)}, "e_ref": the replica's tilt
    error (M, 3)}. The accelerometer bias is drawn from the sensor's prior, or `acc_bias` (3,)."""
    rng = np.random.default_rng(seed)
    drawn = rng.standard_normal(3) * sensor.acc_bias_std
    acc_bias = drawn if acc_bias is None else np.asarray(acc_bias, float)
    gyr, acc, mag = synthesise(truth, sensor, rng, acc_bias)
    still = _still(truth, 0, boot_s)
    s0 = sensor if sensor.gyr_bias.ndim == 1 else replace(sensor, gyr_bias=sensor.gyr_bias[0])
    bg, ba, bm = synthesise(still, s0, rng, acc_bias)
    t_all = np.concatenate([still.t - still.t[-1] - (truth.t[1] - truth.t[0]), truth.t])
    q_rep = ned_frd_to_enu_flu(
        q_estimator(
            t_all,
            np.vstack([bg, gyr]) * FLIP,
            np.vstack([ba, acc]) * FLIP,
            np.vstack([bm, mag]) * FLIP,
            params,
        )[0][len(still.t) :]
    )
    up_true = rotation.rotate(rotation.conjugate(truth.q[ref_i]), EZ)
    up_ref = rotation.rotate(rotation.conjugate(q_rep[ref_i]), EZ)
    out = {"e_ref": tilt_error(q_rep[ref_i], up_true)}
    for kind in ("causal", "offline"):
        if kind == "causal":
            est = OrientationFilter(acc_bias_unmodelled_std_m_s2=prior).update(truth.t, gyr, acc)
        else:
            est = smooth(truth.t, gyr, acc, acc_bias_unmodelled_std_m_s2=prior)
        q = est.quat[ref_i]
        out[kind] = {
            "d": tilt_error(q, up_ref),
            "e": tilt_error(q, up_true),
            "cov": est.attitude_cov[ref_i],
        }
    return out


def _nees(phi: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Per-sample NEES / dof of the 2 tilt dof."""
    phi, cov = phi[:, :2], cov[:, :2, :2]
    return np.einsum("ni,ni->n", phi, np.linalg.solve(cov, phi[:, :, None])[:, :, 0]) / 2


def _smoothed_second_moment(d: np.ndarray, width: int) -> np.ndarray:
    """d (S, M, 3) over seeds → (M, 2, 2): the seeds' mean of d dᵀ, moving-averaged over `width`
    stamps."""
    m = np.einsum("smi,smj->mij", d[:, :, :2], d[:, :, :2]) / d.shape[0]
    k = np.ones(width) / width
    flat = m.reshape(len(m), 4)
    sm = np.stack([np.convolve(flat[:, c], k, mode="same") for c in range(4)], 1)
    norm = np.convolve(np.ones(len(m)), k, mode="same")[:, None]  # the edges' partial windows
    return (sm / norm).reshape(-1, 2, 2)


def px4_bias_track(log: PX4Log, window_s: float = 5.0) -> np.ndarray:
    """(N, 3) rad/s body FRD: PX4's own gyro-bias estimate (its rates minus the low-passed gyro,
    a centred `window_s` median) at every IMU sample (held before its first and after its last
    stamp)."""
    p = log.params
    g_lp = lowpass(log.gyr, p.gyr_lp_hz, p.acc_lp_rate_hz, settled=True)
    b = log.rates - g_lp[log.ref_i]
    tr = log.t[log.ref_i]
    half = window_s / 2
    lo, hi = np.searchsorted(tr, tr - half), np.searchsorted(tr, tr + half)
    med = np.stack([np.median(b[a:z], axis=0) for a, z in zip(lo, hi, strict=True)])
    return np.stack([np.interp(log.t, tr, med[:, c]) for c in range(3)], 1)


def model(path: Path, seeds=range(16), bias_drift: bool = False) -> dict:
    """Everything the real-log NEES table needs: the replica's validation, the real runs' d and
    covariances, and per (kind, covariance) the observed NEES, the modelled expectation and the
    observed NEES against the modelled E[d dᵀ]. `bias_drift`: the gyro bias follows PX4's own
    estimate through the log (`px4_bias_track`) instead of staying at its first value (a variant
    added after the result, see docs/filter.md)."""
    from benchmarks._nees_ref import _sensor_prior

    log = load(path)
    prior = _sensor_prior(path).std_m_s2
    t = log.t
    gyr, acc, mag = log.gyr * FLIP, log.acc * FLIP, log.mag * FLIP
    ref_enu = ned_frd_to_enu_flu(log.ref)
    up_ref = rotation.rotate(rotation.conjugate(ref_enu), EZ)
    quiet = _quiet(t, gyr, acc)
    real = {}
    for kind in ("causal", "offline"):
        for name, c in (("reported", prior), ("P alone", 0.0)):
            if kind == "causal":
                est = OrientationFilter(acc_bias_unmodelled_std_m_s2=c).update(t, gyr, acc)
            else:
                est = smooth(t, gyr, acc, acc_bias_unmodelled_std_m_s2=c)
            real[(kind, name)] = (tilt_error(est.quat[log.ref_i], up_ref), est.attitude_cov)
    q_off = smooth(t, gyr, acc, acc_bias_unmodelled_std_m_s2=prior).quat
    # the reference at every IMU sample (the nearest stamp at or after it), for the field
    j = np.clip(np.searchsorted(t[log.ref_i], t), 0, len(log.ref_i) - 1)
    q_ref_all = ref_enu[j]
    truth = truth_from(t, q_off, acc, mag, q_ref_all, quiet)
    _, _, b0 = px4_start_state(log)
    m_world = np.median(rotation.rotate(q_ref_all[quiet], mag[quiet]), axis=0)
    mag_res = mag - rotation.rotate(rotation.conjugate(q_ref_all), m_world)
    sensor = Sensor(
        gyr_density=noise_densities(t, gyr, quiet),
        acc_density=noise_densities(t, acc, quiet),
        mag_std=np.std(mag_res[quiet] - np.mean(mag_res[quiet], 0), axis=0),
        # PX4 adds its estimate to the gyro: the sensor's bias is minus it
        gyr_bias=-(px4_bias_track(log) if bias_drift else b0) * FLIP,
        acc_bias_std=prior,
    )
    runs = [run_seed(truth, sensor, log.params, log.boot_s, log.ref_i, s, prior) for s in seeds]
    rate_ref = (len(log.ref_i) - 1) / (t[log.ref_i[-1]] - t[log.ref_i[0]])
    out = {
        "replica": replica_vs_log(log),
        "sensor": sensor,
        "seeds": len(runs),
        "prior": prior,
        "e_ref_rms_deg": float(
            np.degrees(np.sqrt(np.mean([np.mean(r["e_ref"][:, :2] ** 2) for r in runs])))
        ),
        "rows": {},
    }
    for kind in ("causal", "offline"):
        d_sim = np.stack([r[kind]["d"] for r in runs])
        e_sim = np.stack([r[kind]["e"] for r in runs])
        e_ref = np.stack([r["e_ref"] for r in runs])
        c_model = _smoothed_second_moment(d_sim, max(round(rate_ref), 1))
        corr = float(
            np.sum(e_sim[..., :2] * e_ref[..., :2])
            / math.sqrt(np.sum(e_sim[..., :2] ** 2) * np.sum(e_ref[..., :2] ** 2))
        )
        sim_self = float(np.mean([np.mean(_nees(r[kind]["e"], r[kind]["cov"])) for r in runs]))
        for name in ("reported", "P alone"):
            d_real, cov = real[(kind, name)]
            c = cov[log.ref_i]
            observed = float(np.mean(_nees(d_real, c)))
            expected = float(np.mean([np.mean(_nees(d, c)) for d in d_sim]))
            out["rows"][(kind, name)] = {
                "observed": observed,
                "expected": expected,
                "ratio": observed / expected,
            }
        d_real = real[(kind, "reported")][0]
        t_ref = t[log.ref_i] - t[log.ref_i[0]]
        out["segments"] = [a for a in range(0, int(t_ref[-1]) + 1, 5)]
        out[("per5", kind)] = [
            (
                np.degrees(np.sqrt(np.mean(d_real[k, :2] ** 2, axis=0))),
                np.degrees(np.sqrt(np.mean(d_sim[:, k, :2] ** 2, axis=(0, 1)))),
            )
            for k in ((t_ref >= a) & (t_ref < a + 5) for a in out["segments"])
        ]
        out["rows"][(kind, "model")] = {
            "observed_vs_model": float(np.mean(_nees(d_real, c_model))),
            "d_rms_real_deg": float(np.degrees(np.sqrt(np.mean(d_real[:, :2] ** 2)))),
            "d_rms_sim_deg": float(np.degrees(np.sqrt(np.mean(d_sim[..., :2] ** 2)))),
            "e_rms_sim_deg": float(np.degrees(np.sqrt(np.mean(e_sim[..., :2] ** 2)))),
            "corr_ours_ref": corr,
            "sim_nees_vs_truth": sim_self,
        }
    return out


def _fmt(v: float) -> str:
    return f"{v:#.3g}" if 0.5 <= v <= 2.0 else f"**{v:#.3g}**"


def report(path: Path, seeds=range(16), p_plus_sref: dict | None = None) -> str:
    """The PX4 log's NEES table against PX4's attitude: observed, the model's expectation and
    their ratio (reported covariance, P alone), the old P + σ_ref figure (`p_plus_sref`:
    {"causal": x, "offline": y, "sref_deg": s}, from `_nees_ref.real_report`), the observed NEES
    against the model's E[d dᵀ], the same with the drifting gyro bias, and the model's parts."""
    res = {False: model(path, seeds), True: model(path, seeds, bias_drift=True)}
    m = res[False]
    rep, sen = m["replica"], m["sensor"]
    per10 = ", ".join(f"{v:.4f}" for v in rep["per10"])
    out = [
        f"\nPX4 sample log, tilt NEES per dof against PX4's attitude (its Q estimator), and what it "
        f"should be: the model (benchmarks/_nees_q.py) runs ours and a replica of the Q estimator "
        f"on {m['seeds']} synthesised recordings of this log's motion with its noise and biases; "
        "expected = mean dᵀ Σ⁻¹ d / 2 over the seeds' d = ours − replica, Σ the real run's; "
        "bold: outside [0.5, 2]. Pre-registered model: the gyro bias constant (PX4's estimate at "
        "the start). Variant added after that result: the gyro bias following PX4's estimate "
        "through the log.\n",
        "| row | causal | offline |",
        "| --- | --- | --- |",
    ]

    def row(label, drift, name, key, fmt="{:#.3g}"):
        cells = []
        for kind in ("causal", "offline"):
            v = res[drift]["rows"][(kind, name)][key]
            cells.append(_fmt(v) if fmt == "range" else fmt.format(v))
        out.append(f"| {label} | " + " | ".join(cells) + " |")

    labels = ((False, "constant bias"), (True, "drifting bias"))
    for name, label in (("reported", "reported covariance"), ("P alone", "P alone")):
        row(f"{label}: observed", False, name, "observed")
        for drift, lab in labels:
            row(f"{label}: expected ({lab})", drift, name, "expected")
            row(f"{label}: observed / expected ({lab})", drift, name, "ratio", "range")
    if p_plus_sref:
        cells = " | ".join(_fmt(p_plus_sref[k]) for k in ("causal", "offline"))
        out.append(
            f"| P + the old σ_ref ({p_plus_sref['sref_deg']:.3f}° per axis, quiet): observed | "
            f"{cells} |"
        )
    for drift, lab in labels:
        row(
            f"observed against the model's E[d dᵀ] ({lab})",
            drift,
            "model",
            "observed_vs_model",
            "range",
        )
    row("d RMS per axis °: real", False, "model", "d_rms_real_deg", "{:.3f}")
    for drift, lab in labels:
        row(f"d RMS per axis °: model ({lab})", drift, "model", "d_rms_sim_deg", "{:.3f}")
    row(
        "model: ours' error RMS per axis ° (constant bias)",
        False,
        "model",
        "e_rms_sim_deg",
        "{:.3f}",
    )
    row(
        "model: correlation of ours' and the replica's errors",
        False,
        "model",
        "corr_ours_ref",
        "{:.2f}",
    )
    row(
        "model: ours' NEES against the model's truth (reported Σ)",
        False,
        "model",
        "sim_nees_vs_truth",
        "{:.2f}",
    )
    out += [
        "\nWhere d differs: RMS of d per axis (x / y, °) per 5 s of the log, real and modelled "
        "(constant bias / drifting bias), causal:\n",
        "| from s | real | model, constant bias | model, drifting bias |",
        "| --- | --- | --- | --- |",
    ]
    for j, a in enumerate(m["segments"]):
        real_d, sim_c = m[("per5", "causal")][j]
        sim_d = res[True][("per5", "causal")][j][1]
        xy = lambda v: f"{v[0]:.3f} / {v[1]:.3f}"  # noqa: E731
        out.append(f"| {a} | {xy(real_d)} | {xy(sim_c)} | {xy(sim_d)} |")
    out.append(
        f"\nThe model's parts: the replica against the log's `vehicle_attitude` ({rep['n']} stamps, "
        f"from PX4's state at its first): tilt RMS {rep['rms']:.4f}°, p95 {rep['p95']:.4f}°, max "
        f"{rep['max']:.3f}°, per 10 s {per10}; yaw RMS {rep['yaw_rms']:.3f}°. The replica's own "
        f"tilt error in the model: RMS {m['e_ref_rms_deg']:.3f}° per axis (its quiet figure on "
        "the real log was the old σ_ref). Noise densities (quiet 1 s means): gyro "
        + " / ".join(f"{math.degrees(v):.4f}" for v in sen.gyr_density)
        + " °/s/√Hz, accelerometer "
        + " / ".join(f"{1e3 * v:.2f}" for v in sen.acc_density)
        + " mm/s²/√Hz; gyro bias "
        + " / ".join(f"{math.degrees(v):.3f}" for v in sen.gyr_bias)
        + f" °/s; accelerometer-bias prior {m['prior']:.4f} m/s² per axis."
    )
    return "\n".join(out)
