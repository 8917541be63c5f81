"""Recordings: read speed, upload + fit against ``Skill.fit`` alone, a 10-minute ROS 2 bag of
/tf, and hostile inputs of every format (time and peak memory in a fresh process each).

    .venv/bin/python bench/bench_import.py [--quick]

Figures (see README "Recordings"): the 60 s, 500 Hz pose + stiffness demo read at >= 100 MB/s
of uncompressed message data; upload + fit <= 1.3x ``Skill.fit`` of the same arrays (measured
with the work pool on, as ``rpdmp serve`` runs, and off; the steps of the route timed alone); the
10-minute bag (/tf at 1 kHz, a 3-link chain) imported in < 2 s, the composed pose equal to the
chain's product to 1e-9; every hostile input refused (or read) in < 2 s within 4x its size +
200 MB above idle.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


from app.demo import Demonstration  # noqa: E402
from app.recordings import ImportOptions, read_demo, write_demo  # noqa: E402
from app.recordings.reader import read_raw_from  # noqa: E402
from bench.bench_service import demo, studio_client  # noqa: E402
from rpdmp import Skill  # noqa: E402


def timed(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time (s) of ``fn``."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def table(title: str, header: tuple[str, ...], rows: list[tuple[object, ...]]) -> None:
    print(f"\n{title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        cells = [f"{c:.3g}" if isinstance(c, float) else str(c) for c in row]
        print("| " + " | ".join(cells) + " |")


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def cpu_timed(fn: Callable[[], object], repeats: int) -> float:
    """Median process CPU time (s) of ``fn``."""
    out = []
    for _ in range(repeats):
        t0 = time.process_time()
        fn()
        out.append(time.process_time() - t0)
    return statistics.median(out)


def route_steps(d: Demonstration, data: bytes, repeats: int) -> list[tuple[object, ...]]:
    """The steps of the upload and fit routes, each timed alone (median wall ms)."""
    from app.fitting import check_demo_usable
    from app.modelling import fit_and_store
    from app.recordings import ReadLimits
    from app.store import DemoStore
    from app.store.demo_store import file_sha256
    from app.store.summaries import demo_summary

    limits = ReadLimits.for_file(len(data))
    loaded = read_demo(data)
    rows: list[tuple[object, ...]] = []
    with tempfile.TemporaryDirectory() as tmp:
        store = DemoStore(Path(tmp) / "store")
        path = Path(tmp) / "d.mcap"
        path.write_bytes(data)
        ids: list[str] = []

        def store_file() -> None:  # the whole of storing an upload, decode included
            vbuf = io.BytesIO()
            write_demo(dataclasses.replace(d, name=f"step {len(ids)}"), vbuf)
            up = store.tmp_dir / "x.upload"
            up.write_bytes(vbuf.getvalue())
            t0 = time.perf_counter()
            s = store.add_demo_file(
                up, move=True, dedupe=True, check=check_demo_usable, limits=limits
            )
            times.append(time.perf_counter() - t0)
            ids.append(s["id"])

        times: list[float] = []
        for _ in range(repeats):
            store_file()
        steps: tuple[tuple[str, Callable[[], object]], ...] = (
            ("  sha256 of the file", lambda: file_sha256(path)),
            ("  read_demo (decode + validate)", lambda: read_demo(path, limits=limits)),
            ("  check_demo_usable", lambda: check_demo_usable(loaded)),
            ("  summary (period estimate)", lambda: demo_summary(loaded, "x", "x", len(data))),
        )
        for label, step in steps:
            rows.append((label, timed(step, repeats) * 1e3, ""))
        rows.append(
            (
                "  store.add_demo_file (all of the above, sidecar, index)",
                statistics.median(times) * 1e3,
                "",
            )
        )
        rows.append(
            (
                "  fit_and_store (demo held decoded, no pool)",
                timed(lambda: fit_and_store(store, ids[-1], {}), repeats) * 1e3,
                "",
            )
        )
    return rows


def upload_and_fit(
    variants: list[bytes], fit_alone: Callable[[], None], repeats: int, pool: bool
) -> tuple[float, float, float, float]:
    """Median ms of: Skill.fit alone, upload + fit, upload, fit request (interleaved, so both
    see the same load), through the HTTP routes with the work pool on or off."""
    with studio_client(pool) as client:
        up_t: list[float] = []
        fit_req_t: list[float] = []

        def upload_fit() -> None:
            t0 = time.perf_counter()
            r = client.post("/api/demos", files={"file": ("d.mcap", variants.pop())})
            assert r.status_code == 201, r.text
            t1 = time.perf_counter()
            r = client.post("/api/models", json={"demo_id": r.json()["id"]})
            assert r.status_code == 201, r.text
            up_t.append(t1 - t0)
            fit_req_t.append(time.perf_counter() - t1)

        upload_fit()
        up_t.clear()
        fit_req_t.clear()
        fit_t, both_t = [], []
        for _ in range(repeats):
            fit_t.append(timed(fit_alone, 1))
            both_t.append(timed(upload_fit, 1))
    return (
        statistics.median(fit_t) * 1e3,
        statistics.median(both_t) * 1e3,
        statistics.median(up_t) * 1e3,
        statistics.median(fit_req_t) * 1e3,
    )


def bench_read_and_fit(repeats: int) -> None:
    d = demo(60.0, 500.0, joints=False)
    buf = io.BytesIO()
    write_demo(d, buf)
    data = buf.getvalue()
    raw = read_raw_from(data)
    payload = sum(len(m) for tp in raw.topics.values() for m in tp.data)
    read_demo(data)
    read_s = timed(lambda: read_demo(data), repeats)
    read_cpu = cpu_timed(lambda: read_demo(data), repeats)
    loaded = read_demo(data)

    def fit_alone() -> None:
        Skill(n_basis=30).fit(
            loaded.t,
            position=loaded.position,
            orientation=loaded.orientation,
            stiffness=loaded.stiffness,
        )

    # every upload a file of its own (another name in its metadata): identical bytes would
    # be recognised as already stored and not read again
    variants = []
    for i in range(2 * repeats + 2):
        vbuf = io.BytesIO()
        write_demo(dataclasses.replace(d, name=f"bench {i}"), vbuf)
        variants.append(vbuf.getvalue())
    rows: list[tuple[object, ...]] = [
        (
            "read_demo (wall)",
            read_s * 1e3,
            f"{payload / read_s / 1e6:.0f} MB/s (>= 100) {verdict(payload / read_s >= 100e6)}",
        ),
        (
            "read_demo (CPU)",
            read_cpu * 1e3,
            f"{payload / read_cpu / 1e6:.0f} MB/s (>= 100) {verdict(payload / read_cpu >= 100e6)}",
        ),
    ]
    for pool in (True, False):
        fit_ms, both_ms, up_ms, req_ms = upload_and_fit(variants, fit_alone, repeats, pool)
        how = "work pool on, as `rpdmp serve` runs" if pool else "work pool off"
        ratio = both_ms / fit_ms
        rows += [
            (f"Skill.fit of the arrays ({how})", fit_ms, ""),
            (
                f"upload + fit (HTTP, {how})",
                both_ms,
                f"{ratio:.2f}x Skill.fit (<= 1.3) {verdict(ratio <= 1.3)}"
                + (" <- the figure" if pool else ""),
            ),
            ("  POST /api/demos", up_ms, ""),
            ("  POST /api/models", req_ms, ""),
        ]
    rows += route_steps(d, data, repeats)
    table(
        f"Read and fit: 60 s at 500 Hz, poses + stiffness ({len(d.t)} + {len(d.t)} messages, "
        f"file {len(data) / 1e6:.2f} MB, {payload / 1e6:.2f} MB of message data); "
        f"load average {os.getloadavg()[0]:.2f}",
        ("step", "median ms", "figure"),
        rows,
    )


def tf_bag(path: Path, minutes: float, rate_hz: float) -> tuple[Path, np.ndarray]:
    """A ROS 2 .db3 bag: /tf at ``rate_hz`` (one TFMessage of the 3 dynamic links per stamp)
    and /tf_static; messages serialised by rosbags' typestore once, then stamped and valued
    per message (same layout), written by rosbags' writer."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tests import rosbag_files as rf

    t = np.arange(round(minutes * 60 * rate_hz)) / rate_hz
    ns = rf.START_S * 10**9 + np.round(t * 1e9).astype(np.int64)
    ts = rf._store(False)
    T = rf._types(ts)
    motion = rf.link_motion(t)
    template = T["tf"](
        transforms=[
            rf._tstamped(T, int(ns[0]), par, chi, motion[k][0][0], motion[k][1][0], False)
            for k, (par, chi) in enumerate(rf.LINKS)
        ]
    )
    first = bytes(ts.serialize_cdr(template, "tf2_msgs/msg/TFMessage"))
    from app.recordings.cdr import layout

    lay = layout("tf2_msgs/TFMessage", first, False)
    n = len(t)
    arr = np.tile(np.frombuffer(first, dtype=np.uint8), (n, 1))
    for k in range(3):
        st = lay.stamps[k]
        arr[:, st : st + 4] = (ns // 10**9).astype("<i4").view(np.uint8).reshape(n, 4)
        arr[:, st + 4 : st + 8] = (ns % 10**9).astype("<u4").view(np.uint8).reshape(n, 4)
        p, r = motion[k]
        vals = np.c_[p, r.as_quat()].astype("<f8")
        off = lay.doubles[k]
        arr[:, off : off + 56] = vals.view(np.uint8).reshape(n, 56)
    static = T["tf"](
        transforms=[rf._tstamped(T, int(ns[0]), *rf.STATIC[:2], rf.STATIC[2], rf.STATIC[3], False)]
    )
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        c_static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        w.write(c_static, int(ns[0]), ts.serialize_cdr(static, "tf2_msgs/msg/TFMessage"))
        for i, stamp in enumerate(ns.tolist()):
            w.write(c_tf, stamp, arr[i].tobytes())
    return rf.storage_file(path), t


def bench_tf_bag(minutes: float, repeats: int) -> None:
    from tests import rosbag_files as rf

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        db3, t = tf_bag(Path(tmp) / "bag", minutes, 1000.0)
        made = time.perf_counter() - t0
        opts = ImportOptions(parent_frame="world", child_frame="hand")
        best, cpu = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            d = read_demo(db3, opts)
            best.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        p, q = rf.chain_truth(t, with_static=True)
        dp = float(np.abs(d.position - p).max())
        dq = float(np.abs(np.abs(np.sum(d.orientation * q, axis=1)) - 1.0).max())
        size = db3.stat().st_size
    table(
        f"ROS 2 .db3 bag: {minutes:g} min of /tf at 1 kHz (3 dynamic links + 1 static), "
        f"{len(t)} messages, {size / 1e6:.0f} MB (written in {made:.0f} s); "
        f"load average {os.getloadavg()[0]:.2f}",
        ("step", "value", "figure"),
        [
            (
                "import world -> hand (median s)",
                statistics.median(best),
                f"< 2 s {verdict(statistics.median(best) < 2)}",
            ),
            ("import (min s)", min(best), ""),
            (
                "import (CPU s, median)",
                statistics.median(cpu),
                f"< 2 s {verdict(statistics.median(cpu) < 2)}",
            ),
            ("poses", d.n_samples, f"{len(t)} {verdict(d.n_samples == len(t))}"),
            ("max |position - chain product| (m)", dp, f"<= 1e-9 {verdict(dp <= 1e-9)}"),
            ("max |1 - |<q, chain product>|| ", dq, f"<= 1e-9 {verdict(dq <= 1e-9)}"),
        ],
    )


CHILD = r"""
import json, os, sys, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
sys.path.insert(0, sys.argv[1])
from app.recordings import ImportOptions, read_demo

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
    return 0

path, opts, via = sys.argv[2], json.loads(sys.argv[3]), sys.argv[4]
client = None
if via == "upload":
    import tempfile
    from pathlib import Path
    from fastapi.testclient import TestClient
    from app.main import create_app
    from app.settings import Settings
    tmp = tempfile.mkdtemp()
    client = TestClient(create_app(Settings(data_dir=Path(tmp), simulation=False)))
    client.__enter__()
    body = open(path, "rb").read()
idle = status("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
t0 = time.perf_counter()
try:
    if client is not None:
        r = client.post("/api/demos", files={"file": (os.path.basename(path), body)}, data=opts)
        outcome = f"{r.status_code} {r.json().get('detail', 'stored')}"
    else:
        d = read_demo(path, ImportOptions(**opts))
        outcome = f"read {d.n_samples} poses"
except Exception as exc:
    outcome = f"{type(exc).__name__}: {exc}"
dt = time.perf_counter() - t0
print(json.dumps({"s": dt, "peak": status("VmHWM") - idle, "outcome": outcome}))
"""


def measure(path: Path, opts: dict[str, object], via: str = "read") -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(ROOT), str(path), json.dumps(opts), via],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def padded_json_mcap(path: Path, target_bytes: int) -> int:
    """An MCAP of pose JSON padded with whitespace (zstd chunks): decoded bytes returned."""
    from mcap.writer import CompressionType, Writer

    rng = np.random.default_rng(0)
    pad_len = 8192
    decoded = 0
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start()
        sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
        cid = w.register_channel("/ee_pose", "json", sid)
        i = 0
        while f.tell() < target_bytes:
            runs = rng.integers(1, 40, size=pad_len // 8)
            chars = rng.choice(np.frombuffer(b" \n\t\r", dtype=np.uint8), size=len(runs))
            pad = np.repeat(chars, runs)[:pad_len].tobytes()
            ns = 1_000_000_000 + i * 2_000_000
            msg = (
                b'{"timestamp":' + pad + b'{"sec":%d,"nsec":%d},"pose":{"position":{"x":%f,'
                b'"y":0,"z":0.4},"orientation":{"x":0,"y":0,"z":0,"w":1}}}'
                % (ns // 10**9, ns % 10**9, 0.1 * np.sin(i / 50))
            )
            w.add_message(cid, ns, msg, ns)
            decoded += len(msg)
            i += 1
        w.finish()
    return decoded


def million_row_db(path: Path, blob_sql: str) -> Path:
    """A ROS 2 .db3 bag whose /tf topic holds a million rows, each message ``blob_sql``
    (an SQL expression: ``x''`` for empty, ``randomblob(16)`` for garbage)."""
    import sqlite3

    conn = sqlite3.connect(path)
    conn.executescript(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
        "serialization_format TEXT, offered_qos_profiles TEXT);"
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, "
        "timestamp INTEGER, data BLOB);"
        "INSERT INTO topics VALUES (1, '/tf', 'tf2_msgs/msg/TFMessage', 'cdr', '');"
    )
    conn.execute(
        "INSERT INTO messages(topic_id, timestamp, data) WITH RECURSIVE n(i) AS "
        "(SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 1000000) "
        f"SELECT 1, i, {blob_sql} FROM n"
    )
    conn.commit()
    conn.close()
    return path


def bench_hostile() -> None:
    import lz4.frame

    from tests import rosbag_files as rf

    rows: list[tuple[object, ...]] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cases: list[tuple[str, Path, dict[str, object], str]] = []
        bomb = d / "padded.mcap"
        decoded = padded_json_mcap(bomb, 8 << 20)
        cases.append((f"MCAP padded JSON ({decoded >> 20} MiB decoded)", bomb, {}, "read"))
        cases.append(("  the same, uploaded", bomb, {}, "upload"))
        msgs, _ = rf.messages(4.0, 100.0, ros1=True, pose=False, joints=False)
        bag = rf.write_ros1(d / "small.bag", msgs, "lz4")
        big = d / "bomb.bag"
        big.write_bytes(rf.ros1_bag_bomb(bag.read_bytes(), 2**32 - 1, lz4.frame))
        cases.append(("ROS 1 bag, a 4 GiB lz4 chunk", big, {}, "read"))
        lying = d / "lying.bag"
        lying.write_bytes(rf.ros1_bag_bomb(bag.read_bytes(), 1 << 30, lz4.frame, declared=4096))
        cases.append(("ROS 1 bag, 1 GiB chunk declaring 4 KiB", lying, {}, "read"))
        rows_db = million_row_db(d / "million.db3", "x''")
        cases.append(("sqlite .db3, a million empty rows", rows_db, {}, "read"))
        garbage = million_row_db(d / "garbage.db3", "randomblob(16)")
        cases.append(("sqlite .db3, a million 16-byte garbage rows", garbage, {}, "read"))
        line = d / "line.csv"
        with open(line, "wb") as f:
            f.write(b"t,x,y,z,qx,qy,qz,qw\n0,")
            f.truncate(1 << 30)
        cases.append(("CSV with a 1 GiB line (sparse)", line, {"format": "csv"}, "read"))
        c3d = ROOT / "tests" / "data" / "wheelchair-propulsion" / "gloves.c3d"
        fat = bytearray(c3d.read_bytes())
        fat[8:10] = (65000).to_bytes(2, "little")
        fat_path = d / "fat.c3d"
        fat_path.write_bytes(bytes(fat))
        cases.append(
            (
                "C3D header claiming 65000 frames",
                fat_path,
                {"markers": ["GloveR1", "GloveR2", "GloveR3"]},
                "read",
            )
        )
        for label, path, opts, via in cases:
            size = path.stat().st_size
            stored = os.stat(path).st_blocks * 512
            got = measure(path, opts, via)
            budget = 4 * min(size, stored if stored else size) + 200 * 2**20
            peak = int(got["peak"])  # type: ignore[call-overload]
            ok = float(got["s"]) < 2 and peak < min(budget, 300 * 10**6)  # type: ignore[arg-type]
            rows.append(
                (
                    label,
                    f"{size / 2**20:.1f}",
                    f"{got['s']:.2f}",
                    f"{peak / 2**20:.0f}",
                    f"{budget / 2**20:.0f}",
                    verdict(ok),
                    str(got["outcome"])[:90],
                )
            )
    table(
        "Hostile inputs (fresh process each; peak RSS above idle; budget 4x the bytes on disk + "
        "200 MiB; target < 2 s and < 300 MB)",
        ("input", "file MiB", "s", "peak MiB", "budget MiB", "< 2 s and budget", "outcome"),
        rows,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats, a 2-minute bag")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} cores")
    bench_read_and_fit(repeats)
    bench_tf_bag(2.0 if args.quick else 10.0, 3)
    bench_hostile()


if __name__ == "__main__":
    main()
