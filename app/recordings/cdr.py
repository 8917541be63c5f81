"""Fast decoding of ROS messages (ROS 2 CDR and ROS 1 serialisation) into arrays.

A message's byte layout depends only on its lengths (strings, sequences), so the messages of a
channel usually share one layout. One message is parsed in Python to find where its values sit
(:class:`Layout`); every other message of the same length whose length fields and strings
equal the first's shares it, and its values are read for all of them at once with numpy
(strided views over the joined bytes). A message that differs is parsed on its own.

Types: ``geometry_msgs/PoseStamped``, ``geometry_msgs/TransformStamped``,
``tf2_msgs/TFMessage`` (a sequence of TransformStamped) and ``sensor_msgs/JointState``, in ROS 2
(``/msg/`` names, CDR with its 4-byte encapsulation header, fields aligned to their size) and
ROS 1 (no header, no alignment, a ``seq`` in ``std_msgs/Header``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from app.recordings.errors import UnusableDemoError

#: canonical type name -> what it carries
POSE_TYPES = {"geometry_msgs/PoseStamped": "pose", "geometry_msgs/TransformStamped": "transform"}
TF_TYPE = "tf2_msgs/TFMessage"
JOINT_TYPE = "sensor_msgs/JointState"
#: largest sequence length or string length accepted in one message
_MAX_LEN = 1 << 20


def canonical(type_name: str) -> str:
    """``geometry_msgs/msg/PoseStamped`` -> ``geometry_msgs/PoseStamped``."""
    return type_name.replace("/msg/", "/")


class _Cursor:
    """Walks one message, noting the byte ranges that fix its layout."""

    def __init__(self, buf: bytes, ros1: bool) -> None:
        self.buf = buf
        self.ros1 = ros1
        if ros1:
            self.base = 0
            self.end = "<"
        else:
            if len(buf) < 4:
                raise ValueError("shorter than the CDR header")
            self.base = 4
            self.end = ">" if buf[1] == 0 else "<"
        self.pos = self.base
        self.fixed: list[tuple[int, int]] = []

    def align(self, n: int) -> None:
        if not self.ros1:
            self.pos = self.base + (self.pos - self.base + n - 1) // n * n

    def take(self, n: int) -> int:
        off = self.pos
        if off + n > len(self.buf):
            raise ValueError(f"message ends at byte {len(self.buf)}, a field needs {off + n}")
        self.pos += n
        return off

    def length(self) -> int:
        self.align(4)
        off = self.take(4)
        self.fixed.append((off, off + 4))
        (n,) = struct.unpack_from(self.end + "I", self.buf, off)
        if n > _MAX_LEN:
            raise ValueError(f"a length field says {n}")
        return int(n)

    def string(self) -> str:
        n = self.length()
        off = self.take(n)
        self.fixed.append((off, off + n))
        raw = self.buf[off : off + n]
        if not self.ros1:
            raw = raw[:-1] if raw.endswith(b"\0") else raw
        return raw.decode("utf-8", "replace")

    def stamp(self) -> int:
        """Offset of a (sec, nsec) pair; in ROS 1 the header's seq comes first."""
        self.align(4)
        return self.take(8)

    def header(self) -> tuple[int, str]:
        if self.ros1:
            self.take(4)  # seq
        off = self.stamp()
        return off, self.string()

    def doubles(self, n: int) -> int:
        if n:  # an empty sequence has no element to align
            self.align(8)
        return self.take(8 * n)


@dataclass
class Layout:
    """Where one message's values are: per item (a pose or a transform) its stamp, frames and
    the offset of 7 doubles (x, y, z, qx, qy, qz, qw); for JointState, the three arrays."""

    end: str
    fixed: list[tuple[int, int]]
    stamps: list[int] = field(default_factory=list)
    frames: list[tuple[str, str]] = field(default_factory=list)
    doubles: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    arrays: list[tuple[int, int]] = field(default_factory=list)  # (offset, count) x 3


def _transform(c: _Cursor, out: Layout) -> None:
    stamp, parent = c.header()
    child = c.string()
    out.stamps.append(stamp)
    out.frames.append((parent, child))
    out.doubles.append(c.doubles(7))


def layout(kind: str, buf: bytes, ros1: bool) -> Layout:
    """The layout of one message of canonical type ``kind``; ValueError if it is malformed."""
    c = _Cursor(buf, ros1)
    out = Layout(c.end, c.fixed)
    if kind == "geometry_msgs/PoseStamped":
        stamp, frame = c.header()
        out.stamps.append(stamp)
        out.frames.append((frame, ""))
        out.doubles.append(c.doubles(7))
    elif kind == "geometry_msgs/TransformStamped":
        _transform(c, out)
    elif kind == TF_TYPE:
        for _ in range(c.length()):
            _transform(c, out)
    elif kind == JOINT_TYPE:
        stamp, frame = c.header()
        out.stamps.append(stamp)
        out.frames.append((frame, ""))
        out.names = [c.string() for _ in range(c.length())]
        for _ in range(3):
            n = c.length()
            out.arrays.append((c.doubles(n), n))
    else:
        raise ValueError(f"no decoder for {kind}")
    return out


@dataclass
class PoseRows:
    """Poses or transforms: one row per item. ``msg`` is the message index of each row,
    ``codes`` the index of its (parent, child) frame names in ``pairs``."""

    msg: NDArray[np.int64]
    stamp_ns: NDArray[np.int64]
    values: NDArray[np.float64]  # (n, 7): x, y, z, qx, qy, qz, qw
    codes: NDArray[np.int32]
    pairs: list[tuple[str, str]]

    @classmethod
    def empty(cls) -> PoseRows:
        z = np.zeros(0, dtype=np.int64)
        return cls(z, z, np.zeros((0, 7)), np.zeros(0, dtype=np.int32), [])

    @classmethod
    def from_lists(
        cls,
        stamps: NDArray[np.int64],
        values: NDArray[np.float64],
        parent: list[str],
        child: list[str],
    ) -> PoseRows:
        """Rows with their frame names given per row (JSON, protobuf)."""
        n = len(stamps)
        if n and parent.count(parent[0]) == n and child.count(child[0]) == n:
            codes = np.zeros(n, dtype=np.int32)
            pairs = [(parent[0], child[0])]
        else:
            table: dict[tuple[str, str], int] = {}
            codes = np.fromiter(
                (table.setdefault(pc, len(table)) for pc in zip(parent, child, strict=True)),
                np.int32,
                n,
            )
            pairs = list(table)
        return cls(np.arange(n, dtype=np.int64), stamps, values, codes, pairs)


def concat(parts: list[PoseRows], renumber: bool = False) -> PoseRows:
    """Rows of several parts, frame codes merged; ``renumber`` makes message indexes follow on
    from one part to the next (parts of consecutive batches)."""
    if not parts:
        return PoseRows.empty()
    if len(parts) == 1:
        return parts[0]
    table: dict[tuple[str, str], int] = {}
    codes = []
    msgs = []
    offset = 0
    for p in parts:
        lut = np.array([table.setdefault(pc, len(table)) for pc in p.pairs] or [0], np.int32)
        codes.append(lut[p.codes])
        msgs.append(p.msg + offset if renumber else p.msg)
        if renumber:
            offset += int(p.msg.max(initial=-1)) + 1
    return PoseRows(
        np.concatenate(msgs),
        np.concatenate([p.stamp_ns for p in parts]),
        np.concatenate([p.values for p in parts]),
        np.concatenate(codes),
        list(table),
    )


def _column(buf: bytes, n: int, stride: int, off: int, dtype: str) -> NDArray[np.generic]:
    return np.ndarray((n,), dtype=dtype, buffer=buf, offset=off, strides=(stride,))


def _stamps(buf: bytes, n: int, stride: int, off: int, end: str) -> NDArray[np.int64]:
    sec = _column(buf, n, stride, off, end + "i4").astype(np.int64)
    nsec = _column(buf, n, stride, off + 4, end + "u4").astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _same_layout(arr: NDArray[np.uint8], lay: Layout) -> NDArray[np.bool_]:
    if not lay.fixed:
        return np.ones(len(arr), dtype=bool)
    idx = np.concatenate([np.arange(a, b) for a, b in lay.fixed])
    cols = arr[:, idx]
    return (cols == cols[0]).all(axis=1)  # type: ignore[no-any-return]


def decode_poses(kind: str, datas: list[bytes], ros1: bool, topic: str) -> PoseRows:
    """Every pose or transform in ``datas`` (PoseStamped, TransformStamped or TFMessage),
    rows in message order."""
    if not datas:
        return PoseRows.empty()
    if len(set(map(len, datas))) == 1:  # the usual case: one layout for all
        return _decode_group(kind, datas, np.arange(len(datas)), ros1, topic)
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
    order = np.argsort(lengths, kind="stable")
    bounds = np.flatnonzero(np.diff(lengths[order])) + 1
    parts = [
        _decode_group(kind, [datas[i] for i in group.tolist()], group, ros1, topic)
        for group in np.split(order, bounds)
        if group.size
    ]
    rows = concat(parts)
    back = np.argsort(rows.msg, kind="stable")
    return PoseRows(
        rows.msg[back], rows.stamp_ns[back], rows.values[back], rows.codes[back], rows.pairs
    )


def _malformed(topic: str, kind: str, exc: Exception) -> UnusableDemoError:
    return UnusableDemoError(f"topic {topic}: a {kind} message cannot be decoded ({exc})")


def _decode_group(
    kind: str, datas: list[bytes], index: NDArray[np.int64], ros1: bool, topic: str
) -> PoseRows:
    """Messages of one length: those sharing the first one's layout at once, others alone.
    Rows are ordered by message, then by item within it."""
    try:
        lay = layout(kind, datas[0], ros1)
    except (ValueError, struct.error, UnicodeError) as exc:
        raise _malformed(topic, kind, exc) from exc
    n, size = len(datas), len(datas[0])
    buf = b"".join(datas)
    arr = np.frombuffer(buf, dtype=np.uint8).reshape(n, size)
    same = _same_layout(arr, lay)
    k = len(lay.stamps)
    parts: list[PoseRows] = []
    good = np.flatnonzero(same)
    if good.size and k:
        sub = buf if good.size == n else arr[good].tobytes()
        m = good.size
        stamps = np.empty((m, k), dtype=np.int64)
        vals = np.empty((m, k, 7))
        for j in range(k):
            stamps[:, j] = _stamps(sub, m, size, lay.stamps[j], lay.end)
            vals[:, j] = np.ndarray(
                (m, 7),
                dtype=lay.end + "f8",
                buffer=sub,
                offset=lay.doubles[j],
                strides=(size, 8),
            )
        parts.append(
            PoseRows(
                np.repeat(index[good], k),
                stamps.reshape(-1),
                vals.reshape(-1, 7),
                np.tile(np.arange(k, dtype=np.int32), m),
                list(lay.frames),
            )
        )
    for i in np.flatnonzero(~same).tolist():
        data = datas[i]
        try:
            one = layout(kind, data, ros1)
        except (ValueError, struct.error, UnicodeError) as exc:
            raise _malformed(topic, kind, exc) from exc
        kk = len(one.stamps)
        if not kk:
            continue
        st = np.array([_stamps(data, 1, size, one.stamps[j], one.end)[0] for j in range(kk)])
        vs = np.array(
            [np.frombuffer(data, dtype=one.end + "f8", count=7, offset=o) for o in one.doubles]
        ).astype(np.float64)
        parts.append(
            PoseRows(
                np.full(kk, index[i], dtype=np.int64),
                st.astype(np.int64),
                vs,
                np.arange(kk, dtype=np.int32),
                list(one.frames),
            )
        )
    rows = concat(parts)
    if len(parts) > 1:
        back = np.argsort(rows.msg, kind="stable")
        rows = PoseRows(
            rows.msg[back], rows.stamp_ns[back], rows.values[back], rows.codes[back], rows.pairs
        )
    return rows


def decode_joints(
    datas: list[bytes], ros1: bool, topic: str
) -> tuple[NDArray[np.int64], list[str], list[NDArray[np.float64] | None]]:
    """JointState messages: stamps, the names of the first message, position/velocity/effort
    (None for an array that is empty in the first message). Messages whose names differ from
    the first's are refused."""
    stamps: list[int] = []
    cols: list[list[NDArray[np.float64]]] = [[], [], []]
    names: list[str] | None = None
    counts: list[int] = []
    for data in datas:
        try:
            lay = layout(JOINT_TYPE, data, ros1)
        except (ValueError, struct.error, UnicodeError) as exc:
            raise _malformed(topic, JOINT_TYPE, exc) from exc
        if names is None:
            names, counts = lay.names, [c for _, c in lay.arrays]
        elif lay.names != names or [c for _, c in lay.arrays] != counts:
            raise UnusableDemoError(
                f"topic {topic}: JointState messages name different joints "
                f"({lay.names[:3]}... after {names[:3]}...)"
            )
        stamps.append(int(_stamps(data, 1, len(data), lay.stamps[0], lay.end)[0]))
        for c, (off, cnt) in enumerate(lay.arrays):
            cols[c].append(np.frombuffer(data, dtype=lay.end + "f8", count=cnt, offset=off))
    out: list[NDArray[np.float64] | None] = []
    for c in range(3):
        if not counts or counts[c] == 0:
            out.append(None)
        else:
            out.append(np.asarray(cols[c], dtype=np.float64))
    return np.asarray(stamps, dtype=np.int64), names or [], out
