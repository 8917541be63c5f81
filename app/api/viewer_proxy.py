"""The 3D viewer under the studio's own origin: ``/viewer/`` (page) and its websocket.

The viser server binds loopback on an internal port (``RPDMP_VISER_PORT``); nothing outside
this machine reaches it, and on this machine its websocket accepts only requests carrying the
key drawn at each start, which only this proxy sends (:mod:`app.viewer.guard`). The studio
forwards ``GET /viewer/...`` to it and relays the websocket the viser client opens at
``/viewer`` (the client derives it from the page address: ``ws(s)://<host>/viewer``), behind
the same token as ``/api`` (Bearer header or the session cookie, see :mod:`app.api.session`)
and the Origin and Host rules of :mod:`app.api.security`.
"""

from __future__ import annotations

import asyncio
import logging
import socket
import struct
from typing import Any

from fastapi import APIRouter, HTTPException, Request, WebSocket, status
from fastapi.responses import RedirectResponse, Response
from starlette.websockets import WebSocketDisconnect

from app.api.deps import app_settings, session_secret, token_ok
from app.api.security import SESSION_COOKIE
from app.viewer.guard import KEY_HEADER

logger = logging.getLogger(__name__)

router = APIRouter(include_in_schema=False)

#: largest websocket message relayed (viser's own limit)
MAX_MESSAGE_BYTES = 50 * 1024 * 1024
#: response headers passed on from viser's HTTP answers
_PASSED = {"content-type", "content-encoding", "cache-control", "last-modified", "etag"}
_OFF = "the 3D viewer is disabled"


def _viewer_port(app: Any) -> tuple[int, str]:
    """viser's loopback port and the key of this start (see :mod:`app.viewer.guard`)."""
    viewer = getattr(app.state, "viewer", None)
    port = None if viewer is None or not viewer.running else viewer.port
    if port is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=_OFF)
    return int(port), str(getattr(viewer, "handshake_key", ""))


def _bearer(header: str | None) -> str | None:
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


def _authorised(conn: Request | WebSocket) -> bool:
    settings = app_settings(conn)  # type: ignore[arg-type]
    return token_ok(
        settings,
        _bearer(conn.headers.get("authorization")),
        conn.cookies.get(SESSION_COOKIE),
        session_secret(conn.app),
    )


@router.get("/viewer")
def viewer_root() -> RedirectResponse:
    return RedirectResponse("/viewer/", status_code=status.HTTP_307_TEMPORARY_REDIRECT)


@router.get("/viewer/{path:path}")
async def viewer_page(path: str, request: Request) -> Response:
    """The viser client (and any asset it asks for), fetched from the loopback server."""
    if not _authorised(request):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="missing access token: sign in on the studio page first (POST /api/session)",
        )
    port, key = _viewer_port(request.app)
    page = path in ("", "index.html")  # the page itself: it gets the gizmo stamps' script
    status_code, headers, body = await _http_get(port, key, "/" + path, request, plain=page)
    if page and "html" in headers.get("content-type", headers.get("Content-Type", "")):
        from app.viewer.stamps import inject

        body = inject(body)
        headers = {k: v for k, v in headers.items() if k.lower() != "etag"}
    return Response(body, status_code=status_code, headers=headers)


async def _http_get(
    port: int, key: str, path: str, request: Request, *, plain: bool = False
) -> tuple[int, dict[str, str], bytes]:
    """A plain HTTP/1.1 GET to viser's loopback server (its client is one small page);
    ``plain`` asks for an uncompressed answer."""
    if any(c in path for c in "\r\n ") or not path.startswith("/"):
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail="no such viewer asset")
    accept = request.headers.get("accept-encoding", "")
    head = (
        f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n{KEY_HEADER}: {key}\r\n"
        f"Accept-Encoding: {'gzip' if 'gzip' in accept and not plain else 'identity'}\r\n\r\n"
    )
    try:
        reader, writer = await asyncio.wait_for(asyncio.open_connection("127.0.0.1", port), 5)
    except (OSError, asyncio.TimeoutError):
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=_OFF) from None
    sock = writer.get_extra_info("socket")
    if sock is not None:  # close with a reset: no connection lingers on viser's port
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    try:
        writer.write(head.encode("latin-1"))
        await writer.drain()
        header_block = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 30)
        lines = header_block.decode("latin-1").rstrip("\r\n").split("\r\n")
        try:
            status_code = int(lines[0].split(" ")[1])
        except (IndexError, ValueError):
            raise HTTPException(
                status.HTTP_502_BAD_GATEWAY, detail="the viewer answered badly"
            ) from None
        headers: dict[str, str] = {}
        length: int | None = None
        for line in lines[1:]:
            key, _, value = line.partition(":")
            name = key.strip().lower()
            if name == "content-length":
                length = int(value.strip())
            elif name in _PASSED:
                headers[key.strip()] = value.strip()
        body = await asyncio.wait_for(
            reader.readexactly(length) if length is not None else reader.read(), 30
        )
    except (OSError, asyncio.IncompleteReadError, asyncio.LimitOverrunError, ValueError):
        raise HTTPException(
            status.HTTP_502_BAD_GATEWAY, detail="the viewer answered badly"
        ) from None
    finally:
        writer.close()
    return status_code, headers, body


@router.websocket("/viewer")
@router.websocket("/viewer/")
async def viewer_socket(websocket: WebSocket) -> None:
    """Relay the viser client's websocket to the loopback server, message for message."""
    if not _authorised(websocket):
        await websocket.close(code=1008, reason="missing or invalid access token")
        return
    try:
        port, key = _viewer_port(websocket.app)
    except HTTPException:
        await websocket.close(code=1013, reason=_OFF)
        return
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed, WebSocketException

    offered = [
        p.strip()
        for p in websocket.headers.get("sec-websocket-protocol", "").split(",")
        if p.strip()
    ]
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=offered or None,  # type: ignore[arg-type]
            additional_headers={KEY_HEADER: key},  # no Origin: viser refuses foreign ones
            max_size=MAX_MESSAGE_BYTES,
            compression=None,
            open_timeout=10,
        )
    except (OSError, WebSocketException, asyncio.TimeoutError) as exc:
        logger.warning("viewer websocket: upstream refused: %s", exc)
        await websocket.close(code=1011, reason="viewer unavailable")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)
    viewer = websocket.app.state.viewer

    async def to_upstream() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            if data is not None:
                data = viewer.from_page(data)  # the page's gizmo stamp is the studio's
            await upstream.send(data if data is not None else message.get("text") or "")

    async def to_client() -> None:
        async for message in upstream:
            if isinstance(message, bytes):
                await websocket.send_bytes(message)
            else:
                await websocket.send_text(message)

    tasks = [asyncio.create_task(to_upstream()), asyncio.create_task(to_client())]
    try:
        _done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for task in pending:
            task.cancel()
        for task in tasks:
            try:
                await task
            except (asyncio.CancelledError, ConnectionClosed, WebSocketDisconnect, RuntimeError):
                pass
    finally:
        await upstream.close()
        try:
            await websocket.close()
        except (RuntimeError, WebSocketDisconnect):
            pass  # already closed by the client (or its connection is gone)


def standalone_app(viewer: Any, settings: Any, store: Any) -> Any:
    """An application serving only ``viewer`` (an already started
    :class:`app.viewer.ViewerService`) under ``/viewer/``, with the same checks as the studio:
    the way to put a browser on a viewer that runs without the rest of the studio (the
    viewer's own port accepts no browser)."""
    from fastapi import FastAPI

    from app.api.security import RequestGuardMiddleware

    app = FastAPI(docs_url=None, redoc_url=None, openapi_url=None)
    app.state.settings, app.state.store, app.state.viewer, app.state.sim = (
        settings,
        store,
        viewer,
        viewer.sim,
    )
    app.include_router(router)
    app.add_middleware(RequestGuardMiddleware, settings=lambda: settings)
    return app
