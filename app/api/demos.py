"""Demonstrations: upload (MCAP, ROS bags, CSV, C3D), list, get, download and delete; and
``POST /api/recordings/inspect``, what a recording holds before it is imported."""

from __future__ import annotations

import hashlib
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
from app.recordings import (
    FORMATS,
    DemoFormatError,
    ImportOptions,
    ReadLimits,
    as_stored,
    inspect,
    read_demo,
)
from app.recordings.formats import detect_format
from app.store import DemoSummary, storage_errors

router = APIRouter(prefix="/api/demos", tags=["demos"])
inspect_router = APIRouter(prefix="/api/recordings", tags=["demos"])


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
    summary="Upload a demonstration (MCAP, ROS 1 .bag, ROS 2 .db3, CSV, C3D)",
    description="Accepts the studio layout (foxglove.PoseInFrame JSON on /ee_pose), "
    "foxglove-sdk protobuf PoseInFrame/FrameTransform and ROS 2 PoseStamped/TransformStamped "
    "(CDR), in MCAP or ROS bags; CSV with a header naming t, x, y, z, qx, qy, qz, qw; C3D with "
    "`markers` naming three markers of a rigid cluster. With several pose channels, `topic` "
    "picks one; `parent_frame` and `child_frame` compose the pose from /tf and /tf_static. "
    "An MCAP read as it is is stored unchanged (201); anything else is stored in the studio "
    "layout, its source named in the metadata. Uploading an MCAP identical to a stored demo's "
    "file (and, when `topic` is given, read through the same channel) stores nothing: the "
    "answer is 200 with the stored demo's summary (its id and name as stored).",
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
    file: Annotated[UploadFile, File(description="the recording: .mcap, .bag, .db3, .csv, .c3d")],
    name: Annotated[str | None, Form(max_length=1000, description="display name")] = None,
    topic: Annotated[
        str | None, Form(max_length=1000, description="pose channel to use, e.g. /ee_pose")
    ] = None,
    format: Annotated[
        str | None,
        Form(max_length=10, description=f"one of {', '.join(FORMATS)}; default: detected"),
    ] = None,
    parent_frame: Annotated[
        str | None, Form(max_length=1000, description="/tf frame the pose is expressed in")
    ] = None,
    child_frame: Annotated[
        str | None, Form(max_length=1000, description="/tf frame whose pose is learned")
    ] = None,
    markers: Annotated[
        str | None,
        Form(max_length=1000, description="C3D: three marker labels of a rigid cluster, a,b,c"),
    ] = None,
    quaternion_order: Annotated[
        str | None, Form(max_length=4, description="CSV q0..q3 columns: xyzw or wxyz")
    ] = None,
    units: Annotated[
        str | None, Form(max_length=100, description="CSV units: mm, or t=ms,x=mm,...")
    ] = None,
) -> dict[str, Any]:
    limit = settings.max_upload_bytes
    opts = _options(
        file, topic, format, parent_frame, child_frame, markers, quaternion_order, units
    )
    with store.upload_file() as tmp:
        digest = hashlib.sha256()
        copied = _copy_upload(file, tmp, limit, digest)
        default = clean_label(PurePath(file.filename).stem) if file.filename else None
        limits = ReadLimits.for_file(copied, upload_limit=limit)
        with open(tmp, "rb") as f:
            head = f.read(4096)
        fmt = opts.format or detect_format(head, file.filename)
        if fmt == "mcap" and not opts.converts:
            summary = store.add_demo_file(
                tmp,
                name=clean_label(name),
                topic=opts.topic,
                move=True,
                default_name=default,
                limits=limits,
                check=check_demo_usable,
                dedupe=True,
                sha256=digest.hexdigest(),
            )
            if summary.pop("existing", False):
                response.status_code = status.HTTP_200_OK
            return summary
        # Any other format, or frames composed from /tf: stored in the studio's own layout.
        demo = read_demo(tmp, ImportOptions(**{**opts.__dict__, "format": fmt}), limits=limits)
        try:
            check_demo_usable(demo)
        except ValueError as exc:
            raise DemoFormatError(str(exc)) from exc
        demo = as_stored(demo, file.filename)
        return store.add_demo(demo, name=clean_label(name) or default)


def _options(
    file: UploadFile,
    topic: str | None,
    format: str | None,
    parent_frame: str | None,
    child_frame: str | None,
    markers: str | None,
    quaternion_order: str | None,
    units: str | None,
) -> ImportOptions:
    fmt = (format or "").strip().lower() or None
    if fmt is not None and fmt not in FORMATS:
        raise HTTPException(422, detail=f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    names = tuple(m.strip() for m in (markers or "").split(",") if m.strip())
    if markers and len(names) != 3:
        raise HTTPException(
            422, detail=f"markers: name three markers of a rigid cluster, got {len(names)}"
        )
    order = quaternion_order or "xyzw"
    if order not in ("xyzw", "wxyz"):
        raise HTTPException(422, detail=f"quaternion_order {order!r}: expected xyzw or wxyz")
    return ImportOptions(
        format=fmt,
        topic=topic or None,
        parent_frame=parent_frame or None,
        child_frame=child_frame or None,
        markers=names,
        quaternion_order=order,
        units=units or "",
        filename=file.filename,
    )


def _copy_upload(file: UploadFile, tmp: Any, limit: int, digest: Any = None) -> int:
    """Stream the upload into ``tmp`` (413 beyond ``limit``), hashing it into ``digest``."""
    with open(tmp, "wb") as out, storage_errors("the upload"):
        copied = 0
        while chunk := file.file.read(1 << 20):
            copied += len(chunk)
            if copied > limit:
                raise HTTPException(413, detail=too_large_detail(limit))
            out.write(chunk)
            if digest is not None:
                digest.update(chunk)
    return copied


@inspect_router.post(
    "/inspect",
    summary="What a recording holds (topics, schemas, counts, rates, /tf frames), unstored",
    description="For MCAP and ROS bags: every topic with its schema, message count, rate and "
    "whether it gives a pose, and the frames of /tf and /tf_static with their parents (pass "
    "two of them as parent_frame and child_frame to the upload); for CSV the columns, for C3D "
    "the marker labels. Nothing is stored.",
    responses={
        413: {"description": "Larger than RPDMP_MAX_UPLOAD_MB, or than it may inflate to"},
        415: {"description": "Not a recording format the studio reads"},
        422: {"description": "A recording that cannot be read (truncated, corrupt, hostile)"},
    },
)
def inspect_recording(
    store: StoreDep,
    settings: SettingsDep,
    file: Annotated[UploadFile, File(description="the recording")],
    format: Annotated[
        str | None, Form(max_length=10, description=f"one of {', '.join(FORMATS)}")
    ] = None,
) -> dict[str, Any]:
    limit = settings.max_upload_bytes
    opts = _options(file, None, format, None, None, None, None, None)
    with store.upload_file() as tmp:
        copied = _copy_upload(file, tmp, limit)
        return inspect(tmp, opts, limits=ReadLimits.for_file(copied, upload_limit=limit))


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
