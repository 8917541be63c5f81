"""Quaternion order at the studio's boundaries: the one place it is converted.

Inside the studio quaternions are w, x, y, z (as viser and pytransform3d). PyBullet, ROS 2 and
Foxglove use x, y, z, w; every conversion at those boundaries calls one of these two functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[Any]


def wxyz_from_xyzw(q: ArrayLike) -> Array:
    """Reorder quaternions ``(..., 4)`` from x, y, z, w (ROS, Foxglove, PyBullet) to w, x, y, z."""
    a = np.asarray(q, dtype=np.float64)
    if a.shape[-1:] != (4,):
        raise ValueError(f"q: expected shape (..., 4) in x, y, z, w order, got {a.shape}")
    return np.concatenate([a[..., 3:], a[..., :3]], axis=-1)


def xyzw_from_wxyz(q: ArrayLike) -> Array:
    """Reorder quaternions ``(..., 4)`` from w, x, y, z (the studio) to x, y, z, w."""
    a = np.asarray(q, dtype=np.float64)
    if a.shape[-1:] != (4,):
        raise ValueError(f"q: expected shape (..., 4) in w, x, y, z order, got {a.shape}")
    return np.concatenate([a[..., 1:], a[..., :1]], axis=-1)
