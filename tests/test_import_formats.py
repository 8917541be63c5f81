"""Recordings from where robots record them: ROS bags (written by rosbags' own writers), /tf
chains, CSV and C3D, through read_demo, the upload route, the inspect route and the CLI."""

from __future__ import annotations

import io
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.cli import main as cli_main
from app.recordings import (
    DecodeLimitError,
    DemoFormatError,
    ImportOptions,
    UnusableDemoError,
    inspect,
    read_demo,
)
from tests import rosbag_files as rf

#: the chain multiplied out by scipy against the studio's composition
CHAIN_TOL = 1e-9
C3D = Path(__file__).parent / "data" / "wheelchair-propulsion" / "gloves.c3d"
TF = ImportOptions(parent_frame="base_link", child_frame="hand")


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("bags")
    msgs, _ = rf.messages(4.0, 100.0)
    ros1, _ = rf.messages(4.0, 100.0, ros1=True)
    return {
        "db3": rf.storage_file(rf.write_ros2(tmp / "db3", msgs, "sqlite3")),
        "mcap": rf.storage_file(rf.write_ros2(tmp / "mcap", msgs, "mcap")),
        "bag": rf.write_ros1(tmp / "plain.bag", ros1),
        "bag-bz2": rf.write_ros1(tmp / "bz2.bag", ros1, "bz2"),
        "bag-lz4": rf.write_ros1(tmp / "lz4.bag", ros1, "lz4"),
    }


def _same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.abs(np.sum(a * b, axis=1)) - 1.0).max())


@pytest.mark.parametrize("kind", ["db3", "mcap", "bag", "bag-bz2", "bag-lz4"])
def test_the_tf_chain_composes_to_the_product_of_its_links(
    bags: dict[str, Path], kind: str
) -> None:
    t = np.arange(400) / 100.0
    demo = read_demo(bags[kind], TF)
    p, q = rf.chain_truth(t)
    assert demo.n_samples == 400
    np.testing.assert_allclose(demo.t, t, atol=1e-9)
    np.testing.assert_allclose(demo.position, p, atol=CHAIN_TOL)
    assert _same_rotation(demo.orientation, q) < CHAIN_TOL
    assert demo.metadata["tf_chain"] == "base_link -> link1 -> link2 -> hand"
    # through the static link too
    world = read_demo(bags[kind], ImportOptions(parent_frame="world", child_frame="hand"))
    pw, qw = rf.chain_truth(t, with_static=True)
    np.testing.assert_allclose(world.position, pw, atol=CHAIN_TOL)
    assert _same_rotation(world.orientation, qw) < CHAIN_TOL
    # the inverse direction: base_link seen from the hand
    inv = read_demo(bags[kind], ImportOptions(parent_frame="hand", child_frame="base_link"))
    from scipy.spatial.transform import Rotation

    r = Rotation.from_quat(np.c_[q[:, 1:], q[:, :1]])
    np.testing.assert_allclose(inv.position, -r.inv().apply(p), atol=CHAIN_TOL)


def test_tf_messages_unlike_their_neighbours_are_each_decoded_right(tmp_path: Path) -> None:
    """Most messages share one layout (decoded over whole blocks); some list the links in
    another order or carry one more link: those are decoded on their own, rows kept in order."""
    from scipy.spatial.transform import Rotation

    msgs, t = rf.messages(4.0, 100.0, pose=False, joints=False)
    T = rf._types(rf._store(False))
    mixed = []
    for j, (topic, type_name, ns, m) in enumerate(msgs):
        if topic == "/tf" and j % 7 == 3:
            m = T["tf"](transforms=list(reversed(m.transforms)))
        elif topic == "/tf" and j % 11 == 5:
            tool = rf._tstamped(T, ns, "hand", "tool", [0.0, 0.0, 0.1], Rotation.identity(), False)
            m = T["tf"](transforms=[*m.transforms, tool])
        mixed.append((topic, type_name, ns, m))
    path = rf.storage_file(rf.write_ros2(tmp_path / "mixed", mixed, "sqlite3"))
    demo = read_demo(path, TF)
    p, q = rf.chain_truth(t)
    assert demo.n_samples == 400
    np.testing.assert_allclose(demo.t, t, atol=1e-9)
    np.testing.assert_allclose(demo.position, p, atol=CHAIN_TOL)
    assert _same_rotation(demo.orientation, q) < CHAIN_TOL
    tool = read_demo(path, ImportOptions(parent_frame="hand", child_frame="tool"))
    assert tool.n_samples == sum(1 for j in range(1, 401) if j % 11 == 5 and j % 7 != 3)
    np.testing.assert_allclose(tool.position, np.tile([0.0, 0.0, 0.1], (tool.n_samples, 1)))


@pytest.mark.parametrize("kind", ["db3", "mcap", "bag-lz4"])
def test_pose_stamped_and_joint_states_are_read(bags: dict[str, Path], kind: str) -> None:
    demo = read_demo(bags[kind], ImportOptions(topic="/pose"))
    p, _ = rf.chain_truth(np.arange(400) / 100.0)
    np.testing.assert_allclose(demo.position, p, atol=1e-12)
    assert demo.joint_positions is not None and demo.joint_positions.shape == (400, 7)
    assert demo.joint_names[0] == "panda_joint1"
    np.testing.assert_allclose(demo.joint_positions[10], np.sin(0.1 + np.arange(7.0)))


def test_a_missing_frame_names_the_frames_found(bags: dict[str, Path]) -> None:
    with pytest.raises(UnusableDemoError, match=r"child_frame 'panda_hand' is not in /tf") as e:
        read_demo(bags["db3"], ImportOptions(parent_frame="base_link", child_frame="panda_hand"))
    assert "frames found: base_link, hand, link1, link2, world" in str(e.value)
    assert "pass parent_frame and child_frame" in str(e.value)


def test_an_unknown_topic_names_the_pose_topics(bags: dict[str, Path]) -> None:
    with pytest.raises(
        UnusableDemoError, match=r"topic '/nope' holds no usable poses; pose topics: /pose"
    ):
        read_demo(bags["bag"], "/nope")


def test_inspect_lists_topics_rates_and_frames(bags: dict[str, Path]) -> None:
    info = inspect(bags["db3"])
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/tf"]["messages"] == 400 and topics["/tf"]["rate_hz"] == pytest.approx(100.0)
    assert topics["/pose"]["gives_pose"] and not topics["/joint_states"]["gives_pose"]
    frames = {f["frame"]: f for f in info["frames"]}
    assert frames["base_link"] == {
        "frame": "base_link",
        "parent": "world",
        "static": True,
        "transforms": 1,
    }
    assert frames["hand"]["parent"] == "link2" and frames["hand"]["transforms"] == 400


def test_upload_of_a_tf_chain_is_stored_in_the_studio_layout(
    client: TestClient, bags: dict[str, Path]
) -> None:
    data = bags["db3"].read_bytes()
    r = client.post(
        "/api/demos",
        files={"file": ("robot.db3", data)},
        data={"parent_frame": "base_link", "child_frame": "hand"},
    )
    assert r.status_code == 201, r.text
    s = r.json()
    assert s["topic"] == "/ee_pose" and s["source"] == "import:db3" and s["n_samples"] == 400
    stored = client.get(f"/api/demos/{s['id']}/mcap").content
    demo = read_demo(stored)
    assert demo.metadata["source_format"] == "db3" and demo.metadata["source_file"] == "robot.db3"
    assert demo.metadata["tf_chain"] == "base_link -> link1 -> link2 -> hand"
    p, _ = rf.chain_truth(np.arange(400) / 100.0)
    np.testing.assert_allclose(demo.position, p, atol=1e-9)
    assert client.get(f"/api/demos/{s['id']}/samples").status_code == 200


def test_upload_refusals_say_what_was_found_and_what_to_pass(
    client: TestClient, bags: dict[str, Path]
) -> None:
    data = bags["bag"].read_bytes()
    r = client.post(
        "/api/demos",
        files={"file": ("r.bag", data)},
        data={"parent_frame": "base_link", "child_frame": "tool0"},
    )
    assert r.status_code == 422
    assert (
        "child_frame 'tool0' is not in /tf or /tf_static; frames found: base_link, hand"
        in r.json()["detail"]
    )
    r = client.post("/api/demos", files={"file": ("r.bag", data)}, data={"topic": "/odom"})
    assert r.status_code == 422 and "pose topics: /pose" in r.json()["detail"]
    assert "pass parent_frame and child_frame" in r.json()["detail"]
    broken = data[: len(data) // 2]
    r = client.post("/api/demos", files={"file": ("r.bag", broken)})
    assert r.status_code == 422 and "the ROS 1 bag cannot be read" in r.json()["detail"]
    r = client.post("/api/demos", files={"file": ("r.db3", b"SQLite format 3\x00" + b"\x00" * 200)})
    assert r.status_code == 422 and ".db3 bag" in r.json()["detail"]
    r = client.post("/api/demos", files={"file": ("r.bin", b"hello")})
    assert r.status_code == 415 and "not an MCAP file" in r.json()["detail"]
    r = client.post("/api/demos", files={"file": ("r.bag", data)}, data={"format": "zip"})
    assert r.status_code == 422 and "expected one of mcap, bag, db3, csv, c3d" in r.json()["detail"]


def test_the_inspect_route(client: TestClient, bags: dict[str, Path]) -> None:
    r = client.post(
        "/api/recordings/inspect", files={"file": ("r.mcap", bags["mcap"].read_bytes())}
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["format"] == "mcap" and body["pose_topics"] == ["/pose"]
    assert "hand" in body["frame_names"] and client.get("/api/demos").json() == []


# --- CSV --------------------------------------------------------------------------------


def _csv(header: str, rows: np.ndarray) -> bytes:
    out = io.StringIO()
    out.write(header + "\n")
    np.savetxt(out, rows, delimiter=",", fmt="%.17g")
    return out.getvalue().encode()


def _cycle(n: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / 100.0
    p = np.c_[0.5 + 0.1 * np.cos(5 * t), 0.1 * np.sin(5 * t), 0.3 + 0 * t]
    a = 0.4 * np.sin(5 * t)
    wxyz = np.c_[np.cos(a / 2), 0 * t, 0 * t, np.sin(a / 2)]
    return t, p, wxyz


def test_csv_with_named_columns_units_and_quaternion_order() -> None:
    t, p, wxyz = _cycle()
    plain = _csv("t,x,y,z,qx,qy,qz,qw", np.c_[t, p, wxyz[:, 1:], wxyz[:, :1]])
    demo = read_demo(plain, ImportOptions(format="csv"))
    np.testing.assert_allclose(demo.position, p, atol=1e-12)
    np.testing.assert_allclose(demo.orientation, wxyz, atol=1e-12)
    # columns in another order, milliseconds and millimetres in the header
    shuffled = _csv("qw,qx,qy,qz,time [ms],x [mm],y [mm],z [mm]", np.c_[wxyz, t * 1e3, p * 1e3])
    demo = read_demo(shuffled, ImportOptions(filename="log.csv"))
    np.testing.assert_allclose(demo.position, p, atol=1e-12)
    np.testing.assert_allclose(demo.t, t, atol=1e-9)
    # q0..q3 in the stated order
    q0 = _csv("t,x,y,z,q0,q1,q2,q3", np.c_[t, p, wxyz])
    demo = read_demo(q0, ImportOptions(format="csv", quaternion_order="wxyz"))
    np.testing.assert_allclose(demo.orientation, wxyz, atol=1e-12)


def test_csv_with_wrong_column_names_is_refused_naming_them(client: TestClient) -> None:
    t, p, wxyz = _cycle()
    bad = _csv("time,px,py,pz,qx,qy,qz,qw", np.c_[t, p, wxyz])
    r = client.post("/api/demos", files={"file": ("log.csv", bad)})
    assert r.status_code == 422
    assert r.json()["detail"].startswith(
        "CSV header names columns t, px, py, pz, qx, qy, qz, qw; missing x, y, z"
    )
    good = _csv("t,x,y,z,qx,qy,qz,qw", np.c_[t, p, wxyz[:, 1:], wxyz[:, :1]])
    r = client.post("/api/demos", files={"file": ("log.csv", good)})
    assert r.status_code == 201 and r.json()["source"] == "import:csv"


# --- C3D --------------------------------------------------------------------------------


def test_c3d_cluster_pose_from_three_markers_with_gaps_reported() -> None:
    demo = read_demo(C3D, ImportOptions(markers=("GloveR1", "GloveR2", "GloveR3")))
    assert demo.metadata["gaps_GloveR1"].startswith("11 frames interpolated")
    assert demo.n_samples >= 690 and np.isfinite(demo.position).all()
    # the frame: x along marker 1 -> 2 where both are seen
    import ezc3d

    pts = ezc3d.c3d(str(C3D))["data"]["points"][:3] / 1000.0
    seen = np.flatnonzero(np.isfinite(pts[:, 0, :]).all(axis=0))
    first = int(round(demo.t[0] * 69.99261475))
    i = int(seen[5]) - first
    from scipy.spatial.transform import Rotation

    q = demo.orientation[i]
    x_axis = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply([1.0, 0.0, 0.0])
    d = pts[:, 1, first + i] - pts[:, 0, first + i]
    np.testing.assert_allclose(x_axis, d / np.linalg.norm(d), atol=1e-9)
    np.testing.assert_allclose(demo.position[i], pts[:, :3, first + i].mean(axis=1), atol=1e-9)


def test_c3d_unknown_marker_lists_the_markers(client: TestClient) -> None:
    r = client.post(
        "/api/demos",
        files={"file": ("g.c3d", C3D.read_bytes())},
        data={"markers": "GloveR1,GloveR2,Elbow"},
    )
    assert r.status_code == 422
    assert r.json()["detail"] == (
        "markers Elbow are not in the C3D file; markers found: GloveR1, GloveR2, GloveR3, "
        "GloveL1, GloveL2, GloveL3 (pass three of them)"
    )
    r = client.post(
        "/api/demos",
        files={"file": ("g.c3d", C3D.read_bytes())},
        data={"markers": "GloveL1,GloveL2,GloveL3"},
    )
    assert r.status_code == 201, r.text
    r = client.post("/api/recordings/inspect", files={"file": ("g.c3d", C3D.read_bytes())})
    assert r.json()["markers"][:3] == ["GloveR1", "GloveR2", "GloveR3"]


# --- CLI --------------------------------------------------------------------------------


def test_cli_import_and_inspect(
    bags: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo.mcap"
    code = cli_main(
        [
            "import",
            str(bags["bag-bz2"]),
            "--parent-frame",
            "world",
            "--child-frame",
            "hand",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    demo = read_demo(out)
    assert demo.metadata["source_format"] == "bag" and demo.n_samples == 400
    assert cli_main(["inspect", str(bags["db3"].parent)]) == 0
    text = capsys.readouterr().out
    assert "tf link2 -> hand (400 transforms)" in text and "/pose" in text
    assert cli_main(["import", str(bags["db3"]), "--topic", "/nope", "-o", str(out)]) == 2
    assert "pose topics: /pose" in capsys.readouterr().err


# --- hostile inputs ---------------------------------------------------------------------


def test_a_sqlite_file_with_a_million_empty_rows_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "million.db3"
    conn = sqlite3.connect(path)
    conn.executescript(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT, offered_qos_profiles TEXT);"
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, "
        "data BLOB);"
        "INSERT INTO topics VALUES (1, '/tf', 'tf2_msgs/msg/TFMessage', 'cdr', '');"
    )
    conn.execute(
        "INSERT INTO messages(topic_id, timestamp, data) "
        "WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 1000000) "
        "SELECT 1, i, x'' FROM n"
    )
    conn.commit()
    conn.close()
    with pytest.raises(
        DemoFormatError,
        match=r"/tf: a message of 0 bytes among rows 1-20000: no tf2_msgs/msg/TFMessage",
    ):
        read_demo(path)


def test_a_view_posing_as_the_messages_table_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "view.db3"
    conn = sqlite3.connect(path)
    conn.executescript(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT, offered_qos_profiles TEXT);"
        "CREATE VIEW messages AS WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n) "
        "SELECT i AS id, 1 AS topic_id, i AS timestamp, x'' AS data FROM n;"
    )
    conn.close()
    with pytest.raises(DemoFormatError, match=r"no 'messages' table"):
        read_demo(path)


def test_a_csv_with_a_gigabyte_line_is_refused_at_once(tmp_path: Path) -> None:
    path = tmp_path / "long.csv"
    with open(path, "wb") as f:
        f.write(b"t,x,y,z,qx,qy,qz,qw\n0,")
        f.truncate(1 << 30)  # sparse: a 1 GiB line of NUL bytes, nothing written
    with pytest.raises(UnusableDemoError, match=r"CSV line 2 is longer than 65536 bytes"):
        read_demo(path, ImportOptions(format="csv"))


def test_a_c3d_header_claiming_more_frames_than_the_file_holds_is_refused(tmp_path: Path) -> None:
    data = bytearray(C3D.read_bytes())
    data[8:10] = (65000).to_bytes(2, "little")  # last frame
    path = tmp_path / "big.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(DemoFormatError, match=r"declares 65000 frames of 6 markers"):
        read_demo(path, ImportOptions(markers=("GloveR1", "GloveR2", "GloveR3")))


def test_a_ros1_bag_bomb_is_refused(bags: dict[str, Path], tmp_path: Path) -> None:
    import lz4.frame

    from tests.rosbag_files import ros1_bag_bomb

    bomb = ros1_bag_bomb(bags["bag-lz4"].read_bytes(), 1 << 30, lz4.frame)
    assert len(bomb) < 20 << 20
    path = tmp_path / "bomb.bag"
    path.write_bytes(bomb)
    with pytest.raises(DecodeLimitError, match=r"a chunk declares 1073741824 uncompressed bytes"):
        read_demo(path)
    lying = ros1_bag_bomb(bags["bag-lz4"].read_bytes(), 1 << 30, lz4.frame, declared=5000)
    path.write_bytes(lying)
    with pytest.raises(DemoFormatError, match=r"inflates to 5001 bytes, its header says 5000"):
        read_demo(path)


def test_links_at_other_rates_are_interpolated_slerp_and_linear() -> None:
    from app.recordings import tf

    def z_rot(a: np.ndarray) -> np.ndarray:
        return np.c_[np.cos(a / 2), 0 * a, 0 * a, np.sin(a / 2)]

    fast = np.arange(0, 2_000_000_001, 10_000_000, dtype=np.int64)  # 100 Hz, 2 s
    slow = np.arange(0, 2_000_000_001, 40_000_000, dtype=np.int64)  # 25 Hz
    s = slow / 1e9
    f = fast / 1e9
    links = {
        # the slow link turns at a constant rate and moves in a straight line: slerp and
        # linear interpolation are exact for it between its samples
        "arm": tf.Link("base", "arm", False, slow, np.c_[s, 0 * s, 0 * s], z_rot(0.8 * s)),
        "hand": tf.Link("arm", "hand", False, fast, np.c_[0 * f + 0.1, 0 * f, 0 * f], z_rot(0 * f)),
    }
    res = tf.resolve(links, "base", "hand")
    np.testing.assert_array_equal(res.stamps, fast)  # the stamps of the child's last link
    a = 0.8 * f
    np.testing.assert_allclose(res.rotation, z_rot(a), atol=1e-12)
    np.testing.assert_allclose(
        res.position, np.c_[f + 0.1 * np.cos(a), 0.1 * np.sin(a), 0 * f], atol=1e-12
    )
    # stamps outside a link's span are dropped and counted
    links["arm"] = tf.Link(
        "base", "arm", False, slow[5:], links["arm"].position[5:], links["arm"].rotation[5:]
    )
    assert tf.resolve(links, "base", "hand").dropped == 20
