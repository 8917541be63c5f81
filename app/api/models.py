"""Models: fit a skill to a stored demonstration, list, download, delete and roll out."""

from __future__ import annotations

import json
import logging
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Body, HTTPException, Query, Response, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import CleanName, PoolDep, StoreDep
from app.fitting import max_stable_dt
from app.mcap import DemoFormatError
from app.modelling import fit_and_store, load_skill
from app.rollout_plan import RolloutPlan, plan_rollout
from app.store import DemoStore, NotFoundError
from app.workpool import WorkPool, rollout_job, rollout_mcap_job

logger = logging.getLogger(__name__)

router = APIRouter(prefix="/api/models", tags=["models"])

#: most demos one fit takes
MAX_DEMOS_PER_FIT = 20
#: longest rollout served (samples: 100 s at 500 Hz), so one request cannot exhaust memory
MAX_ROLLOUT_STEPS = 50_000
#: samples of a rollout whose step the server widens to fit (enough to draw and compare)
DRAWN_ROLLOUT_STEPS = 20_000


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
                    "demo_ids": ["20261214T101500-3fa2b9c1", "20261214T102200-77d0e4b2"],
                    "name": "drill skill from two demos",
                },
                {
                    "demo_id": "20261214T101500-3fa2b9c1",
                    "name": "drill skill",
                    "options": {"n_basis": 40, "orientation": "so3"},
                },
            ]
        },
    )

    demo_id: str | None = Field(default=None, max_length=100, description="the demo to fit")
    demo_ids: list[str] | None = Field(
        default=None,
        max_length=MAX_DEMOS_PER_FIT,
        description="several demos of one skill, fitted together (instead of demo_id): their "
        "cycles are aligned on one phase and one mean cycle is fitted; each demo's kept span "
        "is in metrics.demos; they need the same channels, and no window options",
    )
    name: CleanName = None
    options: FitOptions | None = None

    def demo_list(self) -> list[str]:
        """The demo ids to fit, checked: one of demo_id, demo_ids; no duplicates (422)."""
        if self.demo_id is not None and self.demo_ids is not None:
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                detail="demo_id, demo_ids: give one of them, not both",
            )
        if self.demo_ids is None:
            if self.demo_id is None:
                raise HTTPException(
                    status.HTTP_422_UNPROCESSABLE_CONTENT,
                    detail="demo_id: give the demo to fit (or demo_ids: several demos)",
                )
            return [self.demo_id]
        if not self.demo_ids:
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                detail="demo_ids: the list is empty; give at least one demo id",
            )
        seen: set[str] = set()
        for demo_id in self.demo_ids:
            if demo_id in seen:
                raise HTTPException(
                    status.HTTP_422_UNPROCESSABLE_CONTENT,
                    detail=f"demo_ids: {demo_id!r} is listed twice; give each demo once",
                )
            seen.add(demo_id)
        return list(self.demo_ids)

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
    demo_id: str | None = Field(
        default=None, description="the demo fitted (the first one when several were)"
    )
    demo_ids: list[str] | None = Field(
        default=None, description="every demo fitted, when several were fitted together"
    )
    options: dict[str, Any] = Field(default_factory=dict)
    channels: list[str] = Field(default_factory=list)
    period_s: float | None = None
    n_cycles: int | None = None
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
    periods: float = Field(description="periods rolled out (fewer than asked when more do not fit)")
    dt: float = Field(description="time step used (s; larger than asked when the steps do not fit)")
    note: str = Field(default="", description="what was chosen instead of the request, in words")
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
    return load_skill(store, model_id)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ModelSummary,
    summary="Fit a skill to a stored demonstration, or to several",
    description="Fits every channel of the demo (stiffness is interpolated onto the pose "
    "times) and reports the period, the cycles used and the mean and max error per channel. "
    "`demo_ids` instead of `demo_id` fits one skill to several demos of it (same channels): "
    "`metrics.demos` gives each one's kept span, `metrics.demo_spread` how far each one's own "
    "mean cycle lies from the common one.",
    responses={
        **_NOT_FOUND,
        422: {"description": "Bad options, or the library refused the demonstration"},
    },
)
def create_model(store: StoreDep, pool: PoolDep, request: FitRequest) -> dict[str, Any]:
    demo_ids = request.demo_list()
    ids: str | list[str] = demo_ids if request.demo_ids is not None else demo_ids[0]
    return fit_and_store(store, ids, request.skill_options(), name=request.name, pool=pool)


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
    model = store.get_model(model_id)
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
    return store.get_model_summary(model_id)


@router.delete(
    "/{model_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a model",
    responses=_NOT_FOUND,
)
def delete_model(model_id: str, store: StoreDep) -> Response:
    store.delete_model(model_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _fit_summary(summary: dict[str, Any]) -> dict[str, Any] | None:
    m = summary.get("metrics")
    if not isinstance(m, dict):
        return None
    keys = ("shape", "timing", "spread", "period_verified", "warnings")
    return {k: m[k] for k in keys if k in m} or None


def _rollout_steps(skill: Any, body: RolloutRequest) -> RolloutPlan:
    """The rollout to run for ``body``: the step and the periods chosen to fit
    MAX_ROLLOUT_STEPS (see :mod:`app.rollout_plan`); refused (422) before any work when ``dt``
    is too coarse for the skill's integration to stay stable or one period cannot be drawn."""
    dt_max = max_stable_dt(skill)
    if body.dt > dt_max:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            detail=f"dt: {body.dt:g} s is too coarse for this skill (period "
            f"{float(skill.period_):.3g} s): its integration is stable up to {dt_max:.3g} s",
        )
    try:
        return plan_rollout(
            float(skill.period_),
            body.periods,
            body.dt,
            max_steps=MAX_ROLLOUT_STEPS,
            dt_max=dt_max,
            target_steps=DRAWN_ROLLOUT_STEPS,
        )
    except ValueError as exc:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT, detail=f"rollout too long: {exc}"
        ) from None


def _mcap_response(
    skill: Any, model_id: str, body: RolloutRequest, pool: WorkPool | None, store: DemoStore
) -> Response:
    plan = _rollout_steps(skill, body)
    name = f"rollout of {model_id}"
    if pool is not None:  # the stored document pickles faster than the skill
        data = pool.run(rollout_mcap_job, store.get_model(model_id), plan.periods, plan.dt, name)
    else:
        data = rollout_mcap_job(skill, plan.periods, plan.dt, name)
    return Response(
        data,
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
    pool: PoolDep,
    body: Annotated[RolloutRequest | None, Body()] = None,
    format: Annotated[Literal["json", "mcap"], Query(description="json or mcap")] = "json",
) -> Any:
    body = body or RolloutRequest()
    skill, summary = _load_skill(store, model_id)
    if format == "mcap":
        return _mcap_response(skill, model_id, body, pool, store)
    plan = _rollout_steps(skill, body)
    n_steps = plan.n_steps
    period = float(skill.period_)
    demo_id = summary.get("demo_id")
    demo = source = None
    if demo_id:
        try:
            if pool is not None:
                topic = store.get_demo(demo_id).get("topic")
                source = (str(store.demo_path(demo_id)), topic)
            else:
                demo = store.load_demo(demo_id)
        except (NotFoundError, DemoFormatError):
            logger.info("model %s: demo %s is gone; rollout without errors", model_id, demo_id)
    if pool is not None:
        roll, comparison = pool.run(
            rollout_job, store.get_model(model_id), n_steps, plan.dt, None, source
        )
    else:
        roll, comparison = rollout_job(skill, n_steps, plan.dt, demo)
    out: dict[str, Any] = {
        "model_id": model_id,
        "demo_id": demo_id,
        "periods": plan.periods,
        "dt": plan.dt,
        "note": plan.note,
        "period_s": period,
        "t": (np.arange(n_steps) * plan.dt).tolist(),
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
    model_id: str,
    store: StoreDep,
    pool: PoolDep,
    body: Annotated[RolloutRequest | None, Body()] = None,
) -> Response:
    skill, _ = _load_skill(store, model_id)
    return _mcap_response(skill, model_id, body or RolloutRequest(), pool, store)
