"""The demo store: ids, summaries, an index that survives restarts, atomic and thread-safe."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from app.mcap import DemoFormatError, write_demo
from app.store import DemoStore, NotFoundError, valid_id
from rpdmp.collaboration import CollaborationTable
from tests.conftest import mcap_bytes, periodic_demo


def files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_add_demo_summary_and_load(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    demo = periodic_demo(n_cycles=5, period=0.8)
    s = store.add_demo(demo)
    assert valid_id(s["id"]) and s["name"] == "circle"
    assert s["n_samples"] == demo.n_samples
    assert s["duration_s"] == pytest.approx(demo.duration_s)
    assert s["channels"] == ["position", "orientation", "stiffness"]
    assert s["period_s"] == pytest.approx(0.8, rel=5e-3)
    assert s["created"].endswith("Z") and s["source"] == "studio" and s["topic"] == "/ee_pose"
    assert store.get_demo(s["id"]) == s
    np.testing.assert_array_equal(store.load_demo(s["id"]).position, demo.position)
    assert store.demo_path(s["id"]).read_bytes()[:5] == b"\x89MCAP"


def test_index_survives_restart_and_is_rebuilt_when_missing_or_stale(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    a = store.add_demo(periodic_demo(name="a"))
    b = store.add_demo(periodic_demo(name="b"))
    assert DemoStore(tmp_path).list_demos() == [a, b]
    (tmp_path / "index.json").unlink()
    assert DemoStore(tmp_path).list_demos() == [a, b]
    (tmp_path / "index.json").write_text("{not json")
    assert DemoStore(tmp_path).list_demos() == [a, b]
    # files removed or dropped in by hand are noticed on the next listing
    store = DemoStore(tmp_path)
    store.demo_path(a["id"]).unlink()
    write_demo(periodic_demo(name="dropped"), tmp_path / "byhand.mcap")
    listed = store.list_demos()
    assert [s["name"] for s in listed] == ["b", "dropped"]
    assert listed[1]["id"] == "byhand" and listed[1]["period_s"] == pytest.approx(1.0, rel=5e-3)


def test_ids_never_come_from_names(tmp_path: Path) -> None:
    store = DemoStore(tmp_path / "store")
    s = store.add_demo_file(mcap_bytes(periodic_demo()), name="../../escape")
    assert s["name"] == "../../escape" and "/" not in s["id"]
    assert not (tmp_path / "escape.mcap").exists()
    for bad in ("../store/index", "/etc/passwd", "a/b", ""):
        with pytest.raises(NotFoundError, match="not found"):
            store.get_demo(bad)
        with pytest.raises(NotFoundError):
            store.demo_path(bad)


def test_refused_file_leaves_store_unchanged(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    store.add_demo(periodic_demo())
    before = files(tmp_path)
    for bad in (b"not mcap", mcap_bytes(periodic_demo())[:3000]):
        with pytest.raises(DemoFormatError):
            store.add_demo_file(bad)
    src = tmp_path.parent / "junk.mcap"
    src.write_bytes(b"junk")
    with store.upload_file() as tmp:
        tmp.write_bytes(b"junk")
        with pytest.raises(DemoFormatError):
            store.add_demo_file(tmp, move=True)
    assert files(tmp_path) == before
    assert len(store.list_demos()) == 1


def test_upload_file_is_moved_into_place(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    data = mcap_bytes(periodic_demo())
    with store.upload_file() as tmp:
        tmp.write_bytes(data)
        s = store.add_demo_file(tmp, move=True, default_name="upload.mcap")
        assert not tmp.exists()
    assert store.demo_path(s["id"]).read_bytes() == data
    assert s["name"] == "circle"  # the name recorded in the file wins over the file name
    assert s["size_bytes"] == len(data)


def test_leftover_temporary_files_are_removed_and_never_listed(tmp_path: Path) -> None:
    DemoStore(tmp_path)
    (tmp_path / ".tmp" / "x.upload").write_bytes(b"half an upload")
    (tmp_path / ".abc.mcap.123.tmp").write_bytes(b"half a demo")
    store = DemoStore(tmp_path)
    assert store.list_demos() == []
    assert not (tmp_path / ".tmp" / "x.upload").exists()
    assert not (tmp_path / ".abc.mcap.123.tmp").exists()


def test_delete_demo(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    s = store.add_demo(periodic_demo())
    store.delete_demo(s["id"])
    assert store.list_demos() == []
    assert files(tmp_path) == ["index.json"]
    with pytest.raises(NotFoundError, match=f"demo '{s['id']}' not found"):
        store.delete_demo(s["id"])


def test_models_and_table(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    model = {"format": "rpdmp.skill", "version": 1, "period": 1.0}
    s = store.add_model(model, {"name": "m", "demo_id": "x"})
    assert store.get_model(s["id"]) == model
    assert json.loads((tmp_path / "models" / f"{s['id']}.json").read_text()) == model
    assert DemoStore(tmp_path).list_models() == [s]
    (tmp_path / "index.json").unlink()
    assert DemoStore(tmp_path).list_models() == [s]
    store.delete_model(s["id"])
    assert store.list_models() == []
    with pytest.raises(NotFoundError, match="model"):
        store.get_model(s["id"])
    assert store.get_table() is None
    table = CollaborationTable.default().to_dict()
    store.put_table(table)
    assert DemoStore(tmp_path).get_table() == table


def test_concurrent_writers_lose_nothing(tmp_path: Path) -> None:
    store = DemoStore(tmp_path)
    data = mcap_bytes(periodic_demo(stiffness=False))
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            if i % 2:
                store.add_demo(periodic_demo(stiffness=False, name=f"d{i}"))
            else:
                store.add_demo_file(data, name=f"d{i}")
        except BaseException as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(12)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert errors == []
    names = sorted(s["name"] for s in store.list_demos())
    assert names == sorted(f"d{i}" for i in range(12))
    assert len(DemoStore(tmp_path).list_demos()) == 12
