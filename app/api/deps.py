"""Shared dependencies: settings, the store and the access-token check, as ``Annotated`` aliases.

The application's settings live on ``app.state.settings`` (set by the lifespan from
``create_app(settings)`` or from :func:`app.settings.get_settings`, which tests may override
through ``app.dependency_overrides``). When a client was created without running the lifespan,
the first request builds the settings and the store itself.
"""

from __future__ import annotations

import secrets
import threading
from typing import Annotated

from fastapi import Depends, FastAPI, HTTPException, Request, Security, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import AfterValidator, Field

from app.api.security import SESSION_COOKIE, new_session_secret, session_ok
from app.demo import MAX_LABEL_CHARS, clean_label
from app.settings import Settings, get_settings
from app.store import DemoStore
from app.workpool import WorkPool

_init_lock = threading.Lock()

bearer = HTTPBearer(
    auto_error=False,
    description="Required when the server was started with RPDMP_TOKEN: `Authorization: "
    "Bearer <token>`.",
)


def resolve_settings(app: FastAPI) -> Settings:
    """The settings an app runs with: explicit, else the (overridable) ``get_settings``."""
    explicit: Settings | None = getattr(app.state, "settings_override", None)
    if explicit is not None:
        return explicit
    factory = app.dependency_overrides.get(get_settings, get_settings)
    settings: Settings = factory()
    return settings


def ensure_state(app: FastAPI) -> None:
    """Create ``app.state.settings`` and ``app.state.store`` unless the lifespan did."""
    if getattr(app.state, "store", None) is not None:
        return
    with _init_lock:
        if getattr(app.state, "store", None) is None:
            settings = resolve_settings(app)
            app.state.settings = settings
            app.state.store = DemoStore(settings.data_dir)
            if not hasattr(app.state, "sim"):
                app.state.sim = None


def app_settings(request: Request) -> Settings:
    ensure_state(request.app)
    settings: Settings = request.app.state.settings
    return settings


def app_store(request: Request) -> DemoStore:
    ensure_state(request.app)
    store: DemoStore = request.app.state.store
    return store


SettingsDep = Annotated[Settings, Depends(app_settings)]

#: a display name in a JSON body: at most MAX_LABEL_CHARS characters (longer is refused with
#: 422), control characters (escape codes, bells, newlines) dropped, blank -> None
CleanName = Annotated[
    Annotated[str, Field(max_length=MAX_LABEL_CHARS), AfterValidator(clean_label)] | None,
    Field(description=f"display name (at most {MAX_LABEL_CHARS} characters)"),
]
StoreDep = Annotated[DemoStore, Depends(app_store)]


def app_pool(request: Request) -> WorkPool | None:
    """The worker processes fits and rollouts run in (None: in the request's thread)."""
    pool: WorkPool | None = getattr(request.app.state, "pool", None)
    return pool


PoolDep = Annotated[WorkPool | None, Depends(app_pool)]


def session_secret(app: FastAPI) -> bytes:
    """The secret this application's session cookies are signed with (one per start)."""
    secret: bytes | None = getattr(app.state, "session_secret", None)
    if secret is None:
        with _init_lock:
            secret = getattr(app.state, "session_secret", None)
            if secret is None:
                secret = new_session_secret()
                app.state.session_secret = secret
    return secret


def token_ok(
    settings: Settings, bearer_token: str | None, cookie: str | None, secret: bytes = b""
) -> bool:
    """Whether a request with this Bearer token and session cookie (signed with ``secret``,
    see :func:`session_secret`) may pass."""
    if not settings.token:
        return True
    if bearer_token is not None and secrets.compare_digest(
        bearer_token.encode(), settings.token.encode()
    ):
        return True
    return cookie is not None and bool(secret) and session_ok(settings.token, secret, cookie)


def require_token(
    request: Request,
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Security(bearer)],
) -> None:
    """401 unless the request carries the configured token, as ``Authorization: Bearer`` or
    as the session cookie (no-op without a token)."""
    if not settings.token:
        return
    cookie = request.cookies.get(SESSION_COOKIE)
    given = credentials.credentials if credentials is not None else None
    if token_ok(settings, given, cookie, session_secret(request.app)):
        return
    if credentials is None and cookie is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="missing access token: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    raise HTTPException(
        status.HTTP_401_UNAUTHORIZED,
        detail="invalid access token" if credentials is not None else "session expired",
        headers={"WWW-Authenticate": "Bearer"},
    )


AuthDep = Depends(require_token)
