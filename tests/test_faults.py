"""Fault injection on loopback: each class of hostile client the studio has met, as a test.

- back door: viser's internal port opened directly by another process;
- padded JSON: bodies far larger than any JSON route needs, declared or streamed;
- slow headers and slow bodies: connections that never finish their request, and a flood of
  them beyond the connection cap, while a real client is still answered;
- concurrent heavy work: fits and rollouts beyond the slots answered 503 with Retry-After,
  ``/api/health`` answered while every slot is busy;
- a teaching session stopped at once: refused like an upload that short.
"""

from __future__ import annotations

import asyncio
import inspect
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from app.api import connections, limits
from app.main import create_app
from app.settings import Settings
from tests.conftest import mcap_bytes, periodic_demo, serve

# ------------------------------------------------------------------------------ back door


def test_the_internal_viewer_port_refuses_a_direct_websocket(tmp_path: Path) -> None:
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    settings = Settings(data_dir=tmp_path, simulation=False, viewer=True, viser_port=0)
    app = create_app(settings)
    with serve(app) as url:
        viewer = app.state.viewer
        if viewer is None:
            pytest.skip("the 3D viewer could not start here")
        protocol = f"viser-v{viser.__version__}"
        for origin in (None, "http://evil.example", f"http://127.0.0.1:{viewer.port}"):
            with pytest.raises(InvalidStatus) as err:
                connect(
                    f"ws://127.0.0.1:{viewer.port}/",
                    subprotocols=[protocol],  # type: ignore[list-item]
                    origin=origin,  # type: ignore[arg-type]
                    open_timeout=10,
                )
            assert err.value.response.status_code == 403
        assert viewer.guard.accepted == 0
        # the studio's own port relays the same handshake
        ws_url = url.replace("http://", "ws://") + "/viewer"
        with connect(ws_url, subprotocols=[protocol], open_timeout=10) as ws:  # type: ignore[list-item]
            assert isinstance(ws.recv(timeout=10), bytes)
        assert viewer.guard.accepted == 1


# ------------------------------------------------------------------------------ padded JSON


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(data_dir=tmp_path, simulation=False))) as c:
        yield c


def test_a_padded_json_body_is_413_before_parsing(client: TestClient) -> None:
    body = b'{"version": 1' + b" " * (limits.MAX_JSON_BYTES + 10) + b"}"
    r = client.put(
        "/api/collaboration/table", content=body, headers={"content-type": "application/json"}
    )
    assert r.status_code == 413
    assert r.json()["detail"].startswith("request body too large: the limit is 1 MB")


def test_a_streamed_json_body_without_a_length_is_cut_at_the_limit(client: TestClient) -> None:
    sent = 0

    def chunks() -> Iterator[bytes]:
        nonlocal sent
        yield b'{"demo_id": "'
        for _ in range(64):  # 64 MB offered, in 1 MB pieces
            sent += 1
            yield b"x" * (1 << 20)
        yield b'"}'

    r = client.post("/api/models", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert "request body too large" in r.json()["detail"]


def test_an_upload_keeps_its_own_larger_limit(client: TestClient) -> None:
    r = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))})
    assert r.status_code == 201
    # a multipart body sent to a JSON route gets the JSON limit, not the upload's
    big = {"file": ("d.mcap", b"\0" * (2 * limits.MAX_JSON_BYTES))}
    assert client.post("/api/models", files=big).status_code == 413


# ------------------------------------------------------------------------------ slow clients


@pytest.fixture
def quick_timeouts(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(connections, "HEADER_TIMEOUT_S", 0.5)
    monkeypatch.setattr(connections, "BODY_IDLE_S", 0.5)
    monkeypatch.setattr(connections, "MAX_CONNECTIONS", 64)


def _closed_within(sock: socket.socket, seconds: float) -> bool:
    sock.settimeout(seconds)
    try:
        return sock.recv(1024) == b""
    except TimeoutError:
        return False
    except ConnectionResetError:
        return True


def test_half_sent_headers_and_stalled_bodies_are_closed(
    tmp_path: Path, quick_timeouts: None
) -> None:
    app = create_app(Settings(data_dir=tmp_path, simulation=False))
    with serve(app) as url:
        port = int(url.rsplit(":", 1)[1])
        head = socket.create_connection(("127.0.0.1", port))
        head.sendall(b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        body = socket.create_connection(("127.0.0.1", port))
        body.sendall(
            b"PUT /api/collaboration/table HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            b"Content-Type: application/json\r\nContent-Length: 1000\r\n\r\n{"
        )
        idle = socket.create_connection(("127.0.0.1", port))  # connects, sends nothing
        try:
            for sock in (head, body, idle):
                assert _closed_within(sock, 5.0)
            assert httpx.get(url + "/api/health", timeout=5).status_code == 200
        finally:
            for sock in (head, body, idle):
                sock.close()


def test_a_flood_of_half_open_connections_does_not_lock_out_a_real_client(
    tmp_path: Path, quick_timeouts: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(connections, "HEADER_TIMEOUT_S", 30.0)  # the cap, not the timeout
    app = create_app(Settings(data_dir=tmp_path, simulation=False))
    with serve(app) as url:
        port = int(url.rsplit(":", 1)[1])
        flood = []
        try:
            for _ in range(3 * connections.MAX_CONNECTIONS):
                sock = socket.create_connection(("127.0.0.1", port))
                sock.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n")
                flood.append(sock)
            t0 = time.monotonic()
            r = httpx.get(url + "/api/health", timeout=5)
            assert r.status_code == 200 and time.monotonic() - t0 < 5
            # the oldest half-open connections were closed to stay under the cap
            assert _closed_within(flood[0], 5.0)
            assert not _closed_within(flood[-1], 0.2)
        finally:
            for sock in flood:
                sock.close()


class _Transport:
    """Just enough of an asyncio transport for a protocol's bookkeeping."""

    def __init__(self) -> None:
        self.closed = False

    def get_extra_info(self, name: str, default: object = None) -> object:
        return default

    def is_closing(self) -> bool:
        return self.closed

    def close(self) -> None:
        self.closed = True


def test_connections_opened_together_get_header_deadlines_spread_apart() -> None:
    """A flood opened at once is closed (and reopened by its sender) over a span of time,
    not in one burst: each connection's header timeout is drawn from T to 1.5 T."""
    from uvicorn.server import ServerState

    loop = asyncio.new_event_loop()
    try:
        config = connections.uvicorn.Config(_never_called, **connections.uvicorn_options())
        config.load()
        state = ServerState()
        t = connections.HEADER_TIMEOUT_S
        start = loop.time()
        opened = []
        for _ in range(200):
            protocol = connections.GuardedH11Protocol(config, state, {}, _loop=loop)
            protocol.connection_made(_Transport())  # type: ignore[arg-type]
            opened.append(protocol)
        after = loop.time()
        deadlines = [p._deadline.when() for p in opened]
        assert all(start + t <= d <= after + 1.5 * t for d in deadlines)
        assert max(deadlines) - min(deadlines) > 0.25 * t  # spread, not one instant
        # every one of them waits for its request, oldest first, for the connection cap
        assert list(state.rpdmp_waiting) == opened  # type: ignore[attr-defined]
        for protocol in opened:
            protocol._header_timeout()  # the timer fires: the connection is let go
            assert protocol.transport.is_closing() and protocol._deadline is None
        assert not state.rpdmp_waiting  # type: ignore[attr-defined]
    finally:
        loop.close()


async def _never_called(scope: object, receive: object, send: object) -> None:
    raise AssertionError("no request reaches the app")


def test_a_flood_of_refusals_is_logged_at_a_bounded_rate() -> None:
    import logging

    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    log = logging.getLogger("rpdmp.test.flood")
    log.propagate = False
    log.addHandler(Keep())
    log.addFilter(connections.RateLimitFilter(every=60.0))
    for _ in range(10_000):
        log.error("socket.accept() out of system resource")
    log.error("another problem")
    assert [r.getMessage() for r in records] == [
        "socket.accept() out of system resource",
        "another problem",
    ]


# ------------------------------------------------------------------------------ heavy work


def test_heavy_work_beyond_the_slots_is_503_with_retry_after() -> None:
    release = asyncio.Event()
    started = 0

    async def work(scope: object, receive: object, send: object) -> None:
        nonlocal started
        started += 1
        await release.wait()
        await send({"type": "http.response.start", "status": 201, "headers": []})  # type: ignore[operator]
        await send({"type": "http.response.body", "body": b""})  # type: ignore[operator]

    guard = limits.HeavyWorkLimitMiddleware(work, slots=lambda: 2)  # type: ignore[arg-type]
    sent: list[dict[str, object]] = []

    async def send(message: dict[str, object]) -> None:
        sent.append(message)

    async def receive() -> dict[str, object]:
        return {"type": "http.request", "body": b""}

    def scope(path: str) -> dict[str, object]:
        return {"type": "http", "method": "POST", "path": path, "headers": []}

    async def scenario() -> None:
        running = [
            asyncio.create_task(guard(scope("/api/models"), receive, send)),  # type: ignore[arg-type]
            asyncio.create_task(guard(scope("/api/models/m1/rollout"), receive, send)),  # type: ignore[arg-type]
        ]
        await asyncio.sleep(0.01)
        assert started == 2 and guard.running == 2
        await guard(scope("/api/models/m1/rollout.mcap"), receive, send)  # type: ignore[arg-type]
        refusal = sent[0]
        assert refusal["status"] == 503
        assert (b"retry-after", str(limits.RETRY_AFTER_S).encode()) in refusal["headers"]  # type: ignore[operator]
        assert b"busy: 2 fit(s) or rollout(s) already running" in sent[1]["body"]  # type: ignore[operator]
        other = asyncio.create_task(guard(scope("/api/models/m1"), receive, send))  # type: ignore[arg-type]
        await asyncio.sleep(0.01)
        assert started == 3  # not a fit or a rollout: no slot needed
        release.set()
        await asyncio.gather(*running, other)
        assert guard.running == 0 and guard.refused == 1

    asyncio.run(scenario())


def test_concurrent_fits_beyond_the_slots_are_refused_and_health_answers(
    tmp_path: Path,
) -> None:
    settings = Settings(data_dir=tmp_path, simulation=False, heavy_workers=1)
    app = create_app(settings)
    long_demo = mcap_bytes(periodic_demo(n_cycles=40, rate=250, noise=0.001))
    with serve(app) as url:
        demo_id = httpx.post(
            url + "/api/demos", files={"file": ("d.mcap", long_demo)}, timeout=60
        ).json()["id"]
        answers: list[tuple[int, str | None]] = []

        def fit() -> None:
            r = httpx.post(
                url + "/api/models", json={"demo_id": demo_id, "n_basis": 60}, timeout=120
            )
            answers.append((r.status_code, r.headers.get("retry-after")))

        threads = [threading.Thread(target=fit) for _ in range(6)]
        for t in threads:
            t.start()
        health = [httpx.get(url + "/api/health", timeout=5).status_code for _ in range(5)]
        for t in threads:
            t.join(120)
    assert health == [200] * 5
    statuses = [status for status, _ in answers]
    assert statuses.count(201) >= 1 and statuses.count(503) >= 1, statuses
    assert set(statuses) <= {201, 503}
    assert all(retry == str(limits.RETRY_AFTER_S) for status, retry in answers if status == 503)


def test_health_runs_on_the_event_loop() -> None:
    """No thread-pool hop: the route is a coroutine with no (sync) dependencies."""
    from app.api import health

    route = next(r for r in health.router.routes if getattr(r, "path", "") == "/api/health")
    assert inspect.iscoroutinefunction(route.endpoint)  # type: ignore[attr-defined]
    assert route.dependant.dependencies == []  # type: ignore[attr-defined]


def test_heavy_workers_default_to_the_usable_cores() -> None:
    import os

    assert Settings().heavy_slots == len(os.sched_getaffinity(0))
    assert Settings.from_env({"RPDMP_HEAVY_WORKERS": "3"}).heavy_slots == 3
    with pytest.raises(ValueError, match="RPDMP_HEAVY_WORKERS"):
        Settings.from_env({"RPDMP_HEAVY_WORKERS": "0"})


# ------------------------------------------------------------------------------ teaching


def test_a_teaching_session_stopped_at_once_is_refused_like_a_short_upload(
    tmp_path: Path,
) -> None:
    settings = Settings(data_dir=tmp_path, simulation=True, viewer=False)
    with TestClient(create_app(settings)) as c:
        if c.app.state.sim is None:  # type: ignore[attr-defined]
            pytest.skip("the simulation could not start here")
        assert c.post("/api/teach/start", json={"scene": "free"}).status_code == 200
        state = c.get("/api/sim/state").json()
        p = [state["drag_target"]["position"][0] + 0.01, *state["drag_target"]["position"][1:]]
        body = {"position": p, "orientation": state["drag_target"]["orientation"]}
        assert c.post("/api/teach/target", json=body).status_code == 200  # the person's drag
        time.sleep(0.2)
        r = c.post("/api/teach/stop", json={"name": "at once"})
        assert r.status_code == 409
        assert "at least" in r.json()["detail"] and "0.5 s" in r.json()["detail"]
        assert c.get("/api/demos").json() == []
