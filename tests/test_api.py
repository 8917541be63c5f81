"""HTTP API against a temporary store: every endpoint, every refusal, status and message."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.mcap import read_demo
from app.settings import Settings, get_settings
from rpdmp import Skill
from tests.conftest import mcap_bytes, periodic_demo
from tests.test_mcap_io import good_poses, pose_file


def upload(client: TestClient, data: bytes, **form: str) -> Any:
    return client.post("/api/demos", files={"file": ("demo.mcap", data)}, data=form)


def store_files(settings: Settings) -> list[str]:
    root = settings.data_dir
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def store_files_under(client: TestClient, sub: str) -> list[str]:
    root = client.app.state.store.root / sub  # type: ignore[attr-defined]
    return sorted(p.name for p in root.iterdir())


@pytest.fixture
def demo_id(client: TestClient, demo_file: bytes) -> str:
    r = upload(client, demo_file)
    assert r.status_code == 201, r.text
    return str(r.json()["id"])


@pytest.fixture
def model(client: TestClient, demo_id: str) -> dict[str, Any]:
    r = client.post("/api/models", json={"demo_id": demo_id, "n_basis": 20})
    assert r.status_code == 201, r.text
    return dict(r.json())


def test_health(client: TestClient) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["auth_required"] is False


def test_upload_list_get_download_delete(client: TestClient, demo_file: bytes) -> None:
    r = upload(client, demo_file, name="my circle")
    assert r.status_code == 201
    s = r.json()
    assert s["name"] == "my circle" and s["n_samples"] == 800
    assert s["channels"] == ["position", "orientation", "stiffness"]
    assert s["period_s"] == pytest.approx(1.0, rel=5e-3)
    assert s["source"] == "studio" and s["topic"] == "/ee_pose"
    assert client.get("/api/demos").json() == [s]
    assert client.get(f"/api/demos/{s['id']}").json() == s
    r = client.get(f"/api/demos/{s['id']}/mcap")
    assert r.status_code == 200 and r.content == demo_file
    assert f'filename="{s["id"]}.mcap"' in r.headers["content-disposition"]
    r = client.get(f"/api/demos/{s['id']}/samples", params={"max_points": 10})
    assert r.status_code == 200 and len(r.json()["t"]) == 10
    assert client.delete(f"/api/demos/{s['id']}").status_code == 204
    assert client.get("/api/demos").json() == []
    r = client.get(f"/api/demos/{s['id']}")
    assert r.status_code == 404 and r.json() == {"detail": f"demo {s['id']!r} not found"}


def test_uploaded_name_defaults_to_the_recorded_name(client: TestClient) -> None:
    r = upload(client, mcap_bytes(periodic_demo(name="wipe")))
    assert r.json()["name"] == "wipe"


@pytest.mark.parametrize("path", ["/api/demos/nope", "/api/demos/nope/mcap"])
def test_unknown_demo_is_404(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 404 and r.json() == {"detail": "demo 'nope' not found"}
    assert client.delete("/api/demos/nope").status_code == 404


def test_recording_too_short_for_a_cycle_is_422_and_store_unchanged(
    client: TestClient, settings: Settings
) -> None:
    # 0.3 s of a 1.6 s cycle: no cycle can be learned from it
    short = periodic_demo(n_cycles=0.3 / 1.6, period=1.6, rate=200.0)
    before = store_files(settings)
    r = upload(client, mcap_bytes(short))
    assert r.status_code == 422
    assert "too short to hold a cycle" in r.json()["detail"]
    assert store_files(settings) == before
    assert client.get("/api/demos").json() == []


def test_still_recording_is_422(client: TestClient, settings: Settings) -> None:
    demo = periodic_demo(n_cycles=3.0)
    demo.position[:] = demo.position[0]
    demo.orientation[:] = demo.orientation[0]
    r = upload(client, mcap_bytes(demo))
    assert r.status_code == 422
    assert r.json()["detail"].endswith("the hand never moves; there is no cycle to learn")


def test_not_mcap_is_415_and_store_unchanged(client: TestClient, settings: Settings) -> None:
    before = store_files(settings)
    r = upload(client, b"hello world")
    assert r.status_code == 415
    assert r.json() == {
        "detail": "not an MCAP file: starts with b'hello wo', not the MCAP magic bytes"
    }
    assert store_files(settings) == before


def _bad_files() -> dict[str, tuple[bytes, str]]:
    nan, unit, back = good_poses(), good_poses(), good_poses()
    nan[3] = (nan[3][0], [float("nan"), 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    unit[4] = (unit[4][0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0])
    back[8], back[9] = back[9], back[8]
    return {
        "nan": (
            pose_file(nan),
            "position holds NaN or infinite values (1 samples, first at sample 3 of /ee_pose)",
        ),
        "non-unit": (
            pose_file(unit),
            "orientation is not a unit quaternion at sample 4 of "
            "/ee_pose (norm 2; tolerance 0.001)",
        ),
        "backwards": (
            pose_file(back),
            "pose timestamps go backwards at sample 9 of /ee_pose: 0.04 s after 0.045 s",
        ),
        "short": (
            pose_file(good_poses(10)),
            "too short: /ee_pose holds 10 pose samples, at least 16 are needed to hold a cycle",
        ),
        "no poses": (
            pose_file([], topic="/empty"),
            "no usable poses: no channel holds "
            "foxglove.PoseInFrame, foxglove.FrameTransform, geometry_msgs/msg/PoseStamped"
            " or TransformStamped messages in JSON, protobuf or CDR; channels: /empty "
            "(foxglove.PoseInFrame, 0 messages)",
        ),
    }


@pytest.mark.parametrize("case", ["nan", "non-unit", "backwards", "short", "no poses"])
def test_unusable_content_is_422_and_store_unchanged(
    client: TestClient, settings: Settings, case: str
) -> None:
    data, message = _bad_files()[case]
    before = store_files(settings)
    r = upload(client, data)
    assert r.status_code == 422
    assert r.json() == {"detail": message}
    assert store_files(settings) == before


def test_truncated_upload_is_422_saying_how_much_was_readable(
    client: TestClient, demo_file: bytes
) -> None:
    r = upload(client, demo_file[: len(demo_file) // 2])
    assert r.status_code == 422
    assert "truncated or corrupt" in r.json()["detail"]
    assert f"of {len(demo_file) // 2} bytes were readable" in r.json()["detail"]


def test_unknown_topic_is_422(client: TestClient, demo_file: bytes) -> None:
    r = upload(client, demo_file, topic="/nope")
    assert r.status_code == 422
    assert r.json() == {"detail": "topic '/nope' holds no usable poses; pose topics: /ee_pose"}


def test_upload_over_the_limit_is_413_and_nothing_is_written(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "r", simulation=False, max_upload_mb=0.05)
    with TestClient(create_app(settings)) as client:
        data = mcap_bytes(periodic_demo(n_cycles=20))
        assert len(data) > 0.05 * 2**20 + 64 * 1024
        before = store_files(settings)
        r = upload(client, data)
        assert r.status_code == 413
        assert r.json() == {
            "detail": "upload too large: the limit is 0.05 MB (RPDMP_MAX_UPLOAD_MB)"
        }

        # without a Content-Length the body is counted as it streams in
        def chunks() -> Any:
            yield b'--b\r\nContent-Disposition: form-data; name="file"; filename="a.mcap"\r\n\r\n'
            for _ in range(200):
                yield b"\0" * 1024

        r = client.post(
            "/api/demos",
            content=chunks(),
            headers={"content-type": "multipart/form-data; boundary=b"},
        )
        assert r.status_code == 413
        assert store_files(settings) == before


def test_missing_file_field_is_422(client: TestClient) -> None:
    r = client.post("/api/demos", data={"name": "x"})
    assert r.status_code == 422 and r.json() == {"detail": "File is required"}


def test_fit_model_reports_metrics(client: TestClient, model: dict[str, Any], demo_id: str) -> None:
    assert model["demo_id"] == demo_id and model["options"] == {"n_basis": 20}
    assert model["period_s"] == pytest.approx(1.0, rel=2e-3)
    assert model["n_cycles"] >= 3
    errors = model["metrics"]["errors"]
    assert set(errors) == {"position", "orientation", "stiffness"}
    assert errors["position"]["unit"] == "m" and errors["position"]["max"] < 2e-3
    assert errors["orientation"]["max"] < 1e-2 and errors["stiffness"]["mean"] < 5.0
    assert client.get("/api/models").json() == [model]
    assert client.get(f"/api/models/{model['id']}/summary").json() == model


def test_model_download_is_exactly_skill_to_dict(client: TestClient, model: dict[str, Any]) -> None:
    r = client.get(f"/api/models/{model['id']}")
    assert r.status_code == 200
    assert r.headers["content-disposition"] == f'attachment; filename="{model["id"]}.json"'
    doc = r.json()
    assert doc["format"] == "rpdmp.skill" and doc["version"] == 1
    skill = Skill.from_dict(doc)
    assert skill.to_dict() == doc
    jsonschema.validate(doc, client.get("/api/schemas/skill").json())


def test_fit_options_nested_flat_and_invalid(client: TestClient, demo_id: str) -> None:
    r = client.post(
        "/api/models", json={"demo_id": demo_id, "options": {"n_basis": 12, "orientation": "so3"}}
    )
    assert r.status_code == 201 and r.json()["options"] == {"n_basis": 12, "orientation": "so3"}
    assert Skill.from_dict(client.get(f"/api/models/{r.json()['id']}").json()).orientation == "so3"
    r = client.post("/api/models", json={"demo_id": demo_id, "n_basis": 1})
    assert r.status_code == 422
    assert r.json() == {"detail": "Number of basis functions must be at least 2"}
    r = client.post("/api/models", json={"demo_id": demo_id, "bogus": 1})
    assert r.status_code == 422 and r.json() == {"detail": "Bogus is not a setting here"}
    r = client.post("/api/models", json={"demo_id": "nope"})
    assert r.status_code == 404 and r.json() == {"detail": "demo 'nope' not found"}


def test_fit_of_an_aperiodic_demo_is_422(client: TestClient) -> None:
    demo = periodic_demo(stiffness=False)
    demo.position = np.c_[demo.t, demo.t**2, demo.t]  # a ramp: no cycle
    demo.orientation = np.tile([1.0, 0.0, 0.0, 0.0], (demo.n_samples, 1))
    r = upload(client, mcap_bytes(demo))
    assert r.status_code == 201 and r.json()["period_s"] is None
    models_before = store_files_under(client, "models")
    r = client.post("/api/models", json={"demo_id": r.json()["id"]})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("the demonstration cannot be fitted: ")
    assert store_files_under(client, "models") == models_before == []


def test_rollout_json_and_mcap(client: TestClient, model: dict[str, Any]) -> None:
    r = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 2, "dt": 0.005})
    assert r.status_code == 200
    out = r.json()
    n = round(2 * model["period_s"] / 0.005) + 1
    assert len(out["t"]) == n and np.shape(out["orientation"]) == (n, 4)
    assert np.shape(out["stiffness"]) == (n, 3, 3)
    assert out["errors"]["position"]["max"] < 3e-3
    skill = Skill.from_dict(client.get(f"/api/models/{model['id']}").json())
    np.testing.assert_allclose(out["position"], skill.rollout(n, dt=0.005)["position"])
    for url in (
        f"/api/models/{model['id']}/rollout?format=mcap",
        f"/api/models/{model['id']}/rollout.mcap",
    ):
        r = client.post(url, json={"periods": 2, "dt": 0.005})
        assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
        demo = read_demo(r.content)
        np.testing.assert_allclose(demo.position, out["position"])


def test_rollout_refusals(client: TestClient, model: dict[str, Any]) -> None:
    r = client.post("/api/models/nope/rollout", json={"periods": 1})
    assert r.status_code == 404 and r.json() == {"detail": "model 'nope' not found"}
    r = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 0})
    assert r.status_code == 422 and r.json() == {"detail": "Periods must be greater than 0"}
    # more than the limit: the step and then the periods are chosen to fit, and said
    r = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 1000, "dt": 0.0001})
    assert r.status_code == 200
    out = r.json()
    assert len(out["t"]) <= 50_000 and out["dt"] > 0.0001 and out["note"]
    assert out["periods"] * out["period_s"] == pytest.approx(out["t"][-1], abs=2 * out["dt"])


def test_rollout_without_its_demo_has_no_errors(
    client: TestClient, model: dict[str, Any], demo_id: str
) -> None:
    client.delete(f"/api/demos/{demo_id}")
    r = client.post(f"/api/models/{model['id']}/rollout", json={"periods": 1})
    assert r.status_code == 200 and r.json()["errors"] is None


def test_delete_model(client: TestClient, model: dict[str, Any]) -> None:
    assert client.delete(f"/api/models/{model['id']}").status_code == 204
    r = client.get(f"/api/models/{model['id']}")
    assert r.status_code == 404 and r.json() == {"detail": f"model {model['id']!r} not found"}
    assert client.delete(f"/api/models/{model['id']}").status_code == 404


def test_collaboration_table_get_put_validated(client: TestClient, settings: Settings) -> None:
    from rpdmp.collaboration import CollaborationTable

    default = CollaborationTable.default().to_dict()
    assert client.get("/api/collaboration/table").json() == default
    changed = {**default, "min_stiffness": 200.0}
    r = client.put("/api/collaboration/table", json=changed)
    assert r.status_code == 200 and r.json()["min_stiffness"] == 200.0
    assert client.get("/api/collaboration/table").json()["min_stiffness"] == 200.0
    before = store_files(settings)
    r = client.put("/api/collaboration/table", json={**default, "rows": 5})
    assert r.status_code == 422
    with pytest.raises(ValueError) as expected:
        CollaborationTable.from_dict({**default, "rows": 5})
    assert r.json() == {"detail": str(expected.value)}
    assert store_files(settings) == before
    assert client.get("/api/collaboration/table").json()["min_stiffness"] == 200.0
    schema = client.get("/api/schemas/collaboration_table").json()
    jsonschema.validate(default, schema)


def test_schemas(client: TestClient) -> None:
    assert client.get("/api/schemas").json() == ["collaboration_table", "skill"]
    r = client.get("/api/schemas/x")
    assert r.status_code == 404
    assert r.json() == {"detail": "no schema 'x'; schemas: collaboration_table, skill"}


def test_openapi_documents_every_route(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path in (
        "/api/health",
        "/api/demos",
        "/api/demos/{demo_id}",
        "/api/demos/{demo_id}/mcap",
        "/api/models",
        "/api/models/{model_id}",
        "/api/models/{model_id}/rollout",
        "/api/collaboration/table",
        "/api/schemas/{name}",
    ):
        assert path in spec["paths"], path
    assert client.get("/docs").status_code == 200


def test_settings_from_an_overridden_get_settings(tmp_path: Path) -> None:
    app = create_app()
    app.dependency_overrides[get_settings] = lambda: Settings(
        data_dir=tmp_path / "over", simulation=False
    )
    with TestClient(app) as client:
        assert upload(client, mcap_bytes(periodic_demo())).status_code == 201
    assert len(list((tmp_path / "over").glob("*.mcap"))) == 1


def test_client_without_lifespan_still_works(tmp_path: Path) -> None:
    client = TestClient(create_app(Settings(data_dir=tmp_path / "nolife", simulation=False)))
    assert client.get("/api/demos").json() == []
