"""Symmetric positive-definite matrices with the affine-invariant metric.

Coordinates of a tangent vector B at S are the Mandel vector of the *whitened* matrix
``S^-1/2 B S^-1/2`` (diagonal first, then sqrt(2) times the upper off-diagonal entries, row by
row). The affine-invariant norm of B is exactly the Euclidean norm of its coordinates, and
scaling every matrix by a constant leaves coordinates unchanged: a DMP in these coordinates does
not depend on the unit of stiffness.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg.lapack import dsyev as _dsyev

from .._checks import SYM_TOL
from .base import Array, Manifold


def _mT(a: Array) -> Array:
    return np.swapaxes(a, -1, -2)


def sym_funcm(s: Array, func: Any, remember: bool = False) -> Array:
    """``V f(L) V^T`` for symmetric ``s = V L V^T`` (``remember``: see :func:`eigh`)."""
    lam, vec = eigh(s, remember)
    return (vec * func(lam)[..., None, :]) @ _mT(vec)


def _eigh1(a: Array) -> tuple[Array, Array]:
    """Eigendecomposition of one small symmetric matrix.

    Calls LAPACK's dsyev directly: about 4x less overhead than ``np.linalg.eigh`` for a 3x3,
    which matters in a 1 kHz control loop. Falls back to numpy if LAPACK reports a failure.
    """
    lam, vec, info = _dsyev(a)
    if info != 0:
        return np.linalg.eigh(a)
    return lam, vec


#: batched eigendecompositions remembered (a fit decomposes the same samples several times)
CACHE_SIZE = 4
#: arrays smaller than this many matrices are decomposed again rather than looked up
CACHE_MIN = 64
_cache_lock = threading.Lock()


class _Key:
    """An array's content as a cache key: hashed by its shape and ends (hashing every byte of
    a thousand matrices costs a tenth of their decomposition), equal only to the same bytes."""

    __slots__ = ("data", "hash", "shape")

    def __init__(self, a: Array) -> None:
        self.shape = a.shape
        self.data = a.tobytes()
        self.hash = hash((self.shape, self.data[:512], self.data[-512:]))

    def __hash__(self) -> int:
        return self.hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Key) and self.shape == other.shape and self.data == other.data


_cache: OrderedDict[_Key, tuple[Array, Array]] = OrderedDict()


def eigh(a: Array, remember: bool = False) -> tuple[Array, Array]:
    """``np.linalg.eigh`` of symmetric matrices ``[..., m, m]``; ``remember`` large batches.

    Validating a fit's samples, their log-Euclidean mean and whitening at them decompose the
    same array: those calls remember it. The last CACHE_SIZE batches are kept (by content, so a
    changed array is decomposed again) and returned read-only.
    """
    a = np.asarray(a, dtype=float)
    if a.ndim == 2:
        return _eigh1(a)
    if not remember or a.ndim < 3 or a.shape[0] < CACHE_MIN:
        return np.linalg.eigh(a)  # type: ignore[return-value]
    key = _Key(a)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    lam, vec = np.linalg.eigh(a)
    lam.flags.writeable = False
    vec.flags.writeable = False
    with _cache_lock:
        _cache[key] = (lam, vec)
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return lam, vec


def clear_cache() -> None:
    """Forget every remembered decomposition (benchmarks time a fit from cold)."""
    with _cache_lock:
        _cache.clear()


#: whitened matrices within this Frobenius distance of the identity take their log by a series
SERIES_MAX_NORM = 0.2
_EPS = float(np.finfo(float).eps)


def _inv3(b: Array) -> Array:
    """Inverses of symmetric 3x3 matrices ``[n, 3, 3]`` by their adjugates (well conditioned
    here: the callers' matrices are within 0.2 of twice the identity)."""
    a00, a11, a22 = b[:, 0, 0], b[:, 1, 1], b[:, 2, 2]
    a01, a02, a12 = b[:, 0, 1], b[:, 0, 2], b[:, 1, 2]
    c00 = a11 * a22 - a12 * a12
    c11 = a00 * a22 - a02 * a02
    c22 = a00 * a11 - a01 * a01
    c01 = a02 * a12 - a22 * a01
    c02 = a01 * a12 - a11 * a02
    c12 = a01 * a02 - a00 * a12
    det = a00 * c00 + a01 * c01 + a02 * c02
    out = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=-1) / det[:, None]
    return out.reshape(-1, 3, 3)


# the six entries (00, 11, 22, 01, 02, 12) of symmetric 3x3 matrices: the product of two that
# commute is symmetric, entry i = sum_k a[_PA[i, k]] * b[_PB[i, k]]
_UPPER3 = (np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2]))
_PA = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2], [0, 3, 4], [0, 3, 4], [3, 1, 5]])
_PB = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2], [3, 1, 5], [4, 5, 2], [4, 5, 2]])


def _sym3_product(a: Array, b: Array) -> Array:
    """Entries ``[6, n]`` of the products of commuting symmetric 3x3 matrices (entries)."""
    return np.einsum("ikn,ikn->in", a[_PA], b[_PB])


def _atanh_series3(e: Array, k: int) -> Array:
    """Entries ``[6, n]`` of ``logm(I + e) = 2 sum_{j<k} x^(2j+1) / (2j+1)``,
    ``x = e (2I + e)^-1``, for symmetric 3x3 ``e`` ``[n, 3, 3]``: products of commuting
    symmetric matrices need only their six entries."""
    ec = np.ascontiguousarray(e[:, _UPPER3[0], _UPPER3[1]].T)
    b = ec.copy()
    b[:3] += 2.0
    # adjugate of b over its determinant
    inv = np.stack(
        [
            b[1] * b[2] - b[5] * b[5],
            b[0] * b[2] - b[4] * b[4],
            b[0] * b[1] - b[3] * b[3],
            b[4] * b[5] - b[2] * b[3],
            b[3] * b[5] - b[1] * b[4],
            b[3] * b[4] - b[0] * b[5],
        ]
    )
    inv /= b[0] * inv[0] + b[3] * inv[3] + b[4] * inv[4]
    x = _sym3_product(ec, inv)
    if k == 1:
        return 2.0 * x
    x2 = _sym3_product(x, x)
    poly = x2 * (1.0 / (2 * k - 1))
    for j in range(k - 2, 0, -1):
        poly[:3] += 1.0 / (2 * j + 1)
        poly = _sym3_product(x2, poly)
    poly[:3] += 1.0
    return 2.0 * _sym3_product(x, poly)


def _sqrt_and_invsqrt(s: Array) -> tuple[Array, Array]:
    lam, vec = eigh(s, remember=True)
    r = np.sqrt(lam)
    return (vec * r[..., None, :]) @ _mT(vec), (vec / r[..., None, :]) @ _mT(vec)


def _invsqrt(s: Array) -> Array:
    """``s^-1/2`` alone (whitening needs no ``s^1/2``)."""
    lam, vec = eigh(s, remember=True)
    return (vec / np.sqrt(lam)[..., None, :]) @ _mT(vec)


class SPD(Manifold):
    """SPD matrices ``[..., m, m]`` (stiffness, damping, covariance)."""

    def __init__(self, m: int = 3, sym_tol: float = SYM_TOL) -> None:
        if not isinstance(m, (int, np.integer)) or isinstance(m, bool) or m < 1:
            raise ValueError(f"m: expected a positive integer, got {m!r}")
        self.m = int(m)
        self.point_shape = (self.m, self.m)
        self.dim = self.m * (self.m + 1) // 2
        self.sym_tol = float(sym_tol)
        iu = np.triu_indices(self.m, k=1)
        self._rows = np.concatenate([np.arange(self.m), iu[0]])
        self._cols = np.concatenate([np.arange(self.m), iu[1]])
        self._scale = np.concatenate([np.ones(self.m), np.full(len(iu[0]), np.sqrt(2.0))])
        self._flat = self._rows * self.m + self._cols
        # for each of the m*m entries: which Mandel component, and the factor to apply
        full = np.zeros((self.m, self.m), dtype=int)
        full[self._rows, self._cols] = np.arange(self.dim)
        full[self._cols, self._rows] = np.arange(self.dim)
        self._gather = full.ravel()
        self._inv_scale = (1.0 / self._scale)[self._gather]

    def __repr__(self) -> str:
        return f"SPD({self.m})"

    # ---------------------------------------------------------------- validation
    def _check_constraint(self, arr: Array, name: str) -> None:
        self._checked_clean(arr, name)

    def _checked_clean(self, arr: Array, name: str) -> Array:
        """Raise ValueError unless ``arr`` holds SPD matrices; return them symmetrised."""
        flat = arr.reshape(*arr.shape[:-2], self.m * self.m)
        off = self._flat[self.m :]  # upper entries against their mirrors below the diagonal
        low = self._cols[self.m :] * self.m + self._rows[self.m :]
        asym = np.abs(flat[..., off] - flat[..., low]).max(axis=-1, initial=0.0)
        size = np.abs(flat).max(axis=-1)
        if np.any(asym > self.sym_tol * np.maximum(size, np.finfo(float).tiny)):
            raise ValueError(
                f"{name}: matrix is not symmetric (relative asymmetry > {self.sym_tol:g})"
            )
        # the same decomposition as the symmetrised matrices' later ones (see eigh)
        clean = self._clean(arr)
        lam = eigh(clean, remember=True)[0] if arr.ndim == 3 else np.linalg.eigvalsh(clean)
        bad = lam[..., 0] <= self.m * np.finfo(float).eps * np.abs(lam[..., -1])
        if np.any(bad):
            raise ValueError(
                f"{name}: matrix is not positive definite (smallest eigenvalue "
                f"{float(np.min(lam[..., 0])):.3g})"
            )
        return clean

    def _clean(self, arr: Array) -> Array:
        return 0.5 * (arr + _mT(arr))

    def check_point(self, x: ArrayLike, name: str = "point") -> Array:
        arr = self._check_shape(x, name)
        return self._checked_clean(arr, name)

    # ---------------------------------------------------------------- Mandel notation
    def mandel(self, sym: ArrayLike) -> Array:
        """Mandel vector ``[..., m(m+1)/2]`` of symmetric matrices ``[..., m, m]``."""
        a = np.asarray(sym, dtype=float)
        flat = a.reshape(*a.shape[:-2], self.m * self.m)
        return flat[..., self._flat] * self._scale

    def unmandel(self, vec: ArrayLike) -> Array:
        """Symmetric matrices from Mandel vectors."""
        v = np.asarray(vec, dtype=float)
        out = v[..., self._gather] * self._inv_scale
        return out.reshape(*v.shape[:-1], self.m, self.m)

    # ---------------------------------------------------------------- maps
    def exp(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        s = np.asarray(base_point, dtype=float)
        half, ihalf = _sqrt_and_invsqrt(s)
        inner = ihalf @ np.asarray(tangent_vec, dtype=float) @ ihalf
        out = half @ sym_funcm(0.5 * (inner + _mT(inner)), np.exp) @ half
        return 0.5 * (out + _mT(out))

    def log(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        s = np.asarray(base_point, dtype=float)
        half, ihalf = _sqrt_and_invsqrt(s)
        inner = ihalf @ np.asarray(point, dtype=float) @ ihalf
        out = half @ sym_funcm(0.5 * (inner + _mT(inner)), np.log) @ half
        return 0.5 * (out + _mT(out))

    def to_coords(self, tangent_vec: ArrayLike, base_point: ArrayLike) -> Array:
        _, ihalf = _sqrt_and_invsqrt(np.asarray(base_point, dtype=float))
        return self.mandel(ihalf @ np.asarray(tangent_vec, dtype=float) @ ihalf)

    def from_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        half, _ = _sqrt_and_invsqrt(np.asarray(base_point, dtype=float))
        return half @ self.unmandel(coords) @ half

    def _mandel_funcm(self, sym: Array, func: Any) -> Array:
        """``mandel(V f(L) V^T)`` of symmetric ``sym = V L V^T``, building only the m(m+1)/2
        entries the Mandel vector holds."""
        lam, vec = eigh(sym)
        fv = vec * func(lam)[..., None, :]
        entries = np.einsum("...ik,...ik->...i", fv[..., self._rows, :], vec[..., self._cols, :])
        return entries * self._scale

    def log_coords(self, point: ArrayLike, base_point: ArrayLike) -> Array:
        ihalf = _invsqrt(np.asarray(base_point, dtype=float))
        # eigh reads one triangle only: the whitened matrix needs no symmetrising
        return self._mandel_funcm(ihalf @ np.asarray(point, dtype=float) @ ihalf, np.log)

    def log_coords_many(self, points: tuple[ArrayLike, ...], base_point: ArrayLike) -> list[Array]:
        # one eigendecomposition of the base points serves every point array
        ihalf = _invsqrt(np.asarray(base_point, dtype=float))
        out = []
        for p in points:
            # eigh reads one triangle only: the whitened matrix needs no symmetrising
            p = np.asarray(p, dtype=float)
            if p.shape == self.point_shape and ihalf.ndim > 2:
                # one point (the goal) against every base: its first product is one GEMM
                inner = (ihalf.reshape(-1, self.m) @ p).reshape(ihalf.shape) @ ihalf
            else:
                inner = ihalf @ p @ ihalf
            out.append(self._log_whitened(inner))
        return out

    def _log_whitened(self, inner: Array) -> Array:
        """``mandel(logm(inner))`` of whitened matrices; those near the identity (a point's
        log to a nearby one, such as consecutive samples) by a series, the others by eigh."""
        if inner.ndim != 3 or inner.shape[0] < CACHE_MIN:
            return self._mandel_funcm(inner, np.log)
        e = inner - np.eye(self.m)
        r = np.sqrt(np.einsum("...ij,...ij->...", e, e))  # bounds the spectral norm
        if r.max() <= SERIES_MAX_NORM:
            return self._log_near_identity(e, float(r.max()))
        near = r <= SERIES_MAX_NORM
        if not np.any(near):
            return self._mandel_funcm(inner, np.log)
        out = np.empty((*inner.shape[:-2], self.dim))
        out[near] = self._log_near_identity(e[near], float(r[near].max()))
        out[~near] = self._mandel_funcm(inner[~near], np.log)
        return out

    def _log_near_identity(self, e: Array, r: float) -> Array:
        """``mandel(logm(I + e))`` for symmetric ``e`` of spectral norm <= ``r`` < 2.

        ``logm(I + e) = 2 atanh(x)`` with ``x = e (2I + e)^-1`` (symmetric: the factors
        commute), ``|x| <= r / (2 - r)``: the odd series ``2 sum x^(2k+1) / (2k+1)`` is cut where
        its remainder falls below a quarter of the rounding of its first term, so the result is
        as accurate as the eigendecomposition's (more so for tiny ``e``).
        """
        xn = r / (2.0 - r)
        # remainder after the x^(2K-1) term <= 2 xn^(2K+1) / ((2K+1)(1 - xn^2))
        k = 1
        while 2.0 * xn ** (2 * k + 1) / ((2 * k + 1) * (1.0 - xn * xn)) > 0.25 * _EPS * xn:
            k += 1
        if self.m == 3:
            return _atanh_series3(e, k).T * self._scale
        eye = np.eye(self.m)
        x = e @ np.linalg.inv(e + 2.0 * eye)
        if k == 1:
            return 2.0 * self.mandel(x)
        x2 = x @ x
        poly = x2 * (1.0 / (2 * k - 1))
        for j in range(k - 2, 0, -1):
            poly = x2 @ (poly + eye * (1.0 / (2 * j + 1)))
        return 2.0 * self.mandel(x @ (poly + eye))

    def exp_coords(self, coords: ArrayLike, base_point: ArrayLike) -> Array:
        half, _ = _sqrt_and_invsqrt(np.asarray(base_point, dtype=float))
        out = half @ sym_funcm(self.unmandel(coords), np.exp) @ half
        return 0.5 * (out + _mT(out))

    # ---------------------------------------------------------------- fast paths (one point)
    def frame1(self, base_point: Array) -> Any:
        lam, vec = _eigh1(base_point)
        r = np.sqrt(lam)
        return (vec * r) @ vec.T, (vec / r) @ vec.T

    def log1(self, point: Array, base_point: Array, frame: Any) -> Array:
        ihalf = frame[1]
        lam, vec = _eigh1(ihalf @ point @ ihalf)
        return self.mandel((vec * np.log(lam)) @ vec.T)

    def exp1(self, coords: Array, base_point: Array, frame: Any) -> Array:
        half = frame[0]
        lam, vec = _eigh1(self.unmandel(coords))
        out = half @ ((vec * np.exp(lam)) @ vec.T) @ half
        return 0.5 * (out + out.T)

    def transport1(
        self, coords: Array, base_point: Array, end_point: Array, frame: Any, end_frame: Any
    ) -> Array:
        half, ihalf = frame
        lam, vec = _eigh1(ihalf @ end_point @ ihalf)
        u = end_frame[1] @ half @ ((vec * np.sqrt(lam)) @ vec.T)
        return self.mandel(u @ self.unmandel(coords) @ u.T)

    def inner(self, tangent_a: ArrayLike, tangent_b: ArrayLike, base_point: ArrayLike) -> Array:
        _, ihalf = _sqrt_and_invsqrt(np.asarray(base_point, dtype=float))
        a = ihalf @ np.asarray(tangent_a, dtype=float) @ ihalf
        b = ihalf @ np.asarray(tangent_b, dtype=float) @ ihalf
        return np.sum(a * b, axis=(-1, -2))

    def dist(self, point_a: ArrayLike, point_b: ArrayLike) -> Array:
        _, ihalf = _sqrt_and_invsqrt(np.asarray(point_a, dtype=float))
        inner = ihalf @ np.asarray(point_b, dtype=float) @ ihalf
        lam = np.linalg.eigvalsh(0.5 * (inner + _mT(inner)))
        return np.sqrt(np.sum(np.log(lam) ** 2, axis=-1))

    def parallel_transport(
        self, tangent_vec: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        # P(B) = E B E^T with E = (A S^-1)^1/2 = S^1/2 (S^-1/2 A S^-1/2)^1/2 S^-1/2
        s = np.asarray(base_point, dtype=float)
        a = np.asarray(end_point, dtype=float)
        half, ihalf = _sqrt_and_invsqrt(s)
        m = ihalf @ a @ ihalf
        e = half @ sym_funcm(0.5 * (m + _mT(m)), np.sqrt) @ ihalf
        return e @ np.asarray(tangent_vec, dtype=float) @ _mT(e)

    def transport_coords(
        self, coords: ArrayLike, base_point: ArrayLike, end_point: ArrayLike
    ) -> Array:
        # In whitened coordinates transport is the orthogonal conjugation W -> U W U^T with
        # U = A^-1/2 S^1/2 (S^-1/2 A S^-1/2)^1/2.
        s = np.asarray(base_point, dtype=float)
        a = np.asarray(end_point, dtype=float)
        half, ihalf = _sqrt_and_invsqrt(s)
        _, a_ihalf = _sqrt_and_invsqrt(a)
        m = ihalf @ a @ ihalf
        u = a_ihalf @ half @ sym_funcm(0.5 * (m + _mT(m)), np.sqrt)
        return self.mandel(u @ self.unmandel(coords) @ _mT(u))

    def _initial_mean(self, pts: Array, w: Array) -> Array:
        # The log-Euclidean mean is close to the affine-invariant one and always SPD.
        return sym_funcm(np.einsum("n,nij->ij", w, sym_funcm(pts, np.log, True)), np.exp)

    def _goal_start(self, samples: Array) -> Array:
        # the log-Euclidean mean of every sample, from the decomposition their validation
        # remembered: no decomposition of the goal's subsample
        w = np.full(samples.shape[0], 1.0 / samples.shape[0])
        return self._initial_mean(samples, w)

    def random_point(
        self, rng: np.random.Generator, size: int | tuple[int, ...] | None = None
    ) -> Array:
        shape = () if size is None else ((size,) if isinstance(size, int) else tuple(size))
        a = rng.standard_normal((*shape, self.m, self.m))
        return sym_funcm(0.5 * (a + _mT(a)), np.exp)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "SPD", "m": self.m}
