"""Shared fixtures: synthetic periodic demonstrations, an API client on a temporary store, a
real uvicorn server on loopback (:func:`serve`) and headless Chromium (``browser``)."""

from __future__ import annotations

import os

# One BLAS thread: the suite shares two cores with parallel work, and OpenBLAS threads on a
# busy machine make small least-squares problems 10-100x slower. Must precede numpy's import.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import io
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.demo import Demonstration
from app.main import create_app
from app.mcap import write_demo
from app.settings import Settings

START_NS = 1_765_000_000_000_000_000


def periodic_demo(
    n_cycles: float = 4.0,
    period: float = 1.0,
    rate: float = 200.0,
    *,
    stiffness: bool = True,
    noise: float = 0.0,
    seed: int = 0,
    name: str = "circle",
) -> Demonstration:
    """A hand circling with a rocking wrist and a breathing stiffness (several cycles)."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(n_cycles * period * rate)) / rate
    w = 2 * np.pi / period
    p = np.c_[0.5 + 0.1 * np.cos(w * t), 0.1 * np.sin(w * t), 0.4 + 0.03 * np.sin(2 * w * t)]
    p = p + rng.normal(0.0, noise, p.shape)
    a = 0.3 * np.sin(w * t)
    q = np.c_[np.cos(a / 2), np.zeros_like(t), np.sin(a / 2) * 0.6, np.sin(a / 2) * 0.8]
    demo = Demonstration(t=t, position=p, orientation=q, name=name, scene="test", start_ns=START_NS)
    if stiffness:
        kt = t[::4]
        k = np.zeros((len(kt), 3, 3))
        k[:, 0, 0] = 400 + 100 * np.sin(w * kt)
        k[:, 1, 1] = 600.0
        k[:, 2, 2] = 800 + 50 * np.cos(w * kt)
        demo.stiffness_t, demo.stiffness = kt, k
    return demo


def mcap_bytes(demo: Demonstration) -> bytes:
    buf = io.BytesIO()
    write_demo(demo, buf)
    return buf.getvalue()


@pytest.fixture
def demo_factory() -> Callable[..., Demonstration]:
    return periodic_demo


@pytest.fixture
def demo_file() -> bytes:
    """A 4-cycle studio MCAP file (200 Hz, 1 s period, with stiffness)."""
    return mcap_bytes(periodic_demo())


@pytest.fixture
def settings(tmp_path) -> Settings:  # type: ignore[no-untyped-def]
    return Settings(data_dir=tmp_path / "recordings", simulation=False)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


@contextmanager
def sim_router_client(store: Any) -> Iterator[TestClient]:
    """A client of the simulation and teaching routes alone, on ``store``, with a running
    simulation (started and stopped with the app)."""
    from contextlib import asynccontextmanager

    from fastapi import FastAPI

    from app.api.sim import router
    from app.sim.service import SimService

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> Any:
        sim = SimService(store=store)
        sim.start()
        app.state.sim, app.state.store = sim, store
        try:
            yield
        finally:
            sim.stop()

    app = FastAPI(lifespan=lifespan)
    app.include_router(router)
    with TestClient(app) as c:
        yield c


CHROMIUM = Path("/usr/bin/chromium")
#: Debian's Chromium driven by Playwright, offline and without a GPU
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@contextmanager
def serve(app: Any, port: int | None = None, **options: Any) -> Iterator[str]:
    """``app`` on a real uvicorn server on 127.0.0.1 (in a thread, lifespan on) with the
    options ``rpdmp serve`` uses (see :func:`app.api.connections.uvicorn_options`) unless
    ``options`` override them; yields the base URL."""
    import uvicorn

    from app.api.connections import uvicorn_options

    port = free_port() if port is None else port
    kwargs = {**uvicorn_options(), "log_level": "warning", "lifespan": "on", **options}
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, **kwargs))
    thread = threading.Thread(target=srv.run, name=f"uvicorn-{port}", daemon=True)
    thread.start()
    deadline = time.monotonic() + 30.0
    while not srv.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError(f"uvicorn did not start on port {port}")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        srv.should_exit = True
        thread.join(10.0)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Debian Chromium (one per test module)."""
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} is missing (apt-get install -y chromium)", pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS, headless=True)
        yield b
        b.close()


def half_done_drill_report(**fields: Any) -> dict[str, Any]:
    """The report (``as_dict``) of a drill replay that turned -1.49 of -3 commanded turns:
    ``task_not_done`` at half the work; ``fields`` replace the report's own."""
    from app.sim.metrics import drill_progress
    from app.sim.reports import ReplayReport

    half = drill_progress(-1.49, -3.0)
    values: dict[str, Any] = {
        "scene": "drill",
        "periods": 3,
        "period_s": 2.5,
        "dt": 0.002,
        "status": "task_not_done",
        "reason": half.note,
        "task": half,
        "fraction_done": half.fraction_done,
        "wheel_turns": -1.49,
        "commanded_turns": -3.0,
        "all_turns_completed": False,
    }
    values.update(fields)
    return ReplayReport(**values).as_dict()
