"""Teaching as a person does it: drags through the API, live feedback, limits, scene checks."""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import app.sim.service as service_module
import app.sim.teaching as teaching_module
from app.cli import main as cli_main
from app.fitting import rollout_demo
from app.sim.guide import CrankGuide, SlideGuide
from app.sim.scenes import DrillScene, SawScene
from app.sim.tasks import replay_skill
from app.sim.teaching import InteractiveSession
from app.sim.world import DT
from app.store import DemoStore
from rpdmp import Skill
from tests.conftest import sim_router_client


@pytest.fixture
def store(tmp_path: Path) -> DemoStore:
    return DemoStore(tmp_path / "recordings")


@pytest.fixture
def client(store: DemoStore) -> Iterator[TestClient]:
    with sim_router_client(store) as c:
        yield c


def wait_for(client: TestClient, ok: Any, timeout: float = 20.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    state: dict[str, Any] = client.get("/api/sim/state").json()
    while not ok(state):
        assert time.monotonic() < deadline, f"timed out; last state: {state.get('status')}"
        time.sleep(0.05)
        state = client.get("/api/sim/state").json()
    return state


def nudge(client: TestClient, dx: float = 0.01) -> dict[str, Any]:
    """The person drags the free hand ``dx`` m along x from its target (input to the session)."""
    state = client.get("/api/sim/state").json()
    p = np.asarray(state["drag_target"]["position"]) + np.array([dx, 0.0, 0.0])
    body = {"position": p.tolist(), "orientation": state["drag_target"]["orientation"]}
    r = client.post("/api/teach/target", json=body)
    assert r.status_code == 200, r.text
    out: dict[str, Any] = r.json()
    return out


def wipe_skill() -> Skill:
    """A small horizontal circle in free space: a motion that turns no handwheel."""
    t = np.arange(0.0, 2.0, 0.004)
    ph = 2.0 * math.pi * t / 1.0
    pos = np.stack([0.4 + 0.03 * np.cos(ph), 0.3 + 0.03 * np.sin(ph), 0.5 + 0 * ph], axis=1)
    quat = np.tile([0.0, 1.0, 0.0, 0.0], (len(t), 1))
    return Skill(n_basis=15).fit(t, position=pos, orientation=quat, period=1.0)


def test_a_drag_around_the_wheel_turns_it(client: TestClient) -> None:
    r = client.post("/api/teach/start", json={"scene": "drill"})
    assert r.status_code == 200, r.text
    start = r.json()
    assert start["guide"].startswith("drag around the wheel")
    geo = start["scene_geometry"]
    axis, e1, e2 = (np.array(geo[k]) for k in ("axis", "e1", "e2"))
    hub = np.array(geo["center"]) - geo["handle_offset"] * axis
    a0 = start["scene_state"]["wheel_angle"]
    quat = start["ee_orientation"]
    # a person drags the gizmo once around the wheel, well off the knob (15 cm from the hub,
    # 4 cm in front of it), with a wobbly hand, in about 3 s at 30 targets per second
    rng = np.random.default_rng(4)
    n = 60
    for i in range(1, n + 1):
        a = a0 + 2.0 * math.pi * i / n
        radius = 0.15 + 0.02 * math.sin(5.0 * a)
        p = hub + radius * (math.cos(a) * e1 + math.sin(a) * e2) - 0.04 * axis
        p = p + rng.normal(0.0, 0.003, 3)
        r = client.post("/api/teach/target", json={"position": p.tolist(), "orientation": quat})
        assert r.status_code == 200, r.text
        time.sleep(0.03)
    assert r.json()["asked_turns"] == pytest.approx(1.0, abs=0.01)
    state = wait_for(client, lambda s: s.get("scene_state", {}).get("wheel_turns", 0) > 0.97)
    state = wait_for(client, lambda s: s.get("hand_error_m", 1.0) < 0.005)
    assert state["scene_state"]["wheel_turns"] == pytest.approx(1.0, abs=0.05)
    assert state["following"] and state["blocked"] == []
    # the hand stayed on the knob
    assert np.linalg.norm(state["grip_force"]) < 30.0
    r = client.post("/api/teach/stop", json={"name": "one turn"})
    assert r.status_code == 200, r.text
    assert r.json()["message"].startswith(f"saved demo {r.json()['id']} (one turn): ")


def test_pulling_off_the_knob_is_shown_as_the_grip_holding_the_hand() -> None:
    session = InteractiveSession("drill")
    try:
        scene = session.world.scene
        assert isinstance(scene, DrillScene) and isinstance(session.guide, CrankGuide)
        # the drill guide keeps the hand target on the knob's circle whatever the drag says;
        # a hand target forced off it (as a person's raw pull would be) is held by the grip
        st = session.world.robot.read()
        pull = st.position - 0.03 * scene.axis
        for _ in range(300):
            session.session.step(pull, st.orientation)
        kinds = [b["kind"] for b in session.blocks()]
        assert "grip" in kinds
        message = next(b["message"] for b in session.blocks() if b["kind"] == "grip")
        assert message.startswith("the knob holds the hand back (")
    finally:
        session.close()


def test_the_saw_follows_the_drag_along_its_guide_only() -> None:
    session = InteractiveSession("saw")
    try:
        scene = session.world.scene
        assert isinstance(scene, SawScene) and isinstance(session.guide, SlideGuide)
        s0 = scene.slide()[0]
        st = session.world.robot.read()
        side = np.cross([0.0, 0.0, 1.0], scene.axis)
        # 10 cm along the guide and 10 cm sideways: only the first moves the saw
        session.drag(st.position + 0.10 * scene.axis + 0.10 * side, st.orientation)
        for _ in range(1500):
            session.step()
        moved = scene.slide()[0] - s0
        assert moved == pytest.approx(0.10, abs=0.02)
        hand = session.world.robot.read().position
        off_axis = (hand - scene.origin) - ((hand - scene.origin) @ scene.axis) * scene.axis
        assert np.linalg.norm(off_axis) < 0.02
    finally:
        session.close()


def test_free_space_cycles_are_recognised_with_their_period() -> None:
    session = InteractiveSession("free")
    try:
        p0, q0 = session.hand_target
        period = 1.2
        n = int(4.0 * period / DT)
        for k in range(n):
            if k % 20 == 0:  # a mouse: a new target every 20 ms
                ph = 2.0 * math.pi * k * DT / period
                p = p0 + np.array([0.08 * (math.cos(ph) - 1.0), 0.05 * math.sin(ph), 0.0])
                session.drag(p, q0)
            assert session.step()
        session.update_cycles()
        fb = session.feedback()
        assert fb["cycles"] >= 3 and fb["ready_to_fit"]
        assert fb["period_s"] == pytest.approx(period, rel=0.05)
        assert fb["progress"].startswith("3 cycles so far, about 1.2 s each: enough to fit")
        assert fb["hand_error_m"] < 0.02 and fb["following"]
        assert fb["time_left_s"] == pytest.approx(600.0 - session.time)
    finally:
        session.close()


def test_the_session_limit_ends_with_a_save_and_a_message(
    client: TestClient, store: DemoStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(service_module, "MAX_TEACH_SECONDS", 1.0)
    monkeypatch.setattr(teaching_module, "MAX_TEACH_SECONDS", 1.0)
    r = client.post("/api/teach/start", json={"scene": "free"})
    assert r.status_code == 200
    assert r.json()["time_limit_s"] == 1.0 and r.json()["time_left_s"] <= 1.0
    nudge(client)  # the person's input: a session nobody touched is not saved
    state = wait_for(client, lambda s: s["mode"] == "idle")
    assert state["status"] == "ended"
    demos = store.list_demos()
    assert len(demos) == 1
    assert state["message"] == (
        f"the session reached its 1 s limit; it was saved as demo {demos[0]['id']} "
        f"(free-taught, {demos[0]['n_samples']} samples)"
    )
    assert state["last"]["id"] == demos[0]["id"]
    assert store.load_demo(demos[0]["id"]).n_samples == demos[0]["n_samples"] >= 150
    body = {"position": [0.5, 0.0, 0.4], "orientation": [0.0, 1.0, 0.0, 0.0]}
    r = client.post("/api/teach/target", json=body)
    assert r.status_code == 409
    assert r.json()["detail"].startswith(
        "no teaching session: the session reached its 1 s limit; it was saved as demo "
    )
    assert r.json()["detail"].endswith("start a new one with /api/teach/start")


def test_a_recording_too_short_to_read_back_is_refused_and_teaching_goes_on(
    client: TestClient, store: DemoStore
) -> None:
    assert client.post("/api/teach/start", json={"scene": "free"}).status_code == 200
    wait_for(client, lambda s: s.get("n_samples", 0) >= 30)  # the arm alone: not the person's
    nudge(client)
    r = client.post("/api/teach/stop")
    assert r.status_code == 409
    assert r.json()["detail"].startswith("cannot save yet: the session recorded ")
    assert r.json()["detail"].endswith(
        "at least 16 samples and 0.5 s are needed (as for an upload): keep teaching a little longer"
    )
    assert store.list_demos() == []
    assert client.get("/api/sim/state").json()["mode"] == "teach"
    time.sleep(0.3)
    nudge(client)
    wait_for(client, lambda s: s.get("n_samples", 0) >= 300)
    r = client.post("/api/teach/stop")
    assert r.status_code == 200, r.text
    assert store.load_demo(r.json()["id"]).n_samples == r.json()["n_samples"]


def test_a_model_taught_in_another_scene_is_refused(client: TestClient, store: DemoStore) -> None:
    skill = wipe_skill()
    taught = rollout_demo(skill, 2.0, 0.004, name="wiping")
    taught.scene = "free"
    demo = store.add_demo(taught)
    model = store.add_model(skill.to_dict(), {"demo_id": demo["id"], "name": "wipe"})
    r = client.post("/api/sim/replay", json={"model_id": model["id"], "scene": "drill"})
    assert r.status_code == 422
    assert r.json()["detail"] == (
        "scene: model 'wipe' was taught in the free scene, not drill; replay it in 'free'"
    )
    assert store.list_demos() == [store.get_demo(demo["id"])]  # nothing run, nothing stored


def test_a_skill_that_turns_no_wheel_is_not_reported_as_drilling(tmp_path: Path) -> None:
    skill = wipe_skill()
    _, report = replay_skill(skill, "drill", 1)
    assert report["status"] == "task_not_done"
    assert not report["all_turns_completed"]
    assert report["reason"].startswith("the hand was never on the knob: the skill starts ")
    path = tmp_path / "wipe.json"
    path.write_text(json.dumps(skill.to_dict()))
    out = tmp_path / "run.mcap"
    code = cli_main(["replay", str(path), "--scene", "drill", "--periods", "1", "-o", str(out)])
    assert code == 1


def test_cli_teach_shows_progress_and_no_third_party_banner(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "wipe.mcap"
    args = ["teach", "--scene", "free", "--scripted", "--periods", "1", "-o", str(out)]
    run = subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    assert run.returncode == 0, run.stderr
    assert "pybullet build time" not in run.stderr + run.stdout
    lines = run.stderr.splitlines()
    assert lines[0].startswith("teach free: ") and lines[-1].startswith("teach free: recorded ")
    assert run.stdout.startswith(f"wrote {out}: ")


def test_serve_help_names_the_viewer_settings(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli_main(["serve", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--viser-port VISER_PORT port of the 3D viewer's viser server (default" in text
    assert "RPDMP_VISER_PORT or 8080" in text
    assert "--no-viewer do not start the 3D viewer (default RPDMP_VIEWER" in text


# ---------------------------------------------------------------------- one session, one truth
def test_every_client_sees_the_running_session_and_stops_it_under_its_name(
    client: TestClient, store: DemoStore
) -> None:
    r = client.post("/api/teach/start", json={"scene": "free", "name": "first name"})
    assert r.status_code == 200, r.text
    sid = r.json()["session_id"]
    # a page reloaded during the session reads it back from the server
    state = client.get("/api/sim/state").json()
    assert state["mode"] == "teach" and state["session_id"] == sid
    assert state["name"] == "first name" and state["scene"] == "free"
    # the name typed on one client is the session's for every other
    r = client.post("/api/teach/name", json={"name": "wiping, slow"})
    assert r.status_code == 200 and r.json() == {"session_id": sid, "name": "wiping, slow"}
    assert client.get("/api/sim/state").json()["name"] == "wiping, slow"
    nudge(client)
    time.sleep(0.3)
    nudge(client, -0.01)
    wait_for(client, lambda s: s.get("n_samples", 0) >= 150)
    # stopped by a client that gives no name (the viewer with an empty name box)
    r = client.post("/api/teach/stop", json={})
    assert r.status_code == 200, r.text
    assert r.json()["name"] == "wiping, slow" and r.json()["session_id"] == sid
    assert [d["name"] for d in store.list_demos()] == ["wiping, slow"]
    after = client.get("/api/sim/state").json()
    assert after["mode"] == "idle" and after["session_id"] == sid
    r = client.post("/api/teach/name", json={"name": "late"})
    assert r.status_code == 409 and r.json()["detail"].startswith("no teaching session")


def test_a_session_left_alone_pauses_and_saves_nothing(
    client: TestClient, store: DemoStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(teaching_module, "IDLE_PAUSE_S", 0.5)
    monkeypatch.setattr(service_module, "MAX_TEACH_SECONDS", 1.5)
    monkeypatch.setattr(teaching_module, "MAX_TEACH_SECONDS", 1.5)
    assert client.post("/api/teach/start", json={"scene": "drill"}).status_code == 200
    state = wait_for(client, lambda s: s["status"] == "paused")
    assert state["paused"] and not state["touched"]
    assert state["progress"].startswith("Paused: no input for a minute")
    held = state["time"]
    time.sleep(2.0)  # longer than the time limit: a paused session does not run out
    state = client.get("/api/sim/state").json()
    assert state["mode"] == "teach" and state["status"] == "paused"
    assert state["time"] == pytest.approx(held, abs=0.02)
    assert store.list_demos() == []
    # the person comes back: the session goes on from where it held
    geo = state["scene_geometry"]
    hub = np.asarray(geo["center"]) - float(geo["handle_offset"]) * np.asarray(geo["axis"])
    p = hub + 0.13 * np.asarray(geo["e2"])
    body = {"position": p.tolist(), "orientation": state["drag_target"]["orientation"]}
    assert client.post("/api/teach/target", json=body).status_code == 200
    state = wait_for(client, lambda s: s["status"] == "teaching" and s["time"] > held + 0.1)
    assert state["touched"] and not state["paused"]
    # stopped without saving: nothing is kept
    r = client.post("/api/teach/stop", json={"save": False})
    assert r.status_code == 200 and r.json()["saved"] is False
    assert store.list_demos() == []
    assert client.get("/api/sim/state").json()["mode"] == "idle"


def test_an_untouched_session_ending_at_its_limit_saves_nothing(
    client: TestClient, store: DemoStore, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(service_module, "MAX_TEACH_SECONDS", 0.5)
    monkeypatch.setattr(teaching_module, "MAX_TEACH_SECONDS", 0.5)
    assert client.post("/api/teach/start", json={"scene": "free"}).status_code == 200
    state = wait_for(client, lambda s: s["mode"] == "idle")
    assert state["status"] == "ended" and "last" not in state
    assert state["message"] == (
        "the session reached its 0.5 s limit; nothing was saved: nothing was dragged in this "
        "session: there is no motion of yours to keep"
    )
    assert store.list_demos() == []


def test_the_sawing_partner_alone_counts_no_cycles_of_the_person() -> None:
    session = InteractiveSession("saw")
    try:
        for _ in range(int(12.0 / DT)):  # the partner saws at 0.5 Hz: six strokes
            assert session.step()
        session.update_cycles()
        fb = session.feedback()
        assert fb["cycles"] == 0 and fb["period_s"] is None and not fb["ready_to_fit"]
        assert fb["progress"] == (
            "Nothing recorded of yours yet: drag the gizmo back and forth along the saw's "
            "guide to start."
        )
        assert session.recording_problem() == (
            "nothing was dragged in this session: there is no motion of yours to keep"
        )
    finally:
        session.close()


def test_turns_are_counted_from_the_drag_and_said_in_plain_words() -> None:
    session = InteractiveSession("drill")
    try:
        scene = session.world.scene
        assert isinstance(scene, DrillScene)
        hub = scene.center - scene.params.handle_offset * scene.axis
        a0 = scene.wheel_angle()
        q = session.guide.drag_orientation.copy()
        for _ in range(500):  # the person looks first: nothing counts yet
            session.step()
        period = 2.0
        for k in range(int(2.2 * period / DT)):  # 2.2 clockwise turns, a mouse every 16 ms
            if k % 16 == 0:
                a = a0 - 2.0 * math.pi * k * DT / period
                p = hub + 0.13 * (math.cos(a) * scene.e1 + math.sin(a) * scene.e2)
                session.drag(p - 0.03 * scene.axis, q)
            assert session.step()
        session.update_cycles()
        fb = session.feedback()
        assert fb["cycles"] == 2 and fb["turn_direction"] == "clockwise"
        assert fb["period_s"] == pytest.approx(period, rel=0.03)
        assert fb["progress"] == "2 turns so far, about 2.0 s each; keep going (1 more to fit)."
        demo = session.demonstration()
        # the saved part starts at the first drag, not at the start of the session
        assert demo.duration_s == pytest.approx(2.2 * period, abs=0.05)  # not 0.5 s more
        assert demo.name == "drill-taught"
    finally:
        session.close()


def test_the_drill_counts_a_turn_as_soon_as_it_is_made() -> None:
    """A turn dragged round the wheel in 3 s shows in the count within a quarter second of
    its end (the count of the crank's angle is cheap; the period estimate of other scenes
    refreshes every 2 s)."""
    session = InteractiveSession("drill")
    try:
        scene = session.world.scene
        assert isinstance(scene, DrillScene)
        hub = scene.center - scene.params.handle_offset * scene.axis
        q = session.guide.drag_orientation.copy()
        rel = session.world.robot.read().position - hub
        a0 = math.atan2(float(rel @ scene.e2), float(rel @ scene.e1))
        counted_at = None
        for k in range(int(4.0 / DT)):
            t = k * DT
            a = a0 + 2.0 * math.pi * min(t, 3.05) / 3.0  # one turn and a little, then still
            p = hub + 0.13 * (math.cos(a) * scene.e1 + math.sin(a) * scene.e2)
            if k % 16 == 0:
                session.drag(p - 0.03 * scene.axis, q)
            assert session.step()
            if counted_at is None and session.n_cycles >= 1:
                counted_at = session.time
        assert counted_at is not None
        assert counted_at < 3.0 + 0.4, counted_at
    finally:
        session.close()
