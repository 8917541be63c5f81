"""Real headless Chromium against a real uvicorn server: the API docs work with the network
cut off, and the viser client runs under /viewer/ through the studio's port after signing in."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import uvicorn
from playwright.sync_api import Browser, Route, sync_playwright

from app.main import create_app
from app.settings import Settings

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
TOKEN = "browser-token"
WAIT_MS = 20_000


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = _free_port()
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("browser-security"),
        port=port,
        token=TOKEN,
        simulation=False,
        viewer=True,
        viser_port=_free_port(),
    )
    config = uvicorn.Config(
        create_app(settings), host="127.0.0.1", port=port, log_level="warning", lifespan="on"
    )
    srv = uvicorn.Server(config)
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not srv.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    thread.join(10)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} is missing (apt-get install -y chromium)", pytrace=False)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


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
