"""Request-size cap: refuses bodies above ``RPDMP_MAX_UPLOAD_MB`` before they are stored.

A declared ``Content-Length`` above the cap is answered with 413 before any byte is read; a
body without one is counted while it streams in and refused as soon as it passes the cap, so
an oversized upload is never written anywhere in full.
"""

from __future__ import annotations

from collections.abc import Callable

from fastapi import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: allowance for multipart boundaries and the small form fields next to the file
MULTIPART_SLACK_BYTES = 64 * 1024


def too_large_detail(limit_bytes: int) -> str:
    mb = round(limit_bytes / (1024 * 1024), 3)
    return f"upload too large: the limit is {mb:g} MB (RPDMP_MAX_UPLOAD_MB)"


class BodySizeLimitMiddleware:
    """Pure ASGI middleware; ``limit_bytes()`` is read per request (settings may change)."""

    def __init__(self, app: ASGIApp, limit_bytes: Callable[[], int]) -> None:
        self.app = app
        self.limit_bytes = limit_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS", "DELETE"):
            await self.app(scope, receive, send)
            return
        limit = self.limit_bytes()
        cap = limit + MULTIPART_SLACK_BYTES
        declared = None
        for key, value in scope.get("headers", []):
            if key == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = None
        if declared is not None and declared > cap:
            response = JSONResponse({"detail": too_large_detail(limit)}, status_code=413)
            await response(scope, receive, send)
            return
        seen = 0

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > cap:
                    raise HTTPException(413, detail=too_large_detail(limit))
            return message

        await self.app(scope, limited_receive, send)
