"""The page's time of each gizmo update: added by the page, taken out before viser reads it."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import msgspec
import pytest

from app.settings import Settings
from app.store import DemoStore
from app.viewer import ViewerService
from app.viewer.stamps import FIELD, MAX_LATE_S, PageStamps, inject, take_stamp


def update(**extra: Any) -> bytes:
    return msgspec.msgpack.encode(
        {
            "type": "TransformControlsUpdateMessage",
            "name": "/teach/target",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [0.5, 0.1, 0.3],
            "owner": "scene",
            **extra,
        }
    )


def test_the_stamp_is_taken_out_and_the_message_is_viser_s_own() -> None:
    stamps = PageStamps()
    out = take_stamp(update(**{FIELD: 1_700_000_000_250.0}), stamps)
    assert out == update()  # what viser decodes, field for field
    assert msgspec.msgpack.decode(out)["position"] == [0.5, 0.1, 0.3]
    # other messages pass untouched, stamped or not
    click = msgspec.msgpack.encode({"type": "GuiUpdateMessage", "id": "x", "updates": {}})
    assert take_stamp(click, stamps) is click
    assert take_stamp(update(), stamps) == update()
    big = b"rpdmp_t" + bytes(10_000)  # a render answer is never decoded
    assert take_stamp(big, stamps) is big


def test_page_times_become_studio_times_one_per_update() -> None:
    stamps = PageStamps()
    # the page's clock is 100 s behind the studio's; deliveries take 5 to 80 ms
    page = [10.000, 10.050, 10.100]
    delays = [0.080, 0.005, 0.030]
    for t, d in zip(page, delays, strict=True):
        stamps.receive(t * 1000.0, now=t + 100.0 + d)
    # the smallest delay is taken for the clocks' offset: every stamp 5 ms early at most
    got = [stamps.take(now=t + 100.2) for t in page]
    assert got == pytest.approx([t + 100.005 for t in page])
    assert stamps.take(now=110.3) is None  # none waiting
    # a stamp that cannot be the arriving update's (too old) is not used
    stamps.receive(20_000.0, now=120.0)
    assert stamps.take(now=120.0 + MAX_LATE_S + 0.5) is None


def test_the_viewer_page_gets_the_stamping_script(tmp_path: Path) -> None:
    html = b"<html><head><title>viser</title></head><body></body></html>"
    out = inject(html)
    assert b"rpdmp_t" in out and out.index(b"<script>") < out.index(b"</head>")
    assert inject(out) == out and inject(b"<p>no head</p>") == b"<p>no head</p>"
    # as the studio serves it: /viewer/ through the proxy
    from fastapi.testclient import TestClient

    from app.api.viewer_proxy import standalone_app

    settings = Settings(data_dir=tmp_path, simulation=False, viser_port=0, token="t0ken")
    viewer = ViewerService(settings, DemoStore(tmp_path), None, load_robot=False)
    viewer.start()
    try:
        with TestClient(standalone_app(viewer, settings, DemoStore(tmp_path))) as client:
            r = client.get("/viewer/", headers={"Authorization": "Bearer t0ken"})
            assert r.status_code == 200, r.text
            assert "TransformControlsUpdateMessage" in r.text and FIELD in r.text
            # and the stamp of a message on its way to viser goes to the live view
            assert viewer.live is not None
            assert viewer.from_page(update(**{FIELD: 5.0e12})) == update()
            taken = viewer.live.page_stamps.take()  # that update's time, on the studio's clock
            assert taken is not None and abs(taken - time.perf_counter()) < 1.0
    finally:
        viewer.stop()


def test_an_update_s_stamp_reaches_the_simulation() -> None:
    """The live view's gizmo callback sends the pose with the page's time of its move."""
    from app.viewer.live import LiveView

    sent: list[dict[str, Any]] = []

    class Sim:
        mode = "teach"

        def set_hand_target(self, position: Any, orientation: Any, **kwargs: Any) -> None:
            sent.append(kwargs)

    class Event:
        def __init__(self, phase: str) -> None:
            self.phase = phase

    live = LiveView.__new__(LiveView)  # only the gizmo path: no viser server needed
    live.sim = Sim()  # type: ignore[assignment]
    live.gizmo = type("G", (), {"position": (0.5, 0.0, 0.3), "wxyz": (1.0, 0.0, 0.0, 0.0)})()  # type: ignore[assignment]
    live.page_stamps = PageStamps()
    arrived = time.perf_counter()
    live.page_stamps.receive(1000.0, now=arrived)  # page time 1 s, arrived just now
    asyncio.run(live._on_gizmo(Event("update")))  # type: ignore[arg-type]
    assert sent[-1]["wait"] is False
    assert sent[-1]["stamp"] == pytest.approx(arrived)
    asyncio.run(live._on_gizmo(Event("update")))  # type: ignore[arg-type]
    assert "stamp" not in sent[-1]  # none left: the simulation stamps it on arrival
