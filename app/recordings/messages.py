"""The JSON messages of the studio layout, defined once and used to both encode and decode.

Typed decoding with msgspec is about 4x faster than ``json.loads`` into dicts. A channel that
does not fit these shapes (a missing field, NaN, a string for a number) is decoded again with
the standard library, which then names the problem. The structs hold numbers, strings and other
such structs only, never a reference cycle, so they stay out of the garbage collector
(``gc=False``): tens of thousands of them per file otherwise trigger collections that cost more
than the decoding itself.

Stamps are bounded so that ``sec * 1e9 + nsec`` fits a signed 64-bit nanosecond count.
"""

from __future__ import annotations

from operator import attrgetter
from typing import Annotated, Any

import msgspec

#: largest ``sec`` whose nanosecond count fits int64 (year 2262)
MAX_STAMP_SEC = (2**63 - 1) // 1_000_000_000 - 1

Sec = Annotated[int, msgspec.Meta(ge=0, le=MAX_STAMP_SEC)]
Nsec = Annotated[int, msgspec.Meta(ge=0, le=999_999_999)]


class Time(msgspec.Struct, gc=False):
    sec: Sec
    nsec: Nsec


class Vector3(msgspec.Struct, gc=False):
    x: float
    y: float
    z: float


class Quaternion(msgspec.Struct, gc=False):
    x: float
    y: float
    z: float
    w: float


class Pose(msgspec.Struct, gc=False):
    position: Vector3
    orientation: Quaternion


class PoseInFrame(msgspec.Struct, gc=False, kw_only=True):
    """``foxglove.PoseInFrame``."""

    timestamp: Time
    frame_id: str = ""
    pose: Pose


class FrameTransform(msgspec.Struct, gc=False, kw_only=True):
    """``foxglove.FrameTransform``."""

    timestamp: Time
    parent_frame_id: str = ""
    child_frame_id: str = ""
    translation: Vector3
    rotation: Quaternion


class Stiffness(msgspec.Struct, gc=False, kw_only=True):
    """``rpdmp.Stiffness``: 3x3 translational stiffness, row-major, N/m."""

    timestamp: Time
    frame_id: str = ""
    matrix: list[float]


class JointState(msgspec.Struct, gc=False, kw_only=True):
    """``rpdmp.JointState`` (as sensor_msgs/JointState)."""

    timestamp: Time
    name: list[str] = msgspec.field(default_factory=list)
    position: list[float]
    velocity: list[float] = msgspec.field(default_factory=list)
    effort: list[float] = msgspec.field(default_factory=list)


class Matrix3(msgspec.Struct, array_like=True, gc=False, forbid_unknown_fields=True):
    """A 3x3 matrix as the JSON array of its 9 entries, row-major: exactly 9 numbers (read as
    one struct, not a list of 9 floats)."""

    m00: float
    m01: float
    m02: float
    m10: float
    m11: float
    m12: float
    m20: float
    m21: float
    m22: float


class StiffnessRead(msgspec.Struct, gc=False, kw_only=True):
    """``rpdmp.Stiffness`` as it is read: the same JSON as :class:`Stiffness`."""

    timestamp: Time
    frame_id: str = ""
    matrix: Matrix3


#: the entries of a :class:`Matrix3`, row-major
MATRIX_ENTRIES = attrgetter(*Matrix3.__struct_fields__)

#: schema name -> message type
MESSAGE_TYPES: dict[str, type[msgspec.Struct]] = {
    "foxglove.PoseInFrame": PoseInFrame,
    "foxglove.FrameTransform": FrameTransform,
    "rpdmp.Stiffness": Stiffness,
    "rpdmp.JointState": JointState,
}
#: schema name -> the type its messages are decoded as, where reading wants another shape
READ_TYPES: dict[str, type[msgspec.Struct]] = {**MESSAGE_TYPES, "rpdmp.Stiffness": StiffnessRead}

_DECODERS: dict[str, msgspec.json.Decoder[Any]] = {
    name: msgspec.json.Decoder(list[kind])  # type: ignore[valid-type]
    for name, kind in READ_TYPES.items()
}
_ENCODER = msgspec.json.Encoder()


def encode(message: msgspec.Struct) -> bytes:
    """One message as compact JSON."""
    return _ENCODER.encode(message)


def decode_many(schema_name: str, datas: list[bytes]) -> list[Any] | None:
    """The messages of one channel as typed structs, or None when they do not fit the type
    (then the caller decodes with the standard library, which names the problem)."""
    decoder = _DECODERS.get(schema_name)
    if decoder is None:
        return None
    try:
        msgs: list[Any] = decoder.decode(_array(datas))
    except (msgspec.DecodeError, msgspec.ValidationError, RecursionError):
        return None
    return msgs


def _array(datas: list[bytes]) -> bytes:
    """``[d0,d1,...]`` in one copy of the messages (not a join and then a concatenation)."""
    if not datas:
        return b"[]"
    if len(datas) == 1:
        return b"[" + datas[0] + b"]"
    return b",".join([b"[" + datas[0], *datas[1:-1], datas[-1] + b"]"])


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nsec
