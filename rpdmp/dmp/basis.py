"""Von Mises basis functions on the phase circle."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..manifolds.base import Array

#: default width factor, h = WIDTH_FACTOR * n_basis. The paper uses 2.5; with global least
#: squares, wider bases (neighbours overlapping at 1/e) fit smooth cycles 10-100x better at
#: N = 20 (bench/bench_library.py prints the comparison).
WIDTH_FACTOR = 1.0
#: LWR takes a per-basis weighted mean, which needs narrow bases: the paper's h = 2.5 N
WIDTH_FACTOR_LWR = 2.5


def centers(n_basis: int) -> Array:
    """Centres ``c_i = 2 pi i / N``."""
    return 2.0 * np.pi * np.arange(n_basis) / n_basis


def default_width(n_basis: int, regression: str = "lstsq") -> float:
    """Default width h for ``n_basis`` functions and the given regression method."""
    return (WIDTH_FACTOR_LWR if regression == "lwr" else WIDTH_FACTOR) * n_basis


def activations(phase: ArrayLike, c: Array, h: float) -> Array:
    """``psi_i(phi) = exp(h (cos(phi - c_i) - 1))``, shape ``[..., N]``."""
    phi = np.asarray(phase, dtype=float)[..., None]
    # cos(phi - c) = cos phi cos c + sin phi sin c: two cosines per phase, not one per basis
    return np.exp(h * (np.cos(phi) * np.cos(c) + np.sin(phi) * np.sin(c) - 1.0))


def features(phase: ArrayLike, c: Array, h: float) -> Array:
    """Normalised activations ``psi_i / sum_j psi_j``, shape ``[..., N]``."""
    psi = activations(phase, c, h)
    return psi / np.sum(psi, axis=-1, keepdims=True)
