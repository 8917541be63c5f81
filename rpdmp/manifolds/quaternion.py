"""Unit quaternions as the sphere S^3 (not as SO(3)): q and -q are different points.

Coordinates of a tangent vector V at Q are the world-frame angular velocity
``omega = 2 Im(V Q^*)`` (so ``dQ/dt = 1/2 (0, omega) Q``). The Riemannian distance on S^3 is
``arccos(Q1 . Q2) = |omega| / 2``. Because the logarithm is taken on S^3 (``atan2(|v|, w)`` with no
hemisphere flip), demonstrations that swing close to pi rad of rotation away from their mean keep
a consistent attractor direction.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._checks import UNIT_TOL
from ..rotations import (
    SMALL_ANGLE,
    quaternion_conjugate,
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
    rotate_vector,
    row_norm,
    sinc,
)
from .base import FULL_TURN_HINT, Array, Manifold


class UnitQuaternion(Manifold):
    """The unit sphere S^3 of quaternions ``[..., 4]`` in w, x, y, z order."""

    point_shape = (4,)
    dim = 3

    def __init__(self, unit_tol: float = UNIT_TOL) -> None:
        self.unit_tol = float(unit_tol)

    def _check_constraint(self, arr: Array, name: str) -> None:
        dev = np.abs(row_norm(arr) - 1.0)
        if dev.size and float(dev.max()) > self.unit_tol:
            i = np.unravel_index(int(np.argmax(dev)), dev.shape)
            raise ValueError(
                f"{name}: quaternion at index {tuple(int(j) for j in i)} is not unit "
                f"(| |q| - 1 | = {float(dev.max()):.3g} > {self.unit_tol:g})"
            )

    def _clean(self, arr: Array) -> Array:
        return arr / row_norm(arr, keepdims=True)

    def check_cycle(self, points: Array, goal: Array, name: str = "samples") -> None:
        # A full turn per period ends the sign-continuous cycle near -q0: another point of S^3.
        if float(points[-1] @ points[0]) < 0.0:
            raise ValueError(
                f"{name}: the orientation turns a full revolution per period (the sign-continuous "
                f"quaternion cycle ends near -q0); {FULL_TURN_HINT}"
            )

    def make_continuous(self, points: Array) -> Array:
        """Flip signs so that consecutive quaternions have a non-negative dot product."""
        q = np.asarray(points, dtype=float)
        if q.shape[0] < 2:
            return q.copy()
        dots = np.einsum("...i,...i->...", q[1:], q[:-1])
        flips = np.concatenate([np.ones(1), np.where(dots < 0, -1.0, 1.0)])
        return q * np.cumprod(flips)[:, None]

    # ---------------------------------------------------------------- maps
    def exp(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        v = np.asarray(tangent_vec, dtype=float)
        q = np.asarray(base_point, dtype=float)
        n = row_norm(v, keepdims=True)
        out = np.cos(n) * q + sinc(n) * v
        return out / row_norm(out, keepdims=True)

    def log(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        p = np.asarray(point, dtype=float)
        q = np.asarray(base_point, dtype=float)
        d = np.sum(p * q, axis=-1, keepdims=True)
        u = p - d * q
        s = row_norm(u, keepdims=True)
        theta = np.arctan2(s, d)
        # Taylor branch only near the base point; near the antipode theta / s is well defined
        # for any s > 0 (and at s == 0 exactly every direction is a valid answer).
        small = (s < SMALL_ANGLE) & (d > 0)
        tiny = s < np.finfo(float).tiny
        # theta / s = atan(x) / (x d), x = s / d: series 1 - x^2/3 + x^4/5 near the base point
        x2 = (s / np.where(d > 0, d, 1.0)) ** 2
        series = (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / np.where(d > 0, d, 1.0)
        factor = np.where(small, series, theta / np.where(small | tiny, 1.0, s))
        out = factor * u
        if np.any(tiny & (d <= 0)):
            # exactly antipodal: a deterministic unit tangent direction, scaled by pi
            perp = quaternion_multiply(np.broadcast_to(np.array([0.0, 1.0, 0.0, 0.0]), q.shape), q)
            out = np.where(tiny & (d <= 0), np.pi * perp, out)
        return out

    def to_coords(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        v = np.asarray(tangent_vec, dtype=float)
        q = np.asarray(base_point, dtype=float)
        return 2.0 * quaternion_multiply(v, quaternion_conjugate(q))[..., 1:]

    def from_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        w = np.asarray(coords, dtype=float)
        q = np.asarray(base_point, dtype=float)
        pure = np.concatenate([np.zeros((*w.shape[:-1], 1)), 0.5 * w], axis=-1)
        return quaternion_multiply(pure, q)

    def log_coords(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        p = np.asarray(point, dtype=float)
        q = np.asarray(base_point, dtype=float)
        return 2.0 * quaternion_log(quaternion_multiply(p, quaternion_conjugate(q)))

    def exp_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        w = np.asarray(coords, dtype=float)
        q = np.asarray(base_point, dtype=float)
        out = quaternion_multiply(quaternion_exp(0.5 * w), q)
        return out / row_norm(out, keepdims=True)

    # ---------------------------------------------------------------- fast paths (one point)
    velocity_coords_parallel = True

    def frame1(self, base_point: Array) -> Any:
        return base_point.tolist()

    def log1(self, point: Array, base_point: Array, frame: Any) -> Array:
        return np.array(self.log1_floats(point.tolist(), frame))

    def exp1(self, coords: Array, base_point: Array, frame: Any) -> Array:
        return np.array(self.exp1_floats(coords.tolist(), frame))

    float_steps = True

    def log1_floats(self, point: list[float], base_point: list[float]) -> list[float]:
        qw, qx, qy, qz = base_point
        pw, px, py, pz = point
        w = pw * qw + px * qx + py * qy + pz * qz
        x = -pw * qx + px * qw - py * qz + pz * qy
        y = -pw * qy + px * qz + py * qw - pz * qx
        z = -pw * qz - px * qy + py * qx + pz * qw
        s = math.sqrt(x * x + y * y + z * z)
        if s < SMALL_ANGLE:
            if w <= 0:
                return list(self.log_coords(np.array(point), np.array(base_point)).tolist())
            x2 = (s / w) ** 2
            f = 2.0 * (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / w
        else:
            f = 2.0 * math.atan2(s, w) / s
        return [f * x, f * y, f * z]

    def exp1_floats(self, coords: list[float], base_point: list[float]) -> list[float]:
        qw, qx, qy, qz = base_point
        vx, vy, vz = 0.5 * coords[0], 0.5 * coords[1], 0.5 * coords[2]
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        c = math.cos(n)
        n2 = n * n
        sc = 1.0 - n2 / 6.0 + n2 * n2 / 120.0 if n < SMALL_ANGLE else math.sin(n) / n
        aw, ax, ay, az = c, sc * vx, sc * vy, sc * vz
        ow = aw * qw - ax * qx - ay * qy - az * qz
        ox = aw * qx + ax * qw + ay * qz - az * qy
        oy = aw * qy - ax * qz + ay * qw + az * qx
        oz = aw * qz + ax * qy - ay * qx + az * qw
        size = math.sqrt(ow * ow + ox * ox + oy * oy + oz * oz)
        return [ow / size, ox / size, oy / size, oz / size]

    def inner(self, tangent_a: ArrayLike, tangent_b: ArrayLike, base_point: ArrayLike) -> Array:
        return np.sum(np.asarray(tangent_a, float) * np.asarray(tangent_b, float), axis=-1)

    def coords_norm_scale(self) -> float:
        return 0.5

    def dist(self, point_a: ArrayLike, point_b: ArrayLike) -> Array:
        a = np.asarray(point_a, dtype=float)
        b = np.asarray(point_b, dtype=float)
        # 2 atan2(|a - b|, |a + b|) = arccos(a . b), accurate at 0 and pi
        return 2.0 * np.arctan2(row_norm(a - b), row_norm(a + b))

    def parallel_transport(
        self, tangent_vec: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        v = np.asarray(tangent_vec, dtype=float)
        x = np.asarray(base_point, dtype=float)
        y = np.asarray(end_point, dtype=float)
        c = np.sum(x * y, axis=-1, keepdims=True)
        return v - np.sum(y * v, axis=-1, keepdims=True) / (1.0 + c) * (x + y)

    def transport_coords(
        self, coords: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        # In angular-velocity coordinates the transport along Q -> P rotates omega by half
        # of the relative rotation P Q^*.
        w = np.asarray(coords, dtype=float)
        half = quaternion_exp(0.25 * self.log_coords(end_point, base_point))
        return rotate_vector(half, w)

    def _initial_mean(self, pts: Array, w: Array) -> Array:
        m = np.einsum("n,ni->i", w, pts)
        n = np.linalg.norm(m)
        return m / n if n > 1e-9 else pts[int(np.argmax(w))]

    def random_point(
        self, rng: np.random.Generator, size: int | tuple[int, ...] | None = None
    ) -> Array:
        shape = () if size is None else ((size,) if isinstance(size, int) else tuple(size))
        q = rng.standard_normal((*shape, 4))
        return q / row_norm(q, keepdims=True)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "UnitQuaternion"}
