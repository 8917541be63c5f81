"""What a person reads: refusals in words, rollouts that fit the limit, the data folder."""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api.errors import field_words
from app.rollout_plan import plan_rollout
from app.settings import Settings, default_data_dir
from tests.conftest import mcap_bytes, periodic_demo


def upload(client: TestClient, **kwargs: float) -> str:
    demo = periodic_demo(**kwargs)  # type: ignore[arg-type]
    r = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(demo))})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.mark.parametrize(
    ("path", "body", "detail"),
    [
        ("/api/models/m/rollout", {"periods": "many"}, "Periods must be a number"),
        ("/api/models/m/rollout", {"periods": 0}, "Periods must be greater than 0"),
        ("/api/models/m/rollout", {"dt": 1}, "Time step must be at most 0.1"),
        (
            "/api/models",
            {"demo_id": "d", "n_basis": 2.5},
            "Number of basis functions must be a whole number",
        ),
        (
            "/api/models",
            {"demo_id": "d", "n_basis": 1},
            "Number of basis functions must be at least 2",
        ),
        ("/api/models", {"demo_id": "d", "start_s": "soon"}, "Start must be a number"),
        ("/api/models", {"demo_id": "d", "bogus": 1}, "Bogus is not a setting here"),
    ],
)
def test_validation_errors_are_in_words(
    client: TestClient, path: str, body: dict[str, object], detail: str
) -> None:
    r = client.post(path, json=body)
    assert r.status_code == 422
    text = r.json()["detail"]
    assert text == detail
    assert "body." not in text and "_" not in text and "Input should" not in text


def test_field_paths_in_words() -> None:
    assert field_words(("body", "rules", 4, "zone")) == "rule 5, zone"
    assert field_words(("body", "n_basis")) == "number of basis functions"
    assert field_words(("query", "max_points")) == "number of points"


def test_a_body_that_is_not_json_says_so(client: TestClient) -> None:
    r = client.post(
        "/api/models", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert r.status_code == 422 and r.json()["detail"].startswith("The request is not valid JSON")


def test_an_end_before_the_start_says_so(client: TestClient) -> None:
    demo_id = upload(client, n_cycles=6, period=1.0)
    r = client.post("/api/models", json={"demo_id": demo_id, "start_s": 8.0 - 3.0, "end_s": 3.0})
    assert r.status_code == 422
    assert r.json()["detail"] == "end_s: 3 s is before the start (5 s)"


def test_a_slow_cycle_compares_at_a_step_chosen_to_fit(client: TestClient) -> None:
    # a 53.7 s period: three periods at 2 ms are 80,551 steps, more than the 50,000 drawn
    demo_id = upload(client, n_cycles=3.2, period=53.7, rate=10.0, stiffness=False)
    r = client.post("/api/models", json={"demo_id": demo_id, "n_basis": 20})
    assert r.status_code == 201, r.text
    model = r.json()
    assert model["period_s"] == pytest.approx(53.7, rel=0.02)
    r = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 3})
    assert r.status_code == 200, r.text
    out = r.json()
    assert len(out["t"]) <= 50_000
    assert out["periods"] == 3 and out["dt"] > 0.002
    assert "ms steps instead of 2 ms" in out["note"]
    assert out["errors"]["position"]["mean"] < 0.01  # the comparison was drawn, and fits


def test_the_plan_raises_the_step_then_cuts_periods_then_refuses() -> None:
    asked = plan_rollout(1.0, 3, 0.002, max_steps=50_000, dt_max=0.01)
    assert (asked.periods, asked.dt, asked.n_steps, asked.note) == (3, 0.002, 1501, "")
    wider = plan_rollout(53.7, 3, 0.002, max_steps=50_000, dt_max=0.05)
    assert wider.periods == 3 and wider.n_steps <= 50_000 and 0.0032 <= wider.dt <= 0.0033
    drawn = plan_rollout(53.7, 3, 0.002, max_steps=50_000, dt_max=0.05, target_steps=20_000)
    assert drawn.periods == 3 and 19_000 <= drawn.n_steps <= 20_000
    fewer = plan_rollout(53.7, 3, 0.002, max_steps=50_000, dt_max=0.002)
    assert fewer.periods == 1 and fewer.dt == 0.002 and fewer.n_steps <= 50_000
    assert fewer.note.startswith("1 of the 3 periods asked")
    with pytest.raises(ValueError, match=r"^periods: one period of 200 s needs 100001 samples"):
        plan_rollout(200.0, 1, 0.002, max_steps=50_000, dt_max=0.002)
    with pytest.raises(ValueError, match=r"^dt: expected a positive number"):
        plan_rollout(1.0, 1, 0.0, max_steps=50_000, dt_max=0.002)


def test_the_data_folder_is_the_users_not_the_samples(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.delenv("RPDMP_DATA_DIR", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert Settings.from_env().data_dir == tmp_path / "xdg" / "rpdmp"
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_data_dir() == tmp_path / "home" / ".local" / "share" / "rpdmp"
    monkeypatch.setenv("RPDMP_DATA_DIR", str(tmp_path / "mine"))
    assert Settings.from_env().data_dir == tmp_path / "mine"


class _HalfDoneSim:
    """A simulation whose replays turn half the commanded turns (the route's answer only)."""

    running = True

    def replay(self, model_id: str, scene: str, periods: int | None = None, **_: object) -> dict:  # type: ignore[type-arg]
        from tests.conftest import half_done_drill_report

        report = half_done_drill_report(
            scene=scene, periods=periods or 3, min_stiffness_eigenvalue=float("nan")
        )
        return {"report": report, "demo": None, "demo_id": None}

    def stop(self) -> None:
        return None


def test_the_replay_answer_carries_the_status_and_the_fraction(client: TestClient) -> None:
    client.app.state.sim = _HalfDoneSim()  # type: ignore[attr-defined]
    r = client.post("/api/sim/replay", json={"model_id": "m", "scene": "drill", "periods": 3})
    assert r.status_code == 200, r.text
    report = r.json()["report"]
    assert report["status"] == "task_not_done"
    assert report["fraction_done"] == pytest.approx(0.497, abs=1e-3)
    assert report["task"]["done"] == -1.49 and not report["task"]["completed"]
    assert report["min_stiffness_eigenvalue"] is None  # JSON has no NaN
    words = {line["key"]: line["text"] for line in report["lines"]}
    assert words["task"] == "-1.49 of -3.00 turns (50 %)"
    assert words["status"] == "task not done"
