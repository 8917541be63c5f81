"""Assembling a :class:`~app.demo.Demonstration` from decoded channels: the pose channel (or
the chain of ``/tf`` frames asked for), times, values checked (finite, unit quaternions,
within reach of a robot), stiffness and joints.

Sample times are the messages' own stamps (log times when the stamps are zero).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.demo import Demonstration, clean_label
from app.quaternions import wxyz_from_xyzw
from app.recordings import tf
from app.recordings.errors import UnusableDemoError
from app.recordings.layout import (
    METADATA_NAME,
    MIN_POSE_SAMPLES,
    POSE_TOPIC,
    QUATERNION_NORM_TOL,
    SOURCE_OF_FLAVOUR,
)
from app.recordings.series import Series

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: largest accepted |coordinate| of a position (m) and |entry| of a stiffness (N/m): beyond
#: these no recording is physical and the numbers overflow in fitting
MAX_ABS_POSITION_M = 1e6
MAX_ABS_STIFFNESS = 1e12
TF_TOPICS = ("/tf", "/tf_static")


@dataclass
class Decoded:
    """What a container reader leaves: decoded channels, every channel seen (for messages),
    the studio's metadata record when there is one."""

    series: dict[str, Series]
    channels: list[tuple[str, str, int]]  # topic, schema, messages
    metadata: dict[str, str] = field(default_factory=dict)
    container: str = "mcap"


def pose_series(dec: Decoded) -> dict[str, Series]:
    return {
        name: s
        for name, s in dec.series.items()
        if s.kind in ("pose", "transform") and s.stamp and s.flavour
    }


def _channel_list(dec: Decoded) -> str:
    seen = sorted(
        f"{t} ({s or 'no schema'}, {n} messages)" if n >= 0 else f"{t} ({s or 'no schema'})"
        for t, s, n in dec.channels
    )
    return ", ".join(seen) or "none"


def choose_topic(dec: Decoded, topic: str | None) -> Series:
    candidates = pose_series(dec)
    if topic is not None:
        if topic in candidates:
            return candidates[topic]
        listed = ", ".join(sorted(candidates)) or "none"
        hint = ""
        if any(s.kind == "tf" for s in dec.series.values()):
            hint = "; for a frame of /tf pass parent_frame and child_frame"
        raise UnusableDemoError(
            f"topic {topic!r} holds no usable poses; pose topics: {listed}{hint}"
        )
    if not candidates:
        hint = ""
        if any(s.kind == "tf" for s in dec.series.values()):
            hint = (
                f"; /tf holds frames {', '.join(tf_frames(dec)) or 'none'}: pass parent_frame "
                "and child_frame to use two of them"
            )
        raise UnusableDemoError(
            "no usable poses: no channel holds foxglove.PoseInFrame, foxglove.FrameTransform, "
            "geometry_msgs/msg/PoseStamped or TransformStamped messages in JSON, protobuf or "
            f"CDR; channels: {_channel_list(dec)}{hint}"
        )
    if POSE_TOPIC in candidates:
        return candidates[POSE_TOPIC]

    # Poses before transforms, then the topic with the most samples.
    def rank(s: Series) -> tuple[int, int]:
        return (int(s.kind == "pose"), s.n_messages)

    return max(candidates.values(), key=rank)


def _first_bad_step(ns: NDArray[np.int64]) -> int | None:
    bad = np.flatnonzero(np.diff(ns) <= 0)
    return int(bad[0]) + 1 if bad.size else None


def _int64(values: ArrayLike, what: str, topic: str) -> NDArray[np.int64]:
    try:
        return np.asarray(values, dtype=np.int64)
    except OverflowError:
        raise UnusableDemoError(
            f"{what} of {topic} lie beyond the year 2262 (64-bit nanoseconds)"
        ) from None


def times(topic: str, stamps: ArrayLike, log_ns: ArrayLike, what: str) -> NDArray[np.int64]:
    """Sample times: the message stamps, or the log times when stamps are absent (zero)."""
    st = _int64(stamps, f"{what} stamps", topic)
    ns = st if st.size and np.all(st > 0) else _int64(log_ns, f"{what} log times", topic)
    i = _first_bad_step(ns)
    if i is not None:
        verb = "go backwards" if ns[i] < ns[i - 1] else "repeat"
        raise UnusableDemoError(
            f"{what} timestamps {verb} at sample {i} of {topic}: "
            f"{(int(ns[i]) - int(ns[0])) / 1e9:.9g} s after "
            f"{(int(ns[i - 1]) - int(ns[0])) / 1e9:.9g} s"
        )
    return ns


def check_finite(a: Array, what: str, topic: str, bound: float | None = None) -> None:
    flat = a.reshape(len(a), -1)
    finite = np.isfinite(flat)
    if not finite.all():  # where, only when there is something to report
        bad = ~finite.all(axis=1)
        i = int(np.flatnonzero(bad)[0])
        raise UnusableDemoError(
            f"{what} holds NaN or infinite values ({int(bad.sum())} samples, first at sample "
            f"{i} of {topic})"
        )
    if bound is not None and flat.size and float(np.abs(flat).max()) > bound:
        big = (np.abs(flat) > bound).any(axis=1)
        if big.any():
            i = int(np.flatnonzero(big)[0])
            raise UnusableDemoError(
                f"{what} out of range at sample {i} of {topic} (|value| above {bound:g})"
            )


def unit_quaternions(xyzw: Array, topic: str) -> Array:
    norm = np.linalg.norm(xyzw, axis=1)
    dev = np.abs(norm - 1.0)
    if dev.size and float(dev.max()) > QUATERNION_NORM_TOL:
        i = int(np.argmax(dev))
        raise UnusableDemoError(
            f"orientation is not a unit quaternion at sample {i} of {topic} "
            f"(norm {norm[i]:.6g}; tolerance {QUATERNION_NORM_TOL:g})"
        )
    return wxyz_from_xyzw(xyzw / norm[:, None])


def check_poses(
    name: str, ns: NDArray[np.int64], p: Array, xyzw: Array
) -> tuple[NDArray[np.int64], Array, Array]:
    """Times, positions and w-x-y-z quaternions checked (count, finite, range, unit)."""
    if len(ns) < MIN_POSE_SAMPLES:
        raise UnusableDemoError(
            f"too short: {name} holds {len(ns)} pose samples, at least {MIN_POSE_SAMPLES} "
            "are needed to hold a cycle"
        )
    check_finite(p, "position", name, MAX_ABS_POSITION_M)
    check_finite(xyzw, "orientation", name)
    return ns, p, unit_quaternions(xyzw, name)


def read_stiffness(dec: Decoded, start_ns: int) -> tuple[Array | None, Array | None]:
    for s in dec.series.values():
        if s.kind == "stiffness" and s.stamp:
            log, stamps, rows = s.rows()
            ns = times(s.topic, stamps, log, "stiffness")
            k = rows.reshape(-1, 3, 3)
            check_finite(k, "stiffness", s.topic, MAX_ABS_STIFFNESS)
            return (ns - start_ns) / 1e9, k
    return None, None


def read_joints(
    dec: Decoded, start_ns: int
) -> tuple[Array | None, list[str], Array | None, Array | None, Array | None]:
    for s in dec.series.values():
        if s.kind != "joints" or not s.stamp:
            continue
        ns = times(s.topic, np.concatenate(s.stamp), np.concatenate(s.log), "joint state")
        arrays: list[Array | None] = []
        for c in range(3):
            parts = [cols[c] for cols in s.joint_cols]
            if any(p is None for p in parts):
                arrays.append(None)
                continue
            try:
                arrays.append(np.concatenate(parts))  # type: ignore[arg-type]
            except ValueError:
                arrays.append(None)
        return (ns - start_ns) / 1e9, s.joint_names, arrays[0], arrays[1], arrays[2]
    return None, [], None, None, None


_NO_NS = np.zeros(0, dtype=np.int64)
_NO_VALUES = np.zeros((0, 7))


def tf_links(dec: Decoded) -> dict[str, tf.Link]:
    """Every parent -> child link of the tf channels (``/tf``, ``/tf_static`` and any other
    TFMessage or TransformStamped channel), keyed by child frame."""
    rows: dict[tuple[str, str], list[tuple[NDArray[np.int64], Array, bool, str]]] = {}
    for s in dec.series.values():
        if s.kind not in ("tf", "transform") or not s.stamp:
            continue
        static = "static" in s.topic
        by_pair = s.by_pair()
        for k, (par, chi) in enumerate(s.pairs):
            log, stamps, vals = by_pair.get(k) or (_NO_NS, _NO_NS, _NO_VALUES)
            ns = np.where(stamps > 0, stamps, log)
            rows.setdefault((par, chi), []).append((ns, vals, static, s.topic))
    links: dict[str, tf.Link] = {}
    for (par, chi), parts in rows.items():
        if not chi or (chi in links and links[chi].parent != par):
            continue  # a frame with two parents: the first wins, as in tf2
        ns = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
        vals = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
        static = all(p[2] for p in parts)
        rising = np.diff(ns) > 0
        if len(parts) > 1 or not rising.all():
            order = np.argsort(ns, kind="stable")
            ns, vals = ns[order], vals[order]
            rising = np.diff(ns) > 0
        if not rising.all():  # repeated stamps: the first
            keep = np.r_[True, rising]
            ns, vals = ns[keep], vals[keep]
        check_finite(vals, f"transform {par} -> {chi}", parts[0][3], MAX_ABS_POSITION_M)
        links[chi] = tf.Link(
            par,
            chi,
            static,
            ns,
            vals[:, :3].copy(),
            unit_quaternions(vals[:, 3:], f"{parts[0][3]} ({par} -> {chi})"),
            {p[3] for p in parts},
        )
    return links


def tf_frames(dec: Decoded) -> list[str]:
    return tf.frames_of(tf_links(dec))


def demo_from_decoded(
    dec: Decoded,
    topic: str | None = None,
    parent_frame: str | None = None,
    child_frame: str | None = None,
) -> Demonstration:
    """The demonstration in ``dec``: a pose channel, or the pose of ``child_frame`` in
    ``parent_frame`` composed from the tf channels."""
    if (parent_frame is None) != (child_frame is None):
        raise UnusableDemoError(
            "pass both parent_frame and child_frame (the pose of child_frame in parent_frame)"
        )
    flavour = ""
    extra: dict[str, str] = {}
    if parent_frame is not None and child_frame is not None:
        links = tf_links(dec)
        if not links:
            raise UnusableDemoError(
                "parent_frame and child_frame need /tf or /tf_static transforms; channels: "
                f"{_channel_list(dec)}"
            )
        res = tf.resolve(links, parent_frame, child_frame)
        name = f"{parent_frame} -> {child_frame}"
        if len(res.stamps) < MIN_POSE_SAMPLES:
            raise UnusableDemoError(
                f"too short: the chain {' -> '.join(res.chain)} has {len(res.stamps)} stamps "
                f"where every link is known, at least {MIN_POSE_SAMPLES} are needed"
            )
        ns = times(name, res.stamps, res.stamps, "pose")
        check_finite(res.position, "position", name, MAX_ABS_POSITION_M)
        p, q = res.position, res.rotation
        used = sorted({t for f in res.chain if f in links for t in links[f].topics})
        flavour = next((s.flavour for s in dec.series.values() if s.topic in used), "ros2")
        extra.update(
            source_topic=",".join(used),
            parent_frame=parent_frame,
            child_frame=child_frame,
            tf_chain=" -> ".join(res.chain),
            tf_stamps_dropped=str(res.dropped),
        )
        frame = parent_frame
        topic_name = "/tf"
    else:
        s = choose_topic(dec, topic)
        name = s.topic
        log, stamps, vals = s.rows()
        codes, pairs = s.frames()
        childname = ""
        if s.kind == "transform":
            # A transform channel may carry several child frames: keep the most frequent one.
            children = sorted({c for _, c in pairs})
            of_row = np.array([children.index(c) for _, c in pairs], np.int32)[codes]
            counts = np.bincount(of_row, minlength=len(children))
            childname = children[int(np.argmax(counts))]
            keep = of_row == int(np.argmax(counts))
            if not keep.all():
                logger.info("%s carries %d child frames; using %r", name, len(children), childname)
                log, stamps, vals = log[keep], stamps[keep], vals[keep]
        if len(stamps) < MIN_POSE_SAMPLES:
            raise UnusableDemoError(
                f"too short: {name} holds {len(stamps)} pose samples, at least "
                f"{MIN_POSE_SAMPLES} are needed to hold a cycle"
            )
        ns = times(name, stamps, log, "pose")
        p = np.ascontiguousarray(vals[:, :3])
        check_finite(p, "position", name, MAX_ABS_POSITION_M)
        check_finite(vals[:, 3:], "orientation", name)
        q = unit_quaternions(vals[:, 3:], name)
        flavour = s.flavour
        if childname:
            extra["child_frame_id"] = childname
        first = pairs[int(codes[0])][0] if len(codes) else ""
        frame = first if s.kind == "pose" and first else "world"
        topic_name = name
    start_ns = int(ns[0])
    k_t, k = read_stiffness(dec, start_ns)
    j_t, j_names, j_pos, j_vel, j_eff = read_joints(dec, start_ns)
    meta = dict(dec.metadata)
    kept = {
        k: v for k, v in meta.items() if k not in ("name", "robot", "scene", "source", "frame_id")
    }
    kept.update(extra)
    kept.update(
        topic=topic_name,
        flavour=flavour,
        pose_topics=",".join(sorted(pose_series(dec))),
    )
    frame = meta.get("frame_id") or frame
    return Demonstration(
        t=(ns - start_ns) / 1e9,
        position=p,
        orientation=q,
        stiffness_t=k_t,
        stiffness=k,
        joint_t=j_t,
        joint_names=j_names,
        joint_positions=j_pos,
        joint_velocities=j_vel,
        joint_efforts=j_eff,
        name=clean_label(meta.get("name")) or "demo",
        robot=clean_label(meta.get("robot")) or "",
        scene=clean_label(meta.get("scene")) or "",
        source=clean_label(meta.get("source")) or SOURCE_OF_FLAVOUR.get(flavour, flavour),
        frame_id=clean_label(frame) or "world",
        start_ns=start_ns,
        metadata=kept,
    )


__all__ = ["METADATA_NAME", "Decoded", "demo_from_decoded"]
