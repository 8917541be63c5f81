"""Demonstrations as MCAP: the studio's own layout (write and read) and foreign layouts (read).

- :mod:`app.mcap.layout`: topics, schema names and the JSON Schemas of the written layout;
- :mod:`app.mcap.messages`: the JSON message types, used both to encode and to decode;
- :mod:`app.mcap.writer`: :func:`write_demo`;
- :mod:`app.mcap.reader`: a bounded record reader (:class:`ReadLimits`);
- :mod:`app.mcap.decoders`: JSON, protobuf (foxglove-sdk) and CDR (ROS 2) channels to arrays;
- :mod:`app.mcap.demonstration`: :func:`read_demo`, a checked :class:`~app.demo.Demonstration`.

Quaternions are x, y, z, w in every file and w, x, y, z in :class:`~app.demo.Demonstration`;
:func:`wxyz_from_xyzw` and :func:`xyzw_from_wxyz` reorder them at the file boundary.
"""

from app.mcap.demonstration import demo_from_raw, read_demo
from app.mcap.errors import (
    CorruptMcapError,
    DecodeLimitError,
    DemoFormatError,
    NotMcapError,
    UnusableDemoError,
)
from app.mcap.layout import (
    CHUNK_SIZE,
    JOINT_STATE_SCHEMA,
    JOINT_STATES_TOPIC,
    MCAP_MAGIC,
    METADATA_NAME,
    MIN_POSE_SAMPLES,
    POSE_IN_FRAME_SCHEMA,
    POSE_TOPIC,
    QUATERNION_NORM_TOL,
    STIFFNESS_SCHEMA,
    STIFFNESS_TOPIC,
)
from app.mcap.reader import ReadLimits
from app.mcap.writer import write_demo
from app.quaternions import wxyz_from_xyzw, xyzw_from_wxyz

__all__ = [
    "CHUNK_SIZE",
    "JOINT_STATES_TOPIC",
    "JOINT_STATE_SCHEMA",
    "MCAP_MAGIC",
    "METADATA_NAME",
    "MIN_POSE_SAMPLES",
    "POSE_IN_FRAME_SCHEMA",
    "POSE_TOPIC",
    "QUATERNION_NORM_TOL",
    "STIFFNESS_SCHEMA",
    "STIFFNESS_TOPIC",
    "CorruptMcapError",
    "DecodeLimitError",
    "DemoFormatError",
    "NotMcapError",
    "ReadLimits",
    "UnusableDemoError",
    "demo_from_raw",
    "read_demo",
    "write_demo",
    "wxyz_from_xyzw",
    "xyzw_from_wxyz",
]
