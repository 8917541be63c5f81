"""Decoders: a batch of raw messages of one channel -> stamps and arrays, per flavour.

- ``json``/``jsonschema``: ``foxglove.PoseInFrame`` or ``foxglove.FrameTransform`` (the studio),
  ``rpdmp.Stiffness``, ``rpdmp.JointState``; typed with :mod:`app.recordings.messages`, else
  the standard library (which names the malformed field), with a nesting limit;
- ``protobuf``/``protobuf``: the same Foxglove schemas as foxglove-sdk writes them;
- ``ros2`` (CDR) and ``ros1``: ``geometry_msgs/PoseStamped``, ``TransformStamped``,
  ``tf2_msgs/TFMessage`` and ``sensor_msgs/JointState``, through :mod:`app.recordings.cdr`.

Batches hold at most about a chunk of messages; JSON is decoded in slices of
:data:`JSON_SLICE_BYTES` so that the message objects of one slice are all that is alive at once.
"""

from __future__ import annotations

import json
import re
import struct
from bisect import bisect_left
from collections.abc import Callable, Iterator
from itertools import accumulate, chain
from operator import attrgetter
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from numpy.typing import NDArray

from app.recordings import cdr, messages
from app.recordings.cdr import PoseRows
from app.recordings.errors import UnusableDemoError

#: deepest nesting of objects and arrays accepted in a JSON message (the studio's are 4 deep)
JSON_MAX_DEPTH = 32
#: message bytes decoded at once (the typed objects of one slice are ~5x its size)
JSON_SLICE_BYTES = 1 << 20
#: largest JSON message of a pose, stiffness or joint channel (the studio's are ~200 bytes)
JSON_MAX_MESSAGE_BYTES = 1 << 20
_INT64_MAX = 2**63 - 1
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_TIMESTAMP, _SEC, _NSEC = attrgetter("timestamp"), attrgetter("sec"), attrgetter("nsec")
_POSE, _POSITION, _ORIENTATION = (
    attrgetter("pose"),
    attrgetter("position"),
    attrgetter("orientation"),
)
_TRANSLATION, _ROTATION = attrgetter("translation"), attrgetter("rotation")
_FRAME, _PARENT, _CHILD = (
    attrgetter("frame_id"),
    attrgetter("parent_frame_id"),
    attrgetter("child_frame_id"),
)
_X, _Y, _Z, _W = attrgetter("x"), attrgetter("y"), attrgetter("z"), attrgetter("w")
_MATRIX = attrgetter("matrix")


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
    step = (codes == ord("{")).view(np.int8) + (codes == ord("[")).view(np.int8)
    step -= (codes == ord("}")).view(np.int8) + (codes == ord("]")).view(np.int8)
    return int(np.cumsum(step, dtype=np.int32).max(initial=0))


def _slices(datas: list[bytes]) -> Iterator[list[bytes]]:
    ends = list(accumulate(map(len, datas)))
    start = 0
    while start < len(datas):
        base = ends[start - 1] if start else 0
        stop = max(start + 1, bisect_left(ends, base + JSON_SLICE_BYTES))
        yield datas[start:stop]
        start = stop


def load_json(topic: str, schema: str, datas: list[bytes]) -> list[Any]:
    """Messages with the standard library, refusing deep nesting and huge messages first."""
    big = max(map(len, datas), default=0)
    if big > JSON_MAX_MESSAGE_BYTES:
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message holds {big} bytes (at most "
            f"{JSON_MAX_MESSAGE_BYTES}; the studio's hold about 200)"
        )
    data = b"[" + b",".join(datas) + b"]"
    depth = json_depth(data) - 1
    if depth > JSON_MAX_DEPTH:
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message nests {depth} levels deep (at most "
            f"{JSON_MAX_DEPTH})"
        )
    try:
        msgs: list[Any] = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message is not valid JSON ({exc})"
        ) from exc
    return msgs


def _rows(stamps: NDArray[np.int64], values: Any, parent: list[str], child: list[str]) -> PoseRows:
    n = len(stamps)
    vals = np.asarray(values, dtype=np.float64).reshape(n, 7)
    return PoseRows.from_lists(np.asarray(stamps, dtype=np.int64), vals, parent, child)


def _json_pose_slice(topic: str, schema: str, kind: str, datas: list[bytes]) -> PoseRows:
    fast = messages.decode_many(schema, datas)
    if fast is not None:
        n = len(fast)
        ts = list(map(_TIMESTAMP, fast))
        stamps = np.fromiter(map(_SEC, ts), np.int64, n) * 1_000_000_000
        stamps += np.fromiter(map(_NSEC, ts), np.int64, n)
        if kind == "pose":
            poses = list(map(_POSE, fast))
            vs = list(map(_POSITION, poses))
            rs = list(map(_ORIENTATION, poses))
            parent = list(map(_FRAME, fast))
            child = [""] * n
        else:
            vs = list(map(_TRANSLATION, fast))
            rs = list(map(_ROTATION, fast))
            parent = list(map(_PARENT, fast))
            child = list(map(_CHILD, fast))
        # one flat array per component: no per-message objects to allocate and collect
        vals = np.empty((n, 7))
        for c, (items, get) in enumerate(
            (
                (vs, _X),
                (vs, _Y),
                (vs, _Z),
                (rs, _X),
                (rs, _Y),
                (rs, _Z),
                (rs, _W),
            )
        ):
            vals[:, c] = np.fromiter(map(get, items), np.float64, n)
        return _rows(stamps, vals, parent, child)
    msgs = load_json(topic, schema, datas)
    try:
        st = np.asarray(
            [stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], topic) for m in msgs],
            dtype=np.int64,
        )
        if kind == "pose":
            rows = [
                [float(m["pose"]["position"][k]) for k in "xyz"]
                + [float(m["pose"]["orientation"][k]) for k in "xyzw"]
                for m in msgs
            ]
            parent = [str(m.get("frame_id", "")) for m in msgs]
            child = [""] * len(msgs)
        else:
            rows = [
                [float(m["translation"][k]) for k in "xyz"]
                + [float(m["rotation"][k]) for k in "xyzw"]
                for m in msgs
            ]
            parent = [str(m.get("parent_frame_id", "")) for m in msgs]
            child = [str(m.get("child_frame_id", "")) for m in msgs]
    except UnusableDemoError:
        raise
    except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message is malformed ({exc!r})"
        ) from exc
    return _rows(st, rows, parent, child)


def json_poses(topic: str, schema: str, kind: str, datas: list[bytes]) -> PoseRows:
    return concat_rows([_json_pose_slice(topic, schema, kind, s) for s in _slices(datas)])


def concat_rows(parts: list[PoseRows]) -> PoseRows:
    return cdr.concat(parts, renumber=True)


def protobuf_decoder(topic: str, schema: Any, encoding: str) -> Callable[[bytes], Any]:
    try:
        from mcap_protobuf.decoder import DecoderFactory

        fn = DecoderFactory().decoder_for(encoding, schema)
    except Exception as exc:  # schema parsers raise assorted types on bad schema text
        raise UnusableDemoError(
            f"topic {topic}: schema {schema.name} cannot be parsed ({exc})"
        ) from exc
    if fn is None:  # pragma: no cover - flavour detection matches the factory's own tests
        raise UnusableDemoError(f"topic {topic}: no decoder for {schema.name}")
    return fn


def protobuf_poses(
    topic: str, schema: str, kind: str, decode: Callable[[bytes], Any], datas: list[bytes]
) -> PoseRows:
    """foxglove-sdk protobuf messages: attribute access on the decoded objects."""
    stamps: list[int] = []
    vals: list[list[float]] = []
    parent: list[str] = []
    child: list[str] = []
    try:
        for data in datas:
            m = decode(data)
            stamps.append(stamp_ns(m.timestamp.seconds, m.timestamp.nanos, topic))
            if kind == "pose":
                v, r = m.pose.position, m.pose.orientation
                parent.append(m.frame_id)
                child.append("")
            else:
                v, r = m.translation, m.rotation
                parent.append(m.parent_frame_id)
                child.append(m.child_frame_id)
            vals.append([v.x, v.y, v.z, r.x, r.y, r.z, r.w])
    except UnusableDemoError:
        raise
    except (McapError, AttributeError, ValueError, TypeError, struct.error, RecursionError) as exc:
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message cannot be decoded ({exc!r})"
        ) from exc
    except Exception as exc:  # protobuf's DecodeError derives from Exception
        if "protobuf" not in type(exc).__module__:
            raise
        raise UnusableDemoError(
            f"topic {topic}: a {schema} message cannot be decoded ({exc!r})"
        ) from exc
    return _rows(np.asarray(stamps, dtype=np.int64), vals, parent, child)


def json_stiffness(topic: str, schema: str, datas: list[bytes]) -> tuple[NDArray[np.int64], Any]:
    """``rpdmp.Stiffness`` (JSON): stamps and (S, 9) rows."""
    st_parts: list[NDArray[np.int64]] = []
    k_parts: list[NDArray[np.float64]] = []
    for part in _slices(datas):
        try:
            fast = messages.decode_many(schema, part)
            if fast is not None:
                n = len(fast)
                ts = list(map(_TIMESTAMP, fast))
                st = np.fromiter(map(_SEC, ts), np.int64, n) * 1_000_000_000
                st += np.fromiter(map(_NSEC, ts), np.int64, n)
                # typed as exactly 9 numbers (messages.Matrix3): another count is not "fast"
                entries = map(messages.MATRIX_ENTRIES, map(_MATRIX, fast))
                k = np.fromiter(chain.from_iterable(entries), np.float64, 9 * n).reshape(n, 9)
                st_parts.append(st)
                k_parts.append(k)
                continue
            msgs = load_json(topic, schema, part)
            stamps = [stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], topic) for m in msgs]
            rows = [m["matrix"] for m in msgs]
            k = np.asarray(rows, dtype=np.float64)
        except UnusableDemoError:
            raise
        except (ValueError, KeyError, TypeError, OverflowError) as exc:
            raise UnusableDemoError(f"{topic}: malformed rpdmp.Stiffness") from exc
        if k.shape != (len(rows), 9):
            raise UnusableDemoError(f"{topic}: rpdmp.Stiffness matrix must hold 9 numbers")
        st_parts.append(np.asarray(stamps, dtype=np.int64))
        k_parts.append(k)
    return np.concatenate(st_parts), np.concatenate(k_parts)


def json_joints(
    topic: str, schema: str, datas: list[bytes]
) -> tuple[NDArray[np.int64], list[str], list[NDArray[np.float64] | None]]:
    """``rpdmp.JointState`` JSON: stamps, names, position/velocity/effort columns."""
    keys = ("position", "velocity", "effort")
    stamps: list[int] = []
    cols: dict[str, list[Any]] = {k: [] for k in keys}
    names: list[str] = []
    for part in _slices(datas):
        try:
            fast = messages.decode_many(schema, part)
            if fast is not None:
                stamps += [messages.stamp_ns(m.timestamp) for m in fast]
                names = names or list(fast[0].name)
                for key in keys:
                    cols[key] += [getattr(m, key) for m in fast]
            else:
                msgs = load_json(topic, schema, part)
                stamps += [
                    stamp_ns(m["timestamp"]["sec"], m["timestamp"]["nsec"], topic) for m in msgs
                ]
                names = names or [str(n) for n in msgs[0].get("name", [])]
                for key in keys:
                    cols[key] += [m.get(key, []) for m in msgs]
        except UnusableDemoError:
            raise
        except (ValueError, KeyError, TypeError, AttributeError, OverflowError) as exc:
            raise UnusableDemoError(f"{topic}: malformed rpdmp.JointState") from exc
    out: list[NDArray[np.float64] | None] = []
    for key in keys:
        try:
            a = np.asarray(cols[key], dtype=np.float64)
        except ValueError as exc:
            raise UnusableDemoError(f"{topic}: malformed rpdmp.JointState ({key})") from exc
        out.append(a if a.ndim == 2 and a.shape[1] else None)
    return np.asarray(stamps, dtype=np.int64), names, out


def ros_poses(topic: str, type_name: str, datas: list[bytes], ros1: bool) -> PoseRows:
    return cdr.decode_poses(cdr.canonical(type_name), datas, ros1, topic)
