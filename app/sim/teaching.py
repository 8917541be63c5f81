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

The cycles counted are the person's own: they come from the dragged target (the drill's asked
crank angle, the saw's asked slide, the free hand's dragged position), never from the
recorded hand, which the sawing partner or the scene's own motion also moves. Nothing counts
before the first drag, and the saved demonstration starts at the first drag and ends shortly
after the last one. A session without input for :data:`IDLE_PAUSE_S` s pauses (the
simulation holds, the time limit does not run) until the next drag. Each session has an
``id`` and a ``name`` (given at start, changed any time, used when it is saved).
"""

from __future__ import annotations

import bisect
import logging
import math
import uuid
from typing import Any

import numpy as np

from app.demo import Demonstration
from app.fitting import MIN_DEMO_DURATION_S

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
#: The drill's count of turns (a cheap count of the crank's angle) is refreshed this often
#: instead, so the turn just made shows at once.
TURNS_EVERY_S = 0.25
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
#: A session with no input from the person for this long (s of simulated time) pauses.
IDLE_PAUSE_S = 60.0
#: A drag that moves the dragged pose less than this (m, or rad for the orientation) is the
#: same pose sent again (a viewer echoing its gizmo), not input from the person.
DRAG_STILL = 1e-4
#: The person's path (the hand target the drag asks for) is sampled every this many steps.
PATH_EVERY = 10
#: The recording is kept up to this long (s) after the person's last drag.
TAIL_S = 1.0
#: Longest name of a session.
MAX_NAME = 200
#: Dragged poses streamed by a viewer arrive in bursts (a page drawn without a GPU takes a
#: mouse move every 50-500 ms, viser sends at most one every 50 ms, and each arrives 0-50 ms
#: after the move it carries): each is time-stamped on arrival and the drag is played back on
#: the session's clock :attr:`DragPath.delay` s late, along the poses as they arrived, averaged
#: over :data:`DRAG_SMOOTH_S` s either side (the arrival's jitter smoothed out) ...
DRAG_SMOOTH_S = 0.08
#: ... at most this late (s): a person's first stroke is played this late, later ones as late
#: as the longest of the last :data:`DRAG_GAPS` waits for a pose (from the previous pose's
#: time to this one's arrival: the gap, and how late it came), plus the smoothing; the
#: delay changes only when the person holds still for :data:`DRAG_PAUSE_S` s (a change while
#: the drag moves would stretch or squeeze its time).
MAX_DRAG_DELAY = 0.5
DRAG_GAPS = 16
DRAG_PAUSE_S = 0.75


def check_name(name: Any) -> str | None:
    """A session name: stripped text of at most :data:`MAX_NAME` characters, or None."""
    if name is None:
        return None
    if not isinstance(name, str):
        raise ValueError(f"name: expected text, got {type(name).__name__}")
    text = " ".join(name.split())
    if len(text) > MAX_NAME:
        raise ValueError(f"name: at most {MAX_NAME} characters, got {len(text)}")
    return text or None


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def crop(demo: Demonstration, start: int, stop: int) -> Demonstration:
    """Samples [start, stop) of a simulator recording (every series on the pose's clock),
    times from 0 again."""
    import dataclasses

    n = demo.n_samples
    start, stop = max(0, min(start, n)), max(0, min(stop, n))
    if start == 0 and stop == n:
        return demo
    t0 = float(demo.t[start]) if start < n else 0.0

    def cut(a: Any) -> Any:
        return None if a is None else np.asarray(a)[start:stop].copy()

    def clock(a: Any) -> Any:
        return None if a is None else np.asarray(a)[start:stop] - t0

    return dataclasses.replace(
        demo,
        t=demo.t[start:stop] - t0,
        position=cut(demo.position),
        orientation=cut(demo.orientation),
        stiffness_t=clock(demo.stiffness_t),
        stiffness=cut(demo.stiffness),
        joint_t=clock(demo.joint_t),
        joint_positions=cut(demo.joint_positions),
        joint_velocities=cut(demo.joint_velocities),
        joint_efforts=cut(demo.joint_efforts),
        start_ns=int(demo.start_ns + round(t0 * 1e9)),
        metadata=dict(demo.metadata),
    )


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


class DragPath:
    """Dragged poses on the session's clock, played back :attr:`delay` s late (see
    :data:`DRAG_SMOOTH_S`): :meth:`add` one as it arrives, :meth:`pose` at each step.

    When the playback has passed the newest pose (the poses stopped coming for a while), the
    pose it holds becomes the start of the next stretch, so a late pose is reached smoothly
    from where the playback stands, never by a jump, and the drag is back on its clock by the
    time that pose is reached.
    """

    def __init__(self) -> None:
        self.times: list[float] = []
        #: each pose as 7 floats (position x, y, z; orientation w, x, y, z): played at 1 kHz,
        #: its arithmetic runs on floats (numpy's per-call cost on 3- and 4-vectors dominates)
        self.poses: list[tuple[float, ...]] = []
        self.delay = MAX_DRAG_DELAY
        self._gaps: list[float] = []
        self._last_at: float | None = None

    def clear(self) -> None:
        self.times, self.poses = [], []
        self._last_at = None

    def shift(self, dt: float) -> None:
        """Move every pose ``dt`` s on the clock (the session's clock skipped ``-dt`` s)."""
        self.times = [t + dt for t in self.times]
        if self._last_at is not None:
            self._last_at += dt

    def add(
        self,
        at: float,
        now: float,
        position: Array,
        orientation: Array,
        held: Any,
        arrived: float | None = None,
    ) -> None:
        """A pose put at ``at`` s of the session's clock, now ``now`` (the simulated time the
        playback runs on); ``held`` is the pose (position, orientation) the playback stands at,
        used when it ran dry. ``arrived``: when the pose arrived, on the clock ``at`` is on
        (default ``now``): a simulation behind the wall clock has ``now`` earlier than that."""
        # how long the playback must wait, at the previous pose, for this one: the gap
        # between the two and how late this one arrived after its time (on the clock the
        # poses were stamped on: the simulation's lag behind it is slack, not a gap)
        arrived = now if arrived is None else arrived
        gap = None if self._last_at is None else arrived - self._last_at
        if gap is not None and 0.0 < gap < DRAG_PAUSE_S:
            self._gaps = [*self._gaps[-(DRAG_GAPS - 1) :], gap]
        elif gap is not None and gap >= DRAG_PAUSE_S and self._gaps:
            # the person held still: nothing moves now
            longest = max(self._gaps) + DRAG_SMOOTH_S
            self.delay = min(MAX_DRAG_DELAY, max(2.0 * DRAG_SMOOTH_S, longest))
        self._last_at = at
        here = now - self.delay
        if not self.times or self.times[-1] <= here:  # dry: start from where it stands
            self.times = [here]
            self.poses = [_pose_floats(held[0], held[1])]
        self.times.append(max(at, self.times[-1] + 1e-6))
        self.poses.append(_pose_floats(position, orientation))

    def _at(self, t: float) -> tuple[float, ...]:
        """The poses as they arrived, linearly between them, at ``t`` (held at either end)."""
        times = self.times
        i = bisect.bisect_right(times, t) - 1
        if i < 0:
            return self.poses[0]
        if i >= len(times) - 1:
            return self.poses[-1]
        f = (t - times[i]) / (times[i + 1] - times[i])
        a, b = self.poses[i], self.poses[i + 1]
        sign = -1.0 if a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6] < 0.0 else 1.0
        return (
            a[0] + f * (b[0] - a[0]),
            a[1] + f * (b[1] - a[1]),
            a[2] + f * (b[2] - a[2]),
            a[3] + f * (sign * b[3] - a[3]),
            a[4] + f * (sign * b[4] - a[4]),
            a[5] + f * (sign * b[5] - a[5]),
            a[6] + f * (sign * b[6] - a[6]),
        )

    def pose(self, now: float) -> tuple[Array, Array] | None:
        """The dragged pose at ``now``, or None once the newest is reached and held (nothing
        left to play)."""
        times = self.times
        if not times:
            return None
        here = now - self.delay
        drop = bisect.bisect_right(times, here - DRAG_SMOOTH_S) - 1
        if drop > 0:
            del times[:drop], self.poses[:drop]
        if len(times) == 1 or here - DRAG_SMOOTH_S >= times[-1]:
            # played to the newest pose: hold it (the arrivals' pace is kept)
            last = self.poses[-1]
            self.times, self.poses = [], []
            return np.array(last[:3]), np.array(last[3:])
        w = DRAG_SMOOTH_S
        samples = [self._at(here + w * k) for k in (-1.0, -0.5, 0.0, 0.5, 1.0)]
        first = samples[0]
        px = py = pz = qw = qx = qy = qz = 0.0
        for s in samples:
            px, py, pz = px + s[0], py + s[1], pz + s[2]
            # each orientation on the first one's side of the sphere
            sign = (
                1.0
                if s[3] * first[3] + s[4] * first[4] + s[5] * first[5] + s[6] * first[6] >= 0.0
                else -1.0
            )
            qw, qx, qy, qz = qw + sign * s[3], qx + sign * s[4], qy + sign * s[5], qz + sign * s[6]
        n = len(samples)
        size = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        return (
            np.array([px / n, py / n, pz / n]),
            np.array([qw / size, qx / size, qy / size, qz / size]),
        )


def _pose_floats(position: Any, orientation: Any) -> tuple[float, ...]:
    """A pose as 7 floats: position x, y, z, then orientation w, x, y, z."""
    p = np.asarray(position, dtype=float).reshape(3)
    q = np.asarray(orientation, dtype=float).reshape(4)
    return (*p.tolist(), *q.tolist())


#: seconds after the drag's last move the hand still counts as moving (it settles)
SETTLE_S = 0.2


class InteractiveSession:
    """A teaching session driven by dragged poses (see the module docstring)."""

    def __init__(self, scene: str, *, table: Any = None, name: str | None = None) -> None:
        self.id = uuid.uuid4().hex[:12]
        self.name = check_name(name)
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
        # the person's input: the step of the first and the last drag (None: not touched yet)
        self.first_input_k: int | None = None
        self.last_input_k = 0
        self.first_input_sample = 0  # the recorder's sample count at the first drag
        self._path: list[Array] = []  # the person's asked hand target, every PATH_EVERY steps
        self._crank: list[float] = []  # the drill: the asked crank angle at the same steps
        self.direction = 0  # the drill: +1 counter-clockwise turns, -1 clockwise
        #: time-stamped drags (a viewer's stream), played back on the session's clock
        self.drag_path = DragPath()
        self._latest = (self.guide.drag_position.copy(), self.guide.drag_orientation.copy())
        #: the step at which the drag the hand follows last moved (the online learner learns
        #: only from the hand the person moves, see :meth:`drag_still_s`)
        self.drag_moved_k = 0
        self._drag_held = self._latest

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

    @property
    def touched(self) -> bool:
        """Whether the person has dragged at all in this session."""
        return self.first_input_k is not None

    @property
    def idle_s(self) -> float:
        """Seconds of simulated time since the person's last drag (or since the start)."""
        return (self.k - (self.last_input_k if self.touched else 0)) * DT

    @property
    def drag_still_s(self) -> float:
        """Seconds of simulated time since the drag the hand follows last moved."""
        return (self.k - self.drag_moved_k) * DT

    @property
    def paused(self) -> bool:
        """No input from the person for :data:`IDLE_PAUSE_S` s: the session holds."""
        return self.idle_s >= IDLE_PAUSE_S

    def drag(
        self,
        position: Array,
        orientation: Array,
        *,
        at: float | None = None,
        arrived: float | None = None,
    ) -> bool:
        """A dragged pose; True when it is input from the person (it moved the drag).

        Without ``at`` the pose applies at once. With ``at`` (the session's time, s, at which
        the person put it there) it joins the :class:`DragPath` played back on the session's
        clock, so a stream that arrives in bursts, or while the simulation runs behind the
        wall clock, still moves the hand at the pace it was dragged; ``arrived`` is when it
        arrived on that clock (default: the simulated time now).
        """
        position = np.asarray(position, dtype=float)
        orientation = np.asarray(orientation, dtype=float)
        moved = float(np.linalg.norm(position - self._latest[0]))
        turned = float(np.linalg.norm(orientation - self._latest[1]))
        self._latest = (position.copy(), orientation.copy())
        still = moved < DRAG_STILL and turned < DRAG_STILL
        if not still:
            guide = self.guide
            self.online.on_drag()  # dragging while the robot runs the skill takes it back
            if self.guide is not guide:  # a new guide, at the hand: the old path is gone
                self.drag_path.clear()
        g = self.guide
        if at is None:
            self.drag_path.clear()
            g.drag(position, orientation)
        elif not still:
            self.drag_path.add(
                at,
                self.time,
                position,
                orientation,
                (g.drag_position, g.drag_orientation),
                arrived,
            )
        if still:
            return False
        if self.first_input_k is None:
            self.first_input_k = self.k
            self.first_input_sample = self.session.recorder.n
        self.last_input_k = self.k
        return True

    def step(self) -> bool:
        """One 1 ms step; False when the session cannot go on (``stopped_reason`` says why)."""
        if self.online.driving:  # handed over: the robot runs the online skill
            if not self.online.step():
                self.stopped_reason = self.session.guard.reason
                return False
            return True
        played = self.drag_path.pose(self.time)
        if played is not None:
            self.guide.drag(*played)
        g = self.guide
        if (
            g.drag_position is not self._drag_held[0]
            or g.drag_orientation is not self._drag_held[1]
        ):
            held = self._drag_held
            if not (
                np.array_equal(g.drag_position, held[0])
                and np.array_equal(g.drag_orientation, held[1])
            ):
                self.drag_moved_k = self.k
            self._drag_held = (g.drag_position, g.drag_orientation)
        p, q, v = self.guide.target(DT)
        self.hand_target = (p, q)
        if not self.session.step(p, q, v):
            self.stopped_reason = self.session.guard.reason
            return False
        self.online.observe()
        lagging = self.session.hand_error > FOLLOW_TOLERANCE
        self._lag_for = self._lag_for + DT if lagging else 0.0
        if self.touched and self.k % PATH_EVERY == 0:
            goal = self.guide.goal()[0]
            self._path.append(np.asarray(goal, dtype=float).copy())
            if isinstance(self.guide, CrankGuide):
                self._crank.append(self.guide.angle)
        if self.world.time >= self._next_cycles:
            every = TURNS_EVERY_S if self._crank else CYCLE_EVERY_S
            self._next_cycles = self.world.time + every
            self.update_cycles()
        return True

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ feedback
    def update_cycles(self) -> None:
        """Count the person's full cycles so far and estimate their period (from the drag)."""
        if not self.touched:
            self.n_cycles, self.period = 0, None
            self.period_note = self.words()
            return
        if self._crank:
            self._count_turns()
        else:
            self._estimate_cycles()
        self.period_note = self.words()

    def _count_turns(self) -> None:
        """The drill: full turns of the asked crank angle since the first drag, and the mean
        time per turn (from the first drag to the last full turn)."""
        a = np.asarray(self._crank) - self._crank[0]
        net = float(a[-1])
        self.direction = 1 if net > 0 else -1 if net < 0 else 0
        progress = np.abs(a) if self.direction == 0 else self.direction * a
        full = int(max(0.0, float(progress.max())) // (2.0 * math.pi))
        self.n_cycles = full
        if full == 0:
            self.period = None
            return
        done = int(np.argmax(progress >= full * 2.0 * math.pi))  # the sample the turn ended
        self.period = done * PATH_EVERY * DT / full

    def _estimate_cycles(self) -> None:
        from rpdmp.period import PeriodError, estimate_phase

        dt = PATH_EVERY * DT
        # up to the drag's last move (and the hand's settling after it): a hand held still
        # since then is no cycle, and would stretch the phase model's period
        assert self.first_input_k is not None
        moved = (self.drag_moved_k - self.first_input_k) * DT + SETTLE_S
        path = np.asarray(self._path[: max(0, int(moved / dt)) + 1])
        n = len(path)
        if n < MIN_SAMPLES or n * dt < 1.0 or float(np.ptp(path, axis=0).max()) < 0.005:
            self.n_cycles, self.period = 0, None
            return
        idx = np.unique(np.linspace(0, n - 1, min(n, CYCLE_SAMPLES)).round().astype(int))
        try:
            est = estimate_phase(idx * dt, path[idx])
        except (PeriodError, ValueError, np.linalg.LinAlgError):
            self.n_cycles, self.period = 0, None
            return
        self.n_cycles, self.period = int(est.n_cycles), float(est.period)

    def words(self) -> str:
        """The person's progress in plain words (what the panels show)."""
        scene = self.world.scene
        cycle = (
            "turn"
            if isinstance(scene, DrillScene)
            else "stroke"
            if isinstance(scene, SawScene)
            else "cycle"
        )
        if self.paused:
            return (
                "Paused: no input for a minute. Drag the gizmo to go on, or stop (and save if "
                "you want to keep it)."
            )
        if not self.touched:
            how = {
                "turn": "drag the gizmo around the wheel",
                "stroke": "drag the gizmo back and forth along the saw's guide",
                "cycle": "drag the gizmo through the motion, over and over",
            }[cycle]
            return f"Nothing recorded of yours yet: {how} to start."
        n = self.n_cycles
        if n == 0:
            return f"Less than one full {cycle} so far; keep going."
        each = (
            f", about {self.period:.0f} s each"
            if self.period and self.period >= 9.5
            else (f", about {self.period:.1f} s each" if self.period else "")
        )
        if n >= MIN_FIT_CYCLES:
            return f"{_plural(n, cycle)} so far{each}: enough to fit. Stop and save when you like."
        more = MIN_FIT_CYCLES - n
        return f"{_plural(n, cycle)} so far{each}; keep going ({more} more to fit)."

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
            "session_id": self.id,
            "name": self.name,
            "touched": self.touched,
            "paused": self.paused,
            "idle_s": self.idle_s,
            "progress": self.words(),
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
            out["turn_direction"] = {1: "counter-clockwise", -1: "clockwise"}.get(
                self.direction, ""
            )
        elif isinstance(self.guide, SlideGuide):
            out["asked_slide_m"] = self.guide.slide
        return out

    # ------------------------------------------------------------------ saving
    def recording_problem(self) -> str | None:
        """Why the recording would not be readable as a demonstration, or None."""
        rec = self.session.recorder
        if not self.touched:
            return "nothing was dragged in this session: there is no motion of yours to keep"
        start, stop = self.person_span()
        n = stop - start
        if self.too_short:
            return (
                f"the session recorded {n} samples ({n * rec.dt:.2f} s) of your motion; at "
                f"least {MIN_SAMPLES} samples and {MIN_DEMO_DURATION_S:g} s are needed (as for "
                "an upload): keep teaching a little longer"
            )
        for name, arr in (("position", rec.positions), ("orientation", rec.orientations)):
            bad = ~np.isfinite(arr[start:stop]).all(axis=1)
            if bad.any():
                return (
                    f"the recording's {name} holds NaN or infinite values from sample "
                    f"{int(np.argmax(bad))}"
                )
        return None

    @property
    def too_short(self) -> bool:
        """Touched, but too little of the person's motion recorded yet to save (the bounds an
        upload has too)."""
        start, stop = self.person_span()
        n = stop - start
        return self.touched and (
            n < MIN_SAMPLES or n * self.session.recorder.dt < MIN_DEMO_DURATION_S
        )

    def person_span(self) -> tuple[int, int]:
        """Recorded samples [start, stop) from the first drag to :data:`TAIL_S` s after the
        last one (the whole recording before any drag)."""
        rec = self.session.recorder
        if not self.touched:
            return 0, rec.n
        every = self.session.every
        stop = (self.last_input_k + round(TAIL_S / DT)) // every + 1
        return min(self.first_input_sample, rec.n), min(max(stop, 0), rec.n)

    def demonstration(self, name: str | None = None) -> Demonstration:
        """The person's part of the recording (:meth:`person_span`) as a demonstration, named
        ``name``, else the session's name, else ``<scene>-taught``."""
        label = check_name(name) or self.name or f"{self.world.scene.name}-taught"
        demo = crop(self.session.demonstration(label), *self.person_span())
        demo.metadata["teacher"] = "interactive"
        demo.metadata.update(self.online.metadata())
        if self.period is not None:
            demo.metadata["live_period_s"] = f"{self.period:.6g}"
        return demo
