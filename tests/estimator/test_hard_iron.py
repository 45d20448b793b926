"""The online hard-iron estimate against exact truth: synthetic recordings with a body-fixed offset
(0.3-3x the Earth field, random directions) and a near-identity soft iron added to the magnetometer."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import OrientationFilter, smooth
from estimator.filter import HARD_IRON_DEFAULT
from estimator.hard_iron import HardIronEstimator
from replay import synthetic


def _with_iron(rec, ratio, seed, soft=0.01):
    """(mag, true hard iron (3,)): m' = S m + h, h = ratio × Earth field in a random direction."""
    rng = np.random.default_rng([99, seed])
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    e = soft * rng.standard_normal((3, 3))
    s = np.eye(3) + 0.5 * (e + e.T)
    h = ratio * synthetic.MAG_FIELD_UT * d
    # the sensor's own offset (the generator's mag bias) is part of the hard iron too
    return rec.mag @ s.T + h, s @ rec.meta["truth"]["mag_bias_ut"][-1] + h


def _restored_from_the_first(slow, numbers):
    """(estimator, one restored from its state cut to the first `numbers` numbers as an older
    release saved it, mag): both after the first 3000 samples of `slow` with a 1.5x magnet."""
    mag, _ = _with_iron(slow, 1.5, 1)
    hi = HardIronEstimator()
    hi.update(slow.t[:3000], slow.gyr[:3000], mag[:3000], slow.acc[:3000])
    old = hi.state
    old["vector"] = old["vector"][:numbers]
    back = HardIronEstimator()
    back.load_state(json.loads(json.dumps(old)))
    return hi, back, mag


def _after_first_turn(rec):
    w = rec.meta["truth"]["angular_velocity_rad_s"]
    dt = np.diff(rec.t, prepend=rec.t[0])
    return np.cumsum(np.linalg.norm(w, axis=1) * dt) >= 2 * np.pi


def _heading_rmse_deg(q, q_true, mask):
    # scipy as the oracle: the error rotation's yaw part, BROAD's heading metric 2 atan|e_z / e_w|
    e = (Rotation.from_quat(q[mask][:, [1, 2, 3, 0]]) * Rotation.from_quat(
        q_true[mask][:, [1, 2, 3, 0]]).inv()).as_quat()  # fmt: skip
    return float(np.degrees(np.sqrt(np.mean((2 * np.arctan(e[:, 2] / e[:, 3])) ** 2))))


@pytest.fixture(scope="module")
def slow():
    return synthetic.generate("slow-rotation", seed=1)


@pytest.mark.parametrize("ratio,seed", [(0.3, 0), (1.5, 1), (3.0, 2)])
def test_heading_converges_after_the_first_turn(slow, ratio, seed):
    mag, h_true = _with_iron(slow, ratio, seed)
    mask = _after_first_turn(slow)
    est = OrientationFilter(hard_iron=True).update(slow.t, slow.gyr, slow.acc, mag)
    assert _heading_rmse_deg(est.quat, slow.quat, mask) < 3.0
    # without the estimate the same recording is tens of degrees off
    off = OrientationFilter(hard_iron=False).update(slow.t, slow.gyr, slow.acc, mag)
    assert _heading_rmse_deg(off.quat, slow.quat, mask) > 10.0
    # the estimate: within 3 of its 1σ (which carries the soft iron it does not model), and a
    # few percent of the field at most
    err = est.mag_hard_iron[-1] - h_true
    std = est.mag_hard_iron_std[-1]
    assert np.all(np.abs(err) < 3 * std), (err, std)
    assert np.linalg.norm(err) < 0.06 * synthetic.MAG_FIELD_UT
    assert np.all(std < 0.03 * synthetic.MAG_FIELD_UT)


@pytest.mark.parametrize("scenario", ["fast-rotation", "translation"])
def test_the_reported_sigma_covers_the_soft_iron_bias(scenario):
    # 2% soft iron biases h by about 1 µT and does not average away: before the consider term
    # the 1σ shrank to 0.04 µT on fast rotation (err/σ ~20). Over seeds and magnets, every axis
    # within 3σ at the end, and the mean squared err/σ after the first turn not above 3
    for seed, ratio in [(0, 0.3), (1, 1.5), (2, 3.0)]:
        rec = synthetic.generate(scenario, seed=seed)
        mag, h_true = _with_iron(rec, ratio, seed, soft=0.02)
        hi = HardIronEstimator()
        out = hi.update(rec.t, rec.gyr, mag, rec.acc)
        z = np.abs(out.h - h_true) / out.std
        assert np.all(z[-1] < 3.0), (seed, z[-1], out.h[-1] - h_true, out.std[-1])
        assert np.mean(z[_after_first_turn(rec)] ** 2) < 3.0
        # and still sharp: no wider than the soft iron's own share, plus what P has left
        assert np.all(out.std[-1] < 0.03 * synthetic.MAG_FIELD_UT)


def test_while_the_prior_is_kept_its_sigma_carries_its_distance_from_the_estimate(slow):
    # no magnet: the prior (0) stays in use, the sensor's own few-µT offset is not corrected.
    # The 1σ reported for that 0 must cover the offset it leaves, as the estimate sees it
    mag = slow.mag
    h_true = slow.meta["truth"]["mag_bias_ut"][-1]
    hi = HardIronEstimator()
    out = hi.update(slow.t, slow.gyr, mag, slow.acc)
    assert hi.status["heading_resets"] == 0
    np.testing.assert_array_equal(out.h[-1], 0.0)
    assert np.linalg.norm(h_true) > 2.0  # the case is not trivial
    assert np.all(np.abs(out.h[-1] - h_true) < 3 * out.std[-1]), (h_true, out.std[-1])


def test_offline_uses_the_whole_log(slow):
    mag, h_true = _with_iron(slow, 1.5, 3)
    est = smooth(slow.t, slow.gyr, slow.acc, mag, hard_iron=True)
    # the constant offset found over the whole log applies from the first sample
    assert _heading_rmse_deg(est.quat, slow.quat, slow.movement) < 3.0
    assert np.ptp(est.mag_hard_iron, axis=0).max() == 0.0
    assert np.linalg.norm(est.mag_hard_iron[0] - h_true) < 0.06 * synthetic.MAG_FIELD_UT


def test_only_vertical_turns_leave_the_vertical_component_unknown():
    # a ground robot: turns about z only. h's horizontal part (what heading needs) is found;
    # the vertical part keeps its prior 1σ
    t = np.arange(0, 40, 0.01)
    yaw = 0.8 * t  # rad
    q_true = Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0]))
    m_w = synthetic.MAG_WORLD_UT
    h = np.array([30.0, -20.0, 40.0])
    rng = np.random.default_rng(5)
    mag = q_true.inv().apply(m_w) + h + 0.3 * rng.standard_normal((t.size, 3))
    gyr = np.tile([0.0, 0.0, 0.8], (t.size, 1))
    acc = np.tile([0.0, 0.0, 9.81], (t.size, 1))
    hi = HardIronEstimator()
    out = hi.update(t, gyr, mag, acc)
    assert np.all(np.abs(out.h[-1, :2] - h[:2]) < 3 * out.std[-1, :2])
    assert np.all(out.std[-1, :2] < 0.5)
    assert out.std[-1, 2] > 20.0  # unobservable: still near its prior (2 × the first norm)
    assert hi.converged


def test_world_disturbances_still_rejected():
    # the disturbance scenario without a magnet: no worse than the filter without the estimate
    scores = []
    for seed in range(3):
        rec = synthetic.generate("magnetic-disturbance", seed=seed)
        mask = _after_first_turn(rec)
        on = OrientationFilter(hard_iron=True).update(rec.t, rec.gyr, rec.acc, rec.mag)
        off = OrientationFilter(hard_iron=False).update(rec.t, rec.gyr, rec.acc, rec.mag)
        scores.append((_heading_rmse_deg(on.quat, rec.quat, mask),
                       _heading_rmse_deg(off.quat, rec.quat, mask)))  # fmt: skip
    on, off = np.mean(scores, axis=0)
    assert on <= off * 1.1 + 0.2, scores


def test_chunks_state_and_status(slow):
    mag, _ = _with_iron(slow, 1.5, 1)
    one = OrientationFilter(hard_iron=True).update(slow.t, slow.gyr, slow.acc, mag)
    f = OrientationFilter(hard_iron=True)
    parts = []
    cuts = [0, 17, 1000, 2500, 2501, 7000, len(slow)]
    for a, b in itertools.pairwise(cuts):
        if b == 7000:  # save and restore through JSON mid-way
            f = OrientationFilter.from_state(json.loads(json.dumps(f.state)))
        parts.append(f.update(slow.t[a:b], slow.gyr[a:b], slow.acc[a:b], mag[a:b]))
    for name in ("quat", "mag_hard_iron", "mag_hard_iron_std"):
        got = np.concatenate([getattr(p, name) for p in parts])
        np.testing.assert_allclose(got, getattr(one, name), rtol=0, atol=1e-9)
    h, _ = f.mag_hard_iron
    np.testing.assert_array_equal(h, one.mag_hard_iron[-1])
    st = f.hard_iron.status
    assert st["converged"] and st["heading_resets"] >= 1 and len(st["h"]) == 3
    assert f.state["hard_iron"] is not None
    assert OrientationFilter().state["hard_iron"] is not None  # on by default (docs/filter.md)
    assert OrientationFilter(hard_iron=False).update(slow.t[:5], slow.gyr[:5], slow.acc[:5],
                                                     mag[:5]).mag_hard_iron is None  # fmt: skip


def test_seeded_by_a_calibration(slow):
    from estimator.calibration.models import Calibration

    mag, h_true = _with_iron(slow, 1.5, 2, soft=0.0)
    cal = Calibration(mag_hard_iron_ut=h_true, mag_soft_iron=np.eye(3),
                      sigma={"mag_hard_iron_ut": np.full(3, 0.2)})  # fmt: skip
    f = OrientationFilter(calibration=cal, hard_iron=True)
    est = f.update(slow.t, slow.gyr, slow.acc, mag)
    # the prior is right from the start: heading is right before the first turn as well
    assert _heading_rmse_deg(est.quat, slow.quat, slow.movement) < 3.0
    np.testing.assert_allclose(est.mag_hard_iron[0], h_true, atol=1e-9)
    # the calibration's 0.2 µT (raised to 1% of the field) beside the soft iron's consider term
    assert np.all(
        est.mag_hard_iron_std[0] <= np.hypot(0.5, 0.02 * np.linalg.norm(mag[0] - h_true)) + 1e-9
    )
    # the same prior for samples calibrated elsewhere (daemon, orient replay --calibration)
    g = OrientationFilter(hard_iron=True)
    g.seed_hard_iron(cal)
    out = g.update(slow.t[:10], slow.gyr[:10], slow.acc[:10], mag[:10] - h_true)
    np.testing.assert_allclose(
        out.mag_hard_iron_std[0], np.hypot(0.5, 0.02 * np.linalg.norm(mag[0] - h_true)), atol=1e-9
    )


@pytest.mark.parametrize(
    "state,match",
    [
        ({"params": {}, "vector": [0.0] * 3}, "length"),
        ({"params": {"gate": -1.0}, "vector": [0.0] * 84}, "gate"),
        ({"params": {"nope": 1.0}, "vector": [0.0] * 84}, "nope"),
        ({"vector": []}, "params"),
    ],
)
def test_bad_state_is_refused_with_one_line(state, match):
    with pytest.raises(ValueError, match=match):
        HardIronEstimator().load_state(state)
    with pytest.raises(TypeError, match="hard_iron"):
        OrientationFilter(hard_iron="yes")


@pytest.mark.parametrize(
    "scenario,seed,ratio",
    [
        # a ground robot: the velocity states integrated with the old heading pulled the retaken
        # heading back (52° off for 20 s; 11.7° RMSE after the first turn)
        ("translation", 1, 3.0),
        # the converged retake fell inside a world-fixed disturbance and made it the reference
        ("magnetic-disturbance", 0, 3.0),
        # the first block after the retake summed samples corrected by the prior (fast turns)
        ("fast-rotation", 0, 1.5),
    ],
)
def test_a_heading_retake_holds(scenario, seed, ratio):
    # the benchmark's own magnet (benchmarks/hard_iron.py: 2% soft iron), exact truth
    rec = synthetic.generate(scenario, seed=seed)
    rng = np.random.default_rng([7013, seed, int(ratio * 1000)])
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    e = 0.02 * rng.standard_normal((3, 3))
    mag = rec.mag @ (np.eye(3) + 0.5 * (e + e.T)).T + ratio * synthetic.MAG_FIELD_UT * d
    f = OrientationFilter(hard_iron=True)
    est = f.update(rec.t, rec.gyr, rec.acc, mag)
    assert f.hard_iron.status["heading_resets"] >= 1
    assert _heading_rmse_deg(est.quat, rec.quat, _after_first_turn(rec)) < 3.0


def test_a_state_saved_before_the_retake_clock_loads(slow):
    # states saved before the estimator counted the time since its last re-take of f (82 numbers)
    # load as "never re-took", and carry on as a fresh estimator would from that state. Cut from
    # a state of today, the 82 numbers also lose the rotation integrated since the last sample
    # taken into the sums (at most 9 ms of gyro; a state of that release had none pending):
    # h agrees to 1e-4 of its size (8e-4 µT of 67 µT here)
    hi, back, mag = _restored_from_the_first(slow, 82)
    a = hi.update(slow.t[3000:], slow.gyr[3000:], mag[3000:], slow.acc[3000:])
    b = back.update(slow.t[3000:], slow.gyr[3000:], mag[3000:], slow.acc[3000:])
    np.testing.assert_allclose(b.h, a.h, rtol=0, atol=1e-4 * np.abs(a.h).max())


def test_a_state_saved_before_the_pending_rotation_loads(slow):
    # 129 numbers (before the rotation vector pending between summed samples and the block's
    # norm sums): nothing pending, the open block's norm sums empty (its block skipped by the
    # norm test), the rest as saved
    hi, back, mag = _restored_from_the_first(slow, 129)
    np.testing.assert_array_equal(back.h, hi.h)
    a = hi.update(slow.t[3000:], slow.gyr[3000:], mag[3000:], slow.acc[3000:])
    b = back.update(slow.t[3000:], slow.gyr[3000:], mag[3000:], slow.acc[3000:])
    assert back.detected == hi.detected
    np.testing.assert_allclose(b.h, a.h, rtol=0, atol=1e-4 * np.abs(a.h).max())


def test_the_norm_test_holds_in_fast_turns_with_long_blocks():
    # the norm test compares |m − h| over blocks. Taken from the rotated block mean
    # ȳ = f_0 + A h (A the block's mean rotation, far from I when it turns fast) it varied with
    # orientation as much as a magnet makes |m| vary, and at 250 °/s with 0.2 s blocks no magnet
    # was ever declared (heading 36-146° off on seeds 4, 5 and 7); from the samples' own norms
    # it holds for any block length
    for seed in (4, 5, 7):
        rec = synthetic.generate("fast-rotation", seed=seed)
        mag, h_true = _with_iron(rec, 1.5, seed)
        f = OrientationFilter(hard_iron={"period_s": 0.2})
        est = f.update(rec.t, rec.gyr, rec.acc, mag)
        assert f.hard_iron.detected, seed
        assert np.linalg.norm(est.mag_hard_iron[-1] - h_true) < 5.0, seed
        assert _heading_rmse_deg(est.quat, rec.quat, _after_first_turn(rec)) < 3.0, seed


def test_a_ground_robot_keeps_the_vertical_it_cannot_learn():
    # turning about the vertical only, h's vertical part is not observable and the estimate of it
    # wanders with the field's random walk (only f + h is seen). Subtracted as it wandered, it
    # moved the corrected field's norm and dip and the filter held the heading off as disturbed
    # (seed 2: 14° after the first turn); the offset in use keeps it as at the last retake
    rec = synthetic.generate("ground-hard-soft-iron", seed=2)
    f = OrientationFilter(hard_iron=True)
    est = f.update(rec.t, rec.gyr, rec.acc, rec.mag)
    after = rec.t >= rec.meta["first_turn_end_s"]
    assert _heading_rmse_deg(est.quat, rec.quat, after) < 3.0
    assert np.mean(est.mag_disturbed[after]) < 0.2
    # the vertical stays unknown, and its 1σ says so; the horizontal is found
    err = est.mag_hard_iron[-1] - rec.meta["truth"]["mag_offset_ut"][-1]
    assert np.all(np.abs(err[:2]) < 3 * est.mag_hard_iron_std[-1, :2])
    assert est.mag_hard_iron_std[-1, 2] > abs(err[2]) / 3


@pytest.mark.parametrize("ratio,seed", [(0.3, 0), (3.0, 2)])
def test_a_magnet_on_the_robot_is_declared_and_learned(slow, ratio, seed):
    # the estimate declares the magnet (the size and norm tests pass), and heading converges
    # after the first turn, causal and offline (the offset is used over the whole log)
    mag, h_true = _with_iron(slow, ratio, seed)
    mask = _after_first_turn(slow)
    f = OrientationFilter(hard_iron=True)
    est = f.update(slow.t, slow.gyr, slow.acc, mag)
    assert f.hard_iron.detected and f.hard_iron.whole_log_offset
    assert _heading_rmse_deg(est.quat, slow.quat, mask) < 3.0
    sm = smooth(slow.t, slow.gyr, slow.acc, mag, hard_iron=True)
    assert _heading_rmse_deg(sm.quat, slow.quat, mask) < 3.0
    assert np.linalg.norm(est.mag_hard_iron[-1] - h_true) < 0.06 * synthetic.MAG_FIELD_UT


@pytest.mark.parametrize("seed", range(4))
def test_an_inhomogeneous_field_is_no_magnet(seed):
    # the body walked through metres of a field with a 2-6 µT/m gradient, no magnet on it:
    # the field seen in the body changes with place, which an offset estimate partly absorbs
    # (before, a "magnet" was declared on every seed). Not declared, the output is the
    # filter's without the estimate, sample for sample, causal and offline
    rec = synthetic.generate("inhomogeneous-field", seed=seed)
    f = OrientationFilter(hard_iron=True)
    on = f.update(rec.t, rec.gyr, rec.acc, rec.mag)
    assert not f.hard_iron.detected and f.hard_iron.status["heading_resets"] == 0
    off = OrientationFilter(hard_iron=False).update(rec.t, rec.gyr, rec.acc, rec.mag)
    np.testing.assert_array_equal(on.quat, off.quat)
    np.testing.assert_array_equal(on.mag_hard_iron, 0.0)
    np.testing.assert_array_equal(
        smooth(rec.t, rec.gyr, rec.acc, rec.mag, hard_iron=True).quat,
        smooth(rec.t, rec.gyr, rec.acc, rec.mag, hard_iron=False).quat,
    )


def test_the_norm_test_tells_a_magnet_from_a_field_that_changes_with_place(slow):
    # the statistic behind the detection: the variance of |m − h|² over the accepted blocks
    # against that of |m − h₀|². A magnet's offset is what makes |m| change with orientation,
    # so subtracting it collapses the spread; in an inhomogeneous field it does not
    mag, _ = _with_iron(slow, 0.3, 0)
    hi = HardIronEstimator()
    hi.update(slow.t, slow.gyr, mag, slow.acc)
    assert hi.norm_ratio < 0.05 and hi.whole_log_offset
    rec = synthetic.generate("inhomogeneous-field", seed=1)
    hi = HardIronEstimator()
    hi.update(rec.t, rec.gyr, rec.mag, rec.acc)
    assert hi.norm_ratio > 0.25 and not hi.whole_log_offset


def test_a_state_without_the_estimators_key_continues_at_the_default(slow):
    # a filter state of an earlier release has no "hard_iron" key when it ran without one: it
    # loads with the default (on: a fresh estimate, which changes nothing until it declares a
    # magnet) and continues as the filter it came from; a state saved now says None when off,
    # and carries the estimate when on
    f = OrientationFilter(hard_iron=False)
    f.update(slow.t[:3000], slow.gyr[:3000], slow.acc[:3000], slow.mag[:3000])
    old = json.loads(json.dumps(f.state))
    assert old.pop("hard_iron") is None
    g = OrientationFilter.from_state(old)
    assert HARD_IRON_DEFAULT and g.hard_iron is not None
    a = f.update(slow.t[3000:], slow.gyr[3000:], slow.acc[3000:], slow.mag[3000:])
    b = g.update(slow.t[3000:], slow.gyr[3000:], slow.acc[3000:], slow.mag[3000:])
    np.testing.assert_array_equal(b.quat, a.quat)
    on = OrientationFilter(hard_iron=True)
    on.update(slow.t[:3000], slow.gyr[:3000], slow.acc[:3000], slow.mag[:3000])
    back = OrientationFilter.from_state(json.loads(json.dumps(on.state)))
    assert back.hard_iron is not None and back.state == json.loads(json.dumps(on.state))


def test_a_state_saved_before_the_norm_test_loads(slow):
    # 89 numbers (before the norm test's moments): the moments start empty, the rest as saved
    hi, back, mag = _restored_from_the_first(slow, 89)
    np.testing.assert_array_equal(back.h, hi.h)
    assert back.norm_ratio == 1.0  # no spread on record yet
    out = back.update(slow.t[3000:], slow.gyr[3000:], mag[3000:], slow.acc[3000:])
    assert np.all(np.isfinite(out.h)) and back.detected == hi.detected
