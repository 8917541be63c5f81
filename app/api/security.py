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
  :data:`SESSION_COOKIE` (HttpOnly, SameSite=Strict, Max-Age :data:`SESSION_MAX_AGE_S`;
  Secure when the request came over HTTPS, directly or through a reverse proxy on this
  machine that sets ``X-Forwarded-Proto``), which then counts as the token for the page and
  the viewer; ``DELETE /api/session`` clears it. The cookie holds its issue time and a keyed
  hash of the token, the time and a secret drawn at each start, never the token: it expires,
  and a restart signs everyone out.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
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


#: how long a session cookie is valid (s); the browser forgets it then too (Max-Age)
SESSION_MAX_AGE_S = 12 * 3600


def new_session_secret() -> bytes:
    """A random secret drawn at each start: cookies of an earlier start no longer count."""
    return secrets.token_bytes(32)


def session_value(token: str, secret: bytes, issued: int | None = None) -> str:
    """The cookie value for ``token``: ``<issued>.<keyed hash>`` over this start's secret and
    the issue time, so the cookie never reveals the token, changes at each start and
    expires after :data:`SESSION_MAX_AGE_S`."""
    issued = int(time.time()) if issued is None else int(issued)
    mac = hmac.new(token.encode(), secret + b"." + str(issued).encode(), hashlib.sha256)
    return f"{issued}.{mac.hexdigest()}"


def session_ok(token: str, secret: bytes, cookie: str, now: float | None = None) -> bool:
    """Whether ``cookie`` was issued by this start for ``token`` and has not expired."""
    issued_text, _, _mac = cookie.partition(".")
    if not issued_text.isdigit() or len(issued_text) > 12:
        return False
    issued = int(issued_text)
    age = (time.time() if now is None else now) - issued
    if not -60 <= age <= SESSION_MAX_AGE_S:
        return False
    expected = session_value(token, secret, issued)
    return hmac.compare_digest(cookie.encode(), expected.encode())


def served_over_tls(scheme: str, forwarded_proto: str | None, peer: str | None) -> bool:
    """Whether the client reached the studio over HTTPS: the request's own scheme, or
    ``X-Forwarded-Proto: https`` set by a reverse proxy on this machine (a loopback peer)."""
    if scheme in ("https", "wss"):
        return True
    proto = (forwarded_proto or "").split(",")[0].strip().lower()
    return proto == "https" and peer is not None and is_loopback(peer)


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
        port = parts.port  # ValueError for ":abc" or ":99999"
    except ValueError:
        return False
    if parts.scheme not in ("http", "https") or not parts.hostname:
        return False
    o_port = str(port) if port is not None else _default_port(parts.scheme)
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
