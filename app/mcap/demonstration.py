"""Assembling a :class:`~app.demo.Demonstration` from a read file: the pose channel, times,
values checked (finite, unit quaternions, within reach of a robot), stiffness and joints.

Sample times are the messages' own stamps (log times when the stamps are zero).
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.demo import Demonstration, clean_label
from app.mcap import decoders
from app.mcap.errors import UnusableDemoError
from app.mcap.layout import (
    METADATA_NAME,
    MIN_POSE_SAMPLES,
    POSE_SCHEMAS,
    POSE_TOPIC,
    QUATERNION_NORM_TOL,
    ROS_JOINT_STATES,
    SOURCE_OF_FLAVOUR,
)
from app.mcap.reader import RawFile, ReadLimits, Source, Topic, read_raw_from
from app.quaternions import wxyz_from_xyzw

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

#: largest accepted |coordinate| of a position (m) and |entry| of a stiffness (N/m): beyond
#: these no recording is physical and the numbers overflow in fitting
MAX_ABS_POSITION_M = 1e6
MAX_ABS_STIFFNESS = 1e12


def pose_topics(raw: RawFile) -> dict[str, Topic]:
    out: dict[str, Topic] = {}
    for tp in raw.topics.values():
        if tp.flavour is not None and tp.schema_name in POSE_SCHEMAS and tp.data:
            out.setdefault(tp.topic, tp)
    return out


def choose_topic(raw: RawFile, topic: str | None) -> Topic:
    candidates = pose_topics(raw)
    if topic is not None:
        if topic in candidates:
            return candidates[topic]
        listed = ", ".join(sorted(candidates)) or "none"
        raise UnusableDemoError(f"topic {topic!r} holds no usable poses; pose topics: {listed}")
    if not candidates:
        seen = sorted(
            f"{tp.topic} ({tp.schema_name or 'no schema'}, {len(tp.data)} messages)"
            for tp in raw.topics.values()
        )
        raise UnusableDemoError(
            "no usable poses: no channel holds foxglove.PoseInFrame, foxglove.FrameTransform, "
            "geometry_msgs/msg/PoseStamped or TransformStamped messages in JSON, protobuf or "
            f"CDR; channels: {', '.join(seen) or 'none'}"
        )
    if POSE_TOPIC in candidates:
        return candidates[POSE_TOPIC]

    # Poses before transforms, then the topic with the most samples.
    def rank(tp: Topic) -> tuple[int, int]:
        return (int(POSE_SCHEMAS[tp.schema_name] == "pose"), len(tp.data))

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
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UnusableDemoError(
            f"{what} holds NaN or infinite values ({int(bad.sum())} samples, first at sample "
            f"{i} of {topic})"
        )
    if bound is not None and flat.size:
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


def read_stiffness(raw: RawFile, start_ns: int) -> tuple[Array | None, Array | None]:
    for tp in raw.topics.values():
        if tp.flavour == "json" and tp.schema_name == "rpdmp.Stiffness" and tp.data:
            stamps, rows = decoders.extract_stiffness(tp)
            ns = times(tp.topic, stamps, tp.log_ns, "stiffness")
            k = rows.reshape(-1, 3, 3)
            check_finite(k, "stiffness", tp.topic, MAX_ABS_STIFFNESS)
            return (ns - start_ns) / 1e9, k
    return None, None


def read_joints(
    raw: RawFile, start_ns: int
) -> tuple[Array | None, list[str], Array | None, Array | None, Array | None]:
    for tp in raw.topics.values():
        json_joints = tp.flavour == "json" and tp.schema_name == "rpdmp.JointState"
        ros_joints = tp.flavour == "ros2" and tp.schema_name in ROS_JOINT_STATES
        if not (json_joints or ros_joints) or not tp.data:
            continue
        stamps, names, cols = decoders.extract_joints(tp)
        ns = times(tp.topic, stamps, tp.log_ns, "joint state")
        arrays = [a if a.ndim == 2 and a.shape[1] else None for a in cols.values()]
        return (ns - start_ns) / 1e9, names, arrays[0], arrays[1], arrays[2]
    return None, [], None, None, None


def read_demo(
    source: Source, topic: str | None = None, *, limits: ReadLimits | None = None
) -> Demonstration:
    """Read a demonstration from an MCAP file (path, bytes or binary stream).

    ``topic`` picks the pose channel when the file holds several; otherwise ``/ee_pose`` is
    preferred, then PoseInFrame/PoseStamped channels over transforms, then the channel with the
    most messages. The choice is reported in ``demo.metadata["topic"]`` (with
    ``"flavour"``: json, protobuf or ros2, and ``"pose_topics"``: every candidate).
    ``limits`` bound the decoding work (default: scaled to the file's size).

    Raises:
        NotMcapError: the bytes are not MCAP.
        CorruptMcapError: truncated or corrupt; the message says how much was readable.
        DecodeLimitError: the file would inflate beyond ``limits``.
        UnusableDemoError: no usable poses, NaN, non-unit quaternions (beyond
            ``QUATERNION_NORM_TOL``), timestamps going backwards or out of range, or fewer
            than ``MIN_POSE_SAMPLES`` samples.
    """
    return demo_from_raw(read_raw_from(source, limits), topic)


def demo_from_raw(raw: RawFile, topic: str | None) -> Demonstration:
    tp = choose_topic(raw, topic)
    name = tp.topic
    stamps, pos, rot, frames = decoders.extract_poses(tp)
    if len(stamps) < MIN_POSE_SAMPLES:
        raise UnusableDemoError(
            f"too short: {name} holds {len(stamps)} pose samples, at least {MIN_POSE_SAMPLES} "
            "are needed to hold a cycle"
        )
    p = np.asarray(pos, dtype=np.float64)
    xyzw = np.asarray(rot, dtype=np.float64)
    log_ns = decoders_log_ns(tp)
    kind = POSE_SCHEMAS[tp.schema_name]
    child = ""
    if kind == "transform":
        # A transform channel may carry several child frames: keep the most frequent one.
        names, inverse, counts = np.unique(frames, return_inverse=True, return_counts=True)
        keep = inverse == int(np.argmax(counts))
        child = str(names[int(np.argmax(counts))])
        if not keep.all():
            logger.info("%s carries %d child frames; using %r", name, len(names), child)
            p, xyzw, log_ns = p[keep], xyzw[keep], log_ns[keep]
            stamps = np.asarray(stamps, dtype=np.int64)[keep].tolist()
    ns = times(name, stamps, log_ns, "pose")
    check_finite(p, "position", name, MAX_ABS_POSITION_M)
    check_finite(xyzw, "orientation", name)
    q = unit_quaternions(xyzw, name)
    start_ns = int(ns[0])
    k_t, k = read_stiffness(raw, start_ns)
    j_t, j_names, j_pos, j_vel, j_eff = read_joints(raw, start_ns)

    meta = dict(raw.metadata.get(METADATA_NAME, {}))
    flavour = tp.flavour or ""
    extra = {
        k: v for k, v in meta.items() if k not in ("name", "robot", "scene", "source", "frame_id")
    }
    extra.update(
        topic=name,
        flavour=flavour,
        pose_topics=",".join(sorted(pose_topics(raw))),
    )
    frame = meta.get("frame_id") or (frames[0] if kind == "pose" and frames[0] else "world")
    if child:
        extra["child_frame_id"] = child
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
        metadata=extra,
    )


def decoders_log_ns(tp: Topic) -> NDArray[np.int64]:
    return _int64(tp.log_ns, "log times", tp.topic)
