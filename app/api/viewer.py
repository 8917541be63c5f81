"""3D viewer routes: /api/viewer (where it runs), /api/viewer/show, /api/viewer/clear.

The service object is ``request.app.state.viewer`` (:class:`app.viewer.ViewerService`, started
in the lifespan), None when the viewer is off. Errors are ``{"detail": ...}``: 404 for an
unknown demo or model, 422 for invalid values, 503 when the viewer is off. viser binds
loopback only; its page and websocket are served under ``/viewer/`` behind the same token.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request, status
from pydantic import BaseModel, Field

from app.viewer.server import MAX_PERIODS, ViewerService, ViewerUnavailableError

OFF = "the 3D viewer is disabled"


class ViewerInfo(BaseModel):
    enabled: bool = Field(description="whether the viser server runs")
    url: str | None = Field(
        default=None, examples=["/viewer/"], description="the viewer page (on this server)"
    )
    port: int | None = Field(default=None, examples=[8080], description="the port viser bound")


class ShowRequest(BaseModel):
    demo_id: str | None = Field(default=None, min_length=1, max_length=128)
    model_id: str | None = Field(default=None, min_length=1, max_length=128)
    periods: float = Field(
        default=1.0, gt=0, le=MAX_PERIODS, description="cycles of the model's rollout to draw"
    )
    offset: bool | None = Field(
        default=None,
        description="draw the reproductions beside the demonstrations (true) or on them "
        "(false); unchanged when left out",
    )


class Shown(BaseModel):
    shown: list[str] = Field(
        description="scene nodes drawn, e.g. /demos/<id>/trail, /models/<id>/rollout"
    )
    offset_m: list[float] = Field(
        description="where the reproductions are drawn relative to the demonstrations (m)"
    )


class Cleared(BaseModel):
    cleared: list[str] = Field(description="scene nodes removed")


def get_viewer(request: Request) -> ViewerService:
    viewer: ViewerService | None = getattr(request.app.state, "viewer", None)
    if viewer is None or not viewer.running:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=OFF)
    return viewer


ViewerDep = Annotated[ViewerService, Depends(get_viewer)]


def viewer_info(request: Request) -> dict[str, Any]:
    """Whether the viewer runs, and where: ``url`` is the path on this server (``/viewer/``);
    ``port`` is viser's internal loopback port."""
    viewer: ViewerService | None = getattr(request.app.state, "viewer", None)
    if viewer is None or not viewer.running:
        return {"enabled": False, "url": None, "port": None}
    # viser binds loopback only; the studio serves it under its own origin (app.api.viewer_proxy)
    return {"enabled": True, "url": "/viewer/", "port": viewer.port}


def show(body: ShowRequest, viewer: ViewerDep) -> dict[str, Any]:
    """Draw a stored demo (trail, pose frames, stiffness ellipsoids) and/or a model's rollout
    over ``periods`` cycles."""
    if body.demo_id is None and body.model_id is None:
        raise HTTPException(422, detail="body: give demo_id, model_id or both")
    shown: list[str] = []
    try:
        if body.offset is not None:
            viewer.set_offset(body.offset)
        if body.demo_id is not None:
            shown += viewer.show_demo(body.demo_id)
        if body.model_id is not None:
            shown += viewer.show_model(body.model_id, periods=body.periods)
    except ViewerUnavailableError:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=OFF) from None
    except LookupError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from None
    except ValueError as exc:
        raise HTTPException(422, detail=str(exc)) from None
    return {"shown": shown, "offset_m": viewer.data.current_offset().tolist()}


def clear(viewer: ViewerDep) -> dict[str, Any]:
    """Remove every shown demo and model; returns the scene nodes removed."""
    return {"cleared": viewer.clear()}


def build_router(*, document_actions: bool = True) -> APIRouter:
    """The viewer's routes. ``document_actions=False`` leaves show and clear out of the OpenAPI
    document (for an app configured without a viewer, where they can only answer 503);
    ``GET /api/viewer`` is always documented."""
    r = APIRouter(prefix="/api/viewer", tags=["viewer"])
    r.add_api_route(
        "", viewer_info, methods=["GET"], response_model=ViewerInfo, summary="Where it runs"
    )
    r.add_api_route(
        "/show",
        show,
        methods=["POST"],
        response_model=Shown,
        summary="Draw a demo and/or a model's rollout",
        responses={
            404: {"description": "no such demo or model"},
            503: {"description": OFF},
        },
        include_in_schema=document_actions,
    )
    r.add_api_route(
        "/clear",
        clear,
        methods=["POST"],
        response_model=Cleared,
        summary="Remove every demo and model",
        responses={503: {"description": OFF}},
        include_in_schema=document_actions,
    )
    return r


#: The routes with everything documented.
router = build_router()
