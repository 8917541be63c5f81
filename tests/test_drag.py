"""A drag streamed in bursts: played back on the session's clock at the pace it was dragged."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from app.sim.online import DRILL_K_MAX, DRILL_K_MIN, DrillStiffness
from app.sim.scenes import DrillScene
from app.sim.service import SimService
from app.sim.teaching import (
    DRAG_GAPS,
    DRAG_SMOOTH_S,
    MAX_DRAG_DELAY,
    DragPath,
    InteractiveSession,
)
from app.sim.world import DT, World
from rpdmp.impedance import drilling_stiffness_profile


def bursty_arrivals(seed: int, until: float) -> np.ndarray:
    """Arrival times (s) of a page that takes a mouse move every 16 to 200 ms."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.016, 0.2, int(until / 0.016) + 2))
    return np.asarray(t[t < until])


def play_straight_drag(
    path: DragPath, arrivals: np.ndarray, lag: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[Any, Any]]:
    """A straight drag at 0.2 m/s, each pose put and arriving at its time of ``arrivals`` on
    the wall clock, which runs ``lag(now)`` s ahead of the simulated clock the playback runs
    on (None: the two agree): the played time, x and delay at each 1 ms step (3.5 s), and the
    pose the playback stood at last."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    held: tuple[Any, Any] = (np.zeros(3), q)
    played: list[tuple[float, float, float]] = []
    i = 0
    for k in range(3500):
        now = k * DT
        wall = now if lag is None else now + lag(now)
        while i < len(arrivals) and arrivals[i] <= wall:
            a = float(arrivals[i])
            path.add(a, now, np.array([0.2 * a, 0.0, 0.0]), q, held, None if lag is None else a)
            i += 1
        pose = path.pose(now)
        if pose is not None:
            held = (pose[0], pose[1])
            played.append((now, float(pose[0][0]), path.delay))
    t, x, delay = np.array(played).T
    return t, x, delay, held


def test_poses_arriving_in_bursts_are_played_back_at_their_pace() -> None:
    """A straight drag at 0.2 m/s: the playback is the same drag, late by the path's delay
    (the bound on a first stroke, then the longest recent gap plus the smoothing)."""
    arrivals = bursty_arrivals(1, 3.0)
    path = DragPath()
    q = np.array([1.0, 0.0, 0.0, 0.0])
    t, x, delay, held = play_straight_drag(path, arrivals)
    steady = (t > 1.0) & (t < arrivals[-1])
    assert 0.1 < float(delay[steady].min()) and float(delay.max()) <= MAX_DRAG_DELAY
    # wherever it moves, the played drag is the dragged one at that delay ...
    lateness = t - x / 0.2
    moving = steady & (np.r_[np.diff(x), 0.0] > 0.0)
    np.testing.assert_allclose(lateness[moving], delay[moving], atol=1e-3)
    # ... it holds still only briefly (a gap longer than any before) and never steps back
    assert moving.sum() > 0.95 * steady.sum()
    assert float(np.min(np.diff(x))) >= 0.0
    assert float(delay.min()) == float(delay.max()) == MAX_DRAG_DELAY  # one stroke, one delay
    # after the person held still, the next stroke is played as late as the gaps need
    gaps = np.diff(arrivals)[-DRAG_GAPS:]
    path.add(arrivals[-1] + 1.0, arrivals[-1] + 1.0, np.zeros(3), q, held)
    # (each gap as the playback waited for it: to the step the pose arrived at, 1 ms steps)
    want = min(MAX_DRAG_DELAY, float(gaps.max()) + DRAG_SMOOTH_S)
    assert path.delay == pytest.approx(want, abs=DT)


def test_a_simulation_behind_the_wall_clock_plays_the_drag_at_its_pace() -> None:
    """The poses are stamped and arrive on the wall clock while the simulated clock the
    playback runs on lags it by up to 0.4 s (a busy machine; it catches up later): the lag
    is slack, not a gap, so one stroke keeps one delay and is played without a jump."""
    arrivals = bursty_arrivals(2, 3.0)
    # the wall clock 0-0.4 s ahead of the simulated one
    t, x, delay, _ = play_straight_drag(
        DragPath(), arrivals, lambda now: 0.2 + 0.2 * math.sin(2.0 * math.pi * now / 1.3)
    )
    assert float(delay.min()) == float(delay.max()) == MAX_DRAG_DELAY
    steady = (t > 1.0) & (t < arrivals[-1])
    np.testing.assert_allclose((t - x / 0.2)[steady], MAX_DRAG_DELAY, atol=1e-3)
    assert float(np.min(np.diff(x))) >= 0.0


def circle_error(session: InteractiveSession, times: list[float], points: list[Any]) -> Any:
    """Max distance (m) of the hand's path from a circle about the hub run at one constant
    rate (the middle 80 % of the drag), and that rate's period (s)."""
    scene = session.world.scene
    assert isinstance(scene, DrillScene)
    hub = scene.center - scene.params.handle_offset * scene.axis
    t, p = np.asarray(times), np.asarray(points)
    rel = p - hub
    x, y, z = rel @ scene.e1, rel @ scene.e2, rel @ scene.axis
    angle = np.unwrap(np.arctan2(y, x))
    progress = angle - angle[0]
    keep = (progress > 0.1 * progress.max()) & (progress < 0.9 * progress.max())
    rate, a0 = np.polyfit(t[keep], angle[keep], 1)
    radius = float(np.mean(np.hypot(x[keep], y[keep])))
    ideal = np.stack(
        [radius * np.cos(a0 + rate * t), radius * np.sin(a0 + rate * t), 0 * t + np.mean(z)], 1
    )
    err = np.linalg.norm(np.stack([x, y, z], 1) - ideal, axis=1)[keep]
    return float(err.max()), 2.0 * math.pi / float(rate)


def drag_turns(stamped: bool, period: float = 3.0, turns: float = 1.5) -> tuple[float, float]:
    """Drag around the wheel at one rate, the targets arriving in bursts (each the drag's pose
    at its arrival); the recorded hand's error from a constant-rate circle and its period."""
    session = InteractiveSession("drill")
    try:
        scene = session.world.scene
        assert isinstance(scene, DrillScene)
        hub = scene.center - scene.params.handle_offset * scene.axis
        q = session.guide.drag_orientation.copy()
        rel = session.world.robot.read().position - hub
        a0 = math.atan2(float(rel @ scene.e2), float(rel @ scene.e1))
        arrivals = bursty_arrivals(0, period * turns)
        times: list[float] = []
        points: list[Any] = []
        i = 0
        for k in range(int((period * turns + 1.0) / DT)):
            now = session.time
            while i < len(arrivals) and arrivals[i] <= now:
                a = a0 + 2.0 * math.pi * arrivals[i] / period
                p = hub + 0.13 * (math.cos(a) * scene.e1 + math.sin(a) * scene.e2)
                session.drag(p - 0.03 * scene.axis, q, at=float(arrivals[i]) if stamped else None)
                i += 1
            assert session.step()
            if k % 4 == 0:
                times.append(session.time)
                points.append(session.world.robot.read().position)
        return circle_error(session, times, points)
    finally:
        session.close()


def test_a_bursty_drag_around_the_wheel_records_a_smooth_circle_at_its_pace() -> None:
    err, period = drag_turns(stamped=True)
    assert err < 0.005
    assert period == pytest.approx(3.0, rel=0.01)
    # the same targets applied as they arrive make a staircase
    err_now, _ = drag_turns(stamped=False)
    assert err_now > 2.0 * err


def test_the_drill_stiffness_in_use_is_the_drilling_profile() -> None:
    world = World("drill")
    try:
        scene = world.scene
        assert isinstance(scene, DrillScene)
        rng = np.random.default_rng(3)
        hub = scene.center - scene.params.handle_offset * scene.axis
        start = scene.grip_at(0.3)
        stiffness = DrillStiffness(scene, start)
        for _ in range(50):
            p = scene.grip_at(float(rng.uniform(-8.0, 8.0))) + rng.normal(0.0, 0.01, 3)
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            ref = drilling_stiffness_profile(
                np.stack([start, p]),
                np.stack([q, q]),
                k_max=DRILL_K_MAX,
                k_min=DRILL_K_MIN,
                center=hub,
                axis=scene.axis,
            )[1]
            np.testing.assert_allclose(stiffness(p, q), ref, rtol=0, atol=1e-9)
    finally:
        world.close()


def test_the_teaching_clock_catches_up_a_stall_instead_of_skipping_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A 0.3 s stall of the simulation thread: afterwards the session's clock is back at the
    wall clock's pace, and none of the drag's time was skipped."""
    stalled: list[bool] = []
    step = InteractiveSession.step

    def step_with_a_stall(self: InteractiveSession) -> bool:
        if self.k == 300 and not stalled:
            stalled.append(True)
            time.sleep(0.3)
        return step(self)

    monkeypatch.setattr(InteractiveSession, "step", step_with_a_stall)
    sim = SimService()
    sim.start()
    try:
        sim.teach_start("free")
        t0 = time.perf_counter()
        s0 = float(sim.snapshot().get("time", 0.0))
        time.sleep(2.5)
        lag = (time.perf_counter() - t0) - (float(sim.snapshot()["time"]) - s0)
        assert stalled
        assert sim.teach_skipped_s == 0.0
        assert lag < 0.2  # caught up (the snapshot itself is published every 10 ms)
    finally:
        sim.stop()


def test_stop_and_save_first_runs_the_steps_still_due(monkeypatch: pytest.MonkeyPatch) -> None:
    """The simulation stalls for 0.8 s (a machine too busy for real time) and Stop is asked
    0.6 s into the stall: the saved recording still reaches the moment Stop was asked (the
    steps due run at once before saving), not the moment the simulation stalled."""
    sim = SimService()
    sim.start()
    try:
        sim.teach_start("free")
        snap = sim.snapshot()
        p0 = np.asarray(snap["hand_target"]["position"], dtype=float)
        q0 = np.asarray(snap["hand_target"]["orientation"], dtype=float)
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 1.5:  # a person moving the gizmo
            a = 2.0 * math.pi * (time.perf_counter() - t0) / 1.5
            sim.set_hand_target(p0 + 0.03 * np.array([math.cos(a) - 1.0, math.sin(a), 0.0]), q0)
            time.sleep(0.02)
        step, demonstration = InteractiveSession.step, InteractiveSession.demonstration
        stalled_at: list[float] = []
        saved_at: list[float] = []

        def stalled_step(self: InteractiveSession) -> bool:
            if not stalled_at:
                stalled_at.append(self.time)
                time.sleep(0.8)
            return step(self)

        def saved(self: InteractiveSession, *args: Any, **kwargs: Any) -> Any:
            saved_at.append(self.time)
            return demonstration(self, *args, **kwargs)

        monkeypatch.setattr(InteractiveSession, "step", stalled_step)
        monkeypatch.setattr(InteractiveSession, "demonstration", saved)
        while not stalled_at:
            time.sleep(0.001)
        time.sleep(0.6)
        out = sim.teach_stop(name="catch up")
        assert out["saved"]
        assert saved_at[0] >= stalled_at[0] + 0.55
        assert sim.teach_skipped_s == 0.0
    finally:
        sim.stop()
