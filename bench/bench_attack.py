"""The studio under attack: server memory and time while refusing hostile inputs, and the
throughput of 50 concurrent clients against this code and against another checkout (main).

    .venv/bin/python bench/bench_attack.py [--baseline DIR] [--seconds S]

Each attack runs against a fresh real uvicorn subprocess (``rpdmp serve``, simulation off),
whose peak resident memory is read from /proc (VmHWM, the kernel's high-water mark) against
its idle size. For the attacks the server's address space is capped at 4 GiB, so an
unbounded input fails there instead of taking the machine (the throughput runs are uncapped:
the cap counts every thread's reserved stack and malloc arena). ``--baseline DIR`` is a
source tree of the code to compare throughput with (e.g. ``git archive main | tar -x -C
DIR``); it runs with this venv.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests import attack_files as attack  # noqa: E402
from tests.conftest import mcap_bytes, periodic_demo  # noqa: E402

ADDRESS_SPACE_CAP = 4 << 30


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _mem_kb(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return 0


def _cap() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_CAP, ADDRESS_SPACE_CAP))


class Server:
    def __init__(
        self, source: Path, data: Path, upload_mb: float = 256, capped: bool = False
    ) -> None:
        self.port = _free_port()
        env = {
            **os.environ,
            "PYTHONPATH": str(source),
            "RPDMP_SIM": "0",
            "RPDMP_VIEWER": "0",
            "RPDMP_DATA_DIR": str(data),
            "RPDMP_MAX_UPLOAD_MB": str(upload_mb),
            "OPENBLAS_NUM_THREADS": "1",
            # fewer malloc arenas: the address-space cap then leaves room for the thread pool
            "MALLOC_ARENA_MAX": "2",
        }
        code = (
            "import sys, uvicorn; from app.main import create_app; "
            "uvicorn.run(create_app(), host='127.0.0.1', port=int(sys.argv[1]), "
            "log_level='error')"
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, str(self.port)],
            env=env,
            cwd=source,
            preexec_fn=_cap if capped else None,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/api/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        else:
            self.stop()
            raise RuntimeError("server did not start")

    def cpu_s(self) -> float:
        """User plus system CPU time the server has used (seconds)."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def rss_mb(self) -> float:
        return _mem_kb(self.proc.pid, "VmRSS") / 1024

    def peak_mb(self) -> float:
        return _mem_kb(self.proc.pid, "VmHWM") / 1024

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def _upload(url: str, data: bytes) -> httpx.Response:
    return httpx.post(url + "/api/demos", files={"file": ("x.mcap", data)}, timeout=120)


def attacks() -> list[tuple[str, float, object]]:
    """(name, upload limit MB, request function)."""
    zstd = attack.zstd_bomb(2 << 30)
    lz4 = attack.lz4_bomb(400 << 20)
    many = attack.many_messages_bomb(20_000_000)
    demo = mcap_bytes(periodic_demo())

    def fit_1e7(url: str) -> httpx.Response:
        demo_id = _upload(url, demo).json()["id"]
        return httpx.post(
            url + "/api/models", json={"demo_id": demo_id, "period_s": 1e-7}, timeout=120
        )

    return [
        (f"zstd chunk: {len(zstd) // 1024} kB -> 2 GiB", 1, lambda u: _upload(u, zstd)),
        (f"lz4 chunk: {len(lz4) // 1024} kB -> 400 MiB", 2, lambda u: _upload(u, lz4)),
        (f"20 M messages in {len(many) // 1024} kB", 1, lambda u: _upload(u, many)),
        ("fit with period_s=1e-7", 256, fit_1e7),
    ]


def run_attacks() -> None:
    print("| input | status | time s | peak above idle MB | detail |")
    print("| --- | --- | --- | --- | --- |")
    for name, upload_mb, fn in attacks():
        with tempfile.TemporaryDirectory() as data:
            srv = Server(ROOT, Path(data), upload_mb, capped=True)
            try:
                idle = srv.peak_mb()
                t0 = time.perf_counter()
                try:
                    r = fn(srv.url)  # type: ignore[operator]
                    status, detail = str(r.status_code), r.json().get("detail", "")[:70]
                except (httpx.HTTPError, ValueError) as exc:
                    status, detail = "error", f"{type(exc).__name__}: {exc}"[:70]
                took = time.perf_counter() - t0
                above = srv.peak_mb() - idle
            finally:
                srv.stop()
        print(f"| {name} | {status} | {took:.2f} | {above:.0f} | {detail} |")


async def _get(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, path: str) -> int:
    """One keep-alive HTTP/1.1 GET on an open connection; returns the status."""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    length = 0
    for line in lines[1:]:
        if line.lower().startswith("content-length:"):
            length = int(line.split(":", 1)[1])
    await reader.readexactly(length)
    return int(lines[0].split()[1])


async def _load(url: str, clients: int, seconds: float) -> tuple[float, int]:
    """``clients`` keep-alive connections, each sending GETs back to back (a raw client:
    the load generator must cost far less than the server)."""
    port = int(url.rsplit(":", 1)[1])
    done = 0
    errors = 0
    stop = time.monotonic() + seconds

    async def client() -> None:
        nonlocal done, errors
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        i = 0
        try:
            while time.monotonic() < stop:
                status = await _get(reader, writer, "/api/demos" if i % 2 else "/api/health")
                done += status == 200
                errors += status != 200
                i += 1
        finally:
            writer.close()

    t0 = time.monotonic()
    await asyncio.gather(*(client() for _ in range(clients)))
    return done / (time.monotonic() - t0), errors


def throughput(source: Path, seconds: float, clients: int = 50) -> tuple[float, int, float]:
    """Requests/s, errors and the server's CPU ms per request (less sensitive than the rate
    to other load on the machine)."""
    with tempfile.TemporaryDirectory() as data:
        srv = Server(source, Path(data))
        try:
            for seed in range(10):
                demo = mcap_bytes(periodic_demo(seed=seed, noise=0.001))
                assert _upload(srv.url, demo).status_code == 201
            cpu0 = srv.cpu_s()
            t0 = time.monotonic()
            rate, errors = asyncio.run(_load(srv.url, clients, seconds))
            n = rate * (time.monotonic() - t0)
            return rate, errors, 1000 * (srv.cpu_s() - cpu0) / max(n, 1)
        finally:
            srv.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--baseline", type=Path, help="source tree to compare throughput with")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    print("## Refusing hostile inputs (fresh server each; RPDMP_MAX_UPLOAD_MB as noted)\n")
    run_attacks()
    print("\n## Throughput, 50 concurrent clients (GET /api/demos and /api/health, 10 demos)\n")
    print("| code | round | requests/s | server CPU ms/request | errors |")
    print("| --- | --- | --- | --- | --- |")
    trees = [("this tree", ROOT)] + ([("baseline", args.baseline)] if args.baseline else [])
    rates: dict[str, list[float]] = {label: [] for label, _ in trees}
    cpus: dict[str, list[float]] = {label: [] for label, _ in trees}
    for rnd in range(args.rounds):  # alternate, so load from elsewhere hits both alike
        for label, tree in trees:
            rate, errors, cpu = throughput(tree, args.seconds)
            rates[label].append(rate)
            cpus[label].append(cpu)
            print(f"| {label} | {rnd + 1} | {rate:.0f} | {cpu:.2f} | {errors} |")
    for label in rates:
        rate, cpu = statistics.median(rates[label]), statistics.median(cpus[label])
        print(f"| {label} | median | {rate:.0f} | {cpu:.2f} | |")


if __name__ == "__main__":
    main()
