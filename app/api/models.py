"""Models: fit a skill to a stored demonstration, list, download, delete and roll out."""

from __future__ import annotations

import io
import json
import logging
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Body, HTTPException, Query, Response, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import CleanName, StoreDep
from app.fitting import (
    FitError,
    compare_with_demo,
    fit_skill,
    kept_span,
    max_stable_dt,
    phase0_time,
    rollout_arrays,
    rollout_demo,
)
from app.mcap import DemoFormatError, write_demo
from app.store import NotFoundError

logger = logging.getLogger(__name__)

router = APIRouter(prefix="/api/models", tags=["models"])

#: longest rollout served (samples: 100 s at 500 Hz), so one request cannot exhaust memory
MAX_ROLLOUT_STEPS = 50_000


class FitOptions(BaseModel):
    """Options of :class:`rpdmp.Skill` (omitted ones keep the library's defaults)."""

    model_config = ConfigDict(extra="forbid")

    n_basis: int | None = Field(default=None, ge=2, le=500, description="basis functions")
    alpha_z: float | None = Field(default=None, gt=0, le=1e4, description="DMP gain alpha_z")
    beta_z: float | None = Field(
        default=None, gt=0, le=1e4, description="DMP gain beta_z (default alpha_z / 4)"
    )
    width: float | None = Field(default=None, gt=0, le=1e4, description="basis width")
    orientation: Literal["quaternion", "so3"] | None = Field(
        default=None, description="orientation manifold: unit quaternions S^3 or SO(3)"
    )
    regression: Literal["lstsq", "lwr", "rls"] | None = Field(
        default=None, description="weight regression: least squares, LWR or recursive LS"
    )
    transport: bool | None = Field(
        default=None, description="parallel transport in the covariant derivative"
    )
    samples_per_cycle: int | None = Field(
        default=None, ge=8, le=20000, description="grid size of the fitted mean cycle"
    )
    harmonics: int | None = Field(
        default=None, ge=1, le=500, description="Fourier harmonics of the mean cycle"
    )
    period_s: float | None = Field(
        default=None,
        gt=0,
        le=3600,
        description="the period if known (else estimated from the motion repeating); it must "
        "hold at least 8 samples of the recording and fit in it",
    )
    start_s: float | None = Field(
        default=None,
        ge=0,
        le=1e6,
        description="start of the span to use (s from the recording's start); by default "
        "the periodic part is found",
    )
    end_s: float | None = Field(
        default=None, gt=0, le=1e6, description="end of the span to use (s from the start)"
    )
    one_period: bool | None = Field(
        default=None,
        description="the span (the whole recording by default) is exactly one period: its "
        "first sample follows its last",
    )


class FitRequest(FitOptions):
    """A demo id and fit options, either flat or under ``options`` (flat ones win)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"demo_id": "20261214T101500-3fa2b9c1", "n_basis": 30},
                {
                    "demo_id": "20261214T101500-3fa2b9c1",
                    "name": "drill skill",
                    "options": {"n_basis": 40, "orientation": "so3"},
                },
            ]
        },
    )

    demo_id: str = Field(max_length=100)
    name: CleanName = None
    options: FitOptions | None = None

    def skill_options(self) -> dict[str, Any]:
        nested = self.options.model_dump(exclude_none=True) if self.options else {}
        flat = FitOptions.model_validate(
            self.model_dump(exclude_none=True, include=set(FitOptions.model_fields))
        ).model_dump(exclude_none=True)
        return {**nested, **flat}


class ChannelError(BaseModel):
    mean: float
    max: float
    unit: str


class ModelSummary(BaseModel):
    """A stored model: where it came from and how well it reproduces its demonstration."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": "20261214T101600-9c1e22aa",
                    "name": "drill, 5 turns",
                    "created": "2026-12-14T10:16:00.456Z",
                    "demo_id": "20261214T101500-3fa2b9c1",
                    "options": {"n_basis": 30},
                    "channels": ["position", "orientation", "stiffness"],
                    "period_s": 2.0,
                    "n_cycles": 5,
                    "metrics": {
                        "shape": {
                            "position": {"mean": 0.002, "max": 0.006, "unit": "m"},
                            "orientation": {"mean": 0.01, "max": 0.03, "unit": "rad"},
                            "stiffness": {"mean": 4.0, "max": 11.0, "unit": "N/m"},
                        },
                        "timing": {"position": {"mean": 0.011, "max": 0.03, "unit": "m"}},
                        "spread": {"position": {"mean": 0.002, "max": 0.006, "unit": "m"}},
                        "errors": {"position": {"mean": 0.002, "max": 0.006, "unit": "m"}},
                        "span": {"start_s": 2.03, "end_s": 12.03, "n_cycles": 5},
                        "period_verified": True,
                        "period_source": "estimated",
                        "warnings": [],
                    },
                }
            ]
        }
    )

    id: str
    name: str = ""
    created: str
    demo_id: str | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    channels: list[str] = Field(default_factory=list)
    period_s: float | None = None
    n_cycles: float | None = None
    metrics: dict[str, Any] = Field(
        default_factory=dict,
        description="what the fit used and how well it fits: span (start_s, end_s from the "
        "recording's start, n_cycles), period_verified, period_source, the shape, timing and "
        "spread errors per channel (mean, max, unit; errors = shape), warnings, fit_time_s and "
        "the library's fit_report",
    )


class RolloutRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"periods": 3}]})

    periods: float = Field(default=1.0, gt=0, le=1000, description="number of periods to roll out")
    dt: float = Field(default=0.002, ge=1e-4, le=0.1, description="time step (s)")


class Rollout(BaseModel):
    """A rollout from phase 0 of the learned cycle, and its errors against the demo."""

    model_id: str
    demo_id: str | None
    periods: float
    dt: float
    period_s: float
    t: list[float]
    position: list[list[float]] | None = None
    orientation: list[list[float]] | None = Field(default=None, description="w, x, y, z")
    stiffness: list[list[list[float]]] | None = None
    errors: dict[str, ChannelError] | None = Field(
        default=None,
        description="null when the demo is gone or the rollout is shorter than a period",
    )
    phase_shift_s: float | None = None
    span: dict[str, Any] | None = Field(
        default=None,
        description="the span the fit kept (start_s, end_s from the recording's start, "
        "n_cycles); the errors compare the rollout with it",
    )
    fit: dict[str, Any] | None = Field(
        default=None,
        description="the fit's shape, timing and spread errors per channel (mean, max, "
        "unit), period_verified and warnings, as in the model summary",
    )


_NOT_FOUND: dict[int | str, dict[str, Any]] = {
    404: {
        "description": "No model (or demo) with that id",
        "content": {"application/json": {"example": {"detail": "model 'x' not found"}}},
    }
}


def _load_skill(store: StoreDep, model_id: str) -> tuple[Any, dict[str, Any]]:
    from rpdmp import Skill

    try:
        summary = store.get_model_summary(model_id)
        model = store.get_model(model_id)
    except NotFoundError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc
    try:
        return Skill.from_dict(model), summary
    except (ValueError, KeyError, TypeError) as exc:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, detail=f"stored model is unreadable: {exc}"
        ) from exc


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ModelSummary,
    summary="Fit a skill to a stored demonstration",
    description="Fits every channel of the demo (stiffness is interpolated onto the pose "
    "times) and reports the period, the cycles used and the mean and max error per channel.",
    responses={
        **_NOT_FOUND,
        422: {"description": "Bad options, or the library refused the demonstration"},
    },
)
def create_model(store: StoreDep, request: FitRequest) -> dict[str, Any]:
    options = request.skill_options()
    try:
        summary = store.get_demo(request.demo_id)
        demo = store.load_demo(request.demo_id)
    except NotFoundError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc
    except DemoFormatError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from exc
    try:
        result = fit_skill(demo, options)
    except FitError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from exc
    metrics = dict(result.metrics)
    meta = {
        "name": request.name or summary["name"],
        "demo_id": request.demo_id,
        "options": options,
        "channels": [c for c in demo.channels if c != "joint_states"],
        "period_s": metrics.pop("period_s"),
        "n_cycles": metrics.pop("n_cycles"),
        "metrics": metrics,
    }
    return store.add_model(result.skill.to_dict(), meta)


@router.get("", response_model=list[ModelSummary], summary="List models")
def list_models(store: StoreDep) -> list[dict[str, Any]]:
    return store.list_models()


@router.get(
    "/{model_id}",
    summary="The model JSON (download)",
    description="Exactly `Skill.to_dict()`: `rpdmp.Skill.from_dict(json.load(f))` runs it. "
    "Documented by the JSON Schema at /api/schemas/skill.",
    response_class=Response,
    responses={
        **_NOT_FOUND,
        200: {
            "content": {"application/json": {"example": {"format": "rpdmp.skill", "version": 1}}}
        },
    },
)
def get_model(model_id: str, store: StoreDep) -> Response:
    try:
        model = store.get_model(model_id)
    except NotFoundError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc
    return Response(
        json.dumps(model),
        media_type="application/json",
        headers={"Content-Disposition": f'attachment; filename="{model_id}.json"'},
    )


@router.get(
    "/{model_id}/summary",
    response_model=ModelSummary,
    summary="The model's summary and metrics",
    responses=_NOT_FOUND,
)
def get_model_summary(model_id: str, store: StoreDep) -> dict[str, Any]:
    try:
        return store.get_model_summary(model_id)
    except NotFoundError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc


@router.delete(
    "/{model_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a model",
    responses=_NOT_FOUND,
)
def delete_model(model_id: str, store: StoreDep) -> Response:
    try:
        store.delete_model(model_id)
    except NotFoundError as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from exc
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _fit_summary(summary: dict[str, Any]) -> dict[str, Any] | None:
    m = summary.get("metrics")
    if not isinstance(m, dict):
        return None
    keys = ("shape", "timing", "spread", "period_verified", "warnings")
    return {k: m[k] for k in keys if k in m} or None


def _rollout_steps(skill: Any, body: RolloutRequest) -> int:
    """Steps of the requested rollout, refused (422) before any work when too many or when
    ``dt`` is too coarse for the skill's integration to stay stable."""
    n_steps = round(body.periods * float(skill.period_) / body.dt) + 1
    if n_steps > MAX_ROLLOUT_STEPS:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            detail=f"rollout too long: {n_steps} steps, at most {MAX_ROLLOUT_STEPS} "
            "(fewer periods or a larger dt)",
        )
    dt_max = max_stable_dt(skill)
    if body.dt > dt_max:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            detail=f"dt: {body.dt:g} s is too coarse for this skill (period "
            f"{float(skill.period_):.3g} s): its integration is stable up to {dt_max:.3g} s",
        )
    return max(2, n_steps)


def _mcap_response(skill: Any, model_id: str, body: RolloutRequest) -> Response:
    _rollout_steps(skill, body)
    demo = rollout_demo(skill, body.periods, body.dt, name=f"rollout of {model_id}")
    buf = io.BytesIO()
    write_demo(demo, buf)
    return Response(
        buf.getvalue(),
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="{model_id}-rollout.mcap"'},
    )


_ROLLOUT_DOC = (
    "Rolls the skill out from phase 0 of its learned cycle and compares it with the "
    "demonstration it was fitted to (after the best phase shift). `?format=mcap` returns the "
    "rollout as an MCAP file in the studio layout instead (also at `/rollout.mcap`)."
)


@router.post(
    "/{model_id}/rollout",
    response_model=Rollout,
    summary="Roll out a model",
    description=_ROLLOUT_DOC,
    responses={**_NOT_FOUND, 200: {"content": {"application/octet-stream": {}}}},
)
def rollout(
    model_id: str,
    store: StoreDep,
    body: Annotated[RolloutRequest | None, Body()] = None,
    format: Annotated[Literal["json", "mcap"], Query(description="json or mcap")] = "json",
) -> Any:
    body = body or RolloutRequest()
    skill, summary = _load_skill(store, model_id)
    if format == "mcap":
        return _mcap_response(skill, model_id, body)
    n_steps = _rollout_steps(skill, body)
    roll = rollout_arrays(skill, n_steps, body.dt)
    period = float(skill.period_)
    comparison = None
    demo_id = summary.get("demo_id")
    if demo_id:
        try:
            demo = store.load_demo(demo_id)
            t0 = phase0_time(skill)
            comparison = compare_with_demo(
                roll, body.dt, period, demo, t_phase0_s=t0, span=kept_span(skill)
            )
        except (NotFoundError, DemoFormatError):
            logger.info("model %s: demo %s is gone; rollout without errors", model_id, demo_id)
    out: dict[str, Any] = {
        "model_id": model_id,
        "demo_id": demo_id,
        "periods": body.periods,
        "dt": body.dt,
        "period_s": period,
        "t": (np.arange(n_steps) * body.dt).tolist(),
        "errors": comparison["errors"] if comparison else None,
        "phase_shift_s": comparison["phase_shift_s"] if comparison else None,
        "span": skill.fit_report_.get("span"),
        "fit": _fit_summary(summary),
    }
    for key in ("position", "orientation", "stiffness"):
        if key in roll:
            out[key] = roll[key].tolist()
    return out


@router.post(
    "/{model_id}/rollout.mcap",
    summary="Roll out a model as an MCAP download",
    response_class=Response,
    responses={**_NOT_FOUND, 200: {"content": {"application/octet-stream": {}}}},
)
def rollout_mcap(
    model_id: str, store: StoreDep, body: Annotated[RolloutRequest | None, Body()] = None
) -> Response:
    skill, _ = _load_skill(store, model_id)
    return _mcap_response(skill, model_id, body or RolloutRequest())
