"""Fits in worker processes: the same stored model and the same errors as in the server's
threads; a worker killed mid-job answers 503 with a detail and the next job runs."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.demo import Demonstration
from app.fitting import FitError
from app.main import create_app
from app.settings import Settings
from app.workpool import WORKER_NICE, WorkerLostError, WorkPool, fit_job
from tests.conftest import mcap_bytes, periodic_demo


@pytest.fixture(scope="module")
def pooled(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    data = tmp_path_factory.mktemp("pooled")
    settings = Settings(data_dir=data, simulation=False, work_processes=True, heavy_workers=1)
    with TestClient(create_app(settings)) as c:
        yield c


def _upload(c: TestClient, **kw: object) -> str:
    r = c.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo(**kw)))})  # type: ignore[arg-type]
    assert r.status_code in (200, 201), r.text  # 200: the same file is stored already
    return str(r.json()["id"])


def test_the_route_fits_in_a_worker_process_and_stores_the_model(pooled: TestClient) -> None:
    pool = pooled.app.state.pool  # type: ignore[attr-defined]
    assert isinstance(pool, WorkPool) and pool.pids() and os.getpid() not in pool.pids()
    assert pool.run(os.nice, 0) >= min(19, os.nice(0) + WORKER_NICE)  # requests go first
    demo_id = _upload(pooled)
    r = pooled.post("/api/models", json={"demo_id": demo_id, "n_basis": 15, "name": "pooled"})
    assert r.status_code == 201, r.text
    summary = r.json()
    assert summary["name"] == "pooled" and summary["demo_id"] == demo_id
    assert summary["channels"] == ["position", "orientation", "stiffness"]
    assert summary["period_s"] == pytest.approx(1.0, rel=1e-2)
    assert pooled.get(f"/api/models/{summary['id']}/summary").json() == summary
    two = pooled.post("/api/models", json={"demo_ids": [demo_id, _upload(pooled, n_cycles=5)]})
    assert two.status_code == 201, two.text
    assert [d["demo_id"] for d in two.json()["metrics"]["demos"]] == two.json()["demo_ids"]
    assert two.json()["demo_ids"][0] == demo_id


def test_an_uploaded_demo_goes_to_the_worker_decoded_and_fits_as_its_file_does(
    pooled: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    pool = pooled.app.state.pool  # type: ignore[attr-defined]
    real_run = pool.run
    sent: list[object] = []

    def spy(fn: Any, *args: Any) -> Any:
        if fn is fit_job:
            sent.extend(args[0])
        return real_run(fn, *args)

    monkeypatch.setattr(pool, "run", spy)
    demo_id = _upload(pooled, n_cycles=6, seed=3)
    r = pooled.post("/api/models", json={"demo_id": demo_id, "n_basis": 15})
    assert r.status_code == 201, r.text
    # decoded once, at upload: the worker got the arrays, not the path to read again
    assert len(sent) == 1 and isinstance(sent[0], Demonstration)
    store = pooled.app.state.store  # type: ignore[attr-defined]
    by_file, _, _ = real_run(
        fit_job, [(str(store.demo_path(demo_id)), None)], {"n_basis": 15}, None
    )
    stored = pooled.get(f"/api/models/{r.json()['id']}").json()
    assert stored == json.loads(json.dumps(by_file))


def test_rollouts_run_in_a_worker_and_match_the_in_thread_answer(
    pooled: TestClient, tmp_path: Path
) -> None:
    demo_id = _upload(pooled)
    model = pooled.post("/api/models", json={"demo_id": demo_id, "n_basis": 15}).json()
    body = {"periods": 2, "dt": 0.005}
    by_pool = pooled.post(f"/api/models/{model['id']}/rollout", json=body)
    assert by_pool.status_code == 200, by_pool.text
    mcap = pooled.post(f"/api/models/{model['id']}/rollout.mcap", json=body)
    assert mcap.status_code == 200 and mcap.content[:5] == b"\x89MCAP"
    pooled_store = pooled.app.state.store  # type: ignore[attr-defined]
    with TestClient(create_app(Settings(data_dir=pooled_store.root, simulation=False))) as c:
        assert c.app.state.pool is None  # type: ignore[attr-defined]
        in_thread = c.post(f"/api/models/{model['id']}/rollout", json=body)
        mcap_in_thread = c.post(f"/api/models/{model['id']}/rollout.mcap", json=body)
    assert by_pool.json() == in_thread.json()
    assert by_pool.json()["errors"]["position"]["unit"] == "m"
    assert len(mcap.content) == len(mcap_in_thread.content)


def test_a_fit_error_in_a_worker_is_mapped_as_in_the_server(pooled: TestClient) -> None:
    demo_id = _upload(pooled)
    r = pooled.post("/api/models", json={"demo_id": demo_id, "period_s": 3000})
    assert r.status_code == 422 and "period" in r.json()["detail"], r.text


def test_a_worker_killed_before_the_fit_answers_503_and_the_pool_recovers(
    pooled: TestClient,
) -> None:
    pool = pooled.app.state.pool  # type: ignore[attr-defined]
    demo_id = _upload(pooled)
    for pid in pool.pids():
        os.kill(pid, signal.SIGKILL)
    time.sleep(0.5)  # the pool's manager notices the dead worker
    r = pooled.post("/api/models", json={"demo_id": demo_id, "n_basis": 15})
    assert r.status_code == 503, r.text
    assert "worker process" in r.json()["detail"] and "try again" in r.json()["detail"]
    again = pooled.post("/api/models", json={"demo_id": demo_id, "n_basis": 15})
    assert again.status_code == 201, again.text


def test_a_worker_killed_mid_job_raises_worker_lost_and_the_next_job_runs() -> None:
    pool = WorkPool(1)
    try:
        pool.start()
        outcome: list[BaseException | None] = []

        def sleeper() -> None:
            try:
                pool.run(time.sleep, 30)
                outcome.append(None)
            except BaseException as exc:  # recorded for the assertion
                outcome.append(exc)

        thread = threading.Thread(target=sleeper)
        thread.start()
        time.sleep(0.5)  # the job is running in the worker
        (pid,) = pool.pids()
        os.kill(pid, signal.SIGKILL)
        thread.join(10)
        assert not thread.is_alive()
        assert len(outcome) == 1 and isinstance(outcome[0], WorkerLostError)
        assert "stopped before answering" in str(outcome[0])
        assert pool.run(abs, -3) == 3
        assert pool.pids() and pid not in pool.pids()
    finally:
        pool.shutdown()
    with pytest.raises(WorkerLostError, match="shutting down"):
        pool.run(abs, -3)


def test_errors_raised_in_a_worker_arrive_with_their_type_and_message(tmp_path: Path) -> None:
    pool = WorkPool(1)
    try:
        with pytest.raises(ValueError, match="workers"):
            WorkPool(0)
        missing = str(tmp_path / "gone.mcap")
        with pytest.raises(Exception, match=r"gone\.mcap"):
            pool.run(fit_job, [(missing, None)], {}, None)
        path = tmp_path / "circle.mcap"
        path.write_bytes(mcap_bytes(periodic_demo()))
        with pytest.raises(FitError, match="period"):
            pool.run(fit_job, [(str(path), None)], {"period_s": 3000}, None)
        skill, metrics, channels = pool.run(fit_job, [(str(path), None)], {"n_basis": 15}, None)
        assert skill["format"] == "rpdmp.skill" and channels[0] == "position"
        assert metrics["period_s"] == pytest.approx(1.0, rel=1e-2)
    finally:
        pool.shutdown()


@pytest.mark.parametrize(("env", "expected"), [(None, True), ("0", False), ("1", True)])
def test_rpdmp_serve_runs_fits_in_worker_processes_unless_told_otherwise(
    env: str | None, expected: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from app.api import connections
    from app.cli import main

    served: list[object] = []
    monkeypatch.setattr(connections, "serve", lambda app, *a: served.append(app))
    for name in ("raise_descriptor_limit", "install_log_limits", "freeze_startup_objects"):
        monkeypatch.setattr(connections, name, lambda: None)
    if env is None:
        monkeypatch.delenv("RPDMP_WORK_PROCESSES", raising=False)
    else:
        monkeypatch.setenv("RPDMP_WORK_PROCESSES", env)
    assert main(["serve", "--data", str(tmp_path), "--no-sim"]) == 0
    (app,) = served
    assert app.state.settings_override.work_processes is expected  # type: ignore[attr-defined]
