"""``GET /api/health``: liveness and what the server runs with (open even with a token)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

import rpdmp
from app.api.deps import ensure_state
from app.settings import Settings

router = APIRouter(prefix="/api", tags=["health"])


@router.get(
    "/health",
    summary="Liveness check",
    description="Always open (no token needed), so load balancers and scripts can probe it. "
    "Reveals no data: only versions, whether a token is required and the simulation state.",
    responses={
        200: {
            "content": {
                "application/json": {
                    "example": {
                        "status": "ok",
                        "version": "0.1.0",
                        "auth_required": False,
                        "simulation": "running",
                    }
                }
            }
        }
    },
)
async def health(request: Request) -> dict[str, Any]:
    # On the event loop, with no dependency in the thread pool: a probe never waits behind
    # fits and rollouts (which run in that pool, see app.api.limits).
    ensure_state(request.app)
    settings: Settings = request.app.state.settings
    sim = getattr(request.app.state, "sim", None)
    if sim is not None:
        simulation = "running"
    elif not settings.simulation:
        simulation = "disabled"
    else:
        simulation = "unavailable"
    return {
        "status": "ok",
        "version": rpdmp.__version__,
        "auth_required": bool(settings.token),
        "simulation": simulation,
    }
