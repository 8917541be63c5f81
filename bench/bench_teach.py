"""Teaching by drag: how well the hand follows a mouse, how the crank answers, what it teaches.

Prints tables (no test times anything). Run from the repository root:

    .venv/bin/python bench/bench_teach.py            # everything (~2 min)
    .venv/bin/python bench/bench_teach.py --no-browser

The drags are scripted as a mouse sends them: a new target every 20-40 ms (not every 1 ms
step), with wobble and a shaky hand. Every run is unpaced (as fast as the machine allows); the
simulated time is what counts.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from app.fitting import fit_skill
from app.sim.scenes import DrillScene
from app.sim.tasks import replay_skill
from app.sim.teaching import InteractiveSession
from app.sim.world import DT

MOUSE_EVERY = 20  # steps (ms) between two targets from the mouse


def table(title: str, header: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print(f"\n{title}")
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))


def free_space() -> list[list[str]]:
    rows = []
    session = InteractiveSession("free")
    try:
        p0, q0 = session.hand_target
        still = p0 + np.array([0.05, 0.03, -0.02])  # a 6 cm jump of the gizmo
        session.drag(still, q0)
        for _ in range(500):
            session.step()
        e = float(np.linalg.norm(session.world.robot.read().position - still))
        rows.append(["still target, 6 cm jump", "after 0.5 s", f"{e * 1000:.2f} mm", "<= 5 mm"])
        for speed in (0.1, 0.3, 0.5):
            radius = 0.1
            w = speed / radius
            errs = []
            for k in range(int(4.0 / DT)):
                t = k * DT
                p = still + radius * np.array([math.cos(w * t) - 1.0, math.sin(w * t), 0.0])
                if k % MOUSE_EVERY == 0:
                    session.drag(p, q0)
                session.step()
                if t > 1.0:
                    errs.append(float(np.linalg.norm(session.world.robot.read().position - p)))
            target = "<= 2 cm" if speed == 0.3 else ""
            rows.append(
                [
                    f"target moving at {speed:g} m/s (circle r = 10 cm)",
                    "mean / max",
                    f"{np.mean(errs) * 100:.2f} / {np.max(errs) * 100:.2f} cm",
                    target,
                ]
            )
    finally:
        session.close()
    return rows


def drag_turns(
    session: InteractiveSession,
    turns: float,
    period: float,
    rng: np.random.Generator,
    *,
    wobble: bool,
) -> None:
    """Drag the gizmo ``turns`` times around the wheel at ``period`` s per turn, like a mouse:
    off the knob (13 +- 3 cm from the hub), a wavering rate, a shaky hand."""
    scene = session.world.scene
    assert isinstance(scene, DrillScene)
    hub = scene.center - scene.params.handle_offset * scene.axis
    a0 = scene.wheel_angle()
    duration = turns * period
    phase = 0.0
    k = 0
    q = session.guide.drag_orientation.copy()
    while phase < 2.0 * math.pi * turns:
        t = k * DT
        rate = 1.0 + (0.08 * math.sin(2.0 * math.pi * t / 4.3) if wobble else 0.0)
        phase = min(phase + 2.0 * math.pi / period * rate * DT, 2.0 * math.pi * turns)
        if k % MOUSE_EVERY == 0:
            a = a0 + phase + (0.1 * math.sin(2.0 * math.pi * t / 0.9) if wobble else 0.0)
            r = 0.13 + (0.03 * math.sin(2.0 * math.pi * t / 3.1) if wobble else 0.0)
            p = hub + r * (math.cos(a) * scene.e1 + math.sin(a) * scene.e2) - 0.03 * scene.axis
            if wobble:
                p = p + rng.normal(0.0, 0.002, 3)
            session.drag(p, q)
        session.step()
        k += 1
        if t > 3.0 * duration:
            break
    # let the wheel catch up with the drag (the person holds still, then clicks stop)
    for _ in range(300):
        session.step()


def drill() -> list[list[str]]:
    rows = []
    rng = np.random.default_rng(1)
    for period in (2.0, 4.0):
        session = InteractiveSession("drill")
        try:
            scene = session.world.scene
            assert isinstance(scene, DrillScene)
            drag_turns(session, 1.0, period, rng, wobble=False)
            rows.append(
                [
                    f"one circle dragged around the wheel in {period:g} s",
                    f"{scene.turns():.3f} turns",
                    "1.0 +- 0.05 turns",
                ]
            )
        finally:
            session.close()
    period = 2.5
    session = InteractiveSession("drill")
    try:
        scene = session.world.scene
        assert isinstance(scene, DrillScene)
        drag_turns(session, 5.0, period, rng, wobble=True)
        session.update_cycles()
        turned = scene.turns()
        demo = session.demonstration("bench drill")
        live = session.period
    finally:
        session.close()
    rows.append(["5 wobbly dragged turns (2.5 s each)", f"{turned:.3f} turns", "5 turns"])
    rows.append(
        [
            "live estimate while teaching",
            f"{session.n_cycles} cycles, period {live or float('nan'):.3f} s",
            "",
        ]
    )
    t0 = time.perf_counter()
    result = fit_skill(demo, {})
    fit_ms = (time.perf_counter() - t0) * 1000
    fitted = float(result.metrics["period_s"])
    rows.append(
        [
            "fitted period of that demo",
            f"{fitted:.4f} s ({abs(fitted - period) / period * 100:.2f} % off), "
            f"fit {fit_ms:.0f} ms",
            "<= 2 %",
        ]
    )
    _, rep = replay_skill(result.skill, "drill", 5)
    rows.append(
        [
            "its replay, 5 periods",
            f"{rep['wheel_turns']:.3f} turns of {rep['commanded_turns']:.3f} commanded, "
            f"{rep['status']}",
            "5 turns",
        ]
    )
    return rows


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def view_timing(width: int = 480, height: int = 360, *, load_robot: bool = True) -> list[list[str]]:
    """Time a headless Chromium from launch to the first frame with the scene drawn."""
    import contextlib
    import tempfile

    from playwright.sync_api import sync_playwright

    from app.api.viewer_proxy import standalone_app
    from app.settings import Settings
    from app.store import DemoStore
    from app.viewer import ViewerService
    from tests.conftest import serve

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp), simulation=False, viser_port=0)
        store = DemoStore(Path(tmp))
        viewer = ViewerService(settings, store, None, load_robot=load_robot)
        t0 = time.perf_counter()
        viewer.start()
        # a browser reaches viser only through a studio's /viewer/ (its own port refuses it)
        front = contextlib.ExitStack()
        page_url = front.enter_context(serve(standalone_app(viewer, settings, store))) + "/viewer/"
        live = viewer.live
        assert live is not None and viewer.server is not None and viewer.url is not None
        while load_robot and live.robot is None and time.perf_counter() - t0 < 60:
            time.sleep(0.05)
        rows.append(
            [
                "server: viser up, Panda URDF and meshes loaded",
                f"{time.perf_counter() - t0:.2f} s",
                "once per studio start",
            ]
        )
        try:
            with sync_playwright() as p:
                t0 = time.perf_counter()
                browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                t_launch = time.perf_counter() - t0
                page = browser.new_page(viewport={"width": width, "height": height})
                t1 = time.perf_counter()
                page.goto(page_url, wait_until="load")
                t_load = time.perf_counter() - t1
                while not viewer.server.get_clients() and time.perf_counter() - t1 < 120:
                    time.sleep(0.02)
                t_ws = time.perf_counter() - t1
                while viewer.first_frames < 1 and time.perf_counter() - t1 < 120:
                    time.sleep(0.02)
                t_frame = time.perf_counter() - t1
                paint = page.evaluate(
                    "() => (performance.getEntriesByName('first-contentful-paint')[0] || "
                    "{startTime: NaN}).startTime"
                )
                size = page.evaluate(
                    "() => performance.getEntriesByType('resource').reduce((a, r) => a + "
                    "(r.encodedBodySize || 0), 0) + (performance.getEntriesByType('navigation')"
                    "[0].encodedBodySize || 0)"
                )
                browser.close()
        finally:
            front.close()
            viewer.stop()
    rows += [
        ["Chromium launch", f"{t_launch:.2f} s", "not part of the page"],
        [
            "page: first contentful paint",
            f"{float(paint) / 1000:.2f} s",
            "viser's own page: 'connecting'",
        ],
        [
            "page: load event (viser client bundle)",
            f"{t_load:.2f} s",
            f"{size / 1e6:.1f} MB fetched",
        ],
        ["websocket connected", f"{t_ws:.2f} s", "the studio's loading notice from here"],
        [
            "first frame with the scene drawn",
            f"{t_frame:.2f} s",
            f"notice removed; {t_frame - t_ws:.2f} s after connecting",
        ],
    ]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-browser", action="store_true", help="skip the 3D view timing")
    parser.add_argument("--only-browser", action="store_true", help="only the 3D view timing")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if not args.only_browser:
        table(
            "Free space: the hand follows the gizmo",
            ["case", "measure", "error", "target"],
            free_space(),
        )
        table("Drill: the drag turns the crank", ["case", "result", "target"], drill())
    if not args.no_browser:
        for robot in (True, False):
            table(
                "3D view in headless Chromium (480 x 360, software WebGL; page times from "
                f"goto), {'with the Panda' if robot else 'without the Panda (empty scene)'}",
                ["step", "time", "note"],
                view_timing(load_robot=robot),
            )


if __name__ == "__main__":
    main()
