"""A process killed with SIGKILL while it writes leaves a store that opens with nothing lost and
nothing half-written: every write (upload, simulator demo, copied file, model, table, deletes)
is killed before each of its file-system steps in turn, and a writer looping over all of them is
killed at random moments.

The writers run in forked children (cheap: no second interpreter start); the parent opens the
store afterwards, as a restarted server would."""

from __future__ import annotations

import json
import os
import random
import select
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from app.mcap import read_demo
from app.store import DemoStore
from rpdmp.collaboration import CollaborationTable
from tests.conftest import mcap_bytes, periodic_demo

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")

#: the file-system steps a write is killed before
HOOKED = ("replace", "fsync", "unlink", "rename")

MODEL = {"format": "rpdmp.skill", "version": 1, "period": 1.0, "channels": {}}


def _table(rate: float) -> dict[str, Any]:
    table: dict[str, Any] = CollaborationTable.default().to_dict()
    table["rules"][0]["rate"] = rate
    return table


@contextmanager
def _hooks(on_call: Callable[[str], None]) -> Iterator[None]:
    originals = {name: getattr(os, name) for name in HOOKED}

    def wrap(name: str) -> Callable[..., Any]:
        def hooked(*args: Any, **kwargs: Any) -> Any:
            on_call(name)
            return originals[name](*args, **kwargs)

        return hooked

    for name in HOOKED:
        setattr(os, name, wrap(name))
    try:
        yield
    finally:
        for name, fn in originals.items():
            setattr(os, name, fn)


def _stock(root: Path) -> dict[str, Any]:
    store = DemoStore(root)
    demo = store.add_demo_file(mcap_bytes(periodic_demo(name="kept")), name="kept")
    model = store.add_model(MODEL, {"name": "kept model", "demo_id": demo["id"]})
    store.put_table(_table(1000.0))
    return {"demo": demo, "model": model}


NEW_DEMO = mcap_bytes(periodic_demo(n_cycles=3, name="new"))


def _ops(outside: Path) -> dict[str, Callable[[DemoStore, dict[str, Any]], None]]:
    def upload(store: DemoStore, stock: dict[str, Any]) -> None:
        with store.upload_file() as tmp:
            tmp.write_bytes(NEW_DEMO)
            store.add_demo_file(tmp, move=True, dedupe=True)

    return {
        "upload": upload,
        "simulator demo": lambda s, _: s.add_demo(periodic_demo(n_cycles=3, name="new")),
        "copied file": lambda s, _: s.add_demo_file(outside),
        "model": lambda s, st: s.add_model(MODEL, {"name": "new model"}),
        "table": lambda s, _: s.put_table(_table(2000.0)),
        "delete demo": lambda s, st: s.delete_demo(st["demo"]["id"]),
        "delete model": lambda s, st: s.delete_model(st["model"]["id"]),
    }


def _run_killed(root: Path, op: Callable[[DemoStore], None], kill_at: int) -> bool:
    """Run ``op`` on the store at ``root`` in a child killed (SIGKILL) just before its
    ``kill_at``-th file-system step; whether it was killed (else it finished)."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            store = DemoStore(root)
            calls = {"n": 0}

            def count(name: str) -> None:
                calls["n"] += 1
                if calls["n"] == kill_at:
                    os.kill(os.getpid(), signal.SIGKILL)

            with _hooks(count):
                op(store)
        except BaseException:
            traceback.print_exc(file=sys.stderr)
            os._exit(1)
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        assert os.WTERMSIG(status) == signal.SIGKILL
        return True
    assert os.WEXITSTATUS(status) == 0, "the write failed in the child"
    return False


def _steps(root: Path, op: Callable[[DemoStore], None]) -> int:
    scratch = root.with_name(root.name + "-count")
    shutil.copytree(root, scratch)
    store = DemoStore(scratch)
    calls = {"n": 0}

    def count(name: str) -> None:
        calls["n"] += 1

    with _hooks(count):
        op(store)
    shutil.rmtree(scratch)
    return calls["n"]


def _check_consistent(root: Path, stock: dict[str, Any], new_bytes: bytes | None) -> set[str]:
    """The store at ``root`` opens, serves every listed item whole, holds no stray file; the
    kinds of new items found (the write landed whole) are returned."""
    store = DemoStore(root)
    demos, models = store.list_demos(), store.list_models()
    landed: set[str] = set()
    for s in demos:
        demo = store.load_demo(s["id"])
        assert demo.n_samples == s["n_samples"]
        if s["id"] == stock["demo"]["id"]:
            assert s == stock["demo"]
        else:
            landed.add("demo")
            if new_bytes is not None and s["source"] != "studio":
                assert store.demo_path(s["id"]).read_bytes() == new_bytes
    for s in models:
        assert store.get_model(s["id"]) == MODEL
        assert s["name"] in ("kept model", "new model")
        if s["id"] != stock["model"]["id"]:
            landed.add("model")
    table = store.get_table()
    assert table in (_table(1000.0), _table(2000.0))
    if table == _table(2000.0):
        landed.add("table")
    if stock["demo"]["id"] not in {s["id"] for s in demos}:
        landed.add("demo deleted")
    if stock["model"]["id"] not in {s["id"] for s in models}:
        landed.add("model deleted")
    # nothing stray: no temporary file, every file on disk is listed
    names = {p.name for p in root.rglob("*") if p.is_file()}
    assert not [n for n in names if n.endswith(".tmp") or n.endswith(".upload")]
    assert not list((root / ".tmp").iterdir())
    listed = {s["id"] for s in demos}
    assert {p.name[:-5] for p in root.glob("*.mcap")} == listed
    assert {p.name[: -len(".meta.json")] for p in root.glob("*.meta.json")} == listed
    model_ids = {s["id"] for s in models}
    assert {p.stem for p in (root / "models").glob("*.json") if ".meta" not in p.name} == (
        model_ids
    )
    assert not list(root.rglob("*.broken-*")) and not (root / "quarantine").exists()
    assert DemoStore(root).list_demos() == demos  # and it stays so
    return landed


EXPECTED = {
    "upload": "demo",
    "simulator demo": "demo",
    "copied file": "demo",
    "model": "model",
    "table": "table",
    "delete demo": "demo deleted",
    "delete model": "model deleted",
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_a_write_killed_before_any_of_its_steps_leaves_the_old_or_the_new_state(
    tmp_path: Path, name: str
) -> None:
    base = tmp_path / "base"
    stock = _stock(base)
    outside = tmp_path / "outside.mcap"
    outside.write_bytes(NEW_DEMO)
    op = _ops(outside)[name]
    n = _steps(base, lambda s: op(s, stock))
    assert n >= 3  # each write is several steps: the sweep below kills between them
    outcomes = []
    for k in range(1, n + 2):
        root = tmp_path / f"k{k}"
        shutil.copytree(base, root)
        killed = _run_killed(root, lambda s: op(s, stock), k)
        landed = _check_consistent(root, stock, NEW_DEMO if name != "simulator demo" else None)
        assert landed <= {EXPECTED[name]}
        outcomes.append((killed, EXPECTED[name] in landed))
        shutil.rmtree(root)
    assert outcomes[0] == (True, False)  # killed before its first step: nothing happened
    assert outcomes[-1] == (False, True)  # not killed: it happened
    assert all(landed for killed, landed in outcomes if not killed)


def test_a_writer_killed_at_random_moments_loses_nothing_it_reported(tmp_path: Path) -> None:
    """A child loops over uploads, models and table writes and reports each one done through a
    pipe; it is killed after a random delay; every reported write must be there, whole."""
    rng = random.Random(20261218)
    root = tmp_path / "r"
    stock = _stock(root)
    demos = [mcap_bytes(periodic_demo(n_cycles=2 + i % 3, seed=i, name=f"d{i}")) for i in range(40)]
    reported: list[tuple[str, Any]] = []
    for round_ in range(6):
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(read_end)
            try:
                store = DemoStore(root)
                for i in range(round_ * 1000, round_ * 1000 + 1000):
                    data = demos[i % len(demos)]
                    s = store.add_demo_file(data, name=f"n{i}", dedupe=True)
                    m = store.add_model(MODEL, {"name": "new model"})
                    store.put_table(_table(1000.0 + i))
                    line = json.dumps([s["id"], m["id"], i]) + "\n"
                    os.write(write_end, line.encode())
            except BaseException:
                traceback.print_exc(file=sys.stderr)
                os._exit(1)
            os._exit(0)
        os.close(write_end)
        # the first write done (however loaded the machine), then a random moment after it
        ready, _, _ = select.select([read_end], [], [], 60.0)
        assert ready, "the writer did nothing in 60 s"
        time.sleep(rng.uniform(0.0, 0.5))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        with os.fdopen(read_end) as f:
            lines = [json.loads(x) for x in f.read().splitlines() if x.endswith("]")]
        assert lines, "the first write was reported"
        reported += [("round", round_), *[("done", x) for x in lines]]
        store = DemoStore(root)
        listed = {s["id"]: s for s in store.list_demos()}
        models = {s["id"] for s in store.list_models()}
        for _, (demo_id, model_id, _i) in (x for x in reported if x[0] == "done"):
            assert demo_id in listed, f"reported demo {demo_id} lost"
            assert model_id in models, f"reported model {model_id} lost"
            assert read_demo(store.demo_path(demo_id)).n_samples == listed[demo_id]["n_samples"]
        table = store.get_table()
        assert table is not None
        CollaborationTable.from_dict(table)
        if lines:
            assert table["rules"][0]["rate"] >= 1000.0 + lines[-1][2]
        assert stock["demo"]["id"] in listed
        assert not [
            p for p in root.rglob("*") if p.is_file() and p.name.endswith((".tmp", ".upload"))
        ]
        assert len({s["sha256"] for s in listed.values()}) == len(listed)  # no duplicate bytes
