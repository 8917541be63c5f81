"""``rpdmp serve``'s server accepts new connections in small batches while the kernel queues
many: a flood of connections does not keep the requests of open ones waiting."""

from __future__ import annotations

import shutil
import subprocess
import threading
import time
from typing import Any

import httpx
import pytest

from app.api import connections
from tests.conftest import free_port


async def _hello(scope: dict[str, Any], receive: Any, send: Any) -> None:
    if scope["type"] == "lifespan":
        while True:
            message = await receive()
            done = message["type"].replace(".startup", ".startup.complete")
            done = done.replace(".shutdown", ".shutdown.complete")
            await send({"type": done})
            if message["type"] == "lifespan.shutdown":
                return
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": b"hello"})


def test_the_studio_server_accepts_in_small_batches_with_a_deep_kernel_queue() -> None:
    port = free_port()
    options = {**connections.uvicorn_options(), "backlog": connections.ACCEPT_BATCH}
    config = connections.uvicorn.Config(
        _hello, host="127.0.0.1", port=port, log_level="warning", **options
    )
    server = connections.StudioServer(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "the server did not start"
        time.sleep(0.05)
    try:
        assert httpx.get(f"http://127.0.0.1:{port}/", timeout=5).text == "hello"
        (listening,) = server.servers
        assert listening._backlog == connections.ACCEPT_BATCH < connections.BACKLOG  # type: ignore[attr-defined]
        if shutil.which("ss") is None:
            pytest.skip("no ss here to read the kernel's queue length")
        out = subprocess.run(
            ["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True, check=True
        ).stdout.split()
        assert out[2] == str(connections.BACKLOG), out  # LISTEN, queued, the queue's length
    finally:
        server.should_exit = True
        thread.join(10)
