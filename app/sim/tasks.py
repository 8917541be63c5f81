"""The drilling and sawing tasks: scripted teaching and replay of a skill under impedance control.

Both entry points build their own :class:`~app.sim.world.World` (PyBullet DIRECT, 1 kHz) and
free it on return; the :class:`~app.sim.service.SimService` calls them from its simulation
thread, tests and the CLI call them directly (headless, unpaced).

- :func:`teach_scripted`: drill: a scripted person turns the handwheel through the virtual hand
  (pose recorded at 250 Hz, the stiffness profile generated from it by
  :func:`rpdmp.impedance.drilling_stiffness_profile`); saw: the robot saws with the simulated
  partner, its stiffness set online by the state-to-action table
  (:class:`rpdmp.collaboration.CollaborationTable`) and recorded.
- :func:`replay_skill`: the skill's rollout is the reference of the Cartesian impedance
  controller (K_p from its stiffness channel, else constant); the executed motion is recorded
  at the rollout's dt from the skill's phase 0, so sample ``i`` compares with
  ``skill.rollout(n, dt=REPLAY_DT)[i]``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from app.demo import Demonstration

from .controller import CartesianImpedanceController, Command, ImpedanceGains
from .metrics import (
    MIN_DRILL_TURNS,
    MIN_SAW_STROKE,
    drill_progress,
    saw_progress,
    saw_report,
    swing_travel,
)
from .recorder import Recorder
from .reference import Reference, skill_reference
from .reports import ReplayReport
from .robot import Array
from .rotations import (
    orientation_error,
    quat_from_rotvec_single,
    quat_multiply_single,
)
from .scenes import DRILL_K_MAX, DRILL_K_MIN, SAW_HOME, SawScene, ScriptedTeacher, check_scene
from .teacher import SmoothNoise, TeachingArm, VirtualHand
from .world import DT, RunGuard, World

logger = logging.getLogger(__name__)

#: Sample interval of taught demonstrations (s): 250 Hz.
TEACH_DT = 0.004
#: Sample interval of executed replays (s): 500 Hz, the default dt of ``Skill.rollout``.
REPLAY_DT = 0.002
#: Most periods a single run may ask for.
MAX_PERIODS = 50
#: Longest replay (s of simulated time).
MAX_REPLAY_SECONDS = 600.0
#: Default number of periods of a replay when none is given.
DEFAULT_REPLAY_PERIODS = 3
#: Sawing: wrist pitch (rad) per 0.1 m of stroke while sawing with the table.
SAW_WRIST_PITCH = 0.08


@dataclass
class RunHooks:
    """How a caller (the service thread) watches and interrupts a run.

    ``should_stop`` is polled every few steps; ``publish`` receives a state snapshot about
    every ``publish_every`` steps; ``paced`` sleeps so simulated time keeps to wall time.
    """

    should_stop: Callable[[], bool] | None = None
    publish: Callable[[dict[str, Any]], None] | None = None
    publish_every: int = 20
    paced: bool = False
    _t0: float = field(default=0.0, repr=False)

    def start(self) -> None:
        self._t0 = time.perf_counter()

    def tick(self, k: int, sim_time: float, snapshot: Callable[[], dict[str, Any]]) -> bool:
        """Call every step ``k``; False when the caller asked to stop."""
        if k % 10 == 0:
            if self.should_stop is not None and self.should_stop():
                return False
            if self.paced:
                ahead = sim_time - (time.perf_counter() - self._t0)
                if ahead > 0.002:
                    time.sleep(ahead)
        if self.publish is not None and k % self.publish_every == 0:
            self.publish(snapshot())
        return True


def check_periods(periods: object, name: str = "periods") -> int:
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer number of periods, got {periods!r}")
    if not 1 <= int(periods) <= MAX_PERIODS:
        raise ValueError(f"{name}: expected 1 to {MAX_PERIODS} periods, got {periods!r}")
    return int(periods)


def check_partner_rate(rate: object) -> float:
    """The sawing partner's rate in Hz (0.1 to 2), else ``ValueError``."""
    try:
        r = float(rate)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"partner_rate: expected a number of Hz, got {rate!r}") from exc
    if not (math.isfinite(r) and 0.1 <= r <= 2.0):
        raise ValueError(f"partner_rate: expected 0.1 to 2 Hz, got {rate!r}")
    return r


def snapshot_of(world: World, stiffness: Array | None, status: str, mode: str) -> dict[str, Any]:
    """A JSON-ready snapshot of the world for viewers."""
    st = world.robot.read()
    return {
        "mode": mode,
        "scene": world.scene.name,
        "status": status,
        "time": world.time,
        "joint_positions": st.q.tolist(),
        "ee_position": st.position.tolist(),
        "ee_orientation": st.orientation.tolist(),
        "stiffness": None if stiffness is None else np.asarray(stiffness).tolist(),
        "scene_state": world.scene.metrics(),
        "scene_geometry": world.scene.describe(),
        "grip_force": world.scene.grip_force.tolist(),
    }


# ---------------------------------------------------------------------- the table
def load_table(table: Any = None) -> Any:
    """A :class:`rpdmp.collaboration.CollaborationTable` from a table, a dict or None (default)."""
    from rpdmp.collaboration import CollaborationTable

    if table is None:
        return CollaborationTable.default()
    if isinstance(table, CollaborationTable):
        return table
    if isinstance(table, dict):
        return CollaborationTable.from_dict(table)
    raise ValueError(
        f"table: expected a CollaborationTable or its dict, got {type(table).__name__}"
    )


# ---------------------------------------------------------------------- teaching
class TeachSession:
    """Kinesthetic teaching in a world: a virtual hand pulls the compliant arm; records the run.

    Use :meth:`step` once per physics step with the current hand target, then
    :meth:`demonstration`. On the saw, the state-to-action table gives the stiffness that
    is recorded with the pose (the partner saws along on its clock).
    """

    def __init__(
        self,
        world: World,
        *,
        table: Any = None,
        record_dt: float = TEACH_DT,
        hand: VirtualHand | None = None,
        arm: TeachingArm | None = None,
    ) -> None:
        self.world = world
        self.hand = VirtualHand() if hand is None else hand
        self.arm = TeachingArm() if arm is None else arm
        self.every = max(1, round(record_dt / DT))
        scene = world.scene
        self.table_ctl = load_table(table).controller() if scene.uses_table else None
        self.recorder = Recorder(self.every * DT, stiffness=scene.uses_table)
        self.guard = RunGuard(lost_error=math.inf)  # a hand may be anywhere while teaching
        self.k = 0
        self.stiffness: Array | None = None
        self.hand_error = 0.0
        self.last_state: Any = None

    def step(self, position: Array, orientation: Array, velocity: Array | None = None) -> bool:
        """One physics step with the hand pulling toward ``position``, ``orientation`` (moving
        at ``velocity``, m/s, when known); False when the run guard stopped the run."""
        w = self.world
        st = w.robot.read()
        jac = w.robot.jacobian(st.q)
        bias = w.robot.bias_torques(st.q, st.qd)
        motor = self.arm.torques(
            st, jac, bias, w.scene.rest_posture, w.robot.finger_torques(st.q, st.qd)
        )
        self.last_state = st
        hand = jac.T @ self.hand.wrench(st, position, orientation, velocity)
        tau = motor.copy()
        tau[:7] += hand  # the person's hand: an external wrench, not bounded by the motors
        self.hand_error = float(np.linalg.norm(position - st.position))
        if not self.guard.check(st, tau, 0.0, DT):
            return False
        if self.table_ctl is not None:
            self.stiffness = table_stiffness(self.table_ctl, w.scene, DT)
        w.scene.advance(DT)  # the scene's own clock (the saw's partner saws along)
        if self.k % self.every == 0:
            self.recorder.add(st, tau, self.stiffness)
        w.step(st, tau)
        self.k += 1
        return True

    def demonstration(self, name: str, source: str = "simulator") -> Demonstration:
        scene = self.world.scene
        k = scene.taught_stiffness(self.recorder.positions, self.recorder.orientations)
        demo = self.recorder.demonstration(name=name, scene=scene.name, source=source, stiffness=k)
        demo.metadata.update(scene_metrics(scene))
        return demo


def table_stiffness(ctl: Any, scene: Any, dt: float) -> Array:
    """The table's stiffness (3, 3) for the saw's current state (base frame, N/m).

    A table whose ``origin`` is the default (0, 0, 0) gets the saw's task coordinate from
    the middle of the scene's stroke; a table with its own origin gets base-frame positions.
    """
    if any(ctl.table.origin):
        p, v = scene.grip_state()
        return np.asarray(ctl.update(p, v, dt), dtype=float)
    s, sd = scene.slide()
    return np.asarray(ctl.update(s - scene.params.stroke_center, sd, dt), dtype=float)


def scene_metrics(scene: Any) -> dict[str, str]:
    return {f"sim_{k}": f"{v:.6g}" for k, v in scene.metrics().items()}


def teach_scripted(
    scene: str,
    periods: int,
    *,
    seed: int = 0,
    table: Any = None,
    partner_rate: float = 0.5,
    hooks: RunHooks | None = None,
) -> Demonstration:
    """A scripted teacher performs ``periods`` cycles of the task; returns the recording.

    drill: turns the handwheel ``periods`` times through the virtual hand (rate wobbling by
    about 10%, tremor of ~1 mm); the stiffness profile is the drilling profile of the recorded
    poses. free: wipes an ellipse (16 x 10 cm) in free space through the virtual hand.
    saw: the robot saws with the partner (``partner_rate`` Hz, wobbling by 5%), its
    stiffness from ``table`` (default: the paper's table); the stiffness in use is recorded.
    """
    check_scene(scene)
    periods = check_periods(periods)
    check_partner_rate(partner_rate)
    rng = np.random.default_rng(seed)
    hooks = hooks or RunHooks()
    with World(scene) as world:
        teacher = world.scene.scripted_teacher(rng)
        if teacher is not None:
            demo = _teach_by_hand(world, teacher, periods, hooks)
        else:  # the robot does the task itself, its stiffness from the table
            demo = _saw_with_table(world, periods, rng, hooks, load_table(table), partner_rate)
    demo.name = f"{scene}-scripted-{periods}x"
    demo.metadata.update({"seed": str(seed), "periods": str(periods), "teacher": "scripted"})
    return demo


def _teach_by_hand(
    world: World, teacher: ScriptedTeacher, periods: int, hooks: RunHooks
) -> Demonstration:
    """A scripted person moves the virtual hand until the scene counts ``periods`` cycles."""
    scene = world.scene
    world.place(*scene.start_pose())
    session = TeachSession(world)
    hooks.start()
    rate = float(getattr(teacher, "rate", 0.5))
    limit = int((periods * 2.0 / rate + 10.0) / DT)
    for k in range(limit):
        p, q = teacher.target(DT)
        if not session.step(p, q):
            raise RuntimeError(f"scripted teaching failed: {session.guard.reason}")
        if scene.taught_cycles(teacher) >= periods:
            break
        if not hooks.tick(k, world.time, partial(snapshot_of, world, None, "teaching", "teach")):
            break
    return session.demonstration(scene.name)


# ---------------------------------------------------------------------- sawing with the table
def _saw_with_table(
    world: World,
    periods: int,
    rng: np.random.Generator,
    hooks: RunHooks,
    table: Any,
    partner_rate: float,
) -> Demonstration:
    scene = world.scene
    if not isinstance(scene, SawScene):  # only the saw has a partner and a table
        raise ValueError(f"scene: the robot saws by itself only in 'saw', not {scene.name!r}")
    rate = check_partner_rate(partner_rate)
    scene.partner.rate = rate
    scene.partner.phase = 0.0
    home = scene.home
    world.place(home, scene.orientation)
    ctl = CartesianImpedanceController(ImpedanceGains(), rest=world.robot.read().q[:7])
    table_ctl = table.controller()
    every = round(TEACH_DT / DT)
    rec = Recorder(every * DT, stiffness=True)
    guard = RunGuard()
    wobble = SmoothNoise(rng, 1, 0.05, 0.3)
    force_noise = SmoothNoise(rng, 1, 0.05, 2.0)
    zero = np.zeros(3)
    lateral = np.cross([0.0, 0.0, 1.0], scene.axis)
    n = int(periods / rate / DT)
    hooks.start()
    k_now = np.eye(3)
    for k in range(n):
        st = world.robot.read()
        k_now = table_stiffness(table_ctl, scene, DT)
        d_now = ctl.damping(k_now)
        # The wrist pitches a little with the stroke (the blade follows the cut).
        s_now, v_now = scene.slide()
        pitch = SAW_WRIST_PITCH * (s_now - scene.params.stroke_center) / 0.1
        orient = quat_multiply_single(quat_from_rotvec_single(pitch * lateral), scene.orientation)
        w_now = SAW_WRIST_PITCH * v_now / 0.1 * lateral
        cmd = Command(home, orient, zero, w_now, k_now, d_now)
        jac = world.robot.jacobian(st.q)
        bias = world.robot.bias_torques(st.q, st.qd)
        tau = ctl.torques(st, jac, bias, cmd, world.robot.finger_torques)
        if not guard.check(st, tau, 0.0, DT):
            raise RuntimeError(f"sawing with the table failed: {guard.reason}")
        if k % every == 0:
            rec.add(st, tau, k_now)
        scene.partner.advance(DT, 1.0 + float(wobble.step()[0]))
        scene.partner_scale = 1.0 + float(force_noise.step()[0])
        world.step(st, tau)
        if not hooks.tick(k, world.time, partial(snapshot_of, world, k_now, "sawing", "teach")):
            break
    demo = rec.demonstration(name="saw", scene="saw", source="simulator")
    demo.metadata.update(scene_metrics(scene))
    demo.metadata["partner_rate_hz"] = f"{rate:g}"
    return demo


# ---------------------------------------------------------------------- replay
def replay_skill(
    skill: Any,
    scene: str,
    periods: int | None = None,
    *,
    table: Any = None,
    paced: bool = False,
    hooks: RunHooks | None = None,
    gains: ImpedanceGains | None = None,
) -> tuple[Demonstration, dict[str, Any]]:
    """Run ``skill`` on the robot in ``scene`` for ``periods`` periods (default 3).

    Returns the executed demonstration (sampled at ``REPLAY_DT`` from the skill's phase 0)
    and a report: tracking errors (position m, orientation rad and deg; mean and max), the
    task's figures (drill: wheel turns done and commanded; saw: stroke amplitude, period,
    forces, all stiffness SPD) and ``status`` ("completed", or why the run stopped, with
    ``reason``). A run that goes wrong (NaN, runaway, target out of reach) stops with a
    status; it does not raise.
    """
    check_scene(scene)
    periods = DEFAULT_REPLAY_PERIODS if periods is None else check_periods(periods)
    period = float(getattr(skill, "period_", float("nan")))
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"skill: expected a fitted skill with a positive period_, got {period!r}")
    if periods * period > MAX_REPLAY_SECONDS:
        raise ValueError(
            f"periods: {periods} periods of {period:.4g} s exceed the {MAX_REPLAY_SECONDS:g} s "
            "limit of one replay"
        )
    hooks = hooks or RunHooks(paced=paced)
    hooks.paced = hooks.paced or paced
    ctl = CartesianImpedanceController(gains)
    n = max(2, round(periods * period / REPLAY_DT))
    report: dict[str, Any] = {
        "scene": scene,
        "periods": periods,
        "period_s": period,
        "dt": REPLAY_DT,
        "n_samples": 0,
        "status": "running",
        "reason": "",
    }
    with World(scene) as world:
        try:
            ref = skill_reference(skill, n, REPLAY_DT, ctl, world.scene.nominal_orientation())
        except (FloatingPointError, np.linalg.LinAlgError) as exc:
            report.update(status="invalid_reference", reason=f"{type(exc).__name__}: {exc}")
            empty = Demonstration(
                t=np.zeros(0), position=np.zeros((0, 3)), orientation=np.zeros((0, 4))
            )
            return empty, ReplayReport(**report).as_dict()
        return _replay(world, ref, periods, period, ctl, hooks, report, table)


def nominal_orientation(scene: Any) -> Array:
    """The hand's usual orientation in a scene (w, x, y, z)."""
    return np.asarray(scene.nominal_orientation(), dtype=float)


def _replay(
    world: World,
    ref: Reference,
    periods: int,
    period: float,
    ctl: CartesianImpedanceController,
    hooks: RunHooks,
    report: dict[str, Any],
    table: Any,
) -> tuple[Demonstration, dict[str, Any]]:
    scene = world.scene
    ctl.rest = scene.rest_posture.copy()
    residual = world.place(ref.position[0], ref.orientation[0])
    ctl.rest = world.robot.read().q[:7].copy()
    report["start_residual_m"] = residual
    held_at_start = bool(scene.attached)
    if scene.held_object:
        grip_point, _ = scene.grip_state()
        report["start_grip_distance_m"] = float(
            np.linalg.norm(grip_point - world.robot.read().position)
        )
    sub = round(REPLAY_DT / DT)
    n = len(ref)
    rec = Recorder(REPLAY_DT, stiffness=True, capacity=n)
    guard = RunGuard()
    scene.prepare_replay(ref, period)
    table_ctl = None
    if scene.uses_table and not ref.has_stiffness:
        table_ctl = load_table(table).controller()
    stiff_min = math.inf
    pos_err = np.full(n, np.nan)
    ori_err = np.full(n, np.nan)
    task_rows: list[tuple[float, ...]] = []
    grip_f = np.zeros(n)
    hooks.start()
    cmd = ref.command(0, 0.0)
    status = "completed"
    for k in range(n * sub):
        i, r = divmod(k, sub)
        cmd = ref.command(i, r / sub)
        if table_ctl is not None:
            cmd.stiffness = table_stiffness(table_ctl, scene, DT)
            cmd.damping = ctl.damping(cmd.stiffness)
        st = world.robot.read()
        jac = world.robot.jacobian(st.q)
        bias = world.robot.bias_torques(st.q, st.qd)
        tau = ctl.torques(st, jac, bias, cmd, world.robot.finger_torques)
        e = float(np.linalg.norm(ref.position_at(i, r / sub) - st.position))
        if not guard.check(st, tau, e, DT):
            status = guard.status
            break
        if r == 0:
            rec.add(st, tau, cmd.stiffness)
            pos_err[i] = e
            ori_err[i] = float(np.linalg.norm(orientation_error(cmd.orientation, st.orientation)))
            stiff_min = min(stiff_min, float(np.linalg.eigvalsh(cmd.stiffness)[0]))
            grip_f[i] = float(np.linalg.norm(scene.grip_force))
            task_rows.append(scene.replay_sample())
        scene.advance(DT)
        world.step(st, tau)
        if not hooks.tick(
            k, world.time, partial(snapshot_of, world, cmd.stiffness, "replaying", "replay")
        ):
            status = "stopped"
            break
    m = rec.n
    report["status"] = status
    report["reason"] = (
        guard.reason
        if status == guard.status
        else ("stopped on request" if status == "stopped" else "")
    )
    report["n_samples"] = m
    report["duration_s"] = max(m - 1, 0) * REPLAY_DT  # as Demonstration.duration_s
    report["grip_held"] = bool(scene.attached)
    report["grip_held_at_start"] = held_at_start
    report["stiffness_source"] = (
        "skill" if ref.has_stiffness else ("table" if table_ctl else "constant")
    )
    if m:
        pe, oe = pos_err[:m], ori_err[:m]
        report.update(
            mean_position_error_m=float(np.mean(pe)),
            max_position_error_m=float(np.max(pe)),
            mean_orientation_error_rad=float(np.mean(oe)),
            max_orientation_error_rad=float(np.max(oe)),
            mean_orientation_error_deg=float(np.degrees(np.mean(oe))),
            max_orientation_error_deg=float(np.degrees(np.max(oe))),
            mean_grip_force_n=float(np.mean(grip_f[:m])),
            max_grip_force_n=float(np.max(grip_f[:m])),
            min_stiffness_eigenvalue=stiff_min,
        )
    rows = task_rows[:m]
    samples = np.array(rows, dtype=float)
    if samples.ndim != 2:  # no rows, or rows without figures
        samples = samples.reshape(len(rows), 0)
    report.update(scene.replay_figures(ref, samples, periods, REPLAY_DT, rec.stiffness))
    if status == "completed":
        undone = task_not_done(scene, report)
        if undone:
            report["status"], report["reason"] = "task_not_done", undone
            status = "task_not_done"
    elif report.get("task"):
        t = report["task"]
        done = (
            f"{t['done']:+.2f} of the {t['commanded']:+.2f} {t['unit']} commanded done "
            f"({t['fraction_done'] * 100:.0f} %)"
        )
        if status == "stopped":
            # stopped before its end: the work was not done, and the report says how much was
            status = report["status"] = "task_not_done"
            report["reason"] = (
                f"stopped on request after {report['duration_s']:.1f} of "
                f"{len(ref) * REPLAY_DT:.1f} s; {done}"
            )
        else:
            report["reason"] += f"; {done}"
    report = ReplayReport(**report).as_dict()
    demo = rec.demonstration(name="replay", scene=scene.name, source="simulator")
    demo.metadata.update(scene_metrics(scene))
    demo.metadata.update({"replay_status": status, "periods": str(periods), "dt": f"{REPLAY_DT:g}"})
    return demo, report


def task_not_done(scene: Any, report: dict[str, Any]) -> str:
    """Why a replay that ran to its end did not do the scene's task ("" when it did): the hand
    never held the task object, the skill turns no crank, the saw did not move, or less than
    the commanded work was done (:meth:`app.sim.scenes.Scene.task_problem`)."""
    return str(scene.task_problem(report))


__all__ = [
    "DEFAULT_REPLAY_PERIODS",
    "DRILL_K_MAX",
    "DRILL_K_MIN",
    "MAX_PERIODS",
    "MIN_DRILL_TURNS",
    "MIN_SAW_STROKE",
    "REPLAY_DT",
    "SAW_HOME",
    "TEACH_DT",
    "Reference",
    "RunHooks",
    "TeachSession",
    "check_partner_rate",
    "check_periods",
    "drill_progress",
    "replay_skill",
    "saw_progress",
    "saw_report",
    "skill_reference",
    "swing_travel",
    "teach_scripted",
]
