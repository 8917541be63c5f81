"""Headless runs of the simulated tasks: scripted teaching, impedance replay, robustness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.demo import Demonstration
from app.sim.reports import ReplayReport
from app.sim.scenes import DrillScene, SawScene
from app.sim.tasks import (
    REPLAY_DT,
    RunHooks,
    drill_progress,
    replay_skill,
    saw_progress,
    saw_report,
    teach_scripted,
)
from app.sim.world import World
from rpdmp import Skill
from tests.conftest import half_done_drill_report


def fit(demo: Demonstration, n_basis: int = 30) -> Skill:
    """The skill as the studio fits it (period estimated from all channels)."""
    return Skill(n_basis=n_basis).fit(
        demo.t, position=demo.position, orientation=demo.orientation, stiffness=demo.stiffness
    )


@pytest.fixture(scope="module")
def drill_demo() -> Demonstration:
    return teach_scripted("drill", 3, seed=1)


@pytest.fixture(scope="module")
def drill_skill(drill_demo: Demonstration) -> Skill:
    return fit(drill_demo)


def wheel_geometry() -> tuple[np.ndarray, np.ndarray, float]:
    with World("drill") as world:
        scene = world.scene
        assert isinstance(scene, DrillScene)
        hub = scene.center - scene.params.handle_offset * scene.axis
        return hub, scene.axis, scene.params.radius


def test_scripted_drill_teaching_records_a_demo_that_fits(drill_demo: Demonstration) -> None:
    d = drill_demo
    assert d.scene == "drill" and d.source == "simulator"
    dt = np.diff(d.t)
    assert d.t[0] == 0.0 and np.all(dt > 0) and dt.max() <= 0.01  # >= 100 Hz
    assert np.allclose(np.linalg.norm(d.orientation, axis=1), 1.0, atol=1e-9)
    # the hand stayed on the knob: every sample on the crank circle within 5 mm
    hub, axis, radius = wheel_geometry()
    rel = d.position - hub
    radial = rel - np.outer(rel @ axis, axis)
    assert np.abs(np.linalg.norm(radial, axis=1) - radius).max() < 0.005
    assert float(d.metadata["sim_wheel_turns"]) >= 3.0
    # stiffness profile: eigenvalues k_min, k_max, k_max at every sample
    assert d.stiffness is not None and d.stiffness.shape == (d.n_samples, 3, 3)
    eig = np.linalg.eigvalsh(d.stiffness)
    assert np.allclose(eig, [300.0, 3000.0, 3000.0], rtol=1e-6)
    assert d.joint_positions is not None and d.joint_positions.shape == (d.n_samples, 9)
    skill = fit(d)
    # the scripted teacher turns the wheel once per ~2.3-2.7 s (rate wobble of about 10%)
    assert 2.0 < skill.period_ < 3.1
    assert skill.fit_report_["n_cycles"] in range(2, 10)


def test_drill_replay_tracks_and_turns_the_wheel(drill_skill: Skill) -> None:
    demo, rep = replay_skill(drill_skill, "drill", 2)
    assert rep["status"] == "completed", rep["reason"]
    assert rep["mean_position_error_m"] <= 0.005
    assert rep["mean_orientation_error_deg"] <= 1.0
    assert rep["all_turns_completed"]
    assert rep["wheel_turns"] == pytest.approx(rep["commanded_turns"], abs=0.03)
    assert rep["commanded_turns"] == pytest.approx(2.0, abs=0.05)
    # the executed demo starts at phase 0 and is sampled like the rollout: sample by sample
    n = demo.n_samples
    assert n == round(2 * drill_skill.period_ / REPLAY_DT)
    assert np.allclose(np.diff(demo.t), REPLAY_DT)
    ref = drill_skill.rollout(n, dt=REPLAY_DT)
    err = np.linalg.norm(demo.position - ref["position"], axis=1)
    assert err.mean() == pytest.approx(rep["mean_position_error_m"], rel=1e-6)
    assert err[0] < 1e-3


@pytest.fixture(scope="module")
def reversed_drill_skill(drill_demo: Demonstration) -> Skill:
    """The drill taught the other way round: the same recording played backwards."""
    d = drill_demo
    assert d.stiffness is not None
    return Skill(n_basis=30).fit(
        d.t,
        position=d.position[::-1].copy(),
        orientation=d.orientation[::-1].copy(),
        stiffness=d.stiffness[::-1].copy(),
    )


@pytest.mark.parametrize(("which", "sign"), [("forward", 1.0), ("reversed", -1.0)])
def test_drill_skills_taught_either_way_round_report_signed_turns(
    drill_skill: Skill, reversed_drill_skill: Skill, which: str, sign: float
) -> None:
    skill = drill_skill if which == "forward" else reversed_drill_skill
    _, rep = replay_skill(skill, "drill", 2)
    assert rep["status"] == "completed", rep["reason"]
    assert rep["commanded_turns"] == pytest.approx(2.0 * sign, abs=0.05)
    assert rep["wheel_turns"] == pytest.approx(rep["commanded_turns"], abs=0.05)
    task = rep["task"]
    assert task["unit"] == "turns" and task["completed"]
    assert task["done"] * sign > 1.9 and rep["fraction_done"] >= 0.97
    assert rep["all_turns_completed"]
    words = {line["key"]: line["text"] for line in rep["lines"]}
    assert words["task"].endswith("turns (100 %)") or words["task"].endswith("turns (99 %)")
    assert words["task"].startswith("+" if sign > 0 else "-")


def test_a_replay_stopped_half_way_is_task_not_done_with_its_fraction(
    reversed_drill_skill: Skill,
) -> None:
    skill = reversed_drill_skill
    steps = [0]

    def half_way() -> bool:  # polled every 10 steps of 1 ms
        steps[0] += 10
        return steps[0] * 1e-3 >= skill.period_

    demo, rep = replay_skill(skill, "drill", 2, hooks=RunHooks(should_stop=half_way))
    assert rep["status"] == "task_not_done"
    assert rep["reason"].startswith("stopped on request after")
    # all the commanded turns count, not only those of the part that ran
    assert rep["commanded_turns"] == pytest.approx(-2.0, abs=0.05)
    assert rep["wheel_turns"] == pytest.approx(-1.0, abs=0.1)
    assert rep["fraction_done"] == pytest.approx(0.5, abs=0.05)
    assert not rep["all_turns_completed"] and not rep["task"]["completed"]
    assert "of the -2.00 turns commanded done (5" in rep["reason"] or "(4" in rep["reason"]
    assert demo.n_samples == pytest.approx(skill.period_ / REPLAY_DT, rel=0.02)


def test_turns_the_wrong_way_or_half_done_are_not_done() -> None:
    # the report a person saw: -1.49 of -3 commanded turns, reported as all done
    half = drill_progress(-1.49, -3.0)
    assert not half.completed and half.fraction_done == pytest.approx(0.497, abs=1e-3)
    assert "-1.49 of the -3.00 turns commanded (50 %)" in half.note
    wrong = drill_progress(1.5, -3.0)
    assert not wrong.completed and wrong.fraction_done == 0.0
    assert "the other way" in wrong.note
    assert drill_progress(-2.95, -3.0).completed
    assert not drill_progress(-3.0, -3.0, held=False).completed
    rep = half_done_drill_report(dt=REPLAY_DT)
    words = {line["key"]: line["text"] for line in rep["lines"]}
    assert words["task"] == "-1.49 of -3.00 turns (50 %)"
    assert words["all_turns_completed"] == "no"
    assert words["status"] == "task not done"


def shifted_skill(skill: Skill, offset: np.ndarray, scale: float = 1.0) -> Skill:
    """The same skill with its position channel moved (and its forcing scaled)."""
    d = skill.to_dict()
    clone = Skill.from_dict(d)
    pos = clone.channels_["position"]
    pos.goal_ = pos.goal_ + offset
    pos.y0_ = pos.y0_ + offset
    pos.weights_ = pos.weights_ * scale
    return clone


@pytest.mark.parametrize(
    ("offset", "scale"),
    [
        (np.array([1.5, 0.0, 0.0]), 1.0),  # out of reach
        (np.array([0.0, 0.0, -0.6]), 1.0),  # under the table
        (np.zeros(3), 40.0),  # a wild amplitude
    ],
)
def test_bad_models_stop_with_a_status_not_an_exception(
    drill_skill: Skill, offset: np.ndarray, scale: float
) -> None:
    demo, rep = replay_skill(shifted_skill(drill_skill, offset, scale), "drill", 1)
    # none of them drills: never reported as completed
    assert rep["status"] in {"task_not_done", "tracking_lost", "runaway", "nan"}
    assert rep["reason"]
    assert not rep["all_turns_completed"]
    assert np.all(np.isfinite(demo.position))
    assert rep["max_position_error_m"] > 0.05  # the report shows the failure


def test_non_finite_model_is_refused_with_a_status(drill_skill: Skill) -> None:
    bad = shifted_skill(drill_skill, np.zeros(3))
    bad.channels_["position"].weights_[:] = np.inf
    demo, rep = replay_skill(bad, "drill", 1)
    assert rep["status"] == "invalid_reference"
    assert "NaN" in rep["reason"] or "infinite" in rep["reason"]
    assert demo.n_samples == 0


def test_unknown_scene_and_bad_periods_raise_value_errors(drill_skill: Skill) -> None:
    with pytest.raises(
        ValueError,
        match=r"scene: unknown scene 'lathe'; expected one of \['drill', 'saw', 'free'\]",
    ):
        teach_scripted("lathe", 2)
    with pytest.raises(ValueError, match="periods"):
        teach_scripted("drill", 0)
    with pytest.raises(ValueError, match="periods"):
        replay_skill(drill_skill, "drill", 2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="scene: unknown scene"):
        replay_skill(drill_skill, "Drill", 1)
    slow = Skill.from_dict({**drill_skill.to_dict()})
    slow.period_ = 1000.0
    with pytest.raises(ValueError, match="exceed the 600 s limit"):
        replay_skill(slow, "drill", 3)


def test_quaternion_order_conversions_round_trip() -> None:
    from app.quaternions import wxyz_from_xyzw, xyzw_from_wxyz

    q = np.array([math.cos(0.3), math.sin(0.3), 0.0, 0.0])  # w first: rotation about x
    xyzw = xyzw_from_wxyz(q)
    assert np.allclose(xyzw, [math.sin(0.3), 0.0, 0.0, math.cos(0.3)])
    assert np.allclose(wxyz_from_xyzw(xyzw), q)


# ---------------------------------------------------------------------- sawing
def saw_positions(demo: Demonstration) -> np.ndarray:
    with World("saw") as world:
        scene = world.scene
        assert isinstance(scene, SawScene)
        origin, axis = scene.origin, scene.axis
    return np.asarray((demo.position - origin) @ axis)


@pytest.fixture(scope="module")
def saw_demo() -> Demonstration:
    return teach_scripted("saw", 5, seed=2)


def test_sawing_with_the_table_is_a_steady_stroke_with_spd_stiffness(
    saw_demo: Demonstration,
) -> None:
    d = saw_demo
    assert d.stiffness is not None and d.stiffness.shape == (d.n_samples, 3, 3)
    rep = saw_report(saw_positions(d), np.zeros(1), float(d.t[1] - d.t[0]), d.stiffness)
    assert rep["all_stiffness_spd"]
    assert 1 <= rep["steady_from_cycle"] <= 3
    assert 0.1 < rep["stroke_amplitude_m"] < 0.4
    assert rep["period_measured_s"] == pytest.approx(2.0, rel=0.1)  # partner at 0.5 Hz
    # the task frame is rotated 45 deg: the stiffness is not diagonal in the base frame
    assert np.abs(d.stiffness[:, 0, 1]).max() > 100.0
    # compliant while the saw travels to the partner, stiff when it comes back
    v = np.gradient(saw_positions(d), d.t)
    u = np.array([math.sqrt(0.5), math.sqrt(0.5), 0.0])
    k_axis = np.einsum("i,tij,j->t", u, d.stiffness, u)
    assert np.median(k_axis[v > 0.05]) < np.median(k_axis[v < -0.05])


def test_replaying_the_learned_stiffness_keeps_the_stroke(saw_demo: Demonstration) -> None:
    d = saw_demo
    assert d.stiffness is not None
    rep_table = saw_report(saw_positions(d), np.zeros(1), float(d.t[1] - d.t[0]), d.stiffness)
    skill = fit(d)
    assert skill.period_ == pytest.approx(2.0, rel=0.1)
    _, rep = replay_skill(skill, "saw", 5)  # the first stroke is a start-up transient
    assert rep["status"] == "completed", rep["reason"]
    assert rep["stiffness_source"] == "skill"
    assert rep["all_stiffness_spd"]
    assert rep["stroke_amplitude_m"] == pytest.approx(rep_table["stroke_amplitude_m"], rel=0.1)
    assert rep["max_partner_force_n"] > 0.0
    # strokes: the saw travelled nearly all the commanded strokes (the first starts from rest)
    assert rep["commanded_strokes"] == pytest.approx(5.0, abs=0.1)
    assert 4.5 <= rep["strokes_done"] <= 5.1 and rep["task"]["completed"]
    assert rep["task"]["unit"] == "strokes"


def test_a_saw_that_makes_half_its_strokes_is_not_done() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 10.0, REPLAY_DT)
    reference = 0.12 * np.sin(2.0 * math.pi * t / 2.0)
    executed = np.where(t < 5.0, reference, reference[np.searchsorted(t, 5.0)])
    executed = executed + 0.0005 * rng.standard_normal(len(t))
    progress, figures = saw_progress(executed, reference, 5)
    assert figures["commanded_strokes"] == pytest.approx(5.0, abs=0.05)
    assert progress.done == pytest.approx(2.5, abs=0.3)
    assert not progress.completed and progress.fraction_done == pytest.approx(0.5, abs=0.06)
    assert "strokes commanded" in progress.note
    full, _ = saw_progress(reference, reference, 5)
    assert full.completed and full.fraction_done == pytest.approx(1.0)


def test_a_saw_report_without_a_full_cycle_has_no_steady_cycle() -> None:
    rep = saw_report(np.linspace(0.0, 0.1, 50), np.zeros(50), REPLAY_DT, np.zeros((0, 3, 3)))
    assert rep["steady_from_cycle"] is None
    lines = ReplayReport(scene="saw", periods=1, period_s=2.0, dt=REPLAY_DT, **rep).as_dict()
    assert all("steady" not in line["label"].lower() for line in lines["lines"])


def test_stroke_cycles_measure_a_noisy_stroke() -> None:
    from app.sim.metrics import stroke_cycles

    rng = np.random.default_rng(5)
    dt = 0.004
    t = np.arange(0.0, 9.0, dt)
    s = 0.12 * np.sin(2.0 * math.pi * t / 1.8) + 0.002 * rng.standard_normal(len(t))
    strokes, periods = stroke_cycles(s, dt)
    assert len(strokes) == 4
    assert np.allclose(strokes, 0.24, atol=0.01)
    assert np.allclose(periods, 1.8, atol=0.02)


def test_run_guard_names_what_went_wrong() -> None:
    from app.sim.robot import RobotState
    from app.sim.world import RunGuard

    def state(qd: float) -> RobotState:
        z = np.zeros(3)
        return RobotState(np.zeros(9), np.full(9, qd), z, np.array([1.0, 0, 0, 0]), z, z)

    guard = RunGuard()
    assert guard.check(state(0.1), np.zeros(9), 0.01, 1e-3)
    assert not guard.check(state(float("nan")), np.zeros(9), 0.0, 1e-3)
    assert guard.status == "nan" and "NaN" in guard.reason
    guard = RunGuard()
    assert not guard.check(state(9.0), np.zeros(9), 0.0, 1e-3)
    assert guard.status == "runaway" and "joint 1" in guard.reason
    guard = RunGuard(lost_error=0.3, lost_time=0.5)
    for _ in range(499):
        assert guard.check(state(0.0), np.zeros(9), 0.5, 1e-3)
    assert not guard.check(state(0.0), np.zeros(9), 0.5, 1e-3)
    assert guard.status == "tracking_lost"


def test_a_short_sawing_demo_whose_last_stroke_runs_into_the_end_is_fitted() -> None:
    """Four taught strokes with the partner (0.5 Hz): the last stroke's boundary lies past the
    motion's end, so that stroke is left out rather than given a phase the recording does not
    have (a fit once failed here with NaN in the mean cycle)."""
    demo = teach_scripted("saw", 4, seed=0)
    skill = Skill().fit(
        demo.t, position=demo.position, orientation=demo.orientation, stiffness=demo.stiffness
    )
    report = skill.fit_report_
    assert report["n_cycles"] >= 2
    assert skill.period_ == pytest.approx(2.0, rel=0.05)
    assert report["span"]["end_s"] <= float(demo.t[-1] - demo.t[0]) + 1e-9
    for channel in ("position", "orientation", "stiffness"):
        assert np.all(np.isfinite(skill.rollout(500, dt=0.004)[channel]))
