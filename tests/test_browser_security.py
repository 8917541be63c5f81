"""Real headless Chromium against a real uvicorn server: the API docs work with the network
cut off, the viser client runs under /viewer/ through the studio's port after signing in, and
a page cannot open viser's internal port directly (``browser``: tests/conftest.py)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from playwright.sync_api import Browser, Route

from app.main import create_app
from app.settings import Settings
from tests.conftest import free_port, serve

TOKEN = "browser-token"
WAIT_MS = 20_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = free_port()
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("browser-security"),
        port=port,
        token=TOKEN,
        simulation=False,
        viewer=True,
        viser_port=free_port(),
    )
    with serve(create_app(settings), port=port) as url:
        yield url


def test_docs_render_with_the_network_cut_off(browser: Browser, server: str) -> None:
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    blocked: list[str] = []

    def only_local(route: Route) -> None:
        if route.request.url.startswith(server):
            route.continue_()
        else:
            blocked.append(route.request.url)
            route.abort()

    page.route("**/*", only_local)
    page.goto(server + "/docs")
    page.locator(".swagger-ui .info .title").filter(has_text="rpdmp studio").wait_for()
    page.locator(".opblock-tag", has_text="demos").first.wait_for()
    assert blocked == []
    context.close()


def test_the_viser_client_connects_through_the_studio_port(browser: Browser, server: str) -> None:
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    denied = page.goto(server + "/viewer/")
    assert denied is not None and denied.status == 401
    signed = context.request.post(server + "/api/session", data={"token": TOKEN})
    assert signed.status == 200
    sockets: list[str] = []
    frames: list[int] = []

    def on_socket(ws: object) -> None:
        sockets.append(ws.url)  # type: ignore[attr-defined]
        ws.on("framereceived", lambda payload: frames.append(len(payload)))  # type: ignore[attr-defined]

    page.on("websocket", on_socket)
    response = page.goto(server + "/viewer/")
    assert response is not None and response.status == 200
    deadline = time.monotonic() + 2 * WAIT_MS / 1000  # the client is 800 kB of script
    while len(frames) < 3 and time.monotonic() < deadline:
        page.wait_for_timeout(200)
    assert sockets and sockets[0] == server.replace("http://", "ws://") + "/viewer"
    assert len(frames) >= 3  # the scene streams in through the relay
    context.close()


def test_a_page_cannot_open_the_viewers_internal_port(browser: Browser, server: str) -> None:
    """A script on a page of another origin, and viser's own page on its internal port, try
    the viewer's websocket directly: both are refused, no client ever connects."""
    import httpx
    import viser

    info = httpx.get(server + "/api/viewer", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    port = info["port"]
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    page.goto(f"http://127.0.0.1:{port}/")  # viser's own page is served (static files only)
    script = """([url, protocol]) => new Promise((done) => {
        const ws = new WebSocket(url, protocol);
        ws.onopen = () => { ws.close(); done("open"); };
        ws.onerror = () => done("refused");
        setTimeout(() => done("timeout"), 15000);
    })"""
    args = [f"ws://127.0.0.1:{port}/", f"viser-v{viser.__version__}"]
    assert page.evaluate(script, args) == "refused"
    page.goto("about:blank")
    assert page.evaluate(script, args) == "refused"
    context.close()
