"""Decoded channels: a sink that every container reader (MCAP, ROS bags) feeds a chunk of
messages at a time, keeping only arrays (stamps, poses, stiffness, joint states).

The columns kept are charged to the read's :class:`~app.recordings.reader.MemoryBudget` as
they grow, so a file whose decoded samples would not fit is refused while it is read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.recordings import cdr, decoders
from app.recordings.cdr import PoseRows
from app.recordings.errors import UnusableDemoError
from app.recordings.layout import POSE_SCHEMAS, ROS_JOINT_STATES, TF_SCHEMAS
from app.recordings.reader import MemoryBudget

#: what a channel carries, by schema name
KIND_OF: dict[str, str] = {
    **POSE_SCHEMAS,
    **{s: "tf" for s in TF_SCHEMAS},
    **{s: "joints" for s in ROS_JOINT_STATES},
    "rpdmp.JointState": "joints",
    "rpdmp.Stiffness": "stiffness",
}


@dataclass
class Series:
    """One channel's decoded samples (rows: one per pose or transform; for ``tf`` several per
    message)."""

    topic: str
    schema: str
    flavour: str
    kind: str
    n_messages: int = 0
    log: list[NDArray[np.int64]] = field(default_factory=list)
    stamp: list[NDArray[np.int64]] = field(default_factory=list)
    values: list[NDArray[np.float64]] = field(default_factory=list)
    codes: list[NDArray[np.int32]] = field(default_factory=list)
    pairs: dict[tuple[str, str], int] = field(default_factory=dict)
    joint_names: list[str] = field(default_factory=list)
    joint_cols: list[list[NDArray[np.float64] | None]] = field(default_factory=list)

    def rows(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Log times, stamps and values of every row, concatenated."""
        if not self.stamp:
            z = np.zeros(0, dtype=np.int64)
            return z, z, np.zeros((0, 7 if self.kind != "stiffness" else 9))
        return np.concatenate(self.log), np.concatenate(self.stamp), np.concatenate(self.values)

    def by_pair(self) -> dict[int, tuple[NDArray[np.int64], NDArray[np.int64], Any]]:
        """Per frame pair (its index in :attr:`pairs`) the log times, stamps and values of its
        rows, in row order. A batch whose messages each hold the same pairs in the same order
        (a TFMessage of a fixed set of links) is cut into strided slices, not searched."""
        parts: dict[int, list[tuple[Any, Any, Any]]] = {}
        batches = zip(self.log, self.stamp, self.values, self.codes, strict=True)
        for log, stamp, vals, codes in batches:
            k = _period(codes)
            if k:
                for j, code in enumerate(codes[:k].tolist()):
                    parts.setdefault(code, []).append((log[j::k], stamp[j::k], vals[j::k]))
                continue
            for code in np.unique(codes).tolist():
                sel = codes == code
                parts.setdefault(code, []).append((log[sel], stamp[sel], vals[sel]))
        out: dict[int, tuple[NDArray[np.int64], NDArray[np.int64], Any]] = {}
        for code, got in parts.items():
            out[code] = (
                np.concatenate([g[0] for g in got]),
                np.concatenate([g[1] for g in got]),
                np.concatenate([g[2] for g in got]),
            )
        return out

    def frames(self) -> tuple[NDArray[np.int32], list[tuple[str, str]]]:
        """Per row the index of its (parent, child) frame names, and the names."""
        codes = np.concatenate(self.codes) if self.codes else np.zeros(0, dtype=np.int32)
        return codes, list(self.pairs)


class SeriesSink:
    """Receives (topic, log times, payloads) batches and decodes them into :class:`Series`."""

    def __init__(self, budget: MemoryBudget | None = None) -> None:
        self.series: dict[str, Series] = {}
        self.budget = budget or MemoryBudget(0)
        self._protobuf: dict[str, Any] = {}

    def mcap(self, tp: Any, log_ns: list[int], datas: list[bytes]) -> None:
        """The sink for :func:`~app.recordings.reader.read_raw` (an MCAP :class:`Topic`)."""
        if tp.flavour == "protobuf" and tp.topic not in self._protobuf:
            self._protobuf[tp.topic] = decoders.protobuf_decoder(
                tp.topic, tp.schema, tp.channel.message_encoding
            )
        self.feed(tp.topic, tp.schema_name, tp.flavour or "", log_ns, datas)

    def feed(
        self, topic: str, schema: str, flavour: str, log_ns: list[int], datas: list[bytes]
    ) -> None:
        kind = KIND_OF.get(schema)
        if kind is None or not datas:
            return
        s = self.series.get(topic)
        if s is None:
            s = self.series[topic] = Series(topic, schema, flavour, kind)
        elif s.schema != schema:
            return  # a second schema on one topic: the first one wins
        try:
            log = np.asarray(log_ns, dtype=np.int64)
        except OverflowError:
            raise UnusableDemoError(
                f"log times of {topic} lie beyond the year 2262 (64-bit nanoseconds)"
            ) from None
        parts = len(s.log), len(s.joint_cols)
        if kind in ("pose", "transform", "tf"):
            rows = self._poses(topic, schema, flavour, kind, datas)
            s.log.append(log[rows.msg])
            s.stamp.append(rows.stamp_ns)
            s.values.append(rows.values)
            lut = np.array(
                [s.pairs.setdefault(pc, len(s.pairs)) for pc in rows.pairs] or [0], np.int32
            )
            s.codes.append(lut[rows.codes])
        elif kind == "stiffness":
            if flavour != "json":
                return
            stamps, k = decoders.json_stiffness(topic, schema, datas)
            s.log.append(log)
            s.stamp.append(stamps)
            s.values.append(k)
        else:
            if flavour == "json":
                stamps, names, cols = decoders.json_joints(topic, schema, datas)
            elif flavour in ("ros2", "ros1"):
                stamps, names, cols = cdr.decode_joints(datas, flavour == "ros1", topic)
            else:
                return
            if s.joint_names and names != s.joint_names:
                return  # joints renamed mid-file: keep the first set
            s.joint_names = names
            s.log.append(log)
            s.stamp.append(stamps)
            s.joint_cols.append(cols)
        s.n_messages += len(datas)
        self.budget.take(_held(s, *parts), f"the decoded samples of {topic}")

    def _poses(
        self, topic: str, schema: str, flavour: str, kind: str, datas: list[bytes]
    ) -> PoseRows:
        if flavour == "json":
            return decoders.json_poses(
                topic, schema, "pose" if kind == "pose" else "transform", datas
            )
        if flavour == "protobuf":
            return decoders.protobuf_poses(topic, schema, kind, self._protobuf[topic], datas)
        return decoders.ros_poses(topic, schema, datas, flavour == "ros1")


def _period(codes: NDArray[np.int32]) -> int:
    """``k`` when ``codes`` is its first ``k`` (distinct) values repeated, else 0."""
    n = len(codes)
    if not n:
        return 0
    starts = np.flatnonzero(codes == codes[0])
    k = int(starts[1]) if len(starts) > 1 else n
    if n % k or len(starts) != n // k or len(set(codes[:k].tolist())) != k:
        return 0
    return k if bool((codes.reshape(-1, k) == codes[:k]).all()) else 0


def _held(s: Series, start: int = 0, joint_start: int = 0) -> int:
    """Bytes of the columns of ``s`` from batch ``start`` (joint columns: ``joint_start``) on."""
    n = sum(a.nbytes for a in s.log[start:]) + sum(a.nbytes for a in s.stamp[start:])
    n += sum(a.nbytes for a in s.values[start:]) + sum(a.nbytes for a in s.codes[start:])
    n += sum(c.nbytes for cols in s.joint_cols[joint_start:] for c in cols if c is not None)
    return n
