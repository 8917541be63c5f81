"""The simulation's reports as typed structures, and their words, written once.

The simulation's state is a :class:`SimSnapshot` (with a teaching session's live
:class:`TeachFeedback`). A replay ends in a :class:`ReplayReport`: what was run (scene,
periods, step), how well the robot tracked the skill, and the task's progress
(:class:`TaskProgress`: the drill's wheel turns, the saw's strokes, signed against the
commanded direction). The API answers with these models, and the CLI, the 3D viewer's panel
and the page show the same report lines (:func:`report_lines`: the report in words with
units), so a label or a unit is defined in one place only.

Status values of a replay:

- ``completed``: the run reached its end and did the commanded work;
- ``task_not_done``: the run reached its end but did less than its commanded work (fewer turns,
  the wrong way round, shorter strokes, the hand off the task object); ``fraction_done`` says
  how much of it was done;
- ``stopped`` (on request), ``tracking_lost``, ``runaway``, ``nan``: the run was interrupted;
- ``invalid_reference``: the skill's rollout was not finite; nothing ran.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

#: Statuses of a replay that did its task; any other is a failure (CLI exit status 1).
DONE_STATUSES = frozenset({"completed"})


class ReportLine(BaseModel):
    """One line of a report in words: ``label: text`` (the value with its unit)."""

    key: str = Field(description="the report field the line shows")
    label: str
    text: str


class TaskProgress(BaseModel):
    """The task's work, commanded and done, in the task's own unit (turns, strokes).

    ``done`` is signed like ``commanded`` (a drill turned the other way has a negative
    ``fraction_done`` before clipping); ``fraction_done`` is ``done / commanded`` clipped to
    0 to 1; ``completed`` says whether the run did its commanded work.
    """

    task: str = Field(description='what the task is, in words ("turn the handwheel")')
    unit: str = Field(description='unit of commanded and done ("turns", "strokes")')
    commanded: float
    done: float
    fraction_done: float = Field(ge=0.0, le=1.0)
    completed: bool
    note: str = Field(default="", description="why the work counts as not done, in words")


def fraction_of(done: float, commanded: float) -> float:
    """``done / commanded`` in the commanded direction, clipped to 0 to 1 (0 when nothing was
    commanded or the values are not finite)."""
    if not (math.isfinite(done) and math.isfinite(commanded)) or commanded == 0.0:
        return 0.0
    return float(min(max(done / commanded, 0.0), 1.0))


class ReplayReport(BaseModel):
    """What a replay did: run, tracking, grip, stiffness and the task (see the module doc)."""

    model_config = ConfigDict(extra="allow")

    scene: str
    periods: int = Field(description="periods commanded")
    period_s: float
    dt: float = Field(description="sample interval of the executed recording (s)")
    n_samples: int = 0
    status: str = "running"
    reason: str = ""
    fraction_done: float | None = Field(
        default=None, description="share of the commanded work done (0 to 1); null: no task"
    )
    task: TaskProgress | None = None
    duration_s: float | None = None
    start_residual_m: float | None = None
    start_grip_distance_m: float | None = None
    grip_held: bool | None = None
    grip_held_at_start: bool | None = None
    stiffness_source: str | None = None
    mean_position_error_m: float | None = None
    max_position_error_m: float | None = None
    mean_orientation_error_rad: float | None = None
    max_orientation_error_rad: float | None = None
    mean_orientation_error_deg: float | None = None
    max_orientation_error_deg: float | None = None
    mean_grip_force_n: float | None = None
    max_grip_force_n: float | None = None
    min_stiffness_eigenvalue: float | None = None
    # the drill
    wheel_turns: float | None = None
    commanded_turns: float | None = None
    all_turns_completed: bool | None = None
    drill_depth_m: float | None = None
    # the saw
    strokes_m: list[float] | None = None
    cycle_periods_s: list[float] | None = None
    stroke_amplitude_m: float | None = None
    commanded_stroke_m: float | None = None
    strokes_done: float | None = None
    commanded_strokes: float | None = None
    period_measured_s: float | None = None
    steady_from_cycle: int | None = Field(
        default=None, description="first cycle from which every stroke is steady; null: none"
    )
    max_partner_force_n: float | None = None
    all_stiffness_spd: bool | None = None
    lines: list[ReportLine] = Field(
        default_factory=list, description="the report in words, as the page and the CLI show it"
    )

    @property
    def done(self) -> bool:
        return self.status in DONE_STATUSES

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON types, with the report's lines (recomputed) under ``lines``."""
        out = self.model_dump(exclude={"lines"})
        out["lines"] = [line.model_dump() for line in report_lines(out)]
        return out


#: Replay report entries in words: key -> (label, scale, unit, format). The order is the order
#: of the lines.
REPORT_LABELS: dict[str, tuple[str, float, str, str]] = {
    "status": ("Status", 1.0, "", "status"),
    "reason": ("Why", 1.0, "", "s"),
    "task": ("Task done", 1.0, "", "task"),
    "scene": ("Scene", 1.0, "", "s"),
    "periods": ("Periods commanded", 1.0, "", "d"),
    "period_s": ("Period", 1.0, "s", ".4g"),
    "duration_s": ("Duration run", 1.0, "s", ".3f"),
    "n_samples": ("Samples recorded", 1.0, "", "d"),
    "dt": ("Sample interval", 1000.0, "ms", ".3g"),
    "start_residual_m": ("Start pose reached within", 1000.0, "mm", ".2f"),
    "start_grip_distance_m": ("Hand to the task object at the start", 1000.0, "mm", ".1f"),
    "mean_position_error_m": ("Mean position error", 1000.0, "mm", ".2f"),
    "max_position_error_m": ("Max position error", 1000.0, "mm", ".2f"),
    "mean_orientation_error_deg": ("Mean orientation error", 1.0, "deg", ".2f"),
    "max_orientation_error_deg": ("Max orientation error", 1.0, "deg", ".2f"),
    "mean_grip_force_n": ("Mean grip force", 1.0, "N", ".1f"),
    "max_grip_force_n": ("Max grip force", 1.0, "N", ".1f"),
    "min_stiffness_eigenvalue": ("Smallest stiffness eigenvalue", 1.0, "N/m", ".4g"),
    "stiffness_source": ("Stiffness from", 1.0, "", "s"),
    "grip_held_at_start": ("Hand on the task object at the start", 1.0, "", "yesno"),
    "grip_held": ("Hand on the task object at the end", 1.0, "", "yesno"),
    "wheel_turns": ("Wheel turns done", 1.0, "turns", "+.2f"),
    "commanded_turns": ("Wheel turns commanded", 1.0, "turns", "+.2f"),
    "all_turns_completed": ("All commanded turns done", 1.0, "", "yesno"),
    "drill_depth_m": ("Drill depth", 1000.0, "mm", ".2f"),
    "strokes_done": ("Saw strokes done", 1.0, "strokes", ".1f"),
    "commanded_strokes": ("Saw strokes commanded", 1.0, "strokes", ".1f"),
    "stroke_amplitude_m": ("Saw stroke (last cycles)", 1000.0, "mm", ".1f"),
    "commanded_stroke_m": ("Saw stroke commanded", 1000.0, "mm", ".1f"),
    "period_measured_s": ("Sawing period measured", 1.0, "s", ".3f"),
    "steady_from_cycle": ("Steady strokes from cycle", 1.0, "", "d"),
    "max_partner_force_n": ("Max partner force", 1.0, "N", ".1f"),
    "all_stiffness_spd": ("Stiffness always positive definite", 1.0, "", "yesno"),
}

#: Status values in words.
STATUS_WORDS: dict[str, str] = {
    "completed": "completed: the commanded work was done",
    "task_not_done": "task not done",
    "stopped": "stopped before its end",
    "tracking_lost": "stopped: the arm lost its reference",
    "runaway": "stopped: the arm ran away",
    "nan": "stopped: the simulation broke down",
    "invalid_reference": "not run: the skill's motion is not finite",
    "running": "running",
}


def _value_text(key: str, value: Any, scale: float, unit: str, fmt: str) -> str | None:
    if value is None or value == "":
        return None
    if fmt == "status":
        return STATUS_WORDS.get(str(value), str(value))
    if fmt == "task":
        t = value if isinstance(value, dict) else {}
        try:
            done, cmd = float(t["done"]), float(t["commanded"])
            frac = float(t["fraction_done"])
        except (KeyError, TypeError, ValueError):
            return None
        num = "+.2f" if t.get("unit") == "turns" else ".1f"
        return f"{done:{num}} of {cmd:{num}} {t.get('unit', '')} ({frac * 100:.0f} %)"
    if fmt == "yesno":
        return "yes" if value else "no"
    if fmt == "d" and isinstance(value, int) and key == "steady_from_cycle" and value < 1:
        return None
    if fmt in ("s", "d") or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    text = format(value * scale, fmt)
    return f"{text} {unit}" if unit else text


def report_lines(report: dict[str, Any]) -> list[ReportLine]:
    """A replay report (a :class:`ReplayReport` as a dict) in words, in a fixed order; values
    that are unknown (null, not finite) are left out."""
    out = []
    for key, (label, scale, unit, fmt) in REPORT_LABELS.items():
        text = _value_text(key, report.get(key), scale, unit, fmt)
        if text is not None:
            out.append(ReportLine(key=key, label=label, text=text))
    return out


#: The lines of a short report (the 3D viewer's panel): what happened and how well.
SUMMARY_KEYS = (
    "status",
    "reason",
    "task",
    "mean_position_error_m",
    "max_position_error_m",
    "mean_orientation_error_deg",
    "stroke_amplitude_m",
    "duration_s",
)


def report_text(
    report: dict[str, Any], indent: str = "  ", keys: tuple[str, ...] | None = None
) -> list[str]:
    """The lines as ``label: text`` strings (the CLI's form, aligned; the viewer's, with
    ``keys=SUMMARY_KEYS`` and no indent)."""
    lines = [x for x in report_lines(report) if keys is None or x.key in keys]
    if not indent:
        return [f"{x.label}: {x.text}" for x in lines]
    return [f"{indent}{x.label + ':':<38} {x.text}" for x in lines]


class PoseTarget(BaseModel):
    """A pose: position (3,) m, world frame; orientation (4,) w, x, y, z."""

    position: list[float]
    orientation: list[float]


class Blocked(BaseModel):
    """Why the arm cannot follow the drag right now, for a person."""

    model_config = ConfigDict(extra="allow")

    kind: str = Field(description="joint_limit, grip or reach")
    message: str


class TeachFeedback(BaseModel):
    """The live feedback of a teaching session (merged into the snapshot while teaching)."""

    model_config = ConfigDict(extra="allow")

    hand_target: PoseTarget | None = None
    drag_target: PoseTarget | None = None
    hand_error_m: float | None = None
    following: bool | None = None
    blocked: list[Blocked] = Field(default_factory=list)
    guide: str | None = Field(default=None, description="what the drag does, in words")
    reach_box: str | None = None
    n_samples: int | None = None
    recorded_s: float | None = None
    cycles: int | None = None
    period_s: float | None = None
    period_note: str | None = None
    ready_to_fit: bool | None = None
    min_fit_cycles: int | None = None
    time_limit_s: float | None = None
    time_left_s: float | None = None
    asked_turns: float | None = Field(default=None, description="drill: turns the drag asks")
    asked_slide_m: float | None = Field(default=None, description="saw: slide the drag asks")


class SimSnapshot(TeachFeedback):
    """The simulation's latest state: mode, status, the robot, the scene, and while teaching
    the live feedback (:class:`TeachFeedback`); ``message`` and ``last`` after a session."""

    mode: str = Field(description="idle, teach, scripted or replay")
    status: str = ""
    scene: str | None = None
    time: float | None = Field(default=None, description="simulated time (s)")
    joint_positions: list[float] | None = None
    ee_position: list[float] | None = None
    ee_orientation: list[float] | None = Field(default=None, description="w, x, y, z")
    stiffness: list[list[float]] | None = Field(default=None, description="N/m, 3 x 3")
    scene_state: dict[str, float | None] | None = None
    scene_geometry: dict[str, Any] | None = Field(
        default=None, description="the scene's outline for viewers (SI units, world frame)"
    )
    grip_force: list[float] | None = None
    message: str | None = None
    last: dict[str, Any] | None = Field(default=None, description="the last saved demo")


class ReplayResult(BaseModel):
    """The answer of a replay: the report, and the stored executed run (when one was kept)."""

    report: ReplayReport
    demo: dict[str, Any] | None = Field(
        default=None, description="summary of the stored executed run; null: none was stored"
    )
    demo_id: str | None = None


__all__ = [
    "DONE_STATUSES",
    "REPORT_LABELS",
    "SUMMARY_KEYS",
    "Blocked",
    "PoseTarget",
    "ReplayReport",
    "ReplayResult",
    "ReportLine",
    "SimSnapshot",
    "TaskProgress",
    "TeachFeedback",
    "fraction_of",
    "report_lines",
    "report_text",
]
