"""Fitting and storing a model is one service function: the API route and the 3D viewer get the
same stored summary and the same domain errors, which the API maps to statuses in one table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api.errors import STATUS_OF
from app.fitting import FitError
from app.main import create_app
from app.modelling import fit_and_store, load_skill
from app.settings import Settings
from app.store import DamagedFileError, DemoStore, NotFoundError, StorageError
from tests.conftest import mcap_bytes, periodic_demo


def _ramp_bytes() -> bytes:
    demo = periodic_demo(stiffness=False, name="ramp")
    demo.position = np.c_[demo.t, demo.t**2, demo.t]  # nothing repeats
    demo.orientation = np.tile([1.0, 0.0, 0.0, 0.0], (demo.n_samples, 1))
    return mcap_bytes(demo)


def test_the_service_stores_the_model_with_its_summary(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    demo = store.add_demo(periodic_demo())
    summary = fit_and_store(store, demo["id"], {"n_basis": 15}, name="circle skill")
    assert summary["name"] == "circle skill" and summary["demo_id"] == demo["id"]
    assert summary["options"] == {"n_basis": 15}
    assert summary["channels"] == ["position", "orientation", "stiffness"]
    assert summary["period_s"] == pytest.approx(1.0, rel=1e-2)
    assert summary["metrics"]["shape"]["position"]["unit"] == "m"
    assert store.list_models() == [summary]
    skill, again = load_skill(store, summary["id"])
    assert again == summary and skill.period_ == pytest.approx(summary["period_s"])


def test_the_route_and_the_service_give_the_same_summary(tmp_path: Path) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path, simulation=False))) as c:
        r = c.post("/api/demos", files={"file": ("d.mcap", mcap_bytes(periodic_demo()))})
        demo_id = r.json()["id"]
        by_route = c.post("/api/models", json={"demo_id": demo_id, "n_basis": 15}).json()
        by_service = fit_and_store(c.app.state.store, demo_id, {"n_basis": 15})  # type: ignore[attr-defined]
    drop = {"id", "created"}
    metrics_drop = {"fit_time_s"}
    a = {k: v for k, v in by_route.items() if k not in drop}
    b = {k: v for k, v in by_service.items() if k not in drop}
    a["metrics"] = {k: v for k, v in a["metrics"].items() if k not in metrics_drop}
    b["metrics"] = {k: v for k, v in b["metrics"].items() if k not in metrics_drop}
    assert a == b


def test_the_service_raises_domain_errors_that_the_api_maps_in_one_table(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    with pytest.raises(NotFoundError, match="demo '20261216T000000-0000abcd' not found"):
        fit_and_store(store, "20261216T000000-0000abcd", {})
    ramp = store.add_demo_file(_ramp_bytes())
    with pytest.raises(FitError, match=r"^the demonstration cannot be fitted: "):
        fit_and_store(store, ramp["id"], {})
    assert store.list_models() == []
    with pytest.raises(NotFoundError, match="model 'nope' not found"):
        load_skill(store, "nope")
    model = store.add_model({"format": "rpdmp.skill", "version": 1}, {"name": "hollow"})
    with pytest.raises(DamagedFileError, match="the stored model is unreadable"):
        load_skill(store, model["id"])
    assert STATUS_OF[NotFoundError] == 404
    assert STATUS_OF[FitError] == 422
    assert STATUS_OF[DamagedFileError] == 409
    assert STATUS_OF[StorageError] == 507


def test_the_api_answers_the_services_errors_with_their_status_and_detail(
    tmp_path: Path,
) -> None:
    with TestClient(create_app(Settings(data_dir=tmp_path, simulation=False))) as c:
        r = c.post("/api/models", json={"demo_id": "20261216T000000-0000abcd"})
        assert (r.status_code, r.json()) == (
            404,
            {"detail": "demo '20261216T000000-0000abcd' not found"},
        )
        ramp = c.post("/api/demos", files={"file": ("r.mcap", _ramp_bytes())}).json()
        r = c.post("/api/models", json={"demo_id": ramp["id"]})
        assert r.status_code == 422
        assert r.json()["detail"].startswith("the demonstration cannot be fitted: ")
        for url in ("/api/models/nope", "/api/models/nope/summary"):
            assert c.get(url).json() == {"detail": "model 'nope' not found"}
        assert c.delete("/api/models/nope").status_code == 404


def test_the_viewer_fits_through_the_service_and_gets_its_errors(tmp_path: Path) -> None:
    pytest.importorskip("viser")
    from app.viewer.server import ViewerService

    store = DemoStore(tmp_path)
    viewer = ViewerService.__new__(ViewerService)  # no viser server: only the store is used
    viewer.store = store
    demo = store.add_demo(periodic_demo())
    summary = viewer.fit_demo(demo["id"])
    assert store.list_models() == [summary] and summary["demo_id"] == demo["id"]
    with pytest.raises(NotFoundError, match="not found"):
        viewer.fit_demo("20261216T000000-0000abcd")
