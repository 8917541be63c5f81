"""The teaching panel shows whatever the simulation's state reports while a person teaches:
cycles so far, the period estimate, time left, why the arm cannot follow; and when the
session ends by itself (a time limit), that it ended and what was saved.

The simulation is off on this server: its teach routes are answered by the test with the
fields a teaching session reports, so the page's handling is checked without PyBullet."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import Browser, Route, expect

from tests.test_pages import (  # noqa: F401 (browser is a fixture)
    VIEWER_404,
    Server,
    _open,
    _start_server,
    _stop_server,
    browser,
    monkeypatch_module,
)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, monkeypatch_module: None) -> Iterator[Server]:  # noqa: F811
    srv = _start_server(tmp_path_factory.mktemp("page-teach-data"))
    yield srv
    _stop_server(srv)


def _json(route: Route, body: dict[str, Any]) -> None:
    route.fulfill(status=200, content_type="application/json", body=json.dumps(body))


def test_live_teaching_status_and_an_automatic_end(browser: Browser, server: Server) -> None:  # noqa: F811
    page, console = _open(browser, server.url + "/", VIEWER_404)
    saved = {"id": "20261216T120000-aaaabbbb", "name": "taught at the drill", "n_samples": 900}
    states: list[dict[str, Any]] = [
        {"mode": "idle", "status": "ready"},  # read before the session starts
        {
            "mode": "teach",
            "status": "teaching",
            "time": 12.5,
            "hand_error_m": 0.004,
            "following": True,
            "guide": "drag around the wheel: the hand stays on the knob and turns it",
            "scene_state": {"wheel_turns": 2.0},
            "cycles": 2,
            "period_s": 1.9,
            "ready_to_fit": False,
            "time_left_s": 42.0,
        },
        {
            "mode": "teach",
            "status": "teaching",
            "time": 14.0,
            "hand_error_m": 0.13,
            "following": False,
            "blocked": [{"kind": "joint_limit", "message": "joint 4 is at its upper limit"}],
            "cycles": 3,
            "period_s": 1.95,
            "ready_to_fit": True,
            "time_left_s": 40.5,
        },
        {
            "mode": "idle",
            "status": "ended",
            "message": "the session reached its 600 s limit; saved",
            "last": saved,
        },
    ]
    served: list[int] = []
    stage = [1]  # the session's state the test shows next (the first read is states[0])

    def state(route: Route) -> None:
        served.append(1)
        _json(route, states[0 if len(served) == 1 else stage[0]])

    page.route("**/api/sim/state", state)
    page.route(
        "**/api/teach/start",
        lambda route: _json(route, {"mode": "teach", "status": "teaching", "time": 0.0}),
    )
    page.get_by_role("button", name="Start teaching").click()
    live = page.locator("#teach-live")
    expect(live.locator("dd[data-key='cycles']")).to_have_text("2")
    expect(live).to_contain_text("Cycles recognised")
    expect(live.locator("dd[data-key='period_s']")).to_have_text("1.9 s")
    expect(live.locator("dd[data-key='ready_to_fit']")).to_have_text("no")
    expect(live.locator("dd[data-key='following']")).to_have_text("yes")
    expect(live.locator("p.guide")).to_have_text(
        "drag around the wheel: the hand stays on the knob and turns it"
    )
    expect(live.locator("dd[data-key='time_left_s']")).to_have_text("42 s")
    expect(live.locator("dd[data-key='hand_error_m']")).to_have_text("4 mm")
    expect(live.locator("dd[data-key='wheel_turns']")).to_have_text("2 turns")
    expect(page.get_by_role("button", name="Stop and save")).to_be_enabled()
    stage[0] = 2
    # the arm cannot follow: the reason is shown as an alert
    expect(live.get_by_role("alert")).to_have_text("joint 4 is at its upper limit")
    expect(live.locator("dd[data-key='following']")).to_have_text("no")
    expect(live.locator("dd[data-key='ready_to_fit']")).to_have_text("yes")
    expect(live.locator("dd[data-key='hand_error_m']")).to_have_text("130 mm")
    expect(live.locator("dd[data-key='cycles']")).to_have_text("3")
    stage[0] = 3
    # the session ends by itself: the page says so, names what was saved, offers the fit
    status = page.locator("#teach-status")
    expect(status).to_contain_text("The session ended (the session reached its 600 s limit")
    expect(status).to_contain_text('saved as "taught at the drill"')
    expect(page.get_by_role("button", name="Fit taught at the drill and compare")).to_be_visible()
    expect(page.get_by_role("button", name="Stop and save")).to_be_disabled()
    expect(page.get_by_role("button", name="Start teaching")).to_be_enabled()
    n = len(served)
    page.wait_for_timeout(1200)
    assert len(served) == n  # polling stopped with the session
    assert console.errors == []
    page.context.close()


def test_a_reloaded_page_shows_the_running_session_and_stops_it(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """The session lives on the server: after a reload the page shows it (its scene, its name,
    the person's progress in plain words) and offers Stop, not Start."""
    page, console = _open(browser, server.url + "/", VIEWER_404)
    running = {
        "mode": "teach",
        "status": "teaching",
        "session_id": "0123456789ab",
        "scene": "saw",
        "name": "named in the 3D view",
        "time": 30.0,
        "hand_error_m": 0.004,
        "following": True,
        "progress": "2 strokes so far, about 3.1 s each; keep going (1 more to fit).",
        "cycles": 2,
        "time_left_s": 570.0,
    }
    stopped: list[dict[str, Any]] = []

    def health(route: Route) -> None:
        _json(route, {"status": "ok", "simulation": "running", "auth_required": False})

    def stop(route: Route) -> None:
        stopped.append(json.loads(route.request.post_data or "{}"))
        _json(
            route,
            {
                "id": "20261218T120000-ccccdddd",
                "name": "named in the 3D view",
                "n_samples": 2000,
                "duration_s": 8.0,
                "saved": True,
            },
        )

    page.route("**/api/health", health)
    page.route("**/api/sim/state", lambda route: _json(route, running))
    page.route("**/api/teach/stop", stop)
    page.reload()  # a session runs on the server (started elsewhere, or before the reload)
    expect(page.get_by_role("button", name="Stop and save")).to_be_enabled()
    expect(page.get_by_role("button", name="Start teaching")).to_be_disabled()
    expect(page.locator("#teach-name")).to_have_value("named in the 3D view")
    expect(page.locator("#teach-scene")).to_have_value("saw")
    expect(page.locator("#teach-live p.progress")).to_have_text(running["progress"])
    assert "free" in page.locator("#teach-scene option").all_inner_texts()[2]
    page.get_by_role("button", name="Stop and save").click()
    expect(page.locator("#teach-status")).to_contain_text('Saved "named in the 3D view"')
    assert stopped == [{"name": "named in the 3D view"}]
    assert console.errors == []
    page.context.close()


def test_a_session_started_elsewhere_shows_on_an_open_page_without_a_reload(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """The page was open, idle, when the 3D view's panel started a session: within a few
    seconds the page shows it and offers Stop, not Start."""
    page, console = _open(browser, server.url + "/", VIEWER_404)
    state: dict[str, Any] = {"mode": "idle", "status": "ready"}

    def health(route: Route) -> None:
        _json(route, {"status": "ok", "simulation": "running", "auth_required": False})

    page.route("**/api/health", health)
    page.route("**/api/sim/state", lambda route: _json(route, state))
    page.reload()
    expect(page.get_by_role("button", name="Start teaching")).to_be_enabled()
    page.wait_for_timeout(2500)  # idle: nothing to show
    expect(page.get_by_role("button", name="Stop and save")).to_be_disabled()
    state.clear()
    state.update(
        mode="teach",
        status="teaching",
        session_id="0123456789ab",
        scene="drill",
        name="started in the 3D view",
        time=3.0,
        progress="1 turn so far, about 3.0 s each; keep going (2 more to fit).",
        cycles=1,
        time_left_s=597.0,
    )
    expect(page.get_by_role("button", name="Stop and save")).to_be_enabled(timeout=5000)
    expect(page.get_by_role("button", name="Start teaching")).to_be_disabled()
    expect(page.locator("#teach-name")).to_have_value("started in the 3D view")
    expect(page.locator("#teach-live p.progress")).to_have_text(state["progress"])
    assert console.errors == []
    page.context.close()


def test_the_online_skill_is_shown_against_the_offline_fit_of_the_same_recording(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """After a session that learned online, the stop saves the recording and the online skill;
    one button fits the recording offline and shows both models side by side: a link to each,
    their periods and their errors against the recording."""
    page, console = _open(browser, server.url + "/", VIEWER_404)
    running = {"mode": "teach", "status": "teaching", "session_id": "0123456789ab", "cycles": 5}
    demo = {
        "id": "20261218T130000-eeeeffff",
        "name": "drill by hand",
        "n_samples": 6000,
        "duration_s": 12.0,
        "period_s": 2.4,
        "saved": True,
    }
    online = {
        "id": "20261218T130001-online01",
        "name": "drill by hand (online)",
        "demo_id": demo["id"],
        "period_s": 2.41,
    }
    offline = {
        "id": "20261218T130002-offlin01",
        "name": "drill by hand (offline)",
        "demo_id": demo["id"],
        "period_s": 2.38,
    }
    errors = {
        online["id"]: {"position": 0.0061, "orientation": 0.05},
        offline["id"]: {"position": 0.0042, "orientation": 0.04},
    }
    fits: list[dict[str, Any]] = []
    rollouts: list[tuple[str, dict[str, Any]]] = []

    def models(route: Route) -> None:
        if route.request.method != "POST":
            route.continue_()
            return
        fits.append(json.loads(route.request.post_data or "{}"))
        _json(route, offline)

    def rollout(route: Route) -> None:
        model_id = route.request.url.split("/api/models/")[1].split("/")[0]
        rollouts.append((model_id, json.loads(route.request.post_data or "{}")))
        period = online["period_s"] if model_id == online["id"] else offline["period_s"]
        _json(
            route,
            {
                "model_id": model_id,
                "period_s": period,
                "errors": {
                    c: {"mean": v, "max": 2 * v, "unit": "m" if c == "position" else "rad"}
                    for c, v in errors[model_id].items()
                },
            },
        )

    page.route(
        "**/api/health", lambda route: _json(route, {"status": "ok", "simulation": "running"})
    )
    page.route("**/api/sim/state", lambda route: _json(route, running))
    page.route("**/api/teach/stop", lambda route: _json(route, {**demo, "online_model": online}))
    page.route("**/api/models", models)
    page.route("**/api/models/*/rollout", rollout)
    page.reload()
    page.get_by_role("button", name="Stop and save").click()
    expect(page.locator("#teach-compare")).to_contain_text('"drill by hand (online)"')
    page.get_by_role("button", name="Fit offline and compare with the online skill").click()
    table = page.locator("#teach-compare-table")
    expect(table.locator("tr[data-key='period_s'] td")).to_have_text(["2.41 s", "2.38 s"])
    expect(table.locator("tr[data-key='position'] td")).to_have_text(["6.1 mm", "4.2 mm"])
    expect(table.locator("tr[data-key='orientation'] td").first).to_contain_text("0.05 rad")
    links = table.get_by_role("link")
    expect(links).to_have_text(["drill by hand (online)", "drill by hand (offline)"])
    assert links.first.get_attribute("href") == f"/api/models/{online['id']}"
    assert fits == [{"demo_id": demo["id"], "name": "drill by hand (offline)"}]
    # both rolled out over the whole recording (12 s at about 2.4 s a cycle), by the same request
    assert sorted(r[0] for r in rollouts) == sorted([online["id"], offline["id"]])
    assert rollouts[0][1] == rollouts[1][1] == {"periods": 6}
    assert console.errors == []
    page.context.close()
