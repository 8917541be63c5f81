"""Domain errors -> HTTP statuses, in one place (the handlers ``main.py`` installs).

Every answer is ``{"detail": "..."}``. Input problems are 4xx with a message naming them; only
a bug is a 500, and that answer carries ``Connection: close`` so the client opens a fresh
connection instead of having its next request reset.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.fitting import FitError
from app.mcap import DecodeLimitError, DemoFormatError, NotMcapError
from app.store import (
    DamagedFileError,
    NotFoundError,
    StaleWriteError,
    StorageError,
    disk_refusal,
)

logger = logging.getLogger(__name__)


class InvalidInputError(ValueError):
    """A request body the library refused; ``str(err)`` names the field and the problem."""

    @staticmethod
    @contextmanager
    def from_library(what: str) -> Iterator[None]:
        """Turn the library's ValueError/TypeError/KeyError on ``what`` into this error."""
        try:
            yield
        except (ValueError, TypeError, KeyError) as exc:
            if isinstance(exc, KeyError) and exc.args:
                raise InvalidInputError(f"{what}: missing {exc.args[0]}") from exc
            raise InvalidInputError(str(exc) or f"{what}: invalid") from exc


#: exception type -> (status, description for the OpenAPI document)
STATUS_OF: dict[type[Exception], int] = {
    NotFoundError: 404,
    NotMcapError: 415,
    DecodeLimitError: 413,
    DemoFormatError: 422,
    FitError: 422,
    InvalidInputError: 422,
    DamagedFileError: 409,
    StaleWriteError: 412,
    StorageError: 507,
    RecursionError: 422,
    OverflowError: 422,
    np.linalg.LinAlgError: 422,
    MemoryError: 413,
}

_PREFIX: dict[type[Exception], str] = {
    RecursionError: "input nested too deeply",
    OverflowError: "a number is out of range",
    np.linalg.LinAlgError: "the values given make the problem unsolvable",
    MemoryError: "the request needs more memory than the server allows",
}


def _detail(exc: BaseException) -> str:
    for kind, prefix in _PREFIX.items():
        if isinstance(exc, kind):
            return f"{prefix} ({exc})" if str(exc) else prefix
    return str(exc) or type(exc).__name__


def validation_detail(exc: RequestValidationError) -> str:
    """Pydantic's error list as one line: ``body.periods: Input should be greater than 0``."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err.get("loc", ()))
        parts.append(f"{loc}: {err.get('msg', 'invalid')}" if loc else str(err.get("msg")))
    return "; ".join(parts) or "invalid request"


async def _on_validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)  # registered for this type only
    return JSONResponse({"detail": validation_detail(exc)}, status_code=422)


async def _on_domain_error(request: Request, exc: Exception) -> JSONResponse:
    status = next(s for kind, s in STATUS_OF.items() if isinstance(exc, kind))
    if status >= 500:
        logger.error("%s %s: %s", request.method, request.url.path, exc)
    return JSONResponse({"detail": _detail(exc)}, status_code=status)


async def _on_unexpected_error(request: Request, exc: Exception) -> JSONResponse:
    """A bug, not bad input: logged with its traceback, answered as ``{"detail": ...}``."""
    logger.exception("unhandled error on %s %s", request.method, request.url.path)
    return JSONResponse(
        {"detail": f"internal error: {type(exc).__name__}"},
        status_code=500,
        headers={"Connection": "close"},
    )


async def _on_http_error(request: Request, exc: Exception) -> Response:
    """FastAPI's own answer, except that a body it could not spool because the disk (the
    system's temporary folder) is full is 507, as a store that cannot write is."""
    assert isinstance(exc, StarletteHTTPException)  # registered for this type only
    if exc.status_code == 400 and disk_refusal(exc):
        cause = exc.__cause__
        reason = cause.strerror if isinstance(cause, OSError) and cause.strerror else str(cause)
        logger.error("%s %s: body not received: %s", request.method, request.url.path, reason)
        return JSONResponse(
            {"detail": f"cannot receive the upload: {reason} (nothing was changed)"},
            status_code=507,
        )
    return await http_exception_handler(request, exc)


def install(app: FastAPI) -> None:
    """Register every handler on ``app``."""
    app.add_exception_handler(RequestValidationError, _on_validation_error)
    app.add_exception_handler(StarletteHTTPException, _on_http_error)
    # Most specific first does not matter: Starlette walks each exception's MRO.
    for kind in STATUS_OF:
        app.add_exception_handler(kind, _on_domain_error)
    app.add_exception_handler(Exception, _on_unexpected_error)


def statuses() -> dict[int, str]:
    """Every status the handlers produce, for the OpenAPI document."""
    return {
        400: "Malformed request (a body that cannot be parsed, an unknown Host)",
        401: "Missing or invalid access token",
        403: "Cross-origin request refused",
        404: "No such demo or model",
        409: "A stored file is damaged",
        412: "Precondition failed: the resource changed (If-Match)",
        413: "Too large: the upload, or what it would inflate to",
        415: "Not an MCAP file",
        422: "Invalid input; the message names the field and the problem",
        500: "Internal error (a bug)",
        503: "A service (simulation, viewer) is not running",
        507: "The store cannot write: disk full or read-only",
    }


def error_schema() -> dict[str, Any]:
    return {
        "title": "Error",
        "type": "object",
        "properties": {"detail": {"type": "string", "title": "Detail"}},
        "required": ["detail"],
    }
