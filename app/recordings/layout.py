"""The studio's MCAP layout: topics, schema names, the JSON Schemas Foxglove reads, limits.

- ``/ee_pose``: ``foxglove.PoseInFrame``, JSON messages with a JSON Schema;
- ``/stiffness``: ``rpdmp.Stiffness`` (``timestamp``, ``frame_id``, ``matrix``: 9 numbers,
  row-major, N/m), when the demonstration has a stiffness profile;
- ``/joint_states``: ``rpdmp.JointState`` (``timestamp``, ``name``, ``position``, ``velocity``,
  ``effort``, as sensor_msgs/JointState), when the simulator recorded one;
- a metadata record ``rpdmp.demo`` (name, robot, scene, source, frame_id and free keys).

Log and publish times are nanoseconds (``Demonstration.start_ns`` plus the sample time).
"""

from __future__ import annotations

from typing import Any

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

#: pose schemas -> what they carry (a stamped pose or a parent-to-child transform)
POSE_SCHEMAS = {
    "foxglove.PoseInFrame": "pose",
    "foxglove.FrameTransform": "transform",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/PoseStamped": "pose",
    "geometry_msgs/msg/TransformStamped": "transform",
    "geometry_msgs/TransformStamped": "transform",
}
ROS_JOINT_STATES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
#: the message of /tf and /tf_static: transforms between named frames
TF_SCHEMAS = ("tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage")
#: schemas whose messages are kept while reading (everything else is skipped unparsed)
WANTED_SCHEMAS = frozenset(
    {*POSE_SCHEMAS, "rpdmp.Stiffness", "rpdmp.JointState", *ROS_JOINT_STATES, *TF_SCHEMAS}
)
#: (channel message encoding, schema encoding) -> flavour
FLAVOURS = {
    ("json", "jsonschema"): "json",
    ("protobuf", "protobuf"): "protobuf",
    ("cdr", "ros2msg"): "ros2",
}
SOURCE_OF_FLAVOUR = {
    "json": "foxglove-json",
    "protobuf": "foxglove-protobuf",
    "ros2": "ros2",
    "ros1": "ros1",
}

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
