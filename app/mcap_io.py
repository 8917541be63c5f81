"""Demonstrations as MCAP: the studio's own layout (write and read) and foreign layouts (read).

Written layout (opens in Foxglove):

- ``/ee_pose``: ``foxglove.PoseInFrame``, JSON messages with a JSON Schema;
- ``/stiffness``: ``rpdmp.Stiffness`` (``timestamp``, ``frame_id``, ``matrix``: 9 numbers,
  row-major, N/m), when the demonstration has a stiffness profile;
- ``/joint_states``: ``rpdmp.JointState`` (``timestamp``, ``name``, ``position``, ``velocity``,
  ``effort``, as sensor_msgs/JointState), when the simulator recorded one;
- a metadata record ``rpdmp.demo`` (name, robot, scene, source, frame_id and free keys).

Log and publish times are nanoseconds (``Demonstration.start_ns`` plus the sample time).

Read flavours, detected per channel from ``(message_encoding, schema.encoding)``:

- ``json``/``jsonschema``: ``foxglove.PoseInFrame`` or ``foxglove.FrameTransform`` (the studio);
- ``protobuf``/``protobuf``: the same Foxglove schemas as foxglove-sdk writes them;
- ``cdr``/``ros2msg``: ``geometry_msgs/msg/PoseStamped`` or ``TransformStamped`` (ROS 2 bags),
  with ``sensor_msgs/msg/JointState`` read as the joint-state channel.

Sample times are the messages' own stamps (log times when the stamps are zero). The reader
walks the file once in file order, so it sees timestamps that go backwards, and validates
chunk CRCs; it does not need the summary section, so it names how far a truncated file reads.

Quaternions are x, y, z, w in every file and w, x, y, z in :class:`~app.demo.Demonstration`;
:func:`wxyz_from_xyzw` and :func:`xyzw_from_wxyz` reorder them at the file boundary.
"""

from __future__ import annotations

import io
import json
import logging
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, BinaryIO, NoReturn

import msgspec
import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import get_chunk_data_stream
from mcap.writer import CompressionType, Writer
from numpy.typing import ArrayLike, NDArray

from app.demo import Demonstration
from app.quaternions import wxyz_from_xyzw, xyzw_from_wxyz

logger = logging.getLogger(__name__)

Array = NDArray[np.float64]

MCAP_MAGIC = b"\x89MCAP0\r\n"
POSE_TOPIC = "/ee_pose"
STIFFNESS_TOPIC = "/stiffness"
JOINT_STATES_TOPIC = "/joint_states"
METADATA_NAME = "rpdmp.demo"
#: Largest accepted deviation of a quaternion norm from 1 (then it is normalised).
QUATERNION_NORM_TOL = 1e-3
#: Fewest pose samples a demonstration may hold (a cycle needs more than a handful).
MIN_POSE_SAMPLES = 16
#: Uncompressed chunk size of written files: small chunks lose little when a file is truncated.
CHUNK_SIZE = 256 * 1024

Source = str | Path | bytes | bytearray | memoryview | BinaryIO


# --------------------------------------------------------------------------------------------
# Errors


class DemoFormatError(ValueError):
    """A file that cannot become a :class:`Demonstration`; the message says why."""


class NotMcapError(DemoFormatError):
    """The bytes are not an MCAP file at all (no MCAP magic)."""


class CorruptMcapError(DemoFormatError):
    """An MCAP file that is truncated or corrupt; the message says how much was readable."""


class UnusableDemoError(DemoFormatError):
    """A well-formed MCAP file whose content is no usable demonstration (no poses, NaN, ...)."""


# --------------------------------------------------------------------------------------------
# Quaternion order at the file boundary


# --------------------------------------------------------------------------------------------
# Schemas of the written layout

_TIME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}


def _vector3_schema() -> dict[str, Any]:
    return {
        "type": "object",
        "properties": {k: {"type": "number"} for k in ("x", "y", "z")},
    }


POSE_IN_FRAME_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of pose"},
        "frame_id": {"type": "string", "description": "Frame of reference for pose position"},
        "pose": {
            "type": "object",
            "title": "foxglove.Pose",
            "properties": {
                "position": {**_vector3_schema(), "title": "foxglove.Vector3"},
                "orientation": {
                    "type": "object",
                    "title": "foxglove.Quaternion",
                    "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")},
                },
            },
        },
    },
}

STIFFNESS_SCHEMA: dict[str, Any] = {
    "title": "rpdmp.Stiffness",
    "description": "Translational Cartesian stiffness (N/m), a 3x3 SPD matrix, row-major",
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "frame_id": {"type": "string"},
        "matrix": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
    },
}

JOINT_STATE_SCHEMA: dict[str, Any] = {
    "title": "rpdmp.JointState",
    "description": "Joint positions (rad or m), velocities and efforts, as sensor_msgs/JointState",
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "name": {"type": "array", "items": {"type": "string"}},
        "position": {"type": "array", "items": {"type": "number"}},
        "velocity": {"type": "array", "items": {"type": "number"}},
        "effort": {"type": "array", "items": {"type": "number"}},
    },
}


# --------------------------------------------------------------------------------------------
# Writing


def _ns_from_seconds(start_ns: int, t: Array) -> NDArray[np.int64]:
    return np.int64(start_ns) + np.round(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)


def _stamp_json(ns: int) -> str:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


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

    frame = json.dumps(demo.frame_id)
    streams: list[tuple[int, NDArray[np.int64], list[bytes]]] = []

    pose_ns = _ns_from_seconds(demo.start_ns, t)
    xyzw = xyzw_from_wxyz(q)
    pose_msgs = [
        (
            f'{{"timestamp":{_stamp_json(ns)},"frame_id":{frame},"pose":{{"position":'
            f'{{"x":{px!r},"y":{py!r},"z":{pz!r}}},"orientation":'
            f'{{"x":{qx!r},"y":{qy!r},"z":{qz!r},"w":{qw!r}}}}}}}'
        ).encode()
        for ns, (px, py, pz), (qx, qy, qz, qw) in zip(
            pose_ns.tolist(), p.tolist(), xyzw.tolist(), strict=True
        )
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
        k_ns = _ns_from_seconds(demo.start_ns, kt)
        k_msgs = [
            f'{{"timestamp":{_stamp_json(ns)},"frame_id":{frame},"matrix":{json.dumps(m)}}}'.encode()
            for ns, m in zip(k_ns.tolist(), k.reshape(-1, 9).tolist(), strict=True)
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
        names = json.dumps(list(demo.joint_names))
        empty: list[list[float]] = [[] for _ in range(len(jp))]
        jv = empty if demo.joint_velocities is None else np.asarray(demo.joint_velocities).tolist()
        je = empty if demo.joint_efforts is None else np.asarray(demo.joint_efforts).tolist()
        j_ns = _ns_from_seconds(demo.start_ns, jt)
        j_msgs = [
            (
                f'{{"timestamp":{_stamp_json(ns)},"name":{names},"position":{json.dumps(a)},'
                f'"velocity":{json.dumps(b)},"effort":{json.dumps(c)}}}'
            ).encode()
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


# --------------------------------------------------------------------------------------------
# Reading

_POSE_SCHEMAS = {
    "foxglove.PoseInFrame": "pose",
    "foxglove.FrameTransform": "transform",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/PoseStamped": "pose",
    "geometry_msgs/msg/TransformStamped": "transform",
    "geometry_msgs/TransformStamped": "transform",
}
_FLAVOURS = {
    ("json", "jsonschema"): "json",
    ("protobuf", "protobuf"): "protobuf",
    ("cdr", "ros2msg"): "ros2",
}
_SOURCE_OF_FLAVOUR = {"json": "foxglove-json", "protobuf": "foxglove-protobuf", "ros2": "ros2"}


@dataclass
class _Topic:
    channel: Channel
    schema: Schema | None
    flavour: str | None
    log_ns: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)

    @property
    def schema_name(self) -> str:
        return self.schema.name if self.schema is not None else ""


@dataclass
class _RawFile:
    topics: dict[int, _Topic]
    metadata: dict[str, dict[str, str]]


def _open_source(source: Source) -> tuple[IO[bytes], bool]:
    if isinstance(source, (str, Path)):
        return open(source, "rb"), True
    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source)), True
    return source, False


def _size_of(stream: IO[bytes]) -> int | None:
    try:
        here = stream.tell()
        end = stream.seek(0, io.SEEK_END)
        stream.seek(here)
        return int(end)
    except (OSError, AttributeError, ValueError):
        return None


#: Schemas whose messages are kept while reading (everything else is skipped unparsed).
_ROS_JOINT_STATES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
_WANTED = {*_POSE_SCHEMAS, "rpdmp.Stiffness", "rpdmp.JointState", *_ROS_JOINT_STATES}
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")


class _Collector:
    """Gathers channels, schemas, metadata and the raw messages of the channels we can use."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.topics: dict[int, _Topic] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.n_messages = 0

    def record(self, record: Any) -> None:
        if isinstance(record, Message):
            self.message(record.channel_id, record.log_time, record.data)
        elif isinstance(record, Chunk):
            self.chunk(record)
        elif isinstance(record, Channel) and record.id not in self.topics:
            # The summary section repeats channels and schemas: keep the first.
            schema = self.schemas.get(record.schema_id)
            enc = (record.message_encoding, schema.encoding if schema else "")
            self.topics[record.id] = _Topic(record, schema, _FLAVOURS.get(enc))
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)

    def message(self, channel_id: int, log_time: int, data: bytes) -> None:
        tp = self.topics.get(channel_id)
        if tp is not None and tp.schema_name in _WANTED:
            tp.log_ns.append(log_time)
            tp.data.append(data)
        self.n_messages += 1

    def _kept(self) -> dict[int, tuple[list[int], list[bytes]]]:
        return {
            cid: (tp.log_ns, tp.data)
            for cid, tp in self.topics.items()
            if tp.schema_name in _WANTED
        }

    def chunk(self, chunk: Chunk) -> None:
        """Split a chunk without building a record object per message (the hot path)."""
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        buf = stream.read(length)
        off = 0
        unpack_record, unpack_message = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
        kept = self._kept()
        n = 0
        while off < length:
            opcode, size = unpack_record(buf, off)
            off += 9
            end = off + size
            if end > length:
                raise EndOfFile(f"a record overruns its chunk ({end} > {length} bytes)")
            if opcode == Opcode.MESSAGE:
                channel_id, _seq, log_time, _pub = unpack_message(buf, off)
                lists = kept.get(channel_id)
                if lists is not None:
                    lists[0].append(log_time)
                    lists[1].append(buf[off + 22 : end])
                n += 1
            elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                sub = ReadDataStream(io.BytesIO(buf[off:end]))
                self.record(Channel.read(sub) if opcode == Opcode.CHANNEL else Schema.read(sub))
                kept = self._kept()
            off = end
        self.n_messages += n


def _read_raw(stream: IO[bytes]) -> _RawFile:
    """Read every record of an MCAP file in file order, validating chunk CRCs.

    Index records (message and chunk indexes, statistics) are skipped unparsed: everything they
    say is in the data section, and parsing them costs more than the data itself.
    """
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        what = "an empty file" if not head else f"starts with {head[:8]!r}"
        raise NotMcapError(f"not an MCAP file: {what}, not the MCAP magic bytes")
    total = _size_of(stream)
    out = _Collector()
    pos = len(MCAP_MAGIC)
    readers: dict[int, Callable[[ReadDataStream, int], Any]] = {
        Opcode.CHUNK: lambda s, n: Chunk.read(s),
        Opcode.SCHEMA: lambda s, n: Schema.read(s),
        Opcode.CHANNEL: lambda s, n: Channel.read(s),
        Opcode.METADATA: lambda s, n: Metadata.read(s),
        Opcode.MESSAGE: lambda s, n: Message.read(s, n),
    }
    try:
        while True:
            head = stream.read(9)
            if len(head) < 9:
                raise EndOfFile("the file ends without a footer record")
            opcode, length = _RECORD_HEAD.unpack(head)
            if total is not None and pos + 9 + length > total:
                raise EndOfFile(f"a record of {length} bytes runs past the end of the file")
            if opcode == Opcode.FOOTER:
                break
            body = stream.read(length)
            if len(body) < length:
                raise EndOfFile(f"a record of {length} bytes is cut short")
            read = readers.get(opcode)
            if read is not None:
                out.record(read(ReadDataStream(io.BytesIO(body)), length))
            pos += 9 + length
    except (McapError, struct.error, ValueError, EOFError, OSError, RuntimeError) as exc:
        _raise_corrupt(exc, pos, total, out.n_messages)
    except Exception as exc:  # zstandard and lz4 raise their own Exception subclasses
        if type(exc).__module__.split(".")[0] not in ("zstandard", "lz4", "_zstd"):
            raise
        _raise_corrupt(exc, pos, total, out.n_messages)
    return _RawFile(out.topics, out.metadata)


def _raise_corrupt(exc: Exception, pos: int, total: int | None, n_messages: int) -> NoReturn:
    reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    size = f"{pos} of {total} bytes" if total is not None else f"{pos} bytes"
    raise CorruptMcapError(
        f"MCAP file is truncated or corrupt ({reason}): the first {size} were readable, "
        f"holding {n_messages} messages; partial files are not salvaged automatically"
    ) from exc


def _stamp_ns(sec: Any, nsec: Any) -> int:
    return int(sec) * 1_000_000_000 + int(nsec)


def _json_stamps(msgs: list[dict[str, Any]]) -> list[int]:
    return [_stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for m in msgs]


# Each extractor turns the raw messages of one pose topic into (stamp_ns, xyz, xyzw, frame).
_Extracted = tuple[list[int], Any, Any, list[str]]  # stamps, positions (n, 3), xyzw (n, 4), frames


# Typed JSON decoding with msgspec (a dependency of viser, so of the app) is ~4x faster than
# json.loads into dicts. A channel that does not fit these shapes (a missing field, NaN, a string
# for a number) is decoded again with the standard library, which then names the problem.
# The structs hold numbers, strings and other such structs only, never a reference cycle, so
# they stay out of the garbage collector (gc=False): tens of thousands of them per file
# otherwise trigger collections that cost more than the decoding itself.


class _Time(msgspec.Struct, gc=False):
    sec: int
    nsec: int


class _Vec(msgspec.Struct, gc=False):
    x: float
    y: float
    z: float


class _Quat(msgspec.Struct, gc=False):
    x: float
    y: float
    z: float
    w: float


class _Pose(msgspec.Struct, gc=False):
    position: _Vec
    orientation: _Quat


class _PoseInFrame(msgspec.Struct, gc=False):
    timestamp: _Time
    pose: _Pose
    frame_id: str = ""


class _FrameTransform(msgspec.Struct, gc=False):
    timestamp: _Time
    translation: _Vec
    rotation: _Quat
    child_frame_id: str = ""


class _Stiffness(msgspec.Struct, gc=False):
    timestamp: _Time
    matrix: list[float]


class _JointState(msgspec.Struct, gc=False):
    timestamp: _Time
    position: list[float]
    velocity: list[float] = msgspec.field(default_factory=list)
    effort: list[float] = msgspec.field(default_factory=list)
    name: list[str] = msgspec.field(default_factory=list)


def _fast_decoders() -> dict[str, msgspec.json.Decoder[Any]]:
    return {
        "foxglove.PoseInFrame": msgspec.json.Decoder(list[_PoseInFrame]),
        "foxglove.FrameTransform": msgspec.json.Decoder(list[_FrameTransform]),
        "rpdmp.Stiffness": msgspec.json.Decoder(list[_Stiffness]),
        "rpdmp.JointState": msgspec.json.Decoder(list[_JointState]),
    }


_FAST = _fast_decoders()


def _fast_json(tp: _Topic) -> list[Any] | None:
    """The channel's messages as typed structs, or None (then use the standard library)."""
    decoder = _FAST.get(tp.schema_name)
    if decoder is None:
        return None
    try:
        msgs: list[Any] = decoder.decode(b"[" + b",".join(tp.data) + b"]")
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return msgs


def _extract_json(tp: _Topic, kind: str) -> _Extracted:
    fast = _fast_json(tp)
    if fast is not None:
        stamps = [m.timestamp.sec * 1_000_000_000 + m.timestamp.nsec for m in fast]
        if kind == "pose":
            vs = [m.pose.position for m in fast]
            rs = [m.pose.orientation for m in fast]
            frames = [m.frame_id for m in fast]
        else:
            vs = [m.translation for m in fast]
            rs = [m.rotation for m in fast]
            frames = [m.child_frame_id for m in fast]
        # one flat list per component: no per-message list objects to allocate and collect
        pos_fast = np.array([[v.x for v in vs], [v.y for v in vs], [v.z for v in vs]]).T
        rot_fast = np.array(
            [[r.x for r in rs], [r.y for r in rs], [r.z for r in rs], [r.w for r in rs]]
        ).T
        return stamps, pos_fast, rot_fast, frames
    try:
        msgs = json.loads(b"[" + b",".join(tp.data) + b"]")
        stamps = [_stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for m in msgs]
        if kind == "pose":
            pos = [[m["pose"]["position"][k] for k in "xyz"] for m in msgs]
            rot = [[m["pose"]["orientation"][k] for k in "xyzw"] for m in msgs]
            frames = [m.get("frame_id", "") for m in msgs]
        else:
            pos = [[m["translation"][k] for k in "xyz"] for m in msgs]
            rot = [[m["rotation"][k] for k in "xyzw"] for m in msgs]
            frames = [m.get("child_frame_id", "") for m in msgs]
    except (ValueError, KeyError, TypeError) as exc:
        raise UnusableDemoError(
            f"topic {tp.channel.topic}: a {tp.schema_name} message is malformed ({exc!r})"
        ) from exc
    return stamps, pos, rot, frames


def _extract_objects(
    tp: _Topic, kind: str, decode: Callable[[bytes], Any], sec: str, nsec: str
) -> _Extracted:
    """Protobuf and ROS 2 messages: attribute access on the decoded objects."""
    stamps: list[int] = []
    pos: list[list[float]] = []
    rot: list[list[float]] = []
    frames: list[str] = []
    ros = sec == "sec"
    try:
        for data in tp.data:
            m = decode(data)
            stamp = m.header.stamp if ros else m.timestamp
            stamps.append(_stamp_ns(getattr(stamp, sec), getattr(stamp, nsec)))
            if kind == "pose":
                pose = m.pose
                v, r = pose.position, pose.orientation
                frames.append(m.header.frame_id if ros else m.frame_id)
            else:
                tr = m.transform if ros else m
                v = tr.translation
                r = tr.rotation
                frames.append(m.child_frame_id)
            pos.append([v.x, v.y, v.z])
            rot.append([r.x, r.y, r.z, r.w])
    except (McapError, AttributeError, ValueError, TypeError, struct.error, IndexError) as exc:
        raise UnusableDemoError(
            f"topic {tp.channel.topic}: a {tp.schema_name} message cannot be decoded ({exc!r})"
        ) from exc
    except Exception as exc:  # protobuf's DecodeError derives from Exception
        if "protobuf" not in type(exc).__module__:
            raise
        raise UnusableDemoError(
            f"topic {tp.channel.topic}: a {tp.schema_name} message cannot be decoded ({exc!r})"
        ) from exc
    return stamps, pos, rot, frames


def _decoder(tp: _Topic) -> Callable[[bytes], Any]:
    try:
        if tp.flavour == "protobuf":
            from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders

            fn = ProtobufDecoders().decoder_for(tp.channel.message_encoding, tp.schema)
        else:
            from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

            fn = Ros2Decoders().decoder_for(tp.channel.message_encoding, tp.schema)
    except Exception as exc:  # schema parsers raise assorted types on bad schema text
        raise UnusableDemoError(
            f"topic {tp.channel.topic}: schema {tp.schema_name} cannot be parsed ({exc})"
        ) from exc
    if fn is None:  # pragma: no cover - flavour detection matches the factories' own tests
        raise UnusableDemoError(f"topic {tp.channel.topic}: no decoder for {tp.schema_name}")
    return fn


def _extract(tp: _Topic) -> _Extracted:
    kind = _POSE_SCHEMAS[tp.schema_name]
    if tp.flavour == "json":
        return _extract_json(tp, kind)
    if tp.flavour == "protobuf":
        return _extract_objects(tp, kind, _decoder(tp), "seconds", "nanos")
    return _extract_objects(tp, kind, _decoder(tp), "sec", "nanosec")


def _pose_topics(raw: _RawFile) -> dict[str, _Topic]:
    out: dict[str, _Topic] = {}
    for tp in raw.topics.values():
        if tp.flavour is not None and tp.schema_name in _POSE_SCHEMAS and tp.data:
            out.setdefault(tp.channel.topic, tp)
    return out


def _choose_topic(raw: _RawFile, topic: str | None) -> _Topic:
    candidates = _pose_topics(raw)
    if topic is not None:
        if topic in candidates:
            return candidates[topic]
        listed = ", ".join(sorted(candidates)) or "none"
        raise UnusableDemoError(f"topic {topic!r} holds no usable poses; pose topics: {listed}")
    if not candidates:
        seen = sorted(
            f"{tp.channel.topic} ({tp.schema_name or 'no schema'}, {len(tp.data)} messages)"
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
    def rank(tp: _Topic) -> tuple[int, int]:
        return (int(_POSE_SCHEMAS[tp.schema_name] == "pose"), len(tp.data))

    return max(candidates.values(), key=rank)


def _first_bad_step(ns: NDArray[np.int64]) -> int | None:
    bad = np.flatnonzero(np.diff(ns) <= 0)
    return int(bad[0]) + 1 if bad.size else None


def _times(topic: str, stamps: ArrayLike, log_ns: ArrayLike, what: str) -> NDArray[np.int64]:
    """Sample times: the message stamps, or the log times when stamps are absent (zero)."""
    st = np.asarray(stamps, dtype=np.int64)
    log = np.asarray(log_ns, dtype=np.int64)
    ns = st if st.size and np.all(st > 0) else log
    i = _first_bad_step(ns)
    if i is not None:
        verb = "go backwards" if ns[i] < ns[i - 1] else "repeat"
        raise UnusableDemoError(
            f"{what} timestamps {verb} at sample {i} of {topic}: "
            f"{(ns[i] - ns[0]) / 1e9:.9g} s after {(ns[i - 1] - ns[0]) / 1e9:.9g} s"
        )
    return ns


def _check_finite(a: Array, what: str, topic: str) -> None:
    bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise UnusableDemoError(
            f"{what} holds NaN or infinite values ({int(bad.sum())} samples, first at sample "
            f"{i} of {topic})"
        )


def _unit_quaternions(xyzw: Array, topic: str) -> Array:
    norm = np.linalg.norm(xyzw, axis=1)
    dev = np.abs(norm - 1.0)
    if dev.size and float(dev.max()) > QUATERNION_NORM_TOL:
        i = int(np.argmax(dev))
        raise UnusableDemoError(
            f"orientation is not a unit quaternion at sample {i} of {topic} "
            f"(norm {norm[i]:.6g}; tolerance {QUATERNION_NORM_TOL:g})"
        )
    return wxyz_from_xyzw(xyzw / norm[:, None])


def _read_stiffness(raw: _RawFile, start_ns: int) -> tuple[Array | None, Array | None]:
    for tp in raw.topics.values():
        if tp.flavour == "json" and tp.schema_name == "rpdmp.Stiffness" and tp.data:
            try:
                fast = _fast_json(tp)
                if fast is not None:
                    stamps = [m.timestamp.sec * 1_000_000_000 + m.timestamp.nsec for m in fast]
                    rows = [m.matrix for m in fast]
                else:
                    msgs = json.loads(b"[" + b",".join(tp.data) + b"]")
                    stamps = [
                        _stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for m in msgs
                    ]
                    rows = [m["matrix"] for m in msgs]
                k = np.asarray(rows, dtype=np.float64)
            except (ValueError, KeyError, TypeError) as exc:
                raise UnusableDemoError(f"{tp.channel.topic}: malformed rpdmp.Stiffness") from exc
            if k.shape != (len(rows), 9):
                raise UnusableDemoError(
                    f"{tp.channel.topic}: rpdmp.Stiffness matrix must hold 9 numbers"
                )
            ns = _times(tp.channel.topic, stamps, tp.log_ns, "stiffness")
            k = k.reshape(-1, 3, 3)
            _check_finite(k, "stiffness", tp.channel.topic)
            return (ns - start_ns) / 1e9, k
    return None, None


def _read_joints(
    raw: _RawFile, start_ns: int
) -> tuple[Array | None, list[str], Array | None, Array | None, Array | None]:
    for tp in raw.topics.values():
        if tp.flavour == "json" and tp.schema_name == "rpdmp.JointState" and tp.data:
            keys = ("position", "velocity", "effort")
            try:
                fast = _fast_json(tp)
                if fast is not None:
                    stamps = [m.timestamp.sec * 1_000_000_000 + m.timestamp.nsec for m in fast]
                    names = list(fast[0].name)
                    cols = {
                        key: np.asarray([getattr(m, key) for m in fast], dtype=np.float64)
                        for key in keys
                    }
                else:
                    msgs = json.loads(b"[" + b",".join(tp.data) + b"]")
                    stamps = [
                        _stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"]) for m in msgs
                    ]
                    names = [str(n) for n in msgs[0].get("name", [])]
                    cols = {
                        key: np.asarray([m.get(key, []) for m in msgs], dtype=np.float64)
                        for key in keys
                    }
            except (ValueError, KeyError, TypeError) as exc:
                raise UnusableDemoError(f"{tp.channel.topic}: malformed rpdmp.JointState") from exc
        elif tp.flavour == "ros2" and tp.schema_name in _ROS_JOINT_STATES and tp.data:
            decode = _decoder(tp)
            try:
                msgs = [decode(d) for d in tp.data]
                stamps = [_stamp_ns(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs]
                names = [str(n) for n in msgs[0].name]
                cols = {
                    key: np.asarray([list(getattr(m, key)) for m in msgs], dtype=np.float64)
                    for key in ("position", "velocity", "effort")
                }
            except (McapError, AttributeError, ValueError, TypeError, struct.error) as exc:
                raise UnusableDemoError(f"{tp.channel.topic}: malformed JointState") from exc
        else:
            continue
        ns = _times(tp.channel.topic, stamps, tp.log_ns, "joint state")
        arrays = [a if a.ndim == 2 and a.shape[1] else None for a in cols.values()]
        return (ns - start_ns) / 1e9, names, arrays[0], arrays[1], arrays[2]
    return None, [], None, None, None


def read_demo(source: Source, topic: str | None = None) -> Demonstration:
    """Read a demonstration from an MCAP file (path, bytes or binary stream).

    ``topic`` picks the pose channel when the file holds several; otherwise ``/ee_pose`` is
    preferred, then PoseInFrame/PoseStamped channels over transforms, then the channel with the
    most messages. The choice is reported in ``demo.metadata["topic"]`` (with
    ``"flavour"``: json, protobuf or ros2, and ``"pose_topics"``: every candidate).

    Raises:
        NotMcapError: the bytes are not MCAP.
        CorruptMcapError: truncated or corrupt; the message says how much was readable.
        UnusableDemoError: no usable poses, NaN, non-unit quaternions (beyond
            ``QUATERNION_NORM_TOL``), timestamps going backwards, or fewer than
            ``MIN_POSE_SAMPLES`` samples.
    """
    stream, owned = _open_source(source)
    try:
        raw = _read_raw(stream)
    finally:
        if owned:
            stream.close()
    return demo_from_raw(raw, topic)


def demo_from_raw(raw: _RawFile, topic: str | None) -> Demonstration:
    tp = _choose_topic(raw, topic)
    name = tp.channel.topic
    stamps, pos, rot, frames = _extract(tp)
    if len(stamps) < MIN_POSE_SAMPLES:
        raise UnusableDemoError(
            f"too short: {name} holds {len(stamps)} pose samples, at least {MIN_POSE_SAMPLES} "
            "are needed to hold a cycle"
        )
    p = np.asarray(pos, dtype=np.float64)
    xyzw = np.asarray(rot, dtype=np.float64)
    log_ns = np.asarray(tp.log_ns, dtype=np.int64)
    kind = _POSE_SCHEMAS[tp.schema_name]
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
    ns = _times(name, stamps, log_ns, "pose")
    _check_finite(p, "position", name)
    _check_finite(xyzw, "orientation", name)
    q = _unit_quaternions(xyzw, name)
    start_ns = int(ns[0])
    k_t, k = _read_stiffness(raw, start_ns)
    j_t, j_names, j_pos, j_vel, j_eff = _read_joints(raw, start_ns)

    meta = dict(raw.metadata.get(METADATA_NAME, {}))
    flavour = tp.flavour or ""
    extra = {
        k: v for k, v in meta.items() if k not in ("name", "robot", "scene", "source", "frame_id")
    }
    extra.update(
        topic=name,
        flavour=flavour,
        pose_topics=",".join(sorted(_pose_topics(raw))),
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
        name=meta.get("name", "demo"),
        robot=meta.get("robot", ""),
        scene=meta.get("scene", ""),
        source=meta.get("source", _SOURCE_OF_FLAVOUR.get(flavour, flavour)),
        frame_id=frame,
        start_ns=start_ns,
        metadata=extra,
    )
