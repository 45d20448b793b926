"""The filter's first attitude comes from the first accelerometer sample's direction, whatever its
magnitude: a 1e-200 m/s² sample (a driver's scale mistake) gives the same tilt as the same
direction at 1 g (scipy's align_vectors is the truth), never a ZeroDivisionError."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from estimator import OrientationFilter


@pytest.mark.parametrize("scale", [1e-200, 1e-160, 1.0])
def test_the_first_tilt_follows_the_direction_at_any_magnitude(scale):
    u = np.array([0.3, -0.5, 0.8])
    u /= np.linalg.norm(u)
    f = OrientationFilter()
    est = f.update(np.array([0.0]), np.zeros((1, 3)), (u * scale)[None], None)
    q = est.quat[0]  # [w, x, y, z] body to world
    r = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    np.testing.assert_allclose(r.apply(u), [0.0, 0.0, 1.0], atol=1e-12)
    truth, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [u])
    # tilt only: the same world image of the body z axis as the shortest rotation
    np.testing.assert_allclose(r.apply([0.0, 0.0, 1.0]), truth.apply([0.0, 0.0, 1.0]), atol=1e-9)


def test_a_zero_first_sample_is_skipped_and_the_next_initialises():
    f = OrientationFilter()
    t = np.arange(5) * 0.01
    acc = np.tile([0.0, 0.0, 9.81], (5, 1))
    acc[0] = 0.0
    est = f.update(t, np.zeros((5, 3)), acc, None)
    assert np.all(np.isnan(est.quat[0])) and est.flags[0] & 8  # not initialised, skipped
    np.testing.assert_allclose(est.quat[1:], [[1.0, 0.0, 0.0, 0.0]] * 4, atol=1e-12)
