"""Demonstrations: upload (MCAP), list, get, download and delete."""

from __future__ import annotations

from pathlib import PurePath
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, Form, HTTPException, Query, Response, UploadFile, status
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field

from app.api.deps import SettingsDep, StoreDep
from app.api.limits import too_large_detail
from app.demo import clean_label
from app.fitting import check_demo_usable
from app.mcap import ReadLimits
from app.store import storage_errors

router = APIRouter(prefix="/api/demos", tags=["demos"])

_EXAMPLE: dict[str, Any] = {
    "id": "20261214T101500-3fa2b9c1",
    "name": "drill, 5 turns",
    "created": "2026-12-14T10:15:00.123Z",
    "duration_s": 10.0,
    "n_samples": 5001,
    "channels": ["position", "orientation", "stiffness"],
    "period_s": 2.0,
    "n_cycles": 5,
    "source": "simulator",
    "flavour": "json",
    "topic": "/ee_pose",
    "pose_topics": ["/ee_pose"],
    "robot": "panda",
    "scene": "drill",
    "size_bytes": 512345,
}


class DemoSummary(BaseModel):
    """What the store knows about one demonstration (listing decodes nothing)."""

    model_config = {"json_schema_extra": {"examples": [_EXAMPLE]}}

    id: str
    name: str
    created: str = Field(description="ISO 8601, UTC")
    duration_s: float
    n_samples: int = Field(description="pose samples")
    channels: list[str] = Field(description="position, orientation, stiffness, joint_states")
    period_s: float | None = Field(description="estimated period; null when there is none")
    n_cycles: int | None = None
    span: dict[str, int | float] | None = Field(
        default=None, description="start_s, end_s (s), n_cycles (a whole number)"
    )
    period_verified: bool | None = None
    source: str = Field(description="studio, simulator, foxglove-json, foxglove-protobuf, ros2")
    flavour: str = Field(description="message encoding of the pose channel: json, protobuf, ros2")
    topic: str = Field(description="the pose channel used")
    pose_topics: list[str] = Field(default_factory=list, description="every pose channel")
    robot: str = ""
    scene: str = ""
    size_bytes: int = 0


class DemoSamples(BaseModel):
    """Decoded samples of a demonstration, evenly thinned to at most ``max_points``."""

    id: str
    t: list[float]
    position: list[list[float]]
    orientation: list[list[float]] = Field(description="w, x, y, z")
    stiffness_t: list[float] | None = None
    stiffness: list[list[list[float]]] | None = None


_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {
        "description": "No demo with that id",
        "content": {
            "application/json": {"example": {"detail": "demo '20261214T101500-3fa2b9c1' not found"}}
        },
    },
}


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=DemoSummary,
    summary="Upload a demonstration (MCAP)",
    description="Accepts the studio layout (foxglove.PoseInFrame JSON on /ee_pose), "
    "foxglove-sdk protobuf PoseInFrame/FrameTransform and ROS 2 PoseStamped/TransformStamped "
    "(CDR). With several pose channels, `topic` picks one; otherwise the choice is automatic and "
    "reported in the summary. The file is stored unchanged.",
    responses={
        413: {"description": "Larger than RPDMP_MAX_UPLOAD_MB"},
        415: {
            "description": "Not an MCAP file",
            "content": {
                "application/json": {
                    "example": {
                        "detail": "not an MCAP file: starts with b'hello', not the MCAP magic bytes"
                    }
                }
            },
        },
        422: {
            "description": "MCAP without a usable demonstration (no poses, NaN, non-unit "
            "quaternions, timestamps going backwards, too short, truncated)"
        },
    },
)
def upload_demo(
    store: StoreDep,
    settings: SettingsDep,
    file: Annotated[UploadFile, File(description="the .mcap file")],
    name: Annotated[str | None, Form(max_length=1000, description="display name")] = None,
    topic: Annotated[
        str | None, Form(max_length=1000, description="pose channel to use, e.g. /ee_pose")
    ] = None,
) -> dict[str, Any]:
    limit = settings.max_upload_bytes
    with store.upload_file() as tmp:
        with open(tmp, "wb") as out, storage_errors("the upload"):
            copied = 0
            while chunk := file.file.read(1 << 20):
                copied += len(chunk)
                if copied > limit:
                    raise HTTPException(413, detail=too_large_detail(limit))
                out.write(chunk)
        default = clean_label(PurePath(file.filename).stem) if file.filename else None
        return store.add_demo_file(
            tmp,
            name=clean_label(name),
            topic=topic or None,
            move=True,
            default_name=default,
            limits=ReadLimits.for_file(copied, upload_limit=limit),
            check=check_demo_usable,
        )


@router.get("", response_model=list[DemoSummary], summary="List demonstrations")
def list_demos(store: StoreDep) -> list[dict[str, Any]]:
    return store.list_demos()


@router.get(
    "/{demo_id}", response_model=DemoSummary, summary="One demonstration", responses=_ERRORS
)
def get_demo(demo_id: str, store: StoreDep) -> dict[str, Any]:
    return store.get_demo(demo_id)


@router.get(
    "/{demo_id}/mcap",
    summary="Download the stored MCAP file",
    response_class=FileResponse,
    responses={**_ERRORS, 200: {"content": {"application/octet-stream": {}}}},
)
def download_demo(demo_id: str, store: StoreDep) -> FileResponse:
    store.get_demo(demo_id)
    path = store.demo_path(demo_id)
    return FileResponse(path, media_type="application/octet-stream", filename=f"{demo_id}.mcap")


@router.get(
    "/{demo_id}/samples",
    response_model=DemoSamples,
    summary="Decoded samples (thinned) for plotting",
    responses=_ERRORS,
)
def demo_samples(
    demo_id: str,
    store: StoreDep,
    max_points: Annotated[int, Query(ge=2, le=100_000)] = 2000,
) -> dict[str, Any]:
    demo = store.load_demo(demo_id)  # a file changed on disk since it was stored: 422
    idx = np.unique(np.linspace(0, demo.n_samples - 1, min(max_points, demo.n_samples)).astype(int))
    out: dict[str, Any] = {
        "id": demo_id,
        "t": demo.t[idx].tolist(),
        "position": demo.position[idx].tolist(),
        "orientation": demo.orientation[idx].tolist(),
    }
    if demo.stiffness is not None and demo.stiffness_t is not None:
        kidx = np.unique(
            np.linspace(0, len(demo.stiffness) - 1, min(max_points, len(demo.stiffness))).astype(
                int
            )
        )
        out["stiffness_t"] = demo.stiffness_t[kidx].tolist()
        out["stiffness"] = demo.stiffness[kidx].tolist()
    return out


@router.delete(
    "/{demo_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a demonstration (models fitted to it stay)",
    responses=_ERRORS,
)
def delete_demo(demo_id: str, store: StoreDep) -> Response:
    store.delete_demo(demo_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
