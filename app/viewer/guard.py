"""Only the studio talks to viser: a per-start key checked on viser's own websocket handshake.

viser has no access control: anything on this machine that can open its loopback port (a local
process, or a page of another origin in a browser) could otherwise drive the viewer, list every
demo and model and teach the robot. The studio's proxy (:mod:`app.api.viewer_proxy`) is the
one client viser should accept, so each start draws a fresh random key that the proxy sends in
the :data:`KEY_HEADER` header of its upstream requests; viser's handshake refuses (HTTP 403,
before any websocket exists) every websocket request that

- lacks the key or carries another one,
- names a ``Host`` other than the loopback address and port viser bound, or
- carries an ``Origin`` (the proxy sends none; a browser always does) other than viser's own.

The check is a ``process_request`` hook wrapped around viser's own (its static-file server),
installed only while :func:`guarded_viser` builds the server: viser's module sees a copy of
the ``websockets`` package whose ``asyncio.server.serve`` adds the hook; nothing else in the
process changes. Plain HTTP requests for the client's static files pass (they carry no data).
"""

from __future__ import annotations

import hmac
import http
import logging
import secrets
import threading
import time
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlsplit

logger = logging.getLogger(__name__)

#: the header carrying the per-start key on the proxy's upstream requests
KEY_HEADER = "X-Rpdmp-Viewer-Key"
#: host names the proxy (and only it) uses for the loopback viser server
_LOOPBACK = frozenset({"127.0.0.1", "localhost"})
#: at most one refusal logged per this many seconds (a flood must not fill the log)
LOG_EVERY_S = 10.0

_install_lock = threading.Lock()


def new_key() -> str:
    """A fresh random key (256 bits), drawn once per viewer start."""
    return secrets.token_urlsafe(32)


class HandshakeGuard:
    """The check viser's handshake runs; ``port()`` is the port viser bound (read per request).

    Counts what it accepted and refused (``accepted``, ``refused``) for the benchmark and the
    tests.
    """

    def __init__(self, key: str, port: Callable[[], int]) -> None:
        self.key = key
        self.port = port
        self.accepted = 0
        self.refused = 0
        self._last_log = 0.0
        self._unlogged = 0

    def problem(self, headers: Any) -> str | None:
        """Why a websocket handshake with these headers is refused; None when it may pass."""
        keys, hosts = headers.get_all(KEY_HEADER), headers.get_all("Host")
        origins = headers.get_all("Origin")
        if len(keys) != 1 or not hmac.compare_digest(str(keys[0]).encode(), self.key.encode()):
            return "missing or wrong viewer key: connect through the studio's /viewer/"
        port = str(self.port())
        host = str(hosts[0]) if len(hosts) == 1 else ""
        name, _, host_port = host.strip().lower().rpartition(":")
        if name not in _LOOPBACK or host_port != port:
            return "unknown host"
        if len(origins) > 1:
            return "foreign origin"
        if origins:
            origin = str(origins[0])
            try:
                parts = urlsplit(origin.strip().lower())
                same = (
                    parts.scheme == "http"
                    and parts.hostname in _LOOPBACK
                    and str(parts.port) == port
                )
            except ValueError:  # a port like ":abc" or ":99999"
                same = False
            if not same:
                return "foreign origin"
        return None

    def wrap(self, inner: Callable[..., Any] | None) -> Callable[..., Any]:
        """A ``process_request`` hook: refuse bad websocket handshakes, else ``inner``."""

        def process_request(connection: Any, request: Any) -> Any:
            upgrades = [str(u).strip().lower() for u in request.headers.get_all("Upgrade")]
            if len(upgrades) > 1:
                self.refused += 1
                return connection.respond(http.HTTPStatus.BAD_REQUEST, "one Upgrade header\n")
            if upgrades == ["websocket"]:
                why = self.problem(request.headers)
                if why is not None:
                    self.refused += 1
                    self._log(why)
                    return connection.respond(http.HTTPStatus.FORBIDDEN, f"{why}\n")
                self.accepted += 1
                return None
            return None if inner is None else inner(connection, request)

        return process_request

    def _log(self, why: str) -> None:
        now = time.monotonic()
        self._unlogged += 1
        if now - self._last_log >= LOG_EVERY_S:
            logger.warning(
                "3D viewer: refused %d websocket handshake(s) on the internal port (%s)",
                self._unlogged,
                why,
            )
            self._last_log, self._unlogged = now, 0


class _Namespace(types.SimpleNamespace):
    """A stand-in for a module: the given attributes, everything else from ``real``."""

    def __init__(self, real: Any, **attrs: Any) -> None:
        super().__init__(**attrs)
        object.__setattr__(self, "_real", real)

    def __getattr__(self, name: str) -> Any:
        return getattr(object.__getattribute__(self, "_real"), name)


@contextmanager
def guarded_viser(guard: HandshakeGuard) -> Iterator[None]:
    """While open, a ``viser.ViserServer`` built in this thread checks ``guard`` on each
    handshake. viser calls ``websockets.asyncio.server.serve`` in its server thread before its
    constructor returns, so the hook is in place for the server's whole life."""
    import websockets
    import websockets.asyncio.server as ws_server
    from viser.infra import _infra

    real_serve = ws_server.serve

    def serve(handler: Any, *args: Any, **kwargs: Any) -> Any:
        kwargs["process_request"] = guard.wrap(kwargs.get("process_request"))
        return real_serve(handler, *args, **kwargs)

    shim = _Namespace(
        websockets,
        asyncio=_Namespace(websockets.asyncio, server=_Namespace(ws_server, serve=serve)),
    )
    with _install_lock:
        if _infra.websockets is not websockets:
            raise RuntimeError("viser's websockets module is already replaced")
        _infra.websockets = shim  # type: ignore[assignment]
        try:
            yield
        finally:
            _infra.websockets = websockets
