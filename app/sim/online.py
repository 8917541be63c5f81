"""Learning while the person teaches, and handing the motion over to the robot.

:class:`OnlineTeaching` rides along an :class:`~app.sim.teaching.InteractiveSession`. Every
recorded sample (250 Hz) of the hand's pose, with the stiffness in use (the saw's table; on the
drill the drilling profile of that pose, docs/method.md#drilling; none in free space), goes to
an :class:`rpdmp.OnlineSkill`, whose state the session's feedback carries (period, cycles and
how steady they were, in words).

Once the period has been steady for two cycles, :meth:`OnlineTeaching.handover` lets the robot
go on by itself: the online skill, started at the learner's current phase *where the hand is*
(no jump), becomes the reference of the Cartesian impedance controller
(:mod:`app.sim.controller`) at 1 kHz, with the skill's stiffness; on the saw with the
state-to-action table looked up on the saw's live state, stiff while the robot pulls and
compliant while the partner does (see :data:`HANDOVER_STIFFNESS` and docs/teaching.md).
:meth:`OnlineTeaching.takeback` (or the person dragging again) returns the arm to the virtual
hand at the pose it has reached; the learner continues from the robot's phase. The recording
goes on through both, and the online skill is saved next to it (:func:`save_online_model`).
"""

from __future__ import annotations

import itertools
import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rpdmp import OnlineSkill, Skill
from rpdmp.online import Handover

from .controller import CartesianImpedanceController, Command, ImpedanceGains
from .guide import guide_for
from .robot import Array
from .scenes import DrillScene, SawScene
from .tasks import table_stiffness
from .world import DT

if TYPE_CHECKING:
    from .teaching import InteractiveSession

logger = logging.getLogger(__name__)

#: what one cycle is called on the page, per scene
CYCLE_WORDS = {"drill": "turns", "saw": "strokes", "free": "cycles"}
#: the learner's prior on the period (s); the warm start does not depend on it
PERIOD_GUESS = 2.0
#: the hand-over's stiffness on the saw (elsewhere the skill's own channel, whichever is
#: chosen): "table" (the default) looks the state-to-action table up on the saw's live state
#: at every step, as while teaching: stiff while the saw comes back toward the robot (the robot
#: pulls), compliant while it goes toward the partner (the partner pulls, and the robot
#: yields; the partner's pull then sets how far the stroke goes). "learned" is the online
#: skill's stiffness channel, the table's stiffness as recorded, indexed by the skill's
#: phase: it is compliant at the right moments only when the partner's pulls keep time with
#: the stroke, and the simulated partner saws on its own clock. "taught" is the person's
#: hand's constant stiffness (2000 N/m), which held the taught stroke: it stays on the taught
#: stroke but never yields. Measured in bench/bench_online.py --sim.
HANDOVER_STIFFNESS = ("table", "learned", "taught")
#: drilling profile of the stiffness in use (N/m), as the saved recording's
DRILL_K_MAX = 3000.0
DRILL_K_MIN = 300.0


class DrillStiffness:
    """The drilling profile's stiffness (3, 3) N/m pose by pose: for each pose the last row
    of :func:`rpdmp.impedance.drilling_stiffness_profile` over ``[start, pose]`` (same
    formula, docs/method.md#drilling), in scalar arithmetic: the teaching loop calls it at
    250 Hz, where the batched function's checks cost more than a simulation step."""

    def __init__(self, scene: DrillScene, start: Array) -> None:
        axis = np.asarray(scene.axis, dtype=float)
        axis = axis / float(np.linalg.norm(axis))
        helper = np.eye(3)[int(np.argmin(np.abs(axis)))]  # the library's plane basis
        e1 = np.cross(helper, axis)
        e1 /= np.linalg.norm(e1)
        self.hub = np.asarray(scene.center - scene.params.handle_offset * axis, dtype=float)
        self.e1, self.e2 = e1, np.cross(axis, e1)
        self.angle0 = self._angle(start)

    def _angle(self, position: Array) -> float:
        r = np.asarray(position, dtype=float) - self.hub
        return math.atan2(float(r @ self.e2), float(r @ self.e1))

    def __call__(self, position: Array, orientation: Array) -> Array:
        theta = self._angle(position) - self.angle0
        c, s = math.cos(theta), math.sin(theta)
        dk = DRILL_K_MAX - DRILL_K_MIN
        a, b, d = DRILL_K_MIN + dk * c * c, dk * c * s, DRILL_K_MIN + dk * s * s
        w, x, y, z = (float(v) for v in orientation)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / n, x / n, y / n, z / n
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        kee = np.array([[a, b, 0.0], [b, d, 0.0], [0.0, 0.0, DRILL_K_MAX]])
        k = rot @ kee @ rot.T
        return np.asarray(0.5 * (k + k.T))


class HandoverRefused(Exception):
    """The hand-over (or take-back) is not possible now; the message says why."""


def _json(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json(v) for v in value]
    return value


#: the learner waits once the drag has not moved for this long (s of simulated time): longer
#: than the gap between two drag updates (a viewer's stream is played back smoothly)
FEED_STILL_S = 0.1


class OnlineTeaching:
    """The online learner of one teaching session and its hand-over (see the module)."""

    def __init__(self, session: InteractiveSession, *, stiffness: str = "table") -> None:
        if stiffness not in HANDOVER_STIFFNESS:
            raise ValueError(f"stiffness: expected one of {list(HANDOVER_STIFFNESS)}")
        self.session = session
        self.stiffness = stiffness
        self.learner = OnlineSkill(n_basis=30, period_guess=PERIOD_GUESS)
        self.error = ""  # why the learner stopped (a sample it refused), "" while it runs
        self.waiting = False  # the drag holds still: the learner is not fed
        self._moving_period: float | None = None  # the learner's, while the drag last moved
        self.driving = False
        self.skill: Skill | None = None
        self.state: Handover | None = None
        self.controller: CartesianImpedanceController | None = None
        self.handovers: list[dict[str, float | None]] = []
        self.last_stiffness: Array | None = None  # the robot's at its last step
        scene = session.world.scene
        self.unit = CYCLE_WORDS.get(scene.name, "cycles")
        self._start: tuple[Array, Array] | None = None  # first pose (drill: the angle's origin)
        self._drill: DrillStiffness | None = None  # the drilling profile from that pose

    # ------------------------------------------------------------------ learning
    def stiffness_in_use(self, position: Array, orientation: Array) -> Array | None:
        """The stiffness (3, 3) N/m that goes with the hand's pose in this scene, or None."""
        scene = self.session.world.scene
        if isinstance(scene, SawScene):
            k = self.session.session.stiffness
            return None if k is None else np.asarray(k, dtype=float)
        if isinstance(scene, DrillScene):
            if self._start is None:
                self._start = (position.copy(), orientation.copy())
                self._drill = DrillStiffness(scene, position)
            assert self._drill is not None
            return self._drill(position, orientation)
        return None

    def observe(self) -> None:
        """After a teaching step: feed the learner when the recorder took a sample and the
        person is moving the hand (a hand held still, say before pressing Stop, would teach the
        learner a stillness that is not the skill: it waits, and finds its phase again when
        the drag moves)."""
        teach = self.session.session
        if self.error or (teach.k - 1) % teach.every != 0:
            return
        still = self.session.drag_still_s
        if still > FEED_STILL_S:
            if not self.waiting:
                self.waiting = True
                self.learner.pause(self._moving_period)
            return
        self.waiting = False
        if still <= teach.every * DT and self.learner.warm:
            self._moving_period = self.learner.period  # while the drag moves
        st = teach.last_state
        if st is None:
            return
        self._feed(float(self.session.world.time), st.position, st.orientation)

    def _feed(self, t: float, position: Array, orientation: Array) -> None:
        k = self.stiffness_in_use(position, orientation)
        try:
            self.learner.update(t, position=position, orientation=orientation, stiffness=k)
        except ValueError as exc:  # never let the learner stop the teaching
            self.error = str(exc)
            logger.warning("online learner stopped: %s", exc)

    # ------------------------------------------------------------------ hand-over
    def handover_stiffness(self) -> Array | None:
        """The constant stiffness (3, 3) N/m the robot runs the skill with, or None (the
        table's live stiffness on the saw with ``stiffness="table"``, else the skill's own
        channel). On the saw with ``stiffness="taught"``: the stiffness of the person's hand
        that held the taught stroke (it never yields to the partner)."""
        if self.stiffness == "taught" and isinstance(self.session.world.scene, SawScene):
            return float(self.session.session.hand.stiffness) * np.eye(3)
        return None

    def ready(self) -> tuple[bool, str]:
        """Whether the robot can take over now, and why not."""
        if self.driving:
            return False, "the robot is running the skill; take it back first"
        if self.error:
            return False, f"the online learner stopped: {self.error}"
        st = self.learner.status
        if not st.warm:
            return False, f"not yet: {st.describe()}"
        if not st.steady:
            return False, (
                f"not yet: {st.describe(self.unit)}; hand over once the period is steady for "
                "two cycles"
            )
        return True, "ready to hand over"

    def handover(self, stiffness: str | None = None) -> dict[str, Any]:
        """The robot continues from the current phase, where the hand is (no jump), with the
        hand-over's ``stiffness`` (:data:`HANDOVER_STIFFNESS`; None keeps the session's; a
        refused hand-over changes nothing)."""
        if stiffness is not None and stiffness not in HANDOVER_STIFFNESS:
            raise ValueError(f"stiffness: expected one of {list(HANDOVER_STIFFNESS)}")
        ok, why = self.ready()
        if not ok:
            raise HandoverRefused(f"cannot hand over: {why}")
        if stiffness is not None:
            self.stiffness = stiffness
        world = self.session.world
        st = world.robot.read()
        skill = self.learner.to_skill()
        k = self.stiffness_in_use(st.position, st.orientation)
        given: dict[str, Any] = {"position": st.position, "orientation": st.orientation}
        if "stiffness" in skill.channels_ and k is not None:
            given["stiffness"] = k
        self.state = self.learner.hand_over(skill, **given)
        self.skill = skill
        self.controller = CartesianImpedanceController(ImpedanceGains(), rest=st.q[:7].copy())
        self.driving = True
        self.handovers.append({"start_s": float(world.time), "end_s": None})
        return {"message": f"handed over after {self.learner.status.describe(self.unit)}"}

    def takeback(self) -> dict[str, Any]:
        """Control back to the person's hand at the pose the robot reached."""
        if not self.driving:
            raise HandoverRefused("cannot take back: the robot is not running the skill")
        self._release()
        return {"message": "the person has the arm again; the learner continues"}

    def _release(self) -> None:
        session = self.session
        world = session.world
        st = world.robot.read()
        assert self.state is not None
        # the learner goes on from the robot's phase, with no gap in its clock
        self.learner.set_phase(self.state.phase, t=float(world.time))
        session.guide = guide_for(world.scene, st.position, st.orientation)
        session.hand_target = (st.position.copy(), st.orientation.copy())
        self.driving = False
        self.handovers[-1]["end_s"] = float(world.time)

    def on_drag(self) -> None:
        """A drag while the robot runs the skill takes the arm back."""
        if self.driving:
            self._release()

    def step(self) -> bool:
        """One 1 ms step of the robot running the skill under impedance control."""
        assert self.skill is not None and self.state is not None and self.controller is not None
        session, teach, world = self.session, self.session.session, self.session.world
        self.state = self.state.step(DT)
        values = self.state.values
        vel = self.state.velocities
        p, q = values["position"], values["orientation"]
        held = self.handover_stiffness()
        if held is not None:
            k = held
        elif self.stiffness == "table" and teach.table_ctl is not None:
            k = table_stiffness(teach.table_ctl, world.scene, DT)
            teach.stiffness = k
        elif "stiffness" in values:
            k = np.asarray(values["stiffness"], dtype=float)
        else:
            k = self.controller.constant_stiffness()[0]
        self.last_stiffness = k
        damping = self.controller.damping(k)
        q = q / np.linalg.norm(q)
        cmd = Command(p, q, vel["position"], vel["orientation"], k, damping)
        st = world.robot.read()
        jac = world.robot.jacobian(st.q)
        bias = world.robot.bias_torques(st.q, st.qd)
        tau = self.controller.torques(st, jac, bias, cmd, world.robot.finger_torques)
        teach.last_state = st
        teach.hand_error = float(np.linalg.norm(p - st.position))
        session.hand_target = (p, q)
        if not teach.guard.check(st, tau, 0.0, DT):
            return False
        scene = world.scene
        if isinstance(scene, SawScene):
            scene.partner.advance(DT)
        if teach.k % teach.every == 0:
            teach.recorder.add(st, tau, k if teach.recorder.with_stiffness else None)
        world.step(st, tau)
        teach.k += 1
        return True

    # ------------------------------------------------------------------ feedback and saving
    def feedback(self) -> dict[str, Any]:
        """The learner's state for the session's feedback (JSON types)."""
        st = self.learner.status
        ok, why = self.ready()
        return _json(
            {
                **st.to_dict(),
                "summary": st.describe(self.unit) if st.warm else st.message,
                "unit": self.unit,
                "handover_ready": ok,
                "handover_note": why,
                "handed_over": self.driving,
                "handover_stiffness": self.stiffness,
                "handovers": [dict(h) for h in self.handovers],
                "error": self.error or None,
            }
        )

    def metadata(self) -> dict[str, str]:
        """What the recording's metadata says about the online learning (strings)."""
        out = {"online_learner": self.learner.status.describe(self.unit)}
        if self.handovers:
            out["handovers_s"] = ", ".join(
                f"{h['start_s']:.3f}-{'' if h['end_s'] is None else format(h['end_s'], '.3f')}"
                for h in self.handovers
            )
        return out

    def skill_or_none(self) -> Skill | None:
        """The online skill as it stands, or None before the period is known."""
        if not self.learner.warm:
            return None
        try:
            return self.learner.to_skill()
        except ValueError as exc:
            logger.warning("online skill could not be made: %s", exc)
            return None


def save_online_model(
    store: Any, online: OnlineTeaching, demo: dict[str, Any]
) -> dict[str, Any] | None:
    """Store the session's online skill as a model next to its recording ``demo`` (a demo
    summary); returns the model summary, or None when there is no skill or no store."""
    skill = online.skill_or_none()
    if skill is None or store is None:
        return None
    st = online.learner.status
    meta = {
        "name": f"{demo.get('name', 'taught')} (online)",
        "demo_id": demo.get("id"),
        "options": {"n_basis": skill.n_basis, "source": "online"},
        "channels": list(skill.channels_),
        "period_s": skill.period_,
        "n_cycles": st.cycles,
        "metrics": {
            "period_source": "online",
            "period_verified": st.steady,
            "online": _json(st.to_dict()),
            "warnings": list(skill.fit_report_.get("warnings", [])),
        },
    }
    summary: dict[str, Any] = store.add_model(skill.to_dict(), meta)
    return summary


# ---------------------------------------------------------------------- scripted hand-over
def _drag_source(session: InteractiveSession, rng: np.random.Generator) -> Any:
    """A scripted person's drag for the session's scene: ``next(dt) -> (position, q)``."""
    from .teacher import ScriptedDrillTeacher, ScriptedWipeTeacher

    scene = session.world.scene
    if isinstance(scene, DrillScene):
        drill = ScriptedDrillTeacher(scene, rng=rng, period=float(rng.uniform(2.3, 2.7)))
        return drill.target
    if isinstance(scene, SawScene):
        period = float(rng.uniform(1.8, 2.2))
        clock = {"t": 0.0}
        p0 = scene.origin.copy()

        def saw(dt: float) -> tuple[Array, Array]:
            clock["t"] += dt
            s = 0.06 * math.sin(2.0 * math.pi * clock["t"] / period)
            return p0 + s * scene.axis, scene.orientation

        return saw
    p, q = session.hand_target
    wipe = ScriptedWipeTeacher(p, q, rng=rng, period=float(rng.uniform(1.8, 2.2)))
    return wipe.target


def run_scripted_handover(
    scene: str,
    handover_after: int,
    robot_periods: int,
    *,
    seed: int = 0,
    drag_every_s: float = 0.02,
    max_wait_periods: int = 6,
    stiffness: str = "table",
) -> dict[str, Any]:
    """A scripted person drags ``handover_after`` cycles in ``scene``, hands over (waiting up
    to ``max_wait_periods`` more cycles for the period to be steady), the robot runs
    ``robot_periods`` cycles of the online skill, and the person takes the arm back for one
    more cycle. Headless and unpaced.

    Returns ``{"demo": Demonstration, "skill": Skill, "report": {...}, "deviation_m": (n,),
    "saw_trace": (m, 5)}`` (the distance of every 5th robot sample from the last demonstrated
    cycle; on the saw, every step's time, slide, stiffness along the saw's axis, partner pulling
    and robot running, see :func:`saw_handover_figures`; empty elsewhere); the report has the
    cycles taught before the hand-over, the robot's cycles (the drill's turns on the drill),
    the distance (m, mean and max) of the robot's hand from the last demonstrated cycle, the
    largest step of the reference against the hand at the hand-over (m) and the learner's
    state in words; on the saw also ``saw`` (:func:`saw_handover_figures`: strokes, their
    amplitude and period, taught and the robot's, and the robot's stiffness along the saw in
    either half of the stroke). ``stiffness`` is the hand-over's (:data:`HANDOVER_STIFFNESS`).
    """
    from .teaching import InteractiveSession

    rng = np.random.default_rng(seed)
    session = InteractiveSession(scene)
    try:
        online = session.online
        if stiffness not in HANDOVER_STIFFNESS:
            raise ValueError(f"stiffness: expected one of {list(HANDOVER_STIFFNESS)}")
        online.stiffness = stiffness
        drag = _drag_source(session, rng)
        every = max(1, round(drag_every_s / DT))
        world = session.world
        drill = world.scene if isinstance(world.scene, DrillScene) else None

        def cycles_done() -> float:
            if drill is not None:
                return float(drill.turns())
            st = online.learner.status
            return float(st.cycles) if st.warm else 0.0

        saw = world.scene if isinstance(world.scene, SawScene) else None
        trace: list[tuple[float, float, float, float, float]] = []  # the saw's, per step

        def log_saw(robot: bool) -> None:
            if saw is None:
                return
            k_now = online.last_stiffness if robot else session.session.stiffness
            k_u = math.nan if k_now is None else float(saw.axis @ k_now @ saw.axis)
            s_now, _ = saw.slide()
            trace.append((world.time, s_now, k_u, float(saw.partner.pulling), float(robot)))

        def teach_step(k: int) -> None:
            p, q = drag(DT)
            if k % every == 0:
                session.drag(p, q)
            if not session.step():
                raise RuntimeError(f"scripted teaching stopped: {session.stopped_reason}")
            log_saw(False)

        k = 0
        nominal = 2.7  # s per cycle at most for the scripted people
        limit = int((handover_after + max_wait_periods) * nominal * 1.5 / DT)
        while k < limit:
            teach_step(k)
            k += 1
            if cycles_done() >= handover_after and online.ready()[0]:
                break
        ok, why = online.ready()
        if not ok:
            raise RuntimeError(f"no hand-over after {cycles_done():.2f} cycles: {why}")
        taught = cycles_done()
        # the last demonstrated cycle: between the learner's last two phase wraps
        rec = session.session.recorder
        st = online.learner.status
        t_wrap = world.time - st.phase / st.omega
        t_rec = np.arange(rec.n) * rec.dt + (world.time - rec.n * rec.dt)
        last = (t_rec >= t_wrap - st.cycle_periods[-1]) & (t_rec <= t_wrap)
        last_cycle = rec.positions[last].copy()
        hand = world.robot.read().position.copy()
        online.handover()
        assert online.skill is not None
        t0, start = world.time, cycles_done()
        positions = []
        first_ref: Array | None = None
        steps = int(robot_periods * online.skill.period_ * 1.2 / DT) + 1
        done = 0.0
        for _ in range(steps):
            if not session.step():
                raise RuntimeError(f"the robot stopped: {session.stopped_reason}")
            if first_ref is None:
                first_ref = np.asarray(session.hand_target[0]).copy()
            log_saw(True)
            positions.append(world.robot.read().position.copy())
            done = (
                cycles_done() - start
                if drill is not None
                else (world.time - t0) / online.skill.period_
            )
            if done >= robot_periods:
                break
        robot_s = world.time - t0
        online.takeback()
        n_before = online.learner.status.n_samples
        for _ in range(int(nominal / DT)):
            teach_step(k)
            k += 1
        pos = np.asarray(positions)
        dev = np.min(np.linalg.norm(pos[::5, None, :] - last_cycle[None, :, :], axis=2), axis=1)
        assert first_ref is not None
        report = {
            "scene": scene,
            "taught_cycles": taught,
            "robot_cycles": done,
            "robot_s": robot_s,
            "period_s": online.skill.period_,
            "stiffness": stiffness,
            "deviation_mean_m": float(dev.mean()),
            "deviation_max_m": float(dev.max()),
            "handover_start_m": float(np.linalg.norm(first_ref - hand)),
            "learner": online.learner.status.describe(online.unit),
            "learner_samples_after_takeback": online.learner.status.n_samples - n_before,
            "handovers": [dict(h) for h in online.handovers],
        }
        if saw is not None:
            report["saw"] = saw_handover_figures(np.asarray(trace), t0, robot_s)
        skill = online.skill
        demo = session.demonstration(f"{scene}-scripted-handover")
        demo.metadata["handover_after"] = str(handover_after)
        return {
            "demo": demo,
            "skill": skill,
            "report": report,
            "deviation_m": dev,
            "saw_trace": np.asarray(trace).reshape(-1, 5),
        }
    finally:
        session.close()


def _strokes(t: Array, s: Array) -> tuple[int, float, float]:
    """Whole strokes in the saw's slide ``s`` (m) at times ``t`` (s): their number, median
    amplitude (half the travel, m) and median period (s). A stroke is one cycle between two
    upward crossings of the middle of the travel, with 5 mm of hysteresis."""
    if len(s) < 2:
        return 0, math.nan, math.nan
    mid = 0.5 * (float(np.max(s)) + float(np.min(s)))
    ups: list[int] = []
    below = bool(s[0] < mid)
    for i, x in enumerate(s):
        if below and x > mid + 0.005:
            ups.append(i)
            below = False
        elif not below and x < mid - 0.005:
            below = True
    if len(ups) < 2:
        return 0, math.nan, math.nan
    amps = [0.5 * float(np.ptp(s[a:b])) for a, b in itertools.pairwise(ups)]
    periods = np.diff(t[ups])
    return len(ups) - 1, float(np.median(amps)), float(np.median(periods))


def saw_handover_figures(trace: Array, t0: float, robot_s: float) -> dict[str, float]:
    """Saw figures of a scripted hand-over from its per-step ``trace`` (time, slide m,
    stiffness along the saw's axis N/m, partner pulling 0/1, robot running 0/1): the strokes
    taught and the robot's (number, amplitude, period) and the robot's mean stiffness along
    the axis while the saw goes toward the partner (the partner's pull, the table's compliant
    half) and toward the robot (the robot's pull), and while the partner pulls or not."""
    t, s, k_u, pulling, robot = trace.T
    taught = robot == 0.0
    taught &= t < t0
    run = robot == 1.0
    n_t, a_t, p_t = _strokes(t[taught], s[taught])
    n_r, a_r, p_r = _strokes(t[run], s[run])
    v = np.gradient(s[run], t[run]) if run.sum() > 2 else np.zeros(int(run.sum()))
    k_run, pull_run = k_u[run], pulling[run] > 0.5
    toward_partner, toward_robot = v > 0.02, v < -0.02

    def mean(mask: Any) -> float:
        return float(np.mean(k_run[mask])) if mask.any() else math.nan

    return {
        "taught_strokes": float(n_t),
        "taught_amplitude_m": a_t,
        "taught_period_s": p_t,
        "robot_strokes": float(n_r),
        "robot_amplitude_m": a_r,
        "robot_period_s": p_r,
        "robot_s": robot_s,
        "k_toward_partner": mean(toward_partner),
        "k_toward_robot": mean(toward_robot),
        "k_partner_pulling": mean(pull_run),
        "k_partner_not_pulling": mean(~pull_run),
        "travel_max_m": float(np.max(np.abs(s[run]))) if run.any() else math.nan,
    }
