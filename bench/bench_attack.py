"""The studio under attack: server memory and time while refusing hostile inputs (bombs, large
JSON bodies), websocket handshakes on the viewer's internal port, 20 concurrent maximal fits
with /api/health sampled throughout, 5,000 half-open connections against a real client, and
the throughput of 50 concurrent clients against this code and another checkout.

    .venv/bin/python bench/bench_attack.py [--baseline DIR] [--seconds S] [--only SECTION]
                                           [--slow-runs N]

Each attack runs against a fresh real uvicorn subprocess (``rpdmp serve``, simulation off),
whose peak resident memory is read from /proc (VmHWM, the kernel's high-water mark) against
its idle size. For the attacks the server's address space is capped at 4 GiB, so an
unbounded input fails there instead of taking the machine (the throughput runs are uncapped:
the cap counts every thread's reserved stack and malloc arena). ``--baseline DIR`` is a
source tree of the code to compare throughput with, run with this venv; the figure is
against the studio before its slow-client, body and heavy-work bounds (``git archive f6d424e
| tar -x -C DIR``). The half-open section (``--only slow``, ``--slow-runs N`` to repeat it)
and the throughput section end with PASS/FAIL against their figures. The half-open section
shares the machine's cores between the server, the flood and the real client: beside the
slowest requests it prints how long the server's event-loop thread waited for a CPU
meanwhile (schedstat), so that a machine busy with other work can be told from a server
that stalls.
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
from typing import Any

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
        self,
        source: Path,
        data: Path,
        upload_mb: float = 256,
        capped: bool = False,
        *,
        viewer: bool = False,
        log: Path | None = None,
    ) -> None:
        self.port = _free_port()
        self.log = log
        env = {
            **os.environ,
            "PYTHONPATH": str(source),
            "RPDMP_SIM": "0",
            "RPDMP_VIEWER": "1" if viewer else "0",
            "RPDMP_VISER_PORT": str(_free_port()),
            "RPDMP_DATA_DIR": str(data),
            "RPDMP_MAX_UPLOAD_MB": str(upload_mb),
            # fits and rollouts in worker processes, as `rpdmp serve` runs them
            "RPDMP_WORK_PROCESSES": os.environ.get("RPDMP_WORK_PROCESSES", "1"),
            "OPENBLAS_NUM_THREADS": "1",
            # fewer malloc arenas: the address-space cap then leaves room for the thread pool
            "MALLOC_ARENA_MAX": "2",
        }
        # as `rpdmp serve` starts it (a tree without the slow-client limits runs plain uvicorn)
        code = (
            "import sys, uvicorn; from app.main import create_app\n"
            "app = create_app()\n"
            "try:\n"
            "    from app.api import connections as c\n"
            "    c.raise_descriptor_limit(); c.install_log_limits(); opts = c.uvicorn_options()\n"
            "    c.freeze_startup_objects()\n"
            "except ImportError:\n"
            "    c, opts = None, {}\n"
            "if hasattr(c, 'serve'):  # rpdmp serve's own server (accepting in small batches)\n"
            "    c.serve(app, '127.0.0.1', int(sys.argv[1]), 'warning')\n"
            "else:\n"
            "    uvicorn.run(app, host='127.0.0.1', port=int(sys.argv[1]), "
            "log_level='warning', **opts)"
        )
        self._log_file = open(log, "wb") if log is not None else None
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code, str(self.port)],
            env=env,
            cwd=source,
            preexec_fn=_cap if capped else None,
            stdout=self._log_file or subprocess.DEVNULL,
            stderr=self._log_file or subprocess.DEVNULL,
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

    def pids(self) -> list[int]:
        """The server and every process it started (worker processes, the fork server)."""
        found, todo = [], [self.proc.pid]
        while todo:
            pid = todo.pop()
            found.append(pid)
            for task in Path(f"/proc/{pid}/task").glob("*/children"):
                try:
                    todo.extend(int(c) for c in task.read_text().split())
                except OSError:
                    pass
        return found

    def _sum_kb(self, key: str) -> int:
        total = 0
        for pid in self.pids():
            try:
                total += _mem_kb(pid, key)
            except OSError:  # gone meanwhile
                pass
        return total

    def rss_mb(self) -> float:
        """Resident memory of the server and its worker processes together."""
        return self._sum_kb("VmRSS") / 1024

    def peak_mb(self) -> float:
        """The sum of each process's own high-water mark (an upper bound of the joint peak)."""
        return self._sum_kb("VmHWM") / 1024

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        if self._log_file is not None:
            self._log_file.close()

    def log_bytes(self) -> int:
        return self.log.stat().st_size if self.log is not None and self.log.exists() else 0


def _upload(url: str, data: bytes) -> httpx.Response:
    return httpx.post(url + "/api/demos", files={"file": ("x.mcap", data)}, timeout=120)


def attacks() -> list[tuple[str, float, object, int]]:
    """(name, upload limit MB, request function, bytes it sends)."""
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
        (f"zstd chunk: {len(zstd) // 1024} kB -> 2 GiB", 1, lambda u: _upload(u, zstd), len(zstd)),
        (f"lz4 chunk: {len(lz4) // 1024} kB -> 400 MiB", 2, lambda u: _upload(u, lz4), len(lz4)),
        (f"20 M messages in {len(many) // 1024} kB", 1, lambda u: _upload(u, many), len(many)),
        ("fit with period_s=1e-7", 256, fit_1e7, len(demo)),
    ]


#: peak memory above idle allowed for an upload: this many times its size, plus ALLOWANCE_MB
UPLOAD_FACTOR = 4
ALLOWANCE_MB = 200
JSON_PEAK_MB = 50
HEAVY_RSS_MB = 1536
HEALTH_P99_MS = 100.0


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def run_attacks() -> bool:
    """Each hostile input against a fresh server; returns whether every peak kept within
    :data:`UPLOAD_FACTOR` times the bytes sent plus :data:`ALLOWANCE_MB`."""
    print("| input | status | time s | peak above idle MB | budget MB | detail |")
    print("| --- | --- | --- | --- | --- | --- |")
    held = True
    for name, upload_mb, fn, size in attacks():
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
        budget = UPLOAD_FACTOR * size / 2**20 + ALLOWANCE_MB
        held &= above <= budget and status != "error"
        print(f"| {name} | {status} | {took:.2f} | {above:.0f} | {budget:.0f} | {detail} |")
    print(
        f"\nPeak above idle <= {UPLOAD_FACTOR}x the bytes sent + {ALLOWANCE_MB} MB, every input "
        f"answered: {_verdict(held)}"
    )
    return held


# ------------------------------------------------------------------------------ back door


def _direct_handshake(port: int, origin: str | None, key: str | None = None) -> int:
    """A websocket handshake as viser's client sends it; the answer's status (101: accepted)."""
    import viser

    lines = [
        "GET / HTTP/1.1",
        f"Host: 127.0.0.1:{port}",
        "Upgrade: websocket",
        "Connection: Upgrade",
        "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
        "Sec-WebSocket-Version: 13",
        f"Sec-WebSocket-Protocol: viser-v{viser.__version__}",
    ]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    if key is not None:
        lines.append(f"X-Rpdmp-Viewer-Key: {key}")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        status_line = sock.recv(4096).split(b"\r\n", 1)[0]
    return int(status_line.split()[1])


def run_backdoor(attempts: int = 60) -> bool:
    """Websocket handshakes on viser's internal port and on the studio's, counted by answer;
    returns whether none was accepted anywhere but the studio's /viewer."""
    print("| port | origin | handshakes | accepted (101) | refused |")
    print("| --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as data:
        srv = Server(ROOT, Path(data), viewer=True)
        try:
            viser_port = httpx.get(srv.url + "/api/viewer", timeout=10).json()["port"]
            origins = [None, "http://evil.example", f"http://127.0.0.1:{viser_port}", "null"]
            accepted = 0
            for origin in origins:
                codes = [_direct_handshake(viser_port, origin) for _ in range(attempts)]
                ok = codes.count(101)
                accepted += ok
                print(
                    f"| internal {viser_port} | {origin or '(none)'} | {attempts} | {ok} | "
                    f"{attempts - ok} ({', '.join(sorted(set(map(str, codes))))}) |"
                )
            codes = [_direct_handshake(srv.port, None) for _ in range(attempts)]
            ok = codes.count(101)
            accepted += ok
            print(f"| studio {srv.port} (/) | (none) | {attempts} | {ok} | {attempts - ok} |")
            import viser
            from websockets.sync.client import connect

            with connect(
                f"ws://127.0.0.1:{srv.port}/viewer",
                subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
                open_timeout=10,
            ) as ws:
                relayed = isinstance(ws.recv(timeout=10), bytes)
            print(f"| studio {srv.port} (/viewer) | (none) | 1 | {int(relayed)} | 0 |")
        finally:
            srv.stop()
    held = accepted == 0 and relayed
    print(
        f"\n{accepted} handshakes accepted other than the studio's /viewer (which relayed: "
        f"{relayed}): {_verdict(held)}"
    )
    return held


# ------------------------------------------------------------------------------ JSON bodies


def _chunks(total: int, piece: int = 1 << 20) -> object:
    yield b'{"version": 1, "pad": "'
    for _ in range(total // piece):
        yield b" " * piece
    yield b'"}'


def run_json_bodies(mb: int = 64) -> bool:
    """Peak server memory above idle for large JSON bodies (declared length and chunked);
    returns whether every peak kept within :data:`JSON_PEAK_MB`."""
    print("| body | status | time s | peak above idle MB | detail |")
    print("| --- | --- | --- | --- | --- |")
    size = mb << 20
    padded = b'{"version": 1' + b" " * size + b"}"
    cases = [
        (f"PUT table, {mb} MB padded, Content-Length", "/api/collaboration/table", padded),
        (f"PUT table, {mb} MB, chunked", "/api/collaboration/table", None),
        (f"POST fit options, {mb} MB padded", "/api/models", padded),
    ]
    worst = 0.0
    for name, path, body in cases:
        with tempfile.TemporaryDirectory() as data:
            srv = Server(ROOT, Path(data), capped=True)
            try:
                idle = srv.peak_mb()
                t0 = time.perf_counter()
                content = body if body is not None else _chunks(size)
                method = "PUT" if "table" in path else "POST"
                try:
                    r = httpx.request(
                        method,
                        srv.url + path,
                        content=content,  # type: ignore[arg-type]
                        headers={"content-type": "application/json"},
                        timeout=120,
                    )
                    status, detail = str(r.status_code), r.json().get("detail", "")
                except httpx.HTTPError as exc:  # the server closed the stream after refusing
                    status, detail = "closed", f"{type(exc).__name__}"
                took = time.perf_counter() - t0
                above = srv.peak_mb() - idle
            finally:
                srv.stop()
        worst = max(worst, above)
        print(f"| {name} | {status} | {took:.2f} | {above:.0f} | {str(detail)[:60]} |")
    held = worst <= JSON_PEAK_MB
    print(f"\nPeak above idle <= {JSON_PEAK_MB} MB (worst {worst:.0f} MB): {_verdict(held)}")
    return held


# ------------------------------------------------------------------------------ heavy work


def run_heavy(n: int = 20) -> bool:
    """``n`` concurrent fits at the largest allowed options; /api/health sampled throughout.
    Returns whether RSS kept within :data:`HEAVY_RSS_MB` above idle and the probes' p99 under
    :data:`HEALTH_P99_MS`."""
    demo = mcap_bytes(periodic_demo(n_cycles=20, rate=500, noise=0.001))
    maximal = {"n_basis": 500, "samples_per_cycle": 20000, "harmonics": 500}
    with tempfile.TemporaryDirectory() as data:
        srv = Server(ROOT, Path(data))
        try:
            demo_id = _upload(srv.url, demo).json()["id"]
            idle = srv.rss_mb()
            peak = [idle]
            health: list[float] = []
            statuses: list[int] = []
            stop = asyncio.Event()

            async def fit(client: httpx.AsyncClient) -> None:
                r = await client.post("/api/models", json={"demo_id": demo_id, **maximal})
                statuses.append(r.status_code)

            async def probe(client: httpx.AsyncClient) -> None:
                while not stop.is_set():
                    t0 = time.perf_counter()
                    r = await client.get("/api/health")
                    health.append(time.perf_counter() - t0)
                    assert r.status_code == 200
                    peak[0] = max(peak[0], srv.rss_mb())
                    await asyncio.sleep(0.05)

            async def main() -> float:
                limits = httpx.Limits(max_connections=n + 5)
                async with (
                    httpx.AsyncClient(base_url=srv.url, timeout=600, limits=limits) as a,
                    httpx.AsyncClient(base_url=srv.url, timeout=30) as b,
                ):
                    prober = asyncio.create_task(probe(b))
                    t0 = time.perf_counter()
                    await asyncio.gather(*(fit(a) for _ in range(n)))
                    took = time.perf_counter() - t0
                    await asyncio.sleep(0.5)
                    stop.set()
                    await prober
                    return took

            took = asyncio.run(main())
            hwm = srv.peak_mb()
        finally:
            srv.stop()
    health.sort()
    p99 = health[min(len(health) - 1, int(0.99 * len(health)))] * 1000
    counts = ", ".join(f"{statuses.count(c)} x {c}" for c in sorted(set(statuses)))
    where = "worker processes" if os.environ.get("RPDMP_WORK_PROCESSES", "1") == "1" else "threads"
    print(f"fits in the server's {where} (RPDMP_WORK_PROCESSES); RSS counts every process\n")
    print(
        "| fits | answers | time s | RSS above idle MB (sampled / high-water) | "
        "health probes | health p99 ms | health max ms |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    print(
        f"| {n} at {maximal} | {counts} | {took:.1f} | {peak[0] - idle:.0f} / "
        f"{hwm - idle:.0f} | {len(health)} | {p99:.1f} | {health[-1] * 1000:.1f} |"
    )
    rss = max(peak[0], hwm) - idle
    held = rss <= HEAVY_RSS_MB and p99 < HEALTH_P99_MS
    print(
        f"\nRSS above idle <= {HEAVY_RSS_MB} MB ({rss:.0f}) and /api/health p99 < "
        f"{HEALTH_P99_MS:g} ms ({p99:.1f}); load average {os.getloadavg()[0]:.2f}: "
        f"{_verdict(held)}"
    )
    return held


# ------------------------------------------------------------------------------ slow clients

#: what each half-open connection sends: a request whose headers never end
HALF_OPEN_HEAD = b"GET /api/demos HTTP/1.1\r\nHost: 127.0.0.1\r\nX-a: "


def _flood(port: int, n: int, seconds: float, report: Any) -> None:
    """``n`` half-open connections (headers never finished, a byte sent every 5 s; reopened
    when the server closes them) for ``seconds``; puts the number the server closed and this
    process's CPU seconds into ``report``.

    Plain non-blocking sockets on one selector: the attacker shares the machine's cores with
    the server, so it must cost far less than the server (an asyncio client with a task per
    connection and a ``wait_for`` per byte cost about as much CPU as the server itself)."""
    import collections
    import errno
    import selectors

    _soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
    sel = selectors.DefaultSelector()
    closed = 0
    stop = time.monotonic() + seconds
    dribble: collections.deque[tuple[float, socket.socket]] = collections.deque()
    retry: collections.deque[float] = collections.deque()  # when to try a failed open again

    def open_one() -> None:
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        except OSError:  # out of descriptors here: try again later
            retry.append(time.monotonic() + 0.5)
            return
        sock.setblocking(False)
        code = sock.connect_ex(("127.0.0.1", port))
        if code not in (0, errno.EINPROGRESS):
            sock.close()
            retry.append(time.monotonic() + 0.5)
            return
        sel.register(sock, selectors.EVENT_WRITE, "connecting")

    def drop(sock: socket.socket, by_server: bool) -> None:
        nonlocal closed
        closed += by_server
        sel.unregister(sock)
        sock.close()
        open_one()

    for _ in range(n):
        open_one()
    while (now := time.monotonic()) < stop:
        for key, _events in sel.select(timeout=0.1):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            if key.data == "connecting":
                if sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR):
                    sel.unregister(sock)
                    sock.close()
                    retry.append(now + 0.5)
                    continue
                try:
                    sock.send(HALF_OPEN_HEAD)
                except OSError:
                    drop(sock, True)
                    continue
                sel.modify(sock, selectors.EVENT_READ, "open")
                dribble.append((now + 5.0, sock))
            else:  # readable: the server answered or closed; either way it let go
                try:
                    data = sock.recv(65536)
                except OSError:
                    data = b""
                if not data:
                    drop(sock, True)
        while dribble and dribble[0][0] <= now:  # a byte every 5 s, never the end
            _due, sock = dribble.popleft()
            if sock.fileno() < 0:
                continue  # closed meanwhile (reopened as a new socket)
            try:
                sock.send(b"a")
                dribble.append((now + 5.0, sock))
            except OSError:
                drop(sock, True)
        while retry and retry[0] <= now:
            retry.popleft()
            open_one()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    report.put((closed, usage.ru_utime + usage.ru_stime))


def _raw_get(port: int, path: str, timeout: float = 5.0) -> int:
    """One GET on a fresh connection (a raw client: cheap next to the server); the status,
    or 0 when there was no answer within ``timeout``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
            sock.sendall(
                f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode()
            )
            answer = b""
            while chunk := sock.recv(65536):
                answer += chunk
        return int(answer.split(b" ", 2)[1])
    except (OSError, IndexError, ValueError):
        return 0


def _run_delay_s(pid: int, tid: int | None = None) -> float:
    """Seconds thread ``tid`` of ``pid`` (its main thread by default) has spent runnable but
    waiting for a CPU, from /proc's schedstat (0 where the kernel does not keep it)."""
    try:
        path = f"/proc/{pid}/task/{tid or pid}/schedstat"
        return int(Path(path).read_text().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return 0.0


def _listen_drops() -> int:
    """Connections the kernel refused because a listening socket's queue was full (this
    network namespace, every socket): TcpExt ListenOverflows plus ListenDrops."""
    try:
        lines = Path("/proc/net/netstat").read_text().splitlines()
    except OSError:
        return 0
    for names, values in zip(lines[::2], lines[1::2], strict=False):
        if names.startswith("TcpExt:"):
            row = dict(zip(names.split()[1:], map(int, values.split()[1:]), strict=False))
            return row.get("ListenOverflows", 0) + row.get("ListenDrops", 0)
    return 0


#: the figures the half-open section is held to
SLOW_MAX_S = 1.0
SLOW_LOG_MAX = 1 << 20


def run_slow_clients(n: int = 5000, seconds: float = 30.0) -> bool:
    """``n`` half-open connections from another process, held for ``seconds``, while a real
    client asks for /api/health every 100 ms (a fresh connection each time, a raw client).

    Beside each request's time the server's event-loop thread's wait for a CPU (schedstat)
    over the same interval is recorded: on a machine whose cores are busy with other work, a
    slow answer whose time is mostly that wait was held up by the machine, not by the
    server. Returns whether the figures hold."""
    import multiprocessing
    import threading

    load0 = os.getloadavg()
    drops0 = _listen_drops()
    with tempfile.TemporaryDirectory() as data:
        log = Path(data) / "server.log"
        srv = Server(ROOT, Path(data) / "store", log=log)
        try:
            log0 = srv.log_bytes()
            cpu0 = srv.cpu_s()
            # (start, seconds, status, server's CPU wait meanwhile, this thread's CPU wait)
            rows: list[tuple[float, float, int, float, float]] = []
            report: Any = multiprocessing.Queue()
            flood = multiprocessing.Process(target=_flood, args=(srv.port, n, seconds, report))
            flood.start()
            started = time.monotonic()
            me = threading.get_native_id()
            time.sleep(3.0)  # the flood first
            stop = time.monotonic() + seconds - 4.0
            while time.monotonic() < stop:
                waited, waited_me = _run_delay_s(srv.proc.pid), _run_delay_s(os.getpid(), me)
                t0 = time.perf_counter()
                status = _raw_get(srv.port, "/api/health")
                took = time.perf_counter() - t0
                rows.append(
                    (
                        time.monotonic() - started - took,
                        took,
                        status,
                        _run_delay_s(srv.proc.pid) - waited,
                        _run_delay_s(os.getpid(), me) - waited_me,
                    )
                )
                time.sleep(0.1)
            closed, flood_cpu = report.get(timeout=seconds + 60)
            flood.join(30)
            server_cpu = srv.cpu_s() - cpu0
            grown = srv.log_bytes() - log0
        finally:
            srv.stop()
    load1 = os.getloadavg()
    drops = _listen_drops() - drops0
    times = sorted(r[1] for r in rows)
    settled = sorted(r[1] for r in rows if r[0] > 10.0)  # after the flood's opening burst
    failures = sum(r[2] != 200 for r in rows)

    def p99(values: list[float]) -> float:
        return values[min(len(values) - 1, int(0.99 * len(values)))] * 1000 if values else 0.0

    print(
        "| half-open | held s | real requests | failed | p99 ms | max ms | after 10 s: p99 ms "
        "| after 10 s: max ms | closed by the server | log grew | refused by a full queue |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    print(
        f"| {n} | {seconds:g} | {len(rows)} | {failures} | {p99(times):.0f} | "
        f"{times[-1] * 1000:.0f} | {p99(settled):.0f} | {(settled or [0.0])[-1] * 1000:.0f} | "
        f"{closed} | {grown / 1024:.1f} kB | {drops} |"
    )
    print(
        f"\nCPU s over the run: server {server_cpu:.1f}, flood {flood_cpu:.1f}. "
        f"Load average {load0[0]:.2f} before, {load1[0]:.2f} after ({os.cpu_count()} cores)."
    )
    print("\nThe slowest real requests, with the time spent waiting for a CPU meanwhile:\n")
    print("| at s | ms | status | server's loop thread waited ms | this client waited ms |")
    print("| --- | --- | --- | --- | --- |")
    for at, took, status, waited, waited_me in sorted(rows, key=lambda r: -r[1])[:5]:
        print(
            f"| {at:.1f} | {took * 1000:.0f} | {status} | {waited * 1000:.0f} | "
            f"{waited_me * 1000:.0f} |"
        )
    slow = max(times) if times else float("inf")
    ok = failures == 0 and slow <= SLOW_MAX_S and grown < SLOW_LOG_MAX
    print(
        f"\nReal requests answered within {SLOW_MAX_S:g} s throughout (max {slow * 1000:.0f} "
        f"ms, {failures} failed) and the log under 1 MB ({grown / 1024:.1f} kB): "
        f"{'PASS' if ok else 'FAIL'}"
    )
    return ok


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


#: how far this tree's median rate may fall below the baseline's
THROUGHPUT_MARGIN = 0.10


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
    ap.add_argument(
        "--only",
        choices=["attacks", "backdoor", "json", "heavy", "slow", "throughput"],
        action="append",
        help="run only these sections (repeatable)",
    )
    ap.add_argument("--slow-seconds", type=float, default=30.0)
    ap.add_argument("--slow-runs", type=int, default=1, help="repeat the half-open section")
    args = ap.parse_args()
    only = set(args.only or ["attacks", "backdoor", "json", "heavy", "slow", "throughput"])
    verdicts: list[tuple[str, bool]] = []
    if "attacks" in only:
        print("## Refusing hostile inputs (fresh server each; RPDMP_MAX_UPLOAD_MB as noted)\n")
        verdicts.append(("hostile uploads: peak memory", run_attacks()))
    if "backdoor" in only:
        print("\n## The viewer's internal port: websocket handshakes not from the studio\n")
        verdicts.append(("back door: handshakes accepted", run_backdoor()))
    if "json" in only:
        print("\n## Large JSON bodies (fresh server each)\n")
        verdicts.append(("JSON bodies: peak memory", run_json_bodies()))
    if "heavy" in only:
        print("\n## Concurrent maximal fits (RPDMP_HEAVY_WORKERS default: the cores)\n")
        verdicts.append(("20 maximal fits: RSS, /api/health p99", run_heavy()))
    if "slow" in only:
        print("\n## Half-open connections while a real client polls /api/health\n")
        for run in range(args.slow_runs):
            if args.slow_runs > 1:
                print(f"\n### Run {run + 1} of {args.slow_runs}\n")
            held = run_slow_clients(seconds=args.slow_seconds)
            verdicts.append((f"5,000 half-open: answers within 1 s, log (run {run + 1})", held))
    if "throughput" in only:
        held = run_throughput(args.baseline, args.seconds, args.rounds)
        if held is not None:
            verdicts.append(("50-client throughput against the baseline", held))
    if len(verdicts) > 1:
        print("\n## Figures\n")
        print("| figure | verdict |")
        print("| --- | --- |")
        for name, held in verdicts:
            print(f"| {name} | {_verdict(held)} |")


def run_throughput(baseline: Path | None, seconds: float, rounds: int) -> bool | None:
    """Both trees in alternation; returns whether this tree's median rate is within
    :data:`THROUGHPUT_MARGIN` of the baseline's (None without a baseline)."""
    print("\n## Throughput, 50 concurrent clients (GET /api/demos and /api/health, 10 demos)\n")
    print("| code | round | requests/s | server CPU ms/request | errors |")
    print("| --- | --- | --- | --- | --- |")
    trees = [("this tree", ROOT)] + ([("baseline", baseline)] if baseline else [])
    rates: dict[str, list[float]] = {label: [] for label, _ in trees}
    cpus: dict[str, list[float]] = {label: [] for label, _ in trees}
    for rnd in range(rounds):  # alternate, so load from elsewhere hits both alike
        for label, tree in trees:
            rate, errors, cpu = throughput(tree, seconds)
            rates[label].append(rate)
            cpus[label].append(cpu)
            print(f"| {label} | {rnd + 1} | {rate:.0f} | {cpu:.2f} | {errors} |")
    for label in rates:
        rate, cpu = statistics.median(rates[label]), statistics.median(cpus[label])
        print(f"| {label} | median | {rate:.0f} | {cpu:.2f} | |")
    if baseline is None:
        return None
    now, then = statistics.median(rates["this tree"]), statistics.median(rates["baseline"])
    held = now >= (1 - THROUGHPUT_MARGIN) * then
    print(
        f"\nThroughput within {THROUGHPUT_MARGIN:.0%} of the baseline's (or above): "
        f"{now:.0f} vs {then:.0f} requests/s ({now / then - 1:+.0%}), "
        f"server CPU per request {statistics.median(cpus['this tree']):.2f} vs "
        f"{statistics.median(cpus['baseline']):.2f} ms; load average "
        f"{os.getloadavg()[0]:.2f}: {_verdict(held)}"
    )
    return held


if __name__ == "__main__":
    main()
