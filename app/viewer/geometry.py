"""Pure numpy helpers that turn trajectories into what the 3D viewer draws (no viser here).

Everything is in the world frame, SI units; quaternions are w, x, y, z.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rpdmp.impedance import stiffness_ellipsoid

Array = NDArray[np.float64]

#: Most trail points drawn per demonstration or rollout (the browser stays fluid).
MAX_TRAIL_POINTS = 3000
#: Metres of ellipsoid semi-axis per N/m of stiffness: 3000 N/m (the scripted tasks' stiffest
#: direction) -> 3 cm, so the eight ellipsoids drawn along the drill's 63 cm knob circle
#: (8 cm apart) stay apart.
STIFFNESS_SCALE = 1.0 / 100000.0
#: Smallest semi-axis drawn (m): a zero-stiffness direction stays visible as a flat disc.
MIN_RADIUS = 0.002


def thin_indices(n: int, max_points: int = MAX_TRAIL_POINTS) -> NDArray[np.intp]:
    """At most ``max_points`` evenly spread indices into ``n`` samples, first and last kept."""
    if n <= 0:
        return np.zeros(0, dtype=np.intp)
    if n <= max_points:
        return np.arange(n, dtype=np.intp)
    return np.unique(np.linspace(0, n - 1, max(max_points, 2)).round().astype(np.intp))


def trail_segments(points: ArrayLike, max_points: int = MAX_TRAIL_POINTS) -> Array:
    """A polyline through ``points`` (N, 3), thinned, as line segments (M, 2, 3)."""
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {p.shape}")
    p = p[thin_indices(len(p), max_points)]
    if len(p) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([p[:-1], p[1:]], axis=1)


def sample_times(t: ArrayLike, count: int, period: float | None = None) -> Array:
    """``count`` times spread over one ``period`` from ``t[0]`` (the whole span without one)."""
    tt = np.asarray(t, dtype=float)
    if tt.size == 0 or count <= 0:
        return np.zeros(0)
    span = float(tt[-1] - tt[0])
    if period is not None and 0.0 < period < span:
        span = period
        return tt[0] + span * np.arange(count) / count  # one cycle: the end repeats the start
    return np.linspace(tt[0], tt[0] + span, count)


def nearest_indices(t: ArrayLike, times: ArrayLike) -> NDArray[np.intp]:
    """Index of the sample of the increasing ``t`` nearest to each of ``times``."""
    tt = np.asarray(t, dtype=float)
    q = np.asarray(times, dtype=float)
    right = np.clip(np.searchsorted(tt, q), 1, len(tt) - 1)
    left = right - 1
    pick_left = (q - tt[left]) <= (tt[right] - q)
    return np.where(pick_left, left, right).astype(np.intp)


class Ellipsoids(NamedTuple):
    """Icosphere parameters: ``scale (..., 3)`` semi-axes in m and ``wxyz (..., 4)``."""

    scale: Array
    wxyz: Array


def ellipsoids(stiffness: ArrayLike, scale: float = STIFFNESS_SCALE) -> Ellipsoids:
    """Ellipsoid radii (``l * scale`` m, at least :data:`MIN_RADIUS`) and orientations of
    translational stiffness matrices ``(..., 3, 3)`` N/m (principal axes from
    :func:`rpdmp.impedance.stiffness_ellipsoid`, a proper rotation)."""
    k = np.asarray(stiffness, dtype=float)
    if k.shape[-2:] != (3, 3):
        raise ValueError(f"stiffness: expected shape (..., 3, 3), got {k.shape}")
    ell = stiffness_ellipsoid(k)
    return Ellipsoids(np.maximum(ell.radii * scale, MIN_RADIUS), ell.quaternion)


def circle_points(
    center: ArrayLike, e1: ArrayLike, e2: ArrayLike, radius: float, n: int = 64
) -> Array:
    """Closed polyline (n + 1, 3) of a circle spanned by unit vectors ``e1``, ``e2``."""
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    c, u, v = (np.asarray(x, dtype=float) for x in (center, e1, e2))
    return c + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)


def scene_polyline(geometry: dict[str, Any]) -> Array | None:
    """The outline of a scene from its ``describe()`` dict: the drill's handwheel circle or the
    saw's guide (its travel either way of the robot's grip); None for anything else."""
    kind = geometry.get("type")
    try:
        if kind == "drill":  # the knob's circle: the wheel's, offset along its axis
            center = np.asarray(geometry["center"], dtype=float) - float(
                geometry.get("handle_offset", 0.0)
            ) * np.asarray(geometry["axis"], dtype=float)
            return circle_points(center, geometry["e1"], geometry["e2"], float(geometry["radius"]))
        if kind == "saw":
            origin = np.asarray(geometry["origin"], dtype=float)
            axis = np.asarray(geometry["axis"], dtype=float)
            travel = float(geometry["travel"])
            length = float(geometry.get("length", 0.0))
            return origin + np.outer([-travel, travel + length], axis)
    except (KeyError, TypeError, ValueError):
        return None
    return None


def scene_tool(geometry: dict[str, Any], state: dict[str, Any]) -> Array | None:
    """The task's moving part as a bar (2, 3), from ``describe()`` and ``metrics()``: the
    drill's spoke from the hub to the knob at ``wheel_angle``, or the saw from the robot's
    handle at ``saw_position`` to the partner's; None when the dicts do not say."""
    kind = geometry.get("type")
    try:
        if kind == "drill":
            a = float(state["wheel_angle"])
            axis = np.asarray(geometry["axis"], dtype=float)
            e1 = np.asarray(geometry["e1"], dtype=float)
            e2 = np.asarray(geometry["e2"], dtype=float)
            offset = float(geometry.get("handle_offset", 0.0))
            hub = np.asarray(geometry["center"], dtype=float) - offset * axis
            knob = hub + float(geometry["radius"]) * (np.cos(a) * e1 + np.sin(a) * e2)
            return np.stack([hub, knob])
        if kind == "saw":
            s = float(state["saw_position"])
            origin = np.asarray(geometry["origin"], dtype=float)
            axis = np.asarray(geometry["axis"], dtype=float)
            return origin + np.outer([s, s + float(geometry["length"])], axis)
    except (KeyError, TypeError, ValueError):
        return None
    return None


def frame_segments(
    positions: ArrayLike, wxyz: ArrayLike, length: float, color: tuple[int, int, int]
) -> tuple[Array, Array]:
    """Pose frames as two line segments each (tool x, tool z), in shades of one colour.

    Returns points (2 N, 2, 3) and colours (2 N, 2, 3) uint8-valued: the tool z axis (the
    approach direction) in ``color``, the tool x axis in a darker shade, so that a frame
    reads as belonging to its series (RGB axes would lend their blue to the demonstration).
    """
    p = np.asarray(positions, dtype=float).reshape(-1, 3)
    q = np.asarray(wxyz, dtype=float).reshape(-1, 4)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # first and third columns of the rotation matrix
    ax = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    az = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    seg = np.empty((2 * len(p), 2, 3))
    seg[0::2, 0], seg[0::2, 1] = p, p + length * ax
    seg[1::2, 0], seg[1::2, 1] = p, p + length * az
    base = np.asarray(color, dtype=float)
    cols = np.empty_like(seg)
    cols[0::2] = np.round(0.5 * base)
    cols[1::2] = base
    return seg, cols


def bounds(*point_sets: ArrayLike) -> tuple[Array, Array] | None:
    """Lower and upper corners (3,) of every point given (None when there is none)."""
    arrs = [np.asarray(p, dtype=float).reshape(-1, 3) for p in point_sets]
    arrs = [a[np.isfinite(a).all(axis=1)] for a in arrs if a.size]
    arrs = [a for a in arrs if len(a)]
    if not arrs:
        return None
    allp = np.concatenate(arrs)
    return allp.min(axis=0), allp.max(axis=0)


#: The default view direction (from what is framed toward the camera): front, right, above.
VIEW_DIRECTION = (1.0, 0.6, 0.9)


def view_direction(points: ArrayLike, default: ArrayLike = VIEW_DIRECTION) -> Array:
    """A direction to look at ``points`` (N, 3) from: for points that lie near a plane (a
    handwheel's circle, a wiping ellipse), between the plane's normal (the side facing up) and
    ``default``, so the cycle is seen open rather than edge-on; else ``default``."""
    d = np.asarray(default, dtype=float)
    d = d / np.linalg.norm(d)
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < 3:
        return d
    w, v = np.linalg.eigh(np.cov((p - p.mean(axis=0)).T))
    if not w[2] > 0 or w[1] < 0.1 * w[2] or w[0] > 0.3 * w[1]:
        return d  # a line, a blob or a single point: no plane to face
    n = v[:, 0] if v[2, 0] >= 0 else -v[:, 0]
    out = 0.75 * n + 0.65 * d
    return np.asarray(out / np.linalg.norm(out))


#: The default side the reproductions move to, beside the demonstrations.
OFFSET_DIRECTION = (0.0, -1.0, 0.0)


def plane_normal(points: ArrayLike) -> Array | None:
    """The normal (3,) of the plane ``points`` (N, 3) lie near (a handwheel's circle, a wiping
    ellipse), or None for a line, a blob or too few points."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < 3:
        return None
    w, v = np.linalg.eigh(np.cov((p - p.mean(axis=0)).T))
    if not w[2] > 0 or w[1] < 0.1 * w[2] or w[0] > 0.3 * w[1]:
        return None
    return np.asarray(v[:, 0])


def offset_direction(points: ArrayLike, default: ArrayLike = OFFSET_DIRECTION) -> Array:
    """Where to move a reproduction so that it sits beside the demonstration ``points`` in
    the demonstration's own plane (both then face the camera together, never one behind the
    other): the horizontal direction in that plane closest to ``default``; ``default`` for
    points in no plane or in a horizontal one."""
    d = np.asarray(default, dtype=float)
    d = d / np.linalg.norm(d)
    n = plane_normal(points)
    if n is None:
        return d
    if abs(float(n[2])) >= 0.9:  # a horizontal cycle: beside it along the default
        return d
    else:  # the horizontal line of the cycle's plane, toward the default side
        u = np.cross(n, [0.0, 0.0, 1.0])
        u = u if float(u @ d) >= 0 else -u
    norm = float(np.linalg.norm(u))
    return d if norm < 1e-9 else np.asarray(u / norm)


#: How far (in radii of the framed box) the camera pans right of what it frames.
PAN_RIGHT = 0.6


def camera_framing(
    lower: ArrayLike, upper: ArrayLike, direction: ArrayLike = VIEW_DIRECTION
) -> tuple[Array, Array]:
    """Camera position and look-at point that frame the box ``lower``..``upper`` from
    ``direction`` (front, right and above: the drill's wheel, the saw's stroke and a wiping
    ellipse all face it), for viser's 75 deg field of view with a margin, the box left of the
    middle of the view (the viewer's panel floats over the right)."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.08)
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    distance = 1.15 * radius / np.tan(np.radians(32.0))
    # pan so that the content sits left of the middle: the panel floats over the right
    right = np.cross(-d, [0.0, 0.0, 1.0])
    norm = float(np.linalg.norm(right))
    pan = (PAN_RIGHT * radius / norm) * right if norm > 1e-9 else np.zeros(3)
    return center + pan + distance * d, center + pan


#: A robot surface point this close (m) to the line of sight hides what lies behind it ...
SIGHT_RADIUS = 0.015
#: ... unless it is this close (m) to the point looked at (the hand holding the knob).
SIGHT_TOUCH = 0.05


def hidden_fraction(
    camera: ArrayLike, targets: ArrayLike, obstacles: ArrayLike, touching: Any = None
) -> float:
    """The fraction of ``targets`` (N, 3) that some point of ``obstacles`` (M, 3) (the robot's
    surface) lies in front of, seen from ``camera`` (3,): within :data:`SIGHT_RADIUS` of the
    line of sight, between the camera and the target, and not touching the target (closer
    than :data:`SIGHT_TOUCH`; ``touching`` (N, M) may give that mask, computed once)."""
    c = np.asarray(camera, dtype=float)
    t = np.asarray(targets, dtype=float).reshape(-1, 3)
    o = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if not len(t) or not len(o):
        return 0.0
    if touching is None:
        touching = touch_mask(t, o)
    d = t - c  # (N, 3) lines of sight
    length = np.sqrt(np.einsum("nk,nk->n", d, d))
    u = d / np.maximum(length, 1e-12)[:, None]
    rel = o - c  # (M, 3)
    along = u @ rel.T  # (N, M) distance along each line
    off2 = np.einsum("mk,mk->m", rel, rel)[None, :] - along * along
    front = (along > 0.0) & (along < length[:, None]) & (off2 < SIGHT_RADIUS**2) & ~touching
    return float(front.any(axis=1).mean())


def touch_mask(targets: ArrayLike, obstacles: ArrayLike) -> Any:
    """(N, M): which obstacle points touch which target (closer than :data:`SIGHT_TOUCH`)."""
    t = np.asarray(targets, dtype=float).reshape(-1, 3)
    o = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    d2 = (
        np.einsum("nk,nk->n", t, t)[:, None]
        + np.einsum("mk,mk->m", o, o)[None, :]
        - 2.0 * (t @ o.T)
    )
    return d2 < SIGHT_TOUCH**2


def clear_view_direction(
    lower: ArrayLike,
    upper: ArrayLike,
    targets: ArrayLike,
    obstacles: ArrayLike,
    preferred: ArrayLike = VIEW_DIRECTION,
) -> Array:
    """A direction to frame the box ``lower``..``upper`` from (as :func:`camera_framing`) in
    which the robot (``obstacles``, points on its surface) hides as little of the ``targets``
    (the task's outline and trails) as possible; among those, one that sees a planar cycle
    most open (face-on rather than edge-on), then the one closest to ``preferred``
    (:func:`view_direction`). Directions from above the horizon, every 20 deg around and 15
    deg up."""
    pref = np.asarray(preferred, dtype=float)
    pref = pref / np.linalg.norm(pref)
    normal = plane_normal(targets)
    best: tuple[float, float, float] | None = None
    out = pref
    candidates = [pref] + [
        np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], dtype=float)
        for el in np.radians([15.0, 30.0, 45.0, 60.0, 75.0])
        for az in np.radians(np.arange(0.0, 360.0, 20.0))
    ]
    t = np.asarray(targets, dtype=float).reshape(-1, 3)
    o = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    t = t[:: max(1, len(t) // 48)]  # a few dozen points tell whether a path is hidden
    o = o[:: max(1, len(o) // 800)]
    touching = touch_mask(t, o)
    for d in candidates:
        camera, _ = camera_framing(lower, upper, direction=d)
        # hidden points first (a point or two in 50 counts as none), then how open a planar
        # cycle is seen (not edge-on), then the preferred side
        hidden = math.floor(hidden_fraction(camera, t, o, touching) / 0.04)
        openness = abs(float(d @ normal)) if normal is not None else float(d @ pref)
        score = (float(hidden), -round(openness, 1), -float(d @ pref))
        if best is None or score < best:
            best, out = score, d
    return np.asarray(out)
