"""Service benchmarks: upload-to-model latency (work pool on and off), listing 1000 demos, MCAP
write/read throughput.

    .venv/bin/python bench/bench_service.py [--quick]

Prints tables (medians over repeats). Runs in a temporary data folder; the simulation is off.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `rpdmp serve` runs (before numpy)

import argparse
import contextlib
import dataclasses
import io
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fastapi.testclient import TestClient

from app.demo import Demonstration
from app.fitting import fit_skill
from app.main import create_app
from app.recordings import read_demo, write_demo
from app.recordings.reader import read_raw_from
from app.settings import Settings
from app.store import DemoStore, estimate_demo_period


@contextlib.contextmanager
def studio_client(pool: bool) -> Iterator[TestClient]:
    """A studio without the simulation on a temporary data folder, one heavy task at a time,
    its fits in a worker process (``pool``, as ``rpdmp serve`` runs them) or in the server."""
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(
            data_dir=Path(tmp) / "recordings",
            simulation=False,
            work_processes=pool,
            heavy_workers=1,
        )
        with TestClient(create_app(settings)) as client:
            yield client


def demo(duration_s: float, rate_hz: float, *, joints: bool, seed: int = 0) -> Demonstration:
    """A noisy drilling-like cycle (1.25 s) with stiffness and optionally joint states."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration_s * rate_hz)) / rate_hz
    w = 2 * np.pi / 1.25
    p = np.c_[0.5 + 0.1 * np.cos(w * t), 0.1 * np.sin(w * t), 0.4 + 0.03 * np.sin(2 * w * t)]
    p += rng.normal(0.0, 5e-4, p.shape)
    a = 0.4 * np.sin(w * t)
    q = np.c_[np.cos(a / 2), np.zeros_like(t), np.zeros_like(t), np.sin(a / 2)]
    k = np.zeros((len(t), 3, 3))
    k[:, 0, 0] = 500 + 200 * np.sin(w * t)
    k[:, 1, 1] = 800.0
    k[:, 2, 2] = 1200 + 100 * np.cos(w * t)
    d = Demonstration(t=t, position=p, orientation=q, stiffness_t=t, stiffness=k, name="bench")
    if joints:
        d.joint_t = t
        d.joint_names = [f"panda_joint{i}" for i in range(1, 8)]
        d.joint_positions = rng.normal(size=(len(t), 7))
        d.joint_velocities = rng.normal(size=(len(t), 7))
        d.joint_efforts = rng.normal(size=(len(t), 7))
    return d


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median and minimum wall time (s) of ``fn`` over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def table(title: str, header: tuple[str, ...], rows: list[tuple[object, ...]]) -> None:
    print(f"\n{title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        cells = [f"{c:.1f}" if isinstance(c, float) else str(c) for c in row]
        print("| " + " | ".join(cells) + " |")


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def bench_upload_to_model(repeats: int, pool: bool) -> None:
    d = demo(60.0, 500.0, joints=False)
    buf = io.BytesIO()
    write_demo(d, buf)
    data = buf.getvalue()
    # every upload a file of its own (another name in its metadata): identical bytes are
    # recognised as already stored (200) and not read again
    variants = []
    for i in range(3 * repeats + 1):
        vbuf = io.BytesIO()
        write_demo(dataclasses.replace(d, name=f"bench {i}"), vbuf)
        variants.append(vbuf.getvalue())
    rows: list[tuple[object, ...]] = []
    with studio_client(pool) as client:

        def upload() -> str:
            r = client.post("/api/demos", files={"file": ("d.mcap", variants.pop())})
            assert r.status_code == 201, r.text
            return str(r.json()["id"])

        def both() -> None:
            r = client.post("/api/models", json={"demo_id": upload()})
            assert r.status_code == 201, r.text

        demo_id = upload()

        def fit() -> None:
            r = client.post("/api/models", json={"demo_id": demo_id})
            assert r.status_code == 201, r.text

        for label, fn in (
            ("POST /api/demos", upload),
            ("POST /api/models", fit),
            ("upload + fit", both),
        ):
            med, best = timed(fn, repeats)
            target = f"< 300 ms {verdict(med < 0.3)}" if fn is both else ""
            rows.append((label, med * 1e3, best * 1e3, target))
    loaded = read_demo(data)
    steps: tuple[tuple[str, Callable[[], object]], ...] = (
        ("  read + validate MCAP", lambda: read_demo(data)),
        ("  period estimate (summary)", lambda: estimate_demo_period(loaded)),
        ("  Skill.fit + metrics (library + fitting)", lambda: fit_skill(loaded, {})),
    )
    for label, step in steps:
        med, best = timed(step, repeats)
        rows.append((label, med * 1e3, best * 1e3, ""))
    how = "work pool on, as `rpdmp serve` runs" if pool else "work pool off"
    table(
        f"Upload-to-model, 60 s at 500 Hz ({len(d.t)} poses + stiffness, {len(data) / 1e6:.1f} "
        f"MB), {how}, target < 300 ms; load average {os.getloadavg()[0]:.2f}",
        ("step", "median ms", "min ms", "target"),
        rows,
    )


def bench_list(n_demos: int, repeats: int) -> None:
    small = demo(4.0, 100.0, joints=False)
    buf = io.BytesIO()
    write_demo(small, buf)
    data = buf.getvalue()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "recordings"
        store = DemoStore(root)
        t0 = time.perf_counter()
        for i in range(n_demos):
            store.add_demo_file(data, name=f"demo {i}")
        insert = (time.perf_counter() - t0) / n_demos
        with TestClient(create_app(Settings(data_dir=root, simulation=False))) as client:
            api_med, api_best = timed(lambda: client.get("/api/demos").json(), repeats)
        store_med, store_best = timed(store.list_demos, repeats)
        cold_med, cold_best = timed(lambda: DemoStore(root).list_demos(), repeats)

        def rebuild() -> None:
            (root / "index.json").unlink()
            DemoStore(root).list_demos()

        rebuild_med, rebuild_best = timed(rebuild, max(1, repeats // 2))
    table(
        f"Listing {n_demos} stored demos, target < 200 ms",
        ("operation", "median ms", "min ms"),
        [
            ("GET /api/demos", api_med * 1e3, api_best * 1e3),
            ("DemoStore.list_demos (warm)", store_med * 1e3, store_best * 1e3),
            ("open store + list (cold, from index.json)", cold_med * 1e3, cold_best * 1e3),
            ("rebuild index from sidecars + list", rebuild_med * 1e3, rebuild_best * 1e3),
            ("insert one demo (mean while filling)", insert * 1e3, insert * 1e3),
        ],
    )


def bench_throughput(repeats: int) -> None:
    rows: list[tuple[object, ...]] = []
    for duration, joints in ((60.0, False), (60.0, True)):
        d = demo(duration, 500.0, joints=joints)
        n_msgs = len(d.t) * (3 if joints else 2)
        buf = io.BytesIO()
        write_demo(d, buf)
        size = len(buf.getvalue())
        w_med, _ = timed(lambda d=d: write_demo(d, io.BytesIO()), repeats)  # type: ignore[misc]
        data = buf.getvalue()
        payload = sum(len(m) for tp in read_raw_from(data).topics.values() for m in tp.data)
        r_med, _ = timed(lambda data=data: read_demo(data), repeats)  # type: ignore[misc]
        label = "poses + stiffness" + (" + joints" if joints else "")
        rows.append(
            (
                label,
                n_msgs,
                f"{size / 1e6:.2f}",
                n_msgs / w_med / 1e3,
                n_msgs / r_med / 1e3,
                size / r_med / 1e6,
                f"{payload / r_med / 1e6:.0f} (>= 100) {verdict(payload / r_med >= 100e6)}",
            )
        )
    table(
        "MCAP throughput (studio layout, 60 s at 500 Hz, zstd chunks; wall time, medians)",
        (
            "channels",
            "messages",
            "file MB",
            "write k msg/s",
            "read k msg/s",
            "read file MB/s",
            "read message-data MB/s",
        ),
        rows,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and 200 demos")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} cores")
    bench_upload_to_model(repeats, pool=True)
    bench_upload_to_model(repeats, pool=False)
    bench_list(200 if args.quick else 1000, repeats)
    bench_throughput(repeats)


if __name__ == "__main__":
    main()
