"""Simulation and teaching routes: /api/sim/... and /api/teach/....

The service object is ``request.app.state.sim`` (:class:`app.sim.service.SimService`, started
in the lifespan) and the store ``request.app.state.store``. Errors are ``{"detail": ...}``:
422 for invalid values (unknown scene, bad periods, malformed pose, a hand target outside the
reach box, a model replayed in another scene than the one it was taught in), 404 for a missing
model, 409 when the simulation is busy (teaching while replaying) or not in the needed state
(no session, a session that ended at its time limit, a recording too short to save), 503 when
the simulation is not running.

Teaching: ``/api/teach/start`` opens a session in ``drill``, ``saw`` or ``free``; each
``/api/teach/target`` moves the dragged pose, which the scene's guide turns into the hand's
target (drill: the drag's angle about the wheel axis turns the crank; saw: its position along
the guide moves the saw; free: the hand follows). Its answer, like ``/api/sim/state`` during
the session, carries the live feedback: ``hand_target``, ``drag_target``, ``hand_error_m``,
``following``, ``blocked`` (``[{"kind": "joint_limit"|"grip"|"reach", "message"}]``),
``cycles``, ``period_s``, ``period_note``, ``ready_to_fit``, ``time_left_s``,
``time_limit_s``, ``guide`` (what the drag does) and ``asked_turns`` (drill) or
``asked_slide_m`` (saw), and ``online``: the online learner's state (period, cycles and how
steady they were, ``summary`` in words, ``handover_ready``, ``handed_over``); see
``/api/teach/handover`` and ``/api/teach/takeback``. At the time limit the session ends by
itself and is saved; the state then has ``status: "ended"``, a ``message`` and the saved demo
under ``last``.

One session, one truth: the state carries the session's ``session_id``, ``name`` and
``scene``, so a page reloaded during a session shows it and can stop it; ``progress`` says
in plain words how far the person got (only the person's drags count); a session without
input for a minute is ``paused`` (status ``paused``) and is not saved unless asked.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, Request, status
from pydantic import BaseModel, Field

from app.api.deps import CleanName
from app.sim.reports import ReplayResult, SimSnapshot, TeachFeedback
from app.sim.service import SimError, SimService
from app.sim.tasks import MAX_PERIODS

router = APIRouter(tags=["simulation"])


def _responses(
    conflict: str = "busy, or not in the needed state",
    *,
    invalid: bool = True,
    not_found: str | None = None,
) -> dict[int | str, dict[str, Any]]:
    """The error answers a simulation route documents (OpenAPI)."""
    out: dict[int | str, dict[str, Any]] = {}
    if not_found is not None:
        out[404] = {"description": not_found}
    out[409] = {"description": conflict}
    if invalid:
        out[422] = {"description": "invalid values"}
    out[503] = {"description": "the simulation is off or not running"}
    return out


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
    scene: str = Field(
        examples=["drill"],
        description="drill, saw or free; a model taught in drill or saw is refused elsewhere "
        "but in free (the motion alone)",
    )
    periods: int | None = Field(
        default=None, ge=1, le=MAX_PERIODS, description="periods to run (default 3)"
    )
    paced: bool = Field(default=False, description="run in real time (for the 3D view)")


class TeachStartRequest(BaseModel):
    scene: str = Field(examples=["drill"], description="drill, saw or free")
    name: str | None = Field(
        default=None,
        max_length=200,
        description="the name the recording is saved under (a stop may give another)",
    )


class HandTarget(BaseModel):
    position: list[float] = Field(
        min_length=3,
        max_length=3,
        examples=[[0.5, 0.0, 0.4]],
        description="m, world frame; inside the reach box x -0.9 to 0.9, y -0.9 to 0.9, z 0 to 1.2",
    )
    orientation: list[float] = Field(
        min_length=4, max_length=4, examples=[[0.0, 1.0, 0.0, 0.0]], description="w, x, y, z"
    )


class HandoverRequest(BaseModel):
    stiffness: Literal["table", "learned", "taught"] | None = Field(
        default=None,
        description="on the saw: 'table' (default) the state-to-action table on the saw's live "
        "state, 'learned' the online skill's stiffness channel, 'taught' the hand's 2000 N/m",
    )


class TeachStopRequest(BaseModel):
    name: CleanName = None
    save: bool = Field(default=True, description="false: end the session and keep nothing")


class TeachNameRequest(BaseModel):
    name: CleanName = None


class ScriptedRequest(BaseModel):
    scene: str = Field(examples=["drill"], description="drill, saw or free (wiping)")
    periods: int = Field(default=3, ge=1, le=MAX_PERIODS)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    partner_rate: float = Field(
        default=0.5, ge=0.1, le=2.0, description="sawing partner's rate (Hz, saw only)"
    )


@router.get(
    "/api/sim/state",
    response_model=SimSnapshot,
    response_model_exclude_unset=True,  # a field the state does not carry is left out
    summary="Latest simulation snapshot",
)
def sim_state(sim: SimDep) -> dict[str, Any]:
    """Mode, status, joint angles, end-effector pose (w, x, y, z), stiffness, scene state."""
    out: dict[str, Any] = _clean(sim.snapshot())
    return out


@router.post(
    "/api/sim/replay",
    response_model=ReplayResult,
    summary="Replay a stored model in a scene",
    responses=_responses(not_found="no such model"),
)
def sim_replay(body: ReplayRequest, sim: SimDep) -> dict[str, Any]:
    """Runs the model under Cartesian impedance control; returns the report (tracking
    errors, the task's work commanded and done, status; ``task_not_done`` with
    ``fraction_done`` when the run did less than its commanded work) and the id of the
    stored executed demo."""
    out: dict[str, Any] = _call(
        sim.replay, body.model_id, body.scene, body.periods, paced=body.paced
    )
    return out


@router.post(
    "/api/teach/start",
    summary="Start an interactive teaching session",
    responses=_responses(),
)
def teach_start(body: TeachStartRequest, sim: SimDep) -> dict[str, Any]:
    out: dict[str, Any] = _call(sim.teach_start, body.scene, name=body.name)
    return out


@router.post(
    "/api/teach/name",
    summary="Name the running teaching session",
    responses=_responses(conflict="no teaching session"),
)
def teach_name(body: TeachNameRequest, sim: SimDep) -> dict[str, Any]:
    """Every client's stop then saves the recording under this name (unless it names one)."""
    out: dict[str, Any] = _call(sim.teach_rename, body.name)
    return out


@router.post(
    "/api/teach/target",
    response_model=TeachFeedback,
    response_model_exclude_unset=True,
    summary="Move the dragged target; answers with the live feedback",
    responses=_responses(),
)
def teach_target(body: HandTarget, sim: SimDep) -> dict[str, Any]:
    out: dict[str, Any] = _call(sim.set_hand_target, body.position, body.orientation)
    return out


@router.post(
    "/api/teach/stop",
    summary="Stop teaching and save the demonstration",
    responses=_responses(),
)
def teach_stop(sim: SimDep, body: TeachStopRequest | None = None) -> dict[str, Any]:
    if body is None:
        body = TeachStopRequest()
    out: dict[str, Any] = _call(sim.teach_stop, name=body.name, save=body.save)
    return out


@router.post(
    "/api/teach/scripted",
    summary="Record a scripted demonstration",
    status_code=status.HTTP_201_CREATED,
    responses=_responses(),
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


@router.post(
    "/api/teach/handover",
    summary="Hand the taught motion over to the robot",
    responses=_responses(
        conflict="no session, or the period is not steady for two cycles yet", invalid=False
    ),
)
def teach_handover(sim: SimDep, body: HandoverRequest | None = None) -> dict[str, Any]:
    """The robot continues from the current phase under impedance control of the skill learned
    online, starting where the hand is; the answer is the session's state with a
    ``message``. Refused (409, with the reason) before the period is steady for two cycles
    (``online.handover_ready`` in the state)."""
    stiffness = None if body is None else body.stiffness
    out: dict[str, Any] = _call(sim.teach_handover, stiffness=stiffness)
    return out


@router.post(
    "/api/teach/takeback",
    summary="Take the arm back from the robot",
    responses=_responses(
        conflict="no session, or the robot is not running the skill", invalid=False
    ),
)
def teach_takeback(sim: SimDep) -> dict[str, Any]:
    """Control returns to the person's hand at the pose the robot reached (dragging does the
    same); the online learner continues."""
    out: dict[str, Any] = _call(sim.teach_takeback)
    return out
