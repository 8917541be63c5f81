"""Fuzzing the OpenAPI document (schemathesis) against a store holding a demo and a model, with
the simulation running: no input makes the server answer 5xx, and every status it answers is
one the document declares for that operation.

Bounded to well under a minute: a fixed number of derandomised examples per operation. Half of
the cases that name a demo or a model name the stored one (random ids only ever reach 404), and
replays are cut to one period, unpaced. ``/api/teach/scripted`` is left out: each valid case
runs whole periods of physics (3-10 s here), its bounds are tested in the simulation's tests.
"""

from __future__ import annotations

import itertools
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import status_code_conformance

from app.main import create_app
from app.settings import Settings
from tests.conftest import mcap_bytes, periodic_demo

_ROOT = Path(tempfile.mkdtemp(prefix="rpdmp-fuzz-"))
_APP = create_app(
    Settings(data_dir=_ROOT / "recordings", simulation=True, viewer=False, max_upload_mb=1)
)
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP)
_IDS: dict[str, str] = {}
_TURN = itertools.count()
_SIM_RUNS = ("/api/sim/replay",)
_RAN: set[str] = set()


@pytest.fixture(scope="module", autouse=True)
def _stocked_store() -> Iterator[None]:
    """Start the app (store and simulation) and store one demo and one model."""
    # Loading the schema from the app may have run its lifespan already (schemathesis keeps
    # that client open): that simulation is stopped at the end too.
    sims = [getattr(_APP.state, "sim", None)]
    with TestClient(_APP) as client:
        demo = client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))})
        assert demo.status_code == 201, demo.text
        model = client.post("/api/models", json={"demo_id": demo.json()["id"]})
        assert model.status_code == 201, model.text
        _IDS.update(demo_id=demo.json()["id"], model_id=model.json()["id"])
        sims.append(_APP.state.sim)
        if sims[-1] is None:
            pytest.fail("the simulation did not start: its routes would only answer 503")
        yield
        sims.append(_APP.state.sim)
    for sim in sims:
        if sim is not None:
            sim.stop()
    shutil.rmtree(_ROOT, ignore_errors=True)


def _aim(case: schemathesis.Case) -> None:
    """Point every other case at the stored demo/model; keep simulation runs short."""
    real = next(_TURN) % 2 == 0
    for key in ("demo_id", "model_id"):
        if real and key in (case.path_parameters or {}):
            case.path_parameters[key] = _IDS[key]
    body = case.body
    if case.path in _SIM_RUNS:  # one real run per operation: each costs seconds of physics
        real = real and case.path not in _RAN
        _RAN.add(case.path) if real else None
    if isinstance(body, dict):
        if real:
            for key in ("demo_id", "model_id"):
                if key in body:
                    body[key] = _IDS[key]
        if case.path in _SIM_RUNS:
            body["periods"] = 1
            body["paced"] = False


def _examples(n: int) -> Any:
    return settings(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )


@schema.exclude(path_regex=r"^/api/(sim|teach)/").parametrize()
@_examples(20)
def test_no_server_errors_and_every_status_documented(case: schemathesis.Case) -> None:
    _aim(case)
    case.call_and_validate(checks=[not_a_server_error, status_code_conformance])


@schema.include(path_regex=r"^/api/(sim|teach)/").exclude(path="/api/teach/scripted").parametrize()
@_examples(6)
def test_simulation_routes(case: schemathesis.Case) -> None:
    _aim(case)
    case.call_and_validate(checks=[not_a_server_error, status_code_conformance])
