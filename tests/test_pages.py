"""The browser page (static/): a real uvicorn server driven by headless Debian Chromium.

Chromium comes from Debian (`apt-get install chromium`, /usr/bin/chromium); the tests fail,
not skip, when it is missing, so CI cannot pass without running them.
"""

from __future__ import annotations

import io
import json
import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import pytest
import uvicorn
from playwright.sync_api import (
    Browser,
    ConsoleMessage,
    Locator,
    Page,
    Response,
    expect,
    sync_playwright,
)

from app.demo import Demonstration
from app.main import create_app
from app.mcap import write_demo
from app.settings import DEFAULT_STATIC_DIR, Settings
from tests.conftest import CHROMIUM, CHROMIUM_ARGS

TOKEN = "page-test-token"
#: every wait on the page (ms); fits of a few hundred samples take well under a second
WAIT_MS = 15_000
START_NS = 1_765_000_000_000_000_000


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass
class Server:
    url: str
    data_dir: Path
    server: uvicorn.Server
    thread: threading.Thread


def _start_server(
    data_dir: Path, token: str | None = None, viewer: bool = False, simulation: bool = False
) -> Server:
    port = _free_port()
    settings = Settings(
        data_dir=data_dir,
        port=port,
        token=token,
        simulation=simulation,
        viewer=viewer,
        viser_port=_free_port(),
        static_dir=DEFAULT_STATIC_DIR,
    ).validated()
    config = uvicorn.Config(
        create_app(settings), host="127.0.0.1", port=port, log_level="warning", lifespan="on"
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name=f"uvicorn-{port}", daemon=True)
    thread.start()
    deadline = time.monotonic() + 20.0
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError(f"uvicorn did not start on port {port}")
        time.sleep(0.05)
    return Server(f"http://127.0.0.1:{port}", data_dir, server, thread)


def _stop_server(srv: Server) -> None:
    srv.server.should_exit = True
    srv.thread.join(timeout=10.0)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, monkeypatch_module: None) -> Iterator[Server]:
    srv = _start_server(tmp_path_factory.mktemp("pages-data"))
    yield srv
    _stop_server(srv)


@pytest.fixture(scope="module")
def monkeypatch_module() -> Iterator[None]:
    """RPDMP_SIM=0 for the whole module: the page must work without the simulation."""
    mp = pytest.MonkeyPatch()
    mp.setenv("RPDMP_SIM", "0")
    yield
    mp.undo()


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if not CHROMIUM.is_file():
        pytest.fail(
            f"{CHROMIUM} is missing: the page tests need Debian's chromium "
            "(`apt-get install -y chromium`, or `make browser`); never `playwright install`",
            pytrace=False,
        )
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


@dataclass
class Console:
    """Console errors and uncaught exceptions of a page, minus the expected HTTP answers."""

    allowed: list[tuple[str, int]] = field(default_factory=list)  # (url path, status)
    errors: list[str] = field(default_factory=list)
    origin: str = ""  # when set, only messages from this origin count

    def on_console(self, msg: ConsoleMessage) -> None:
        if msg.type != "error":
            return
        url = str(msg.location.get("url", ""))
        m = re.search(r"status of (\d{3})", msg.text)
        if m and any(url.endswith(path) and int(m.group(1)) == st for path, st in self.allowed):
            return
        if self.origin and not url.startswith(self.origin):
            return  # another frame's page (the viser client in the 3D view iframe)
        self.errors.append(f"{msg.text} ({url})")


def _open(browser: Browser, url: str, allowed: list[tuple[str, int]]) -> tuple[Page, Console]:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page: Page = context.new_page()
    console = Console(allowed=allowed, origin="/".join(url.split("/")[:3]))
    page.on("console", console.on_console)
    page.on("pageerror", lambda exc: console.errors.append(f"uncaught: {exc}"))
    page.set_default_timeout(WAIT_MS)
    page.goto(url)
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    return page, console


#: the 3D viewer route is optional: a 404 from it is an expected answer, not a page error
VIEWER_404 = [("/api/viewer", 404)]


def _polyline(points: str | None) -> np.ndarray:
    """An SVG polyline's ``points`` as an (n, 2) array of pixel coordinates."""
    assert points, "empty polyline"
    return np.array([[float(v) for v in pair.split(",")] for pair in points.split()])


def _points(d: str | None) -> np.ndarray:
    """The dots of a scatter path (``M x y h0`` per point) as an (n, 2) array."""
    assert d, "empty scatter path"
    return np.array([[float(v) for v in m] for m in re.findall(r"M([-\d.]+) ([-\d.]+)h0", d)])


#: quantity and unit of every panel of the three phase figures
PHASE_PANELS = {
    "position": [("x", "m"), ("y", "m"), ("z", "m")],
    "orientation": [("θx", "rad"), ("θy", "rad"), ("θz", "rad"), ("angle from mean", "rad")],
    "stiffness": [(k, "N/m") for k in ("Kxx", "Kyy", "Kzz", "Kxy", "Kxz", "Kyz")],
}


def _check_phase_plots(roll: Locator) -> None:
    """Position, orientation and the six stiffness components against phase: each panel
    draws the demo's samples and the reproduction, labelled with its unit, under a legend;
    the demo's samples lie on the reproduction (the synthetic demo is fitted almost exactly)."""
    for channel, panels in PHASE_PANELS.items():
        fig = roll.locator(f"figure[data-channel='{channel}']")
        expect(fig.locator("ul.legend")).to_contain_text("demonstration")
        expect(fig.locator("ul.legend")).to_contain_text("reproduction")
        svgs = fig.locator("svg.plot")
        expect(svgs).to_have_count(len(panels))
        for k, (quantity, unit) in enumerate(panels):
            svg = svgs.nth(k)
            assert svg.get_attribute("data-quantity") == quantity
            expect(svg.locator("text.axis")).to_have_text(f"{quantity} ({unit})")
            expect(svg).to_contain_text("phase")
            demo_xy = _points(svg.locator("path.points.demo").get_attribute("d"))
            roll_xy = _polyline(svg.locator("polyline.line.rollout").get_attribute("points"))
            # three kept cycles of 125 pose samples; stiffness is recorded at every 4th
            assert len(demo_xy) >= (90 if channel == "stiffness" else 360)
            assert len(roll_xy) >= 600  # one 1.25 s period at 2 ms
            # the dots cover the whole period: the fold puts them at every phase
            assert np.ptp(demo_xy[:, 0]) > 0.95 * np.ptp(roll_xy[:, 0])
            on_rollout = np.interp(demo_xy[:, 0], roll_xy[:, 0], roll_xy[:, 1])
            # the fit error is < 1 px; a phase error of 1/8 period would be > 10 px on a
            # channel that varies (flat channels are drawn flat at mid-height)
            assert np.max(np.abs(on_rollout - demo_xy[:, 1])) < 2.0, (channel, quantity)


def _demo_mcap(n_cycles: float = 4.0, period: float = 1.25, rate: float = 100.0) -> bytes:
    """A hand circling with a rocking wrist and a breathing stiffness."""
    t = np.arange(round(n_cycles * period * rate)) / rate
    w = 2 * np.pi / period
    ph = w * t + 1.0  # the recording starts mid-cycle
    p = np.c_[0.5 + 0.1 * np.cos(ph), 0.1 * np.sin(ph), 0.4 + 0.03 * np.sin(2 * ph)]
    a = 0.3 * np.sin(ph)
    q = np.c_[np.cos(a / 2), np.zeros_like(t), 0.6 * np.sin(a / 2), 0.8 * np.sin(a / 2)]
    kt = t[::4]
    k = np.zeros((len(kt), 3, 3))
    k[:, 0, 0] = 400 + 100 * np.sin(w * kt + 1.0)
    k[:, 1, 1] = 600.0
    k[:, 2, 2] = 800 + 50 * np.cos(w * kt + 1.0)
    demo = Demonstration(
        t=t,
        position=p,
        orientation=q,
        stiffness_t=kt,
        stiffness=k,
        name="circle",
        scene="test",
        start_ns=START_NS,
    )
    buf = io.BytesIO()
    write_demo(demo, buf)
    return buf.getvalue()


#: the page's native ES modules, one per concern (no build step, no bundle)
PAGE_MODULES = {
    "main",
    "dom",
    "http",
    "state",
    "plot",
    "metrics",
    "demos",
    "models",
    "sim",
    "collab",
    "table",
    "viewer",
}


def test_page_loads_without_console_errors(browser: Browser, server: Server) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    scripts: dict[str, tuple[int, str]] = {}

    def on_response(r: Response) -> None:
        if r.url.endswith(".js"):
            scripts[r.url.rsplit("/", 1)[-1]] = (r.status, r.headers.get("content-type", ""))

    context.on("response", on_response)
    page = context.new_page()
    console = Console(allowed=VIEWER_404, origin=server.url)
    page.on("console", console.on_console)
    page.on("pageerror", lambda exc: console.errors.append(f"uncaught: {exc}"))
    page.set_default_timeout(WAIT_MS)
    page.goto(server.url + "/")
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    assert page.locator("script").evaluate_all(
        "s => s.map(e => [e.type, e.getAttribute('src')])"
    ) == [["module", "js/main.js"]]
    assert {name.removesuffix(".js") for name in scripts} == PAGE_MODULES
    for name, (status, ctype) in scripts.items():
        assert status in (200, 304) and "javascript" in ctype, (name, status, ctype)
    # every request stays on the studio's own origin (the page works offline)
    assert page.evaluate(
        "performance.getEntriesByType('resource').every(e => e.name.startsWith(location.origin))"
    )
    expect(page).to_have_title("rpdmp studio")
    expect(page.get_by_role("heading", name="Demonstrations")).to_be_visible()
    expect(page.locator("#demos-table")).to_contain_text("No demonstrations yet.")
    expect(page.locator("#viewer-status")).to_contain_text("3D viewer")
    # every button says what it does
    for button in page.locator("button:visible").all():
        assert (button.text_content() or "").strip(), "a visible button has no text"
    assert console.errors == []
    page.context.close()


def test_upload_fit_rollout(browser: Browser, server: Server, tmp_path: Path) -> None:
    page, console = _open(browser, server.url + "/", [*VIEWER_404, ("/api/demos", 415)])
    good = tmp_path / "circle.mcap"
    good.write_bytes(_demo_mcap())
    bad = tmp_path / "notes.mcap"
    bad.write_bytes(b"hello, this is not an MCAP file")

    page.get_by_label("MCAP file").set_input_files(str(bad))
    page.get_by_role("button", name="Upload").click()
    expect(page.locator("#upload-error")).to_contain_text("not an MCAP file")

    page.get_by_label("MCAP file").set_input_files(str(good))
    page.get_by_label("Name (optional)").fill("four circles")
    page.get_by_role("button", name="Upload").click()
    row = page.locator("#demos-table tbody tr", has_text="four circles")
    expect(row).to_have_count(1)
    expect(page.locator("#upload-error")).to_be_empty()
    # the store estimates the 1.25 s period of the synthetic circle
    expect(row.locator("td.period")).to_have_text(re.compile(r"^1\.2[45]\d* s$"))
    expect(row).to_contain_text("position, orientation, stiffness")
    expect(row.get_by_role("link", name="MCAP")).to_have_attribute("href", re.compile(r"/mcap$"))

    row.get_by_role("button", name="Fit four circles").click()
    page.get_by_label("Basis functions").fill("15")
    page.get_by_label("Orientation").select_option("so3")
    page.get_by_role("button", name="Fit model").click()
    result = page.locator("#fit-result")
    expect(result.locator("table.errors")).to_be_visible()
    for channel, unit in (("position", " mm"), ("orientation", " rad"), ("stiffness", " N/m")):
        mean_cell = result.locator(f"tr[data-channel='{channel}'] td[data-stat='mean']").first
        expect(mean_cell).to_contain_text(unit)
        mean = float(mean_cell.get_attribute("data-value") or "nan")
        assert 0.0 <= mean < {"position": 0.01, "orientation": 0.05, "stiffness": 20.0}[channel]
    expect(result).to_contain_text(re.compile(r"Period\s*1\.2[45]"))
    # the error says what it measures
    expect(result.locator("dl.measures")).to_contain_text("phase the fit assigned it")

    model_row = page.locator("#models-table tbody tr", has_text="four circles")
    expect(model_row).to_have_count(1)
    with page.expect_download() as download:
        model_row.get_by_role("link", name="JSON").click()
    assert download.value.suggested_filename == "four-circles.json"
    model = json.loads(Path(download.value.path()).read_text())
    assert model["format"] == "rpdmp.skill"
    with page.expect_download() as download:
        row.get_by_role("link", name="MCAP").click()
    assert download.value.suggested_filename == "four-circles.mcap"
    assert Path(download.value.path()).read_bytes()[:5] == b"\x89MCAP"

    model_row.get_by_role("button", name="Roll out four circles").click()
    page.get_by_label("Periods to roll out").fill("2")
    page.get_by_role("button", name="Run rollout").click()
    roll = page.locator("#rollout-result")
    # the rollout's own (time-aligned) errors come first, saying what they measure
    expect(roll.locator("table.errors").first).to_contain_text("Rollout error")
    expect(roll.locator("table.errors").first).to_contain_text("position")
    expect(roll.locator("dl.measures").first).to_contain_text("forward in time")
    _check_phase_plots(roll)
    # readable at 1280x800: nothing wider than the window
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    page.screenshot(path="/tmp/studio.png", animations="disabled", full_page=True)
    # and at a phone's width: one column, the wide tables scroll inside their cards
    page.set_viewport_size({"width": 420, "height": 800})
    assert page.evaluate("document.documentElement.scrollWidth") <= 420
    page.set_viewport_size({"width": 1280, "height": 800})

    # the simulation is disabled on this server: its 503 detail is shown, not a crash
    console.allowed.append(("/api/teach/scripted", 503))
    page.get_by_role("button", name="Record scripted demo").click()
    expect(page.locator("#teach-error")).to_have_text("the simulation is disabled")
    console.allowed.append(("/api/sim/replay", 503))
    page.get_by_role("button", name="Replay", exact=True).click()
    expect(page.locator("#replay-error")).to_have_text("the simulation is disabled")

    page.on("dialog", lambda dialog: dialog.accept())
    model_row.get_by_role("button", name="Delete four circles").click()
    expect(page.locator("#models-table")).to_contain_text("No models yet.")
    expect(page.locator("#rollout-form")).to_be_hidden()
    row.get_by_role("button", name="Delete four circles").click()
    expect(page.locator("#demos-table")).to_contain_text("No demonstrations yet.")
    expect(page.locator("#fit-form")).to_be_hidden()
    assert console.errors == []
    page.context.close()


def test_collaboration_table_editor(browser: Browser, server: Server) -> None:
    allowed = [*VIEWER_404, ("/api/collaboration/table", 422)]
    page, console = _open(browser, server.url + "/", allowed)
    field = page.get_by_label("Lateral stiffness (N/m)")
    expect(field).to_have_value("1000")
    field.fill("-5")
    page.get_by_role("button", name="Save table").click()
    error = page.locator("#collab-error")
    expect(error).to_contain_text("Lateral stiffness")  # the field in the page's words
    expect(field).to_have_attribute("aria-invalid", "true")
    expect(field).to_have_value("-5")  # the user's edit is kept

    page.get_by_label("Rule 2 rate (N/m/s)").fill("0")
    field.fill("1234.5")
    page.get_by_role("button", name="Save table").click()
    expect(error).to_contain_text("Rule 2, rate")
    expect(page.get_by_label("Rule 2 rate (N/m/s)")).to_have_attribute("aria-invalid", "true")

    page.get_by_label("Rule 2 rate (N/m/s)").fill("6000")
    page.get_by_role("button", name="Save table").click()
    expect(page.locator("#collab-status")).to_have_text("Saved.")
    expect(error).to_be_empty()

    page.reload()
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    expect(page.get_by_label("Lateral stiffness (N/m)")).to_have_value("1234.5")
    expect(page.get_by_label("Rule 2 rate (N/m/s)")).to_have_value("6000")

    # the schema's defaults restore the library's table once saved
    page.get_by_role("button", name="Reset to default").click()
    expect(page.get_by_label("Lateral stiffness (N/m)")).to_have_value("1000")
    page.get_by_role("button", name="Save table").click()
    expect(page.locator("#collab-status")).to_have_text("Saved.")
    page.reload()
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    expect(page.get_by_label("Rule 2 rate (N/m/s)")).to_have_value("8000")
    assert console.errors == []
    page.context.close()


def test_token_prompt(browser: Browser, tmp_path: Path) -> None:
    srv = _start_server(tmp_path / "data", token=TOKEN)
    try:
        upload = httpx.post(
            srv.url + "/api/demos",
            files={"file": ("circle.mcap", _demo_mcap(), "application/octet-stream")},
            headers={"Authorization": f"Bearer {TOKEN}"},
            timeout=30.0,
        )
        assert upload.status_code == 201, upload.text
        allowed = [(path, 401) for path in ("/api/demos", "/api/models", "/api/viewer")]
        allowed += [("/api/collaboration/table", 401), ("/api/schemas/collaboration_table", 401)]
        # a server without session cookies answers 404/405 there: the page falls back to a
        # Bearer header kept in sessionStorage
        has_session = httpx.post(
            srv.url + "/api/session", json={"token": TOKEN}, timeout=10.0
        ).status_code not in (404, 405)
        allowed += [("/api/session", 404), ("/api/session", 405)]
        page, console = _open(browser, srv.url + "/", allowed + VIEWER_404)
        expect(page.get_by_role("heading", name="Access token")).to_be_visible()
        page.get_by_label("Token", exact=True).fill(TOKEN)
        page.get_by_role("button", name="Use token").click()
        expect(page.get_by_role("heading", name="Access token")).to_be_hidden()
        row = page.locator("#demos-table tbody tr", has_text="circle")
        expect(row.locator("td.period")).to_contain_text("1.25 s")
        expect(page.get_by_label("Lateral stiffness (N/m)")).to_have_value("1000")
        stored = page.evaluate("sessionStorage.getItem('rpdmp-token')")
        if has_session:  # an HttpOnly cookie: the page keeps no copy of the token
            assert stored is None
            assert any(c.get("httpOnly") for c in page.context.cookies())
        else:
            assert stored == TOKEN
        # a plain link cannot carry the token: the page fetches the file with it
        with page.expect_download() as download:
            row.get_by_role("link", name="MCAP").click()
        assert Path(download.value.path()).read_bytes()[:5] == b"\x89MCAP"
        expect(page.locator("#demos-error")).to_be_empty()
        assert console.errors == []
        page.context.close()
    finally:
        _stop_server(srv)


def test_viewer_missing(browser: Browser, server: Server) -> None:
    """A server without the 3D viewer routes (404): the page says so and works without it."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.route(
        "**/api/viewer",
        lambda route: route.fulfill(
            status=404, content_type="application/json", body='{"detail": "Not Found"}'
        ),
    )
    page = context.new_page()
    console = Console(allowed=VIEWER_404, origin=server.url)
    page.on("console", console.on_console)
    page.on("pageerror", lambda exc: console.errors.append(f"uncaught: {exc}"))
    page.set_default_timeout(WAIT_MS)
    page.goto(server.url + "/")
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    expect(page.locator("#viewer-status")).to_have_text("3D viewer not available")
    expect(page.locator("#viewer iframe")).to_have_count(0)
    expect(page.locator("#viewer-error")).to_be_empty()
    expect(page.get_by_role("button", name="Show in 3D")).to_have_count(0)
    expect(page.get_by_label("Lateral stiffness (N/m)")).to_be_visible()
    assert console.errors == []
    context.close()


def test_viewer_enabled(browser: Browser, tmp_path: Path) -> None:
    srv = _start_server(tmp_path / "data", viewer=True)
    try:
        upload = httpx.post(
            srv.url + "/api/demos",
            files={"file": ("circle.mcap", _demo_mcap(), "application/octet-stream")},
            data={"name": "viewer circle"},
            timeout=30.0,
        )
        assert upload.status_code == 201, upload.text
        info = httpx.get(srv.url + "/api/viewer", timeout=10.0).json()
        assert info["enabled"] is True
        page, console = _open(browser, srv.url + "/", [])
        # under software WebGL (as here) the page asks the viewer for a lower pixel ratio
        src = re.compile("^" + re.escape(info["url"]) + r"(\?fixedDpr=[0-9.]+)?$")
        expect(page.locator("#viewer iframe")).to_have_attribute("src", src)
        expect(page.locator("#viewer iframe")).to_have_attribute("title", "3D viewer")
        page.get_by_role("button", name="Show viewer circle in 3D").click()
        expect(page.locator("#viewer-status")).to_have_text(
            "Showing viewer circle in the 3D view", timeout=WAIT_MS
        )
        expect(page.locator("#viewer-error")).to_be_empty()
        assert console.errors == []
        page.context.close()
    finally:
        _stop_server(srv)
