"""The 3D viewer behind the studio's port: viser binds loopback only; its page and websocket are
served under /viewer/ with the same token (Bearer or session cookie) and the Origin rule."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect

from app.main import create_app
from app.settings import Settings

TOKEN = "proxy-token"
VISER_PROTOCOL = "viser-v"


@pytest.fixture(scope="module")
def viewer_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    root: Path = tmp_path_factory.mktemp("proxy")
    settings = Settings(
        data_dir=root / "recordings",
        simulation=False,
        viewer=True,
        viser_port=0,
        host="0.0.0.0",  # the studio on every interface, with a token
        token=TOKEN,
    )
    with TestClient(create_app(settings)) as c:
        if c.app.state.viewer is None:  # type: ignore[attr-defined]
            pytest.skip("the 3D viewer could not start here")
        yield c


def _viser_version() -> str:
    import viser

    return str(viser.__version__)


def test_viser_binds_loopback_even_when_the_studio_does_not(viewer_client: TestClient) -> None:
    viewer = viewer_client.app.state.viewer  # type: ignore[attr-defined]
    assert viewer.host == "127.0.0.1"
    r = viewer_client.get("/api/viewer", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.json()["url"] == "/viewer/"
    assert r.json()["enabled"] is True


def test_the_viewer_page_needs_the_token(viewer_client: TestClient) -> None:
    viewer_client.cookies.clear()
    r = viewer_client.get("/viewer/")
    assert r.status_code == 401
    assert r.json()["detail"].startswith("missing access token")
    r = viewer_client.get("/viewer/", headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert b"viser" in r.content.lower()


def test_the_viewer_page_with_the_session_cookie(viewer_client: TestClient) -> None:
    viewer_client.cookies.clear()
    assert viewer_client.post("/api/session", json={"token": TOKEN}).status_code == 200
    r = viewer_client.get("/viewer/")
    assert r.status_code == 200 and len(r.content) > 10_000
    assert viewer_client.get("/viewer", follow_redirects=False).headers["location"] == "/viewer/"
    viewer_client.cookies.clear()


def _handshake(client: TestClient, **headers: str) -> list[bytes]:
    """Open the viewer websocket as the viser client does; return its first message.

    viser sends its scene in windows of messages, so how many frames arrive at connect depends
    on timing; one always does (the initial scene), and nothing more is waited for."""
    protocol = f"{VISER_PROTOCOL}{_viser_version()}"
    with client.websocket_connect("/viewer", subprotocols=[protocol], headers=headers) as ws:
        assert ws.accepted_subprotocol == protocol
        return [ws.receive_bytes()]


def test_the_websocket_is_relayed_with_the_cookie_from_the_same_origin(
    viewer_client: TestClient,
) -> None:
    viewer_client.cookies.clear()
    viewer_client.post("/api/session", json={"token": TOKEN})
    messages = _handshake(viewer_client, Origin="http://testserver")
    assert all(isinstance(m, bytes) and m for m in messages)  # viser's msgpack scene messages
    viewer_client.cookies.clear()


def test_the_websocket_refuses_a_foreign_origin(viewer_client: TestClient) -> None:
    viewer_client.cookies.clear()
    viewer_client.post("/api/session", json={"token": TOKEN})
    with pytest.raises(WebSocketDenialResponse) as err:
        _handshake(viewer_client, Origin="http://evil.example")
    assert err.value.status_code == 403
    assert "cross-origin request refused: Origin 'http://evil.example'" in err.value.text
    viewer_client.cookies.clear()


def test_the_websocket_refuses_a_rebound_host(viewer_client: TestClient) -> None:
    viewer_client.cookies.clear()
    viewer_client.post("/api/session", json={"token": TOKEN})
    viewer_client.app.state.settings = viewer_client.app.state.settings.with_(  # type: ignore[attr-defined]
        host="127.0.0.1"
    )
    try:
        with pytest.raises(WebSocketDenialResponse) as err:
            _handshake(viewer_client, Host="evil.example", Origin="http://evil.example")
        assert err.value.status_code == 400
        assert "unknown host 'evil.example'" in err.value.text
    finally:
        viewer_client.app.state.settings = viewer_client.app.state.settings.with_(  # type: ignore[attr-defined]
            host="0.0.0.0"
        )
        viewer_client.cookies.clear()


def test_the_websocket_refuses_without_credentials(viewer_client: TestClient) -> None:
    viewer_client.cookies.clear()
    with pytest.raises(WebSocketDisconnect) as err:
        _handshake(viewer_client, Origin="http://testserver")
    assert err.value.code == 1008
    assert err.value.reason == "missing or invalid access token"


def _direct(port: int, **headers: str) -> int:
    """Open viser's internal port directly, as another process or page would; the HTTP status
    of the refusal (or 101 if a websocket was accepted)."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    protocol = f"{VISER_PROTOCOL}{_viser_version()}"
    try:
        with connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=[protocol],  # type: ignore[list-item]
            additional_headers=headers,
            open_timeout=10,
            **({"origin": headers.pop("Origin")} if "Origin" in headers else {}),  # type: ignore[arg-type]
        ) as ws:
            ws.recv(timeout=10)
            return 101
    except InvalidStatus as exc:
        return int(exc.response.status_code)


def _raw_handshake(port: int, key: str, host: str) -> int:
    """A websocket handshake naming ``host`` in its Host header; the answer's status."""
    import socket

    request = (
        f"GET / HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {VISER_PROTOCOL}{_viser_version()}\r\n"
        f"X-Rpdmp-Viewer-Key: {key}\r\n\r\n"
    )
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(request.encode())
        status_line = sock.recv(4096).split(b"\r\n", 1)[0]
    return int(status_line.split()[1])


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"Origin": "http://evil.example"},
        {"Origin": "null"},
        {"Origin": "http://127.0.0.1:abc"},
        {"Origin": "http://127.0.0.1:99999"},
        {"X-Rpdmp-Viewer-Key": "guessed"},
    ],
    ids=["no-origin", "foreign-origin", "null-origin", "bad-port", "huge-port", "wrong-key"],
)
def test_the_internal_port_refuses_every_handshake_but_the_studios(
    viewer_client: TestClient, headers: dict[str, str]
) -> None:
    viewer = viewer_client.app.state.viewer  # type: ignore[attr-defined]
    before = viewer.guard.accepted
    assert _direct(viewer.port, **dict(headers)) == 403
    assert viewer.guard.accepted == before


def test_the_key_alone_with_a_foreign_origin_or_host_is_refused(viewer_client: TestClient) -> None:
    viewer = viewer_client.app.state.viewer  # type: ignore[attr-defined]
    key = {"X-Rpdmp-Viewer-Key": viewer.handshake_key}
    assert _direct(viewer.port, **key, Origin="http://evil.example") == 403
    assert _raw_handshake(viewer.port, viewer.handshake_key, "evil.example") == 403
    assert _raw_handshake(viewer.port, viewer.handshake_key, f"127.0.0.1:{viewer.port}") == 101
    # the key with viser's own origin is what the studio's proxy (and only it) can send
    assert _direct(viewer.port, **key) == 101


def test_a_page_of_the_internal_port_gets_no_websocket(viewer_client: TestClient) -> None:
    """The static client page is served, but it cannot open the scene's websocket."""
    viewer = viewer_client.app.state.viewer  # type: ignore[attr-defined]
    assert _direct(viewer.port, Origin=f"http://127.0.0.1:{viewer.port}") == 403


def test_a_name_typed_in_the_viewer_is_cleaned_and_bounded(viewer_client: TestClient) -> None:
    """An 8,000,000-character name with escape codes, sent as a client's GUI update through
    the proxy, is cut to the API's limit and cleaned like the API's names."""
    import time

    import msgspec
    from viser import _messages

    from app.demo import MAX_LABEL_CHARS

    viewer = viewer_client.app.state.viewer  # type: ignore[attr-defined]
    gui = viewer.gui
    viewer_client.cookies.clear()
    viewer_client.post("/api/session", json={"token": TOKEN})
    protocol = f"{VISER_PROTOCOL}{_viser_version()}"
    typed = "\x1b[31mdrill\x07\n" + "x" * 8_000_000
    # a client counts as connected once it has sent its camera (as the browser does first)
    camera = _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(1.0, 1.0, 1.0),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=48,
        image_width=64,
        look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0),
    )
    update = _messages.GuiUpdateMessage(gui.name._impl.uuid, {"value": typed})
    with viewer_client.websocket_connect(
        "/viewer", subprotocols=[protocol], headers={"Origin": "http://testserver"}
    ) as ws:
        ws.receive_bytes()
        ws.send_bytes(msgspec.msgpack.encode(camera.as_serializable_dict()))
        deadline = time.monotonic() + 20
        while not viewer.server.get_clients() and time.monotonic() < deadline:
            time.sleep(0.05)
        ws.send_bytes(msgspec.msgpack.encode(update.as_serializable_dict()))
        while not 0 < len(gui.name.value) <= MAX_LABEL_CHARS and time.monotonic() < deadline:
            time.sleep(0.05)
    viewer_client.cookies.clear()
    value = gui.name.value
    assert len(value) == MAX_LABEL_CHARS
    assert value.startswith("[31mdrill") and not any(c in value for c in "\x1b\x07\n")
