"""Request limits: body sizes, and how much heavy work runs at once.

- **Body size** (:class:`BodySizeLimitMiddleware`): an upload (``POST /api/demos``, the one
  multipart route) may be as large as ``RPDMP_MAX_UPLOAD_MB``; every other body (JSON: fit
  options, the collaboration table, teaching commands) at most :data:`MAX_JSON_BYTES`, since
  the whole body is parsed in memory. A declared ``Content-Length`` above the cap is answered
  with 413 before any byte is read; a body without one is counted while it streams in and
  refused as soon as it passes the cap, so an oversized body is never held or written in full.
- **Heavy work** (:class:`HeavyWorkLimitMiddleware`): fits (``POST /api/models``) and rollouts
  (``POST /api/models/{id}/rollout``, ``.../rollout.mcap``) take hundreds of megabytes and
  seconds of CPU each; at most ``RPDMP_HEAVY_WORKERS`` (default: the number of cores) run at
  once. One more is answered at once with 503 and ``Retry-After``, never queued, so memory
  stays bounded and ``/api/health`` (on the event loop, not in the thread pool that runs the
  work) keeps answering.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Callable

from fastapi import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: allowance for multipart boundaries and the small form fields next to the file
MULTIPART_SLACK_BYTES = 64 * 1024
#: the largest non-upload body (the collaboration table is a few kB; fit options far less)
MAX_JSON_BYTES = 1024 * 1024
#: routes that take a multipart upload (method, path)
UPLOAD_ROUTES = frozenset({("POST", "/api/demos"), ("POST", "/api/demos/")})
#: fits and rollouts: the routes bounded by :class:`HeavyWorkLimitMiddleware`
HEAVY_ROUTES = re.compile(r"^/api/models/?$|^/api/models/[^/]+/rollout(\.mcap)?/?$")
#: seconds a client is asked to wait when every heavy-work slot is taken
RETRY_AFTER_S = 2


def too_large_detail(limit_bytes: int) -> str:
    mb = round(limit_bytes / (1024 * 1024), 3)
    return f"upload too large: the limit is {mb:g} MB (RPDMP_MAX_UPLOAD_MB)"


def json_too_large_detail(limit_bytes: int = MAX_JSON_BYTES) -> str:
    mb = round(limit_bytes / (1024 * 1024), 3)
    return (
        f"request body too large: the limit is {mb:g} MB for this route "
        "(uploads go to POST /api/demos)"
    )


class BodySizeLimitMiddleware:
    """Pure ASGI middleware; ``limit_bytes()`` is read per request (settings may change)."""

    def __init__(self, app: ASGIApp, limit_bytes: Callable[[], int]) -> None:
        self.app = app
        self.limit_bytes = limit_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS", "DELETE"):
            await self.app(scope, receive, send)
            return
        if (scope["method"], scope["path"]) in UPLOAD_ROUTES:
            limit = self.limit_bytes()
            cap = limit + MULTIPART_SLACK_BYTES
            detail = too_large_detail(limit)
        else:
            cap = MAX_JSON_BYTES
            detail = json_too_large_detail()
        declared = None
        for key, value in scope.get("headers", []):
            if key == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = None
        if declared is not None and declared > cap:
            response = JSONResponse({"detail": detail}, status_code=413)
            await response(scope, receive, send)
            return
        seen = 0

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > cap:
                    raise HTTPException(413, detail=detail)
            return message

        await self.app(scope, limited_receive, send)


def heavy_detail(slots: int) -> str:
    return (
        f"busy: {slots} fit(s) or rollout(s) already running (RPDMP_HEAVY_WORKERS); "
        f"retry in {RETRY_AFTER_S} s"
    )


class HeavyWorkLimitMiddleware:
    """Pure ASGI middleware: at most ``slots()`` fits and rollouts at once, 503 beyond.

    A slot is taken before the route reads its body and given back when the answer is sent
    (or the request fails); the count is shared by every event loop in the process.
    """

    def __init__(self, app: ASGIApp, slots: Callable[[], int]) -> None:
        self.app = app
        self.slots = slots
        self._lock = threading.Lock()
        self.running = 0
        self.refused = 0

    def _take(self, slots: int) -> bool:
        with self._lock:
            if self.running >= slots:
                self.refused += 1
                return False
            self.running += 1
            return True

    def _give(self) -> None:
        with self._lock:
            self.running -= 1

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] != "http"
            or scope["method"] != "POST"
            or not HEAVY_ROUTES.match(scope["path"])
        ):
            await self.app(scope, receive, send)
            return
        slots = self.slots()
        if not self._take(slots):
            response = JSONResponse(
                {"detail": heavy_detail(slots)},
                status_code=503,
                headers={"Retry-After": str(RETRY_AFTER_S)},
            )
            await response(scope, receive, send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self._give()
