"""20 clients upload and fit at once against a real uvicorn on 127.0.0.1: nothing lost; a fit
beyond the server's fit slots is answered 503 with Retry-After and tried again."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
import uvicorn

from app.main import create_app
from app.settings import Settings
from tests.conftest import mcap_bytes, periodic_demo

N_CLIENTS = 20


@pytest.fixture
def server(tmp_path: Path) -> Iterator[str]:
    settings = Settings(data_dir=tmp_path / "recordings", simulation=False)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))  # a free port chosen by the OS, held until uvicorn takes it
    port = sock.getsockname()[1]
    config = uvicorn.Config(create_app(settings), log_level="warning", lifespan="on")
    srv = uvicorn.Server(config)
    thread = threading.Thread(target=srv.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    for _ in range(200):
        if srv.started:
            break
        threading.Event().wait(0.05)
    assert srv.started, "uvicorn did not start"
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        srv.should_exit = True
        thread.join(timeout=10)
        sock.close()


def test_parallel_uploads_and_fits(server: str) -> None:
    files = [
        mcap_bytes(periodic_demo(seed=i, noise=1e-4, name=f"demo{i}")) for i in range(N_CLIENTS)
    ]

    def client_session(i: int) -> tuple[int, int, str, str]:
        with httpx.Client(base_url=server, timeout=120) as c:
            up = c.post("/api/demos", files={"file": (f"d{i}.mcap", files[i])})
            if up.status_code != 201:
                return up.status_code, 0, up.text, ""
            fit = c.post("/api/models", json={"demo_id": up.json()["id"], "n_basis": 15})
            while fit.status_code == 503 and "retry-after" in fit.headers:
                # every fit slot busy (RPDMP_HEAVY_WORKERS): come back, as the answer asks
                time.sleep(0.2)
                fit = c.post("/api/models", json={"demo_id": up.json()["id"], "n_basis": 15})
            return up.status_code, fit.status_code, up.json()["id"], fit.text

    with ThreadPoolExecutor(N_CLIENTS) as pool:
        results = list(pool.map(client_session, range(N_CLIENTS)))
    assert [(u, f) for u, f, _, _ in results] == [(201, 201)] * N_CLIENTS, results
    with httpx.Client(base_url=server) as c:
        demos = c.get("/api/demos").json()
        models = c.get("/api/models").json()
    assert sorted(d["name"] for d in demos) == sorted(f"demo{i}" for i in range(N_CLIENTS))
    assert len({d["id"] for d in demos}) == N_CLIENTS
    assert sorted(m["demo_id"] for m in models) == sorted(r[2] for r in results)
