"""Task scenes: the drilling machine's rotary handle, the two-person saw and free space.

Each scene is a PyBullet body with one joint (a revolute wheel, a prismatic saw guide) that the
robot's hand holds through a stiff spring-damper between the end-effector point and the grip
point (a "hand grip": it transmits force, not torque, as a hand on a crank knob). The spring's
force acts on both bodies through ``applyExternalForce`` each step, so the robot's motor torques
stay exactly what the controller commanded (and clamped). The free scene has no object: the
hand moves in free space (wiping, stirring, any periodic motion that needs no task object).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from app.quaternions import xyzw_from_wxyz

from .metrics import MIN_DRILL_TURNS, MIN_SAW_STROKE, drill_progress, saw_progress, saw_report
from .robot import EE_LINK, Array, RobotState
from .rotations import quat_from_rotvec_single, quat_multiply_single

if TYPE_CHECKING:
    from .guide import Guide
    from .reference import Reference

SCENES: tuple[str, ...] = ("drill", "saw", "free")
#: Sample interval of executed replays (s), as ``app.sim.tasks.REPLAY_DT``.
REPLAY_SAMPLE_DT = 0.002


def check_scene(scene: object) -> str:
    """Return ``scene`` if it names a known scene, else raise ``ValueError`` saying which exist."""
    if not isinstance(scene, str) or scene not in SCENES:
        raise ValueError(f"scene: unknown scene {scene!r}; expected one of {list(SCENES)}")
    return scene


def quaternion_from_matrix(r: Array) -> Array:
    """Unit quaternion (w, x, y, z) of a proper rotation matrix (3, 3) (Shepperd's method)."""
    tr = float(np.trace(r))
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-300))
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    out = np.asarray(q)
    return out / np.linalg.norm(out)


@dataclass
class GripSpring:
    """Spring-damper between the end-effector point and the grip point of a scene (N/m, N s/m)."""

    stiffness: float = 4000.0
    damping: float = 40.0
    #: Force limit (N): a grip that is pulled harder than this slips instead of exploding.
    max_force: float = 200.0
    #: The hand lets go of the object when the grip is stretched farther than this (m).
    release_distance: float = 0.04

    def force(self, p_grip: Array, v_grip: Array, p_ee: Array, v_ee: Array) -> Array:
        """Force on the end-effector (N); the grip receives the opposite."""
        f = self.stiffness * (p_grip - p_ee) + self.damping * (v_grip - v_ee)
        n = float(np.linalg.norm(f))
        if n > self.max_force:
            f *= self.max_force / n
        return f


class ScriptedTeacher(Protocol):
    """A scripted person: the hand target every 1 ms step, and the cycles done so far."""

    @property
    def cycles(self) -> float: ...

    def target(self, dt: float) -> tuple[Array, Array]: ...


class Scene(ABC):
    """A task object coupled to the robot's hand. Built into an existing PyBullet client.

    Each scene also owns its task: where a hand starts (:meth:`start_pose`), what a drag
    means (:meth:`guide`), the scripted person who teaches it (:meth:`scripted_teacher`),
    what a replay did (:meth:`replay_figures`, :meth:`task_problem`) and the outline viewers
    draw (:meth:`describe`), so the teaching and replay loops need not know which scene runs.
    """

    name: str = ""
    #: the task's object in words, for reports ("the knob"); "" when there is none
    held_object: str = ""
    #: whether a run in this scene takes its stiffness from the state-to-action table
    uses_table: bool = False
    #: PyBullet body id of the task object (set by the subclass with :meth:`_joint_body`)
    uid: int
    #: Nullspace rest posture of the arm for this scene (7,)
    rest_posture: Array

    def __init__(self, pb: Any, client: int, robot_uid: int) -> None:
        self.pb = pb
        self.client = client
        self.robot_uid = robot_uid
        self.grip = GripSpring()
        self.grip_force = np.zeros(3)  # last force on the end-effector (N)
        self.attached = True
        self.released_at: Array | None = None  # where the hand let go, if it did

    @abstractmethod
    def grip_state(self) -> tuple[Array, Array]:
        """World position (3,) and velocity (3,) of the grip point."""

    def grasp(self, position: Array) -> bool:
        """Move the object under the hand at ``position`` and hold it if it is within reach."""
        self.align_to(position)
        p_g, _ = self.grip_state()
        self.attached = float(np.linalg.norm(p_g - position)) <= self.grip.release_distance
        self.released_at = None if self.attached else np.asarray(position, dtype=float).copy()
        return self.attached

    @abstractmethod
    def align_to(self, position: Array) -> None:
        """Move the object (at rest) so that its grip point is nearest to ``position``."""

    @abstractmethod
    def pre_step(self, dt: float) -> None:
        """Apply the scene's own loads (friction, drill load, partner) before a physics step."""

    @abstractmethod
    def metrics(self) -> dict[str, float]:
        """Scene-specific numbers for the run report and the snapshot."""

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """Static geometry (JSON types, SI units, world frame) for viewers: the outline."""

    # the task ------------------------------------------------------------
    @abstractmethod
    def start_pose(self) -> tuple[Array, Array]:
        """Where a hand starts in this scene: position (3,), orientation (4,) w, x, y, z."""

    def nominal_orientation(self) -> Array:
        """The hand's usual orientation in this scene (w, x, y, z)."""
        return self.start_pose()[1]

    @abstractmethod
    def guide(self, position: Array, orientation: Array) -> Guide:
        """What a person's drag means here (:mod:`app.sim.guide`), starting at the hand."""

    def scripted_teacher(self, rng: np.random.Generator) -> ScriptedTeacher | None:
        """A scripted person who teaches the task through the virtual hand; None when the
        robot does the scripted run itself (the saw, with the table)."""
        return None

    def taught_cycles(self, teacher: ScriptedTeacher) -> float:
        """Cycles of the task a scripted teacher has done so far."""
        return float(teacher.cycles)

    def advance(self, dt: float) -> None:
        """Advance the scene's own clock (the saw's partner) by one step."""
        return None

    def taught_stiffness(self, positions: Array, orientations: Array) -> Array | None:
        """The stiffness profile a taught recording gets from its poses, if the task has one."""
        return None

    def prepare_replay(self, ref: Reference, period: float) -> None:
        """Adapt the scene (and the reference's set point) before a replay of ``ref``."""
        return None

    def replay_sample(self) -> tuple[float, ...]:
        """The task's figures at one recorded replay sample (see :meth:`replay_figures`)."""
        return ()

    def replay_figures(
        self, ref: Reference, samples: Array, periods: int, dt: float, stiffness: Array
    ) -> dict[str, Any]:
        """The task's figures of a replay of ``periods`` periods of ``ref``, from the
        :meth:`replay_sample` rows ``samples`` (m, k); ``task`` and ``fraction_done`` among
        them when the scene has a task."""
        return {}

    def task_problem(self, report: dict[str, Any]) -> str:
        """Why a replay that ran to its end did not do the task ("" when it did): the hand
        never held the task object, lost it, or did less than the commanded work."""
        if not self.held_object:
            return ""
        task = report.get("task")
        done = ""
        if isinstance(task, dict):
            done = (
                f"; {task['done']:+.2f} of the {task['commanded']:+.2f} {task['unit']} "
                f"commanded done ({task['fraction_done'] * 100:.0f} %)"
            )
        if not report.get("grip_held_at_start", True):
            away = float(report.get("start_grip_distance_m", float("nan")))
            return (
                f"the hand was never on {self.held_object}: the skill starts {away * 100:.0f} cm "
                f"from it (a skill taught for another scene?)"
            )
        if not report.get("grip_held", True):
            return f"the hand lost {self.held_object} during the run (pulled off it){done}"
        problem = self._work_problem(report)
        if problem:
            return problem
        if isinstance(task, dict) and not task.get("completed", True):
            return str(task.get("note") or "the commanded work was not done")
        return ""

    def _work_problem(self, report: dict[str, Any]) -> str:
        """A skill that does not do this task at all ("" when it does)."""
        return ""

    def apply_grip(self, robot: RobotState) -> None:
        """Spring-couple the end-effector to the grip point for the next physics step."""
        if not self.attached:
            self.grip_force = np.zeros(3)
            return
        p_g, v_g = self.grip_state()
        d = p_g - robot.position
        if float(d @ d) > self.grip.release_distance**2:
            self.attached = False
            self.released_at = robot.position.copy()
            self.grip_force = np.zeros(3)
            return
        f = self.grip.force(p_g, v_g, robot.position, robot.linear_velocity)
        self.grip_force = f
        self.pb.applyExternalForce(
            self.robot_uid,
            EE_LINK,
            f.tolist(),
            robot.position.tolist(),
            self.pb.WORLD_FRAME,
            physicsClientId=self.client,
        )
        self._apply_grip_reaction(-f, p_g)

    def _apply_grip_reaction(self, force: Array, point: Array) -> None:
        # the grip point sits on the scene body's one moving link (see _joint_body)
        self.pb.applyExternalForce(
            self.uid,
            0,
            force.tolist(),
            point.tolist(),
            self.pb.WORLD_FRAME,
            physicsClientId=self.client,
        )

    def _joint_body(
        self, base_position: Array, base_wxyz: Array, joint_type: int, mass: float, shape: int
    ) -> int:
        """A fixed base with one moving link (inertia from ``shape``) on its local z axis."""
        pb, c = self.pb, self.client
        uid = int(
            pb.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=-1,
                basePosition=base_position.tolist(),
                baseOrientation=xyzw_from_wxyz(base_wxyz).tolist(),
                linkMasses=[mass],
                linkCollisionShapeIndices=[shape],
                linkVisualShapeIndices=[-1],
                linkPositions=[[0.0, 0.0, 0.0]],
                linkOrientations=[[0.0, 0.0, 0.0, 1.0]],
                linkInertialFramePositions=[[0.0, 0.0, 0.0]],
                linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]],
                linkParentIndices=[0],
                linkJointTypes=[joint_type],
                linkJointAxis=[[0.0, 0.0, 1.0]],
                physicsClientId=c,
            )
        )
        # Nothing in the scenes collides: contact is the grip spring alone.
        pb.setCollisionFilterGroupMask(uid, -1, 0, 0, physicsClientId=c)
        pb.setCollisionFilterGroupMask(uid, 0, 0, 0, physicsClientId=c)
        pb.changeDynamics(uid, 0, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        # Zero the default velocity motor; friction is applied explicitly by pre_step.
        pb.setJointMotorControl2(uid, 0, pb.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        return uid

    def _set_friction(self, uid: int, force: float) -> None:
        """Coulomb friction of the joint: a velocity motor held at zero with bounded effort."""
        self.pb.setJointMotorControl2(
            uid,
            0,
            self.pb.VELOCITY_CONTROL,
            targetVelocity=0.0,
            force=force,
            physicsClientId=self.client,
        )

    def _joint(self, uid: int) -> tuple[float, float]:
        s = self.pb.getJointState(uid, 0, physicsClientId=self.client)
        return float(s[0]), float(s[1])


# ---------------------------------------------------------------------- drilling
#: Drilling: stiffness range of the generated profile (N/m), docs/method.md#drilling.
DRILL_K_MAX = 3000.0
DRILL_K_MIN = 300.0
#: Sawing: where the robot's impedance pulls the saw (m along the task axis from its grip).
SAW_HOME = -0.06


@dataclass
class DrillParams:
    """The drilling machine's handwheel. Axis tilted 45 deg down toward the robot's front."""

    center: tuple[float, float, float] = (0.6, 0.0, 0.45)
    #: wheel axis (unit after normalisation); the wheel turns positively about it
    axis: tuple[float, float, float] = (math.sqrt(0.5), 0.0, -math.sqrt(0.5))
    radius: float = 0.10  # crank radius (m)
    handle_offset: float = 0.05  # the knob stands this far out of the wheel, toward the robot
    inertia: float = 0.02  # kg m^2 about the axis
    viscous: float = 0.05  # N m s/rad
    friction: float = 0.15  # N m, Coulomb friction of the spindle
    feed_per_turn: float = 0.002  # m of drill depth per turn
    load_per_m: float = 25.0  # N m of cutting load per m of depth
    max_load: float = 0.6  # N m


class DrillScene(Scene):
    """A handwheel with a crank knob on a revolute joint, friction and a depth-dependent load."""

    name = "drill"

    def __init__(
        self, pb: Any, client: int, robot_uid: int, params: DrillParams | None = None
    ) -> None:
        super().__init__(pb, client, robot_uid)
        self.params = p = DrillParams() if params is None else params
        self.center = np.asarray(p.center, dtype=float)
        a = np.asarray(p.axis, dtype=float)
        self.axis = a / np.linalg.norm(a)
        helper = np.array([0.0, 1.0, 0.0]) if abs(self.axis[1]) < 0.9 else np.eye(3)[0]
        e2 = np.cross(self.axis, helper)
        self.e2 = e2 / np.linalg.norm(e2)
        self.e1 = np.cross(self.e2, self.axis)  # (e1, e2, axis) is right-handed
        base_r = np.stack([self.e1, self.e2, self.axis], axis=1)
        # A disc whose inertia about its axis is ``p.inertia``: I = m r^2 / 2.
        mass = 2.0
        disc = pb.createCollisionShape(
            pb.GEOM_CYLINDER,
            radius=math.sqrt(2.0 * p.inertia / mass),
            height=0.02,
            physicsClientId=client,
        )
        self.uid = self._joint_body(
            self.center, quaternion_from_matrix(base_r), pb.JOINT_REVOLUTE, mass, disc
        )
        pb.changeDynamics(self.uid, 0, jointDamping=p.viscous, physicsClientId=client)
        # Hand orientation at angle theta = 0 of the knob's own frame: tool z along the wheel
        # axis (pointing into the wheel), tool x along the tangent.
        self.start_angle = -0.5 * math.pi
        self._tangent0 = (
            -math.sin(self.start_angle) * self.e1 + math.cos(self.start_angle) * self.e2
        )
        self._hand0 = quaternion_from_matrix(
            np.stack([self._tangent0, np.cross(self.axis, self._tangent0), self.axis], axis=1)
        )
        self.angle0 = 0.0  # joint angle when a run started
        self.rest_posture = np.array([0.0, -0.2, 0.0, -2.2, 0.0, 2.8, -0.785])

    # geometry ------------------------------------------------------------
    def grip_at(self, theta: float | Array) -> Array:
        """World position of the knob at wheel angle(s) ``theta`` (rad), ``[..., 3]``."""
        th = np.asarray(theta, dtype=float)[..., None]
        return (
            self.center
            - self.params.handle_offset * self.axis
            + self.params.radius * (np.cos(th) * self.e1 + np.sin(th) * self.e2)
        )

    def hand_orientation(self, theta: float, wobble: float = 0.0, tilt: float = 0.0) -> Array:
        """Hand orientation (w, x, y, z), tool z into the wheel, wobbling about the axis.

        ``theta`` is accepted for symmetry with :meth:`grip_at`: the knob turns freely in the
        hand, so the hand need not turn with the wheel.
        """
        dq = quat_from_rotvec_single(wobble * self.axis + tilt * self._tangent0)
        return quat_multiply_single(dq, self._hand0)

    def wheel_angle(self) -> float:
        """Wheel angle (rad) about its axis, with the knob at ``grip_at(angle)``."""
        return self._joint(self.uid)[0]

    def turns(self) -> float:
        return (self.wheel_angle() - self.angle0) / (2.0 * math.pi)

    def depth(self) -> float:
        return max(self.turns(), 0.0) * self.params.feed_per_turn

    def load_torque(self) -> float:
        p = self.params
        return p.friction + min(p.load_per_m * self.depth(), p.max_load)

    # Scene ---------------------------------------------------------------
    def grip_state(self) -> tuple[Array, Array]:
        th, om = self._joint(self.uid)
        r = self.params.radius
        p = self.grip_at(th)
        v = om * r * (-math.sin(th) * self.e1 + math.cos(th) * self.e2)
        return p, v

    def align_to(self, position: Array) -> None:
        rel = np.asarray(position, dtype=float) - self.center
        th = math.atan2(float(rel @ self.e2), float(rel @ self.e1))
        self.pb.resetJointState(self.uid, 0, th, 0.0, physicsClientId=self.client)
        self.angle0 = th

    def pre_step(self, dt: float) -> None:
        self._set_friction(self.uid, self.load_torque())

    def describe(self) -> dict[str, Any]:
        p = self.params
        return {
            "type": "drill",
            "center": self.center.tolist(),
            "axis": self.axis.tolist(),
            "radius": p.radius,
            "handle_offset": p.handle_offset,
            "start_angle": self.start_angle,
            "e1": self.e1.tolist(),
            "e2": self.e2.tolist(),
        }

    # the task ------------------------------------------------------------
    held_object = "the knob"

    def start_pose(self) -> tuple[Array, Array]:
        return self.grip_at(self.start_angle), self.hand_orientation(self.start_angle)

    def guide(self, position: Array, orientation: Array) -> Guide:
        from .guide import CrankGuide

        return CrankGuide(self, position, orientation)

    def scripted_teacher(self, rng: np.random.Generator) -> ScriptedTeacher:
        from .teacher import ScriptedDrillTeacher

        return ScriptedDrillTeacher(self, rng=rng, period=float(rng.uniform(2.3, 2.7)))

    def taught_cycles(self, teacher: ScriptedTeacher) -> float:
        return self.turns()  # the wheel's own turns, not the hand's

    def taught_stiffness(self, positions: Array, orientations: Array) -> Array | None:
        from rpdmp.impedance import drilling_stiffness_profile

        if len(positions) < 2:
            return None
        return np.asarray(
            drilling_stiffness_profile(
                positions,
                orientations,
                k_max=DRILL_K_MAX,
                k_min=DRILL_K_MIN,
                center=self.hub,
                axis=self.axis,
            )
        )

    @property
    def hub(self) -> Array:
        """The centre of the knob's circle (the wheel's centre moved out by the handle)."""
        return self.center - self.params.handle_offset * self.axis

    def replay_figures(
        self, ref: Reference, samples: Array, periods: int, dt: float, stiffness: Array
    ) -> dict[str, Any]:
        """The wheel's turns, signed about its axis: done by the run, and commanded by the
        whole reference (a run stopped half way commanded all of them)."""
        from rpdmp.impedance import wheel_angle

        commanded = float(wheel_angle(ref.position, center=self.hub, axis=self.axis)[-1])
        turns_cmd = commanded / (2.0 * math.pi)
        done = self.turns()
        progress = drill_progress(done, turns_cmd, held=self.attached and len(samples) > 0)
        return {
            "wheel_turns": done,
            "commanded_turns": turns_cmd,
            "all_turns_completed": progress.completed,
            "drill_depth_m": self.depth(),
            "task": progress.model_dump(),
            "fraction_done": progress.fraction_done,
        }

    def _work_problem(self, report: dict[str, Any]) -> str:
        turns = float(report.get("commanded_turns", 0.0))
        if abs(turns) < MIN_DRILL_TURNS:
            return (
                f"the skill does not turn the handwheel: it commands {turns:.2f} turns in "
                f"{report.get('periods')} periods (a drilling skill turns about one per period)"
            )
        return ""

    def metrics(self) -> dict[str, float]:
        return {
            "wheel_angle": self.wheel_angle(),
            "wheel_turns": self.turns(),
            "drill_depth": self.depth(),
            "load_torque": self.load_torque(),
        }


# ---------------------------------------------------------------------- sawing
@dataclass
class SawParams:
    """The two-person saw on a prismatic guide along the task axis (45 deg about z)."""

    grip: tuple[float, float, float] = (0.45, 0.0, 0.30)  # robot's handle at s = 0
    axis_angle: float = math.pi / 4.0  # task axis about z (rad)
    length: float = 0.8  # robot handle to partner handle (m)
    mass: float = 1.0  # kg
    viscous: float = 8.0  # N s/m, cutting drag
    friction: float = 3.0  # N, Coulomb friction in the cut
    travel: float = 0.4  # guide limit either way (m)
    #: middle of the stroke (m along the axis from the robot's grip): the table's zone boundary
    stroke_center: float = 0.0


@dataclass
class Partner:
    """The human at the far end: pulls during its half of the cycle, compliant in the other.

    ``phase`` in [0, 1) advances at ``rate`` (Hz); the partner pulls while ``phase < duty``
    with ``pull_force`` (N, toward itself) and otherwise only adds light damping.
    """

    rate: float = 0.5
    pull_force: float = 20.0
    duty: float = 0.5
    damping: float = 2.0
    phase: float = 0.0

    def advance(self, dt: float, rate_scale: float = 1.0) -> None:
        self.phase = (self.phase + dt * self.rate * rate_scale) % 1.0

    @property
    def pulling(self) -> bool:
        return self.phase < self.duty

    def force(self, velocity: float, scale: float = 1.0) -> float:
        """Force along the task axis (N, positive toward the partner)."""
        if self.pulling:
            return self.pull_force * scale
        return -self.damping * velocity


class SawScene(Scene):
    """A saw on a prismatic guide held by the robot at one end and the partner at the other."""

    name = "saw"

    def __init__(
        self,
        pb: Any,
        client: int,
        robot_uid: int,
        params: SawParams | None = None,
        partner: Partner | None = None,
    ) -> None:
        super().__init__(pb, client, robot_uid)
        self.params = p = SawParams() if params is None else params
        self.partner = Partner() if partner is None else partner
        self.origin = np.asarray(p.grip, dtype=float)
        c, s = math.cos(p.axis_angle), math.sin(p.axis_angle)
        self.axis = np.array([c, s, 0.0])
        side = np.array([-s, c, 0.0])
        base_r = np.stack([side, np.array([0.0, 0.0, 1.0]), self.axis], axis=1)
        base_r[:, 1] = np.cross(self.axis, side)
        blade = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.02, 0.005, 0.5 * p.length], physicsClientId=client
        )
        self.uid = self._joint_body(
            self.origin, quaternion_from_matrix(base_r), pb.JOINT_PRISMATIC, p.mass, blade
        )
        pb.changeDynamics(
            self.uid,
            0,
            jointDamping=p.viscous,
            jointLowerLimit=-p.travel,
            jointUpperLimit=p.travel,
            physicsClientId=client,
        )
        self.partner_force = 0.0
        self.partner_scale = 1.0
        #: hand orientation: tool z down, tool x along the saw
        self.orientation = quaternion_from_matrix(
            np.stack([self.axis, np.cross([0.0, 0.0, -1.0], self.axis), [0.0, 0.0, -1.0]], 1)
        )
        self.rest_posture = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])

    def slide(self) -> tuple[float, float]:
        """Saw position (m, along the axis from the robot's nominal grip) and velocity (m/s)."""
        return self._joint(self.uid)

    def grip_state(self) -> tuple[Array, Array]:
        s, v = self.slide()
        return self.origin + s * self.axis, v * self.axis

    def align_to(self, position: Array) -> None:
        s = float((np.asarray(position, dtype=float) - self.origin) @ self.axis)
        s = float(np.clip(s, -self.params.travel, self.params.travel))
        self.pb.resetJointState(self.uid, 0, s, 0.0, physicsClientId=self.client)

    def pre_step(self, dt: float) -> None:
        self._set_friction(self.uid, self.params.friction)
        s, v = self.slide()
        f = self.partner.force(v, self.partner_scale)
        self.partner_force = f
        p_far = self.origin + (s + self.params.length) * self.axis
        self.pb.applyExternalForce(
            self.uid,
            0,
            (f * self.axis).tolist(),
            p_far.tolist(),
            self.pb.WORLD_FRAME,
            physicsClientId=self.client,
        )

    def describe(self) -> dict[str, Any]:
        p = self.params
        return {
            "type": "saw",
            "origin": self.origin.tolist(),
            "axis": self.axis.tolist(),
            "length": p.length,
            "travel": p.travel,
            "stroke_center": p.stroke_center,
        }

    # the task ------------------------------------------------------------
    held_object = "the saw's handle"
    uses_table = True

    @property
    def home(self) -> Array:
        """Where the robot's impedance pulls the saw (its end of the stroke)."""
        return self.origin + SAW_HOME * self.axis

    def start_pose(self) -> tuple[Array, Array]:
        return self.home, self.orientation.copy()

    def guide(self, position: Array, orientation: Array) -> Guide:
        from .guide import SlideGuide

        return SlideGuide(self, position, orientation)

    def advance(self, dt: float) -> None:
        self.partner.advance(dt)  # the partner saws along on its own clock

    def prepare_replay(self, ref: Reference, period: float) -> None:
        """Partner at the skill's rate, starting its pull when the reference leaves the
        robot's end (a person sawing with the robot pulls as soon as the saw starts toward
        them; in the taught run that is where the saw is nearest the robot).

        The state-to-action scheme moves the saw by modulating stiffness against an
        equilibrium at the robot's end of the stroke (as in the taught run), not by moving
        the set point: along the task axis the equilibrium stays there; the skill's
        positions set the other two axes.
        """
        s = (ref.position - self.origin) @ self.axis
        n_period = max(2, min(len(s), round(period / REPLAY_SAMPLE_DT)))
        i_min = int(np.argmin(s[:n_period]))
        self.partner.rate = 1.0 / period
        self.partner.phase = (-(i_min * REPLAY_SAMPLE_DT) / period) % 1.0
        u = self.axis
        ref.setpoint = ref.position - np.outer((ref.position - self.home) @ u, u)
        ref.setpoint_velocity = ref.velocity - np.outer(ref.velocity @ u, u)

    def replay_sample(self) -> tuple[float, ...]:
        return self.slide()[0], self.partner_force

    def replay_figures(
        self, ref: Reference, samples: Array, periods: int, dt: float, stiffness: Array
    ) -> dict[str, Any]:
        """Strokes, period, forces, all-SPD flag, and the strokes done against those
        commanded (:func:`app.sim.metrics.saw_progress`)."""
        if not len(samples):
            return {}
        out = saw_report(samples[:, 0], samples[:, 1], dt, stiffness)
        s_ref = (ref.position - self.origin) @ self.axis
        progress, figures = saw_progress(samples[:, 0], s_ref, periods, held=self.attached)
        out.update(figures, task=progress.model_dump(), fraction_done=progress.fraction_done)
        return out

    def _work_problem(self, report: dict[str, Any]) -> str:
        stroke = float(report.get("stroke_amplitude_m", 0.0))
        if not stroke >= MIN_SAW_STROKE:
            return (
                f"the saw hardly moved: {stroke * 1000:.0f} mm per stroke (at least "
                f"{MIN_SAW_STROKE * 1000:.0f} mm is a sawing stroke)"
            )
        return ""

    def metrics(self) -> dict[str, float]:
        s, v = self.slide()
        return {
            "saw_position": s,
            "saw_velocity": v,
            "partner_force": self.partner_force,
            "partner_phase": self.partner.phase,
        }


# ---------------------------------------------------------------------- free space
@dataclass
class FreeParams:
    """Where the hand starts in free space: in front of the robot, tool z down."""

    home: tuple[float, float, float] = (0.5, 0.0, 0.4)


class FreeScene(Scene):
    """No task object: nothing is held, nothing loads the hand."""

    name = "free"

    def __init__(
        self, pb: Any, client: int, robot_uid: int, params: FreeParams | None = None
    ) -> None:
        super().__init__(pb, client, robot_uid)
        self.params = FreeParams() if params is None else params
        self.uid = -1
        self.attached = False
        self.home = np.asarray(self.params.home, dtype=float)
        #: tool z down, tool x forward
        self.orientation = np.array([0.0, 1.0, 0.0, 0.0])
        self.rest_posture = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])

    def grip_state(self) -> tuple[Array, Array]:
        return self.home.copy(), np.zeros(3)

    def grasp(self, position: Array) -> bool:
        self.attached = False
        return False

    def align_to(self, position: Array) -> None:
        return None

    def pre_step(self, dt: float) -> None:
        return None

    def apply_grip(self, robot: RobotState) -> None:
        self.grip_force = np.zeros(3)

    def describe(self) -> dict[str, Any]:
        return {"type": "free", "home": self.home.tolist()}

    def start_pose(self) -> tuple[Array, Array]:
        return self.home.copy(), self.orientation.copy()

    def guide(self, position: Array, orientation: Array) -> Guide:
        from .guide import FreeGuide

        return FreeGuide(position, orientation)

    def scripted_teacher(self, rng: np.random.Generator) -> ScriptedTeacher:
        from .teacher import ScriptedWipeTeacher

        return ScriptedWipeTeacher(
            self.home, self.orientation, rng=rng, period=float(rng.uniform(1.8, 2.2))
        )

    def metrics(self) -> dict[str, float]:
        return {}


def build_scene(name: str, pb: Any, client: int, robot_uid: int) -> Scene:
    """The scene called ``name`` ("drill", "saw" or "free") in a PyBullet client."""
    check_scene(name)
    if name == "drill":
        return DrillScene(pb, client, robot_uid)
    if name == "saw":
        return SawScene(pb, client, robot_uid)
    return FreeScene(pb, client, robot_uid)
