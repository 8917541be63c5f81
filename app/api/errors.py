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
from app.workpool import WorkerLostError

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
    WorkerLostError: 503,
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


#: Field names in words, where the name alone does not say it (others: underscores to spaces).
FIELD_WORDS: dict[str, str] = {
    "n_basis": "number of basis functions",
    "alpha_z": "alpha z",
    "beta_z": "beta z",
    "start_s": "start",
    "end_s": "end",
    "period_s": "period",
    "dt": "time step",
    "demo_id": "demonstration",
    "demo_ids": "demonstrations",
    "model_id": "model",
    "one_period": "one period",
    "partner_rate": "partner's rate",
    "max_points": "number of points",
    "file": "file",
}

#: Where a value comes from: not shown (the page knows it sent a body or a query).
_LOCATIONS = frozenset({"body", "query", "path", "header", "cookie"})


def field_words(loc: tuple[Any, ...] | list[Any]) -> str:
    """A field's place in words: ``("body", "rules", 4, "zone")`` -> ``rule 5, zone``."""
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            if parts:
                name = parts.pop()
                single = name[:-1] if name.endswith("s") else name
                parts.append(f"{single} {item + 1}")
            else:
                parts.append(f"item {item + 1}")
        elif str(item) not in _LOCATIONS:
            key = str(item)
            parts.append(FIELD_WORDS.get(key, key.replace("_", " ")))
    return ", ".join(parts)


def _expected(ctx: dict[str, Any]) -> str:
    text = str(ctx.get("expected", ""))
    return text.replace("'", "")


def _problem(err: dict[str, Any]) -> str:
    """What is wrong with one value, in words (``must be a whole number``)."""
    kind = str(err.get("type", ""))
    ctx = err.get("ctx") or {}
    limit = next((ctx[k] for k in ("gt", "ge", "lt", "le") if k in ctx), None)
    if isinstance(limit, (int, float)) and not isinstance(limit, bool):
        limit = f"{limit:g}"
    words = {
        "missing": "is required",
        "int_parsing": "must be a whole number",
        "int_type": "must be a whole number",
        "int_from_float": "must be a whole number",
        "float_parsing": "must be a number",
        "float_type": "must be a number",
        "finite_number": "must be a finite number",
        "bool_parsing": "must be true or false",
        "bool_type": "must be true or false",
        "string_type": "must be text",
        "list_type": "must be a list",
        "dict_type": "must be an object",
        "model_type": "must be an object",
        "model_attributes_type": "must be an object",
        "extra_forbidden": "is not a setting here",
        "greater_than": f"must be greater than {limit}",
        "greater_than_equal": f"must be at least {limit}",
        "less_than": f"must be less than {limit}",
        "less_than_equal": f"must be at most {limit}",
        "literal_error": f"must be {_expected(ctx)}",
        "enum": f"must be {_expected(ctx)}",
        "string_too_short": f"must have at least {ctx.get('min_length')} characters",
        "string_too_long": f"must have at most {ctx.get('max_length')} characters",
        "too_short": f"must hold at least {ctx.get('min_length')} values",
        "too_long": f"must hold at most {ctx.get('max_length')} values",
        "json_invalid": "is not valid JSON",
    }
    if kind in words:
        return words[kind]
    msg = str(err.get("msg", "is invalid"))
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    return msg[:1].lower() + msg[1:]


def validation_detail(exc: RequestValidationError) -> str:
    """Pydantic's error list in a person's words: ``Periods must be a whole number``."""
    parts = []
    for err in exc.errors():
        where = field_words(err.get("loc", ()))
        problem = _problem(err)
        if err.get("type") == "json_invalid":
            where = "the request"
        text = f"{where} {problem}" if where else f"the request {problem}"
        parts.append(text[:1].upper() + text[1:])
    return "; ".join(parts) or "The request is invalid"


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
        503: "A service (simulation, viewer) is not running, every fit slot is taken, or "
        "the worker process running a fit stopped (try again)",
        507: "The store cannot write: disk full or read-only",
    }


def error_schema() -> dict[str, Any]:
    return {
        "title": "Error",
        "type": "object",
        "properties": {"detail": {"type": "string", "title": "Detail"}},
        "required": ["detail"],
    }
