"""Recordings: demonstrations as MCAP (the studio's own layout, written and read) and the foreign
layouts and formats the studio reads.

- :mod:`app.recordings.layout`: topics, schema names and the JSON Schemas of the written layout;
- :mod:`app.recordings.messages`: the JSON message types, used both to encode and to decode;
- :mod:`app.recordings.writer`: :func:`write_demo`;
- :mod:`app.recordings.reader`: a bounded record reader (:class:`ReadLimits`);
- :mod:`app.recordings.decoders`: JSON, protobuf (foxglove-sdk) and CDR (ROS 2) channels to arrays;
- :mod:`app.recordings.cdr`: ROS 1 and ROS 2 (CDR) messages to arrays, vectorised per layout;
- :mod:`app.recordings.series`: the decoded channels every container reader feeds;
- :mod:`app.recordings.tf`: the pose of one frame in another from ``/tf`` and ``/tf_static``;
- :mod:`app.recordings.bags`: ROS 1 ``.bag`` and ROS 2 ``.db3`` bags;
- :mod:`app.recordings.tables`: CSV columns and C3D marker clusters;
- :mod:`app.recordings.demonstration`: a checked :class:`~app.demo.Demonstration`;
- :mod:`app.recordings.formats`: :func:`read_demo` and :func:`inspect` for every format.

Quaternions are x, y, z, w in every file and w, x, y, z in :class:`~app.demo.Demonstration`;
:func:`wxyz_from_xyzw` and :func:`xyzw_from_wxyz` reorder them at the file boundary.
"""

from app.quaternions import wxyz_from_xyzw, xyzw_from_wxyz
from app.recordings.errors import (
    CorruptMcapError,
    CorruptRecordingError,
    DecodeLimitError,
    DemoFormatError,
    NotMcapError,
    UnknownFormatError,
    UnusableDemoError,
)
from app.recordings.formats import FORMATS, ImportOptions, as_stored, inspect, read_demo
from app.recordings.layout import (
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
from app.recordings.reader import ReadLimits
from app.recordings.writer import write_demo

__all__ = [
    "CHUNK_SIZE",
    "FORMATS",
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
    "CorruptRecordingError",
    "DecodeLimitError",
    "DemoFormatError",
    "ImportOptions",
    "NotMcapError",
    "ReadLimits",
    "UnknownFormatError",
    "UnusableDemoError",
    "as_stored",
    "inspect",
    "read_demo",
    "write_demo",
    "wxyz_from_xyzw",
    "xyzw_from_wxyz",
]
