"""Vectorised rotation kernels: unit quaternions (w, x, y, z), rotation vectors, matrices.

One home for every rotation formula the library uses (the manifolds S^3 and SO(3), the impedance
helpers) and code built on it uses (controllers, viewers). Conversions are named
``<target>_from_<source>`` (``matrix_from_quaternion``); operations by what they do
(``quaternion_multiply``). Every function is batched over leading axes. Small-angle branches use
Taylor series whose switch points derive from the float64 machine epsilon, so each series is exact
to rounding where it is used.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import EPS

Array = NDArray[Any]

#: below this angle, sin(x)/x = 1 - x^2/6 + x^4/120 is exact to rounding
SMALL_ANGLE = EPS ** (1.0 / 6.0)


def row_norm(x: Array, keepdims: bool = False) -> Array:
    """``np.linalg.norm(x, axis=-1)`` for a short last axis (3-vectors, quaternions): the
    squares added column by column in order, the same numbers numpy's reduction gives, a few
    times faster on many rows."""
    s = x[..., 0] * x[..., 0]
    for k in range(1, x.shape[-1]):
        s = s + x[..., k] * x[..., k]
    n = np.sqrt(s)
    return n[..., None] if keepdims else n


def quaternion_multiply(a: Array, b: Array) -> Array:
    """Hamilton product ``a * b`` of quaternions ``[..., 4]`` (w, x, y, z)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quaternion_conjugate(q: Array) -> Array:
    """Conjugate (inverse for unit quaternions)."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1:] *= -1.0
    return out


def sinc(x: Array) -> Array:
    """sin(x)/x with a Taylor branch near 0."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < SMALL_ANGLE
    safe = np.where(small, 1.0, x)
    x2 = x * x
    return np.where(small, 1.0 - x2 / 6.0 + x2 * x2 / 120.0, np.sin(safe) / safe)


def quaternion_exp(v: Array) -> Array:
    """exp of a pure quaternion ``(0, v)``, ``v`` ``[..., 3]``: ``(cos|v|, sinc(|v|) v)``."""
    n = row_norm(v)
    return np.concatenate([np.cos(n)[..., None], sinc(n)[..., None] * v], axis=-1)


def quaternion_log(q: Array) -> Array:
    """log of a unit quaternion as the 3-vector ``theta * axis`` with theta = atan2(|v|, w).

    No hemisphere choice: ``q`` and ``-q`` give different results (theta in [0, pi]), which is
    the logarithm of S^3. At ``q = -1`` the axis is undefined and the x axis is returned.
    """
    w = q[..., 0]
    v = q[..., 1:]
    s = row_norm(v)
    theta = np.arctan2(s, w)
    # theta / s = atan(x) / (x w) with x = s / w; series atan(x)/x = 1 - x^2/3 + x^4/5 near 0
    small = s < SMALL_ANGLE
    safe_s = np.where(small, 1.0, s)
    safe_w = np.where(w > 0, w, 1.0)
    x2 = (s / safe_w) ** 2
    factor = np.where(small, (1.0 - x2 / 3.0 + x2 * x2 / 5.0) / safe_w, theta / safe_s)
    out = factor[..., None] * v
    anti = small & (w <= 0)
    if np.any(anti):
        # Antipodal: any axis is a valid answer; keep it finite and deterministic.
        axis = np.where(s[..., None] > 0, v / np.where(s > 0, s, 1.0)[..., None], [1.0, 0.0, 0.0])
        out = np.where(anti[..., None], theta[..., None] * axis, out)
    return out


def skew_from_vector(w: Array) -> Array:
    """Skew-symmetric matrix ``[w]x`` of ``w`` ``[..., 3]``."""
    z = np.zeros(w.shape[:-1])
    x, y, zz = w[..., 0], w[..., 1], w[..., 2]
    return np.stack(
        [
            np.stack([z, -zz, y], axis=-1),
            np.stack([zz, z, -x], axis=-1),
            np.stack([-y, x, z], axis=-1),
        ],
        axis=-2,
    )


def vector_from_skew(m: Array) -> Array:
    """Inverse of :func:`skew_from_vector`, using the antisymmetric part of ``m``."""
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )


def matrix_from_quaternion(q: Array) -> Array:
    """Rotation matrices ``[..., 3, 3]`` from unit quaternions ``[..., 4]`` (w, x, y, z)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quaternion_from_matrix(r: Array) -> Array:
    """Unit quaternions (w >= 0) from rotation matrices, Shepperd's method, vectorised."""
    r = np.asarray(r, dtype=float)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    tr = m00 + m11 + m22
    # Four candidate formulas; pick the numerically largest pivot per matrix.
    m01, m02, m10 = r[..., 0, 1], r[..., 0, 2], r[..., 1, 0]
    m12, m20, m21 = r[..., 1, 2], r[..., 2, 0], r[..., 2, 1]
    cand = np.stack(
        [
            np.stack([1 + tr, m21 - m12, m02 - m20, m10 - m01], -1),
            np.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            np.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            np.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    pivots = np.stack([tr, m00, m11, m22], axis=-1)
    idx = np.argmax(pivots, axis=-1)
    q = np.take_along_axis(cand, idx[..., None, None], axis=-2)[..., 0, :]
    q = q / row_norm(q, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def rotvec_from_matrix(r: Array) -> Array:
    """Rotation vector (angle in [0, pi]) of rotation matrices, robust near 0 and pi."""
    return 2.0 * quaternion_log(quaternion_from_matrix(r))


def matrix_from_rotvec(w: Array) -> Array:
    """Rodrigues' formula with Taylor branches near 0."""
    w = np.asarray(w, dtype=float)
    theta = row_norm(w)
    small = theta < SMALL_ANGLE
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(t) / t)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - np.cos(t)) / (t * t))
    k = skew_from_vector(w)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def rotate_vector(q: Array, v: Array) -> Array:
    """Rotate vectors ``v`` ``[..., 3]`` by unit quaternions ``q``."""
    qv = q[..., 1:]
    t = 2.0 * np.cross(qv, v)
    return v + q[..., :1] * t + np.cross(qv, t)


def quaternion_from_rotvec(rotvec: Array) -> Array:
    """Unit quaternions of rotation vectors ``[..., 3]`` (angle = norm, in rad)."""
    return quaternion_exp(0.5 * np.asarray(rotvec, dtype=float))


def rotvec_from_quaternion(q: Array) -> Array:
    """Rotation vectors (angle in [0, pi], the short way round) of unit quaternions."""
    q = np.asarray(q, dtype=float)
    return 2.0 * quaternion_log(np.where(q[..., :1] < 0.0, -q, q))


__all__ = [
    "SMALL_ANGLE",
    "matrix_from_quaternion",
    "matrix_from_rotvec",
    "quaternion_conjugate",
    "quaternion_exp",
    "quaternion_from_matrix",
    "quaternion_from_rotvec",
    "quaternion_log",
    "quaternion_multiply",
    "rotate_vector",
    "rotvec_from_matrix",
    "rotvec_from_quaternion",
    "sinc",
    "skew_from_vector",
    "vector_from_skew",
]
