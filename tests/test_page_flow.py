"""A person's whole path on the page, with the real PyBullet simulation: record a (scripted)
demonstration, fit it and compare with one button, replay it in its scene; and a hand-taught
session's live status from start to stop."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import Browser, expect

from tests.test_pages import (  # noqa: F401 (browser is a fixture)
    PHASE_PANELS,
    Server,
    _open,
    _start_server,
    _stop_server,
    browser,
)

#: each step (a scripted recording of 2 cycles, a fit, a replay of 1) takes well under this
FLOW_MS = 30_000


@pytest.fixture(scope="module")
def sim_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    mp = pytest.MonkeyPatch()
    mp.setenv("RPDMP_SIM", "1")
    srv = _start_server(tmp_path_factory.mktemp("page-flow-data"), simulation=True)
    yield srv
    _stop_server(srv)
    mp.undo()


def test_teach_save_fit_compare_replay(browser: Browser, sim_server: Server) -> None:  # noqa: F811
    page, console = _open(browser, sim_server.url + "/", [("/api/viewer", 404)])
    page.get_by_label("Periods to record").fill("2")
    page.locator("#teach-scene").select_option("drill")
    record = page.get_by_role("button", name="Record scripted demo")
    record.click()
    expect(record).to_be_disabled()  # held while the simulation records
    expect(page.get_by_role("button", name="Start teaching")).to_be_disabled()
    expect(page.locator("#teach-status")).to_contain_text("Recorded", timeout=FLOW_MS)
    expect(record).to_be_enabled()
    expect(page.locator("#demos-table tbody tr")).to_have_count(1)

    # one action: fit the new recording, show it against the reproduction
    page.get_by_role("button", name="and compare").click()
    expect(page.locator("#fit-status")).to_contain_text("Fitted model", timeout=FLOW_MS)
    expect(page.locator("#fit-result table.errors")).to_contain_text("position")
    roll = page.locator("#rollout-result")
    for channel, panels in PHASE_PANELS.items():
        expect(roll.locator(f"figure[data-channel='{channel}'] svg.plot")).to_have_count(
            len(panels), timeout=FLOW_MS
        )
        expect(
            roll.locator(f"figure[data-channel='{channel}'] svg.plot path.points.demo")
        ).to_have_count(len(panels))
    expect(page.locator("#models-table tbody tr")).to_have_count(1)

    # ... and replay in the scene it was taught in
    page.get_by_label("Periods to replay").fill("1")
    replay = page.get_by_role("button", name="in the drill scene")
    replay.click()
    expect(page.locator("#replay-submit")).to_be_disabled()
    report = page.locator("#replay-result div.report")
    expect(report).to_contain_text("Status:", timeout=FLOW_MS)
    expect(page.locator("#replay-submit")).to_be_enabled()
    # the report in words with units
    expect(report.locator("table.errors")).to_contain_text("Position error")
    expect(report.locator("table.errors")).to_contain_text(" mm")
    expect(report.locator("dd[data-key='duration_s']")).to_contain_text(" s")
    expect(report.locator("dd[data-key='wheel_turns']")).to_contain_text("turns")
    expect(report).to_contain_text("Wheel turns commanded")
    expect(page.locator("#replay-status")).to_contain_text("stored as the demonstration")
    expect(page.locator("#demos-table tbody tr")).to_have_count(2)  # the executed run
    assert console.errors == []
    page.context.close()


def test_hand_teaching_shows_the_live_status(browser: Browser, sim_server: Server) -> None:  # noqa: F811
    page, console = _open(browser, sim_server.url + "/", [("/api/viewer", 404)])
    start = page.get_by_role("button", name="Start teaching")
    stop = page.get_by_role("button", name="Stop and save")
    expect(stop).to_be_disabled()
    start.click()
    expect(page.locator("#teach-status")).to_contain_text("Teaching")
    expect(start).to_be_disabled()
    expect(page.get_by_role("button", name="Record scripted demo")).to_be_disabled()
    expect(stop).to_be_enabled()
    live = page.locator("#teach-live")
    expect(live).to_contain_text("Status:")
    # a person's hand moves the gizmo (the 3D view posts these targets)
    state = httpx.get(sim_server.url + "/api/sim/state", timeout=10.0).json()
    p0 = state["ee_position"]
    q0 = state["ee_orientation"]
    began = time.monotonic()
    while time.monotonic() - began < 1.5:
        a = 2 * math.pi * (time.monotonic() - began) / 1.0
        target = [p0[0] + 0.03 * math.cos(a) - 0.03, p0[1] + 0.03 * math.sin(a), p0[2]]
        r = httpx.post(
            sim_server.url + "/api/teach/target",
            json={"position": target, "orientation": q0},
            timeout=10.0,
        )
        assert r.status_code == 200, r.text
        time.sleep(0.05)
    # the page polls the session: the simulated time advances on screen
    first = live.locator("dd[data-key='time']").text_content()
    expect(live.locator("dd[data-key='time']")).not_to_have_text(first or "", timeout=5_000)
    expect(live.locator("dd[data-key='time']")).to_contain_text(" s")
    stop.click()
    expect(stop).to_be_disabled()
    expect(start).to_be_enabled(timeout=FLOW_MS)
    # saved: the page says what was stored and offers the one-step fit
    expect(page.locator("#teach-status")).to_contain_text("Saved")
    expect(page.locator("#teach-status")).to_contain_text("samples")
    expect(page.locator("#teach-error")).to_be_empty()
    expect(page.get_by_role("button", name="and compare")).to_be_visible()
    assert httpx.get(sim_server.url + "/api/sim/state", timeout=10.0).json()["mode"] == "idle"
    assert console.errors == []
    page.context.close()
