"""The page's fit form and table editor against a real server in headless Chromium: a time
range dragged on the recording, the one-period switch, buttons held while their action runs,
the fit's named errors and kept span, and the collaboration table's ETag."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from playwright.sync_api import Browser, Page, Request, Route, expect

from tests.test_pages import (  # noqa: F401 (browser is a fixture)
    VIEWER_404,
    Server,
    _demo_mcap,
    _open,
    _start_server,
    _stop_server,
    browser,
    monkeypatch_module,
)

#: the synthetic demo: 4 cycles of 1.25 s at 100 Hz, its last sample at 4.99 s
DEMO_END_S = 4.99


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, monkeypatch_module: None) -> Iterator[Server]:  # noqa: F811
    srv = _start_server(tmp_path_factory.mktemp("page-fit-data"))
    upload = httpx.post(
        srv.url + "/api/demos",
        files={"file": ("circle.mcap", _demo_mcap(), "application/octet-stream")},
        data={"name": "four circles"},
        timeout=30.0,
    )
    assert upload.status_code == 201, upload.text
    yield srv
    _stop_server(srv)


def _open_fit(page: Page) -> None:
    page.locator("#demos-table tbody tr", has_text="four circles").get_by_role(
        "button", name="Fit four circles"
    ).click()
    expect(page.locator("#fit-recording figure[data-channel='recording'] svg.plot")).to_have_count(
        3
    )


def _drag(page: Page, start_s: float, end_s: float, panel: int = 0) -> None:
    """Drag across the recording's panel from `start_s` to `end_s` as a mouse would."""
    svg = page.locator("#fit-recording svg.plot").nth(panel)
    box = svg.bounding_box()
    assert box is not None
    attr = {k: float(svg.get_attribute(f"data-{k}") or "nan") for k in ("px0", "px1", "width")}
    scale = box["width"] / attr["width"]

    def x(t: float) -> float:
        return box["x"] + (attr["px0"] + t / DEMO_END_S * (attr["px1"] - attr["px0"])) * scale

    y = box["y"] + box["height"] / 2
    page.mouse.move(x(start_s), y)
    page.mouse.down()
    for k in range(1, 6):
        page.mouse.move(x(start_s + (end_s - start_s) * k / 5), y + k)
    page.mouse.up()


def test_range_dragged_on_the_recording_fills_the_fit_span(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    # today's API may refuse the span options (422); the page must send them all the same
    page, console = _open(browser, server.url + "/", [*VIEWER_404, ("/api/models", 422)])
    _open_fit(page)
    _drag(page, 1.0, 3.5)
    start = float(page.locator("#fit-start").input_value())
    end = float(page.locator("#fit-end").input_value())
    assert abs(start - 1.0) < 0.05 and abs(end - 3.5) < 0.05, (start, end)
    # the selection is drawn on every panel
    for rect in page.locator("#fit-recording svg.plot rect.selection").all():
        assert rect.get_attribute("hidden") is None
        assert float(rect.get_attribute("width") or 0) > 100

    page.get_by_label("This recording is one period").check()
    with page.expect_request(
        lambda r: r.url.endswith("/api/models") and r.method == "POST"
    ) as request:
        page.get_by_role("button", name="Fit model").click()
    body = request.value.post_data_json
    assert body["demo_id"] and body["one_period"] is True
    assert abs(body["start_s"] - start) < 1e-9 and abs(body["end_s"] - end) < 1e-9
    expect(page.locator("#fit-submit")).to_be_enabled()

    # cleared, the options are left out (the server finds the span itself) and the fit runs
    page.get_by_role("button", name="Clear range").click()
    page.get_by_label("This recording is one period").uncheck()
    assert page.locator("#fit-start").input_value() == ""
    expect(page.locator("#fit-recording svg.plot rect.selection").first).to_have_attribute(
        "hidden", ""
    )
    with page.expect_request(
        lambda r: r.url.endswith("/api/models") and r.method == "POST"
    ) as request:
        page.get_by_role("button", name="Fit model").click()
    body = request.value.post_data_json
    assert not {"start_s", "end_s", "one_period"} & set(body)
    expect(page.locator("#fit-status")).to_have_text('Fitted model "four circles".')
    assert console.errors == []
    page.context.close()


def test_fit_button_is_held_while_fitting_and_named_errors_are_shown(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """While the fit runs its button is disabled (a second click cannot start another); the
    summary's shape, timing and spread errors each say what they measure, its warnings show,
    and the kept span is drawn on the recording."""
    page, console = _open(browser, server.url + "/", VIEWER_404)
    held: list[Route] = []

    def hold_fits(route: Route) -> None:
        if route.request.method == "POST":
            held.append(route)  # answered below, once the page has been looked at
        else:
            route.continue_()

    page.route("**/api/models", hold_fits)
    _open_fit(page)
    button = page.get_by_role("button", name="Fit model")
    button.click()
    expect(page.locator("#fit-status")).to_have_text("Fitting…")
    expect(button).to_be_disabled()
    expect(button).to_have_attribute("aria-busy", "true")
    button.click(force=True)  # ignored while disabled
    page.wait_for_timeout(200)
    assert len(held) == 1

    # the summary of a fit that found the periodic part, as the fit reports it
    span = {"start_s": 0.6, "end_s": 4.35, "n_cycles": 3}

    def augmented(route: Route) -> None:
        response = route.fetch()
        body: dict[str, Any] = response.json()
        errors = body["metrics"]["errors"]
        scaled = {
            name: {
                c: {"mean": e["mean"] * f, "max": e["max"] * f, "unit": e["unit"]}
                for c, e in errors.items()
            }
            for name, f in (("shape", 1.0), ("timing", 3.0), ("spread", 0.5))
        }
        body["metrics"].update(
            scaled,
            span=span,
            period_verified=False,
            warnings=["the shape error is far above the recording's own spread"],
        )
        route.fulfill(response=response, json=body)

    augmented(held[0])  # the held fit goes to the server now; its answer is augmented
    expect(page.locator("#fit-status")).to_have_text('Fitted model "four circles".', timeout=15_000)
    expect(button).to_be_enabled()
    result = page.locator("#fit-result")
    measures = result.locator("dl.measures")
    expect(result.locator("table.errors thead")).to_contain_text("Shape error: mean")
    expect(result.locator("table.errors thead")).to_contain_text("Timing error: max")
    expect(result.locator("table.errors thead")).to_contain_text("Cycle-to-cycle spread: mean")
    expect(measures).to_contain_text("phase the fit assigned it")
    expect(measures).to_contain_text("forward in time from the start of the kept span")
    expect(measures).to_contain_text("the floor a model can reach")
    expect(result.locator("ul.warnings")).to_contain_text("far above the recording's own spread")
    expect(result.locator("ul.warnings")).to_contain_text("not verified")
    expect(result.locator("dl.facts")).to_contain_text("Kept span0.6 s to 4.35 s")
    expect(result.locator("dl.facts")).to_contain_text("Cycles used3")
    # the kept span is shaded on the recording, where the time axis puts 0.6 s and 4.35 s
    band = page.locator("#fit-recording svg.plot").first.locator("rect.span")
    expect(band).to_have_count(1)
    svg = page.locator("#fit-recording svg.plot").first
    px0, px1 = (float(svg.get_attribute(k) or "nan") for k in ("data-px0", "data-px1"))
    x = float(band.get_attribute("x") or "nan")
    w = float(band.get_attribute("width") or "nan")
    assert abs(x - (px0 + 0.6 / DEMO_END_S * (px1 - px0))) < 1.0
    assert abs(x + w - (px0 + 4.35 / DEMO_END_S * (px1 - px0))) < 1.0
    expect(page.locator("#fit-recording ul.legend")).to_contain_text("kept span")
    assert console.errors == []
    page.context.close()


def test_table_save_sends_if_match_and_a_stale_save_reloads(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """The table's GET carries an ETag; a save sends it as If-Match; on 412 (someone else
    saved meanwhile) the page reloads the table and says so. The first save's 412 is the
    test's (as if another editor had saved just before); the ETag is the server's own when it
    sends one."""
    page, console = _open(
        browser, server.url + "/", [*VIEWER_404, ("/api/collaboration/table", 412)]
    )
    gets: list[str] = []  # the ETag of each table the page read
    puts: list[Request] = []

    def table(route: Route) -> None:
        if route.request.method == "GET":
            response = route.fetch()
            etag = response.headers.get("etag") or f'"test-{len(gets) + 1}"'
            gets.append(etag)
            route.fulfill(response=response, headers={**response.headers, "etag": etag})
            return
        puts.append(route.request)
        if len(puts) == 1:
            route.fulfill(
                status=412,
                content_type="application/json",
                body=json.dumps({"detail": "the table changed since it was read"}),
            )
        else:
            route.continue_()

    page.route("**/api/collaboration/table", table)
    page.reload()
    expect(page.locator("body[data-ready='true']")).to_be_attached()
    field = page.get_by_label("Lateral stiffness (N/m)")
    expect(field).to_have_value("1000")
    field.fill("1111")
    page.get_by_role("button", name="Save table").click()
    error = page.locator("#collab-error")
    expect(error).to_contain_text("Someone else changed the table")
    assert puts[0].headers.get("if-match") == gets[0]
    expect(field).to_have_value("1000")  # the table as the server holds it now
    assert len(gets) == 2

    field.fill("1222")
    page.get_by_role("button", name="Save table").click()
    expect(page.locator("#collab-status")).to_have_text("Saved.")
    assert puts[1].headers.get("if-match") == gets[1]
    expect(error).to_be_empty()
    saved = httpx.get(server.url + "/api/collaboration/table", timeout=10.0).json()
    assert saved["lateral_stiffness"] == 1222
    assert console.errors == []
    page.context.close()


def test_model_download_is_named_after_the_model(
    browser: Browser,  # noqa: F811
    server: Server,
    tmp_path: Path,
) -> None:
    demo_id = httpx.get(server.url + "/api/demos", timeout=10.0).json()[0]["id"]
    fitted = httpx.post(
        server.url + "/api/models",
        json={"demo_id": demo_id, "name": "Drill skill (5 turns)", "n_basis": 10},
        timeout=30.0,
    )
    assert fitted.status_code == 201, fitted.text
    page, console = _open(browser, server.url + "/", VIEWER_404)
    row = page.locator("#models-table tbody tr", has_text="Drill skill (5 turns)")
    with page.expect_download() as download:
        row.get_by_role("link", name="JSON").click()
    assert download.value.suggested_filename == "drill-skill-5-turns.json"
    assert json.loads(Path(download.value.path()).read_text())["format"] == "rpdmp.skill"
    assert console.errors == []
    page.context.close()


def test_several_demos_are_chosen_and_fitted_together(
    browser: Browser,  # noqa: F811
    server: Server,
) -> None:
    """The fit form's multi-select adds other demos; the fit sends them all as demo_ids and the
    result lists the span each one kept."""
    upload = httpx.post(
        server.url + "/api/demos",
        files={"file": ("again.mcap", _demo_mcap(n_cycles=5.0), "application/octet-stream")},
        data={"name": "five more rounds"},
        timeout=30.0,
    )
    assert upload.status_code == 201, upload.text
    other = upload.json()["id"]
    page, console = _open(browser, server.url + "/", VIEWER_404)
    sent: list[dict[str, Any]] = []
    page.on(
        "request",
        lambda r: (
            sent.append(json.loads(r.post_data or "{}"))
            if r.method == "POST" and r.url.endswith("/api/models")
            else None
        ),
    )
    _open_fit(page)
    choices = page.locator("#fit-more-demos option")
    expect(choices).to_have_count(1)  # every demo but the one the form is open for
    expect(choices).to_have_text("five more rounds")
    page.locator("#fit-more-demos").select_option([other])
    page.get_by_role("button", name="Fit model").click()
    expect(page.locator("#fit-status")).to_have_text(
        'Fitted model "four circles and 1 more".', timeout=20_000
    )
    assert len(sent) == 1 and sent[0]["demo_ids"][1] == other and len(sent[0]["demo_ids"]) == 2
    assert "demo_id" not in sent[0]
    rows = page.locator("#fit-result table.demo-spans tbody tr")
    expect(rows).to_have_count(2)
    expect(rows.nth(1)).to_contain_text("five more rounds")
    expect(rows.nth(1)).to_contain_text(" s to ")
    assert console.errors == []
    page.context.close()
