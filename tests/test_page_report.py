"""The page shows a replay report as the server words it: the status, the task's work done
against the work commanded (a half-done drill is "task not done", 50 %), and refusals in the
page's words. The simulation is off on this server: the replay route is answered by the test
with a report built by the studio's own report structure."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import Browser, Route, expect

from app.sim.metrics import drill_progress
from app.sim.reports import ReplayReport
from tests.test_pages import (  # noqa: F401 (browser is a fixture)
    VIEWER_404,
    Server,
    _open,
    _start_server,
    _stop_server,
    browser,
    monkeypatch_module,
)

MODEL = {
    "id": "20261218T120000-ccccdddd",
    "name": "drill taught clockwise",
    "created": "2026-12-18T12:00:00Z",
    "demo_id": None,
    "options": {},
    "channels": ["position", "orientation"],
    "period_s": 2.5,
    "n_cycles": 3,
    "metrics": {},
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, monkeypatch_module: None) -> Iterator[Server]:  # noqa: F811
    srv = _start_server(tmp_path_factory.mktemp("page-report-data"))
    yield srv
    _stop_server(srv)


def _json(route: Route, body: Any, status: int = 200) -> None:
    route.fulfill(status=status, content_type="application/json", body=json.dumps(body))


def half_done_report() -> dict[str, Any]:
    task = drill_progress(-1.49, -3.0)
    return ReplayReport(
        scene="drill",
        periods=3,
        period_s=2.5,
        dt=0.002,
        n_samples=3750,
        duration_s=7.5,
        status="task_not_done",
        reason=task.note,
        task=task,
        fraction_done=task.fraction_done,
        wheel_turns=-1.49,
        commanded_turns=-3.0,
        all_turns_completed=False,
        mean_position_error_m=0.074,
        max_position_error_m=0.12,
        grip_held=True,
    ).as_dict()


def test_a_half_done_replay_says_task_not_done(browser: Browser, server: Server) -> None:  # noqa: F811
    page, console = _open(browser, server.url + "/", VIEWER_404)
    page.route(
        "**/api/models",
        lambda route: _json(route, [MODEL]) if route.request.method == "GET" else route.fallback(),
    )
    answers: list[tuple[int, Any]] = [
        (200, {"report": half_done_report(), "demo": None, "demo_id": None}),
        (422, {"detail": "rules[4].zone/direction: overlaps rules[1] (both match zone 'far')"}),
    ]
    page.route("**/api/sim/replay", lambda route: _json(route, answers[0][1], answers[0][0]))
    page.reload()
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    expect(page.locator("#replay-model option")).to_have_count(1)
    page.locator("#replay-submit").click()
    report = page.locator("#replay-result div.report")
    expect(report.locator("p[data-status='task_not_done']")).to_contain_text("task not done")
    expect(report.locator("p[data-key='task']")).to_have_text(
        "Task done: -1.49 of -3.00 turns (50 %)"
    )
    expect(report.locator("dd[data-key='all_turns_completed']")).to_have_text("no")
    expect(report.locator("dd[data-key='wheel_turns']")).to_have_text("-1.49 turns")
    expect(report.locator("dd[data-key='commanded_turns']")).to_have_text("-3.00 turns")
    expect(report).not_to_contain_text("All commanded turns done: yes")
    answers.pop(0)
    page.locator("#replay-submit").click()
    expect(page.locator("#replay-error")).to_contain_text(
        "Rule 5, zone and direction: overlaps rule 2 (both match zone 'far')"
    )
    assert console.errors == [] or all("422" in e for e in console.errors), console.errors
    page.context.close()


def test_small_ranges_get_readable_ticks(browser: Browser, server: Server) -> None:  # noqa: F811
    page, console = _open(browser, server.url + "/", VIEWER_404)
    labels = page.evaluate(
        """async () => {
          const { niceTicks, tickLabel } = await import("./js/plot.js");
          return [[-0.0009, 0.0009], [0, 0.0107], [2950, 3050], [-0.03, 0.05]].map(([lo, hi]) => {
            const t = niceTicks(lo, hi, 3);
            return t.map((v) => tickLabel(v, t[1] - t[0]));
          });
        }"""
    )
    # an orientation a few mrad wide: more than a lone "0", in decimals, not exponents
    assert labels[0] == ["-0.0005", "0", "0.0005"]
    assert labels[1] == ["0", "0.005", "0.010"]
    assert labels[2] == ["2950", "3000", "3050"]
    assert all(len(ticks) >= 2 for ticks in labels)
    assert console.errors == []
    page.context.close()
