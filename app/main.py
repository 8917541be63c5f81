"""The FastAPI application: ``create_app(settings)``; heavy resources start in the lifespan.

The lifespan builds ``app.state.settings``, ``app.state.store`` (:class:`~app.store.DemoStore`)
and ``app.state.sim`` (``app.sim.service.SimService``: PyBullet in its own thread), and stops
the simulation on shutdown. The simulation's routes (``app.api.sim``) are included when that
module exists. ``app.state.viewer`` (:class:`app.viewer.ViewerService`: the viser 3D viewer and
its polling thread; routes in ``app.api.viewer``) starts after the simulation when
``settings.viewer_enabled`` (RPDMP_VIEWER, else with the simulation) and stops before it;
otherwise it is None.

With a token configured, every route under /api except /api/health and /api/session needs
``Authorization: Bearer <token>`` or the session cookie; /api/health stays open so probes work
(it reveals no data). The 3D viewer binds loopback only and is served under ``/viewer/``
(:mod:`app.api.viewer_proxy`) behind the same token. The Host and Origin rules
(:mod:`app.api.security`) apply to every request; errors map to statuses in
:mod:`app.api.errors`; the OpenAPI document and the offline Swagger UI are built in
:mod:`app.api.openapi`.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

import rpdmp
from app.api import (
    collaboration,
    demos,
    errors,
    health,
    models,
    openapi,
    schema,
    session,
    viewer,
    viewer_proxy,
)
from app.api.deps import AuthDep, ensure_state, resolve_settings
from app.api.limits import BodySizeLimitMiddleware, HeavyWorkLimitMiddleware
from app.api.security import RequestGuardMiddleware
from app.settings import Settings, get_settings
from app.store import DemoStore
from app.workpool import WorkPool

logger = logging.getLogger(__name__)

DESCRIPTION = """\
Teach-and-replay studio for periodic robot skills: upload demonstrations (MCAP), fit
Riemannian periodic DMPs to position, orientation and stiffness, download the model JSON
(`Skill.to_dict()`) and roll it out.

Errors are `{"detail": "..."}` with a 4xx status. When the server runs with `RPDMP_TOKEN`,
send `Authorization: Bearer <token>` (all of /api except /api/health and /api/session), or
sign in with `POST /api/session` for a session cookie. Requests from a foreign `Origin` or to
an unknown `Host` are refused (403, 400).
"""


TAGS = [
    {"name": "health", "description": "Liveness; open even when a token is required."},
    {
        "name": "demos",
        "description": "Demonstrations stored as MCAP files (upload, list, download, delete).",
    },
    {
        "name": "models",
        "description": "Skills fitted to demonstrations: fit with metrics, "
        "download the model JSON (`Skill.to_dict()`), roll out.",
    },
    {
        "name": "collaboration",
        "description": "The state-to-action table of the collaborative "
        "(sawing) stiffness controller.",
    },
    {"name": "schemas", "description": "JSON Schemas of the model and table documents."},
    {"name": "viewer", "description": "The viser 3D viewer: where it runs, what it shows."},
    {"name": "session", "description": "Browser sign-in: the token for an HttpOnly cookie."},
]


def _missing(exc: ModuleNotFoundError, *names: str) -> bool:
    """Whether ``exc`` says that one of ``names`` (not something they import) is missing."""
    return exc.name in names


def _start_simulation(app: FastAPI, settings: Settings, store: DemoStore) -> None:
    app.state.sim = None
    if not settings.simulation:
        logger.info("simulation disabled (RPDMP_SIM=0)")
        return
    try:
        from app.sim.service import SimService
    except ModuleNotFoundError as exc:
        if not _missing(exc, "app.sim.service", "app.sim"):
            raise
        logger.warning("simulation service unavailable: %s", exc)
        return
    sim = SimService(store=store, settings=settings)
    sim.start()
    app.state.sim = sim


def _start_viewer(app: FastAPI, settings: Settings, store: DemoStore) -> None:
    app.state.viewer = None
    if not settings.viewer_enabled:
        return
    from app.viewer import ViewerService

    # viser has no access control: it binds loopback only, the studio proxies it (/viewer/).
    internal = settings.with_(host="127.0.0.1")
    service = ViewerService(internal, store, getattr(app.state, "sim", None))
    service.pool = getattr(app.state, "pool", None)
    try:
        service.start()
    except (OSError, ImportError) as exc:  # the API works without its 3D view
        logger.error("3D viewer could not start: %s", exc)
        service.stop()
        return
    app.state.viewer = service


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings = resolve_settings(app)
    app.state.settings = settings
    store = DemoStore(settings.data_dir)
    app.state.store = store
    app.state.pool = None
    if settings.work_processes:
        pool = WorkPool(settings.heavy_slots)
        pool.start()
        app.state.pool = pool
        logger.info("fits and rollouts run in %d worker processes", pool.workers)
    _start_simulation(app, settings, store)
    _start_viewer(app, settings, store)
    logger.info("rpdmp studio: data in %s, %d demos", settings.data_dir, len(store.list_demos()))
    try:
        yield
    finally:
        viewer_service = getattr(app.state, "viewer", None)
        if viewer_service is not None:
            viewer_service.stop()
            app.state.viewer = None
        sim = getattr(app.state, "sim", None)
        if sim is not None:
            sim.stop()
            app.state.sim = None
        work_pool = getattr(app.state, "pool", None)
        if work_pool is not None:
            app.state.pool = None
            work_pool.shutdown()


def create_app(settings: Settings | None = None) -> FastAPI:
    """The studio application; ``settings`` default to :func:`app.settings.get_settings`."""
    app = FastAPI(
        title="rpdmp studio",
        version=rpdmp.__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,  # served offline by app.api.openapi
        redoc_url=None,
        openapi_tags=TAGS,
    )
    app.state.settings_override = settings

    def current_settings() -> Settings:
        ensure_state(app)
        current: Settings = app.state.settings
        return current

    def limit_bytes() -> int:
        return current_settings().max_upload_bytes

    app.add_middleware(HeavyWorkLimitMiddleware, slots=lambda: current_settings().heavy_slots)
    app.add_middleware(BodySizeLimitMiddleware, limit_bytes=limit_bytes)
    # added last, so it runs first: refuse foreign hosts and origins before anything else
    app.add_middleware(RequestGuardMiddleware, settings=current_settings)
    errors.install(app)

    app.include_router(health.router)
    app.include_router(session.router)
    for module in (demos, models, collaboration, schema):
        app.include_router(module.router, dependencies=[AuthDep])
    app.include_router(demos.inspect_router, dependencies=[AuthDep])
    _include_sim_router(app)

    configured = settings or get_settings()
    app.include_router(
        viewer.build_router(document_actions=configured.viewer_enabled), dependencies=[AuthDep]
    )
    app.include_router(viewer_proxy.router)
    openapi.install(app)
    static_dir = configured.static_dir
    if (static_dir / "index.html").is_file():
        app.mount("/", StaticFiles(directory=static_dir, html=True), name="static")
    return app


def _include_sim_router(app: FastAPI) -> None:
    try:
        sim = importlib.import_module("app.api.sim")
    except ModuleNotFoundError as exc:
        if not _missing(exc, "app.api.sim"):
            raise
        logger.warning("simulation routes unavailable: %s", exc)
        return
    router: Any = sim.router
    app.include_router(router, dependencies=[AuthDep])
