"""Honest uncertainty: attitude NEES against the exact truth of synthetic recordings, the full
world covariance, and the unobservable heading of 6D (issue 12 item 3, issue 14 item 2)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import OrientationFilter, smooth
from replay import synthetic
from replay.metrics import attitude_nees

SCENARIOS = ("static", "slow-rotation", "fast-rotation", "translation", "vibration", "gimbal-lock")
SEEDS = (0, 1, 2, 3)  # the sensor's constant errors are drawn per seed: NEES is judged on the mean


def _world_error(q_est, q_ref):
    """φ with q_ref = Exp(φ) ⊗ q_est, by scipy (the oracle for our metric)."""
    e = (
        Rotation.from_quat(q_ref[:, [1, 2, 3, 0]])
        * Rotation.from_quat(q_est[:, [1, 2, 3, 0]]).inv()
    )
    return e.as_rotvec()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_attitude_nees_within_a_factor_two(scenario):
    """Mean NEES per dof over 4 seeds, last 5/6 of 60 s, in [0.5, 2]: 9D on all 3 dof, 6D on the
    2 tilt dof (its heading is unobservable; its variance is capped, tested below); causal and
    smoother. Also: no sample has an error beyond 3x its 1σ along the error's direction for
    more than 1 % of the time."""
    per = {k: [] for k in ("9c", "9s", "6c", "6s")}
    for seed in SEEDS:
        rec = synthetic.generate(scenario, seed=seed, duration_s=60)
        keep = rec.t >= rec.t[0] + (rec.t[-1] - rec.t[0]) / 6
        for mag, tag in ((rec.mag, "9"), (None, "6")):
            for est, kind in (
                (OrientationFilter().update(rec.t, rec.gyr, rec.acc, mag), "c"),
                (smooth(rec.t, rec.gyr, rec.acc, mag), "s"),
            ):
                nees, dof = attitude_nees(
                    est.quat, rec.quat, est.attitude_cov, tilt_only=mag is None
                )
                per[tag + kind].append(np.nanmean(nees[keep]) / dof)
                if seed == 0 and tag == "9":  # the metric against scipy's error vector
                    phi = _world_error(est.quat[keep], rec.quat[keep])
                    c = est.attitude_cov[keep]
                    ref = np.einsum("ni,ni->n", phi, np.linalg.solve(c, phi[:, :, None])[:, :, 0])
                    np.testing.assert_allclose(nees[keep], ref, rtol=1e-6)
                    along = np.einsum("ni,nij,nj->n", phi, c, phi) / np.einsum("ni,ni->n", phi, phi)
                    err = np.linalg.norm(phi, axis=1)
                    beyond = err > 3 * np.sqrt(along)
                    assert beyond.mean() < 0.01, (kind, beyond.mean())
                    # an error of 10° never comes with a 1σ (along it) under 3°
                    assert not np.any((err > np.radians(10)) & (np.sqrt(along) < np.radians(3)))
    means = {k: float(np.mean(v)) for k, v in per.items()}
    for k, m in means.items():
        assert 0.5 <= m <= 2.0, (scenario, k, means, per)


@pytest.mark.parametrize("scenario", ["static", "slow-rotation", "translation", "gimbal-lock"])
def test_6d_heading_sigma_grows_and_9d_does_not(scenario):
    """Without a magnetometer the heading is unobservable: its variance (world z, the full
    covariance's [2, 2]) never shrinks and grows over 2 minutes, up to heading_var_max_rad2;
    with one it stays bounded. Causal and smoother."""
    rec = synthetic.generate(scenario, seed=1, duration_s=120)
    ks = np.searchsorted(rec.t, np.arange(20.0, 120.0, 10.0))
    for est in (
        OrientationFilter().update(rec.t, rec.gyr, rec.acc),
        smooth(rec.t, rec.gyr, rec.acc),
    ):
        zz = est.attitude_cov[ks, 2, 2]
        assert np.all(np.diff(zz) >= -1e-12 * zz[1:]), zz  # never shrinks
        grow = 2.0 if scenario != "static" else 1.5  # still: the gyro's white noise only
        assert np.sqrt(zz[-1]) > grow * np.sqrt(zz[0]), np.degrees(np.sqrt(zz))
    capped = OrientationFilter(heading_var_max_rad2=np.radians(0.2) ** 2)
    zz = capped.update(rec.t, rec.gyr, rec.acc).attitude_cov[:, 2, 2]
    assert np.nanmax(zz) <= np.radians(0.2) ** 2 * (1 + 1e-9)
    for est in (
        OrientationFilter().update(rec.t, rec.gyr, rec.acc, rec.mag),
        smooth(rec.t, rec.gyr, rec.acc, rec.mag),
    ):
        zz = est.attitude_cov[ks, 2, 2]
        assert zz[-1] < 1.5 * zz[0], np.degrees(np.sqrt(zz))  # the magnetometer holds it


def test_rest_gate_keeps_a_turns_start_out_of_the_bias():
    """synthetic translation seed 3: its one short rest ends as a turn about the vertical starts,
    which the rest detector passes for 0.2 s; with the zero-rate update's gate (rest_gate, on by
    default) those blocks are down-weighted, the z bias ends within 0.05 °/s of the truth and the
    6D heading stays within 3σ over 120 s (without it, a gate of 1e12: 0.155 °/s off, 17.7°
    against 1°)."""
    rec = synthetic.generate("translation", seed=3, duration_s=120)
    for gate, ok in ((25.0, True), (1e12, False)):
        est = OrientationFilter(rest_gate=gate).update(rec.t, rec.gyr, rec.acc)
        e = (
            Rotation.from_quat(rec.quat[:, [1, 2, 3, 0]])
            * Rotation.from_quat(est.quat[:, [1, 2, 3, 0]]).inv()
        )
        drift = e.as_rotvec()[:, 2] - e.as_rotvec()[0, 2]  # world z, from where it started
        within = abs(drift[-1]) < 3 * np.sqrt(est.attitude_cov[-1, 2, 2])
        bias_ok = abs(est.gyro_bias[-1, 2] - rec.gyro_bias[-1, 2]) < np.radians(0.05)
        assert within == ok and bias_ok == ok, (gate, np.degrees(drift[-1]))
