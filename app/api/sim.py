"""Simulation and teaching routes: /api/sim/... and /api/teach/....

The service object is ``request.app.state.sim`` (:class:`app.sim.service.SimService`, started
in the lifespan) and the store ``request.app.state.store``. Errors are ``{"detail": ...}``:
422 for invalid values (unknown scene, bad periods, malformed pose), 404 for a missing model,
409 when the simulation is busy (teaching while replaying) or not in the needed state, 503
when the simulation is not running.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Request, status
from pydantic import BaseModel, Field

from app.sim.service import SimError, SimService
from app.sim.tasks import MAX_PERIODS

router = APIRouter(tags=["simulation"])


def get_sim(request: Request) -> SimService:
    sim: SimService | None = getattr(request.app.state, "sim", None)
    if sim is None:
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE, detail="the simulation is disabled"
        )
    return sim


SimDep = Annotated[SimService, Depends(get_sim)]


def _clean(value: Any) -> Any:
    """JSON-safe copy: non-finite floats become None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def _call(fn: Any, *args: Any, **kwargs: Any) -> Any:
    try:
        return _clean(fn(*args, **kwargs))
    except SimError as exc:
        raise HTTPException(exc.status_code, detail=str(exc)) from None
    except ValueError as exc:
        raise HTTPException(422, detail=str(exc)) from None


class ReplayRequest(BaseModel):
    model_id: str = Field(min_length=1, max_length=128, examples=["a1b2c3"])
    scene: str = Field(examples=["drill"], description="drill or saw")
    periods: int | None = Field(
        default=None, ge=1, le=MAX_PERIODS, description="periods to run (default 3)"
    )
    paced: bool = Field(default=False, description="run in real time (for the 3D view)")


class TeachStartRequest(BaseModel):
    scene: str = Field(examples=["drill"], description="drill or saw")


class HandTarget(BaseModel):
    position: list[float] = Field(min_length=3, max_length=3, examples=[[0.5, 0.0, 0.4]])
    orientation: list[float] = Field(
        min_length=4, max_length=4, examples=[[0.0, 1.0, 0.0, 0.0]], description="w, x, y, z"
    )


class TeachStopRequest(BaseModel):
    name: str | None = Field(default=None, max_length=200)


class ScriptedRequest(BaseModel):
    scene: str = Field(examples=["drill"], description="drill or saw")
    periods: int = Field(default=3, ge=1, le=MAX_PERIODS)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    partner_rate: float = Field(
        default=0.5, ge=0.1, le=2.0, description="sawing partner's rate (Hz, saw only)"
    )


@router.get("/api/sim/state", summary="Latest simulation snapshot")
def sim_state(sim: SimDep) -> dict[str, Any]:
    """Mode, status, joint angles, end-effector pose (w, x, y, z), stiffness, scene state."""
    out: dict[str, Any] = _clean(sim.snapshot())
    return out


@router.post("/api/sim/replay", summary="Replay a stored model in a scene")
def sim_replay(body: ReplayRequest, sim: SimDep) -> dict[str, Any]:
    """Runs the model under Cartesian impedance control; returns the report (tracking
    errors, task figures, status) and the id of the stored executed demo."""
    out: dict[str, Any] = _call(
        sim.replay, body.model_id, body.scene, body.periods, paced=body.paced
    )
    return out


@router.post("/api/teach/start", summary="Start an interactive teaching session")
def teach_start(body: TeachStartRequest, sim: SimDep) -> dict[str, Any]:
    out: dict[str, Any] = _call(sim.teach_start, body.scene)
    return out


@router.post("/api/teach/target", summary="Move the virtual hand's target pose")
def teach_target(body: HandTarget, sim: SimDep) -> dict[str, Any]:
    out: dict[str, Any] = _call(sim.set_hand_target, body.position, body.orientation)
    return out


@router.post("/api/teach/stop", summary="Stop teaching and save the demonstration")
def teach_stop(sim: SimDep, body: TeachStopRequest | None = None) -> dict[str, Any]:
    out: dict[str, Any] = _call(sim.teach_stop, name=None if body is None else body.name)
    return out


@router.post(
    "/api/teach/scripted",
    summary="Record a scripted demonstration",
    status_code=status.HTTP_201_CREATED,
)
def teach_scripted(body: ScriptedRequest, sim: SimDep) -> dict[str, Any]:
    """A scripted teacher turns the handwheel (drill) or saws with the partner (saw) for
    ``periods`` cycles; the demo is stored and its summary returned."""
    out: dict[str, Any] = _call(
        sim.teach_scripted,
        body.scene,
        body.periods,
        seed=body.seed,
        partner_rate=body.partner_rate,
    )
    return out
