"""Teaching by drag: how well the hand follows a mouse, how the crank answers, what it teaches.

Prints tables (no test times anything). Run from the repository root:

    .venv/bin/python bench/bench_teach.py            # everything (~4 min)
    .venv/bin/python bench/bench_teach.py --no-browser
    .venv/bin/python bench/bench_teach.py --view     # the 3D view's figures, PASS/FAIL (~1 min)

The drags are scripted as a mouse sends them: a new target every 20-40 ms (not every 1 ms
step), with wobble and a shaky hand. Those runs are unpaced (as fast as the machine allows);
the simulated time is what counts. ``--view`` drags in headless Chromium at a person's pace
while the session runs at 1 kHz on the wall clock, and judges each figure against its target.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import threading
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


def _ticks(stat_path: str) -> float:
    """utime + stime (s) from a /proc .../stat file (0 when it is gone)."""
    try:
        with open(stat_path) as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_by_thread() -> dict[str, float]:
    """CPU time (s) of this process by thread name (numbers dropped: a pool counts once),
    and ``"process"`` for the whole process (threads Python does not know included)."""
    out: dict[str, float] = {}
    for th in threading.enumerate():
        if th.native_id is None:
            continue
        name = re.sub(r"[-_]?\d+(_\d+)?$", "", th.name) or th.name
        out[name] = out.get(name, 0.0) + _ticks(f"/proc/self/task/{th.native_id}/stat")
    out["process"] = _ticks("/proc/self/stat")
    return out


def sched_of(name: str) -> tuple[float, float]:
    """Time (s) the thread called ``name`` ran and waited for a CPU (run queue), so far."""
    for th in threading.enumerate():
        if th.name == name and th.native_id is not None:
            try:
                with open(f"/proc/self/task/{th.native_id}/schedstat") as f:
                    ran, waited = (int(x) / 1e9 for x in f.read().split()[:2])
            except (OSError, ValueError):
                break
            return ran, waited
    return 0.0, 0.0


def cpu_of_children() -> float:
    """CPU time (s) of every process below this one (the browser and its driver)."""
    parent: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    mine, grew = {os.getpid()}, True
    while grew:
        more = {p for p, pp in parent.items() if pp in mine and p not in mine}
        grew = bool(more)
        mine |= more
    mine.discard(os.getpid())
    return sum(_ticks(f"/proc/{p}/stat") for p in mine)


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


RAF_COUNTER = (
    "window.__frames = 0; (function tick() { window.__frames++; requestAnimationFrame(tick); })();"
)

#: A mouse's drag as the system delivers it to the page: a ``pointermove`` every ``dt`` ms at
#: the point the hand has reached by then (a late timer skips ahead, as a system coalesces
#: moves for a busy page), dispatched inside the page so that no round trip through the
#: driver paces it. Returns how many moves the page took and over how long.
IN_PAGE_DRAG = """
async ({pts, dt}) => {
  const canvas = document.elementFromPoint(pts[0][0], pts[0][1]);
  const t0 = performance.now();
  let sent = 0;
  const at = [];
  return await new Promise((done) => {
    function step() {
      const now = performance.now() - t0;
      at.push(now);
      const k = Math.min(pts.length - 1, Math.floor(now / dt));
      canvas.dispatchEvent(new PointerEvent('pointermove', {
        clientX: pts[k][0], clientY: pts[k][1], pointerId: 1, pointerType: 'mouse',
        isPrimary: true, buttons: 1, bubbles: true, cancelable: true, view: window}));
      sent++;
      if (k >= pts.length - 1) done({sent: sent, elapsed: (performance.now() - t0) / 1000,
        target: canvas.tagName + '.' + canvas.className, at: at});
      else setTimeout(step, Math.max(0, (k + 1) * dt - now));
    }
    step();
  });
}
"""

#: A click on a panel button, timed inside the page until a text shows (or 30 s).
IN_PAGE_CLICK = """
async ({button, texts}) => {
  const b = [...document.querySelectorAll('button')].find(
    (e) => e.textContent.trim() === button);
  if (!b) return -1;
  const seen = () => texts.some((t) => document.body.innerText.includes(t));
  const t0 = performance.now();
  b.click();
  return await new Promise((done) => {
    const check = () => {
      if (seen()) done((performance.now() - t0) / 1000);
      else if (performance.now() - t0 > 30000) done(-1);
      else requestAnimationFrame(check);
    };
    const obs = new MutationObserver(() => { if (seen()) { obs.disconnect();
      done((performance.now() - t0) / 1000); } });
    obs.observe(document.body, {subtree: true, childList: true, characterData: true});
    check();
  });
}
"""


def _rotation(wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = wxyz
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _project(camera: object, point: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel (x, y) of a world point seen by a viser client's camera (OpenCV convention)."""
    r = _rotation(np.asarray(camera.wxyz, dtype=float))  # type: ignore[attr-defined]
    p = r.T @ (np.asarray(point, dtype=float) - np.asarray(camera.position))  # type: ignore[attr-defined]
    f = 0.5 * height / math.tan(0.5 * float(camera.fov))  # type: ignore[attr-defined]
    return np.array([0.5 * width + f * p[0] / p[2], 0.5 * height + f * p[1] / p[2]])


def judged(figure: str, measured: str, target: str, ok: bool, note: str = "") -> list[str]:
    """A table row for a figure with a target: PASS or FAIL in its own column."""
    return [figure, measured, target, "PASS" if ok else "FAIL", note]


def with_results(rows: list[list[str]]) -> list[list[str]]:
    """Rows of four columns (no target to judge) get an empty result column."""
    return [r if len(r) == 5 else [*r[:3], "", *r[3:]] for r in rows]


def _circle_errors(
    t: np.ndarray, p: np.ndarray, center: np.ndarray, e1: np.ndarray, e2: np.ndarray
) -> tuple[float, float, float]:
    """Max distance (m) of the path from its best circle in the wheel plane, max distance from
    that circle run at one constant rate (a smooth drag; a staircase shows here), and the
    period (s) of that constant rate."""
    rel = p - center
    x, y = rel @ e1, rel @ e2
    radius = float(np.mean(np.hypot(x, y)))
    n = np.cross(e1, e2)
    radial = np.sqrt((np.hypot(x, y) - radius) ** 2 + (rel @ n - float(np.mean(rel @ n))) ** 2)
    angle = np.unwrap(np.arctan2(y, x))
    rate, a0 = np.polyfit(t, angle, 1)
    smooth = (
        center
        + float(np.mean(rel @ n)) * n
        + radius * (np.cos(a0 + rate * t)[:, None] * e1 + np.sin(a0 + rate * t)[:, None] * e2)
    )
    return (
        float(radial.max()),
        float(np.linalg.norm(p - smooth, axis=1).max()),
        abs(2.0 * math.pi / rate),
    )


def view_figures(
    width: int = 800,
    height: int = 560,
    turns: int = 4,
    turn_s: float = 3.0,
    query: str = "?fixedDpr=0.5",
    sim_pace: bool = False,
    dump: str = "",
) -> list[list[str]]:
    """The 3D view as a person uses it, in headless Chromium with software WebGL, while a
    teaching session runs at 1 kHz: the robot's first frame, frames per second while dragging
    the gizmo around the drill's wheel (mouse events every 16 ms), the panel's answer to a
    click, and how the recording follows the drag."""
    import contextlib
    import tempfile

    from playwright.sync_api import sync_playwright

    from app.api.viewer_proxy import standalone_app
    from app.settings import Settings
    from app.sim.service import SimService
    from app.store import DemoStore
    from app.viewer import ViewerService
    from tests.conftest import serve

    rows: list[list[str]] = []

    def say(text: str) -> None:
        print(f"  ... {text}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(data_dir=Path(tmp), simulation=True, viser_port=0)
        store = DemoStore(Path(tmp))
        sim = SimService(store=store, settings=settings)
        sim.start()
        viewer = ViewerService(settings, store, sim)
        t0 = time.perf_counter()
        viewer.start()
        live, server = viewer.live, viewer.server
        assert live is not None and server is not None and viewer.url is not None
        # a browser reaches viser only through a studio's /viewer/ (its own port refuses it)
        front = contextlib.ExitStack()
        page_url = (
            front.enter_context(serve(standalone_app(viewer, settings, store))) + "/viewer/" + query
        )
        while live.robot is None and time.perf_counter() - t0 < 120:
            time.sleep(0.05)
        rows.append(
            [
                "server: Panda loaded (decimated meshes)",
                f"{time.perf_counter() - t0:.1f} s",
                "",
                "once per studio start",
            ]
        )
        targets = [0]
        stamped = [0]  # targets that came with the page's time of the move
        set_target = sim.set_hand_target
        delivered: list[tuple[float, np.ndarray]] = []  # (wall clock, hand target) as received
        turned_to: list[np.ndarray] = []  # the orientation of each
        clock: list[tuple[float, float]] = []  # (wall clock, simulated time) during the drag

        def counted(*args: object, **kwargs: object) -> object:
            targets[0] += 1
            stamp = kwargs.get("stamp")  # the page's time of the move, when it sent one
            stamped[0] += stamp is not None
            at = time.perf_counter() if stamp is None else float(stamp)  # type: ignore[arg-type]
            delivered.append((at, np.array(args[0], dtype=float)))
            turned_to.append(np.array(args[1], dtype=float))
            return set_target(*args, **kwargs)  # type: ignore[arg-type]

        def read_clock(stop: threading.Event) -> None:
            while not stop.is_set():
                clock.append((time.perf_counter(), float(sim.snapshot()["time"])))
                stop.wait(0.02)

        sim.set_hand_target = counted  # type: ignore[method-assign]
        say("robot loaded; teaching")
        sim.teach_start("drill", name="bench drag")  # the 1 kHz session runs from here
        try:
            with sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": width, "height": height})
                page.add_init_script(RAF_COUNTER)
                t1 = time.perf_counter()
                page.goto(page_url)
                while viewer.first_frames < 1 and time.perf_counter() - t1 < 120:
                    time.sleep(0.02)
                t_robot = time.perf_counter() - t1
                rows.append(
                    judged(
                        "robot on screen after opening /viewer/",
                        f"{t_robot:.1f} s",
                        "<= 5 s",
                        t_robot <= 5.0,
                        "first frame drawn with every scene message",
                    )
                )
                say("first frame")
                client = next(iter(server.get_clients().values()))
                while not live.gizmo.visible:
                    time.sleep(0.02)
                time.sleep(1.0)  # the camera framed on the task reaches the client
                cam = client.camera
                g = np.asarray(live.gizmo.position, dtype=float)
                r = _rotation(np.asarray(live.gizmo.wxyz, dtype=float))
                scale = float(getattr(live.gizmo, "scale", 0.2))
                handle = r @ np.array([0.24 * scale, 0.24 * scale, 0.0])  # the xy plane square
                geo = sim.snapshot()["scene_geometry"]
                axis = np.asarray(geo["axis"], dtype=float)
                e1, e2 = np.asarray(geo["e1"], dtype=float), np.asarray(geo["e2"], dtype=float)
                hub = np.asarray(geo["center"]) - float(geo["handle_offset"]) * axis
                rel = g - hub
                a_start = math.atan2(float(rel @ e2), float(rel @ e1))
                rad = float(np.hypot(rel @ e1, rel @ e2))
                off = float(rel @ axis)

                def point(angle: float) -> np.ndarray:
                    return hub + off * axis + rad * (math.cos(angle) * e1 + math.sin(angle) * e2)

                # a person's pace on the wall clock (with --sim-pace: slowed to the rate the
                # 1 kHz loop ran at just before, a diagnostic of a machine too busy for it)
                w0, s0 = time.perf_counter(), float(sim.snapshot()["time"])
                time.sleep(1.5)
                rtf_before = (float(sim.snapshot()["time"]) - s0) / (time.perf_counter() - w0)
                wall_turn = turn_s / min(1.0, max(0.25, rtf_before)) if sim_pace else turn_s
                say(f"simulation at {rtf_before:.2f} x real time: {wall_turn:.1f} s per turn")
                say("gizmo visible; dragging")
                start_px = _project(cam, g + handle, width, height)
                page.mouse.move(float(start_px[0]), float(start_px[1]))
                page.mouse.down()
                f0 = int(page.evaluate("window.__frames"))
                n_moves = int(turns * wall_turn / 0.016)
                pts = [
                    [
                        float(c)
                        for c in _project(
                            cam,
                            point(a_start + 2.0 * math.pi * turns * k / n_moves) + handle,
                            width,
                            height,
                        )
                    ]
                    for k in range(n_moves + 1)
                ]
                t_drag = time.perf_counter()
                sim_t0 = float(sim.snapshot()["time"])
                skipped0 = sim.teach_skipped_s
                clock_stop = threading.Event()
                clock_thread = threading.Thread(target=read_clock, args=(clock_stop,))
                clock_thread.start()
                cpu0, kids0, sched0 = cpu_by_thread(), cpu_of_children(), sched_of("sim")
                done = page.evaluate(IN_PAGE_DRAG, {"pts": pts, "dt": 16.0})
                cpu1, kids1, sched1 = cpu_by_thread(), cpu_of_children(), sched_of("sim")
                drag_s = float(done["elapsed"])
                sent = int(done["sent"])
                sim_drag = float(sim.snapshot()["time"]) - sim_t0  # the session's own clock
                skipped = sim.teach_skipped_s - skipped0
                wall_drag = time.perf_counter() - t_drag
                f1 = int(page.evaluate("window.__frames"))
                say(f"{sent} moves in {drag_s:.1f} s on {done['target']}")
                px = pts[-1]
                page.mouse.move(px[0], px[1])
                page.mouse.up()
                time.sleep(0.3)
                clock_stop.set()
                clock_thread.join()
                fps = (f1 - f0) / drag_s
                used = {k: (cpu1.get(k, 0.0) - cpu0.get(k, 0.0)) / wall_drag for k in cpu1}
                sim_cpu = used.pop("sim", 0.0)
                studio = used.pop("process", 0.0)
                busiest = sorted(used.items(), key=lambda kv: -kv[1])[:3]
                ran, queued = ((b - a) / wall_drag for a, b in zip(sched0, sched1, strict=True))
                rows.append(
                    [
                        "CPU while dragging (cores): simulation / studio / browser",
                        f"{sim_cpu:.2f} / {studio:.2f} / {(kids1 - kids0) / wall_drag:.2f}",
                        "",
                        "studio's busiest other threads: "
                        + ", ".join(f"{k} {v:.2f}" for k, v in busiest),
                    ]
                )
                rows.append(
                    [
                        "simulation thread while dragging: on a CPU / waiting for one",
                        f"{ran * 100:.0f} % / {queued * 100:.0f} %",
                        "",
                        "of the wall clock; the rest it sleeps (ahead of time, or the GIL)",
                    ]
                )
                rows.append(
                    judged(
                        "frames per second while dragging",
                        f"{fps:.1f}",
                        ">= 20",
                        fps >= 20.0,
                        f"requestAnimationFrame callbacks, {width} x {height}",
                    )
                )
                rows.append(
                    [
                        "mouse moves the page took / hand targets received",
                        f"{sent} / {targets[0]}",
                        f"{1 / 0.016:.0f} per s",
                        f"{sent / drag_s:.0f} moves per s for {drag_s:.1f} s; "
                        f"{stamped[0]} targets stamped with the page's time",
                    ]
                )
                page_gaps = np.diff(np.asarray(done["at"], dtype=float))
                rows.append(
                    [
                        "gaps between the page's moves: median / 90 % / longest",
                        " / ".join(f"{g:.0f}" for g in np.percentile(page_gaps, [50, 90, 100]))
                        + " ms",
                        "16 ms",
                        "a late move carries the mouse's position at that time",
                    ]
                )
                rows.append(
                    [
                        "drag: turns, wall clock per turn",
                        f"{turns} x {wall_turn:.1f} s",
                        "2-4 s a turn",
                        f"simulation at {rtf_before:.2f} x real time before the drag"
                        + (" (drag slowed to match)" if sim_pace and rtf_before < 0.99 else ""),
                    ]
                )
                time.sleep(1.0)  # the person holds still, then clicks stop
                say("drag done; stop")
                t2 = time.perf_counter()
                t_answer = page.evaluate(
                    IN_PAGE_CLICK,
                    {"button": "Stop and save", "texts": ["Saving the recording", "saved demo"]},
                )
                while sim.mode != "idle" and time.perf_counter() - t2 < 60:
                    time.sleep(0.02)
                t_saved = time.perf_counter() - t2
                rows.append(
                    judged(
                        "panel click answered ('Stop and save')",
                        f"{t_answer:.2f} s",
                        "<= 0.5 s",
                        0.0 <= t_answer <= 0.5,
                        f"saved after {t_saved:.2f} s",
                    )
                )
                say("stopped; start")
                page.wait_for_timeout(500)
                t3 = time.perf_counter()
                t_answer = page.evaluate(
                    IN_PAGE_CLICK,
                    {
                        "button": "Start teaching",
                        "texts": ["Starting a session", "Teaching: drag the gizmo"],
                    },
                )
                while sim.mode != "teach" and time.perf_counter() - t3 < 60:
                    time.sleep(0.02)
                rows.append(
                    judged(
                        "panel click answered ('Start teaching')",
                        f"{t_answer:.2f} s",
                        "<= 0.5 s",
                        0.0 <= t_answer <= 0.5,
                        f"session running after {time.perf_counter() - t3:.2f} s",
                    )
                )
                browser.close()
        finally:
            if sim.mode == "teach":
                sim.teach_stop(save=False)
            front.close()
            viewer.stop()
            sim.stop()
        demos = [d for d in store.list_demos() if d.get("name") == "bench drag"]
        if not demos:
            rows.append(["recording", "not saved", "", ""])
            return rows
        demo = store.load_demo(demos[0]["id"])
        t = np.asarray(demo.t)
        p = np.asarray(demo.position)
        if dump:  # the raw series, to look at a figure closely
            np.savez(
                dump,
                t=t,
                position=p,
                orientation=np.asarray(demo.orientation),
                delivered_wall=np.array([w for w, _ in delivered]),
                delivered=np.array([q for _, q in delivered]),
                clock=np.array(clock),
                drag_wall=np.array([t_drag, t_drag + wall_drag]),
                hub=hub + off * axis,
                e1=e1,
                e2=e2,
            )
        # the steady part of the drag: the recording may be cropped (its clock then starts
        # later), so it is chosen by the hand's progress around the hub, 5 % to 95 % of it
        rel_p = p - (hub + off * axis)
        turned = np.unwrap(np.arctan2(rel_p @ e2, rel_p @ e1))
        turned = np.abs(turned - turned[0])
        total = float(turned.max())
        keep = (turned > 0.05 * total) & (turned < 0.95 * total)
        rows.append(
            ["recording: turns around the hub", f"{total / (2 * math.pi):.2f}", f"{turns}", ""]
        )
        radial, smooth, rate_period = _circle_errors(t[keep], p[keep], hub + off * axis, e1, e2)
        drag_period = drag_s / turns
        # the recording's clock is the simulation's: on a loaded machine the 1 kHz loop can
        # fall behind the wall clock, and the drag then spans fewer simulated seconds
        rtf = sim_drag / wall_drag
        rows.append(
            [
                "simulation's rate during the drag",
                f"{rtf:.2f} x real time",
                "1.00",
                f"{sim_drag:.2f} simulated s in {wall_drag:.2f} s; the clock skipped "
                f"{skipped:.2f} s (behind by more than the lag allowed)",
            ]
        )
        sim_period = drag_period * rtf
        # the drag as the simulation received it: each hand target on the simulated clock
        wall_c, sim_c = np.array(clock).T
        d_wall = np.array([w for w, _ in delivered if t_drag <= w <= wall_c[-1]])
        d_pos = np.array([q for w, q in delivered if t_drag <= w <= wall_c[-1]])
        d_sim = np.interp(d_wall, wall_c, sim_c)
        rel_d = d_pos - (hub + off * axis)
        d_angle = np.unwrap(np.arctan2(rel_d @ e2, rel_d @ e1))
        d_rate = float(np.polyfit(d_sim, d_angle, 1)[0])
        delivered_period = abs(2.0 * math.pi / d_rate)
        rows.append(
            [
                "drag as delivered: hand targets, simulated clock",
                f"{len(d_sim)} in {d_sim[-1] - d_sim[0]:.2f} s",
                "",
                f"period {delivered_period:.3f} s (angle vs simulated time)",
            ]
        )
        # the recording against that drag: both angles aligned at half their progress
        r_angle = np.unwrap(np.arctan2(rel_p @ e2, rel_p @ e1))
        sign = 1.0 if r_angle[-1] >= r_angle[0] else -1.0
        r_prog, d_prog = sign * (r_angle - r_angle[0]), sign * (d_angle - d_angle[0])
        t_mid_r = float(np.interp(0.5 * r_prog.max(), np.maximum.accumulate(r_prog), t))
        t_mid_d = float(np.interp(0.5 * d_prog.max(), np.maximum.accumulate(d_prog), d_sim))
        # the hand follows its target with a lag: the shift (within 1 s) that brings the
        # recording closest to the delivered targets, then the distance that remains
        tk, pk = t[keep], p[keep]

        def gap(shift: float) -> np.ndarray:
            ts = tk + shift
            inside = (ts >= d_sim[0]) & (ts <= d_sim[-1])
            target = np.stack([np.interp(ts[inside], d_sim, d_pos[:, i]) for i in range(3)], 1)
            return np.asarray(np.linalg.norm(pk[inside] - target, axis=1))

        base = t_mid_d - t_mid_r
        shifts = base + np.arange(-1.0, 1.0, 0.005)
        best = float(shifts[int(np.argmin([np.median(gap(x)) for x in shifts]))])
        along = gap(best)
        from app.fitting import FitError

        why = "the fit gave no period"
        try:
            fitted = float(fit_skill(demo, {}).metrics["period_s"])
        except FitError as exc:
            say(f"no fit: {exc}")
            fitted, why = float("nan"), str(exc)[:60]
        busy = (
            f" (the machine was too busy for real time: {skipped:.1f} s skipped)"
            if skipped > 0.05
            else ""
        )
        if math.isnan(fitted):
            rows.append(
                judged(
                    "recording's period (fit) against the drag's (wall clock)",
                    "no fit",
                    "within 3 %",
                    False,
                    why + busy,
                )
            )
        else:
            off_pct = abs(fitted - drag_period) / drag_period * 100
            rows.append(
                judged(
                    "recording's period (fit) against the drag's (wall clock)",
                    f"{fitted:.3f} / {drag_period:.3f} s",
                    "within 3 %",
                    off_pct <= 3.0,
                    f"{off_pct:.1f} % off: what a person sees in the saved recording" + busy,
                )
            )
            rows.append(
                [
                    "  the same against the drag on the simulated clock",
                    f"{fitted:.3f} / {sim_period:.3f} s",
                    "",
                    f"{abs(fitted - sim_period) / sim_period * 100:.1f} % off (the drag's wall "
                    "period times the simulation's rate)",
                ]
            )
            rows.append(
                [
                    "  the same against the delivered targets' period",
                    f"{fitted:.3f} / {delivered_period:.3f} s",
                    "",
                    f"{abs(fitted - delivered_period) / delivered_period * 100:.1f} % off",
                ]
            )
        rows.append(
            [
                "recording's constant-rate period (angle vs time)",
                f"{rate_period:.3f} s",
                "",
                f"{abs(rate_period - drag_period) / drag_period * 100:.1f} % off the drag's",
            ]
        )
        rows.append(["path: max distance from its circle", f"{radial * 1000:.1f} mm", "", ""])
        rows.append(
            judged(
                "path: max distance from a smooth circle (constant rate)",
                f"{smooth * 1000:.1f} mm",
                "<= 5 mm",
                smooth <= 0.005,
                "a staircase, or the clock slowing or skipping, shows here" + busy,
            )
        )
        rows.append(
            [
                "path: max distance from the delivered targets (lag removed)",
                f"{float(along.max()) * 1000:.1f} mm",
                "",
                f"median {float(np.median(along)) * 1000:.1f} mm, hand "
                f"{(best - base) * 1000:+.0f} ms from the mid-turn alignment",
            ]
        )
    # the studio's part alone: the same targets, at the times they arrived, into a session
    # that keeps real time (no browser competing for the CPU)
    say("the delivered drag into the simulation alone")
    d_all = [(w, q, o) for (w, q), o in zip(delivered, turned_to, strict=True) if w >= t_drag]
    alone = replay_delivered(d_all, hub + off * axis, e1, e2)
    if alone is not None:
        a_smooth, a_period, a_fit = alone
        rows.append(
            [
                "the delivered drag replayed at real time: period (fit) / path from a smooth "
                "circle",
                f"{a_fit:.3f} s / {a_smooth * 1000:.1f} mm",
                "",
                f"{abs(a_fit - drag_period) / drag_period * 100:.1f} % off the drag's "
                f"(constant rate {a_period:.3f} s); the studio's part alone, as on a machine "
                "with a core to spare",
            ]
        )
    return rows


def replay_delivered(
    delivered: list[tuple[float, np.ndarray, np.ndarray]],
    center: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
) -> tuple[float, float, float] | None:
    """The hand targets a viewer delivered (wall clock, position, orientation), played into a
    new drill session at the times they arrived, stepped as fast as the machine allows (its
    clock is exact): the recording's distance from a smooth circle, its constant-rate period
    and its fitted period (None when it does not fit)."""
    from app.fitting import FitError

    if len(delivered) < 2:
        return None
    session = InteractiveSession("drill")
    try:
        w0 = delivered[0][0]
        i = 0
        times, points = [], []
        for _ in range(int((delivered[-1][0] - w0 + 1.5) / DT)):
            now = session.time
            while i < len(delivered) and delivered[i][0] - w0 <= now:
                session.drag(delivered[i][1], delivered[i][2], at=delivered[i][0] - w0)
                i += 1
            if not session.step():
                return None
            times.append(session.time)
            points.append(session.world.robot.read().position)
        t, p = np.asarray(times), np.asarray(points)
        rel = p - center
        turned = np.abs(np.unwrap(np.arctan2(rel @ e2, rel @ e1)))
        turned = np.abs(turned - turned[0])
        keep = (turned > 0.05 * turned.max()) & (turned < 0.95 * turned.max())
        _, smooth, rate_period = _circle_errors(t[keep], p[keep], center, e1, e2)
        try:
            fitted = float(fit_skill(session.demonstration("bench replay"), {}).metrics["period_s"])
        except FitError:
            fitted = float("nan")
        return smooth, rate_period, fitted
    finally:
        session.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-browser", action="store_true", help="skip the 3D view timing")
    parser.add_argument("--only-browser", action="store_true", help="only the 3D view timing")
    parser.add_argument(
        "--view", action="store_true", help="only the 3D view figures (robot, fps, click, drag)"
    )
    parser.add_argument(
        "--query",
        default="?fixedDpr=0.5",
        help="appended to /viewer/ in --view (default: the pixel ratio the studio's page asks "
        "for under software WebGL, static/js/viewer.js; '' for the client's own choice)",
    )
    parser.add_argument(
        "--sim-pace",
        action="store_true",
        help="in --view, slow the drag to the simulation's rate measured before it (a "
        "diagnostic: a person drags at a person's pace, a turn every 3 s of wall clock)",
    )
    parser.add_argument("--dump", default="", help="in --view, save the drag's raw series (.npz)")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (before)")
    if args.view or not args.no_browser:
        table(
            "3D view in headless Chromium (software WebGL), a teaching session at 1 kHz",
            ["figure", "measured", "target", "result", "note"],
            with_results(view_figures(query=args.query, sim_pace=args.sim_pace, dump=args.dump)),
        )
        print(f"load average {os.getloadavg()[0]:.2f} after the 3D view figures")
        if args.view:
            return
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
