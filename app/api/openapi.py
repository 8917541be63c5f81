"""The OpenAPI document and its offline Swagger UI (``/docs``, assets served by the studio).

The document is FastAPI's, finished in one place: the error body is ``{"detail": string}``
(schema ``Error``) for every error status, and every operation declares the statuses the
studio's rules can give it (Host, token, Origin, body limits, domain errors), so a client
generated from it knows each answer it can get.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from app.api.errors import error_schema, statuses

DOCS_ASSETS = "/docs-assets"
_UNSAFE = {"post", "put", "patch", "delete"}
_ERROR_REF = {"$ref": "#/components/schemas/Error"}


def _assets_dir() -> Path:
    import fastapi_offline

    return Path(fastapi_offline.__file__).resolve().parent / "static"


def _statuses_for(path: str, method: str) -> set[int]:
    """The statuses an operation can answer besides its own success."""
    out = {400, 422, 500}
    if path.startswith("/api/") and path not in ("/api/health", "/api/session"):
        out.add(401)
    if "{" in path:
        out.add(404)
    if method in _UNSAFE:
        out |= {403, 409, 413, 507}
    if path.startswith(("/api/sim", "/api/teach", "/api/viewer")):
        out |= {404, 409, 503}
    if path.startswith("/api/models") or path.startswith("/api/demos"):
        out |= {404, 409}
    if path == "/api/demos" and method == "post":
        out.add(415)
    if path == "/api/collaboration/table":
        out |= {409, 412} if method == "put" else {409}
    return out


def finish(document: dict[str, Any]) -> dict[str, Any]:
    """Add the Error schema and the standard statuses to ``document`` (in place)."""
    schemas = document.setdefault("components", {}).setdefault("schemas", {})
    schemas["Error"] = error_schema()
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    described = statuses()
    for path, item in document.get("paths", {}).items():
        for method, op in item.items():
            if method not in ("get", "put", "post", "delete", "patch"):
                continue
            responses: dict[str, Any] = op.setdefault("responses", {})
            for code in sorted(_statuses_for(path, method)):
                responses.setdefault(str(code), {"description": described[code]})
            for key, response in responses.items():
                if not key.isdigit() or int(key) < 400:
                    continue
                response.setdefault("description", described.get(int(key), "Error"))
                content = response.setdefault("content", {})
                media = content.setdefault("application/json", {})
                schema = media.get("schema")
                if schema is None or "HTTPValidationError" in str(schema):
                    media["schema"] = dict(_ERROR_REF)
    return document


def install(app: FastAPI) -> None:
    """Serve ``/docs`` from local assets and finish the document once, when first asked."""

    def custom_openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = finish(
                get_openapi(
                    title=app.title,
                    version=app.version,
                    description=app.description,
                    routes=app.routes,
                    tags=app.openapi_tags,
                )
            )
        return app.openapi_schema

    app.openapi = custom_openapi  # type: ignore[method-assign]
    app.mount(DOCS_ASSETS, StaticFiles(directory=_assets_dir()), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def swagger_ui(request: Request) -> HTMLResponse:
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(
            openapi_url=f"{root}{app.openapi_url}",
            title=f"{app.title} - API",
            swagger_js_url=f"{root}{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{root}{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{root}{DOCS_ASSETS}/favicon.png",
        )
