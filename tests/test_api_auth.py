"""Access token: every /api route but /api/health needs the bearer token when one is set."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings, SettingsError
from tests.conftest import mcap_bytes, periodic_demo

TOKEN = "s3cret-token"


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(data_dir=tmp_path / "r", simulation=False, token=TOKEN, host="0.0.0.0")
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("GET", "/api/demos"),
        ("POST", "/api/demos"),
        ("GET", "/api/demos/x"),
        ("GET", "/api/demos/x/mcap"),
        ("DELETE", "/api/demos/x"),
        ("POST", "/api/models"),
        ("GET", "/api/models"),
        ("GET", "/api/models/x"),
        ("POST", "/api/models/x/rollout"),
        ("GET", "/api/collaboration/table"),
        ("PUT", "/api/collaboration/table"),
        ("GET", "/api/schemas/skill"),
    ],
)
def test_requests_without_the_token_are_401(client: TestClient, method: str, path: str) -> None:
    r = client.request(method, path)
    assert r.status_code == 401
    assert r.json() == {"detail": "missing access token: send 'Authorization: Bearer <token>'"}
    assert r.headers["www-authenticate"] == "Bearer"
    r = client.request(method, path, headers={"Authorization": "Bearer wrong"})
    assert r.status_code == 401 and r.json() == {"detail": "invalid access token"}


def test_with_the_token_everything_works_and_health_stays_open(client: TestClient) -> None:
    assert client.get("/api/health").json()["auth_required"] is True
    auth = {"Authorization": f"Bearer {TOKEN}"}
    r = client.post(
        "/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))}, headers=auth
    )
    assert r.status_code == 201
    assert len(client.get("/api/demos", headers=auth).json()) == 1


def test_refused_upload_without_token_stores_nothing(client: TestClient, tmp_path: Path) -> None:
    client.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))})
    assert list((tmp_path / "r").glob("*.mcap")) == []


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.5", "::", "example.org"])
def test_non_loopback_bind_needs_a_token(host: str) -> None:
    with pytest.raises(SettingsError, match=f"refusing to bind {host} without an access token"):
        Settings(host=host).validated()
    with pytest.raises(SettingsError, match="RPDMP_TOKEN"):
        Settings.from_env({"RPDMP_HOST": host})
    assert Settings.from_env({"RPDMP_HOST": host, "RPDMP_TOKEN": "t"}).token == "t"


def test_settings_from_environment_and_overrides(tmp_path: Path) -> None:
    env = {
        "RPDMP_DATA_DIR": str(tmp_path),
        "RPDMP_PORT": "9001",
        "RPDMP_MAX_UPLOAD_MB": "12.5",
        "RPDMP_HOST": "localhost",
    }
    s = Settings.from_env(env)
    assert (s.data_dir, s.port, s.max_upload_mb, s.host) == (tmp_path, 9001, 12.5, "localhost")
    assert s.max_upload_bytes == int(12.5 * 2**20)
    assert Settings.from_env(env, port=8123, host=None).port == 8123
    with pytest.raises(SettingsError, match="RPDMP_PORT: expected an integer, got 'x'"):
        Settings.from_env({"RPDMP_PORT": "x"})
    with pytest.raises(SettingsError, match="RPDMP_MAX_UPLOAD_MB: expected > 0"):
        Settings.from_env({"RPDMP_MAX_UPLOAD_MB": "0"})
