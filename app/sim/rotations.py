"""Small-array rotation maths on unit quaternions ``[..., 4]`` ordered w, x, y, z.

Plain numpy, cheap enough to call every control step (scipy's Rotation costs 70-100 us per
call). The batched kernels are the library's (:mod:`rpdmp.rotations`); the single-point versions
below are the control loop's fast paths. Conversions to PyBullet's x, y, z, w order live in
:mod:`app.quaternions`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from rpdmp.rotations import quaternion_conjugate, quaternion_multiply, rotvec_from_quaternion

Array = NDArray[np.float64]


def orientation_error(q_desired: Array, q_actual: Array) -> Array:
    """World-frame rotation ``Log(Q_d Q_a^-1)`` ``[..., 3]`` (rad) from actual to desired."""
    return rotvec_from_quaternion(quaternion_multiply(q_desired, quaternion_conjugate(q_actual)))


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
    """Hamilton product of one pair (4,) in scalar arithmetic (per-step use; batched:
    :func:`rpdmp.rotations.quaternion_multiply`)."""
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
    """Quaternion of one rotation vector (3,) in scalar arithmetic (batched:
    :func:`rpdmp.rotations.quaternion_from_rotvec`)."""
    x, y, z = (float(v) for v in r)
    a = math.sqrt(x * x + y * y + z * z)
    k = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    return np.array([math.cos(0.5 * a), x * k, y * k, z * k])
