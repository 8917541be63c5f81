"""The online learner: convergence on every manifold, the skill it makes, hand-over, checks."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from rpdmp import NotFittedError, OnlineSkill, Skill
from rpdmp import errors as fit_errors
from rpdmp.manifolds import UnitQuaternion
from rpdmp.online import HANDOVER_DECAY_PERIODS
from rpdmp.testing import (
    drilling_stiffness_cycle,
    realistic_recording,
    rotation_angle,
    rotation_matrix_cycle,
    spd_distance,
)

TWO_PI = 2.0 * math.pi
#: tolerances of the convergence checks (the bench measures the figures themselves)
PERIOD_TOL = 0.03
PHASE_RMS_TOL = 0.1
SHAPE_RATIO_TOL = 1.5
#: the hand-over's first step against the learned cycle's largest step at the control rate
JUMP_RATIO = 1.0


def _recording(seed: int = 0, n_cycles: int = 8):
    return realistic_recording(
        n_cycles,
        period=1.6,
        rate_wobble=0.10,
        noise=0.05,
        rest_s=0.0,
        approach_s=0.0,
        retreat_s=0.0,
        stiffness=True,
        seed=seed,
    )


def _feed_all(learner: OnlineSkill, rec, upto: int | None = None) -> np.ndarray:
    n = rec.t.size if upto is None else upto
    phases = np.full(n, np.nan)
    for i in range(n):
        st = learner.update(
            rec.t[i],
            position=rec.position[i],
            orientation=rec.orientation[i],
            stiffness=rec.stiffness[i],
        )
        phases[i] = st.phase
    return phases


@pytest.fixture(scope="module")
def pose_run():
    rec = _recording(seed=3)
    learner = OnlineSkill(period_guess=2.0 * rec.period)  # a guess off by a factor 2
    i5 = int(np.searchsorted(rec.phase, 5 * TWO_PI))
    phases = _feed_all(learner, rec, i5 + 1)
    return rec, learner, phases, i5


def test_period_and_phase_converge_from_a_guess_off_by_two(pose_run) -> None:
    rec, learner, phases, i5 = pose_run
    st = learner.status
    assert st.warm and st.cycles >= 4
    # the oscillator follows the wavering rate: its period against the true instantaneous one
    true_rate = (rec.phase[i5 + 1] - rec.phase[i5 - 1]) / (rec.t[i5 + 1] - rec.t[i5 - 1])
    assert abs(st.period - TWO_PI / true_rate) < PERIOD_TOL * TWO_PI / true_rate
    # phase over the 5th cycle, its constant offset removed (the learner's origin is its own)
    sel = np.arange(int(np.searchsorted(rec.phase, 4 * TWO_PI)), i5)
    diff = np.angle(np.exp(1j * (phases[sel] - rec.phase[sel])))
    err = np.angle(np.exp(1j * (diff - np.angle(np.mean(np.exp(1j * diff))))))
    assert float(np.sqrt(np.mean(err**2))) < PHASE_RMS_TOL
    assert np.isfinite(st.frequency_change) and st.frequency_change < 0.15
    assert set(st.cycle_error) == {"position", "orientation", "stiffness"}


def test_online_skill_matches_the_batch_fit_of_the_same_recording(pose_run) -> None:
    rec, learner, phases, i5 = pose_run
    online = learner.to_skill()
    sl = slice(0, i5 + 1)
    batch = Skill(n_basis=30).fit(
        rec.t[sl],
        position=rec.position[sl],
        orientation=rec.orientation[sl],
        stiffness=rec.stiffness[sl],
    )
    idx = np.arange(int(np.searchsorted(rec.phase, 3 * TWO_PI)), i5 + 1)
    bphase = batch.demo_phase_[idx]
    ok = np.isfinite(bphase)
    n = 1000
    bcyc = batch.rollout(n, dt=batch.period_ / n)
    ocyc = online.rollout(n, dt=online.period_ / n)
    data = {"position": rec.position, "orientation": rec.orientation, "stiffness": rec.stiffness}
    for name, values in data.items():
        b = fit_errors.channel_distance(
            name, values[idx][ok], fit_errors.interpolate_cycle(name, bcyc[name], bphase[ok])
        )
        o = fit_errors.channel_distance(
            name, values[idx], fit_errors.interpolate_cycle(name, ocyc[name], phases[idx])
        )
        assert o.mean() <= SHAPE_RATIO_TOL * b.mean(), name
    assert abs(online.period_ - batch.period_) < 0.05 * batch.period_


def test_skill_document_has_the_batch_layout_and_runs(pose_run) -> None:
    rec, learner, _, i5 = pose_run
    online = learner.to_skill()
    doc = online.to_dict()
    json.dumps(doc, allow_nan=False)  # plain JSON, no NaN
    sl = slice(0, i5 + 1)
    batch = Skill(n_basis=30).fit(rec.t[sl], position=rec.position[sl])
    assert set(batch.to_dict()) <= set(doc)
    assert doc["fit_report"]["period_source"] == "online"
    for name, chan in doc["channels"].items():
        assert set(chan) == set(batch.to_dict()["channels"]["position"]), name
    again = Skill.from_dict(json.loads(json.dumps(doc)))
    out = again.rollout(2 * round(again.period_ / 0.002), dt=0.002)
    assert out["position"].shape[1] == 3 and np.all(np.isfinite(out["stiffness"]))
    # the rollout repeats the learned cycle (it does not drift over two periods)
    k = round(again.period_ / 0.002)
    assert np.linalg.norm(out["position"][k] - out["position"][0]) < 0.01
    # and stays on the demonstration: within 1 cm of the recorded path
    d = np.linalg.norm(out["position"][:, None, :] - rec.position[None, ::5, :], axis=2)
    assert float(d.min(axis=1).max()) < 0.01


def _cycle_steps(skill, dt: float) -> dict[str, float]:
    """The learned cycle's largest per-step motion at the control rate, per channel (in the
    channel manifold's metric: m, rad on S^3 (half the rotation angle), affine-invariant)."""
    roll = skill.rollout(round(3 * skill.period_ / dt) + 1, dt=dt)
    out = {}
    for name, dmp in skill.channels_.items():
        out[name] = float(np.max(dmp.manifold.dist(roll[name][1:], roll[name][:-1])))
    return out


def _run_handover(learner, skill, hand, dt: float, periods: float = 2.0):
    ho = learner.hand_over(skill, **hand)
    ho.start_phase = ho.phase
    first = ho.values
    prev, steps, bounds = first, [], []
    for _ in range(round(periods * skill.period_ / dt)):
        before = {n: st.y.copy() for n, st in ho.state.channels.items()}
        ho.step(dt)
        cur = ho.values
        steps.append(
            {n: float(skill.channels_[n].manifold.dist(prev[n], cur[n])) for n in ho.offsets}
        )
        # the cycle's own step and the largest the decay may add to it
        bounds.append(
            {
                n: max(
                    float(skill.channels_[n].manifold.dist(before[n], ho.state.channels[n].y)),
                    ho.max_speed[n] * dt,
                )
                for n in ho.offsets
            }
        )
        prev = cur
    return ho, first, steps, bounds


def test_hand_over_starts_where_the_hand_is_without_a_jump(pose_run) -> None:
    rec, learner, _, i5 = pose_run
    skill = learner.to_skill()
    hand = {
        "position": rec.position[i5],
        "orientation": rec.orientation[i5],
        "stiffness": rec.stiffness[i5],
    }
    dt = 0.002
    ho, first, steps, bounds = _run_handover(learner, skill, hand, dt)
    # the first reference is the hand (no jump at t = 0), at the learner's phase
    np.testing.assert_allclose(first["position"], rec.position[i5], atol=1e-12)
    assert fit_errors.rotation_angle(first["orientation"], rec.orientation[i5]) < 1e-9
    k0 = fit_errors.channel_distance("stiffness", first["stiffness"][None], rec.stiffness[i5][None])
    assert float(k0[0]) < 1e-9
    assert ho.start_phase == pytest.approx(learner.phase)
    # the hand's noisy sample lies off the cycle: that offset has decayed to zero ...
    assert ho.progress == 1.0 and ho.weight == 0.0
    for name, st in ho.state.channels.items():
        np.testing.assert_allclose(ho.values[name], st.y)
    # ... and no step moved the reference more than the learned cycle's largest step (pose)
    largest = _cycle_steps(skill, dt)
    for name in ("position", "orientation"):
        worst = max(s[name] for s in steps)
        assert worst <= JUMP_RATIO * largest[name] * (1 + 1e-3), (name, worst / largest[name])
        assert steps[0][name] <= JUMP_RATIO * largest[name], name
    # (the decay keeps its steps to HANDOVER_STEP_MARGIN of the cycle's largest speed)
    # every step: at most the cycle's own step or its largest speed times dt (the bound the
    # decay is built to keep; exact on position and rotations, to first order on SPD)
    for s, b in zip(steps, bounds, strict=True):
        for name in ("position", "orientation"):
            assert s[name] <= b[name] * (1 + 1e-9) + 1e-12, name
        assert s["stiffness"] <= b["stiffness"] * (1 + 1e-3), "stiffness"
    assert max(s["stiffness"] for s in steps) <= JUMP_RATIO * largest["stiffness"] * (1 + 1e-3)


def test_hand_over_far_off_the_cycle_decays_slower_and_still_without_a_jump(pose_run) -> None:
    rec, learner, _, i5 = pose_run
    skill = learner.to_skill()
    off = np.array([0.03, -0.02, 0.01])  # the hand 3.7 cm off the cycle
    turn = UnitQuaternion().exp_coords(np.array([0.0, 0.2, 0.0]), rec.orientation[i5])
    hand = {"position": rec.position[i5] + off, "orientation": turn}
    dt = 0.002
    ho, first, steps, bounds = _run_handover(learner, skill, hand, dt, periods=4.0)
    np.testing.assert_allclose(first["position"], rec.position[i5] + off, atol=1e-12)
    # slower than the minimum: the offset is large
    assert ho.duration > HANDOVER_DECAY_PERIODS * skill.period_
    assert "stiffness" not in ho.offsets  # a channel not given has no offset
    assert ho.progress == 1.0
    largest = _cycle_steps(skill, dt)
    for name in ("position", "orientation"):
        worst = max(s[name] for s in steps)
        assert worst <= JUMP_RATIO * largest[name] * (1 + 1e-3), (name, worst / largest[name])
    for s, b in zip(steps, bounds, strict=True):
        assert s["position"] <= b["position"] * (1 + 1e-9) + 1e-12
        assert s["orientation"] <= b["orientation"] * (1 + 1e-9) + 1e-12


def test_rotation_matrices_and_so3(pose_run) -> None:
    n, period, cycles = 400, 1.2, 7
    rot = rotation_matrix_cycle(n, max_angle=0.6, seed=2)
    t = np.arange(n * cycles) * (period / n)
    learner = OnlineSkill(orientation="so3", period_guess=0.6)
    for i, ti in enumerate(t):
        st = learner.update(ti, orientation=rot[i % n])
    assert st.warm and abs(st.period - period) < 0.01 * period
    assert st.steady, st.describe()
    skill = learner.to_skill()
    assert skill.to_dict()["channels"]["orientation"]["manifold"] == {"type": "SO3"}
    cyc = learner.cycle(TWO_PI * np.arange(n) / n)["orientation"]
    # the learned cycle passes through every sample of the cycle (within 0.01 rad)
    gap = rotation_angle(cyc[:, None], rot[None, :]).min(axis=0)
    assert float(gap.max()) < 0.01


def test_stiffness_alone_on_spd() -> None:
    n, period, cycles = 300, 2.0, 7
    k = drilling_stiffness_cycle(n)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.9, 1.1, n * cycles)) * (period / n)  # jittered time stamps
    learner = OnlineSkill(period_guess=4.0)
    for i, ti in enumerate(t):
        st = learner.update(ti, stiffness=k[i % n])
    # the stiff axis turns by pi per turn: the profile repeats twice per turn of the handle
    # (time stamps jitter by 10 % per sample: the cycles' durations average it out)
    assert st.warm and abs(learner.skill_period() - period / 2) < 0.01 * period / 2
    cyc = learner.cycle(TWO_PI * np.arange(n) / n)["stiffness"]
    gap = spd_distance(cyc[:, None], k[None, :]).min(axis=0)
    assert float(gap.max()) < 0.05
    skill = learner.to_skill()
    roll = skill.rollout(n, dt=skill.period_ / n)["stiffness"]
    assert np.all(np.linalg.eigvalsh(roll)[:, 0] > 0)


def test_channels_missing_from_some_samples_and_a_pause() -> None:
    rec = _recording(seed=1, n_cycles=7)
    learner = OnlineSkill(period_guess=1.0)
    for i in range(rec.t.size):
        # stiffness at a quarter of the pose rate; a 1 s pause after 4 cycles
        t = rec.t[i] + (1.0 if rec.t[i] > 4 * rec.period else 0.0)
        k = rec.stiffness[i] if i % 4 == 0 else None
        st = learner.update(
            t, position=rec.position[i], orientation=rec.orientation[i], stiffness=k
        )
    assert st.warm and st.cycles >= 5
    assert abs(st.period - rec.period) < 0.15 * rec.period
    skill = learner.to_skill()
    assert set(skill.channels_) == {"position", "orientation", "stiffness"}


def test_the_learner_waits_while_the_person_holds_the_hand_still() -> None:
    """Circles dragged in free space until the learner has the period, then the person holds
    still for 4 s (as before pressing Stop): the online skill keeps the period it had, and
    picks the motion up again when the drag moves."""
    from app.sim.teaching import InteractiveSession
    from app.sim.world import DT

    period, radius = 1.5, 0.05
    session = InteractiveSession("free")
    try:
        centre = session.world.robot.read().position.copy()
        q = session.guide.drag_orientation.copy()

        def circle(t: float) -> np.ndarray:
            a = TWO_PI * t / period
            ramp = min(1.0, t / 0.5)
            return centre + ramp * radius * np.array([math.cos(a) - 1.0, math.sin(a), 0.0])

        t = 0.0
        for _ in range(int(7 * period / DT)):
            if round(t / DT) % 20 == 0:  # a drag every 20 ms
                session.drag(circle(t), q)
            assert session.step()
            t += DT
        learner = session.online.learner
        before = learner.status.period
        assert learner.warm and before == pytest.approx(period, rel=0.05)
        n = learner.status.n_samples
        for _ in range(int(4.0 / DT)):  # held still: no drag moves
            assert session.step()
        assert learner.status.n_samples - n < 0.5 / DT / session.session.every
        assert learner.status.period == pytest.approx(before, rel=0.02)
        for _ in range(int(3 * period / DT)):
            if round(t / DT) % 20 == 0:
                session.drag(circle(t), q)
            assert session.step()
            t += DT
        assert learner.status.period == pytest.approx(period, rel=0.05)
    finally:
        session.close()


def test_status_in_words_and_before_the_warm_start() -> None:
    learner = OnlineSkill()
    st = learner.update(0.0, position=[0.5, 0.0, 0.4])
    assert not st.warm and math.isnan(st.period) and "period" in st.describe()
    with pytest.raises(NotFittedError, match="no period yet"):
        learner.to_skill()
    rec = _recording(seed=2, n_cycles=8)
    learner = OnlineSkill()
    for i in range(rec.t.size):
        st = learner.update(rec.t[i], position=rec.position[i])
    words = st.describe("turns")
    assert words.startswith(f"{st.cycles} turns, ") and " s each, " in words
    assert st.steady and words.endswith("steady")
    d = st.to_dict()
    assert d["steady"] is True and d["summary"] == st.describe()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position": [0.0, float("nan"), 0.0]}, "position: contains NaN"),
        ({"position": [0.0, 0.0]}, r"position: expected shape \(3,\)"),
        ({"orientation": [1.0, 0.1, 0.0, 0.0]}, "orientation: quaternion is not unit"),
        ({"orientation": np.eye(3) * 2.0}, "orientation: not a rotation matrix"),
        ({"stiffness": [[1.0, 2.0], [0.0, 1.0]]}, "stiffness: matrix is not symmetric"),
        ({"stiffness": np.eye(4)}, r"stiffness: expected shape \(3, 3\) or \(2, 2\)"),
        ({"stiffness": -np.eye(3)}, "stiffness: matrix is not positive definite"),
        ({}, "channels: give at least one"),
    ],
)
def test_bad_samples_are_refused(kwargs, match) -> None:
    learner = OnlineSkill()
    with pytest.raises(ValueError, match=match):
        learner.update(0.0, **kwargs)


def test_time_must_increase_and_channels_are_fixed_after_the_warm_start(pose_run) -> None:
    learner = OnlineSkill()
    learner.update(1.0, position=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"t: 1\.0 is not after"):
        learner.update(1.0, position=[0.0, 0.0, 0.0])
    rec = _recording(seed=4, n_cycles=4)
    learner = OnlineSkill()
    for i in range(rec.t.size):
        learner.update(rec.t[i], position=rec.position[i])
    assert learner.warm
    with pytest.raises(ValueError, match="orientation: this channel was not in the samples"):
        learner.update(rec.t[-1] + 0.01, orientation=rec.orientation[-1])
    with pytest.raises(ValueError, match="period_guess: must be > 0"):
        OnlineSkill(period_guess=0.0)
    with pytest.raises(ValueError, match="orientation: expected one of"):
        OnlineSkill(orientation="euler")


# ---------------------------------------------------------------------- in the studio
@pytest.fixture
def sim_client(tmp_path):
    from app.store import DemoStore
    from tests.conftest import sim_router_client

    store = DemoStore(tmp_path / "recordings")
    with sim_router_client(store) as c:
        yield c, store


def test_handover_routes_refuse_until_the_period_is_steady(sim_client) -> None:
    client, _ = sim_client
    r = client.post("/api/teach/handover")
    assert r.status_code == 409 and "no teaching session" in r.json()["detail"]
    assert client.post("/api/teach/start", json={"scene": "free"}).status_code == 200
    state = client.get("/api/sim/state").json()
    target = np.asarray(state["drag_target"]["position"]) + np.array([0.01, 0.0, 0.0])
    body = {"position": target.tolist(), "orientation": state["drag_target"]["orientation"]}
    assert client.post("/api/teach/target", json=body).status_code == 200  # the person's drag
    r = client.post("/api/teach/handover")
    assert r.status_code == 409
    assert r.json()["detail"].startswith("cannot hand over: not yet")
    r = client.post("/api/teach/handover", json={"stiffness": "stiff"})
    assert r.status_code == 422 and "stiffness" in json.dumps(r.json()["detail"])
    r = client.post("/api/teach/handover", json={"stiffness": "learned"})
    assert r.status_code == 409  # a valid choice, still not steady
    r = client.post("/api/teach/takeback")
    assert r.status_code == 409 and "not running the skill" in r.json()["detail"]
    deadline = time.monotonic() + 20.0
    state = client.get("/api/sim/state").json()
    while "online" not in state or state.get("time", 0.0) < 1.0:
        assert time.monotonic() < deadline
        time.sleep(0.05)
        state = client.get("/api/sim/state").json()
    online = state["online"]
    assert online["handover_ready"] is False and online["handed_over"] is False
    assert online["handover_stiffness"] == "table"  # a refused hand-over changes nothing
    assert "period" in online["summary"]
    r = client.post("/api/teach/stop", json={"name": "short"})
    assert r.status_code == 200, r.text
    assert r.json()["online_model"] is None  # no period yet: no online skill to save


@pytest.mark.slow
def test_drill_hand_over_after_four_turns_then_take_back() -> None:
    from app.sim.online import run_scripted_handover

    out = run_scripted_handover("drill", 4, 5, seed=0)
    rep = out["report"]
    assert rep["taught_cycles"] >= 4
    assert rep["robot_cycles"] >= 5.0  # the robot turned the wheel five more times
    assert rep["deviation_max_m"] < 0.010  # within 10 mm of the last demonstrated cycle
    assert rep["handover_start_m"] < 0.002  # the first reference is where the hand was
    (handover,) = rep["handovers"]
    assert handover["end_s"] > handover["start_s"]  # taken back
    assert rep["learner_samples_after_takeback"] > 0  # and the learner went on
    demo = out["demo"]
    assert demo.duration_s > handover["end_s"] - 0.1  # the recording holds all of it
    doc = out["skill"].to_dict()
    assert Skill.from_dict(json.loads(json.dumps(doc))).period_ == pytest.approx(rep["period_s"])


@pytest.mark.slow
def test_saw_hand_over_follows_the_taught_stroke_with_the_hands_stiffness() -> None:
    """The partner pulls with 20 N for half its own cycle, whatever the stroke's phase: handed
    over with ``stiffness="taught"`` (the person's hand's, 2000 N/m, which held the taught
    stroke) the robot never yields and stays on the taught stroke."""
    from app.sim.online import run_scripted_handover

    rep = run_scripted_handover("saw", 4, 3, seed=1, stiffness="taught")["report"]
    assert rep["stiffness"] == "taught"
    assert rep["robot_cycles"] >= 3.0
    assert rep["deviation_max_m"] < 0.015  # the hand's 2000 N/m give 10 mm under 20 N
    assert rep["deviation_mean_m"] < 0.004
    assert rep["handover_start_m"] < 0.002


@pytest.mark.slow
def test_saw_hand_over_yields_to_the_partner_as_the_table_says_and_strokes_go_on() -> None:
    """The default saw hand-over looks the state-to-action table up on the saw's live state:
    along the saw the robot is compliant (the table's minimum) while the saw goes toward the
    partner and stiff while it comes back, and the strokes go on at the taught period."""
    from app.sim.online import run_scripted_handover
    from rpdmp.collaboration import CollaborationTable

    table = CollaborationTable.default()
    out = run_scripted_handover("saw", 4, 5, seed=0)
    rep = out["report"]
    assert rep["stiffness"] == "table"
    saw = rep["saw"]
    # the strokes go on: whole strokes after the hand-over, at the taught period, not smaller
    assert saw["robot_strokes"] >= 4
    assert saw["robot_period_s"] == pytest.approx(saw["taught_period_s"], rel=0.1)
    assert saw["robot_amplitude_m"] >= saw["taught_amplitude_m"]
    assert saw["travel_max_m"] < 0.4  # within the guide
    # the stiffness along the saw: the table's compliant half and its stiff half
    assert saw["k_toward_partner"] < table.min_stiffness * 2.0
    assert saw["k_toward_robot"] > 0.5 * table.max_stiffness
    assert saw["k_partner_pulling"] < 0.3 * saw["k_partner_not_pulling"]
    # every step of the robot's run had the table's stiffness along the saw, within its bounds
    k_u, robot = out["saw_trace"][:, 2], out["saw_trace"][:, 4]
    run = robot == 1.0
    assert run.sum() > 4000
    assert np.all(k_u[run] >= table.min_stiffness - 1e-9)
    assert np.all(k_u[run] <= table.max_stiffness + 1e-9)
    assert rep["handover_start_m"] < 0.002


@pytest.mark.parametrize("side", ["R", "L"])
def test_online_period_on_the_wheelchair_hands_follows_the_strokes(
    side: str, caplog: pytest.LogCaptureFixture
) -> None:
    """Recorded wheelchair propulsion (70 Hz, marker gaps): after every cycle the online period
    is within a few percent of the last two strokes (counted without the library), and the
    oscillator's frequency swinging within a stroke does not restart the learner."""
    import logging

    from tests import wheelchair

    if not wheelchair.PATH.is_file():
        pytest.fail(f"{wheelchair.PATH}: the shared data set is missing (set RPDMP_SHARED_DATA)")
    hand = wheelchair.hand(side)
    strokes = wheelchair.strokes(hand.t, hand.position)
    intervals = np.diff(strokes)
    lrn = OnlineSkill(period_guess=2.0)
    errors, last = [], 0
    with caplog.at_level(logging.INFO, logger="rpdmp.online"):
        for i, t in enumerate(hand.t):
            p, q = hand.position[i], hand.orientation[i]
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                continue  # a marker missing: the learner sees a gap
            st = lrn.update(float(t), position=p, orientation=q)
            if st.warm and st.cycles != last:
                last = st.cycles
                local = float(np.mean(intervals[strokes[1:] <= t][-2:]))
                errors.append(lrn.skill_period() / local - 1.0)
    assert last >= len(strokes) - 3  # every stroke after the warm start counted
    assert not [r for r in caplog.records if "restarting" in r.getMessage()]
    assert float(np.sqrt(np.mean(np.square(errors)))) < 0.02
    assert float(np.max(np.abs(errors))) < 0.05
