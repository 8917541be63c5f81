"""Rotation matrices SO(3) with the bi-invariant metric.

Ambient tangent vectors at R are ``[omega]x R``; coordinates are the world-frame angular velocity
``omega`` (``Exp_R(omega) = expm([omega]x) R``), the same coordinates as :class:`UnitQuaternion`.
The logarithm takes the short way round (angle in [0, pi]).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._checks import ORTHO_TOL
from ..rotations import (
    SMALL_ANGLE,
    matrix_from_quaternion,
    matrix_from_rotvec,
    quaternion_from_matrix,
    rotvec_from_matrix,
    skew_from_vector,
    vector_from_skew,
)
from .base import FULL_TURN_HINT, Array, Manifold

#: a cycle reaching this far from its mean crosses the cut locus (the log flips sign)
FULL_TURN_REACH = 0.98 * math.pi


def _mT(a: Array) -> Array:
    return np.swapaxes(a, -1, -2)


class SO3(Manifold):
    """Rotation matrices ``[..., 3, 3]``."""

    point_shape = (3, 3)
    dim = 3

    def __init__(self, ortho_tol: float = ORTHO_TOL) -> None:
        self.ortho_tol = float(ortho_tol)

    def _check_constraint(self, arr: Array, name: str) -> None:
        dev = np.abs(_mT(arr) @ arr - np.eye(3)).max(axis=(-1, -2))
        if dev.size and float(dev.max()) > self.ortho_tol:
            raise ValueError(
                f"{name}: matrix is not orthogonal (max |R^T R - I| = {float(dev.max()):.3g} "
                f"> {self.ortho_tol:g})"
            )
        det = np.linalg.det(arr)
        if np.any(det <= 0):
            raise ValueError(f"{name}: matrix has determinant <= 0 (a reflection, not a rotation)")

    def check_cycle(self, points: Array, goal: Array, name: str = "samples") -> None:
        # Next to the cut locus at pi the logarithm flips sign and the attractor with it.
        reach = float(np.max(self.dist(points, np.broadcast_to(goal, points.shape))))
        if reach > FULL_TURN_REACH:
            raise ValueError(
                f"{name}: the rotation reaches {reach:.3f} rad from its mean, next to the cut "
                f"locus at pi (a full revolution per period?); {FULL_TURN_HINT}"
            )

    def _clean(self, arr: Array) -> Array:
        # Nearest rotation (polar decomposition) removes the accepted rounding error.
        u, _, vt = np.linalg.svd(arr)
        return u @ vt

    def exp(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        r = np.asarray(base_point, dtype=float)
        return self.exp_coords(self.to_coords(tangent_vec, r), r)

    def log(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        r = np.asarray(base_point, dtype=float)
        return self.from_coords(self.log_coords(point, r), r)

    def to_coords(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        return vector_from_skew(np.asarray(tangent_vec, float) @ _mT(np.asarray(base_point, float)))

    def from_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        return skew_from_vector(np.asarray(coords, float)) @ np.asarray(base_point, float)

    def log_coords(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        return rotvec_from_matrix(np.asarray(point, float) @ _mT(np.asarray(base_point, float)))

    def exp_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        return matrix_from_rotvec(np.asarray(coords, float)) @ np.asarray(base_point, float)

    # ---------------------------------------------------------------- fast paths (one point)
    velocity_coords_parallel = True

    def frame1(self, base_point: Array) -> Any:
        return base_point.T

    def log1(self, point: Array, base_point: Array, frame: Any) -> Array:
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (point @ frame).tolist()
        tr = m00 + m11 + m22
        big = max(tr, m00, m11, m22)
        if big == tr:
            w, x, y, z = 1.0 + tr, m21 - m12, m02 - m20, m10 - m01
        elif big == m00:
            w, x, y, z = m21 - m12, 1.0 + m00 - m11 - m22, m01 + m10, m02 + m20
        elif big == m11:
            w, x, y, z = m02 - m20, m01 + m10, 1.0 - m00 + m11 - m22, m12 + m21
        else:
            w, x, y, z = m10 - m01, m02 + m20, m12 + m21, 1.0 - m00 - m11 + m22
        if w < 0:
            w, x, y, z = -w, -x, -y, -z
        n = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        s = math.sqrt(x * x + y * y + z * z)
        if s < SMALL_ANGLE:
            x2 = (s / w) ** 2
            f = 2.0 * (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / w
        else:
            f = 2.0 * math.atan2(s, w) / s
        return np.array([f * x, f * y, f * z])

    def exp1(self, coords: Array, base_point: Array, frame: Any) -> Array:
        x, y, z = coords.tolist()
        t2 = x * x + y * y + z * z
        t = math.sqrt(t2)
        if t < SMALL_ANGLE:
            a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
            b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        else:
            a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
        rot = np.array(
            [
                [1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z],
                [a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z],
                [-a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)],
            ]
        )
        return rot @ base_point

    def inner(self, tangent_a: ArrayLike, tangent_b: ArrayLike, base_point: ArrayLike) -> Array:
        return 0.5 * np.sum(
            np.asarray(tangent_a, float) * np.asarray(tangent_b, float), axis=(-1, -2)
        )

    def dist(self, point_a: ArrayLike, point_b: ArrayLike) -> Array:
        return np.linalg.norm(self.log_coords(point_b, point_a), axis=-1)

    def parallel_transport(
        self, tangent_vec: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        r = np.asarray(base_point, dtype=float)
        p = np.asarray(end_point, dtype=float)
        w = self.transport_coords(self.to_coords(tangent_vec, r), r, p)
        return self.from_coords(w, p)

    def transport_coords(
        self, coords: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        # Bi-invariant metric: transport along exp(t xi) R rotates omega by exp(xi / 2).
        xi = self.log_coords(end_point, base_point)
        half = matrix_from_rotvec(0.5 * xi)
        return np.einsum("...ij,...j->...i", half, np.asarray(coords, float))

    def random_point(
        self, rng: np.random.Generator, size: int | tuple[int, ...] | None = None
    ) -> Array:
        shape = () if size is None else ((size,) if isinstance(size, int) else tuple(size))
        q = rng.standard_normal((*shape, 4))
        return matrix_from_quaternion(q / np.linalg.norm(q, axis=-1, keepdims=True))

    def _initial_mean(self, pts: Array, w: Array) -> Array:
        # The mean returned is the Karcher mean nearest the average of sign-continuous
        # quaternions: for a demonstration that is the one a DMP needs (on cycles swinging past
        # about 0.65 pi a rotation by pi can have a lower sum of squares, yet it would put the
        # samples next to the cut locus). The chordal mean (projected average matrix) is a
        # poor start when rotations swing close to pi: it can land on the far side. Averaging
        # sign-continuous quaternions keeps the start in the right hemisphere.
        q = quaternion_from_matrix(pts)
        dots = np.einsum("ni,ni->n", q[1:], q[:-1])
        q = q * np.cumprod(np.concatenate([[1.0], np.where(dots < 0, -1.0, 1.0)]))[:, None]
        m = np.einsum("n,ni->i", w, q)
        n = float(np.linalg.norm(m))
        if n < 1e-9:
            return pts[int(np.argmax(w))]
        return matrix_from_quaternion(m / n)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "SO3"}


__all__ = ["SO3"]
