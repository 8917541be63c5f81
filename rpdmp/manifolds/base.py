"""The manifold interface shared by every space a periodic DMP can live on.

Conventions (geomstats style, one naming everywhere):

- ``exp(tangent_vec, base_point)`` and ``log(point, base_point)`` use *ambient* tangent vectors
  (a 4-vector orthogonal to the quaternion, ``[w]x R`` for a rotation, a symmetric matrix for SPD).
- ``to_coords(tangent_vec, base_point)`` / ``from_coords(coords, base_point)`` convert to and from
  a coordinate vector of length ``dim``. The DMP integrates in these coordinates. They are chosen
  so that every manifold behaves the same way: world-frame angular velocity for rotations (both
  S^3 and SO(3)), whitened Mandel vectors for SPD (independent of the unit of the matrices).
- ``log_coords`` / ``exp_coords`` are the fused versions used in hot loops.

Every method is batched over leading axes: a point array has shape ``[..., *point_shape]``, a
coordinate array ``[..., dim]``.
"""

from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

logger = logging.getLogger(__name__)

#: float arrays; kept loose (NDArray[Any]) because numpy's own stubs widen dtypes freely
Array = NDArray[Any]

#: why a cycle that turns a full revolution is refused (S^3 and SO(3))
FULL_TURN_HINT = (
    "a periodic DMP attracts to the mean orientation, which a full turn does not have: encode "
    "the turning angle as an extra Euclidean channel and the residual orientation separately"
)

#: a Karcher step this small that no longer shrinks is rounding noise, not progress
NOISE_FLOOR = 1e-8


class Manifold(ABC):
    """A Riemannian manifold with exponential and logarithmic maps."""

    #: shape of one point, e.g. ``(4,)`` for a unit quaternion
    point_shape: tuple[int, ...]
    #: intrinsic dimension = length of a coordinate vector
    dim: int

    # ------------------------------------------------------------------ validation
    def check_point(self, x: ArrayLike, name: str = "point") -> Array:
        """Coerce ``x`` to a float array of points and validate it.

        Returns the (possibly normalised or symmetrised) array. Raises ``ValueError`` naming
        ``name`` when the shape is wrong, a value is NaN or infinite, or the constraint of the
        manifold is violated.
        """
        arr = self._check_shape(x, name)
        self._check_constraint(arr, name)
        return self._clean(arr)

    def _check_shape(self, x: ArrayLike, name: str) -> Array:
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{name}: expected an array of numbers, got {type(x).__name__}"
            ) from exc
        k = len(self.point_shape)
        if arr.ndim < k or arr.shape[arr.ndim - k :] != self.point_shape:
            raise ValueError(
                f"{name}: expected shape (..., {', '.join(map(str, self.point_shape))}) "
                f"for {self!r}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or infinite values")
        return arr

    def _check_constraint(self, arr: Array, name: str) -> None:  # noqa: B027
        """Raise ValueError if a point violates the manifold's constraint (default: none)."""

    def _clean(self, arr: Array) -> Array:
        """Project points that passed validation exactly onto the manifold."""
        return arr

    def check_cycle(self, points: Array, goal: Array, name: str = "samples") -> None:  # noqa: B027
        """Raise ValueError if one period of ``points`` cannot be encoded by a periodic DMP
        attracted to ``goal`` (default: every cycle can)."""

    def make_continuous(self, points: Array) -> Array:
        """Return a sequence of points without artificial jumps (identity except for S^3)."""
        return points

    # ------------------------------------------------------------------ maps
    @abstractmethod
    def exp(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        """Exponential map: the point reached from ``base_point`` along ``tangent_vec``."""

    @abstractmethod
    def log(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        """Logarithmic map: the tangent vector at ``base_point`` pointing to ``point``."""

    @abstractmethod
    def to_coords(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        """Coordinates ``[..., dim]`` of an ambient tangent vector at ``base_point``."""

    @abstractmethod
    def from_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        """Ambient tangent vector at ``base_point`` with the given coordinates."""

    @abstractmethod
    def inner(self, tangent_a: ArrayLike, tangent_b: ArrayLike, base_point: ArrayLike) -> Array:
        """Riemannian inner product of two ambient tangent vectors at ``base_point``."""

    @abstractmethod
    def parallel_transport(
        self, tangent_vec: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        """Transport ``tangent_vec`` along the geodesic from ``base_point`` to ``end_point``."""

    @abstractmethod
    def random_point(
        self, rng: np.random.Generator, size: int | tuple[int, ...] | None = None
    ) -> Array:
        """Random points, shape ``[*size, *point_shape]``."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON description, read back by :func:`rpdmp.manifolds.manifold_from_dict`."""

    # ------------------------------------------------------------------ derived
    def log_coords(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        """``to_coords(log(point, base_point), base_point)``."""
        return self.to_coords(self.log(point, base_point), base_point)

    def log_coords_many(self, points: tuple[ArrayLike, ...], base_point: ArrayLike) -> list[Array]:
        """:meth:`log_coords` of several point arrays at the same base points (a manifold may
        share the work that depends on the base points only)."""
        return [self.log_coords(p, base_point) for p in points]

    def exp_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        """``exp(from_coords(coords, base_point), base_point)``."""
        return self.exp(self.from_coords(coords, base_point), base_point)

    def transport_coords(
        self, coords: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        """Parallel transport expressed in coordinates."""
        vec = self.from_coords(coords, base_point)
        return self.to_coords(self.parallel_transport(vec, base_point, end_point), end_point)

    # ------------------------------------------------------------------ single-point fast paths
    # Used by the DMP step (one point at a time, where numpy's per-call overhead dominates).
    # ``frame`` caches whatever the base point's decomposition costs (e.g. S^1/2 for SPD).
    #: True when the parallel transport of a geodesic's own velocity leaves its coordinates
    #: unchanged (R^n, and rotations in world-frame angular-velocity coordinates)
    velocity_coords_parallel: bool = False

    def frame1(self, base_point: Array) -> Any:
        """Cached decomposition of one base point for :meth:`log1` / :meth:`exp1`."""
        return None

    def log1(self, point: Array, base_point: Array, frame: Any) -> Array:
        """``log_coords`` for a single point (fast path)."""
        return self.log_coords(point, base_point)

    def exp1(self, coords: Array, base_point: Array, frame: Any) -> Array:
        """``exp_coords`` for a single point (fast path)."""
        return self.exp_coords(coords, base_point)

    def transport1(
        self, coords: Array, base_point: Array, end_point: Array, frame: Any, end_frame: Any
    ) -> Array:
        """``transport_coords`` for a single point (fast path)."""
        return self.transport_coords(coords, base_point, end_point)

    #: True when :meth:`log1_floats` and :meth:`exp1_floats` work on plain floats: a rollout
    #: then integrates without a numpy call per step
    float_steps: bool = False

    def log1_floats(self, point: list[float], base_point: list[float]) -> list[float]:
        """:meth:`log1` of one point given as a flat list of floats (``float_steps``)."""
        shape = self.point_shape
        p, q = np.reshape(point, shape), np.reshape(base_point, shape)
        return list(self.log1(p, q, self.frame1(q)).tolist())

    def exp1_floats(self, coords: list[float], base_point: list[float]) -> list[float]:
        """:meth:`exp1` at one point given as a flat list of floats (``float_steps``)."""
        q = np.reshape(base_point, self.point_shape)
        return list(self.exp1(np.asarray(coords, dtype=float), q, self.frame1(q)).ravel().tolist())

    def norm(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        """Riemannian norm of an ambient tangent vector."""
        return np.sqrt(np.maximum(self.inner(tangent_vec, tangent_vec, base_point), 0.0))

    def dist(self, point_a: ArrayLike, point_b: ArrayLike) -> Array:
        """Geodesic distance ``[...]``."""
        return self.norm(self.log(point_b, point_a), point_a)

    def coords_norm_scale(self) -> float:
        """Factor s with ``norm(v) == s * |to_coords(v)|`` (1 except on S^3, where it is 1/2)."""
        return 1.0

    def mean(
        self,
        points: ArrayLike,
        weights: ArrayLike | None = None,
        *,
        tol: float = 1e-12,
        max_iter: int = 100,
        initial: ArrayLike | None = None,
    ) -> Array:
        """Weighted Frechet (Karcher) mean of ``points`` ``[n, *point_shape]``.

        Iterates ``G <- Exp_G(sum_i w_i Log_G(Y_i))`` until the step norm is below ``tol``;
        logs a warning if ``max_iter`` is reached first.
        """
        pts = np.asarray(points, dtype=float)
        k = len(self.point_shape)
        if pts.ndim != k + 1 or pts.shape[0] == 0:
            raise ValueError(f"points: expected shape (n, {self.point_shape}), got {pts.shape}")
        n = pts.shape[0]
        if weights is None:
            w = np.full(n, 1.0 / n)
        else:
            w = np.asarray(weights, dtype=float)
            if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
                raise ValueError(
                    "weights: expected n non-negative finite numbers with positive sum"
                )
            w = w / w.sum()
        g = self._initial_mean(pts, w) if initial is None else np.asarray(initial, dtype=float)
        scale = self.coords_norm_scale()
        prev = math.inf
        prev_step: Array | None = None
        tau = 1.0  # step length; shortened when the full Karcher step overshoots
        for _ in range(max_iter):
            step = np.einsum("n,nd->d", w, self.log_coords(pts, g))
            size = scale * float(np.linalg.norm(step))
            # converged, or stalled at the rounding-noise floor of ill-conditioned data
            if size < tol or (size < NOISE_FLOOR and size > 0.5 * prev):
                return self.exp_coords(tau * step, g)
            # Overshooting shows as a growing step or as a step that turns back on the previous
            # one (a two-cycle, common for widely spread SPD data): shorten the step then.
            back = prev_step is not None and float(step @ prev_step) < 0.0
            if size > prev or back:
                tau = max(0.5 * tau, 1.0 / 64.0)
            elif tau < 1.0:
                tau = min(1.0, 1.25 * tau)
            g = self.exp_coords(tau * step, g)
            prev, prev_step = size, step
        logger.warning("Frechet mean: no convergence to tol=%g in %d iterations", tol, max_iter)
        return g

    def _initial_mean(self, pts: Array, w: Array) -> Array:
        return pts[int(np.argmax(w))]

    def _goal_start(self, samples: Array) -> Array | None:
        """Where a fit's Karcher mean of a subsample of ``samples`` starts (None: the
        subsample's own initial mean); a manifold overrides it when a start from every
        sample costs nothing extra."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Manifold) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(tuple(sorted(self.to_dict().items())))
