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
    """Open the viewer websocket as the viser client does; return the first messages."""
    protocol = f"{VISER_PROTOCOL}{_viser_version()}"
    with client.websocket_connect("/viewer", subprotocols=[protocol], headers=headers) as ws:
        assert ws.accepted_subprotocol == protocol
        return [ws.receive_bytes() for _ in range(3)]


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
