"""The pose of one frame in another from ``/tf`` and ``/tf_static``: the chain of transforms
between them, composed at every stamp of the child frame's last dynamic link.

Each link (parent -> child) is a time series of transforms; a static link (``/tf_static``) is
constant. At each output stamp every dynamic link is interpolated on time (linear for the
translation, slerp for the rotation) and the chain is multiplied out, going up the tree from
``parent_frame`` to the common ancestor (inverted) and down to ``child_frame``. Stamps outside
a dynamic link's recorded span are dropped, and their number is reported.

Quaternions are w, x, y, z here.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.recordings.errors import UnusableDemoError
from rpdmp.rotations import quaternion_conjugate, quaternion_multiply, rotate_vector

Array = NDArray[np.float64]


@dataclass
class Link:
    """Transforms of ``child`` in ``parent``: stamps (ns, increasing), positions, wxyz."""

    parent: str
    child: str
    static: bool
    stamps: NDArray[np.int64]
    position: Array
    rotation: Array
    topics: set[str] = field(default_factory=set)


def compose(p1: Array, q1: Array, p2: Array, q2: Array) -> tuple[Array, Array]:
    """(p1, q1) * (p2, q2): the pose 2 expressed in the frame of pose 1's parent."""
    return p1 + rotate_vector(q1, p2), quaternion_multiply(q1, q2)


def invert(p: Array, q: Array) -> tuple[Array, Array]:
    qi = quaternion_conjugate(q)
    return -rotate_vector(qi, p), qi


def slerp(q0: Array, q1: Array, w: Array) -> Array:
    """Spherical interpolation between rows of ``q0`` and ``q1`` at weights ``w`` in [0, 1];
    exact at ``w`` = 0 and 1."""
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where((dot < 0)[:, None], -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-8
    sin = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / sin)
    b = np.where(small, w, np.sin(w * theta) / sin)
    out = a[:, None] * q0 + b[:, None] * q1
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out  # type: ignore[no-any-return]


def sample(link: Link, t: NDArray[np.int64]) -> tuple[Array, Array]:
    """The link at stamps ``t`` (inside its span), interpolated."""
    n = len(link.stamps)
    if link.static or n == 1:
        return (
            np.broadcast_to(link.position[-1], (len(t), 3)),
            np.broadcast_to(link.rotation[-1], (len(t), 4)),
        )
    if len(t) == n and np.array_equal(link.stamps, t):  # published together: no interpolation
        return link.position, link.rotation
    i = np.clip(np.searchsorted(link.stamps, t, side="right") - 1, 0, n - 2)
    t0 = link.stamps[i]
    span = (link.stamps[i + 1] - t0).astype(np.float64)
    w = (t - t0).astype(np.float64) / span
    p = link.position[i] + w[:, None] * (link.position[i + 1] - link.position[i])
    return p, slerp(link.rotation[i], link.rotation[i + 1], w)


# The chain is multiplied out on columns (x, y, z and w, x, y, z as separate contiguous arrays,
# or scalars for a static link): the same products and sums in the same order as
# :func:`compose` and :func:`invert`, so the same numbers, without strided rows.
Columns = tuple[list[Any], list[Any]]


def _columns(p: Array, q: Array) -> Columns:
    def split(a: Array) -> list[Any]:
        if a.strides[0] == 0:  # one row broadcast (a static link)
            return [a[0, j] for j in range(a.shape[1])]
        return list(np.ascontiguousarray(a.T))

    return split(p), split(q)


def _cross(a: list[Any], b: list[Any]) -> list[Any]:
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


def _rotate(q: list[Any], v: list[Any]) -> list[Any]:
    qv = q[1:]
    t = [2.0 * c for c in _cross(qv, v)]
    c2 = _cross(qv, t)
    return [v[i] + q[0] * t[i] + c2[i] for i in range(3)]


def _compose(a: Columns, b: Columns) -> Columns:
    (p1, q1), (p2, q2) = a, b
    r = _rotate(q1, p2)
    aw, ax, ay, az = q1
    bw, bx, by, bz = q2
    return [p1[i] + r[i] for i in range(3)], [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def _invert(a: Columns) -> Columns:
    p, q = a
    qi = [q[0], q[1] * -1.0, q[2] * -1.0, q[3] * -1.0]
    return [-c for c in _rotate(qi, p)], qi


def frames_of(links: dict[str, Link]) -> list[str]:
    names = {link.parent for link in links.values()} | set(links)
    return sorted(names)


def _ancestors(frame: str, links: dict[str, Link]) -> list[str]:
    """``frame``, its parent, its parent's parent, ... up to the root."""
    out = [frame]
    while out[-1] in links and len(out) <= len(links):
        out.append(links[out[-1]].parent)
    return out


@dataclass
class Resolved:
    stamps: NDArray[np.int64]
    position: Array
    rotation: Array  # w, x, y, z
    chain: list[str]  # frames from parent_frame to child_frame
    dropped: int  # stamps outside a dynamic link's span


def resolve(links: dict[str, Link], parent_frame: str, child_frame: str) -> Resolved:
    """The pose of ``child_frame`` in ``parent_frame`` at every stamp of the child's last
    dynamic link; UnusableDemoError naming the frames found when a frame is missing or the two
    are not connected."""
    found = frames_of(links)
    listed = ", ".join(found) or "none"
    for what, name in (("parent_frame", parent_frame), ("child_frame", child_frame)):
        if name not in found:
            raise UnusableDemoError(
                f"{what} {name!r} is not in /tf or /tf_static; frames found: {listed} "
                "(pass parent_frame and child_frame naming two of them)"
            )
    if parent_frame == child_frame:
        raise UnusableDemoError("parent_frame and child_frame name the same frame")
    up_child = _ancestors(child_frame, links)
    up_parent = _ancestors(parent_frame, links)
    common = next((f for f in up_child if f in up_parent), None)
    if common is None:
        raise UnusableDemoError(
            f"{child_frame!r} and {parent_frame!r} are not connected by /tf: the root of "
            f"{child_frame!r} is {up_child[-1]!r}, that of {parent_frame!r} is {up_parent[-1]!r}"
        )
    down = up_child[: up_child.index(common)]  # child ... (below common), child first
    up = up_parent[: up_parent.index(common)]  # parent ... (below common)
    chain_links = [links[f] for f in up] + [links[f] for f in reversed(down)]
    dynamic = [lk for lk in chain_links if not lk.static]
    if not dynamic:
        raise UnusableDemoError(
            f"every link between {parent_frame!r} and {child_frame!r} is static: the pose "
            "never moves, there is no motion to learn"
        )
    # The stamps of the dynamic link nearest the child.
    last = next((links[f] for f in down if not links[f].static), dynamic[-1])
    t = last.stamps
    keep = np.ones(len(t), dtype=bool)
    for lk in dynamic:
        keep &= (t >= lk.stamps[0]) & (t <= lk.stamps[-1])
    t = t[keep]
    # parent_frame -> common: inverses of the links above parent_frame, nearest first; then
    # down to child_frame. The first link is taken as it is (composing it with the identity
    # changes nothing).
    # one link sampled at a time, so that only it and the product so far are held
    steps = itertools.chain(
        (_invert(_columns(*sample(links[f], t))) for f in up),
        (_columns(*sample(links[f], t)) for f in reversed(down)),
    )
    acc = next(steps)
    for step in steps:
        acc = _compose(acc, step)
    n = len(t)
    pos, rot = np.empty((n, 3)), np.empty((n, 4))
    for j in range(3):
        pos[:, j] = acc[0][j]
    for j in range(4):
        rot[:, j] = acc[1][j]
    chain = [*up, common, *reversed(down)]
    return Resolved(t, pos, rot, chain, int((~keep).sum()))
