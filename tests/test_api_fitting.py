"""The fitting service: stiffness resampling, and errors of a rollout against a demonstration."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.demo import Demonstration
from app.fitting import (
    FitError,
    compare_with_demo,
    fit_skill,
    interpolate_stiffness,
    rollout_arrays,
)
from rpdmp.testing import realistic_recording
from tests.conftest import START_NS, mcap_bytes, periodic_demo


def test_stiffness_is_interpolated_linearly_held_at_the_ends_and_stays_spd() -> None:
    kt = np.array([0.0, 1.0, 2.0])
    k = np.stack(
        [
            np.diag([100.0, 200.0, 300.0]),
            np.diag([300.0, 200.0, 100.0]),
            [[500.0, 100.0, 0.0], [100.0, 500.0, 0.0], [0.0, 0.0, 500.0]],
        ]
    )
    t = np.array([-1.0, 0.0, 0.5, 1.5, 3.0])
    out = interpolate_stiffness(t, kt, k)
    np.testing.assert_allclose(out[0], k[0])
    np.testing.assert_allclose(out[2], np.diag([200.0, 200.0, 200.0]))
    np.testing.assert_allclose(out[3], 0.5 * (k[1] + k[2]))
    np.testing.assert_allclose(out[4], k[2])
    assert np.all(np.linalg.eigvalsh(out) > 0)


def test_rollout_of_the_skill_compared_with_itself_has_no_error() -> None:
    demo = periodic_demo(n_cycles=4)
    skill = fit_skill(demo, {"n_basis": 20}).skill
    dt = 0.005
    roll = rollout_arrays(skill, 1000, dt)
    t = np.arange(1000) * dt
    replica = Demonstration(
        t=t,
        position=roll["position"],
        orientation=roll["orientation"],
        stiffness_t=t,
        stiffness=roll["stiffness"],
    )
    for t0 in (0.0, None):  # known phase 0, or the best shift found by search
        out = compare_with_demo(roll, dt, float(skill.period_), replica, t_phase0_s=t0)
        assert out is not None and out["phase_shift_s"] == 0.0
        for err in out["errors"].values():
            assert err["max"] < 1e-9


def test_a_rollout_shorter_than_a_period_cannot_be_compared() -> None:
    demo = periodic_demo(n_cycles=4)
    skill = fit_skill(demo, {"n_basis": 20}).skill
    roll = rollout_arrays(skill, 10, 0.005)
    assert compare_with_demo(roll, 0.005, float(skill.period_), demo) is None


def test_fit_errors_name_the_problem() -> None:
    demo = periodic_demo(n_cycles=4)
    with pytest.raises(FitError, match=r"options: .*unexpected keyword argument 'bogus'"):
        fit_skill(demo, {"bogus": 1})
    with pytest.raises(FitError, match="options: orientation: expected one of"):
        fit_skill(demo, {"orientation": "euler"})


# ---------------------------------------------------------------------- several demos, one skill
def _recording(
    n_cycles: int, seed: int, approach_s: float, stiffness: bool = True
) -> Demonstration:
    rec = realistic_recording(n_cycles, seed=seed, approach_s=approach_s, stiffness=stiffness)
    return Demonstration(
        t=rec.t,
        position=rec.position,
        orientation=rec.orientation,
        stiffness_t=rec.t if stiffness else None,
        stiffness=rec.stiffness,
        name=f"taught {seed}",
        start_ns=START_NS,
    )


def _upload(client: TestClient, demo: Demonstration) -> str:
    r = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(demo))})
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


def test_one_skill_is_fitted_to_several_demos_with_a_kept_span_each(client: TestClient) -> None:
    recs = [
        realistic_recording(5, seed=4, approach_s=1.5),
        realistic_recording(4, seed=5, approach_s=2.2),
    ]
    ids = [_upload(client, _recording(5, 4, 1.5)), _upload(client, _recording(4, 5, 2.2))]
    r = client.post("/api/models", json={"demo_ids": ids, "n_basis": 20})
    assert r.status_code == 201, r.text
    model = r.json()
    m = model["metrics"]
    assert model["demo_ids"] == ids and model["demo_id"] == ids[0]
    assert model["name"] == "taught 4 and 1 more"
    assert [d["demo_id"] for d in m["demos"]] == ids
    for rec, kept in zip(recs, m["demos"], strict=True):
        assert isinstance(kept["n_cycles"], int) and abs(kept["n_cycles"] - rec.n_cycles) <= 1
        # each kept span within one period of the true periodic part at both ends
        assert abs(kept["span"]["start_s"] - rec.start_s) <= rec.period
        assert abs(kept["span"]["end_s"] - rec.end_s) <= rec.period
    assert model["n_cycles"] == sum(d["n_cycles"] for d in m["demos"])
    listed = client.get(f"/api/demos/{ids[0]}").json()  # whole cycles are integers everywhere
    assert isinstance(listed["n_cycles"], int) and isinstance(listed["span"]["n_cycles"], int)
    assert set(m["demo_spread"]) == {"position", "orientation", "stiffness"}
    assert m["demo_spread"]["position"]["unit"] == "m"
    for kind in ("shape", "timing", "spread"):
        assert set(m[kind]) == {"position", "orientation", "stiffness"}
    # the stored summary says the same, and the model rolls out against its first demo
    assert client.get(f"/api/models/{model['id']}/summary").json()["demo_ids"] == ids
    roll = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 9})
    assert roll.status_code == 200 and roll.json()["errors"] is not None
    # a one-demo fit keeps its old summary: no demo_ids, one kept span
    single = client.post("/api/models", json={"demo_id": ids[0], "n_basis": 20}).json()
    assert single["demo_ids"] is None and len(single["metrics"]["demos"]) == 1
    assert single["metrics"]["demo_spread"] is None


def test_bad_demo_lists_are_refused_with_a_reason(client: TestClient) -> None:
    a = _upload(client, _recording(4, 6, 1.5))
    b = _upload(client, _recording(4, 7, 1.5, stiffness=False))
    cases = [
        ({"demo_ids": []}, 422, "demo_ids: the list is empty; give at least one demo id"),
        ({"demo_ids": [a, a]}, 422, f"demo_ids: {a!r} is listed twice; give each demo once"),
        ({"demo_ids": [a, "nope"]}, 404, "demo 'nope' not found"),
        ({"demo_id": a, "demo_ids": [a]}, 422, "demo_id, demo_ids: give one of them, not both"),
        ({}, 422, "demo_id: give the demo to fit (or demo_ids: several demos)"),
        (
            {"demo_ids": [a, b]},
            422,
            f"demo_ids: demo {b!r} has the channels ['orientation', 'position'] but demo {a!r} "
            "has ['orientation', 'position', 'stiffness']; demonstrations fitted together need "
            "the same channels",
        ),
        (
            {"demo_ids": [a, b], "start_s": 1.0},
            422,
            "start_s: a window is chosen in one demonstration; with several the periodic part "
            "of each is found (fit them one by one to choose windows)",
        ),
    ]
    for body, code, detail in cases:
        r = client.post("/api/models", json=body)
        assert (r.status_code, r.json()) == (code, {"detail": detail}), body
    assert client.get("/api/models").json() == []


def test_a_demo_the_library_refuses_is_named_in_the_answer(client: TestClient) -> None:
    a = _upload(client, _recording(4, 8, 1.5))
    still = periodic_demo(n_cycles=4)  # moving, but refused for a period far too short
    b = _upload(client, still)
    r = client.post("/api/models", json={"demo_ids": [a, b], "period_s": 0.01})
    assert r.status_code == 422
    assert r.json()["detail"].startswith(f"demo {a!r}: period_s: 0.01 s holds fewer than 8")
