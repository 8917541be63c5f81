"""A store whose folder was tampered with still opens and answers with a detail: files where
folders belong and folders where files belong are moved aside, symbolic links are never
followed, a model without its summary is repaired or quarantined, a damaged fit report or an
invalid stored table is refused with a detail, a full system temporary folder is 507, and
identical bytes uploaded again answer with the stored demo."""

from __future__ import annotations

import errno
import hashlib
import json
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings
from app.store import DemoStore
from rpdmp.collaboration import CollaborationTable
from tests.conftest import mcap_bytes, periodic_demo


def _client(root: Path) -> TestClient:
    return TestClient(create_app(Settings(data_dir=root, simulation=False)))


def _upload(c: TestClient, data: bytes, **form: str) -> Any:
    return c.post("/api/demos", files={"file": ("d.mcap", data)}, data=form)


# ------------------------------------------------------------------------ folders and files


@pytest.mark.parametrize("folder", ["models", ".tmp", "quarantine"])
def test_a_file_where_a_folder_belongs_is_moved_aside_and_reported(
    tmp_path: Path, folder: str, caplog: pytest.LogCaptureFixture
) -> None:
    DemoStore(tmp_path)
    if (tmp_path / folder).is_dir():  # quarantine/ is made when first needed
        (tmp_path / folder).rmdir()
    (tmp_path / folder).write_text("not a folder")
    with _client(tmp_path) as c:
        assert _upload(c, mcap_bytes(periodic_demo())).status_code == 201
        r = c.post("/api/models", json={"demo_id": c.get("/api/demos").json()[0]["id"]})
        assert r.status_code == 201
        assert [m["id"] for m in c.get("/api/models").json()] == [r.json()["id"]]
    aside = list(tmp_path.glob(f"{folder}.broken-*"))
    assert len(aside) == 1 and aside[0].read_text() == "not a folder"
    assert (tmp_path / folder).is_dir() or folder == "quarantine"
    store = DemoStore(tmp_path)
    assert store.repairs == []  # reported once, when it was moved
    assert any("a file where the store's folder belongs" in r.getMessage() for r in caplog.records)


def test_the_repairs_are_listed_on_the_store(tmp_path: Path) -> None:
    DemoStore(tmp_path)
    (tmp_path / "models").rmdir()
    (tmp_path / "models").write_text("x")
    store = DemoStore(tmp_path)
    assert len(store.repairs) == 1
    assert store.repairs[0].startswith("models: a file where the store's folder belongs")


def test_collaboration_json_as_a_folder_is_moved_aside_at_start(tmp_path: Path) -> None:
    (tmp_path / "collaboration.json").mkdir(parents=True)
    (tmp_path / "collaboration.json" / "inner").write_text("x")
    with _client(tmp_path) as c:
        r = c.get("/api/collaboration/table")
        assert r.status_code == 200
        assert r.json() == CollaborationTable.default().to_dict()
    assert len(list(tmp_path.glob("collaboration.json.broken-*"))) == 1


def test_collaboration_json_turned_into_a_folder_while_running_is_409_and_a_put_fixes_it(
    tmp_path: Path,
) -> None:
    with _client(tmp_path) as c:
        default = c.get("/api/collaboration/table").json()
        (tmp_path / "collaboration.json").mkdir()
        r = c.get("/api/collaboration/table")
        assert r.status_code == 409
        assert r.json()["detail"] == (
            "the stored collaboration table is a folder, not a file; PUT a new table to replace it"
        )
        assert c.put("/api/collaboration/table", json=default).status_code == 200
        assert c.get("/api/collaboration/table").json() == default


def test_a_stored_table_that_parses_but_is_invalid_is_refused_with_a_detail(
    tmp_path: Path,
) -> None:
    with _client(tmp_path) as c:
        default = c.get("/api/collaboration/table").json()
        broken = json.loads(json.dumps(default))
        broken["rules"][0]["zone"] = "on_the_moon"
        (tmp_path / "collaboration.json").write_text(json.dumps(broken))
        r = c.get("/api/collaboration/table")
        assert r.status_code == 409
        detail = r.json()["detail"]
        assert detail.startswith("the stored collaboration table is not a valid table (")
        assert "on_the_moon" in detail
        assert detail.endswith("PUT a new table to replace it")
        (tmp_path / "collaboration.json").write_text(json.dumps({"rows": []}))
        assert c.get("/api/collaboration/table").status_code == 409
        assert c.put("/api/collaboration/table", json=default).status_code == 200
        assert c.get("/api/collaboration/table").json() == default


# ------------------------------------------------------------------------ symbolic links


def test_symbolic_links_out_of_the_data_folder_are_never_followed(tmp_path: Path) -> None:
    root, outside = tmp_path / "r", tmp_path / "outside"
    outside.mkdir()
    secret = outside / "secret.mcap"
    secret.write_bytes(mcap_bytes(periodic_demo(name="secret")))
    (outside / "models").mkdir()
    (outside / "table.json").write_text(json.dumps(CollaborationTable.default().to_dict()))
    root.mkdir()
    (root / "20261216T000000-0000abcd.mcap").symlink_to(secret)
    (root / "models").symlink_to(outside / "models", target_is_directory=True)
    (root / "collaboration.json").symlink_to(outside / "table.json")
    with _client(root) as c:
        assert c.get("/api/demos").json() == []
        assert c.get("/api/demos/20261216T000000-0000abcd/mcap").status_code == 404
        assert c.get("/api/models").json() == []
        assert c.get("/api/collaboration/table").status_code == 200
    assert not (root / "models").is_symlink() and (root / "models").is_dir()
    assert len(list(root.glob("*.broken-*"))) == 3
    assert secret.exists() and (outside / "models").is_dir()  # the targets are untouched


def test_a_stored_file_replaced_by_a_link_while_running_is_not_served(tmp_path: Path) -> None:
    outside = tmp_path / "outside.bin"
    outside.write_bytes(b"secret bytes")
    root = tmp_path / "r"
    with _client(root) as c:
        demo = _upload(c, mcap_bytes(periodic_demo())).json()
        path = root / f"{demo['id']}.mcap"
        path.unlink()
        path.symlink_to(outside)
        r = c.get(f"/api/demos/{demo['id']}/mcap")
        assert r.status_code == 404 and b"secret" not in r.content
        assert c.get(f"/api/demos/{demo['id']}").status_code == 404
        (root / "new-by-link.mcap").symlink_to(outside)
        assert [d["id"] for d in c.get("/api/demos").json()] == []
        (root / "collaboration.json").symlink_to(outside)
        r = c.get("/api/collaboration/table")
        assert r.status_code == 409
        assert "symbolic link (not followed)" in r.json()["detail"]


# ------------------------------------------------------------------------ models


def _fitted(c: TestClient) -> tuple[str, str]:
    demo_id = _upload(c, mcap_bytes(periodic_demo())).json()["id"]
    r = c.post("/api/models", json={"demo_id": demo_id, "n_basis": 15})
    assert r.status_code == 201
    return demo_id, r.json()["id"]


def test_a_model_file_without_its_summary_is_rebuilt_and_says_so(tmp_path: Path) -> None:
    """What a kill during a fit left before sidecars were written first: the model file and
    an index entry without a name or metrics (or no entry at all)."""
    with _client(tmp_path) as c:
        _, model_id = _fitted(c)
    (tmp_path / "models" / f"{model_id}.meta.json").unlink()
    index = json.loads((tmp_path / "index.json").read_text())
    index["models"] = {model_id: {"id": model_id, "created": "2026-12-16T00:00:00.000Z"}}
    (tmp_path / "index.json").write_text(json.dumps(index))
    with _client(tmp_path) as c:
        (listed,) = c.get("/api/models").json()
        assert listed["id"] == model_id and listed["name"] == f"recovered model {model_id}"
        assert listed["channels"] == ["orientation", "position", "stiffness"]
        assert listed["period_s"] == pytest.approx(1.0, rel=1e-2)
        assert "summary was lost" in listed["metrics"]["warnings"][0]
        assert c.post(f"/api/models/{model_id}/rollout", json={"periods": 1}).status_code == 200
    assert (tmp_path / "models" / f"{model_id}.meta.json").exists()  # repaired once


def test_a_model_file_that_is_no_skill_and_has_no_summary_is_quarantined(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    bad = tmp_path / "models" / "20261216T000000-0000beef.json"
    bad.write_text('{"half": ')
    assert DemoStore(tmp_path).list_models() == []
    assert (tmp_path / "quarantine" / "models" / bad.name).exists() and not bad.exists()
    assert store.list_models() == []


@pytest.mark.parametrize(
    ("report", "problem"),
    [
        ({"span": "garbage"}, "span: expected start_s and end_s in seconds"),
        ({"span": {"start_s": "a", "end_s": 2}}, "span: expected start_s and end_s in seconds"),
        ({"t_phase0_s": [1]}, "t_phase0_s: expected a number of seconds"),
        (5, "expected an object, got int"),
    ],
)
def test_a_damaged_fit_report_is_a_409_with_a_detail_on_rollout(
    tmp_path: Path, report: Any, problem: str
) -> None:
    with _client(tmp_path) as c:
        _, model_id = _fitted(c)
        path = tmp_path / "models" / f"{model_id}.json"
        model = json.loads(path.read_text())
        model["fit_report"] = report
        path.write_text(json.dumps(model))
        for url in (f"/api/models/{model_id}/rollout", f"/api/models/{model_id}/rollout.mcap"):
            r = c.post(url, json={"periods": 1})
            assert r.status_code == 409
            assert r.json()["detail"] == (
                f"model {model_id!r}: its fit report is damaged ({problem}); delete it and "
                "fit again"
            )
        assert c.delete(f"/api/models/{model_id}").status_code == 204


def test_a_model_the_library_cannot_run_is_a_409_with_a_detail(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        _, model_id = _fitted(c)
        path = tmp_path / "models" / f"{model_id}.json"
        model = json.loads(path.read_text())
        del model["params"]
        path.write_text(json.dumps(model))
        r = c.post(f"/api/models/{model_id}/rollout", json={"periods": 1})
        assert r.status_code == 409
        assert r.json()["detail"].startswith(f"model {model_id!r}: the stored model is unreadable")


# ------------------------------------------------------------------------ system temp folder


class _FullDiskFile:
    """A temporary file on a disk that is full: every write fails with ENOSPC."""

    def __init__(self, real: Any) -> None:
        self._real = real

    def write(self, data: bytes) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


def test_a_full_system_temporary_folder_is_507_for_an_upload(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = tempfile.TemporaryFile

    def full(*args: Any, **kwargs: Any) -> Any:
        return _FullDiskFile(real(*args, **kwargs))

    with _client(tmp_path) as c:
        monkeypatch.setattr(tempfile, "TemporaryFile", full)
        big = b"\x89MCAP0\r\n" + bytes(3 << 20)  # larger than what is spooled in memory
        r = _upload(c, big)
        monkeypatch.setattr(tempfile, "TemporaryFile", real)
        assert r.status_code == 507
        assert r.json()["detail"] == (
            "cannot receive the upload: No space left on device (nothing was changed)"
        )
        assert c.get("/api/demos").json() == []
        assert c.post("/api/demos", files={"file": ("x", b"")}).status_code != 507


# ------------------------------------------------------------------------ identical uploads


def test_identical_bytes_uploaded_again_answer_with_the_stored_demo(tmp_path: Path) -> None:
    data = mcap_bytes(periodic_demo())
    with _client(tmp_path) as c:
        first = _upload(c, data, name="first")
        assert first.status_code == 201
        again = _upload(c, data, name="second name")
        assert again.status_code == 200
        assert again.json() == first.json()  # the stored demo, its name as stored
        assert first.json()["sha256"] == hashlib.sha256(data).hexdigest()  # hashed as received
        other = _upload(c, mcap_bytes(periodic_demo(name="other")))
        assert other.status_code == 201 and other.json()["id"] != first.json()["id"]
        assert [d["id"] for d in c.get("/api/demos").json()] == [
            first.json()["id"],
            other.json()["id"],
        ]
        c.delete(f"/api/demos/{first.json()['id']}")
        third = _upload(c, data)
        assert third.status_code == 201 and third.json()["id"] != first.json()["id"]
        assert "200" in c.get("/openapi.json").json()["paths"]["/api/demos"]["post"]["responses"]


def test_a_demo_stored_before_hashes_were_kept_is_still_recognised(tmp_path: Path) -> None:
    data = mcap_bytes(periodic_demo())
    with _client(tmp_path) as c:
        first = _upload(c, data).json()
    for path in (tmp_path / "index.json", tmp_path / f"{first['id']}.meta.json"):
        doc = json.loads(path.read_text())
        entry = doc["demos"][first["id"]] if "demos" in doc else doc
        del entry["sha256"]
        path.write_text(json.dumps(doc))
    with _client(tmp_path) as c:
        r = _upload(c, data)
        assert r.status_code == 200 and r.json()["id"] == first["id"]
        assert len(c.get("/api/demos").json()) == 1
    assert "sha256" in json.loads((tmp_path / f"{first['id']}.meta.json").read_text())


def test_identical_uploads_at_once_store_one_demo(tmp_path: Path) -> None:
    data = mcap_bytes(periodic_demo())
    statuses: list[int] = []
    with _client(tmp_path) as c:
        barrier = threading.Barrier(4)

        def send() -> None:
            barrier.wait()
            statuses.append(_upload(c, data).status_code)

        threads = [threading.Thread(target=send) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(statuses) == [200, 200, 200, 201]
        assert len(c.get("/api/demos").json()) == 1
    assert len(list(tmp_path.glob("*.mcap"))) == 1


def test_a_folder_replaced_by_a_file_while_running_is_moved_aside_before_the_next_write(
    tmp_path: Path,
) -> None:
    with _client(tmp_path) as c:
        demo_id, _ = _fitted(c)
        for folder in ("models", ".tmp"):
            shutil.rmtree(tmp_path / folder)
            (tmp_path / folder).write_text("in the way")
        assert _upload(c, mcap_bytes(periodic_demo(name="later"))).status_code == 201
        r = c.post("/api/models", json={"demo_id": demo_id, "n_basis": 15})
        assert r.status_code == 201
        assert [m["id"] for m in c.get("/api/models").json()] == [r.json()["id"]]
    assert len(list(tmp_path.glob("models.broken-*"))) == 1
    assert len(list(tmp_path.glob(".tmp.broken-*"))) == 1


@pytest.mark.parametrize(
    "damage",
    [
        {"channels": [1, 2]},
        {"metrics": "good"},
        {"period_s": "one"},
        {"metrics": {"shape": float("nan")}},
        {"name": None},
    ],
)
def test_a_model_sidecar_the_api_could_not_send_is_rebuilt(
    tmp_path: Path, damage: dict[str, Any]
) -> None:
    store = DemoStore(tmp_path)
    model = store.add_model({"format": "rpdmp.skill", "version": 1}, {"name": "m"})
    (tmp_path / "index.json").unlink()
    sidecar = tmp_path / "models" / f"{model['id']}.meta.json"
    sidecar.write_text(json.dumps({**model, **damage}))
    with _client(tmp_path) as c:
        r = c.get("/api/models")
        assert r.status_code == 200
        assert [m["name"] for m in r.json()] == [f"recovered model {model['id']}"]
    assert len(list((tmp_path / "models").glob("*.meta.json.broken-*"))) == 1
