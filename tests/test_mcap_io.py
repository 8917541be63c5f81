"""MCAP codecs: the studio layout round-trips and every unusable file is refused with a reason."""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from app.demo import Demonstration
from app.recordings import (
    MIN_POSE_SAMPLES,
    CorruptMcapError,
    NotMcapError,
    UnusableDemoError,
    read_demo,
    write_demo,
    wxyz_from_xyzw,
    xyzw_from_wxyz,
)
from tests.conftest import START_NS, mcap_bytes, periodic_demo


def pose_file(
    poses: list[tuple[int, list[float], list[float]]],
    topic: str = "/ee_pose",
    extra_topics: dict[str, list[tuple[int, list[float], list[float]]]] | None = None,
) -> bytes:
    """A JSON PoseInFrame file written with the bare mcap writer (no studio validation)."""
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
    for name, msgs in {topic: poses, **(extra_topics or {})}.items():
        cid = w.register_channel(name, "json", sid)
        for ns, p, q in msgs:
            msg = {
                "timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
                "frame_id": "world",
                "pose": {
                    "position": dict(zip("xyz", p, strict=True)),
                    "orientation": dict(zip("xyzw", q, strict=True)),
                },
            }
            w.add_message(cid, log_time=ns, data=json.dumps(msg).encode(), publish_time=ns)
    w.finish()
    return buf.getvalue()


def good_poses(n: int = 40) -> list[tuple[int, list[float], list[float]]]:
    return [(START_NS + i * 5_000_000, [0.1 * i, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]) for i in range(n)]


def test_quaternion_order_conversions_are_inverse_and_move_w() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(10, 4))
    np.testing.assert_array_equal(wxyz_from_xyzw([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(xyzw_from_wxyz([1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(wxyz_from_xyzw(xyzw_from_wxyz(q)), q)
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\)"):
        wxyz_from_xyzw(np.zeros(3))


def test_studio_layout_round_trips_every_channel() -> None:
    demo = periodic_demo()
    demo.joint_t = demo.t[::2]
    demo.joint_names = [f"panda_joint{i}" for i in range(1, 8)]
    demo.joint_positions = np.random.default_rng(1).normal(size=(len(demo.joint_t), 7))
    demo.metadata = {"operator": "test"}
    back = read_demo(mcap_bytes(demo))
    np.testing.assert_array_equal(back.position, demo.position)
    np.testing.assert_allclose(back.orientation, demo.orientation, atol=1e-15)
    np.testing.assert_allclose(back.t, demo.t, atol=1e-9)
    assert back.stiffness is not None and demo.stiffness is not None
    np.testing.assert_array_equal(back.stiffness, demo.stiffness)
    assert back.joint_positions is not None
    np.testing.assert_array_equal(back.joint_positions, demo.joint_positions)
    assert back.joint_names == demo.joint_names
    assert (back.name, back.scene, back.source, back.start_ns) == (
        "circle",
        "test",
        "studio",
        START_NS,
    )
    assert back.metadata["operator"] == "test"
    assert back.metadata["topic"] == "/ee_pose" and back.metadata["flavour"] == "json"


def test_written_file_is_foxglove_json_with_a_summary_and_xyzw_quaternions() -> None:
    demo = periodic_demo(stiffness=True)
    reader = make_reader(io.BytesIO(mcap_bytes(demo)))
    summary = reader.get_summary()
    assert summary is not None and summary.chunk_indexes
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == {"/ee_pose", "/stiffness"}
    pose_schema = summary.schemas[topics["/ee_pose"].schema_id]
    assert (pose_schema.name, pose_schema.encoding) == ("foxglove.PoseInFrame", "jsonschema")
    assert topics["/ee_pose"].message_encoding == "json"
    assert summary.statistics is not None
    assert summary.statistics.channel_message_counts[topics["/ee_pose"].id] == demo.n_samples
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["rpdmp.demo"]["name"] == "circle"
    _, _, first = next(reader.iter_messages(topics=["/ee_pose"]))
    msg = json.loads(first.data)
    assert msg["pose"]["orientation"]["w"] == demo.orientation[0, 0]
    assert first.log_time == START_NS
    assert msg["timestamp"] == {"sec": START_NS // 10**9, "nsec": START_NS % 10**9}


def test_write_refuses_nan() -> None:
    demo = periodic_demo(stiffness=False)
    demo.position[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"demo\.position: contains NaN"):
        write_demo(demo, io.BytesIO())


@pytest.mark.parametrize("data", [b"", b"hello world, not mcap", b"PK\x03\x04zipfile"])
def test_not_mcap(data: bytes) -> None:
    with pytest.raises(NotMcapError, match="not an MCAP file"):
        read_demo(data)


def test_truncated_file_reports_how_much_was_readable() -> None:
    data = mcap_bytes(periodic_demo(n_cycles=20))
    with pytest.raises(
        CorruptMcapError,
        match=r"truncated or corrupt .*the first \d+ of "
        rf"{len(data) // 2} bytes were readable, holding \d+ messages",
    ):
        read_demo(data[: len(data) // 2])


def test_corrupted_chunk_fails_its_crc() -> None:
    data = bytearray(mcap_bytes(periodic_demo()))
    data[len(data) // 3] ^= 0xFF
    with pytest.raises(CorruptMcapError, match="truncated or corrupt"):
        read_demo(bytes(data))


def test_file_without_poses() -> None:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema("foo.Bar", "jsonschema", b"{}")
    cid = w.register_channel("/other", "json", sid)
    w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
    w.finish()
    with pytest.raises(UnusableDemoError, match=r"no usable poses.*channels: /other \(foo.Bar"):
        read_demo(buf.getvalue())


def test_nan_positions_are_refused() -> None:
    poses = good_poses()
    poses[7] = (poses[7][0], [float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(UnusableDemoError, match=r"position holds NaN .*first at sample 7"):
        read_demo(pose_file(poses))


def test_non_unit_quaternions_are_refused_small_errors_normalised() -> None:
    poses = good_poses()
    poses[5] = (poses[5][0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.5])
    with pytest.raises(UnusableDemoError, match=r"not a unit quaternion at sample 5 .*norm 0\.5"):
        read_demo(pose_file(poses))
    poses[5] = (poses[5][0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0005])
    demo = read_demo(pose_file(poses))
    np.testing.assert_allclose(np.linalg.norm(demo.orientation, axis=1), 1.0, atol=1e-15)


def test_backwards_timestamps_are_refused() -> None:
    poses = good_poses()
    poses[10], poses[11] = poses[11], poses[10]
    with pytest.raises(UnusableDemoError, match="pose timestamps go backwards at sample 11"):
        read_demo(pose_file(poses))


@pytest.mark.parametrize(
    ("matrix", "detail"),
    [
        ([[1.0] * 9, [1.0] * 9], None),
        ([[1.0] * 9, [1.0] * 8], "must hold 9 numbers|malformed rpdmp.Stiffness"),
        ([[1.0] * 8, [1.0] * 8], "must hold 9 numbers"),
        ([[1.0] * 9, [1.0] * 10], "must hold 9 numbers|malformed rpdmp.Stiffness"),
        ([[1.0] * 9, ["1"] + [1.0] * 8], None),
        ([[1.0] * 9, [None] + [1.0] * 8], "stiffness holds NaN"),
    ],
)
def test_stiffness_rows_must_hold_nine_numbers(matrix: list[list[Any]], detail: str | None) -> None:
    """Typed decoding takes exactly 9 numbers; anything else is decoded again by the standard
    library, which refuses it or reads it as it always did."""
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
    cid = w.register_channel("/ee_pose", "json", sid)
    kid = w.register_channel(
        "/stiffness", "json", w.register_schema("rpdmp.Stiffness", "jsonschema", b"{}")
    )
    for i, (ns, p, _) in enumerate(good_poses()):
        pose = {
            "timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
            "frame_id": "world",
            "pose": {
                "position": dict(zip("xyz", p, strict=True)),
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
        w.add_message(cid, log_time=ns, data=json.dumps(pose).encode(), publish_time=ns)
        row = matrix[min(i, 1)] if i in (0, 7) else matrix[0]
        stiff = {"timestamp": pose["timestamp"], "frame_id": "world", "matrix": row}
        w.add_message(kid, log_time=ns, data=json.dumps(stiff).encode(), publish_time=ns)
    w.finish()
    if detail is None:
        demo = read_demo(buf.getvalue())
        assert demo.stiffness is not None and demo.stiffness.shape == (40, 3, 3)
        np.testing.assert_array_equal(demo.stiffness, np.ones((40, 3, 3)))
    else:
        with pytest.raises(UnusableDemoError, match=detail):
            read_demo(buf.getvalue())


def test_too_short() -> None:
    with pytest.raises(
        UnusableDemoError,
        match=f"too short: /ee_pose holds 5 pose samples, at least {MIN_POSE_SAMPLES}",
    ):
        read_demo(pose_file(good_poses(5)))


def test_topic_choice_is_automatic_and_reported_or_explicit() -> None:
    other = [(ns, [p[0] * 2, 0.0, 0.0], q) for ns, p, q in good_poses(50)]
    data = pose_file(good_poses(), topic="/ee_pose", extra_topics={"/tool": other})
    auto = read_demo(data)
    assert auto.metadata["topic"] == "/ee_pose"
    assert auto.metadata["pose_topics"] == "/ee_pose,/tool"
    picked = read_demo(data, topic="/tool")
    assert picked.n_samples == 50 and picked.position[1, 0] == pytest.approx(0.2)
    with pytest.raises(
        UnusableDemoError, match="topic '/nope' holds no usable poses; pose topics: /ee_pose, /tool"
    ):
        read_demo(data, topic="/nope")


def test_reads_from_paths_and_streams(tmp_path: Any) -> None:
    demo = periodic_demo(stiffness=False)
    path = tmp_path / "d.mcap"
    write_demo(demo, path)
    with open(path, "rb") as f:
        from_stream = read_demo(f)
    np.testing.assert_array_equal(read_demo(path).position, from_stream.position)


def test_writes_empty_joint_efforts_when_absent() -> None:
    demo = Demonstration(
        t=np.arange(20) * 0.01,
        position=np.zeros((20, 3)),
        orientation=np.tile([1.0, 0.0, 0.0, 0.0], (20, 1)),
        joint_t=np.arange(20) * 0.01,
        joint_names=["a"],
        joint_positions=np.ones((20, 1)),
    )
    back = read_demo(mcap_bytes(demo))
    assert back.joint_efforts is None and back.joint_velocities is None
    assert back.joint_positions is not None and back.joint_positions.shape == (20, 1)


def test_transform_channel_with_several_child_frames_uses_the_most_frequent() -> None:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    sid = w.register_schema("foxglove.FrameTransform", "jsonschema", b"{}")
    cid = w.register_channel("/tf", "json", sid)
    for i in range(60):
        child = "camera" if i % 3 == 0 else "ee"  # 20 camera, 40 ee transforms
        ns = START_NS + i * 1_000_000
        msg = {
            "timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9},
            "parent_frame_id": "world",
            "child_frame_id": child,
            "translation": {"x": float(i), "y": 0.0, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }
        w.add_message(cid, log_time=ns, data=json.dumps(msg).encode(), publish_time=ns)
    w.finish()
    demo = read_demo(buf.getvalue())
    assert demo.n_samples == 40 and demo.metadata["child_frame_id"] == "ee"
    assert 0.0 not in demo.position[:, 0] and demo.position[0, 0] == 1.0
    assert demo.source == "foxglove-json"


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_the_bounded_reader_agrees_with_the_mcap_library(compression: str) -> None:
    from mcap.writer import CompressionType

    from app.recordings.reader import read_raw_from

    demo = periodic_demo()
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=4096, compression=CompressionType[compression.upper()])
    w.start()
    sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
    other = w.register_schema("x.Other", "jsonschema", b"{}")
    cids = [w.register_channel("/ee_pose", "json", sid), w.register_channel("/x", "json", other)]
    for i, (t, p) in enumerate(zip(demo.t.tolist(), demo.position.tolist(), strict=True)):
        ns = START_NS + int(t * 1e9)
        msg = {"timestamp": {"sec": ns // 10**9, "nsec": ns % 10**9}, "pose": {"position": p}}
        w.add_message(cids[i % 2], ns, json.dumps(msg).encode(), ns)
    w.finish()
    data = buf.getvalue()

    raw = read_raw_from(data)
    ours = raw.topics[cids[0]]
    theirs = [(m.log_time, m.data) for _, ch, m in make_reader(io.BytesIO(data)).iter_messages()]
    pose = [
        (m.log_time, m.data)
        for _, ch, m in make_reader(io.BytesIO(data)).iter_messages()
        if ch.topic == "/ee_pose"
    ]
    assert raw.n_messages == len(theirs)
    assert list(zip(ours.log_ns, [bytes(d) for d in ours.data], strict=True)) == [
        (t, bytes(d)) for t, d in pose
    ]
    assert cids[1] in raw.topics and raw.topics[cids[1]].data == []  # not a wanted schema
