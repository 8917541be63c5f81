"""Who may talk to the studio: the Host allow-list, the Origin rule and the session cookie.

- **Host**: every HTTP and websocket request must name this server in its ``Host`` header:
  ``localhost``, ``127.0.0.1`` or ``[::1]`` (any port), the bind address, the names in
  ``RPDMP_ALLOWED_HOSTS``, and ``testserver`` (the in-process test client). A page served
  from a rebound DNS name (``evil.example`` resolving to 127.0.0.1) is refused with 400, so
  DNS rebinding cannot reach the API or the viewer. A server bound to a wildcard address
  (``0.0.0.0``, with a token) answers any name: the token then guards it.
- **Origin**: a state-changing request (POST, PUT, PATCH, DELETE, and every websocket
  handshake) that carries an ``Origin`` must come from the studio's own origin (same host and
  port as ``Host``) or one in ``RPDMP_ALLOWED_ORIGINS``; otherwise 403. Browsers send
  ``Origin`` on every cross-site form post and websocket, so a foreign page cannot upload,
  clear the viewer or drive it. Scripts that send no ``Origin`` are unaffected.
- **Session cookie**: ``POST /api/session {"token": ...}`` checks the token and sets
  :data:`SESSION_COOKIE` (HttpOnly, SameSite=Strict), which then counts as the token for the
  page and the viewer; ``DELETE /api/session`` clears it. The cookie holds a keyed hash of the
  token, never the token.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Callable
from urllib.parse import urlsplit

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from app.settings import Settings, is_loopback

SESSION_COOKIE = "rpdmp_session"
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
#: the host name Starlette's in-process test client sends
TEST_CLIENT_HOST = "testserver"
WILDCARD_HOSTS = frozenset({"0.0.0.0", "::", ""})
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def session_value(token: str) -> str:
    """The cookie value for ``token``: a keyed hash, so the cookie never reveals the token."""
    return hmac.new(token.encode(), b"rpdmp-studio-session", hashlib.sha256).hexdigest()


def split_host(host_header: str) -> tuple[str, str]:
    """``host[:port]`` (IPv6 in brackets) -> (lower-case host without brackets, port text)."""
    text = host_header.strip().lower()
    if text.startswith("["):
        end = text.find("]")
        if end < 0:
            return text, ""
        host, rest = text[1:end], text[end + 1 :]
        return host, rest[1:] if rest.startswith(":") else ""
    host, _, port = text.partition(":")
    return host, port


def allowed_hosts(settings: Settings) -> frozenset[str] | None:
    """Host names the server answers to; None when every name is (a wildcard bind)."""
    bind = settings.host.strip("[]").lower()
    if bind in WILDCARD_HOSTS:
        return None
    names = {*LOOPBACK_NAMES, TEST_CLIENT_HOST, bind, *settings.allowed_hosts}
    return frozenset(names)


def _origin_of(scheme: str, host_header: str) -> str:
    return f"{scheme}://{host_header.strip().lower()}"


def _default_port(scheme: str) -> str:
    return "443" if scheme in ("https", "wss") else "80"


def same_origin(origin: str, host_header: str) -> bool:
    """Whether ``origin`` names the host and port the request was sent to."""
    try:
        parts = urlsplit(origin.strip().lower())
    except ValueError:
        return False
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return False
    o_port = str(parts.port) if parts.port is not None else _default_port(parts.scheme)
    h_host, h_port = split_host(host_header)
    return parts.hostname == h_host and o_port == (h_port or _default_port(parts.scheme))


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", []):
        if key == name:
            return str(value.decode("latin-1"))
    return None


class RequestGuardMiddleware:
    """Pure ASGI middleware applying the Host and Origin rules (settings read per request)."""

    def __init__(self, app: ASGIApp, settings: Callable[[], Settings]) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        problem = self.problem(scope)
        if problem is None:
            await self.app(scope, receive, send)
            return
        status, detail = problem
        if scope["type"] == "websocket":
            # Refuse the handshake with an HTTP answer (the websocket denial response).
            await send(
                {
                    "type": "websocket.http.response.start",
                    "status": status,
                    "headers": [(b"content-type", b"application/json")],
                }
            )
            body = JSONResponse({"detail": detail}).body
            await send({"type": "websocket.http.response.body", "body": body})
            return
        await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)

    def problem(self, scope: Scope) -> tuple[int, str] | None:
        settings = self.settings()
        host_header = _header(scope, b"host") or ""
        names = allowed_hosts(settings)
        if names is not None:
            host, _port = split_host(host_header)
            if host not in names and not is_loopback(host):
                return 400, (
                    f"unknown host {host_header!r}: this studio answers to "
                    f"{', '.join(sorted(names - {TEST_CLIENT_HOST}))} "
                    "(add names with RPDMP_ALLOWED_HOSTS)"
                )
        method = scope.get("method", "GET")
        if scope["type"] == "http" and method in SAFE_METHODS:
            return None
        origin = _header(scope, b"origin")
        fetch_site = _header(scope, b"sec-fetch-site")
        if origin is None:
            if fetch_site == "cross-site":
                return 403, "cross-site request refused (Sec-Fetch-Site: cross-site)"
            return None
        if same_origin(origin, host_header):
            return None
        if origin.strip().lower().rstrip("/") in settings.allowed_origins:
            return None
        return 403, (
            f"cross-origin request refused: Origin {origin!r} is not this studio "
            "(add trusted origins with RPDMP_ALLOWED_ORIGINS)"
        )
