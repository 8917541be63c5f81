"""A store that its own files cannot break: damaged indexes and sidecars are rebuilt (the broken
file kept aside), corrupt recordings quarantined once, a refusing disk answered with 507 and no
orphan, and the collaboration table guarded by ETag / If-Match."""

from __future__ import annotations

import errno
import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import app.store.demo_store as demo_store_module
from app.main import create_app
from app.settings import Settings
from app.store import DemoStore
from tests.conftest import mcap_bytes, periodic_demo


def files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


@pytest.fixture
def stocked(tmp_path: Path) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """A store with one demo and one model."""
    store = DemoStore(tmp_path)
    demo = store.add_demo_file(mcap_bytes(periodic_demo()), name="circle")
    model = store.add_model({"format": "rpdmp.skill", "version": 1}, {"name": "m"})
    return tmp_path, demo, model


def _client(root: Path) -> TestClient:
    return TestClient(create_app(Settings(data_dir=root, simulation=False)))


INDEX_DAMAGE: dict[str, Callable[[dict[str, Any], str], Any]] = {
    "empty list": lambda index, i: [],
    "null": lambda index, i: None,
    "entry replaced by 5": lambda index, i: {**index, "demos": {i: 5}},
    "entry without created": lambda index, i: {
        **index,
        "demos": {i: {k: v for k, v in index["demos"][i].items() if k != "created"}},
    },
    "n_samples many": lambda index, i: {
        **index,
        "demos": {i: {**index["demos"][i], "n_samples": "many"}},
    },
    "demos not an object": lambda index, i: {**index, "demos": [1, 2]},
}


@pytest.mark.parametrize("damage", sorted(INDEX_DAMAGE))
def test_a_damaged_index_is_rebuilt_and_kept_aside(
    stocked: tuple[Path, dict[str, Any], dict[str, Any]], damage: str
) -> None:
    root, demo, model = stocked
    index = json.loads((root / "index.json").read_text())
    (root / "index.json").write_text(json.dumps(INDEX_DAMAGE[damage](index, demo["id"])))
    with _client(root) as c:
        listed = c.get("/api/demos").json()
        assert [d["id"] for d in listed] == [demo["id"]]
        assert listed[0]["n_samples"] == 800
        assert listed[0]["created"] == demo["created"]  # from the sidecar, not re-invented
        assert [m["id"] for m in c.get("/api/models").json()] == [model["id"]]
    rebuilt = json.loads((root / "index.json").read_text())
    assert rebuilt["demos"][demo["id"]] == demo


def test_an_unparsable_index_is_kept_aside_with_a_warning(
    stocked: tuple[Path, dict[str, Any], dict[str, Any]], caplog: pytest.LogCaptureFixture
) -> None:
    root, demo, _ = stocked
    (root / "index.json").write_text('{"version": 1, "demos": {')
    store = DemoStore(root)
    assert [d["id"] for d in store.list_demos()] == [demo["id"]]
    aside = list(root.glob("index.json.broken-*"))
    assert len(aside) == 1 and aside[0].read_text() == '{"version": 1, "demos": {'
    assert any("kept aside" in r.getMessage() for r in caplog.records)


def test_a_missing_index_with_a_thin_sidecar_rebuilds_from_the_mcap(
    stocked: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    root, demo, _ = stocked
    (root / "index.json").unlink()
    (root / f"{demo['id']}.meta.json").write_text(json.dumps({"id": demo["id"]}))
    listed = DemoStore(root).list_demos()
    assert [d["id"] for d in listed] == [demo["id"]]
    assert listed[0]["n_samples"] == 800 and listed[0]["name"] == "circle"


def test_a_damaged_model_sidecar_keeps_the_model_listed(
    stocked: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    root, _, model = stocked
    (root / "index.json").unlink()
    meta = root / "models" / f"{model['id']}.meta.json"
    meta.write_text(json.dumps({**model, "created": 7}))
    with _client(root) as c:
        r = c.get("/api/models")
        assert r.status_code == 200
        assert [m["id"] for m in r.json()] == [model["id"]]
        assert isinstance(r.json()[0]["created"], str)


def test_a_truncated_model_file_is_a_clear_409(
    stocked: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    root, _, model = stocked
    path = root / "models" / f"{model['id']}.json"
    path.write_text(path.read_text()[:10])
    with _client(root) as c:
        r = c.get(f"/api/models/{model['id']}")
        assert r.status_code == 409
        assert r.json()["detail"].startswith(f"model {model['id']!r}: the stored file is damaged")
        assert r.json()["detail"].endswith("delete it and fit again")
        assert c.delete(f"/api/models/{model['id']}").status_code == 204


def test_a_corrupt_mcap_is_quarantined_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    store = DemoStore(tmp_path)
    bad = tmp_path / "20261216T000000-deadbeef.mcap"
    bad.write_bytes(mcap_bytes(periodic_demo())[:-300])
    decoded: list[Path] = []
    original = demo_store_module.read_demo

    def counting(source: Any, *args: Any, **kwargs: Any) -> Any:
        decoded.append(Path(source))
        return original(source, *args, **kwargs)

    demo_store_module.read_demo = counting  # type: ignore[assignment]
    try:
        for _ in range(5):
            assert store.list_demos() == []
    finally:
        demo_store_module.read_demo = original
    assert decoded == [bad]
    assert not bad.exists()
    assert (tmp_path / "quarantine" / bad.name).exists()
    assert any("quarantined" in r.getMessage() for r in caplog.records)


def test_orphan_sidecars_are_removed_at_start(tmp_path: Path) -> None:
    (tmp_path / "20261216T000000-0000abcd.meta.json").write_text("{}")
    DemoStore(tmp_path)
    assert not (tmp_path / "20261216T000000-0000abcd.meta.json").exists()


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS])
def test_a_refusing_disk_is_507_and_leaves_no_orphan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int
) -> None:
    root = tmp_path / "r"
    with _client(root) as c:
        first = c.post("/api/demos", files={"file": ("a.mcap", mcap_bytes(periodic_demo()))})
        assert first.status_code == 201
        before = files(root)
        real_replace = os.replace
        calls = {"n": 0}

        def failing_replace(src: Any, dst: Any) -> None:
            calls["n"] += 1
            if str(dst).endswith(".json"):  # no sidecar and no index can land
                raise OSError(code, os.strerror(code))
            real_replace(src, dst)

        monkeypatch.setattr(os, "replace", failing_replace)
        r = c.post("/api/demos", files={"file": ("b.mcap", mcap_bytes(periodic_demo(name="b")))})
        monkeypatch.setattr(os, "replace", real_replace)
        assert r.status_code == 507
        assert r.json()["detail"].startswith("cannot store ")
        assert os.strerror(code) in r.json()["detail"]
        assert r.json()["detail"].endswith("(nothing was changed)")
        assert calls["n"] >= 1
        assert files(root) == before  # no orphan .meta.json, no second .mcap
        assert [d["id"] for d in c.get("/api/demos").json()] == [first.json()["id"]]
    # and after a restart
    with _client(root) as c:
        assert [d["id"] for d in c.get("/api/demos").json()] == [first.json()["id"]]
        assert not [f for f in files(root) if f.endswith(".meta.json") and "models" not in f][1:]


def test_a_damaged_collaboration_table_is_409_and_a_put_replaces_it(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        default = c.get("/api/collaboration/table").json()
        (tmp_path / "collaboration.json").write_text('{"rows": [')
        r = c.get("/api/collaboration/table")
        assert r.status_code == 409
        assert r.json()["detail"].startswith("the stored collaboration table is damaged")
        assert r.json()["detail"].endswith("PUT a new table to replace it")
        r = c.put("/api/collaboration/table", json=default)
        assert r.status_code == 200
        assert c.get("/api/collaboration/table").json() == default


def test_the_table_carries_an_etag_and_refuses_a_stale_write(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        r = c.get("/api/collaboration/table")
        etag, table = r.headers["etag"], r.json()
        assert etag.startswith('"') and etag.endswith('"')
        r = c.put("/api/collaboration/table", json=table, headers={"If-Match": etag})
        assert r.status_code == 200
        new_etag = r.headers["etag"]
        assert c.get("/api/collaboration/table").headers["etag"] == new_etag
        r = c.put("/api/collaboration/table", json=table, headers={"If-Match": '"stale"'})
        assert r.status_code == 412
        assert r.json()["detail"].startswith(
            'the collaboration table changed since it was read (If-Match "stale"'
        )
        assert c.get("/api/collaboration/table").headers["etag"] == new_etag


def test_four_concurrent_editors_lose_no_update(tmp_path: Path) -> None:
    with _client(tmp_path) as c:
        base = c.get("/api/collaboration/table").json()
        assert len(base["rules"]) >= 4
        results: list[int] = []
        barrier = threading.Barrier(4)

        def editor(i: int) -> None:
            barrier.wait()
            for _attempt in range(50):
                r = c.get("/api/collaboration/table")
                table, etag = r.json(), r.headers["etag"]
                table["rules"][i]["rate"] += 1.0 + i  # each editor its own rule
                put = c.put("/api/collaboration/table", json=table, headers={"If-Match": etag})
                if put.status_code == 200:
                    results.append(i)
                    return
                assert put.status_code == 412
            raise AssertionError(f"editor {i} never got its edit in")

        threads = [threading.Thread(target=editor, args=(i,)) for i in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        final = c.get("/api/collaboration/table").json()
        assert sorted(results) == [0, 1, 2, 3]
        for i in range(4):
            assert final["rules"][i]["rate"] == pytest.approx(base["rules"][i]["rate"] + 1.0 + i)
