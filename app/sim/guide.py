"""What a person's drag means in each scene: from a dragged pose to the virtual hand's target.

A mouse drags a gizmo anywhere on screen; the task object constrains where a hand can go. The
hand target is therefore not the dragged pose itself but what the task makes of it:

- free space (:class:`FreeGuide`): the hand follows the dragged pose (position and orientation);
- the drill (:class:`CrankGuide`): the drag's angle about the wheel axis drives the crank. The
  angle is unwrapped over the session (dragging three circles around the wheel asks for three
  turns), and the hand target is the knob at that angle, never more than ``max_lead`` ahead of
  the wheel (a fast drag pulls the knob along its circle with a bounded force instead of
  yanking the hand off it);
- the saw (:class:`SlideGuide`): the drag's position along the guide moves the saw, within
  its travel; the two other axes stay on the guide.

The orientation can be taught in every scene (the rotation rings of the gizmo); on the drill and
the saw it is kept within ``max_tilt`` of the scene's grip orientation, where the hand can
still hold the knob or the handle.

Each guide is stepped by the simulation thread at 1 kHz (:meth:`Guide.target`) and smooths the
mouse's jumps (targets arrive at 20-60 Hz) with a first-order filter of time constant
``smoothing`` s, whose velocity feeds the hand's damping (the hand does not brake against a
target it should follow).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from .robot import Array
from .rotations import orientation_error_single, quat_from_rotvec_single, quat_multiply_single
from .scenes import DrillScene, SawScene, Scene

#: The box (m, world frame, robot base at the origin) a hand target must lie in. It holds the
#: Panda's whole reach (0.855 m from the shoulder at z = 0.333 m) above the floor.
REACH_BOX_MIN = (-0.9, -0.9, 0.0)
REACH_BOX_MAX = (0.9, 0.9, 1.2)
#: Time constant of the target filter (s).
SMOOTHING_S = 0.01
#: Largest lead of the crank target ahead of the wheel (rad).
MAX_CRANK_LEAD = 0.6
#: Largest tilt of the taught orientation from the grip orientation on the drill and saw (rad).
MAX_TILT = 0.6
#: A drag this close to the wheel's axis (m) gives no angle: the crank target holds.
CRANK_DEAD_RADIUS = 0.01


def reach_box_text() -> str:
    lo, hi = REACH_BOX_MIN, REACH_BOX_MAX
    return ", ".join(f"{a} {lo[i]:g} to {hi[i]:g}" for i, a in enumerate("xyz")) + " m"


def check_reach(position: Array, name: str = "position") -> Array:
    """``position`` if it lies in the reach box, else ``ValueError`` naming the box."""
    p = np.asarray(position, dtype=float)
    if np.any(p < REACH_BOX_MIN) or np.any(p > REACH_BOX_MAX):
        shown = ", ".join(f"{v:.4g}" for v in p)
        raise ValueError(
            f"{name}: [{shown}] is outside the reach box ({reach_box_text()}, robot base at "
            "the origin)"
        )
    return p


def _limit_tilt(q: Array, nominal: Array, max_tilt: float) -> Array:
    """``q`` rotated back toward ``nominal`` so that it is at most ``max_tilt`` rad from it."""
    e = orientation_error_single(q, nominal)  # rotation vector taking nominal to q
    angle = math.sqrt(float(e @ e))
    if angle <= max_tilt:
        return np.asarray(q, dtype=float)
    return quat_multiply_single(quat_from_rotvec_single(e * (max_tilt / angle)), nominal)


class Guide(ABC):
    """Turns dragged poses into hand targets for one scene (see the module docstring)."""

    #: what the drag does, in words, for the panels
    hint: str = ""

    def __init__(self, position: Array, orientation: Array, smoothing: float = SMOOTHING_S):
        self.smoothing = float(smoothing)
        self.drag_position = np.asarray(position, dtype=float).copy()
        self.drag_orientation = np.asarray(orientation, dtype=float).copy()
        self.position = self.drag_position.copy()  # the filtered hand target
        self.velocity = np.zeros(3)
        self.orientation = self.drag_orientation.copy()

    def drag(self, position: Array, orientation: Array) -> None:
        """A new dragged pose (any thread may have produced it; the sim thread calls this)."""
        self.drag_position = np.asarray(position, dtype=float).copy()
        self.drag_orientation = np.asarray(orientation, dtype=float).copy()

    @abstractmethod
    def goal(self) -> tuple[Array, Array]:
        """The unfiltered hand target (position, orientation) the task makes of the drag."""

    def target(self, dt: float) -> tuple[Array, Array, Array]:
        """Hand target position, orientation and velocity after one step of ``dt`` s."""
        goal_p, goal_q = self.goal()
        a = dt / (self.smoothing + dt) if self.smoothing > 0 else 1.0
        step = a * (goal_p - self.position)
        self.velocity = step / dt
        self.position = self.position + step
        if float(goal_q @ self.orientation) < 0.0:
            goal_q = -goal_q
        d = goal_q - self.orientation
        if float(d @ d) > 1e-16:  # the orientation rests most of the time: skip the maths
            q = self.orientation + a * d
            self.orientation = q / math.sqrt(float(q @ q))
        return self.position, self.orientation, self.velocity


class FreeGuide(Guide):
    hint = "the hand follows the gizmo; turn its rings to teach the orientation"

    def goal(self) -> tuple[Array, Array]:
        return self.drag_position, self.drag_orientation


class CrankGuide(Guide):
    """The drag's angle about the drill's wheel axis drives the crank (see the module)."""

    hint = (
        "drag around the wheel: the angle of the gizmo about the wheel axis turns the crank; "
        "the hand stays on the knob"
    )

    def __init__(
        self,
        scene: DrillScene,
        position: Array,
        orientation: Array,
        *,
        max_lead: float = MAX_CRANK_LEAD,
        max_tilt: float = MAX_TILT,
        smoothing: float = SMOOTHING_S,
    ) -> None:
        super().__init__(position, orientation, smoothing)
        self.scene = scene
        self.max_lead = float(max_lead)
        self.max_tilt = float(max_tilt)
        self.hub = scene.center - scene.params.handle_offset * scene.axis
        self.nominal = scene.hand_orientation(scene.start_angle)
        self.angle = scene.wheel_angle()  # unwrapped angle asked for by the drag (rad)
        self._last = self._drag_angle(self.drag_position)
        self._goal_q = _limit_tilt(self.drag_orientation, self.nominal, self.max_tilt)
        self._tilted_from = self.drag_orientation.copy()  # the drag orientation of _goal_q
        # the knob's circle, for :meth:`goal` at 1 kHz (scene.grip_at in scalar arithmetic)
        self._knob = (self.hub, scene.params.radius * scene.e1, scene.params.radius * scene.e2)

    def _drag_angle(self, position: Array) -> float | None:
        rel = np.asarray(position, dtype=float) - self.hub
        x, y = float(rel @ self.scene.e1), float(rel @ self.scene.e2)
        if math.hypot(x, y) < CRANK_DEAD_RADIUS:
            return None
        return math.atan2(y, x)

    def drag(self, position: Array, orientation: Array) -> None:
        super().drag(position, orientation)
        if not np.array_equal(self.drag_orientation, self._tilted_from):
            self._goal_q = _limit_tilt(self.drag_orientation, self.nominal, self.max_tilt)
            self._tilted_from = self.drag_orientation.copy()
        a = self._drag_angle(self.drag_position)
        if a is None:
            return
        if self._last is not None:
            self.angle += (a - self._last + math.pi) % (2.0 * math.pi) - math.pi
        else:
            self.angle = self.scene.wheel_angle() + (
                (a - self.scene.wheel_angle() + math.pi) % (2.0 * math.pi) - math.pi
            )
        self._last = a

    @property
    def asked_turns(self) -> float:
        """Turns the drag asked for since the session started."""
        return (self.angle - self.scene.angle0) / (2.0 * math.pi)

    def goal(self) -> tuple[Array, Array]:
        wheel = self.scene.wheel_angle()
        lead = min(max(self.angle - wheel, -self.max_lead), self.max_lead)
        hub, u, v = self._knob
        return hub + math.cos(wheel + lead) * u + math.sin(wheel + lead) * v, self._goal_q


class SlideGuide(Guide):
    """The drag's position along the saw's guide moves the saw (within its travel)."""

    hint = "drag along the saw's guide: the saw follows the gizmo along it"

    def __init__(
        self,
        scene: SawScene,
        position: Array,
        orientation: Array,
        *,
        max_tilt: float = MAX_TILT,
        smoothing: float = SMOOTHING_S,
    ) -> None:
        super().__init__(position, orientation, smoothing)
        self.scene = scene
        self.max_tilt = float(max_tilt)
        self._goal_q = _limit_tilt(self.drag_orientation, scene.orientation, self.max_tilt)

    def drag(self, position: Array, orientation: Array) -> None:
        super().drag(position, orientation)
        self._goal_q = _limit_tilt(self.drag_orientation, self.scene.orientation, self.max_tilt)

    @property
    def slide(self) -> float:
        """The saw position (m along the guide from the robot's grip) the drag asks for."""
        s = float((self.drag_position - self.scene.origin) @ self.scene.axis)
        travel = self.scene.params.travel
        return float(np.clip(s, -travel, travel))

    def goal(self) -> tuple[Array, Array]:
        return self.scene.origin + self.slide * self.scene.axis, self._goal_q


def guide_for(scene: Scene, position: Array, orientation: Array) -> Guide:
    """The guide of ``scene``, starting at the hand's pose (the scene chooses it)."""
    return scene.guide(position, orientation)
