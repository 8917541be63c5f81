"""An interactive teaching session: a person's drag, the task's guide, the arm, and live feedback.

:class:`InteractiveSession` owns one :class:`~app.sim.world.World`. The simulation thread calls
:meth:`~InteractiveSession.step` at 1 kHz; the dragged pose comes in through
:meth:`~InteractiveSession.drag` and becomes a hand target through the scene's
:class:`~app.sim.guide.Guide`. :meth:`~InteractiveSession.feedback` says what the person needs
to see: the hand target against the hand, whether the arm follows and, when it cannot, why
(a joint at its limit, the task object holding the hand, the target out of the arm's reach),
the cycles recognised so far with the period estimate (``rpdmp.period.estimate_phase`` on the
recorded positions, re-run every :data:`CYCLE_EVERY_S` s of simulated time), whether enough
cycles are recorded to fit, and the time left in the session.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from app.demo import Demonstration

from .guide import CrankGuide, Guide, SlideGuide, guide_for, reach_box_text
from .robot import JOINT_LOWER, JOINT_UPPER, Array
from .scenes import DrillScene, FreeScene, SawScene
from .tasks import SAW_HOME, TeachSession
from .teacher import TeachingArm, VirtualHand
from .world import DT, World

logger = logging.getLogger(__name__)

#: Longest interactive teaching session (s of simulated time); it then ends and is saved.
MAX_TEACH_SECONDS = 600.0
#: Cycles a demonstration should hold before fitting (the period and the cycle average need
#: a few).
MIN_FIT_CYCLES = 3
#: Fewest pose samples the studio's MCAP reader accepts (``app.mcap.MIN_POSE_SAMPLES``).
MIN_SAMPLES = 16
#: The period estimate is refreshed every this many seconds of simulated time ...
CYCLE_EVERY_S = 2.0
#: ... over at most this many samples (the recording thinned), so one refresh stays ~10 ms.
CYCLE_SAMPLES = 2000
#: The hand counts as following when it is this close to its target (m).
FOLLOW_TOLERANCE = 0.02
#: A joint this close to a limit (rad) is "at its limit".
LIMIT_MARGIN = 0.05
#: A grip force above this (N) means the task object holds the hand back.
GRIP_HOLD_FORCE = 30.0
#: Distance from the shoulder (m) beyond which the arm is at the edge of its reach.
SHOULDER = np.array([0.0, 0.0, 0.333])
EDGE_OF_REACH = 0.80
#: How long (s) the hand may lag before the lag is reported as a problem.
LAG_TIME = 0.3


def interactive_hand() -> VirtualHand:
    """The hand a mouse drives: stiffer than a scripted hand, damped relative to its target."""
    return VirtualHand(stiffness=2000.0, damping=80.0, rot_stiffness=25.0, rot_damping=1.5)


def start_pose(world: World) -> tuple[Array, Array]:
    """Where the hand starts in each scene: on the knob, on the saw's handle, in front."""
    scene = world.scene
    if isinstance(scene, DrillScene):
        return scene.grip_at(scene.start_angle), scene.hand_orientation(scene.start_angle)
    if isinstance(scene, SawScene):
        return scene.origin + SAW_HOME * scene.axis, scene.orientation
    if isinstance(scene, FreeScene):
        return scene.home.copy(), scene.orientation.copy()
    raise ValueError(f"scene: no start pose for {type(scene).__name__}")


class InteractiveSession:
    """A teaching session driven by dragged poses (see the module docstring)."""

    def __init__(self, scene: str, *, table: Any = None) -> None:
        world = World(scene)
        try:
            p0, q0 = start_pose(world)
            world.place(p0, q0)
            self.session = TeachSession(
                world, table=table, hand=interactive_hand(), arm=TeachingArm(joint_damping=0.5)
            )
        except Exception:
            world.close()
            raise
        self.world = world
        st = world.robot.read()
        self.guide: Guide = guide_for(world.scene, st.position, st.orientation)
        self.hand_target = (st.position.copy(), st.orientation.copy())
        self._lag_for = 0.0
        self.n_cycles = 0
        self.period: float | None = None
        self.period_note = "teach a few cycles: the period is estimated as they come"
        self._next_cycles = CYCLE_EVERY_S
        self.stopped_reason = ""
        from .online import OnlineTeaching  # the online learner and its hand-over

        self.online = OnlineTeaching(self)

    # ------------------------------------------------------------------ running
    @property
    def time(self) -> float:
        return self.world.time

    @property
    def time_left(self) -> float:
        return max(0.0, MAX_TEACH_SECONDS - self.world.time)

    @property
    def k(self) -> int:
        return self.session.k

    def drag(self, position: Array, orientation: Array) -> None:
        self.online.on_drag()  # dragging while the robot runs the skill takes it back
        self.guide.drag(position, orientation)

    def step(self) -> bool:
        """One 1 ms step; False when the session cannot go on (``stopped_reason`` says why)."""
        if self.online.driving:  # handed over: the robot runs the online skill
            if not self.online.step():
                self.stopped_reason = self.session.guard.reason
                return False
            return True
        p, q, v = self.guide.target(DT)
        self.hand_target = (p, q)
        if not self.session.step(p, q, v):
            self.stopped_reason = self.session.guard.reason
            return False
        self.online.observe()
        lagging = self.session.hand_error > FOLLOW_TOLERANCE
        self._lag_for = self._lag_for + DT if lagging else 0.0
        if self.world.time >= self._next_cycles:
            self._next_cycles = self.world.time + CYCLE_EVERY_S
            self.update_cycles()
        return True

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ feedback
    def update_cycles(self) -> None:
        """Re-estimate the period and the full cycles in the recording so far."""
        from rpdmp.period import PeriodError, estimate_phase

        rec = self.session.recorder
        n = rec.n
        if n < MIN_SAMPLES or n * rec.dt < 1.0:
            return
        idx = np.unique(np.linspace(0, n - 1, min(n, CYCLE_SAMPLES)).round().astype(int))
        t = idx * rec.dt
        try:
            est = estimate_phase(t, rec.positions[idx])
        except (PeriodError, ValueError, np.linalg.LinAlgError) as exc:
            self.n_cycles, self.period = 0, None
            self.period_note = f"no period yet: {exc}"
            return
        self.n_cycles, self.period = int(est.n_cycles), float(est.period)
        if self.n_cycles >= MIN_FIT_CYCLES:
            self.period_note = f"enough cycles to fit ({self.n_cycles} >= {MIN_FIT_CYCLES})"
        else:
            self.period_note = (
                f"{self.n_cycles} of the {MIN_FIT_CYCLES} cycles needed to fit recognised"
            )

    def blocks(self) -> list[dict[str, str]]:
        """Why the arm cannot follow right now (empty while it follows): ``kind`` (joint_limit,
        grip, reach) and a ``message`` for a person."""
        out: list[dict[str, str]] = []
        st = self.session.last_state
        if st is None:
            return out
        q = st.q[:7]
        low = q - JOINT_LOWER < LIMIT_MARGIN
        high = JOINT_UPPER - q < LIMIT_MARGIN
        for j in np.flatnonzero(low | high):
            side = "lower" if low[j] else "upper"
            out.append(
                {
                    "kind": "joint_limit",
                    "message": f"joint {j + 1} is at its {side} limit "
                    f"({math.degrees(q[j]):.0f} deg): move the target back",
                }
            )
        scene = self.world.scene
        grip = float(np.linalg.norm(scene.grip_force))
        if not isinstance(scene, FreeScene) and not scene.attached:
            out.append(
                {
                    "kind": "grip",
                    "message": "the hand let go of the task object (pulled more than "
                    f"{scene.grip.release_distance * 100:.0f} cm off it): start again",
                }
            )
        elif grip > GRIP_HOLD_FORCE:
            what = "the knob" if isinstance(scene, DrillScene) else "the saw's handle"
            out.append(
                {
                    "kind": "grip",
                    "message": f"{what} holds the hand back ({grip:.0f} N): "
                    + (
                        "drag around the wheel"
                        if isinstance(scene, DrillScene)
                        else "drag along the guide"
                    ),
                }
            )
        target = np.asarray(self.hand_target[0])
        reach = float(np.linalg.norm(target - SHOULDER))
        if reach > EDGE_OF_REACH:
            out.append(
                {
                    "kind": "reach",
                    "message": f"the target is {reach:.2f} m from the shoulder, at the edge "
                    f"of the arm's reach ({EDGE_OF_REACH:g} m)",
                }
            )
        elif self._lag_for >= LAG_TIME and not out:
            out.append(
                {
                    "kind": "reach",
                    "message": f"the hand stays {self.session.hand_error * 100:.1f} cm from "
                    "its target: the arm cannot get there",
                }
            )
        return out

    def feedback(self) -> dict[str, Any]:
        """What the person needs to see (JSON types); merged into the snapshot."""
        p, q = self.hand_target
        blocks = self.blocks()
        out: dict[str, Any] = {
            "hand_target": {
                "position": np.asarray(p).tolist(),
                "orientation": np.asarray(q).tolist(),
            },
            "drag_target": {
                "position": self.guide.drag_position.tolist(),
                "orientation": self.guide.drag_orientation.tolist(),
            },
            "hand_error_m": self.session.hand_error,
            "following": not blocks and self.session.hand_error <= FOLLOW_TOLERANCE,
            "blocked": blocks,
            "guide": self.guide.hint,
            "reach_box": reach_box_text(),
            "n_samples": self.session.recorder.n,
            "recorded_s": self.session.recorder.n * self.session.recorder.dt,
            "cycles": self.n_cycles,
            "period_s": self.period,
            "period_note": self.period_note,
            "ready_to_fit": self.n_cycles >= MIN_FIT_CYCLES,
            "min_fit_cycles": MIN_FIT_CYCLES,
            "time_limit_s": MAX_TEACH_SECONDS,
            "time_left_s": self.time_left,
        }
        out["online"] = self.online.feedback()
        if isinstance(self.guide, CrankGuide):
            out["asked_turns"] = self.guide.asked_turns
        elif isinstance(self.guide, SlideGuide):
            out["asked_slide_m"] = self.guide.slide
        return out

    # ------------------------------------------------------------------ saving
    def recording_problem(self) -> str | None:
        """Why the recording would not be readable as a demonstration, or None."""
        rec = self.session.recorder
        if rec.n < MIN_SAMPLES:
            return (
                f"the session recorded {rec.n} samples ({rec.n * rec.dt:.2f} s); at least "
                f"{MIN_SAMPLES} are needed: keep teaching a little longer"
            )
        for name, arr in (("position", rec.positions), ("orientation", rec.orientations)):
            bad = ~np.isfinite(arr).all(axis=1)
            if bad.any():
                return (
                    f"the recording's {name} holds NaN or infinite values from sample "
                    f"{int(np.argmax(bad))}"
                )
        return None

    def demonstration(self, name: str) -> Demonstration:
        demo = self.session.demonstration(name)
        demo.metadata["teacher"] = "interactive"
        demo.metadata.update(self.online.metadata())
        if self.period is not None:
            demo.metadata["live_period_s"] = f"{self.period:.6g}"
        return demo
