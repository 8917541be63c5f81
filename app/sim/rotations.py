"""Small-array rotation maths on unit quaternions ``[..., 4]`` ordered w, x, y, z.

Plain numpy, cheap enough to call every control step (scipy's Rotation costs 70-100 us per
call). Conversions to PyBullet's x, y, z, w order live in :mod:`app.sim.robot`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def quat_multiply(a: Array, b: Array) -> Array:
    """Hamilton product ``a b`` of quaternions ``[..., 4]`` (w, x, y, z)."""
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


def quat_conjugate(q: Array) -> Array:
    """Conjugate (the inverse of a unit quaternion) ``[..., 4]``."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotvec_from_quat(q: Array) -> Array:
    """Rotation vector ``[..., 3]`` (axis times angle in [0, pi]) of unit quaternions ``[..., 4]``.

    Takes the short way round (q and -q give the same vector), as a controller error must.
    """
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    w = np.clip(q[..., :1], -1.0, 1.0)
    angle = 2.0 * np.arctan2(s, w)
    # angle / s -> 2 as s -> 0 (first-order Taylor term of 2 atan(s / w) / s with w -> 1)
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0)
    return v * scale


def quat_from_rotvec(r: Array) -> Array:
    """Unit quaternions ``[..., 4]`` of rotation vectors ``[..., 3]``."""
    a = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * a
    k = np.where(a > 1e-12, np.sin(half) / np.maximum(a, 1e-300), 0.5)
    return np.concatenate([np.cos(half), r * k], axis=-1)


def orientation_error(q_desired: Array, q_actual: Array) -> Array:
    """World-frame rotation ``Log(Q_d Q_a^-1)`` ``[..., 3]`` (rad) from actual to desired."""
    return rotvec_from_quat(quat_multiply(q_desired, quat_conjugate(q_actual)))


def matrix_from_quat(q: Array) -> Array:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions ``[..., 4]`` (w, x, y, z)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def angular_velocity_from_quats(q: Array, dt: float) -> Array:
    """World-frame angular velocities ``[T, 3]`` of a sampled orientation path.

    Central differences inside;

    one-sided at the ends.
    """
    n = len(q)
    if n < 2:
        return np.zeros((n, 3))
    fwd = orientation_error(q[1:], q[:-1]) / dt  # (T-1, 3): rotation from t to t+1
    out = np.empty((n, 3))
    out[0] = fwd[0]
    out[-1] = fwd[-1]
    out[1:-1] = 0.5 * (fwd[1:] + fwd[:-1])
    return out


def orientation_error_single(q_desired: Array, q_actual: Array) -> Array:
    """:func:`orientation_error` for one pair of quaternions (4,), in scalar arithmetic.

    The control loop calls this every millisecond; for a single pair, float arithmetic is
    several times faster than the broadcasting version.
    """
    aw, ax, ay, az = (float(v) for v in q_desired)
    bw, bx, by, bz = (float(v) for v in q_actual)
    # q_d * conj(q_a)
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0
    return np.array([x * k, y * k, z * k])


def quat_multiply_single(a: Array, b: Array) -> Array:
    """:func:`quat_multiply` for one pair (4,), in scalar arithmetic (per-step use)."""
    aw, ax, ay, az = (float(v) for v in a)
    bw, bx, by, bz = (float(v) for v in b)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_from_rotvec_single(r: Array) -> Array:
    """:func:`quat_from_rotvec` for one rotation vector (3,), in scalar arithmetic."""
    x, y, z = (float(v) for v in r)
    a = math.sqrt(x * x + y * y + z * z)
    k = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    return np.array([math.cos(0.5 * a), x * k, y * k, z * k])
