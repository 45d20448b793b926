"""The magnet scenarios: a hard and soft iron fixed to the robot, recorded with exact truth.

scipy's Rotation is the oracle for every rotation; the Earth field is the documented one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.spatial.transform import Rotation

from replay import synthetic as syn

IDEAL = syn.SensorModel.ideal()
EARTH_UT = np.array([0.0, 49.0 * np.cos(np.radians(60)), -49.0 * np.sin(np.radians(60))])
MAGNETS = ("hard-iron", "hard-soft-iron", "ground-hard-iron", "ground-hard-soft-iron")
GROUND = ("ground-hard-iron", "ground-hard-soft-iron")


def as_scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def heading_unwrapped_deg(q: np.ndarray) -> np.ndarray:
    """Azimuth of the body x axis in the world (ENU), unwrapped, degrees."""
    x = as_scipy(q).apply([1.0, 0.0, 0.0])
    return np.degrees(np.unwrap(np.arctan2(x[:, 1], x[:, 0])))


@pytest.mark.parametrize("scenario", MAGNETS)
def test_ideal_magnetometer_is_the_earth_field_through_the_recorded_magnet(scenario):
    rec = syn.generate(scenario, seed=4, sensor=IDEAL)
    truth = rec.meta["truth"]
    h, s = truth["mag_hard_iron_ut"], truth["mag_soft_iron"]
    earth_body = as_scipy(rec.quat).inv().apply(EARTH_UT)
    np.testing.assert_allclose(rec.mag, earth_body @ s.T + h, atol=1e-9)
    # an ideal magnetometer has no gain error: what an estimator sees is the magnet itself
    np.testing.assert_allclose(truth["mag_offset_ut"], np.broadcast_to(h, rec.mag.shape))
    np.testing.assert_allclose(truth["mag_distortion"], s, atol=1e-15)


@pytest.mark.parametrize("scenario", MAGNETS)
def test_typical_magnetometer_is_distortion_times_earth_plus_offset_to_its_noise(scenario):
    sensor = syn.SensorModel()
    rec = syn.generate(scenario, seed=5, sensor=sensor)
    truth = rec.meta["truth"]
    earth_body = as_scipy(rec.quat).inv().apply(EARTH_UT)
    resid = rec.mag - (earth_body @ truth["mag_distortion"].T + truth["mag_offset_ut"])
    noise_std = sensor.mag_noise_density_ut_sqrt_hz * np.sqrt(rec.rate_hz)
    quantum_std = sensor.mag_resolution_ut / np.sqrt(12)
    expected = np.hypot(noise_std, quantum_std)
    np.testing.assert_allclose(resid.std(axis=0), expected, rtol=0.1)
    assert np.abs(resid.mean(axis=0)).max() < 0.05
    # the offset is far from what the sensor's own calibrated residual (2 µT) would be
    assert np.linalg.norm(truth["mag_offset_ut"][0]) > 0.25 * 49.0


def test_hard_iron_is_0_3_to_3_earth_fields_in_directions_all_round():
    ratios, directions = [], []
    for seed in range(40):
        p = syn.plan("hard-iron", seed=seed)
        norm = np.linalg.norm(p.hard_iron_ut)
        ratios.append(norm / 49.0)
        directions.append(p.hard_iron_ut / norm)
        np.testing.assert_allclose(ratios[-1], p.meta["hard_iron_ratio"], rtol=1e-12)
    ratios, directions = np.array(ratios), np.array(directions)
    assert ratios.min() >= 0.3 and ratios.max() <= 3.0
    assert ratios.min() < 0.6 and ratios.max() > 2.5  # the whole range is used
    assert np.linalg.norm(directions.mean(axis=0)) < 0.35  # no preferred direction
    assert np.all(np.abs(directions).max(axis=0) > 0.8)  # every axis gets a dominant magnet


@pytest.mark.parametrize("pair", [("hard-iron", "hard-soft-iron"), GROUND])
def test_soft_iron_is_symmetric_near_identity_and_the_rest_is_shared(pair):
    for seed in range(10):
        hard, soft = (syn.plan(name, seed=seed) for name in pair)
        assert hard.soft_iron is None
        s = soft.soft_iron
        np.testing.assert_array_equal(s, s.T)
        eig = np.linalg.eigvalsh(s)
        assert np.all(np.abs(eig - 1.0) <= 0.1) and np.ptp(eig) > 0.01
        np.testing.assert_allclose(eig, soft.meta["soft_iron_eigenvalues"], atol=1e-12)
        assert not np.allclose(s, np.diag(np.diag(s)), atol=1e-3)  # axes not the body's
        np.testing.assert_array_equal(hard.hard_iron_ut, soft.hard_iron_ut)
    a, b = (syn.generate(name, seed=3, sensor=IDEAL, duration_s=20.0) for name in pair)
    np.testing.assert_array_equal(a.quat, b.quat)
    np.testing.assert_array_equal(a.gyr, b.gyr)


@pytest.mark.parametrize("scenario", MAGNETS)
def test_a_full_turn_about_the_vertical_comes_first(scenario):
    rec = syn.generate(scenario, seed=6, sensor=IDEAL)
    end = rec.meta["first_turn_end_s"]
    assert 5.0 < end < 20.0
    heading = heading_unwrapped_deg(rec.quat)
    first = (rec.t >= 2.0) & (rec.t <= end)
    assert np.ptp(heading[first]) > 330.0
    assert np.ptp(heading[rec.t < 2.0]) < 1e-9  # still before


def test_tumbling_turns_the_robot_about_its_horizontal_axes_too():
    for seed in range(3):
        rec = syn.generate("hard-iron", seed=seed, sensor=IDEAL)
        up = as_scipy(rec.quat).inv().apply([0.0, 0.0, 1.0])  # world up in the body
        tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1, 1)))
        assert tilt.max() > 30.0
        w_world = as_scipy(rec.quat).apply(rec.gyr)
        assert np.degrees(np.abs(w_world[:, :2]).max()) > 15.0


@pytest.mark.parametrize("scenario", GROUND)
def test_ground_robot_turns_about_the_vertical_only_and_drives_without_slipping(scenario):
    rec = syn.generate(scenario, seed=2, sensor=IDEAL)
    truth = rec.meta["truth"]
    w_world = as_scipy(rec.quat).apply(rec.gyr)
    np.testing.assert_allclose(w_world[:, :2], 0.0, atol=1e-12)
    assert np.degrees(np.abs(w_world[:, 2]).max()) > 20.0
    acc_world = truth["linear_acceleration_world_m_s2"]
    np.testing.assert_allclose(acc_world[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(
        as_scipy(rec.quat).apply(rec.acc), acc_world + np.array([0.0, 0.0, 9.81]), atol=1e-9
    )
    velocity = cumulative_trapezoid(acc_world, rec.t, axis=0, initial=0.0)
    mount = as_scipy(np.array(rec.meta["mount_quat"]))
    forward = (as_scipy(rec.quat) * mount.inv()).apply([1.0, 0.0, 0.0])
    left = (as_scipy(rec.quat) * mount.inv()).apply([0.0, 1.0, 0.0])
    speed = np.einsum("ij,ij->i", velocity, forward)
    assert speed.max() > 0.3 and speed.min() > -1e-3  # drives forwards
    assert np.abs(np.einsum("ij,ij->i", velocity, left)).max() < 2e-3  # no sideways slip
    assert abs(speed[-1]) < 2e-3  # and stops


def test_plan_record_is_generate_and_composes_with_other_motions():
    rec = syn.generate("hard-iron", seed=9, duration_s=10.0)
    again = syn.plan("hard-iron", seed=9, duration_s=10.0).record(seed=9)
    for field in ("t", "gyr", "acc", "mag", "quat"):
        np.testing.assert_array_equal(getattr(rec, field), getattr(again, field))
    h = np.array([20.0, -30.0, 10.0])
    slow = syn.plan("slow-rotation", seed=1, duration_s=10.0)
    plain, magnet = slow.record(seed=1), dataclasses.replace(slow, hard_iron_ut=h).record(seed=1)
    np.testing.assert_array_equal(plain.gyr, magnet.gyr)
    # through the sensor's own gain and misalignment, not exactly h
    np.testing.assert_allclose((magnet.mag - plain.mag).mean(axis=0), h, atol=0.05 * 49.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mag_hard_iron_ut": [1.0, 2.0]}, "mag_hard_iron_ut must be 3 finite"),
        ({"mag_hard_iron_ut": [1.0, np.nan, 0.0]}, "mag_hard_iron_ut must be 3 finite"),
        ({"mag_soft_iron": np.eye(2)}, "3x3"),
        ({"mag_soft_iron": [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]}, "symmetric"),
        ({"mag_soft_iron": -np.eye(3)}, "positive definite"),
    ],
)
def test_bad_magnet_is_one_clear_error(kwargs, match):
    traj = syn.plan("static").trajectory
    with pytest.raises(ValueError, match=match):
        syn.simulate(traj, duration_s=1.0, rate_hz=10.0, **kwargs)


def test_the_inhomogeneous_field_follows_the_position_through_its_gradient():
    # the world field at the body's position is the Earth field plus G p, G symmetric and
    # traceless (a source-free field), and an ideal magnetometer sees it rotated into the body
    rec = syn.generate("inhomogeneous-field", seed=3, sensor=IDEAL)
    truth = rec.meta["truth"]
    g = np.asarray(rec.meta["mag_gradient_ut_m"])
    np.testing.assert_allclose(g, g.T, atol=1e-12)
    assert abs(np.trace(g)) < 1e-9 and 2.0 <= np.linalg.norm(g) <= 6.0
    p = truth["position_world_m"]
    np.testing.assert_allclose(truth["mag_world_ut"], EARTH_UT + p @ g.T, atol=1e-9)
    np.testing.assert_allclose(rec.mag, as_scipy(rec.quat).inv().apply(EARTH_UT + p @ g.T),
                               atol=1e-9)  # fmt: skip
    # it moves through metres of it: the field's norm changes by µT, with no magnet on the body
    assert np.ptp(p, axis=0).max() > 1.0
    assert np.ptp(np.linalg.norm(truth["mag_world_ut"], axis=1)) > 0.5
    assert truth.get("mag_hard_iron_ut") is None or not np.any(truth["mag_hard_iron_ut"])


def test_a_gradient_needs_a_position_and_a_3x3_shape():
    plan = syn.plan("slow-rotation", seed=0)
    with pytest.raises(ValueError, match="position"):
        dataclasses.replace(plan, mag_gradient_ut_m=np.eye(3)).record()
    plan = syn.plan("translation", seed=0)
    with pytest.raises(ValueError, match=r"mag_gradient_ut_m must be a finite \(3, 3\)"):
        dataclasses.replace(plan, mag_gradient_ut_m=np.eye(2)).record()
