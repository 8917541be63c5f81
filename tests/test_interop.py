"""Files from real external writers (foxglove-sdk protobuf, mcap-ros2-support CDR) upload, fit."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import foxglove
import numpy as np
import pytest
from fastapi.testclient import TestClient
from foxglove import messages as fm
from foxglove.channels import FrameTransformChannel, PoseInFrameChannel
from mcap_ros2.writer import Writer as Ros2Writer

from app.demo import Demonstration
from app.mcap import read_demo, xyzw_from_wxyz
from tests.conftest import START_NS, periodic_demo

TIME = "builtin_interfaces/Time stamp\nstring frame_id\n"
POINT = "float64 x\nfloat64 y\nfloat64 z\n"
QUAT = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
SEP = "=" * 80 + "\n"
STAMP = "int32 sec\nuint32 nanosec\n"
HEADER = f"{SEP}MSG: std_msgs/Header\n{TIME}{SEP}MSG: builtin_interfaces/Time\n{STAMP}"
POSE_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + HEADER
    + f"{SEP}MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n"
    "geometry_msgs/Quaternion orientation\n"
    + f"{SEP}MSG: geometry_msgs/Point\n{POINT}{SEP}MSG: geometry_msgs/Quaternion\n{QUAT}"
)
TRANSFORM_STAMPED = (
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    + HEADER
    + f"{SEP}MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n"
    "geometry_msgs/Quaternion rotation\n"
    + f"{SEP}MSG: geometry_msgs/Vector3\n{POINT}{SEP}MSG: geometry_msgs/Quaternion\n{QUAT}"
)


def _stamp(ns: int) -> tuple[int, int]:
    return ns // 10**9, ns % 10**9


def write_foxglove(demo: Demonstration, path: Path, *, transform: bool) -> None:
    ns_all = (START_NS + np.round(demo.t * 1e9).astype(np.int64)).tolist()
    xyzw = xyzw_from_wxyz(demo.orientation).tolist()
    ctx = foxglove.Context()
    with foxglove.open_mcap(str(path), allow_overwrite=True, context=ctx):
        if transform:
            tf = FrameTransformChannel("/tf_ee", context=ctx)
        else:
            pose = PoseInFrameChannel("/hand_pose", context=ctx)
        for ns, p, q in zip(ns_all, demo.position.tolist(), xyzw, strict=True):
            sec, nsec = _stamp(ns)
            stamp = fm.Timestamp(sec=sec, nsec=nsec)
            v = fm.Vector3(x=p[0], y=p[1], z=p[2])
            r = fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])
            if transform:
                tf.log(
                    fm.FrameTransform(
                        timestamp=stamp,
                        parent_frame_id="base",
                        child_frame_id="ee",
                        translation=v,
                        rotation=r,
                    ),
                    log_time=ns,
                )
            else:
                pose.log(
                    fm.PoseInFrame(
                        timestamp=stamp, frame_id="base", pose=fm.Pose(position=v, orientation=r)
                    ),
                    log_time=ns,
                )


def write_ros2(demo: Demonstration, path: Path, *, transform: bool) -> None:
    ns_all = (START_NS + np.round(demo.t * 1e9).astype(np.int64)).tolist()
    xyzw = xyzw_from_wxyz(demo.orientation).tolist()
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        if transform:
            schema = writer.register_msgdef("geometry_msgs/msg/TransformStamped", TRANSFORM_STAMPED)
        else:
            schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        for ns, p, q in zip(ns_all, demo.position.tolist(), xyzw, strict=True):
            sec, nsec = _stamp(ns)
            header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "base_link"}
            point = {"x": p[0], "y": p[1], "z": p[2]}
            quat = {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}
            msg: dict[str, Any]
            if transform:
                msg = {
                    "header": header,
                    "child_frame_id": "tool0",
                    "transform": {"translation": point, "rotation": quat},
                }
                writer.write_message("/tf_tool", schema, msg, log_time=ns)
            else:
                msg = {"header": header, "pose": {"position": point, "orientation": quat}}
                writer.write_message("/ee_pose_ros", schema, msg, log_time=ns)
        writer.finish()


CASES = [
    ("foxglove-pose", write_foxglove, False, "/hand_pose", "protobuf", "foxglove-protobuf"),
    ("foxglove-tf", write_foxglove, True, "/tf_ee", "protobuf", "foxglove-protobuf"),
    ("ros2-pose", write_ros2, False, "/ee_pose_ros", "ros2", "ros2"),
    ("ros2-tf", write_ros2, True, "/tf_tool", "ros2", "ros2"),
]


@pytest.mark.parametrize(("case", "write", "transform", "topic", "flavour", "source"), CASES)
def test_external_file_reads_back_exactly(
    tmp_path: Path, case: str, write: Any, transform: bool, topic: str, flavour: str, source: str
) -> None:
    demo = periodic_demo(stiffness=False, n_cycles=3)
    path = tmp_path / f"{case}.mcap"
    write(demo, path, transform=transform)
    back = read_demo(path)
    assert back.metadata["topic"] == topic and back.metadata["flavour"] == flavour
    assert back.source == source
    np.testing.assert_allclose(back.position, demo.position, atol=1e-12)
    np.testing.assert_allclose(back.orientation, demo.orientation, atol=1e-12)
    np.testing.assert_allclose(back.t, demo.t, atol=1e-9)
    assert back.start_ns == START_NS


@pytest.mark.parametrize(("case", "write", "transform", "topic", "flavour", "source"), CASES)
def test_external_file_uploads_and_fits(
    client: TestClient,
    tmp_path: Path,
    case: str,
    write: Any,
    transform: bool,
    topic: str,
    flavour: str,
    source: str,
) -> None:
    demo = periodic_demo(stiffness=False, n_cycles=4, period=0.8)
    path = tmp_path / f"{case}.mcap"
    write(demo, path, transform=transform)
    r = client.post("/api/demos", files={"file": (path.name, path.read_bytes())})
    assert r.status_code == 201, r.text
    s = r.json()
    assert (s["topic"], s["flavour"], s["source"], s["name"]) == (topic, flavour, source, case)
    assert s["period_s"] == pytest.approx(0.8, rel=5e-3)
    r = client.post("/api/models", json={"demo_id": s["id"], "n_basis": 20})
    assert r.status_code == 201, r.text
    assert r.json()["period_s"] == pytest.approx(0.8, rel=2e-3)
    assert r.json()["metrics"]["errors"]["position"]["max"] < 2e-3


JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    "float64[] effort\n" + HEADER
)


def test_ros2_bag_with_joint_states(tmp_path: Path) -> None:
    demo = periodic_demo(stiffness=False, n_cycles=2)
    path = tmp_path / "bag.mcap"
    # poses plus sensor_msgs/JointState at every pose time, as `ros2 bag record` writes them
    joints = np.random.default_rng(3).normal(size=(demo.n_samples, 7))
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        pose = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        ns_all = (START_NS + np.round(demo.t * 1e9).astype(np.int64)).tolist()
        xyzw = xyzw_from_wxyz(demo.orientation).tolist()
        names = [f"panda_joint{i}" for i in range(1, 8)]
        for k, (ns, p, q) in enumerate(zip(ns_all, demo.position.tolist(), xyzw, strict=True)):
            sec, nsec = _stamp(ns)
            header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "base_link"}
            writer.write_message(
                "/ee",
                pose,
                {
                    "header": header,
                    "pose": {
                        "position": dict(zip("xyz", p, strict=True)),
                        "orientation": dict(zip("xyzw", q, strict=True)),
                    },
                },
                log_time=ns,
            )
            writer.write_message(
                "/joint_states",
                js,
                {
                    "header": header,
                    "name": names,
                    "position": joints[k].tolist(),
                    "velocity": [],
                    "effort": [],
                },
                log_time=ns,
            )
        writer.finish()
    back = read_demo(path)
    assert back.channels == ["position", "orientation", "joint_states"]
    assert back.joint_names == names and back.joint_velocities is None
    assert back.joint_positions is not None
    np.testing.assert_array_equal(back.joint_positions, joints)
    assert back.joint_t is not None
    np.testing.assert_allclose(back.joint_t, back.t, atol=1e-9)
