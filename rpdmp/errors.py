"""The three errors a fit reports, per channel, in the channel's own unit.

- ``shape``: each kept sample against the model at the phase the fit assigned it, so a
  person's wavering rate does not count;
- ``timing``: each kept sample against the model run forward in time from the kept span's
  start at the learned period (the rate wobble counts);
- ``spread``: each kept sample against the recording's own mean cycle at its phase (with the
  slow drift of the mean removed): the cycle-to-cycle variation, the floor a model can reach.
  A single period has nothing to compare with: its spread is None. Fitted to several
  recordings, the spread includes their differences from each other.

Not one of the three: ``fit_report_["channels"][name]["cycle_fit_error_mean"/"_max"]`` is the
DMP's rollout against the mean cycle it was fitted to (the regression error of the basis).

Distances: position and extra channels Euclidean (m for position), orientation the rotation
angle (rad, q and -q alike), stiffness the Frobenius norm of the difference (N/m).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .manifolds.base import Array
from .rotations import quaternion_from_matrix, row_norm

#: the unit each channel's errors are given in
UNITS = {"position": "m", "orientation": "rad", "stiffness": "N/m"}
#: a shape error this many times the recording's own spread is flagged
SHAPE_FLAG_RATIO = 2.0
#: a cycle-to-cycle spread this large a fraction of the cycle's size is flagged
SPREAD_FLAG_FRACTION = 0.25
#: ... unless it is below this fraction of the cycle's size: on clean recordings the spread
#: is near zero, and a shape error of 0.5 % of the motion is no sign of a wrong span or period
SHAPE_FLAG_FLOOR = 5e-3

NAMES = ("shape", "timing", "spread")


def rotation_angle(a: Array, b: Array) -> Array:
    """Angle (rad) of the rotation between unit quaternions ``[..., 4]`` (q and -q alike).

    From the chord between the quaternions: accurate near zero, where arccos of the dot product
    is not.
    """
    sign = np.where(np.sum(a * b, axis=-1) < 0.0, -1.0, 1.0)[..., None]
    chord = row_norm(a - sign * b)
    return np.asarray(4.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0)))


def channel_distance(name: str, a: Array, b: Array) -> Array:
    """Per-sample distance between two sample arrays of channel ``name`` (see module doc)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if name == "orientation":  # quaternions (..., 4) or rotation matrices (..., 3, 3), mixed
        if a.shape[-2:] == (3, 3):
            a = quaternion_from_matrix(a)
        if b.shape[-2:] == (3, 3):
            b = quaternion_from_matrix(b)
        return rotation_angle(a, b)
    if name == "stiffness":
        return np.asarray(np.linalg.norm(a - b, axis=(-2, -1)))
    d = a - b
    return np.asarray(np.linalg.norm(d.reshape(d.shape[0], -1), axis=-1))


def summary(name: str, dist: Array) -> dict[str, Any]:
    """``{"mean", "max", "unit"}`` of per-sample distances of channel ``name``."""
    d = np.asarray(dist, dtype=float)
    return {
        "mean": float(d.mean()) if d.size else 0.0,
        "max": float(d.max()) if d.size else 0.0,
        "unit": UNITS.get(name, ""),
    }


def interpolate_cycle(name: str, cycle: Array, phase: Array) -> Array:
    """One period ``cycle`` (grid of n points over [0, 2 pi)) evaluated at ``phase`` (rad).

    Linear between grid points in the channel's embedding (quaternions renormalised, rotation
    matrices through quaternions; stiffness stays SPD, a convex combination of SPD matrices).
    """
    c = np.asarray(cycle, dtype=float)
    so3 = name == "orientation" and c.shape[-2:] == (3, 3)
    if so3:
        c = quaternion_from_matrix(c)
    if name == "orientation":
        dots = np.einsum("ij,ij->i", c[1:], c[:-1])
        c = c * np.cumprod(np.concatenate([[1.0], np.where(dots < 0, -1.0, 1.0)]))[:, None]
    n = c.shape[0]
    closed = np.concatenate([c, c[:1]])
    u = np.mod(np.asarray(phase, dtype=float), 2.0 * np.pi) / (2.0 * np.pi) * n
    i = np.minimum(np.floor(u).astype(np.int64), n - 1)
    w = (u - i).reshape((-1,) + (1,) * (c.ndim - 1))
    out = (1.0 - w) * closed[i] + w * closed[i + 1]
    if name == "orientation":
        out = out / row_norm(out, keepdims=True)
    return np.asarray(out)


def flag_shape(
    errors: Mapping[str, Mapping[str, Mapping[str, Any] | None]], scale: Mapping[str, float]
) -> list[str]:
    """Warnings for channels whose shape error is far above the recording's own spread (none
    for a channel without a spread: a single period)."""
    out = []
    for name, shape in errors.get("shape", {}).items():
        spread = errors.get("spread", {}).get(name)
        if spread is None or shape is None:
            continue
        size = scale.get(name, 0.0)
        if size > 0.0 and spread["mean"] > SPREAD_FLAG_FRACTION * size:
            out.append(
                f"{name}: the cycles differ from each other by {spread['mean']:.3g} "
                f"{spread['unit']} on average, {100 * spread['mean'] / size:.0f}% of the "
                "cycle's size: the span may hold motion that does not repeat (rest, approach, "
                "retreat) or the period may be wrong"
            )
        floor = SHAPE_FLAG_FLOOR * scale.get(name, 0.0)
        if shape["mean"] > SHAPE_FLAG_RATIO * spread["mean"] and shape["mean"] > floor:
            unit = shape["unit"]
            out.append(
                f"{name}: the shape error ({shape['mean']:.3g} {unit} mean) is "
                f"{shape['mean'] / max(spread['mean'], 1e-300):.1f}x the recording's own "
                f"cycle-to-cycle spread ({spread['mean']:.3g} {unit}): the model does not "
                "follow the recording; check the kept span and the period"
            )
    return out
