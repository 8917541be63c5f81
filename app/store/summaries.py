"""Summaries the store keeps for each demo and model, and the ids it makes.

:class:`DemoSummary` is both what ``GET /api/demos`` returns and what the store accepts from its
index and sidecars (validated strictly: a wrong type is a damaged entry, rebuilt from files).
"""

from __future__ import annotations

import json
import re
import secrets
from datetime import datetime, timezone
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

if TYPE_CHECKING:
    from app.demo import Demonstration

ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")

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
    "sha256": "9f2c0c3b1d0e4a6f8b7c5d3e1f0a2b4c6d8e0f1a3b5c7d9e1f2a4b6c8d0e2f4a",
}


class DemoSummary(BaseModel):
    """What the store knows about one demonstration (listing decodes nothing)."""

    model_config = ConfigDict(json_schema_extra={"examples": [_EXAMPLE]}, allow_inf_nan=False)

    id: str
    name: str
    created: str = Field(description="ISO 8601, UTC")
    duration_s: float
    n_samples: int = Field(ge=0, description="pose samples")
    channels: list[str] = Field(description="position, orientation, stiffness, joint_states")
    period_s: float | None = Field(gt=0, description="estimated period; null when there is none")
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
    size_bytes: int = Field(default=0, ge=0)
    sha256: str | None = Field(
        default=None,
        description="SHA-256 of the stored file (hex): uploading the same bytes again answers "
        "with this demo instead of storing a copy",
    )

    @field_validator("span")
    @classmethod
    def _span_has_bounds(cls, v: dict[str, float] | None) -> dict[str, float] | None:
        if v is not None and not {"start_s", "end_s"} <= set(v):
            raise ValueError("span: expected start_s and end_s")
        return v


def valid_demo_summary(summary: Any, demo_id: str) -> bool:
    """Whether ``summary`` is a demo summary the API can serve for ``demo_id``."""
    if not isinstance(summary, dict) or summary.get("id") != demo_id:
        return False
    try:
        DemoSummary.model_validate(summary, strict=True)
    except ValidationError:
        return False
    return True


def valid_model_summary(summary: Any, model_id: str) -> bool:
    """Whether ``summary`` is a model summary for ``model_id``: an id, a name and a creation
    time, and the parts every listing reads of the right type (the rest is free). A bare
    ``{id, created}`` (what a fit cut short used to leave) is not: it is rebuilt from files."""
    if not isinstance(summary, dict) or summary.get("id") != model_id:
        return False
    typed: dict[str, type] = {"name": str, "created": str}
    optional: dict[str, type | tuple[type, ...]] = {
        "demo_id": (str, type(None)),
        "options": dict,
        "channels": list,
        "metrics": dict,
        "period_s": (int, float, type(None)),
        "n_cycles": (int, float, type(None)),
    }
    if not all(isinstance(summary.get(k), t) for k, t in typed.items()):
        return False
    if not all(k not in summary or isinstance(summary[k], t) for k, t in optional.items()):
        return False
    if not all(isinstance(c, str) for c in summary.get("channels", [])):
        return False
    try:  # what the API cannot send (NaN, infinities) is not a summary it can serve
        json.dumps(summary, allow_nan=False)
    except ValueError:
        return False
    return True


def iso_utc(moment: datetime) -> str:
    return moment.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def utc_now() -> str:
    return iso_utc(datetime.now(timezone.utc))


def mtime_utc(mtime: float) -> str:
    return iso_utc(datetime.fromtimestamp(mtime, timezone.utc))


def new_id() -> str:
    """A fresh id: creation time (sortable) plus random hex."""
    return datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S") + "-" + secrets.token_hex(4)


def valid_id(item_id: str) -> bool:
    return bool(ID_PATTERN.match(item_id))


def estimate_demo_period(demo: Demonstration) -> float | None:
    """The demo's period (s) as a fit would find it (same channels and rules), or None."""
    from app.fitting import demo_period

    return demo_period(demo)["period_s"]  # type: ignore[no-any-return]


def demo_summary(
    demo: Demonstration, demo_id: str, name: str, size: int, sha256: str | None = None
) -> dict[str, Any]:
    """The summary stored in the index for ``demo`` (period estimated here, once)."""
    from app.fitting import demo_period

    found = demo_period(demo)
    meta = demo.metadata
    summary: dict[str, Any] = {
        "id": demo_id,
        "name": name,
        "created": utc_now(),
        "duration_s": demo.duration_s,
        "n_samples": demo.n_samples,
        "channels": demo.channels,
        "period_s": found["period_s"],
        "n_cycles": found["n_cycles"],
        "span": found["span"],
        "period_verified": found["period_verified"],
        "source": demo.source,
        "flavour": meta.get("flavour", "json"),
        "topic": meta.get("topic", "/ee_pose"),
        "pose_topics": [s for s in meta.get("pose_topics", "/ee_pose").split(",") if s],
        "robot": demo.robot,
        "scene": demo.scene,
        "size_bytes": size,
    }
    if sha256 is not None:
        summary["sha256"] = sha256
    return summary


def model_summary_from_document(model: Any, model_id: str, created: str) -> dict[str, Any] | None:
    """A summary rebuilt from a model file whose own summary was lost (the fit's errors are
    gone with it); None when the file is no skill document."""
    if not isinstance(model, dict) or model.get("format") != "rpdmp.skill":
        return None
    period = model.get("period")
    channels = model.get("channels")
    return {
        "id": model_id,
        "name": f"recovered model {model_id}",
        "created": created,
        "channels": sorted(str(c) for c in channels) if isinstance(channels, dict) else [],
        "period_s": float(period)
        if isinstance(period, (int, float)) and not isinstance(period, bool)
        else None,
        "metrics": {
            "warnings": [
                "the model's summary was lost (the fit was cut short or the file was copied in "
                "by hand): rebuilt from the model file, without the fit's errors; fit again "
                "to get them"
            ]
        },
    }
