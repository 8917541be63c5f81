"""A real browser drags the teaching gizmo in the viser page and the simulated arm follows.

Debian's Chromium through Playwright, software WebGL, a small viewport so it stays quick. The
gizmo's arrow is found on screen by projecting it with the camera the client reports
(OpenCV convention: +z forward, +y down; ``fov`` vertical).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from app.api.viewer_proxy import standalone_app
from app.settings import Settings
from app.sim.service import SimService
from app.store import DemoStore
from app.viewer import ViewerService
from app.viewer.live import GIZMO_SCALE
from tests.conftest import serve

playwright = pytest.importorskip("playwright.sync_api")

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
W, H = 480, 360

pytestmark = [
    pytest.mark.timeout(120),
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="no Chromium at /usr/bin/chromium"),
]


def wait_until(condition: Callable[[], bool], timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def rotation(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def project(camera: object, point: np.ndarray) -> np.ndarray:
    """Pixel (x, y) of a world point in a W x H canvas seen by a viser client's camera."""
    r = rotation(np.asarray(camera.wxyz, dtype=float))  # type: ignore[attr-defined]
    p = r.T @ (np.asarray(point, dtype=float) - np.asarray(camera.position))  # type: ignore[attr-defined]
    f = 0.5 * H / math.tan(0.5 * float(camera.fov))  # type: ignore[attr-defined]
    return np.array([0.5 * W + f * p[0] / p[2], 0.5 * H + f * p[1] / p[2]])


@pytest.fixture
def teaching(tmp_path: Path) -> Iterator[tuple[SimService, ViewerService, str]]:
    """The simulation, the viewer and the address of its page (only a studio's /viewer/
    reaches viser's websocket)."""
    settings = Settings(data_dir=tmp_path / "recordings", simulation=True, viser_port=0)
    store = DemoStore(tmp_path / "recordings")
    sim = SimService(store=store, settings=settings)
    sim.start()
    viewer = ViewerService(settings, store, sim, load_robot=False, poll_hz=25.0)
    viewer.start()
    try:
        with serve(standalone_app(viewer, settings, store)) as url:
            yield sim, viewer, f"{url}/viewer/"
    finally:
        viewer.stop()
        sim.stop()


def test_dragging_the_gizmo_in_the_browser_moves_the_arm(
    teaching: tuple[SimService, ViewerService, str],
) -> None:
    sim, viewer, page_url = teaching
    live, server = viewer.live, viewer.server
    assert live is not None and server is not None and viewer.url is not None
    with playwright.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        try:
            page = browser.new_page(viewport={"width": W, "height": H})
            page.goto(page_url)
            assert wait_until(lambda: bool(server.get_clients()))
            client = next(iter(server.get_clients().values()))
            # teach once the page is up (the 1 kHz session would slow the page's start)
            sim.teach_start("free")
            assert wait_until(lambda: bool(live.gizmo.visible))
            assert wait_until(lambda: viewer.data.framed is not None)  # framed on the scene
            # the "Loading the 3D scene" notice goes when the page has drawn the scene once (it
            # sits over the left of the canvas until then, as a person would see)
            assert wait_until(lambda: viewer.first_frames >= 1, 60.0)
            gizmo = np.array(live.gizmo.position, dtype=float)
            # look at the gizmo from the front right, with it left of the middle (the panel
            # floats over the right half of a small window)
            eye = gizmo + np.array([0.30, 0.40, 0.30])
            forward = (gizmo - eye) / np.linalg.norm(gizmo - eye)
            right = np.cross(forward, [0.0, 0.0, 1.0])
            look_at = gizmo + 0.12 * right / np.linalg.norm(right)
            client.camera.position = eye
            client.camera.look_at = look_at
            assert wait_until(
                lambda: bool(np.allclose(client.camera.look_at, look_at, atol=1e-3)), 15.0
            )
            # a frame drawn after the gizmo and the camera arrived: the client's answer to a
            # render request comes after every message before it is applied and drawn
            client.get_render(24, 32, timeout=60.0)
            # grab the x arrow (it points along world x: the free scene's tool x) and pull
            # it 6 cm further along x
            grab = gizmo + 0.6 * GIZMO_SCALE * np.array([1.0, 0.0, 0.0])
            a = project(client.camera, grab)
            b = project(client.camera, grab + np.array([0.06, 0.0, 0.0]))
            assert 0 < a[0] < W / 2 and 0 < a[1] < H  # on the free part of the canvas
            start = np.array(sim.snapshot()["ee_position"])
            page.mouse.move(float(a[0]), float(a[1]))
            page.mouse.down()
            for i in range(1, 16):
                q = a + (b - a) * i / 15
                page.mouse.move(float(q[0]), float(q[1]))
                time.sleep(0.05)
            page.mouse.up()
        finally:
            browser.close()
    # the drag reached the session and the arm followed it
    moved_on_screen = wait_until(
        lambda: sim.snapshot()["drag_target"]["position"][0] > gizmo[0] + 0.03
    )
    assert moved_on_screen, (
        f"the drag from {a} to {b} (px) did not move the gizmo: drag target "
        f"{sim.snapshot()['drag_target']['position']}, gizmo {live.gizmo.position}"
    )
    drag = np.array(sim.snapshot()["drag_target"]["position"])
    assert drag[0] - gizmo[0] == pytest.approx(0.06, abs=0.02)
    assert abs(drag[1] - gizmo[1]) < 0.01 and abs(drag[2] - gizmo[2]) < 0.01
    assert wait_until(
        lambda: float(np.linalg.norm(np.array(sim.snapshot()["ee_position"]) - drag)) < 0.005
    )
    moved = np.array(sim.snapshot()["ee_position"]) - start
    assert moved[0] > 0.03
