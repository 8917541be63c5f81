"""The camera frames a teaching task with no part of the arm between it and the task."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.settings import Settings
from app.sim.tasks import snapshot_of
from app.sim.teaching import InteractiveSession
from app.store import DemoStore
from app.viewer import ViewerService
from app.viewer.server import task_outline

pytestmark = pytest.mark.timeout(120)


def triangles(urdf: Any) -> np.ndarray:
    """Every triangle (T, 3, 3) of the robot's drawn meshes, posed as the model is now."""
    scene = urdf.scene
    out = []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        if name not in scene.geometry:  # merged into its link's first piece
            continue
        mesh = scene.geometry[name]
        v = np.asarray(mesh.vertices, dtype=float) @ transform[:3, :3].T + transform[:3, 3]
        out.append(v[np.asarray(mesh.faces)])
    return np.concatenate(out)


def hidden(camera: np.ndarray, point: np.ndarray, tris: np.ndarray, touch: float) -> bool:
    """Whether a triangle farther than ``touch`` m from ``point`` crosses the line of sight
    from ``camera`` to it (Moller-Trumbore, every triangle at once)."""
    near = np.linalg.norm(tris.mean(axis=1) - point, axis=1) < touch
    tri = tris[~near]
    d = point - camera
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-12
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = camera - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    return bool(np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < 1)))


@pytest.fixture(scope="module")
def viewer(tmp_path_factory: pytest.TempPathFactory) -> Any:
    tmp = tmp_path_factory.mktemp("framing")
    settings = Settings(data_dir=Path(tmp), simulation=False, viser_port=0)
    service = ViewerService(settings, DemoStore(Path(tmp)), None, load_robot=True)
    service.start()
    try:
        import time

        deadline = time.monotonic() + 90
        while (service.live is None or service.live.urdf is None) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert service.live is not None and service.live.urdf is not None
        yield service
    finally:
        service.stop()


@pytest.mark.parametrize("scene", ["drill", "saw"])
def test_no_link_stands_between_the_camera_and_the_task(viewer: Any, scene: str) -> None:
    session = InteractiveSession(scene)
    try:
        snap = snapshot_of(session.world, None, "teaching", "teach")
    finally:
        session.close()
    viewer._framed_scene = ""  # frame afresh for this scene
    viewer.apply_snapshot(snap)
    assert viewer.data.framed is not None
    camera = np.asarray(viewer.data.framed[0], dtype=float)
    # the task as drawn: its outline (the knob's circle, the saw's stroke), finely sampled
    line = np.asarray(task_outline(snap["scene_geometry"]), dtype=float)
    points = np.concatenate(
        [np.linspace(line[i], line[i + 1], 8, endpoint=False) for i in range(len(line) - 1)]
    )
    tris = triangles(viewer.live.urdf)  # the arm posed at the snapshot's joints
    # (posed indeed: the drawn hand is at the simulated hand)
    hand = np.asarray(snap["ee_position"], dtype=float)
    drawn = viewer.live.urdf.get_transform(frame_to="panda_grasptarget")[:3, 3]
    np.testing.assert_allclose(drawn, hand, atol=1e-3)
    # the hand holds the knob (or the saw's handle): what touches the point looked at is not
    # in front of it
    blocked = [p for p in points if hidden(camera, p, tris, touch=0.06)]
    assert len(blocked) <= 0.02 * len(points), f"{len(blocked)} of {len(points)} points hidden"
    # and the cycle is still seen open, not edge-on (the drill's wheel)
    if scene == "drill":
        axis = np.asarray(snap["scene_geometry"]["axis"], dtype=float)
        look = np.asarray(viewer.data.framed[1], dtype=float) - camera
        assert abs(float(look @ axis)) / float(np.linalg.norm(look)) > 0.4
