"""R^n as a manifold: exp is addition, log is subtraction."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .base import Array, Manifold


class Euclidean(Manifold):
    """Euclidean space R^n; points and tangent vectors have shape ``[..., n]``."""

    def __init__(self, n: int = 3) -> None:
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise ValueError(f"n: expected a positive integer, got {n!r}")
        self.n = int(n)
        self.point_shape = (self.n,)
        self.dim = self.n

    def __repr__(self) -> str:
        return f"Euclidean({self.n})"

    def exp(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        return np.asarray(base_point, dtype=float) + np.asarray(tangent_vec, dtype=float)

    def log(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        return np.asarray(point, dtype=float) - np.asarray(base_point, dtype=float)

    def to_coords(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        v = np.asarray(tangent_vec, dtype=float)
        return np.broadcast_to(v, np.broadcast_shapes(v.shape, np.shape(base_point))).copy()

    def from_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        return self.to_coords(coords, base_point)

    def log_coords(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        return self.log(point, base_point)

    def exp_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        return self.exp(coords, base_point)

    velocity_coords_parallel = True

    def log1(self, point: Array, base_point: Array, frame: Any) -> Array:
        return point - base_point

    def exp1(self, coords: Array, base_point: Array, frame: Any) -> Array:
        return base_point + coords

    float_steps = True

    def log1_floats(self, point: list[float], base_point: list[float]) -> list[float]:
        return [p - q for p, q in zip(point, base_point, strict=True)]

    def exp1_floats(self, coords: list[float], base_point: list[float]) -> list[float]:
        return [q + c for q, c in zip(base_point, coords, strict=True)]

    def transport1(
        self, coords: Array, base_point: Array, end_point: Array, frame: Any, end_frame: Any
    ) -> Array:
        return coords

    def transport_coords(
        self, coords: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        return np.asarray(coords, dtype=float)

    def inner(self, tangent_a: ArrayLike, tangent_b: ArrayLike, base_point: ArrayLike) -> Array:
        return np.sum(np.asarray(tangent_a, float) * np.asarray(tangent_b, float), axis=-1)

    def dist(self, point_a: ArrayLike, point_b: ArrayLike) -> Array:
        return np.linalg.norm(np.asarray(point_b, float) - np.asarray(point_a, float), axis=-1)

    def parallel_transport(
        self, tangent_vec: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        return np.asarray(tangent_vec, dtype=float).copy()

    def mean(
        self,
        points: ArrayLike,
        weights: ArrayLike | None = None,
        *,
        tol: float = 1e-12,
        max_iter: int = 100,
        initial: ArrayLike | None = None,
    ) -> Array:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != self.n or pts.shape[0] == 0:
            raise ValueError(f"points: expected shape (n, {self.n}), got {pts.shape}")
        if weights is None:
            return pts.mean(axis=0)
        return super().mean(pts, weights, tol=tol, max_iter=max_iter, initial=initial)

    def random_point(
        self, rng: np.random.Generator, size: int | tuple[int, ...] | None = None
    ) -> Array:
        shape = () if size is None else ((size,) if isinstance(size, int) else tuple(size))
        return rng.standard_normal((*shape, self.n))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Euclidean", "n": self.n}
