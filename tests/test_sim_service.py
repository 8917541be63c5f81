"""The simulation service and its HTTP routes: teaching, replay, refusals, shutdown."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.sim.scenes import DrillScene
from app.sim.service import SimService, SimStateError, SimUnavailableError
from app.sim.world import World
from app.store import DemoStore
from rpdmp import Skill
from tests.conftest import sim_router_client


def crank_skill(period: float = 2.0) -> Skill:
    """A skill fitted to an ideal crank motion on the drill's handwheel (two turns)."""
    with World("drill") as world:
        scene = world.scene
        assert isinstance(scene, DrillScene)
        t = np.arange(0.0, 2.0 * period, 0.004)
        theta = scene.start_angle + 2.0 * math.pi * t / period
        pos = scene.grip_at(theta)
        quat = np.stack(
            [scene.hand_orientation(th, wobble=0.2 * math.sin(th - theta[0])) for th in theta]
        )
    return Skill(n_basis=20).fit(t, position=pos, orientation=quat, period=period)


@pytest.fixture(scope="module")
def skill() -> Skill:
    return crank_skill()


@pytest.fixture
def store(tmp_path: Path) -> DemoStore:
    return DemoStore(tmp_path / "recordings")


@pytest.fixture
def client(store: DemoStore) -> Iterator[TestClient]:
    with sim_router_client(store) as c:
        yield c


def add_model(store: DemoStore, skill: Skill) -> str:
    summary = store.add_model(skill.to_dict(), {"demo_id": None, "name": "crank"})
    model_id: str = summary["id"]
    return model_id


def test_bad_commands_get_4xx_with_a_message(client: TestClient) -> None:
    r = client.post("/api/teach/start", json={"scene": "lathe"})
    assert r.status_code == 422
    assert (
        r.json()["detail"]
        == "scene: unknown scene 'lathe'; expected one of ['drill', 'saw', 'free']"
    )
    r = client.post("/api/sim/replay", json={"model_id": "nosuchmodel", "scene": "drill"})
    assert r.status_code == 404
    assert "nosuchmodel" in r.json()["detail"] and "not found" in r.json()["detail"]
    r = client.post(
        "/api/teach/target", json={"position": [0.5, 0.0, 0.4], "orientation": [1, 0, 0, 0]}
    )
    assert r.status_code == 409
    assert "no teaching session" in r.json()["detail"]
    r = client.post("/api/teach/stop")
    assert r.status_code == 409
    r = client.post("/api/teach/scripted", json={"scene": "saw", "periods": 0})
    assert r.status_code == 422
    r = client.post("/api/teach/scripted", json={"scene": "mill", "periods": 2})
    assert r.status_code == 422 and "unknown scene 'mill'" in r.json()["detail"]
    # the thread survived every refusal
    assert client.get("/api/sim/state").json()["mode"] == "idle"


def test_interactive_teaching_records_and_saves_a_demo(
    client: TestClient, store: DemoStore
) -> None:
    r = client.post("/api/teach/start", json={"scene": "drill"})
    assert r.status_code == 200, r.text
    start = np.array(r.json()["ee_position"])
    quat = r.json()["ee_orientation"]
    # a second session while one runs is refused
    assert client.post("/api/teach/start", json={"scene": "saw"}).status_code == 409
    bad = client.post(
        "/api/teach/target", json={"position": [0, 0, 0], "orientation": [0, 0, 0, 0]}
    )
    assert bad.status_code == 422 and "orientation" in bad.json()["detail"]
    target = start + np.array([0.0, 0.03, 0.0])
    sim: SimService = client.app.state.sim  # type: ignore[attr-defined]
    sim.set_hand_target(start.tolist(), quat, wait=False)  # a streaming viewer does this
    r = client.post("/api/teach/target", json={"position": target.tolist(), "orientation": quat})
    assert r.status_code == 200, r.text
    deadline = time.monotonic() + 10.0
    state: dict[str, Any] = {}
    while time.monotonic() < deadline:
        state = client.get("/api/sim/state").json()
        if state.get("time", 0.0) > 0.6:
            break
        time.sleep(0.05)
    assert state["mode"] == "teach"
    assert len(state["joint_positions"]) == 9 and len(state["ee_orientation"]) == 4
    moved = np.array(state["ee_position"]) - start
    assert moved[1] > 0.005  # the arm follows the hand (it also turns the wheel)
    r = client.post("/api/teach/stop", json={"name": "my crank"})
    assert r.status_code == 200, r.text
    summary = r.json()
    assert summary["name"] == "my crank" and summary["n_samples"] >= 100
    assert "stiffness" in summary["channels"]
    assert [d["id"] for d in store.list_demos()] == [summary["id"]]
    assert client.get("/api/sim/state").json()["mode"] == "idle"


def test_replay_runs_a_stored_model_and_teaching_meanwhile_is_refused(
    client: TestClient, store: DemoStore, skill: Skill
) -> None:
    model_id = add_model(store, skill)
    result: dict[str, Any] = {}

    def replay() -> None:
        body = {"model_id": model_id, "scene": "drill", "periods": 1, "paced": True}
        result["response"] = client.post("/api/sim/replay", json=body)

    worker = threading.Thread(target=replay)
    worker.start()
    deadline = time.monotonic() + 10.0
    while client.get("/api/sim/state").json().get("status") != "replaying":
        assert time.monotonic() < deadline, "the replay did not start"
        time.sleep(0.02)
    r = client.post("/api/teach/start", json={"scene": "drill"})
    assert r.status_code == 409
    assert "replay is running" in r.json()["detail"]
    state = client.get("/api/sim/state").json()
    assert state["status"] == "replaying" and len(state["stiffness"]) == 3
    worker.join(30.0)
    r = result["response"]
    assert r.status_code == 200, r.text
    body = r.json()
    rep = body["report"]
    assert rep["status"] == "completed"
    assert rep["mean_position_error_m"] < 0.005
    assert rep["commanded_turns"] == pytest.approx(1.0, abs=0.02)
    assert rep["all_turns_completed"]
    assert body["demo_id"] in {d["id"] for d in store.list_demos()}
    assert store.get_demo(body["demo_id"])["name"] == "replay of crank (drill)"
    # paced: about real time
    assert rep["duration_s"] == pytest.approx(skill.period_, abs=0.01)


def test_scripted_teaching_through_the_api(client: TestClient, store: DemoStore) -> None:
    r = client.post("/api/teach/scripted", json={"scene": "drill", "periods": 1, "seed": 3})
    assert r.status_code == 201, r.text
    summary = r.json()
    assert summary["scene"] == "drill" and summary["source"] == "simulator"
    assert summary["duration_s"] > 1.5
    assert store.get_demo(summary["id"])["n_samples"] == summary["n_samples"]


def test_shutdown_frees_the_thread_and_interrupts_a_run(skill: Skill) -> None:
    sim = SimService()
    sim.start()
    sim.start()  # idempotent
    assert sum(t.name == "sim" and t.is_alive() for t in threading.enumerate()) == 1
    out: dict[str, Any] = {}

    def long_replay() -> None:
        try:
            out["result"] = sim.replay_skill(skill, "drill", 20, paced=True)
        except Exception as exc:
            out["error"] = exc

    worker = threading.Thread(target=long_replay)
    worker.start()
    while sim.mode != "replay":
        time.sleep(0.01)
    time.sleep(0.3)
    sim.stop()
    worker.join(10.0)
    assert not worker.is_alive()
    assert not sim.running
    assert not any(t.name == "sim" and t.is_alive() for t in threading.enumerate())
    report = out["result"]["report"]
    assert report["status"] == "task_not_done" and report["reason"].startswith("stopped on request")
    sim.stop()  # idempotent
    with pytest.raises(SimUnavailableError, match="not running"):
        sim.teach_start("drill")
    with pytest.raises(SimStateError, match="no teaching session"):
        sim.teach_stop()


def test_unreachable_hand_targets_leave_the_arm_finite_and_the_thread_alive(
    client: TestClient,
) -> None:
    rng = np.random.default_rng(11)
    assert client.post("/api/teach/start", json={"scene": "saw"}).status_code == 200
    # outside the reach box: refused (1e308 once gave NaN and a stored 3-sample demo)
    for target in ([3.0, -2.0, 2.5], [0.0, 0.0, -1.0], [1e308, 0.0, 0.4]):
        body = {"position": target, "orientation": [1.0, 0.0, 0.0, 0.0]}
        r = client.post("/api/teach/target", json=body)
        assert r.status_code == 422
        assert r.json()["detail"].startswith("position: [")
        assert (
            "is outside the reach box (x -0.9 to 0.9, y -0.9 to 0.9, z 0 to 1.2 m"
            in (r.json()["detail"])
        )
    # inside the box but out of the arm's reach, or awkward: the arm stays finite
    first_drag_s = None
    for target in ([0.85, -0.85, 1.1], [0.0, 0.0, 0.02], [0.2, 0.1, 0.05]):
        q = rng.normal(size=4)
        body = {"position": target, "orientation": (q / np.linalg.norm(q)).tolist()}
        assert client.post("/api/teach/target", json=body).status_code == 200
        time.sleep(0.25)
        state = client.get("/api/sim/state").json()
        assert state["mode"] == "teach"
        for key in ("joint_positions", "ee_position", "ee_orientation"):
            assert np.all(np.isfinite(state[key]))
        first_drag_s = state["recorded_s"] if first_drag_s is None else first_drag_s
    # the person's part must be as long as an upload needs (0.5 s of simulated time; on a
    # loaded machine the simulation runs behind the wall clock)
    deadline = time.monotonic() + 20.0
    while client.get("/api/sim/state").json()["recorded_s"] < first_drag_s + 0.7:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    r = client.post("/api/teach/stop")
    assert r.status_code == 200 and r.json()["n_samples"] > 0
    assert client.get("/api/sim/state").json()["mode"] == "idle"
