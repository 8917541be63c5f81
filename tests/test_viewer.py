"""The 3D viewer: a real viser server on a free loopback port, fed by a fake simulation.

Every server binds 127.0.0.1 with port 0 (the OS picks a free one), so no test needs a fixed port.
"""

from __future__ import annotations

import socket
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.fitting import fit_skill
from app.main import create_app
from app.settings import Settings
from app.sim.robot import JOINT_NAMES
from app.store import DemoStore
from app.viewer import ViewerService, ViewerUnavailableError
from app.viewer.drawn import N_ELLIPSOIDS
from app.viewer.geometry import (
    MAX_TRAIL_POINTS,
    STIFFNESS_SCALE,
    ellipsoids,
    scene_polyline,
    scene_tool,
    trail_segments,
)
from app.viewer.live import LIVE_POINTS, live_segments
from app.viewer.robot import joint_index
from app.viewer.server import url_for
from tests.conftest import mcap_bytes, periodic_demo

pytestmark = pytest.mark.timeout(60)


def wait_until(condition: Callable[[], bool], timeout: float = 15.0) -> bool:
    """Poll ``condition`` until it holds (True) or ``timeout`` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def viewer_settings(tmp_path: Path, **changes: Any) -> Settings:
    base = {"data_dir": tmp_path / "recordings", "simulation": False, "viser_port": 0}
    return Settings(**{**base, **changes})


class FakeSim:
    """Stands in for SimService: a settable snapshot, recorded hand targets."""

    def __init__(self, snapshot: dict[str, Any], fail_first: int = 0) -> None:
        self.snap = snapshot
        self.fail_left = fail_first
        self.targets: list[tuple[np.ndarray, np.ndarray, bool]] = []
        self.lock = threading.Lock()

    @property
    def mode(self) -> str:
        return str(self.snap["mode"])

    def snapshot(self) -> dict[str, Any]:
        with self.lock:
            if self.fail_left > 0:
                self.fail_left -= 1
                raise RuntimeError("snapshot broke")
            return dict(self.snap)

    def set_hand_target(self, position: Any, orientation: Any, *, wait: bool = True) -> None:
        self.targets.append((np.asarray(position), np.asarray(orientation), wait))

    def teach_start(self, scene: str) -> dict[str, Any]:
        raise NotImplementedError

    def teach_stop(self, *, name: str | None = None) -> dict[str, Any]:
        raise NotImplementedError


def teach_snapshot(t: float = 1.0) -> dict[str, Any]:
    joints = [0.1, -0.4, 0.2, -2.0, 0.3, 1.9, 0.7, 0.015, 0.015]
    return {
        "mode": "teach",
        "scene": "drill",
        "status": "teaching",
        "time": t,
        "joint_positions": joints,
        "ee_position": [0.45, 0.05, 0.35],
        "ee_orientation": [0.0, 1.0, 0.0, 0.0],
        "stiffness": np.diag([300.0, 900.0, 1500.0]).tolist(),
        "hand_target": {"position": [0.46, 0.05, 0.35], "orientation": [0.0, 1.0, 0.0, 0.0]},
        "scene_geometry": {
            "type": "drill",
            "center": [0.5, 0.0, 0.3],
            "axis": [0.0, 0.0, 1.0],
            "e1": [1.0, 0.0, 0.0],
            "e2": [0.0, 1.0, 0.0],
            "radius": 0.12,
            "handle_offset": 0.05,
        },
        "scene_state": {"wheel_angle": 0.0},
    }


@pytest.fixture
def store(tmp_path: Path) -> DemoStore:
    return DemoStore(tmp_path / "recordings")


@pytest.fixture
def viewer(tmp_path: Path, store: DemoStore) -> Iterator[ViewerService]:
    service = ViewerService(viewer_settings(tmp_path), store, None, load_robot=False)
    service.start()
    yield service
    service.stop()


# ---------------------------------------------------------------------- settings and helpers
def test_viewer_setting_follows_the_simulation_unless_set() -> None:
    assert Settings.from_env({}).viewer_enabled
    assert not Settings.from_env({"RPDMP_SIM": "0"}).viewer_enabled
    assert Settings.from_env({"RPDMP_SIM": "0", "RPDMP_VIEWER": "1"}).viewer_enabled
    assert not Settings.from_env({"RPDMP_VIEWER": "0"}).viewer_enabled
    assert Settings.from_env({"RPDMP_VIEWER": ""}).viewer is None


def test_urdf_joints_map_onto_the_simulation_joint_vector() -> None:
    actuated = [*JOINT_NAMES[:7], "panda_finger_joint1"]
    assert joint_index(actuated).tolist() == list(range(8))
    with pytest.raises(ValueError, match="actuated: joints unknown"):
        joint_index(["panda_joint1", "elbow"])


def test_trail_is_thinned_but_keeps_both_ends() -> None:
    p = np.c_[np.linspace(0, 1, 20001), np.zeros(20001), np.zeros(20001)]
    seg = trail_segments(p)
    assert seg.shape[1:] == (2, 3) and len(seg) + 1 <= MAX_TRAIL_POINTS
    np.testing.assert_array_equal(seg[0, 0], p[0])
    np.testing.assert_array_equal(seg[-1, 1], p[-1])
    np.testing.assert_array_equal(seg[1:, 0], seg[:-1, 1])  # one connected polyline


def test_live_trail_keeps_its_segment_count_and_ends_at_the_last_point() -> None:
    points = [np.array([0.01 * i, 0.0, 0.0]) for i in range(10)]
    seg = live_segments(points)
    assert seg.shape == (LIVE_POINTS - 1, 2, 3)
    np.testing.assert_allclose(seg[0, 0], points[0])
    np.testing.assert_allclose(seg[-1, 1], points[-1])
    many = [np.array([float(i), 0.0, 0.0]) for i in range(LIVE_POINTS + 7)]
    seg = live_segments(many)
    assert seg.shape == (LIVE_POINTS - 1, 2, 3) and seg[0, 0, 0] == 7.0  # the newest kept


def test_viewer_url_names_a_reachable_host() -> None:
    assert url_for("127.0.0.1", 8080) == "http://127.0.0.1:8080/"
    assert url_for("::1", 8080) == "http://[::1]:8080/"
    # a wildcard bind is reached under the name the client used for the API
    assert url_for("0.0.0.0", 8081, "studio.lan") == "http://studio.lan:8081/"
    assert url_for("0.0.0.0", 8081) == "http://127.0.0.1:8081/"


@pytest.mark.parametrize("scene", ["drill", "saw"])
def test_scene_outline_and_tool_match_the_simulated_task(scene: str) -> None:
    from app.sim.scenes import DrillScene, SawScene
    from app.sim.world import World

    world = World(scene)
    try:
        task = world.scene
        tool = scene_tool(task.describe(), task.metrics())
        outline = scene_polyline(task.describe())
        assert tool is not None and outline is not None
        if isinstance(task, DrillScene):
            knob = task.grip_at(task.wheel_angle())
            np.testing.assert_allclose(tool[1], knob, atol=1e-9)
            # the knob runs on the drawn circle
            assert np.min(np.linalg.norm(outline - knob, axis=1)) < 0.02
        else:
            assert isinstance(task, SawScene)
            np.testing.assert_allclose(tool[0], task.grip_state()[0], atol=1e-9)
            np.testing.assert_allclose(np.linalg.norm(tool[1] - tool[0]), task.params.length)
    finally:
        world.close()


# ---------------------------------------------------------------------- the server
def _listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses with a socket listening on ``port``, from /proc/net/tcp.

    Reads the kernel's table instead of probing other interfaces: no traffic leaves loopback.
    """
    found: set[str] = set()
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        try:
            with open(table, encoding="ascii") as f:
                lines = f.readlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr_hex, port_hex = fields[1].split(":")
            if fields[3] == "0A" and int(port_hex, 16) == port:  # 0A = LISTEN
                raw = bytes.fromhex(addr_hex)
                # the kernel prints each 32-bit word in host (little-endian) order
                raw = b"".join(raw[k : k + 4][::-1] for k in range(0, len(raw), 4))
                found.add(socket.inet_ntop(family, raw))
    return found


def test_server_binds_loopback_and_serves_the_client_page(viewer: ViewerService) -> None:
    port = viewer.port
    assert port is not None and port > 0
    assert viewer.url == f"http://127.0.0.1:{port}/"
    with urllib.request.urlopen(viewer.url, timeout=10) as r:
        assert r.status == 200
        assert b"<title>Viser</title>" in r.read()
    # bound to loopback only, not to every interface (viser's own default)
    assert _listening_addresses(port) == {"127.0.0.1"}


def test_show_demo_draws_trail_frames_and_stiffness(
    viewer: ViewerService, store: DemoStore
) -> None:
    demo = periodic_demo()
    demo_id = store.add_demo(demo)["id"]
    names = viewer.show_demo(demo_id)
    group = f"/demos/{demo_id}"
    assert f"{group}/trail" in names and f"{group}/frames" in names
    stiff = [n for n in names if n.startswith(f"{group}/stiffness/")]
    assert len(stiff) == N_ELLIPSOIDS
    assert viewer.node_names() == sorted(names)
    trail = np.asarray(viewer.node(f"{group}/trail").points)
    np.testing.assert_allclose(trail[0, 0], demo.position[0], atol=1e-6)
    np.testing.assert_allclose(trail[-1, 1], demo.position[-1], atol=1e-6)
    # the first ellipsoid is the stiffness at t = 0, axes largest first, k * STIFFNESS_SCALE m
    first = viewer.node(f"{group}/stiffness/00")
    assert demo.stiffness is not None
    expected = np.sort(np.linalg.eigvalsh(demo.stiffness[0]))[::-1] * STIFFNESS_SCALE
    np.testing.assert_allclose(first.scale, expected, rtol=1e-6)
    np.testing.assert_allclose(first.position, demo.position[0], atol=1e-6)


def test_demo_without_stiffness_has_no_ellipsoids(viewer: ViewerService, store: DemoStore) -> None:
    demo_id = store.add_demo(periodic_demo(stiffness=False))["id"]
    names = viewer.show_demo(demo_id)
    assert not [n for n in names if "/stiffness/" in n]


def test_show_model_draws_its_rollout_and_clear_removes_everything(
    viewer: ViewerService, store: DemoStore
) -> None:
    demo = periodic_demo()
    demo_id = store.add_demo(demo)["id"]
    skill = fit_skill(demo, {"n_basis": 15}).skill
    model_id = store.add_model(skill.to_dict(), {"name": "circle", "demo_id": demo_id})["id"]
    viewer.show_demo(demo_id)
    names = viewer.show_model(model_id, periods=2)
    assert f"/models/{model_id}/rollout" in names
    rollout = np.asarray(viewer.node(f"/models/{model_id}/rollout").points)
    start = skill.rollout(1)["position"][0]
    np.testing.assert_allclose(rollout[0, 0], start, atol=1e-6)
    # two periods of a closed cycle come back to the start
    np.testing.assert_allclose(rollout[-1, 1], start, atol=0.01)
    # showing again replaces the nodes instead of adding more
    again = viewer.show_model(model_id, periods=1)
    assert again == names
    assert len(viewer.node_names()) == len(set(viewer.node_names()))
    removed = viewer.clear()
    assert f"/demos/{demo_id}/trail" in removed and f"/models/{model_id}/rollout" in removed
    assert viewer.node_names() == []


def test_show_refuses_missing_ids_and_bad_periods(viewer: ViewerService) -> None:
    with pytest.raises(LookupError, match="not found"):
        viewer.show_demo("nope")
    with pytest.raises(LookupError, match="not found"):
        viewer.show_model("nope")
    with pytest.raises(ValueError, match="periods"):
        viewer.show_model("nope", periods=0)


def test_stop_frees_the_port_and_the_thread(tmp_path: Path, store: DemoStore) -> None:
    service = ViewerService(viewer_settings(tmp_path), store, None, load_robot=False)
    service.start()
    port = service.port
    assert port is not None and service.thread_alive
    service.stop()
    assert not service.thread_alive and not service.running and service.port is None
    again = ViewerService(viewer_settings(tmp_path, viser_port=port), store, None, load_robot=False)
    again.start()
    try:
        assert again.port == port  # viser would have moved on to port + 1 if it were busy
    finally:
        again.stop()
    with pytest.raises(ViewerUnavailableError):
        service.show_demo("anything")
    service.stop()  # twice is fine


# ---------------------------------------------------------------------- the polling thread
def test_polling_moves_robot_hand_frame_and_stiffness(tmp_path: Path, store: DemoStore) -> None:
    snap = teach_snapshot()
    sim = FakeSim(snap, fail_first=3)
    service = ViewerService(viewer_settings(tmp_path), store, sim, poll_hz=50.0)
    service.start()
    live = service.live
    assert live is not None
    try:
        assert wait_until(lambda: live.robot is not None and live.updates > 0, timeout=40.0)
        assert service.errors >= 3 and service.thread_alive  # failures were survived
        joints = np.asarray(snap["joint_positions"])
        assert live.robot_cfg is not None
        np.testing.assert_allclose(live.robot_cfg, joints[:8])
        assert live.ee_frame is not None and live.stiffness is not None
        np.testing.assert_allclose(live.ee_frame.position, snap["ee_position"])
        np.testing.assert_allclose(live.ee_frame.wxyz, snap["ee_orientation"])
        expected = ellipsoids(np.asarray(snap["stiffness"]))
        assert live.stiffness.visible
        np.testing.assert_allclose(live.stiffness.scale, expected.scale)
        np.testing.assert_allclose(
            live.stiffness.scale, np.array([1500, 900, 300]) * STIFFNESS_SCALE
        )
        assert live.outline is not None  # the drill's handwheel
        assert live.tool is not None  # the spoke from the hub to the knob at angle 0
        np.testing.assert_allclose(
            live.tool.points[0], [[0.5, 0.0, 0.25], [0.62, 0.0, 0.25]], atol=1e-6
        )
        # a teaching session: the gizmo appears at the hand target and streams drags
        gizmo = live.gizmo
        assert gizmo is not None and gizmo.visible
        np.testing.assert_allclose(gizmo.position, snap["hand_target"]["position"])
        gizmo.position = (0.5, 0.1, 0.4)
        assert service.stream_hand_target()
        position, orientation, wait = sim.targets[-1]
        np.testing.assert_allclose(position, [0.5, 0.1, 0.4])
        np.testing.assert_allclose(orientation, snap["hand_target"]["orientation"])
        assert wait is False
        # the session ends: the gizmo hides, the joints follow the next snapshot
        moved = teach_snapshot(t=2.0)
        moved["mode"], moved["stiffness"] = "idle", None
        moved["joint_positions"] = [0.0] * 9
        with sim.lock:
            sim.snap = moved
        ell = live.stiffness
        assert wait_until(lambda: not gizmo.visible and not ell.visible)
        assert wait_until(lambda: bool(np.allclose(np.asarray(live.robot_cfg), 0.0)))
        assert not service.stream_hand_target()  # no session: nothing is sent
    finally:
        service.stop()
    assert not service.thread_alive


# ---------------------------------------------------------------------- the routes
def test_routes_show_and_clear_with_the_viewer_on(tmp_path: Path) -> None:
    settings = viewer_settings(tmp_path, viewer=True)
    with TestClient(create_app(settings)) as client:
        info = client.get("/api/viewer").json()
        viewer = client.app.state.viewer  # type: ignore[attr-defined]
        # the page is served by the studio under /viewer/; viser itself binds loopback
        assert info == {"enabled": True, "url": "/viewer/", "port": viewer.port}
        assert viewer.url == f"http://127.0.0.1:{info['port']}/"
        assert client.get(info["url"]).status_code == 200
        with urllib.request.urlopen(viewer.url, timeout=10) as r:
            assert r.status == 200
        up = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))})
        demo_id = up.json()["id"]
        r = client.post("/api/viewer/show", json={"demo_id": demo_id})
        assert r.status_code == 200 and f"/demos/{demo_id}/trail" in r.json()["shown"]
        assert r.json()["offset_m"] == [0.0, 0.0, 0.0]
        r = client.post("/api/viewer/show", json={"demo_id": demo_id, "offset": True})
        assert r.status_code == 200 and r.json()["offset_m"][1] < -0.05
        r = client.post("/api/viewer/show", json={"demo_id": "missing"})
        assert r.status_code == 404 and r.json() == {"detail": "demo 'missing' not found"}
        r = client.post("/api/viewer/show", json={"model_id": "missing"})
        assert r.status_code == 404 and "not found" in r.json()["detail"]
        r = client.post("/api/viewer/show", json={})
        assert r.status_code == 422 and "demo_id" in r.json()["detail"]
        r = client.post("/api/viewer/show", json={"model_id": "m", "periods": 0})
        assert r.status_code == 422 and "Periods must be" in r.json()["detail"]
        r = client.post("/api/viewer/clear")
        assert r.status_code == 200 and f"/demos/{demo_id}/trail" in r.json()["cleared"]
        port = info["port"]
    # the lifespan stopped the viewer: its port is free again
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_routes_with_the_viewer_off(client: TestClient) -> None:
    assert client.get("/api/viewer").json() == {"enabled": False, "url": None, "port": None}
    r = client.post("/api/viewer/show", json={"demo_id": "x"})
    assert r.status_code == 503 and r.json() == {"detail": "the 3D viewer is disabled"}
    assert client.post("/api/viewer/clear").status_code == 503


# ---------------------------------------------------------------------- the panel
def test_panel_lists_stored_items_and_shows_the_chosen_one(
    viewer: ViewerService, store: DemoStore
) -> None:
    demo_id = store.add_demo(periodic_demo(name="circle"))["id"]
    gui = viewer.gui
    assert gui is not None
    gui.refresh()
    label = f"demo: circle [{demo_id}]"
    assert label in gui.item.options
    gui.item.value = label  # type: ignore[misc]
    gui.show_selected()
    assert f"/demos/{demo_id}/trail" in viewer.node_names()
    assert demo_id in gui.message.content
    gui.clear_all()
    assert viewer.node_names() == []
    assert gui.teach_start.disabled  # no simulation: no teaching


def test_teaching_from_the_panel_moves_the_simulated_hand(tmp_path: Path, store: DemoStore) -> None:
    from app.sim.service import SimService

    settings = viewer_settings(tmp_path, simulation=True)
    sim = SimService(store=store, settings=settings)
    sim.start()
    service = ViewerService(settings, store, sim, load_robot=False, poll_hz=50.0)
    service.start()
    live = service.live
    assert live is not None
    try:
        gui, gizmo, frame = service.gui, live.gizmo, live.ee_frame
        assert gui is not None and gizmo is not None and frame is not None
        gui.scene.value = "saw"  # type: ignore[misc]
        gui.start_teaching()
        assert sim.mode == "teach"
        assert wait_until(lambda: bool(gizmo.visible))
        start = np.array(gizmo.position, dtype=float)
        axis = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0])  # the saw's stroke direction
        for step in range(1, 11):  # a 5 cm drag along the saw, streamed as it goes
            gizmo.position = start + 0.005 * step * axis
            assert service.stream_hand_target()
            time.sleep(0.02)
        assert wait_until(
            lambda: float((np.asarray(frame.position) - start) @ axis) > 0.02, timeout=10.0
        )
        # the run's live trail follows the hand
        assert wait_until(lambda: len(live.live_path()) > 4)
        trail = live.live_path()
        assert float(((trail - start) @ axis).max()) > 0.01
        gui.name.value = "dragged"  # type: ignore[misc]
        time.sleep(0.7)  # a recording under 0.5 s is refused on stopping, as an upload would be
        gui.stop_teaching()
        assert sim.mode == "idle"
        saved = [d for d in store.list_demos() if d["name"] == "dragged"]
        assert len(saved) == 1 and saved[0]["n_samples"] > 2
        assert wait_until(lambda: not gizmo.visible)
    finally:
        service.stop()
        sim.stop()


def held_for(sim: Any, seconds: float) -> None:
    """Wait until the session has recorded ``seconds`` more of simulated time (the simulation
    may run behind the wall clock on a loaded machine)."""
    start = float(sim.snapshot().get("recorded_s", 0.0))
    assert wait_until(lambda: float(sim.snapshot().get("recorded_s", 0.0)) >= start + seconds)


def test_the_panel_follows_sessions_started_elsewhere(tmp_path: Path, store: DemoStore) -> None:
    """Messages belong to a session, and the session's name is the one every client saves."""
    from app.sim.service import SimService

    settings = viewer_settings(tmp_path, simulation=True)
    sim = SimService(store=store, settings=settings)
    sim.start()
    service = ViewerService(settings, store, sim, load_robot=False, poll_hz=50.0)
    service.start()
    gui, live = service.gui, service.live
    assert gui is not None and live is not None
    try:
        gui.scene.value = "free"  # type: ignore[misc]
        gui.start_teaching()
        first = sim.snapshot()["session_id"]
        p = np.asarray(sim.snapshot()["drag_target"]["position"])
        q = np.asarray(sim.snapshot()["drag_target"]["orientation"])
        sim.set_hand_target(p + np.array([0.01, 0.0, 0.0]), q)
        assert wait_until(lambda: len(live.live_path()) > 2)
        held_for(sim, 0.7)  # an upload needs 0.5 s of motion too
        gui.stop_teaching()
        assert gui.teach_message.content.startswith("saved demo ")
        assert not gui.fit.disabled
        # a page starts the next session, named there: the panel drops the last one's messages
        sim.teach_start("drill", name="typed on the page")
        assert wait_until(lambda: gui.session_id == sim.snapshot()["session_id"] != first)
        assert gui.teach_message.content == "Teaching: drag the gizmo, then stop and save."
        assert gui.fit_message.content == "" and gui.fit.disabled
        assert gui.name.value == "typed on the page" and gui.scene.value == "drill"
        assert wait_until(lambda: len(live.live_path()) == 0)  # the old path is gone
        geo = sim.snapshot()["scene_geometry"]
        hub = np.asarray(geo["center"]) - float(geo["handle_offset"]) * np.asarray(geo["axis"])
        sim.set_hand_target(hub + 0.13 * np.asarray(geo["e2"]), q)
        held_for(sim, 0.7)
        gui.stop_teaching()  # stopped in the viewer: saved under the page's name
        assert gui.teach_message.content.startswith("saved demo "), gui.teach_message.content
        assert [d["name"] for d in store.list_demos()].count("typed on the page") == 1
    finally:
        service.stop()
        sim.stop()


def test_the_offset_checkbox_follows_the_offset_in_use(viewer: ViewerService) -> None:
    gui = viewer.gui
    assert gui is not None and not gui.offset.value
    viewer.set_offset(True)  # as the API's "offset": true does
    assert gui.offset.value and viewer.data.offset_models
    viewer.set_offset(False)
    assert not gui.offset.value and not viewer.data.offset_models


def test_routes_need_the_token_when_one_is_set(tmp_path: Path) -> None:
    settings = viewer_settings(tmp_path, token="s3cret")
    with TestClient(create_app(settings)) as client:
        assert client.get("/api/viewer").status_code == 401
        assert client.post("/api/viewer/show", json={"demo_id": "x"}).status_code == 401
        ok = client.get("/api/viewer", headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200 and ok.json()["enabled"] is False


# ---------------------------------------------------------------------- the comparison
def test_comparison_reads_at_a_glance(viewer: ViewerService, store: DemoStore) -> None:
    from app.viewer.drawn import DEMO_COLOR, MODEL_COLOR

    demo = periodic_demo()
    demo_id = store.add_demo(demo)["id"]
    skill = fit_skill(demo, {"n_basis": 15}).skill
    model_id = store.add_model(skill.to_dict(), {"name": "circle", "demo_id": demo_id})["id"]
    viewer.show_demo(demo_id)
    names = viewer.show_model(model_id)
    # a few ellipsoids per cycle, in the series' colour
    assert len([n for n in names if "/stiffness/" in n]) == N_ELLIPSOIDS == 8
    # pose frames are drawn in shades of their series' colour, never in RGB blue
    for group, color in ((f"/demos/{demo_id}", DEMO_COLOR), (f"/models/{model_id}", MODEL_COLOR)):
        colors = np.asarray(viewer.node(f"{group}/frames").colors).reshape(-1, 3)
        shades = {tuple(int(v) for v in c) for c in colors}
        assert shades == {tuple(color), tuple(round(0.5 * v) for v in color)}
    # the camera frames both: the middle of the drawn trails is straight ahead of it, panned
    # a little (left of the middle of the view, clear of the panel)
    framed = viewer.data.framed
    assert framed is not None
    middle = 0.5 * (demo.position.min(axis=0) + demo.position.max(axis=0))
    ahead = (framed[1] - framed[0]) / np.linalg.norm(framed[1] - framed[0])
    to_middle = (middle - framed[0]) / np.linalg.norm(middle - framed[0])
    assert 0.95 < float(ahead @ to_middle) < 0.999
    # the reproduction beside the demonstration: its group moves clear of the demo's extent
    offset = viewer.data.set_offset(True)
    root = viewer.data._groups[f"/models/{model_id}"]
    np.testing.assert_allclose(root.position, offset)
    span = float(np.ptp(demo.position[:, 1]))
    assert offset[1] <= -(span + 0.05) and offset[0] == offset[2] == 0.0
    # a model shown while the offset is on lands beside too
    viewer.show_model(model_id, periods=2)
    np.testing.assert_allclose(viewer.data._groups[f"/models/{model_id}"].position, offset)
    assert not np.allclose(viewer.data.set_offset(False), offset)
    np.testing.assert_allclose(viewer.data._groups[f"/models/{model_id}"].position, 0.0)


def test_task_geometry_is_drawn_in_its_scene(tmp_path: Path, store: DemoStore) -> None:
    sim = FakeSim(teach_snapshot())
    service = ViewerService(viewer_settings(tmp_path), store, sim, load_robot=False, poll_hz=50.0)
    service.start()
    live = service.live
    assert live is not None
    try:
        assert wait_until(lambda: live.knob is not None and bool(live.knob.visible))
        np.testing.assert_allclose(live.knob.position, [0.62, 0.0, 0.25], atol=1e-6)
        assert live.body is not None  # the handwheel disc
        np.testing.assert_allclose(live.body.position, [0.5, 0.0, 0.3])
        # a run in a new scene: the camera frames the knob's circle and the hand (panned right
        # of them, so they show left of the panel)
        assert wait_until(lambda: service.data.framed is not None)
        assert service.data.framed is not None
        look = service.data.framed[1] - np.array([0.5, 0.0, 0.3])
        assert 0.01 < float(np.linalg.norm(look)) < 0.2 and abs(look[2]) < 1e-9
        saw = teach_snapshot(t=2.0)
        saw["scene_geometry"] = {
            "type": "saw",
            "origin": [0.45, 0.0, 0.3],
            "axis": [1.0, 0.0, 0.0],
            "length": 0.8,
            "travel": 0.4,
        }
        saw["scene_state"] = {"saw_position": 0.1}
        with sim.lock:
            sim.snap = saw
        assert wait_until(lambda: live.knob is None and live.body is not None)
        assert wait_until(lambda: bool(live.body.visible))
        # the blade's middle: from the robot's handle at s = 0.1 to the partner's, 0.8 m on
        np.testing.assert_allclose(live.body.position, [0.45 + 0.1 + 0.4, 0.0, 0.3], atol=1e-6)
    finally:
        service.stop()


def test_panel_shows_what_the_arm_cannot_do_and_the_cycles() -> None:
    from app.viewer.gui import ViewerGui

    snap = teach_snapshot()
    snap.update(
        hand_error_m=0.034,
        following=False,
        blocked=[{"kind": "joint_limit", "message": "joint 4 is at its upper limit (0 deg)"}],
        cycles=2,
        period_s=2.41,
        period_note="2 of the 3 cycles needed to fit recognised",
        ready_to_fit=False,
        time_left_s=125.0,
        time_limit_s=600.0,
        asked_turns=2.5,
    )
    snap["scene_state"] = {"wheel_turns": 2.31}
    snap["progress"] = "2 turns so far, about 2.4 s each; keep going (1 more to fit)."
    text = ViewerGui.feedback_text(snap)
    # plain words: no "cycles recognised", no candidates, no normalised differences
    assert text.split("  \n") == [
        "**The arm cannot follow**: joint 4 is at its upper limit (0 deg).",
        "2 turns so far, about 2.4 s each; keep going (1 more to fit).",
    ]
    snap.update(blocked=[], following=False, hand_error_m=0.034, time_left_s=75.0)
    assert ViewerGui.feedback_text(snap).split("  \n") == [
        "The hand is catching up (3 cm behind).",
        "2 turns so far, about 2.4 s each; keep going (1 more to fit).",
        "1:15 left; then it saves by itself.",
    ]
    snap.update(following=True, hand_error_m=0.004, ready_to_fit=True, time_left_s=300.0)
    snap["progress"] = (
        "3 turns so far, about 2.4 s each: enough to fit. Stop and save when you like."
    )
    assert ViewerGui.feedback_text(snap) == f"**{snap['progress']}**"


def test_panel_fits_the_saved_demo_and_compares(viewer: ViewerService, store: DemoStore) -> None:
    demo_id = store.add_demo(periodic_demo(name="circle"))["id"]
    gui = viewer.gui
    assert gui is not None
    assert gui.fit.disabled  # nothing saved yet
    gui._saved(store.get_demo(demo_id))
    assert not gui.fit.disabled
    gui.fit_and_compare()
    models = store.list_models()
    assert len(models) == 1 and models[0]["demo_id"] == demo_id
    assert f"/demos/{demo_id}/trail" in viewer.node_names()
    assert f"/models/{models[0]['id']}/rollout" in viewer.node_names()
    assert gui.fit_message.content.startswith(f"Model {models[0]['id']} fitted (period ")
    assert "blue is the demonstration, orange the reproduction" in gui.fit_message.content
    assert gui.replay.disabled  # no simulation here to replay in


def test_the_camera_faces_a_cycle_that_lies_in_a_plane() -> None:
    from app.viewer.geometry import VIEW_DIRECTION, view_direction

    # the drill's knob circle, in the plane whose normal is the wheel axis (tilted 45 deg)
    axis = np.array([np.sqrt(0.5), 0.0, -np.sqrt(0.5)])
    e1, e2 = np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5)]), np.array([0.0, 1.0, 0.0])
    a = np.linspace(0.0, 2.0 * np.pi, 100)
    circle = 0.1 * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
    d = view_direction(circle)
    default = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
    assert abs(float(default @ axis)) < 0.1  # the default view sees that circle edge-on
    assert abs(float(d @ axis)) > 0.6 and d[2] > 0  # the chosen one sees it open, from above
    # a straight stroke (the saw) has no plane to face: the default direction
    line = np.outer(np.linspace(-0.2, 0.2, 50), [np.sqrt(0.5), np.sqrt(0.5), 0.0])
    np.testing.assert_allclose(view_direction(line), default)


def test_the_reproduction_moves_beside_the_demo_in_the_demo_s_own_plane() -> None:
    from app.viewer.geometry import offset_direction

    a = np.linspace(0.0, 2.0 * np.pi, 60)
    # a wheel facing the robot (its plane x-z, normal y): beside it along -y would put the
    # reproduction behind the demonstration, seen edge-on together
    wheel = np.stack([0.5 + 0.1 * np.cos(a), np.zeros_like(a), 0.4 + 0.1 * np.sin(a)], axis=1)
    u = offset_direction(wheel)
    assert abs(float(u[1])) < 1e-9 and abs(float(u[2])) < 1e-9 and abs(float(u[0])) == 1.0
    # a horizontal wiping circle, or a line: beside it along -y, as before
    flat = np.stack([0.5 + 0.1 * np.cos(a), 0.1 * np.sin(a), np.full_like(a, 0.3)], axis=1)
    np.testing.assert_allclose(offset_direction(flat), [0.0, -1.0, 0.0])
    np.testing.assert_allclose(offset_direction(np.outer(a, [1.0, 0.0, 0.0])), [0.0, -1.0, 0.0])
