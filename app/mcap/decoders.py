"""Decoders: the raw messages of one channel -> stamps and arrays, for the three flavours.

- ``json``/``jsonschema``: ``foxglove.PoseInFrame`` or ``foxglove.FrameTransform`` (the studio),
  ``rpdmp.Stiffness``, ``rpdmp.JointState``; typed with :mod:`app.mcap.messages`, else the
  standard library (which names the malformed field), with a nesting limit;
- ``protobuf``/``protobuf``: the same Foxglove schemas as foxglove-sdk writes them;
- ``cdr``/``ros2msg``: ``geometry_msgs/msg/PoseStamped`` or ``TransformStamped`` (ROS 2 bags),
  and ``sensor_msgs/msg/JointState``.
"""

from __future__ import annotations

import json
import re
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
from mcap.exceptions import McapError

from app.mcap import messages
from app.mcap.errors import UnusableDemoError
from app.mcap.layout import POSE_SCHEMAS
from app.mcap.reader import Topic

#: deepest nesting of objects and arrays accepted in a JSON message (the studio's are 4 deep)
JSON_MAX_DEPTH = 32
_INT64_MAX = 2**63 - 1
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')

#: stamps (ns), positions (n, 3), xyzw (n, 4), frame names
Extracted = tuple[list[int], Any, Any, list[str]]


def stamp_ns(sec: Any, nsec: Any, topic: str) -> int:
    """``sec`` and ``nsec`` as nanoseconds; a stamp beyond int64 nanoseconds is refused."""
    ns = int(sec) * 1_000_000_000 + int(nsec)
    if abs(ns) > _INT64_MAX:
        raise UnusableDemoError(
            f"topic {topic}: a timestamp ({sec} s) lies beyond the year 2262 (64-bit nanoseconds)"
        )
    return ns


def json_depth(data: bytes) -> int:
    """How deeply objects and arrays nest in ``data`` (strings ignored), without parsing."""
    body = _STRING.sub(b'""', data)
    codes = np.frombuffer(body, dtype=np.uint8)
    step = np.zeros(len(codes), dtype=np.int32)
    step[(codes == ord("{")) | (codes == ord("["))] = 1
    step[(codes == ord("}")) | (codes == ord("]"))] = -1
    return int(np.cumsum(step).max(initial=0))


def load_json(tp: Topic) -> list[Any]:
    """The channel's messages with the standard library, refusing deep nesting first."""
    data = b"[" + b",".join(tp.data) + b"]"
    depth = json_depth(data) - 1
    if depth > JSON_MAX_DEPTH:
        raise UnusableDemoError(
            f"topic {tp.topic}: a {tp.schema_name} message nests {depth} levels deep "
            f"(at most {JSON_MAX_DEPTH})"
        )
    try:
        msgs: list[Any] = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise UnusableDemoError(
            f"topic {tp.topic}: a {tp.schema_name} message is not valid JSON ({exc})"
        ) from exc
    return msgs


def _malformed(tp: Topic, exc: Exception) -> UnusableDemoError:
    return UnusableDemoError(f"topic {tp.topic}: a {tp.schema_name} message is malformed ({exc!r})")


def extract_json(tp: Topic, kind: str) -> Extracted:
    fast = messages.decode_many(tp.schema_name, tp.data)
    if fast is not None:
        stamps = [messages.stamp_ns(m.timestamp) for m in fast]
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
    msgs = load_json(tp)
    topic = tp.topic
    try:
        stamps = [stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], topic) for m in msgs]
        if kind == "pose":
            pos = [[float(m["pose"]["position"][k]) for k in "xyz"] for m in msgs]
            rot = [[float(m["pose"]["orientation"][k]) for k in "xyzw"] for m in msgs]
            frames = [str(m.get("frame_id", "")) for m in msgs]
        else:
            pos = [[float(m["translation"][k]) for k in "xyz"] for m in msgs]
            rot = [[float(m["rotation"][k]) for k in "xyzw"] for m in msgs]
            frames = [str(m.get("child_frame_id", "")) for m in msgs]
    except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
        if isinstance(exc, UnusableDemoError):
            raise
        raise _malformed(tp, exc) from exc
    return stamps, pos, rot, frames


def extract_objects(
    tp: Topic, kind: str, decode: Callable[[bytes], Any], sec: str, nsec: str
) -> Extracted:
    """Protobuf and ROS 2 messages: attribute access on the decoded objects."""
    stamps: list[int] = []
    pos: list[list[float]] = []
    rot: list[list[float]] = []
    frames: list[str] = []
    ros = sec == "sec"
    topic = tp.topic
    try:
        for data in tp.data:
            m = decode(data)
            stamp = m.header.stamp if ros else m.timestamp
            stamps.append(stamp_ns(getattr(stamp, sec), getattr(stamp, nsec), topic))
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
    except UnusableDemoError:
        raise
    except (
        McapError,
        AttributeError,
        ValueError,
        TypeError,
        struct.error,
        IndexError,
        RecursionError,
        OverflowError,
    ) as exc:
        raise UnusableDemoError(
            f"topic {topic}: a {tp.schema_name} message cannot be decoded ({exc!r})"
        ) from exc
    except Exception as exc:  # protobuf's DecodeError derives from Exception
        if "protobuf" not in type(exc).__module__:
            raise
        raise UnusableDemoError(
            f"topic {topic}: a {tp.schema_name} message cannot be decoded ({exc!r})"
        ) from exc
    return stamps, pos, rot, frames


def decoder(tp: Topic) -> Callable[[bytes], Any]:
    try:
        if tp.flavour == "protobuf":
            from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders

            fn = ProtobufDecoders().decoder_for(tp.channel.message_encoding, tp.schema)
        else:
            from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

            fn = Ros2Decoders().decoder_for(tp.channel.message_encoding, tp.schema)
    except Exception as exc:  # schema parsers raise assorted types on bad schema text
        raise UnusableDemoError(
            f"topic {tp.topic}: schema {tp.schema_name} cannot be parsed ({exc})"
        ) from exc
    if fn is None:  # pragma: no cover - flavour detection matches the factories' own tests
        raise UnusableDemoError(f"topic {tp.topic}: no decoder for {tp.schema_name}")
    return fn


def extract_poses(tp: Topic) -> Extracted:
    kind = POSE_SCHEMAS[tp.schema_name]
    if tp.flavour == "json":
        return extract_json(tp, kind)
    if tp.flavour == "protobuf":
        return extract_objects(tp, kind, decoder(tp), "seconds", "nanos")
    return extract_objects(tp, kind, decoder(tp), "sec", "nanosec")


def extract_stiffness(tp: Topic) -> tuple[list[int], Any]:
    """``rpdmp.Stiffness`` (JSON): stamps and (S, 9) rows."""
    try:
        fast = messages.decode_many(tp.schema_name, tp.data)
        if fast is not None:
            stamps = [messages.stamp_ns(m.timestamp) for m in fast]
            rows = [m.matrix for m in fast]
        else:
            msgs = load_json(tp)
            stamps = [
                stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], tp.topic) for m in msgs
            ]
            rows = [m["matrix"] for m in msgs]
        k = np.asarray(rows, dtype=np.float64)
    except UnusableDemoError:
        raise
    except (ValueError, KeyError, TypeError, OverflowError) as exc:
        raise UnusableDemoError(f"{tp.topic}: malformed rpdmp.Stiffness") from exc
    if k.shape != (len(rows), 9):
        raise UnusableDemoError(f"{tp.topic}: rpdmp.Stiffness matrix must hold 9 numbers")
    return stamps, k


def extract_joints(tp: Topic) -> tuple[list[int], list[str], dict[str, Any]]:
    """Joint states (``rpdmp.JointState`` JSON or ROS 2 JointState): stamps, names, columns."""
    keys = ("position", "velocity", "effort")
    if tp.flavour == "json":
        try:
            fast = messages.decode_many(tp.schema_name, tp.data)
            if fast is not None:
                stamps = [messages.stamp_ns(m.timestamp) for m in fast]
                names = list(fast[0].name)
                cols = {
                    key: np.asarray([getattr(m, key) for m in fast], dtype=np.float64)
                    for key in keys
                }
            else:
                msgs = load_json(tp)
                stamps = [
                    stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], tp.topic) for m in msgs
                ]
                names = [str(n) for n in msgs[0].get("name", [])]
                cols = {
                    key: np.asarray([m.get(key, []) for m in msgs], dtype=np.float64)
                    for key in keys
                }
        except UnusableDemoError:
            raise
        except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
            raise UnusableDemoError(f"{tp.topic}: malformed rpdmp.JointState") from exc
        return stamps, names, cols
    decode = decoder(tp)
    try:
        msgs = [decode(d) for d in tp.data]
        stamps = [stamp_ns(m.header.stamp.sec, m.header.stamp.nanosec, tp.topic) for m in msgs]
        names = [str(n) for n in msgs[0].name]
        cols = {
            key: np.asarray([list(getattr(m, key)) for m in msgs], dtype=np.float64) for key in keys
        }
    except UnusableDemoError:
        raise
    except (McapError, AttributeError, ValueError, TypeError, struct.error) as exc:
        raise UnusableDemoError(f"{tp.topic}: malformed JointState") from exc
    return stamps, names, cols
