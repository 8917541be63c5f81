"""The two baselines the paper compares R-pDMP against, behind PeriodicDMP's interface.

- :class:`NormalizedQuaternionDMP`: a unit quaternion as four independent classical periodic
  DMPs (one :class:`~rpdmp.PeriodicDMP` on ``Euclidean(4)``, so the four share one phase),
  normalised afterwards. The normalisation hides how far the classical DMP left S^3; the
  unnormalised rollout and ``| |q| - 1 |`` are exposed.
- :class:`CholeskySPDDMP`: an SPD matrix ``S = L L^T`` through classical periodic DMPs on the
  ``m (m + 1) / 2`` entries of its lower Cholesky factor ``L``, rebuilt as ``L L^T``. The result
  is symmetric and positive semi-definite by construction; what can go wrong is a diagonal
  entry of ``L`` reaching zero (a singular matrix) or changing sign (no longer the Cholesky
  factor the DMP was trained on), so the smallest diagonal entry is exposed.

Both follow Abu-Dakka, Saveriano, Peternel (2024), doi:10.1016/j.robot.2024.104763, section on
baselines; both are exactly the classical pDMP of :mod:`rpdmp.dmp` applied to an embedding.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from ._document import check_header
from .dmp import DMPState, NotFittedError, PeriodicDMP
from .manifolds import SPD, Euclidean, Manifold, UnitQuaternion
from .manifolds.base import Array

logger = logging.getLogger(__name__)

VERSION = 1

_T = TypeVar("_T", bound="_EmbeddedDMP")


class _EmbeddedDMP(ABC):
    """A classical periodic DMP on a Euclidean embedding of a manifold's points."""

    FORMAT: ClassVar[str]
    manifold: Manifold

    def __init__(
        self,
        n_basis: int = 20,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        *,
        width: float | None = None,
        regression: str = "lstsq",
    ) -> None:
        self.dmp = PeriodicDMP(
            Euclidean(self.embedding_dim),
            n_basis=n_basis,
            alpha_z=alpha_z,
            beta_z=beta_z,
            width=width,
            regression=regression,
        )

    # ---------------------------------------------------------------- embedding
    @property
    @abstractmethod
    def embedding_dim(self) -> int:
        """Number of Euclidean coordinates of one point."""

    @abstractmethod
    def encode(self, points: Array) -> Array:
        """Embedding ``[T, embedding_dim]`` of validated points ``[T, *point_shape]``."""

    @abstractmethod
    def decode(self, raw: Array) -> Array:
        """Points on the manifold from embedded coordinates (the baseline's correction)."""

    @abstractmethod
    def constraint_violation(self, raw: ArrayLike) -> float:
        """How far an uncorrected rollout ``raw`` left the embedding's valid set."""

    # ---------------------------------------------------------------- hyperparameters
    @property
    def n_basis(self) -> int:
        return self.dmp.n_basis

    @property
    def alpha_z(self) -> float:
        return self.dmp.alpha_z

    @property
    def beta_z(self) -> float:
        return self.dmp.beta_z

    @property
    def width(self) -> float:
        return self.dmp.width

    @property
    def regression(self) -> str:
        return self.dmp.regression

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(n_basis={self.n_basis}, alpha_z={self.alpha_z:g}, "
            f"beta_z={self.beta_z:g}, regression={self.regression!r})"
        )

    # ---------------------------------------------------------------- fitting and running
    def fit(self: _T, samples: ArrayLike, dt: float) -> _T:
        """Learn from one period of points ``[T, *point_shape]`` spaced by ``dt`` seconds."""
        pts = self.manifold.check_point(samples, "samples")
        if pts.ndim != 1 + len(self.manifold.point_shape):
            raise ValueError(
                f"samples: expected one sequence of shape (T, "
                f"{', '.join(map(str, self.manifold.point_shape))}), got {pts.shape}"
            )
        pts = self.manifold.make_continuous(pts)
        self.dmp.fit(self.encode(pts), dt)
        self.violation_ = 0.0
        return self

    def rollout_raw(
        self,
        n_steps: int,
        *,
        dt: float | None = None,
        y0: ArrayLike | None = None,
        z0: ArrayLike | None = None,
        phase: float = 0.0,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
    ) -> Array:
        """The classical DMP's rollout ``[n_steps, embedding_dim]``, before any correction.

        Arguments as in :meth:`PeriodicDMP.rollout`; ``y0`` is a point of the manifold and
        ``z0`` a velocity in embedded coordinates.
        """
        self._require_fit()
        start = None if y0 is None else self._encode_start(y0)
        return self.dmp.rollout(
            n_steps,
            dt=dt,
            y0=start,
            z0=z0,
            phase=phase,
            frequency_scale=frequency_scale,
            amplitude=amplitude,
        )

    def rollout(
        self,
        n_steps: int,
        *,
        dt: float | None = None,
        y0: ArrayLike | None = None,
        z0: ArrayLike | None = None,
        phase: float = 0.0,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
    ) -> Array:
        """Rollout ``[n_steps, *point_shape]`` after the correction onto the manifold.

        Same arguments as :meth:`rollout_raw`. The violation of the uncorrected rollout is
        kept in ``violation_``.
        """
        raw = self.rollout_raw(
            n_steps,
            dt=dt,
            y0=y0,
            z0=z0,
            phase=phase,
            frequency_scale=frequency_scale,
            amplitude=amplitude,
        )
        self.violation_ = self.constraint_violation(raw)
        logger.debug("%s rollout: violation before correction %.3g", self, self.violation_)
        return self.decode(raw)

    def initial_state(self, y0: ArrayLike | None = None, phase: float = 0.0) -> DMPState:
        """Step-interface state (its ``y`` is in embedded coordinates; see :meth:`point`)."""
        self._require_fit()
        if y0 is None:
            return self.dmp.initial_state(phase=phase)
        return self.dmp.initial_state(self._encode_start(y0), phase=phase)

    def _require_fit(self) -> None:
        if not hasattr(self.dmp, "weights_"):
            raise NotFittedError(
                f"model: this {type(self).__name__} is not fitted yet; call fit() first"
            )

    def _encode_start(self, y0: ArrayLike) -> Array:
        """Validate one start point and return its embedding."""
        y = self.manifold.check_point(y0, "y0")
        if y.shape != self.manifold.point_shape:
            raise ValueError(
                f"y0: expected one point of shape {self.manifold.point_shape}, got {y.shape}"
            )
        return self.encode(y[None])[0]

    def step(
        self,
        state: DMPState,
        dt: float,
        *,
        frequency_scale: float = 1.0,
        amplitude: float = 1.0,
        omega: float | None = None,
    ) -> DMPState:
        """Advance the classical DMP by ``dt`` seconds (see :meth:`PeriodicDMP.step`)."""
        return self.dmp.step(
            state, dt, frequency_scale=frequency_scale, amplitude=amplitude, omega=omega
        )

    def point(self, state: DMPState) -> Array:
        """The corrected manifold point of a step-interface state."""
        return self.decode(state.y[None])[0]

    # ---------------------------------------------------------------- serialisation
    def _extra(self) -> dict[str, Any]:
        return {}

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types; :meth:`from_dict` rebuilds a model with a bit-identical rollout."""
        self._require_fit()
        return {
            "format": self.FORMAT,
            "version": VERSION,
            **self._extra(),
            "dmp": self.dmp.to_dict(),
        }

    @classmethod
    def _make(cls: type[_T], d: dict[str, Any]) -> _T:
        return cls()

    @classmethod
    def from_dict(cls: type[_T], d: dict[str, Any]) -> _T:
        check_header(d, cls.FORMAT, VERSION)
        if "dmp" not in d:
            raise ValueError("dmp: missing from the model description")
        obj = cls._make(d)
        inner = PeriodicDMP.from_dict(d["dmp"])
        if inner.manifold != Euclidean(obj.embedding_dim):
            raise ValueError(
                f"dmp: expected a DMP on Euclidean({obj.embedding_dim}), got {inner.manifold!r}"
            )
        obj.dmp = inner
        return obj


class NormalizedQuaternionDMP(_EmbeddedDMP):
    """Unit quaternions (w, x, y, z) as four classical periodic DMPs sharing one phase.

    The rollout of the four coordinates is normalised to unit length afterwards;
    ``violation_`` holds ``max_t | |q_t| - 1 |`` of the last rollout before normalisation.

    Parameters are those of :class:`~rpdmp.PeriodicDMP` (``n_basis``, ``alpha_z``, ``beta_z``,
    ``width``, ``regression``).
    """

    FORMAT = "rpdmp.baselines.normalized_quaternion_dmp"

    def __init__(
        self,
        n_basis: int = 20,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        *,
        width: float | None = None,
        regression: str = "lstsq",
    ) -> None:
        self.manifold = UnitQuaternion()
        super().__init__(n_basis, alpha_z, beta_z, width=width, regression=regression)

    @property
    def embedding_dim(self) -> int:
        return 4

    def encode(self, points: Array) -> Array:
        return np.asarray(points, dtype=float).copy()

    def _encode_start(self, y0: ArrayLike) -> Array:
        # q and -q are one orientation; start on the demonstration's side of the sphere, as
        # the demonstration itself was made sign-continuous, instead of crossing zero.
        q = super()._encode_start(y0)
        return -q if float(q @ self.dmp.goal_) < 0.0 else q

    def decode(self, raw: Array) -> Array:
        raw = np.asarray(raw, dtype=float)
        norm = np.linalg.norm(raw, axis=-1, keepdims=True)
        if np.any(norm <= np.finfo(float).tiny):
            raise ValueError(
                "rollout: the classical DMP reached the zero quaternion; cannot normalise"
            )
        return raw / norm

    def constraint_violation(self, raw: ArrayLike) -> float:
        """``max | |q| - 1 |`` over an unnormalised rollout ``[..., 4]``."""
        q = np.asarray(raw, dtype=float)
        return float(np.max(np.abs(np.linalg.norm(q, axis=-1) - 1.0)))


class CholeskySPDDMP(_EmbeddedDMP):
    """SPD matrices ``[m, m]`` through classical periodic DMPs on their Cholesky factor.

    The ``m (m + 1) / 2`` lower-triangular entries of ``L`` (``S = L L^T``, positive diagonal)
    are the DMP's coordinates, row by row; the rollout is rebuilt as ``L L^T``.
    ``violation_`` holds, for the last rollout, ``max(0, -min_t,i L_ii(t)) / min_i |G_ii|``
    (G: the goal, mean of the demonstrated factors): 0 while every reproduced diagonal entry
    stays positive, positive when the factor crossed zero (``L L^T`` then passed through a
    singular matrix).
    ``min_diagonal_`` is the smallest reproduced diagonal entry itself.
    """

    FORMAT = "rpdmp.baselines.cholesky_spd_dmp"

    def __init__(
        self,
        m: int = 3,
        n_basis: int = 20,
        alpha_z: float = 48.0,
        beta_z: float | None = None,
        *,
        width: float | None = None,
        regression: str = "lstsq",
    ) -> None:
        self.manifold = SPD(m)
        self.m = self.manifold.m
        self._rows, self._cols = np.tril_indices(self.m)
        self._diag = np.flatnonzero(self._rows == self._cols)
        super().__init__(n_basis, alpha_z, beta_z, width=width, regression=regression)

    def __repr__(self) -> str:
        return f"CholeskySPDDMP(m={self.m}, " + super().__repr__().split("(", 1)[1]

    @property
    def embedding_dim(self) -> int:
        return self.m * (self.m + 1) // 2

    def encode(self, points: Array) -> Array:
        lower = np.linalg.cholesky(np.asarray(points, dtype=float))
        return np.asarray(lower[..., self._rows, self._cols])

    def factor(self, raw: ArrayLike) -> Array:
        """Lower-triangular factors ``[..., m, m]`` from embedded coordinates."""
        v = np.asarray(raw, dtype=float)
        lower = np.zeros((*v.shape[:-1], self.m, self.m))
        lower[..., self._rows, self._cols] = v
        return lower

    def decode(self, raw: Array) -> Array:
        lower = self.factor(raw)
        return np.asarray(lower @ np.swapaxes(lower, -1, -2))

    def fit(self, samples: ArrayLike, dt: float) -> CholeskySPDDMP:
        super().fit(samples, dt)
        self.min_diagonal_ = float("nan")
        return self

    @property
    def _demo_min_diagonal(self) -> float:
        # The goal is the mean of the demonstrated factors; its diagonal sets the scale.
        return float(np.min(np.abs(self.dmp.goal_[self._diag])))

    def constraint_violation(self, raw: ArrayLike) -> float:
        """``max(0, -min L_ii) / min |G_ii|`` over a rollout ``[..., m(m+1)/2]`` (G: goal)."""
        self._require_fit()
        v = np.asarray(raw, dtype=float)
        if v.ndim < 1 or v.shape[-1] != self.embedding_dim:
            raise ValueError(f"raw: expected shape (..., {self.embedding_dim}), got {v.shape}")
        low = float(np.min(v[..., self._diag]))
        self.min_diagonal_ = low
        return max(0.0, -low) / self._demo_min_diagonal

    def _extra(self) -> dict[str, Any]:
        return {"m": self.m}

    @classmethod
    def _make(cls, d: dict[str, Any]) -> CholeskySPDDMP:
        try:
            return cls(int(d["m"]))
        except KeyError as exc:
            raise ValueError("m: missing from the model description") from exc


__all__ = ["CholeskySPDDMP", "NormalizedQuaternionDMP"]
