"""Fitting real-looking recordings through the API and the CLI: span options, the errors a fit
reports, and bounded work for every fit and rollout option."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.cli import main
from app.demo import Demonstration
from app.fitting import check_demo_usable, demo_period
from app.recordings import write_demo
from rpdmp.testing import realistic_recording
from tests.conftest import START_NS, mcap_bytes, periodic_demo


def recording_demo(n_cycles: int = 6, seed: int = 0, **kwargs: Any) -> Demonstration:
    rec = realistic_recording(n_cycles, seed=seed, stiffness=True, **kwargs)
    assert rec.stiffness is not None
    return Demonstration(
        t=rec.t,
        position=rec.position,
        orientation=rec.orientation,
        stiffness_t=rec.t,
        stiffness=rec.stiffness,
        name="taught",
        start_ns=START_NS,
    )


def upload(client: TestClient, demo: Demonstration) -> str:
    r = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(demo))})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def test_a_taught_recording_reports_its_span_and_the_three_errors(client: TestClient) -> None:
    rec = realistic_recording(6, seed=0, stiffness=True)
    demo_id = upload(client, recording_demo(6, seed=0))
    summary = client.get(f"/api/demos/{demo_id}").json()
    assert summary["n_cycles"] == 6 and summary["period_verified"] is True
    assert abs(summary["span"]["start_s"] - rec.start_s) < 0.5 * rec.period
    r = client.post("/api/models", json={"demo_id": demo_id})
    assert r.status_code == 201, r.text
    m = r.json()["metrics"]
    assert r.json()["n_cycles"] == m["span"]["n_cycles"] == 6
    assert abs(m["span"]["start_s"] - rec.start_s) < 0.5 * rec.period
    assert abs(m["span"]["end_s"] - rec.end_s) < 0.5 * rec.period
    assert m["period_verified"] is True and m["warnings"] == []
    for kind in ("shape", "timing", "spread"):
        assert set(m[kind]) == {"position", "orientation", "stiffness"}
    assert m["errors"] == m["shape"]
    assert m["shape"]["position"]["mean"] <= 1.5 * m["spread"]["position"]["mean"]
    # the stored summary carries the same numbers
    stored = client.get(f"/api/models/{r.json()['id']}/summary").json()["metrics"]
    assert stored["shape"] == m["shape"] and stored["span"] == m["span"]
    roll = client.post(f"/api/models/{r.json()['id']}/rollout", json={"periods": 7}).json()
    assert roll["span"] == m["span"] and roll["fit"]["shape"] == m["shape"]
    assert roll["errors"]["position"]["unit"] == "m"


def test_span_options_and_one_period(client: TestClient) -> None:
    rec = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0, seed=1)
    one = Demonstration(
        t=rec.t, position=rec.position, orientation=rec.orientation, start_ns=START_NS
    )
    demo_id = upload(client, one)
    r = client.post("/api/models", json={"demo_id": demo_id})
    assert r.status_code == 422 and "declare the recording one period" in r.json()["detail"]
    r = client.post("/api/models", json={"demo_id": demo_id, "one_period": True})
    assert r.status_code == 201, r.text
    m = r.json()["metrics"]
    assert m["period_verified"] is False and m["period_source"] == "one_period"
    assert r.json()["period_s"] == pytest.approx(rec.t.size * (rec.t[1] - rec.t[0]))
    # a window
    demo_id = upload(client, recording_demo(8, seed=2))
    r = client.post("/api/models", json={"demo_id": demo_id, "start_s": 4.0, "end_s": 12.0})
    assert r.status_code == 201, r.text
    span = r.json()["metrics"]["span"]
    assert span["start_s"] >= 4.0 - 1e-9 and span["end_s"] <= 12.0 + 0.2


@pytest.mark.parametrize(
    ("options", "detail"),
    [
        ({"period_s": 1e-7}, "period_s: 1e-07 s holds fewer than 8 samples"),
        ({"period_s": 1e-9}, "period_s: 1e-09 s holds fewer than 8 samples"),
        ({"period_s": 3000.0}, "period_s: 3000 s is longer than the recording"),
        ({"start_s": 100.0}, "start_s: 100 s is outside the recording"),
        ({"start_s": 2.0, "end_s": 2.01}, "start_s, end_s: the window 2 to 2.01 s is too short"),
    ],
)
def test_fit_options_are_bounded_before_any_work(
    client: TestClient, options: dict[str, Any], detail: str
) -> None:
    demo_id = upload(client, periodic_demo(n_cycles=4))
    tracemalloc.start()
    try:
        r = client.post("/api/models", json={"demo_id": demo_id, **options})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.status_code == 422 and r.json()["detail"].startswith(detail)
    assert peak < 30e6  # bytes: the refusal allocates nothing sized by the option
    assert client.get("/api/models").json() == []


def test_rollout_with_a_coarse_dt_is_a_422_not_a_500(client: TestClient) -> None:
    demo_id = upload(client, periodic_demo(n_cycles=4))
    model_id = client.post("/api/models", json={"demo_id": demo_id}).json()["id"]
    r = client.post(f"/api/models/{model_id}/rollout", json={"periods": 1, "dt": 0.1})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("dt: 0.1 s is too coarse for this skill")
    r = client.post(f"/api/models/{model_id}/rollout", json={"periods": 1, "dt": 0.005})
    assert r.status_code == 200


def test_huge_positions_give_a_4xx_and_no_model(client: TestClient) -> None:
    demo = periodic_demo(n_cycles=4)
    demo.position = demo.position * 1e299
    r = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(demo))})
    if r.status_code == 201:
        r = client.post("/api/models", json={"demo_id": r.json()["id"]})
    assert 400 <= r.status_code < 500 and "position" in r.json()["detail"]
    assert client.get("/api/models").json() == []


def test_a_recording_too_short_for_a_cycle_is_unusable() -> None:
    short = periodic_demo(n_cycles=0.3 / 1.6, period=1.6)
    with pytest.raises(ValueError, match=r"^demonstration: 0\.29\d* s and \d+ samples are too"):
        check_demo_usable(short)
    still = periodic_demo(n_cycles=4)
    still.position = np.broadcast_to(still.position[:1], still.position.shape).copy()
    still.orientation = np.broadcast_to(still.orientation[:1], still.orientation.shape).copy()
    with pytest.raises(ValueError, match="never moves"):
        check_demo_usable(still)
    check_demo_usable(periodic_demo(n_cycles=4))  # a usable one passes


def test_demo_period_reports_whole_cycles() -> None:
    found = demo_period(periodic_demo(n_cycles=5, period=0.8))
    assert found["period_s"] == pytest.approx(0.8, rel=5e-3)
    assert isinstance(found["n_cycles"], int) and found["n_cycles"] in (4, 5)
    assert found["span"]["n_cycles"] == found["n_cycles"]
    assert demo_period(periodic_demo(n_cycles=1.2))["period_s"] is None


def test_cli_fit_window_one_period_and_info_agree(tmp_path: Path, capsys: Any) -> None:
    path = tmp_path / "d.mcap"
    write_demo(recording_demo(5, seed=3), path)
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    model = tmp_path / "m.json"
    assert main(["fit", str(path), "-o", str(model)]) == 0
    out = capsys.readouterr().out
    assert f"{info['n_cycles']} cycles used" in out and info["n_cycles"] == 5
    assert "shape" in out and "timing" in out and "spread" in out
    assert info["span_start_s"] == pytest.approx(
        json.loads(model.read_text())["fit_report"]["span"]["start_s"], abs=0.05
    )
    assert main(["fit", str(path), "-o", str(model), "--start", "3", "--end", "9"]) == 0
    span = json.loads(model.read_text())["fit_report"]["span"]
    assert span["start_s"] >= 3.0 - 1e-9 and span["end_s"] <= 9.2
    rec = realistic_recording(1, rest_s=0, approach_s=0, retreat_s=0, rate_wobble=0.0, seed=4)
    one = tmp_path / "one.mcap"
    write_demo(Demonstration(t=rec.t, position=rec.position, orientation=rec.orientation), one)
    assert main(["fit", str(one), "-o", str(model)]) == 2
    assert "declare the recording one period" in capsys.readouterr().err
    assert main(["fit", str(one), "-o", str(model), "--one-period"]) == 0
    assert "NOT verified" in capsys.readouterr().out
