"""Vectorised rotation kernels (quaternions w, x, y, z; rotation vectors; matrices).

The public face of the kernels the manifolds use, for code built on the library (controllers,
viewers). Every function is batched over leading axes.
"""

from __future__ import annotations

import numpy as np

from .manifolds._rotation import (
    matrix_from_quaternion,
    matrix_from_rotvec,
    qconj,
    qmul,
    quat_exp,
    quat_log,
    quaternion_from_matrix,
    rotate,
    rotvec_from_matrix,
)
from .manifolds.base import Array


def quaternion_from_rotvec(rotvec: Array) -> Array:
    """Unit quaternions of rotation vectors ``[..., 3]`` (angle = norm, in rad)."""
    return quat_exp(0.5 * np.asarray(rotvec, dtype=float))


def rotvec_from_quaternion(q: Array) -> Array:
    """Rotation vectors (angle in [0, pi], the short way round) of unit quaternions."""
    q = np.asarray(q, dtype=float)
    return 2.0 * quat_log(np.where(q[..., :1] < 0.0, -q, q))


__all__ = [
    "matrix_from_quaternion",
    "matrix_from_rotvec",
    "qconj",
    "qmul",
    "quat_exp",
    "quat_log",
    "quaternion_from_matrix",
    "quaternion_from_rotvec",
    "rotate",
    "rotvec_from_matrix",
    "rotvec_from_quaternion",
]
