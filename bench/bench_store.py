"""Store benchmarks: opening a store (index present, index lost, after a kill), identical
re-uploads against first uploads, and recovery after SIGKILL at random moments.

    .venv/bin/python bench/bench_store.py [--quick]

Prints tables (medians over repeats). Runs in temporary data folders.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `rpdmp serve` runs (before numpy)

import argparse
import io
import random
import select
import shutil
import signal
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.demo import Demonstration
from app.mcap import write_demo
from app.store import DemoStore
from rpdmp.collaboration import CollaborationTable

MODEL = {"format": "rpdmp.skill", "version": 1, "period": 1.0, "channels": {}}


def demo(duration_s: float, rate_hz: float = 500.0, seed: int = 0) -> Demonstration:
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    w = 2 * np.pi / 1.25
    p = np.c_[0.5 + 0.1 * np.cos(w * t), 0.1 * np.sin(w * t), 0.4 + 0.0 * t]
    p += rng.normal(0, 1e-4, p.shape)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return Demonstration(t=t, position=p, orientation=q, name=f"d{seed}", scene="bench")


def mcap(d: Demonstration) -> bytes:
    buf = io.BytesIO()
    write_demo(d, buf)
    return buf.getvalue()


def median_s(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def stocked(root: Path, n: int) -> None:
    store = DemoStore(root)
    for i in range(n):
        store.add_demo_file(mcap(demo(2.0, 100.0, seed=i)))
        store.add_model(MODEL, {"name": f"m{i}"})


def bench_open(sizes: list[int], repeats: int) -> None:
    print("\nOpening a store (median of", repeats, "opens)")
    print(f"{'demos + models':>15} {'index present':>14} {'index lost':>11}")
    for n in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp) / "r"
            stocked(root, n)
            present = median_s(lambda root=root: DemoStore(root), repeats)

            def lost(root: Path = root) -> None:
                (root / "index.json").unlink()
                DemoStore(root)

            gone = median_s(lost, repeats)
            print(f"{f'{n} + {n}':>15} {present * 1e3:>11.1f} ms {gone * 1e3:>8.1f} ms")


def bench_reupload(durations: list[float], repeats: int) -> None:
    print("\nUploading a recording (500 Hz) and the same bytes again (median of", repeats, ")")
    print(f"{'recording':>10} {'file':>9} {'first upload':>13} {'identical again':>16}")
    for dur in durations:
        data = mcap(demo(dur))
        firsts, agains = [], []
        for r in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                store = DemoStore(tmp)
                t0 = time.perf_counter()
                first = store.add_demo_file(data, dedupe=True)
                firsts.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                again = store.add_demo_file(data, dedupe=True)
                agains.append(time.perf_counter() - t0)
                assert again["id"] == first["id"] and len(store.list_demos()) == 1, r
        print(
            f"{dur:>8.0f} s {len(data) / 1e6:>6.2f} MB {statistics.median(firsts) * 1e3:>10.1f} ms"
            f" {statistics.median(agains) * 1e3:>13.1f} ms"
        )


def bench_kills(rounds: int) -> None:
    """A child writes (upload, model, table) in a loop, reporting each write done through a
    pipe, and is killed at a random moment (0-500 ms) after its first write; the store is
    opened again and checked: every reported write is there, every listed demo decodes,
    nothing is stray or half-written."""
    rng = random.Random(1)
    datas = [mcap(demo(2.0, 100.0, seed=i)) for i in range(50)]
    opens, reported, lost, stray = [], 0, 0, 0
    table = CollaborationTable.default().to_dict()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "r"
        DemoStore(root)
        for r in range(rounds):
            read_end, write_end = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(read_end)
                store = DemoStore(root)
                for i in range(r * 50, r * 50 + 50):
                    s = store.add_demo_file(datas[i % len(datas)], name=f"n{i}")
                    m = store.add_model(MODEL, {"name": "m"})
                    table["rules"][0]["rate"] = 1000.0 + i
                    store.put_table(table)
                    os.write(write_end, f"{s['id']} {m['id']}\n".encode())
                os._exit(0)
            os.close(write_end)
            select.select([read_end], [], [], 60.0)
            time.sleep(rng.uniform(0.0, 0.5))
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            with os.fdopen(read_end) as f:
                done = [line.split() for line in f.read().splitlines() if line.count(" ") == 1]
            t0 = time.perf_counter()
            store = DemoStore(root)
            listed = {s["id"] for s in store.list_demos()}
            CollaborationTable.from_dict(store.get_table() or table)
            models = {s["id"] for s in store.list_models()}
            opens.append(time.perf_counter() - t0)
            for demo_id in listed:
                store.load_demo(demo_id)
            reported += len(done)
            lost += sum(1 for d, m in done if d not in listed or m not in models)
            stray += len([p for p in root.rglob("*") if p.is_file() and p.name.endswith(".tmp")])
            stray += len(list(root.rglob("*.broken-*")))
        shutil.rmtree(root)
    print(f"\nKilled writers ({rounds} rounds, SIGKILL 0-500 ms after the first write)")
    print(
        f"{'writes reported':>16} {'lost':>5} {'stray/broken files':>19} "
        f"{'open after kill (median, max)':>31}"
    )
    print(
        f"{reported:>16} {lost:>5} {stray:>19} {statistics.median(opens) * 1e3:>17.1f} ms, "
        f"{max(opens) * 1e3:.1f} ms"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.quick:
        bench_open([10, 100], 3)
        bench_reupload([10.0, 60.0], 3)
        bench_kills(5)
    else:
        bench_open([10, 100, 500], 5)
        bench_reupload([10.0, 60.0, 300.0], 5)
        bench_kills(20)


if __name__ == "__main__":
    main()
