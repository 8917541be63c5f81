"""The public rotation kernels agree with the manifolds and with each other."""

from __future__ import annotations

import numpy as np

from rpdmp.manifolds import SO3
from rpdmp.rotations import (
    matrix_from_quaternion,
    matrix_from_rotvec,
    quaternion_from_rotvec,
    rotvec_from_quaternion,
)


def test_rotation_vector_round_trip_takes_the_short_way() -> None:
    rng = np.random.default_rng(3)
    axis = rng.standard_normal((50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.0, np.pi * 0.999, (50, 1))
    r = axis * angle
    q = quaternion_from_rotvec(r)
    np.testing.assert_allclose(rotvec_from_quaternion(q), r, atol=1e-12)
    np.testing.assert_allclose(rotvec_from_quaternion(-q), r, atol=1e-12)  # q and -q: one rotation
    np.testing.assert_allclose(matrix_from_quaternion(q), matrix_from_rotvec(r), atol=1e-12)
    eye = np.broadcast_to(np.eye(3), (50, 3, 3))
    np.testing.assert_allclose(SO3().dist(eye, matrix_from_rotvec(r)), angle[:, 0], atol=1e-12)
