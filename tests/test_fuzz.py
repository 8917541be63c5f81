"""Fuzzing the OpenAPI spec (schemathesis): no input makes the server answer 5xx.

Bounded to about a minute: a fixed number of derandomised examples per operation.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from app.main import create_app
from app.settings import Settings

_ROOT = Path(tempfile.mkdtemp(prefix="rpdmp-fuzz-"))
_APP = create_app(Settings(data_dir=_ROOT / "recordings", simulation=False, max_upload_mb=1))
# The simulation routes answer 503 by design while the simulation is off (as here): they are
# fuzzed by the simulation's own tests, with the simulation running.
schema = schemathesis.openapi.from_asgi("/openapi.json", _APP).exclude(
    path_regex=r"^/api/(sim|teach)/"
)


@pytest.fixture(scope="module", autouse=True)
def _remove_store() -> Iterator[None]:
    yield
    shutil.rmtree(_ROOT, ignore_errors=True)


@schema.parametrize()
@settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)
def test_no_server_errors(case: schemathesis.Case) -> None:
    case.call_and_validate(checks=[not_a_server_error])
