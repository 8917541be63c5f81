"""Weight estimation for the forcing term: batch least squares, LWR, recursive least squares."""

from __future__ import annotations

import numpy as np

from ..manifolds.base import Array

METHODS = ("lstsq", "lwr", "rls")
#: relative Tikhonov regularisation of the batch solve (keeps ill-conditioned bases solvable)
RIDGE = 1e-10


def check_method(method: str) -> str:
    if method not in METHODS:
        raise ValueError(f"regression: unknown method {method!r}; expected one of {list(METHODS)}")
    return method


def fit_lstsq(phi: Array, target: Array, ridge: float = RIDGE) -> Array:
    """Global least squares ``min_W |Phi W - F|^2`` over normalised features ``Phi`` [T, N]."""
    a = phi.T @ phi
    a[np.diag_indices_from(a)] += ridge * np.trace(a) / a.shape[0]
    return np.linalg.solve(a, phi.T @ target)


def fit_lwr(psi: Array, target: Array) -> Array:
    """Locally weighted regression: per-basis weighted mean ``w_i = sum psi_i f / sum psi_i``."""
    return (psi.T @ target) / np.sum(psi, axis=0)[:, None]


class RecursiveLeastSquares:
    """Recursive least squares with forgetting factor ``lam`` (1 = no forgetting).

    With ``lam = 1`` and a large initial covariance the estimate converges to the batch
    least-squares solution; ``update`` can be called sample by sample for online learning.
    """

    def __init__(self, n_features: int, n_outputs: int, lam: float = 1.0, p0: float = 1e6) -> None:
        if not 0.0 < lam <= 1.0:
            raise ValueError(f"forgetting: expected 0 < lam <= 1, got {lam!r}")
        self.lam = float(lam)
        self.weights = np.zeros((n_features, n_outputs))
        self.cov = np.eye(n_features) * float(p0)

    def update(self, x: Array, y: Array) -> None:
        """One sample: features ``x`` [N], target ``y`` [d]."""
        px = self.cov @ x
        gain = px / (self.lam + x @ px)
        self.weights += np.outer(gain, y - x @ self.weights)
        self.cov = (self.cov - np.outer(gain, px)) / self.lam

    def update_batch(self, xs: Array, ys: Array) -> None:
        for x, y in zip(xs, ys, strict=True):
            self.update(x, y)
