"""Writing a :class:`~app.demo.Demonstration` as an MCAP file in the studio layout."""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any, BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from app.demo import Demonstration
from app.quaternions import xyzw_from_wxyz
from app.recordings import messages as m
from app.recordings.layout import (
    CHUNK_SIZE,
    JOINT_STATE_SCHEMA,
    JOINT_STATES_TOPIC,
    METADATA_NAME,
    POSE_IN_FRAME_SCHEMA,
    POSE_TOPIC,
    STIFFNESS_SCHEMA,
    STIFFNESS_TOPIC,
)

Array = NDArray[np.float64]


def _ns_from_seconds(start_ns: int, t: Array) -> NDArray[np.int64]:
    return np.int64(start_ns) + np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _time(ns: int) -> m.Time:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return m.Time(sec, nsec)


def _check_demo(demo: Demonstration) -> tuple[Array, Array, Array]:
    t = np.asarray(demo.t, dtype=np.float64)
    p = np.asarray(demo.position, dtype=np.float64)
    q = np.asarray(demo.orientation, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"demo.t: expected shape (T,), got {t.shape}")
    if p.shape != (len(t), 3):
        raise ValueError(f"demo.position: expected shape ({len(t)}, 3), got {p.shape}")
    if q.shape != (len(t), 4):
        raise ValueError(f"demo.orientation: expected shape ({len(t)}, 4), got {q.shape}")
    for name, a in (("t", t), ("position", p), ("orientation", q)):
        if not np.isfinite(a).all():
            raise ValueError(f"demo.{name}: contains NaN or infinite values")
    if demo.start_ns < 0:
        raise ValueError(
            f"demo.start_ns: must be >= 0 (MCAP times are unsigned), got {demo.start_ns}"
        )
    if len(t) and demo.start_ns + float(t.max(initial=0.0)) * 1e9 > m.MAX_STAMP_SEC * 1e9:
        raise ValueError("demo.t: the last sample lies beyond the year 2262 (int64 nanoseconds)")
    return t, p, q


def write_demo(demo: Demonstration, dest: str | Path | BinaryIO) -> None:
    """Write ``demo`` as an MCAP file in the studio layout (chunked, zstd, with a summary).

    ``dest`` is a path or a writable binary stream (left open). The file is written directly;
    callers that need atomicity (the store) write to a temporary file and rename it.
    """
    t, p, q = _check_demo(demo)
    if isinstance(dest, (str, Path)):
        with open(dest, "wb") as f:
            _write_stream(demo, t, p, q, f)
    else:
        _write_stream(demo, t, p, q, dest)


def _write_stream(demo: Demonstration, t: Array, p: Array, q: Array, out: IO[bytes]) -> None:
    writer = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
    writer.start(profile="", library="rpdmp-studio")

    def channel(topic: str, schema: dict[str, Any]) -> int:
        sid = writer.register_schema(
            name=str(schema["title"]), encoding="jsonschema", data=json.dumps(schema).encode()
        )
        return writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    frame = demo.frame_id
    streams: list[tuple[int, NDArray[np.int64], list[bytes]]] = []

    pose_ns = _ns_from_seconds(demo.start_ns, t)
    xyzw = xyzw_from_wxyz(q)
    pose_msgs = [
        m.encode(
            m.PoseInFrame(
                timestamp=_time(ns),
                frame_id=frame,
                pose=m.Pose(m.Vector3(*xyz), m.Quaternion(*r)),
            )
        )
        for ns, xyz, r in zip(pose_ns.tolist(), p.tolist(), xyzw.tolist(), strict=True)
    ]
    streams.append((channel(POSE_TOPIC, POSE_IN_FRAME_SCHEMA), pose_ns, pose_msgs))

    if demo.stiffness is not None and len(demo.stiffness):
        k = np.asarray(demo.stiffness, dtype=np.float64)
        kt = np.asarray(demo.stiffness_t if demo.stiffness_t is not None else [], np.float64)
        if k.shape[1:] != (3, 3) or kt.shape != (len(k),):
            raise ValueError(
                f"demo.stiffness: expected (S, 3, 3) with stiffness_t (S,), got {k.shape} "
                f"and {kt.shape}"
            )
        if not np.isfinite(k).all():
            raise ValueError("demo.stiffness: contains NaN or infinite values")
        k_ns = _ns_from_seconds(demo.start_ns, kt)
        k_msgs = [
            m.encode(m.Stiffness(timestamp=_time(ns), frame_id=frame, matrix=row))
            for ns, row in zip(k_ns.tolist(), k.reshape(-1, 9).tolist(), strict=True)
        ]
        streams.append((channel(STIFFNESS_TOPIC, STIFFNESS_SCHEMA), k_ns, k_msgs))

    if demo.joint_positions is not None and len(demo.joint_positions):
        jp = np.asarray(demo.joint_positions, dtype=np.float64)
        jt = np.asarray(demo.joint_t if demo.joint_t is not None else [], np.float64)
        if jp.ndim != 2 or jt.shape != (len(jp),):
            raise ValueError(
                f"demo.joint_positions: expected (J, n) with joint_t (J,), got {jp.shape} "
                f"and {jt.shape}"
            )
        names = [str(n) for n in demo.joint_names]
        empty: list[list[float]] = [[] for _ in range(len(jp))]
        jv = empty if demo.joint_velocities is None else np.asarray(demo.joint_velocities).tolist()
        je = empty if demo.joint_efforts is None else np.asarray(demo.joint_efforts).tolist()
        j_ns = _ns_from_seconds(demo.start_ns, jt)
        j_msgs = [
            m.encode(
                m.JointState(timestamp=_time(ns), name=names, position=a, velocity=b, effort=c)
            )
            for ns, a, b, c in zip(j_ns.tolist(), jp.tolist(), jv, je, strict=True)
        ]
        streams.append((channel(JOINT_STATES_TOPIC, JOINT_STATE_SCHEMA), j_ns, j_msgs))

    # Interleave all channels in log-time order, as a recorder would.
    ids = np.concatenate([np.full(len(ns), cid) for cid, ns, _ in streams])
    times = np.concatenate([ns for _, ns, _ in streams])
    datas = [d for _, _, msgs in streams for d in msgs]
    order = np.argsort(times, kind="stable")
    for i, cid, ns in zip(order.tolist(), ids[order].tolist(), times[order].tolist(), strict=True):
        writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, data=datas[i])

    meta = {str(k): str(v) for k, v in demo.metadata.items()}
    meta.update(
        name=demo.name,
        robot=demo.robot,
        scene=demo.scene,
        source=demo.source,
        frame_id=demo.frame_id,
    )
    writer.add_metadata(METADATA_NAME, meta)
    writer.finish()
