"""ROS bags written by ``rosbags``' own writers, with the message types real drivers publish.

A 3-link chain on ``/tf`` (``base_link -> link1 -> link2 -> hand``, one TFMessage per stamp, as
``robot_state_publisher`` sends it), a static ``world -> base_link`` on ``/tf_static``, a
``geometry_msgs/PoseStamped`` on ``/pose`` and ``sensor_msgs/JointState`` on ``/joint_states``.
:func:`chain_truth` multiplies the chain out with scipy, independently of the studio's code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

START_S = 1_700_000_000
STATIC = ("world", "base_link", np.array([0.1, -0.2, 0.05]), Rotation.from_euler("z", 0.3))
LINKS = (("base_link", "link1"), ("link1", "link2"), ("link2", "hand"))


def link_motion(t: NDArray[np.float64]) -> list[tuple[NDArray[np.float64], Rotation]]:
    """Translation and rotation of each dynamic link at times ``t`` (a periodic motion)."""
    w = 2 * np.pi / 1.25
    out = []
    for k in range(3):
        p = np.c_[
            0.3 + 0.05 * k + 0.02 * np.sin(w * t + k),
            0.01 * np.cos(w * t),
            0.1 * (k + 1) + 0.0 * t,
        ]
        r = Rotation.from_euler(
            "xyz", np.c_[0.2 * np.sin(w * t + k), 0.1 * k + 0 * t, 0.3 * np.cos(w * t)]
        )
        out.append((p, r))
    return out


def chain_truth(
    t: NDArray[np.float64], with_static: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Pose of ``hand`` in ``base_link`` (or ``world``): position and w, x, y, z."""
    n = len(t)
    p = np.zeros((n, 3))
    r = Rotation.identity(n)
    if with_static:
        p = np.tile(STATIC[2], (n, 1))
        r = STATIC[3] * Rotation.identity(n)
    for lp, lr in link_motion(t):
        p = p + r.apply(lp)
        r = r * lr
    xyzw = r.as_quat()
    return p, np.c_[xyzw[:, 3], xyzw[:, :3]]


def _store(ros1: bool) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # the ROS 1 store lacks it: its .msg text
        text = "geometry_msgs/TransformStamped[] transforms"
        ts.register(get_types_from_msg(text, "tf2_msgs/msg/TFMessage"))
    return ts


def _types(ts: Any) -> dict[str, Any]:
    return {
        "time": ts.types["builtin_interfaces/msg/Time"],
        "header": ts.types["std_msgs/msg/Header"],
        "tf": ts.types["tf2_msgs/msg/TFMessage"],
        "ts": ts.types["geometry_msgs/msg/TransformStamped"],
        "tr": ts.types["geometry_msgs/msg/Transform"],
        "v": ts.types["geometry_msgs/msg/Vector3"],
        "q": ts.types["geometry_msgs/msg/Quaternion"],
        "pose_st": ts.types["geometry_msgs/msg/PoseStamped"],
        "pose": ts.types["geometry_msgs/msg/Pose"],
        "point": ts.types["geometry_msgs/msg/Point"],
        "js": ts.types["sensor_msgs/msg/JointState"],
    }


def _header(T: dict[str, Any], ns: int, frame: str, ros1: bool) -> Any:
    stamp = T["time"](sec=ns // 10**9, nanosec=ns % 10**9)
    if ros1:
        return T["header"](seq=0, stamp=stamp, frame_id=frame)
    return T["header"](stamp=stamp, frame_id=frame)


def _tstamped(
    T: dict[str, Any], ns: int, parent: str, child: str, p: Any, r: Rotation, ros1: bool
) -> Any:
    x, y, z, w = r.as_quat()
    return T["ts"](
        header=_header(T, ns, parent, ros1),
        child_frame_id=child,
        transform=T["tr"](
            translation=T["v"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=T["q"](x=float(x), y=float(y), z=float(z), w=float(w)),
        ),
    )


def messages(
    duration_s: float = 4.0,
    rate_hz: float = 100.0,
    ros1: bool = False,
    pose: bool = True,
    joints: bool = True,
) -> tuple[list[tuple[str, str, int, Any]], NDArray[np.float64]]:
    """(topic, type, log time ns, message) in log-time order, and the sample times (s)."""
    ts = _store(ros1)
    T = _types(ts)
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    ns = START_S * 10**9 + np.round(t * 1e9).astype(np.int64)
    motion = link_motion(t)
    out: list[tuple[str, str, int, Any]] = []
    sp, sr = STATIC[2], STATIC[3]
    static = T["tf"](transforms=[_tstamped(T, int(ns[0]), STATIC[0], STATIC[1], sp, sr, ros1)])
    out.append(("/tf_static", "tf2_msgs/msg/TFMessage", int(ns[0]), static))
    hp, hq = chain_truth(t)
    for i, stamp in enumerate(ns.tolist()):
        tfs = [
            _tstamped(T, stamp, par, chi, motion[k][0][i], motion[k][1][i], ros1)
            for k, (par, chi) in enumerate(LINKS)
        ]
        out.append(("/tf", "tf2_msgs/msg/TFMessage", stamp, T["tf"](transforms=tfs)))
        if pose:
            q = hq[i]
            msg = T["pose_st"](
                header=_header(T, stamp, "base_link", ros1),
                pose=T["pose"](
                    position=T["point"](x=float(hp[i, 0]), y=float(hp[i, 1]), z=float(hp[i, 2])),
                    orientation=T["q"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
                ),
            )
            out.append(("/pose", "geometry_msgs/msg/PoseStamped", stamp, msg))
        if joints:
            js = T["js"](
                header=_header(T, stamp, "", ros1),
                name=[f"panda_joint{j}" for j in range(1, 8)],
                position=np.sin(t[i] + np.arange(7.0)),
                velocity=np.cos(t[i] + np.arange(7.0)),
                effort=np.zeros(7),
            )
            out.append(("/joint_states", "sensor_msgs/msg/JointState", stamp, js))
    return out, t


def write_ros2(path: Path, msgs: list[tuple[str, str, int, Any]], storage: str = "sqlite3") -> Path:
    """A ROS 2 bag folder; returns the folder (its storage file is inside)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _store(False)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conns: dict[str, Any] = {}
        for topic, typ, stamp, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], stamp, ts.serialize_cdr(msg, typ))
    return path


def write_ros1(path: Path, msgs: list[tuple[str, str, int, Any]], compression: str = "") -> Path:
    from rosbags.rosbag1 import Writer

    ts = _store(True)
    w = Writer(path)
    if compression:
        w.set_compression(Writer.CompressionFormat[compression.upper()])
    with w:
        conns: dict[str, Any] = {}
        for topic, typ, stamp, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], stamp, ts.serialize_ros1(msg, typ))
    return path


def storage_file(folder: Path) -> Path:
    return next(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))


def _u32(b: bytes, at: int) -> int:
    return int.from_bytes(b[at : at + 4], "little")


def _fields(header: bytes) -> dict[str, tuple[int, bytes]]:
    """name -> (offset of the value in ``header``, value) of a ROS 1 record header."""
    out, at = {}, 0
    while at < len(header):
        n = _u32(header, at)
        name, _, value = header[at + 4 : at + 4 + n].partition(b"=")
        out[name.decode()] = (at + 4 + len(name) + 1, value)
        at += 4 + n
    return out


def ros1_bag_bomb(bag: bytes, n_bytes: int, lz4frame: Any, declared: int | None = None) -> bytes:
    """``bag`` (one lz4 chunk) with its chunk replaced by ``n_bytes`` of zeros, lz4-compressed
    (a few MB), the chunk header declaring ``declared`` (default: the truth) bytes."""
    pos = len(b"#ROSBAG V2.0\n")
    hl = _u32(bag, pos)
    head = _fields(bag[pos + 4 : pos + 4 + hl])
    assert int.from_bytes(head["chunk_count"][1], "little") == 1
    index_at = pos + 4 + head["index_pos"][0]
    chunk = pos + 4 + hl + 4 + _u32(bag, pos + 4 + hl)
    chl = _u32(bag, chunk)
    old_end = chunk + 4 + chl + 4 + _u32(bag, chunk + 4 + chl)
    comp = lz4frame.LZ4FrameCompressor()
    zeros = bytes(16 << 20)
    parts, left = [comp.begin()], n_bytes
    while left:
        step = min(left, len(zeros))
        parts.append(comp.compress(zeros[:step]))
        left -= step
    parts.append(comp.flush())
    data = b"".join(parts)

    def field(name: str, value: bytes) -> bytes:
        text = name.encode() + b"=" + value
        return len(text).to_bytes(4, "little") + text

    header = (
        field("op", b"\x05")
        + field("compression", b"lz4")
        + field("size", (declared if declared is not None else n_bytes).to_bytes(4, "little"))
    )
    record = len(header).to_bytes(4, "little") + header + len(data).to_bytes(4, "little") + data
    delta = len(record) - (old_end - chunk)
    out = bytearray(bag[:chunk] + record + bag[old_end:])
    index_pos = int.from_bytes(bag[index_at : index_at + 8], "little")
    out[index_at : index_at + 8] = (index_pos + delta).to_bytes(8, "little")
    return bytes(out)
