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
from app.store import DemoSummary, storage_errors

router = APIRouter(prefix="/api/demos", tags=["demos"])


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
    "reported in the summary. The file is stored unchanged (201). Uploading bytes identical to "
    "a stored demo's file (and, when `topic` is given, read through the same channel) stores "
    "nothing: the answer is 200 with the stored demo's summary (its id and name as stored).",
    responses={
        201: {"description": "Stored: the new demo's summary"},
        200: {
            "description": "The same bytes are already stored: the stored demo's summary",
            "model": DemoSummary,
        },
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
    response: Response,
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
        summary = store.add_demo_file(
            tmp,
            name=clean_label(name),
            topic=topic or None,
            move=True,
            default_name=default,
            limits=ReadLimits.for_file(copied, upload_limit=limit),
            check=check_demo_usable,
            dedupe=True,
        )
    if summary.pop("existing", False):
        response.status_code = status.HTTP_200_OK
    return summary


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
