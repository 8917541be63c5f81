"""The online skill against the offline fit, on the real studio: a person (scripted, through
the teaching API) wipes circles in free space until the online learner has the period; the page
stops and saves, fits the recording offline and shows both skills side by side. The numbers in
the page's table are the studio's own, read back through the API."""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Request, expect

from tests.test_pages import (  # noqa: F401 (browser is a fixture)
    VIEWER_404,
    Server,
    _open,
    _start_server,
    _stop_server,
    browser,
    monkeypatch_module,
)

pytestmark = pytest.mark.timeout(120)

#: the scripted person's circle: radius (m) and period (s, simulated), a target every 20 ms
RADIUS, PERIOD, DRAG_DT = 0.05, 1.5, 0.02


@pytest.fixture(scope="module")
def studio(tmp_path_factory: pytest.TempPathFactory, monkeypatch_module: None) -> Iterator[Server]:  # noqa: F811
    """A real studio with its simulation running (the 3D viewer off)."""
    srv = _start_server(tmp_path_factory.mktemp("page-online-data"), simulation=True)
    yield srv
    _stop_server(srv)


def _teach_until_learned(api: httpx.Client, timeout_s: float = 45.0) -> dict[str, Any]:
    """Start a free-space session and drag circles until the online learner is steady, and
    two turns more; returns the last feedback's ``online`` block."""
    start = api.post("/api/teach/start", json={"scene": "free", "name": "circles online"})
    assert start.status_code == 200, start.text
    state = api.get("/api/sim/state").json()
    hand = state.get("hand") or {}
    center = [float(v) for v in hand.get("position", (0.5, 0.0, 0.4))]
    quat = [float(v) for v in hand.get("orientation", (0.0, 1.0, 0.0, 0.0))]
    # the circle is paced on the simulated clock (the recording's), which a loaded machine
    # runs slower than the wall clock: a wall-clock drag would be uneven in the recording
    t0 = time.monotonic()
    deadline = t0 + timeout_s
    online: dict[str, Any] = {}
    sim_t0: float | None = None
    steady_at: float | None = None
    t = 0.0
    while time.monotonic() < deadline:
        a = 2.0 * math.pi * t / PERIOD
        ramp = min(1.0, t / 0.5)  # no jump from the hand's start
        target = [
            center[0] + ramp * RADIUS * math.cos(a) - ramp * RADIUS,
            center[1] + ramp * RADIUS * math.sin(a),
            center[2],
        ]
        answer = api.post("/api/teach/target", json={"position": target, "orientation": quat})
        assert answer.status_code == 200, answer.text
        fed = answer.json()
        online = fed.get("online") or online
        if online.get("steady") and steady_at is None:  # as the panel says it
            steady_at = t
        if steady_at is not None and t > steady_at + 2.0 * PERIOD:
            return online  # two more turns, so the offline fit has cycles enough too
        time.sleep(DRAG_DT)
        recorded = float(fed.get("recorded_s") or 0.0)
        sim_t0 = recorded if sim_t0 is None else sim_t0
        t = recorded - sim_t0
    raise AssertionError(f"the online learner did not learn in {timeout_s} s: {online}")


def _number(text: str) -> tuple[float, str]:
    """``"6.1 mm"`` -> (0.0061, "m"); ``"0.05 rad (2.9°)"`` -> (0.05, "rad"); ``"2.41 s"``."""
    m = re.match(r"\s*(-?[\d.]+(?:e-?\d+)?)\s*(mm|m|rad|s)\b", text)
    assert m, f"not a number with a unit: {text!r}"
    value, unit = float(m.group(1)), m.group(2)
    return (value / 1000.0, "m") if unit == "mm" else (value, unit)


def test_the_page_compares_the_real_online_skill_with_the_real_offline_fit(
    browser: Browser,  # noqa: F811
    studio: Server,
) -> None:
    api = httpx.Client(base_url=studio.url, timeout=30.0)
    page, console = _open(browser, studio.url + "/", VIEWER_404)
    learned = _teach_until_learned(api)
    rollouts: list[tuple[str, dict[str, Any]]] = []

    def on_request(request: Request) -> None:  # listens only: the studio answers
        if request.method == "POST" and request.url.endswith("/rollout"):
            model_id = request.url.split("/api/models/")[1].split("/")[0]
            rollouts.append((model_id, json.loads(request.post_data or "{}")))

    page.on("request", on_request)
    page.reload()  # the page shows the session the studio runs, with its Stop button
    stop = page.get_by_role("button", name="Stop and save")
    expect(stop).to_be_visible()
    stop.click()
    expect(page.locator("#teach-compare")).to_contain_text("circles online (online)")
    page.get_by_role("button", name="Fit offline and compare with the online skill").click()
    table = page.locator("#teach-compare-table")
    expect(table).to_be_visible(timeout=30_000)

    # the two models the table links to are the studio's: the online skill and the offline fit
    links = table.get_by_role("link")
    expect(links).to_have_count(2)
    ids = [str(links.nth(i).get_attribute("href")).rsplit("/", 1)[1] for i in range(2)]
    models = {m["id"]: m for m in api.get("/api/models").json()}
    assert set(ids) <= set(models), (ids, list(models))
    online, offline = models[ids[0]], models[ids[1]]
    assert online["name"] == "circles online (online)"
    assert online["demo_id"] == offline["demo_id"]
    assert online["metrics"]["period_source"] == "online"
    # the online skill's period is the learner's last two cycles' (it waited while the hand
    # held still before the stop)
    last_two = learned["cycle_periods_s"][-2:]
    assert online["period_s"] == pytest.approx(sum(last_two) / 2.0, rel=0.02)
    assert online["period_s"] == pytest.approx(PERIOD, rel=0.1)

    # the page rolled both out with the same request; the studio gives the same numbers again
    assert sorted(r[0] for r in rollouts) == sorted(ids)
    assert rollouts[0][1] == rollouts[1][1]
    body = rollouts[0][1]
    cells = {
        key: table.locator(f"tr[data-key='{key}'] td").all_inner_texts()
        for key in ("period_s", "position", "orientation")
    }
    for col, model_id in enumerate(ids):
        roll = api.post(f"/api/models/{model_id}/rollout", json=body)
        assert roll.status_code == 200, roll.text
        real = roll.json()
        value, unit = _number(cells["period_s"][col])
        assert unit == "s"
        assert value == pytest.approx(real["period_s"], abs=0.006)
        for channel in ("position", "orientation"):
            shown, shown_unit = _number(cells[channel][col])
            err = real["errors"][channel]
            assert shown_unit == err["unit"]
            # the page shows 2-3 significant digits
            assert shown == pytest.approx(err["mean"], rel=0.05, abs=1e-6), (channel, col)
    # both skills are real fits of a circle of 5 cm: errors well under its size (the offline
    # period of this short recording, cut at the first drag, comes out about 1.3 % short, and
    # its timing error grows over the periods compared)
    for col in range(2):
        assert _number(cells["position"][col])[0] < 0.5 * RADIUS, cells
    assert console.errors == []
    page.context.close()
    api.close()
