"""The studio under attack: Host and Origin rules, the session cookie, bounded decoding,
bad numbers in files, truncation and metadata names. Each refusal leaves the store unchanged."""

from __future__ import annotations

import io
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.main import create_app
from app.mcap import DecodeLimitError, ReadLimits, read_demo
from app.settings import Settings
from tests import attack_files as attack
from tests.conftest import mcap_bytes, periodic_demo

TOKEN = "s3cret-token"


def store_files(settings: Settings) -> list[str]:
    root = Path(settings.data_dir)
    return sorted(
        str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and ".tmp" not in p.parts
    )


def upload(client: TestClient, data: bytes, **headers: str) -> object:
    return client.post("/api/demos", files={"file": ("d.mcap", data)}, headers=headers)


@pytest.fixture
def token_client(tmp_path: Path) -> Iterator[TestClient]:
    s = Settings(data_dir=tmp_path / "r", simulation=False, token=TOKEN)
    with TestClient(create_app(s)) as c:
        yield c


# ------------------------------------------------------------------------------ Host


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "10.0.0.7"])
def test_a_rebound_host_name_is_refused(client: TestClient, settings: Settings, host: str) -> None:
    before = store_files(settings)
    r = client.get("/api/demos", headers={"Host": host})
    assert r.status_code == 400
    assert r.json()["detail"].startswith(f"unknown host {host!r}: this studio answers to")
    r = upload(client, mcap_bytes(periodic_demo()), Host=host)
    assert r.status_code == 400  # type: ignore[attr-defined]
    assert store_files(settings) == before


@pytest.mark.parametrize("host", ["localhost:8000", "127.0.0.1", "127.0.0.1:9", "[::1]:8000"])
def test_loopback_names_with_any_port_are_answered(client: TestClient, host: str) -> None:
    assert client.get("/api/demos", headers={"Host": host}).status_code == 200


def test_configured_host_names_are_answered(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, simulation=False, allowed_hosts=("studio.lab",))
    with TestClient(create_app(s)) as c:
        assert c.get("/api/health", headers={"Host": "studio.lab:8000"}).status_code == 200
        assert c.get("/api/health", headers={"Host": "other.lab"}).status_code == 400


def test_allowed_hosts_from_the_environment() -> None:
    s = Settings.from_env({"RPDMP_ALLOWED_HOSTS": "Studio.Lab, robot-pc"})
    assert s.allowed_hosts == ("studio.lab", "robot-pc")


def test_a_wildcard_bind_with_a_token_answers_any_host_name(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, simulation=False, host="0.0.0.0", token=TOKEN)
    with TestClient(create_app(s)) as c:
        r = c.get("/api/health", headers={"Host": "robot-pc.lan:8000"})
        assert r.status_code == 200


# ------------------------------------------------------------------------------ Origin


def test_a_cross_site_upload_is_refused_and_nothing_stored(
    client: TestClient, settings: Settings
) -> None:
    before = store_files(settings)
    r = upload(client, mcap_bytes(periodic_demo()), Origin="http://evil.example")
    assert r.status_code == 403  # type: ignore[attr-defined]
    assert r.json() == {  # type: ignore[attr-defined]
        "detail": "cross-origin request refused: Origin 'http://evil.example' is not this "
        "studio (add trusted origins with RPDMP_ALLOWED_ORIGINS)"
    }
    assert store_files(settings) == before
    assert client.get("/api/demos").json() == []


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("POST", "/api/viewer/clear"),
        ("PUT", "/api/collaboration/table"),
        ("DELETE", "/api/demos/x"),
        ("POST", "/api/models"),
        ("POST", "/api/session"),
    ],
)
def test_every_state_changing_route_refuses_a_foreign_origin(
    client: TestClient, method: str, path: str
) -> None:
    r = client.request(method, path, json={}, headers={"Origin": "https://evil.example"})
    assert r.status_code == 403
    assert "cross-origin request refused" in r.json()["detail"]


def test_same_origin_configured_origins_and_scripts_pass(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, simulation=False, allowed_origins=("https://ui.lab",))
    data = mcap_bytes(periodic_demo())
    # distinct files: a re-upload of identical bytes answers with the stored demo
    more = iter(mcap_bytes(periodic_demo(name=f"d{i}")) for i in range(3))
    with TestClient(create_app(s)) as c:
        assert upload(c, data, Origin="http://testserver").status_code == 201  # type: ignore[attr-defined]
        r = upload(c, next(more), Origin="http://localhost:8000", Host="localhost:8000")
        assert r.status_code == 201  # type: ignore[attr-defined]
        assert upload(c, next(more), Origin="https://ui.lab").status_code == 201  # type: ignore[attr-defined]
        assert upload(c, next(more)).status_code == 201  # type: ignore[attr-defined]
        # same host, other port: another origin
        r = upload(c, data, Origin="http://localhost:9999", Host="localhost:8000")
        assert r.status_code == 403  # type: ignore[attr-defined]
        assert upload(c, data, Origin="null").status_code == 403  # type: ignore[attr-defined]
        assert len(c.get("/api/demos").json()) == 4


def test_a_cross_site_fetch_without_origin_is_refused(client: TestClient) -> None:
    r = client.post("/api/viewer/clear", headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403


def test_reads_from_a_foreign_origin_are_not_state_changing(client: TestClient) -> None:
    # a GET cannot change anything; the browser's same-origin policy hides the answer
    r = client.get("/api/demos", headers={"Origin": "http://evil.example"})
    assert r.status_code == 200
    assert "access-control-allow-origin" not in r.headers


# ------------------------------------------------------------------------------ session


def test_session_cookie_signs_a_browser_in_and_out(token_client: TestClient) -> None:
    c = token_client
    assert c.get("/api/demos").status_code == 401
    r = c.post("/api/session", json={"token": "wrong"})
    assert (r.status_code, r.json()) == (401, {"detail": "invalid access token"})
    assert "set-cookie" not in r.headers
    r = c.post("/api/session", json={"token": TOKEN})
    assert r.status_code == 200
    assert r.json() == {"auth_required": True, "signed_in": True}
    cookie = r.headers["set-cookie"]
    assert cookie.startswith("rpdmp_session=")
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/" in cookie
    assert TOKEN not in cookie  # the cookie holds a keyed hash, not the token
    assert c.get("/api/demos").status_code == 200  # the client keeps the cookie
    r = c.delete("/api/session")
    assert r.status_code == 204
    c.cookies.clear()
    assert c.get("/api/demos").status_code == 401


def test_a_forged_session_cookie_is_refused(token_client: TestClient) -> None:
    token_client.cookies.set("rpdmp_session", "0" * 64)
    r = token_client.get("/api/demos")
    assert (r.status_code, r.json()) == (401, {"detail": "session expired"})


def test_session_without_a_configured_token(client: TestClient) -> None:
    r = client.post("/api/session", json={"token": "anything"})
    assert r.json() == {"auth_required": False, "signed_in": True}
    assert "set-cookie" not in r.headers


def test_the_session_cookie_rotates_per_start_and_expires(tmp_path: Path) -> None:
    from app.api.security import SESSION_MAX_AGE_S, session_ok, session_value

    s = Settings(data_dir=tmp_path / "r", simulation=False, token=TOKEN)
    cookies = []
    for _start in range(2):
        with TestClient(create_app(s)) as c:
            r = c.post("/api/session", json={"token": TOKEN})
            assert f"Max-Age={SESSION_MAX_AGE_S}" in r.headers["set-cookie"]
            assert "Secure" not in r.headers["set-cookie"]  # plain HTTP, no TLS proxy
            cookies.append(c.cookies["rpdmp_session"])
            assert c.get("/api/demos").status_code == 200
    assert cookies[0] != cookies[1]
    with TestClient(create_app(s)) as c:  # a third start: neither earlier cookie counts
        c.cookies.set("rpdmp_session", cookies[0])
        assert c.get("/api/demos").status_code == 401
    secret = b"k" * 32
    old = session_value(TOKEN, secret, issued=1_000_000)
    assert not session_ok(TOKEN, secret, old, now=1_000_000 + SESSION_MAX_AGE_S + 1)
    assert session_ok(TOKEN, secret, old, now=1_000_000 + SESSION_MAX_AGE_S - 1)


@pytest.mark.parametrize(
    ("headers", "secure"),
    [({"X-Forwarded-Proto": "https"}, True), ({"X-Forwarded-Proto": "http"}, False), ({}, False)],
)
def test_the_session_cookie_is_secure_behind_tls(
    tmp_path: Path, headers: dict[str, str], secure: bool
) -> None:
    s = Settings(data_dir=tmp_path / "r", simulation=False, token=TOKEN)
    # the TLS proxy runs on this machine: the request comes from a loopback peer
    with TestClient(create_app(s), client=("127.0.0.1", 50000)) as c:
        r = c.post("/api/session", json={"token": TOKEN}, headers=headers)
        assert ("Secure" in r.headers["set-cookie"]) is secure
    with TestClient(create_app(s), base_url="https://testserver") as c:
        assert "Secure" in c.post("/api/session", json={"token": TOKEN}).headers["set-cookie"]


def test_a_forwarded_proto_from_a_remote_peer_is_not_trusted(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path / "r", simulation=False, token=TOKEN)
    with TestClient(create_app(s), client=("10.0.0.9", 50000)) as c:
        r = c.post("/api/session", json={"token": TOKEN}, headers={"X-Forwarded-Proto": "https"})
        assert "Secure" not in r.headers["set-cookie"]


@pytest.mark.parametrize(
    "origin", ["http://127.0.0.1:abc", "http://127.0.0.1:99999", "http://[::1"]
)
def test_a_malformed_origin_port_is_403_not_500(client: TestClient, origin: str) -> None:
    r = client.put("/api/collaboration/table", json={}, headers={"Origin": origin})
    assert r.status_code == 403
    assert r.json()["detail"].startswith("cross-origin request refused")
    from starlette.testclient import WebSocketDenialResponse

    with pytest.raises(WebSocketDenialResponse) as err:
        with client.websocket_connect("/viewer", headers={"Origin": origin}):
            pass
    assert err.value.status_code == 403


def test_names_with_control_characters_are_cleaned_at_the_api(client: TestClient) -> None:
    demo_id = upload(client, mcap_bytes(periodic_demo())).json()["id"]  # type: ignore[attr-defined]
    r = client.post("/api/models", json={"demo_id": demo_id, "name": "\x1b[2Jdrill\x07\nskill\r"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "[2Jdrillskill"
    assert [m["name"] for m in client.get("/api/models").json()] == ["[2Jdrillskill"]
    r = client.post("/api/models", json={"demo_id": demo_id, "name": "x" * 8_000_000})
    assert r.status_code == 413  # refused before parsing: far above the JSON body limit
    r = client.post("/api/models", json={"demo_id": demo_id, "name": "x" * 201})
    assert r.status_code == 422 and "name" in r.text.lower()


def test_a_teaching_name_is_cleaned_at_the_api() -> None:
    from pydantic import ValidationError

    from app.api.sim import TeachStopRequest

    assert TeachStopRequest(name="\x1b[31mwipe\x07\n").name == "[31mwipe"
    assert TeachStopRequest(name="\x07\n\t").name is None
    with pytest.raises(ValidationError, match="name"):
        TeachStopRequest(name="x" * 201)


# ------------------------------------------------------------------------------ decoding


def _peak_mb(fn: object) -> tuple[float, BaseException | None]:
    tracemalloc.start()
    err: BaseException | None = None
    try:
        fn()  # type: ignore[operator]
    except Exception as exc:
        err = exc
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return peak, err


def test_a_zstd_chunk_bomb_is_refused_from_its_header(
    client: TestClient, settings: Settings
) -> None:
    bomb = attack.zstd_bomb(512 << 20)  # 512 MiB of zeros in a few kB
    assert len(bomb) < 100_000
    before = store_files(settings)
    peak, err = _peak_mb(lambda: read_demo(bomb))
    assert isinstance(err, DecodeLimitError)
    assert peak < 20  # nothing inflated
    r = upload(client, bomb)
    assert r.status_code == 413  # type: ignore[attr-defined]
    detail = r.json()["detail"]  # type: ignore[attr-defined]
    assert detail.startswith("a chunk declares 536870912 uncompressed bytes; this file may ")
    assert "RPDMP_MAX_UPLOAD_MB" in detail
    assert store_files(settings) == before


def test_a_chunk_that_lies_about_its_size_is_not_inflated_past_it(client: TestClient) -> None:
    bomb = attack.zstd_bomb(256 << 20, declared=4096)
    peak, err = _peak_mb(lambda: read_demo(bomb))
    assert peak < 20
    assert "a zstd chunk inflates to 4097 bytes, its header says 4096" in str(err)
    assert upload(client, bomb).status_code == 422  # type: ignore[attr-defined]


def test_an_lz4_bomb_is_refused(client: TestClient) -> None:
    bomb = attack.lz4_bomb(400 << 20)
    assert len(bomb) < 2_000_000
    peak, err = _peak_mb(lambda: read_demo(bomb))
    assert isinstance(err, DecodeLimitError) and peak < 20
    assert upload(client, bomb).status_code == 413  # type: ignore[attr-defined]
    lying = attack.lz4_bomb(64 << 20, declared=1000)
    peak, err = _peak_mb(lambda: read_demo(lying))
    assert peak < 20 and "inflates to 1001 bytes, its header says 1000" in str(err)


def test_twenty_million_tiny_messages_are_refused(client: TestClient) -> None:
    bomb = attack.many_messages_bomb(20_000_000)
    assert len(bomb) < 100_000
    peak, err = _peak_mb(lambda: read_demo(bomb))
    assert isinstance(err, DecodeLimitError) and peak < 20
    assert upload(client, bomb).status_code == 413  # type: ignore[attr-defined]


def test_the_message_count_is_bounded_inside_a_chunk() -> None:
    data = mcap_bytes(periodic_demo())  # ~1000 records
    limits = ReadLimits(max_decoded_bytes=1 << 30, max_chunk_bytes=1 << 30, max_messages=100)
    with pytest.raises(DecodeLimitError, match="too many messages: more than 100 records"):
        read_demo(data, limits=limits)
    assert read_demo(data).n_samples == 800  # the default limits fit a real recording


def test_limits_scale_with_the_file_and_the_upload_limit() -> None:
    small = ReadLimits.for_file(1000, upload_limit=1 << 20)
    big = ReadLimits.for_file(100 << 20, upload_limit=256 << 20)
    capped = ReadLimits.for_file(100 << 20, upload_limit=1 << 20)
    assert small.max_decoded_bytes == 16 << 20  # the floor
    assert big.max_decoded_bytes == 32 * (100 << 20)
    assert capped.max_decoded_bytes == 32 << 20  # never more than 32x the upload limit


def test_an_upload_limit_of_one_mb_bounds_a_bomb(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, simulation=False, max_upload_mb=1)
    with TestClient(create_app(s)) as c:
        r = upload(c, attack.zstd_bomb(2 << 30))
        assert r.status_code == 413  # type: ignore[attr-defined]


def _poses(n: int = 40, **override: int) -> list[bytes]:
    return [attack.pose_json(1 + i // 100, (i % 100) * 10_000_000, x=0.01 * i) for i in range(n)]


def test_deeply_nested_pose_json_is_422(client: TestClient, settings: Settings) -> None:
    msgs = _poses()
    msgs[3] = b'{"timestamp": {"sec": 1, "nsec": 0}, "pose": ' + b"[" * 1000 + b"]" * 1000 + b"}"
    r = upload(client, attack.pose_messages(msgs))
    assert r.status_code == 422  # type: ignore[attr-defined]
    assert r.json()["detail"] == (  # type: ignore[attr-defined]
        "topic /ee_pose: a foxglove.PoseInFrame message nests 1001 levels deep (at most 32)"
    )
    assert client.get("/api/demos").json() == []


@pytest.mark.parametrize("sec", [10**12, 2**63, 2**64 - 1])
def test_a_stamp_beyond_int64_nanoseconds_is_422(client: TestClient, sec: int) -> None:
    msgs = _poses()
    msgs[5] = attack.pose_json(sec, 0)
    r = upload(client, attack.pose_messages(msgs))
    assert r.status_code == 422  # type: ignore[attr-defined]
    assert "lies beyond the year 2262 (64-bit nanoseconds)" in r.json()["detail"]  # type: ignore[attr-defined]


def test_a_log_time_near_two_to_the_64_is_422(client: TestClient) -> None:
    msgs = [attack.pose_json(0, 0, x=0.01 * i) for i in range(40)]  # no stamps: log times used
    times = [1_000_000 * (i + 1) for i in range(40)]
    times[7] = 2**64 - 5
    r = upload(client, attack.pose_messages(msgs, times))
    assert r.status_code == 422  # type: ignore[attr-defined]
    assert r.json()["detail"] == (  # type: ignore[attr-defined]
        "log times of /ee_pose lie beyond the year 2262 (64-bit nanoseconds)"
    )


def test_positions_near_1e300_are_refused_at_upload(client: TestClient) -> None:
    msgs = _poses()
    msgs[9] = attack.pose_json(1, 90_000_000, x=1e300)
    r = upload(client, attack.pose_messages(msgs))
    assert r.status_code == 422  # type: ignore[attr-defined]
    assert r.json()["detail"] == (  # type: ignore[attr-defined]
        "position out of range at sample 9 of /ee_pose (|value| above 1e+06)"
    )


@pytest.mark.parametrize("cut", [1, 4, 8])
def test_a_file_missing_its_closing_magic_is_refused(
    client: TestClient, settings: Settings, cut: int
) -> None:
    data = mcap_bytes(periodic_demo())[:-cut]
    before = store_files(settings)
    r = upload(client, data)
    assert r.status_code == 422  # type: ignore[attr-defined]
    detail = r.json()["detail"]  # type: ignore[attr-defined]
    assert f"the closing magic is cut: {8 - cut} of 8 bytes after the footer" in detail
    assert f"the first {len(data) - 8 + cut} of {len(data)} bytes were readable" in detail
    assert store_files(settings) == before


def test_metadata_names_are_cleaned_like_form_names(client: TestClient) -> None:
    demo = periodic_demo(name="\x1b[31mred\nname\t" + "x" * 5000)
    demo.scene = "scene\x07"
    r = upload(client, mcap_bytes(demo))
    body = r.json()  # type: ignore[attr-defined]
    assert body["name"] == "[31mrednamex" + "x" * 188
    assert len(body["name"]) == 200
    assert body["scene"] == "scene"


# ------------------------------------------------------------------------------ errors


def test_an_unexpected_error_closes_the_connection_cleanly(settings: Settings) -> None:
    app: FastAPI = create_app(settings)

    def boom() -> None:
        raise RuntimeError("bug")

    app.add_api_route("/api/boom", boom)
    app.router.routes.insert(0, app.router.routes.pop())  # before the static mount at /

    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/api/boom")
    assert r.status_code == 500
    assert r.json() == {"detail": "internal error: RuntimeError"}
    assert r.headers["connection"] == "close"


def test_input_errors_keep_the_connection_open(client: TestClient) -> None:
    r = client.post("/api/models", json={"demo_id": "nope"})
    assert r.status_code in (404, 422)
    assert r.headers.get("connection") != "close"


def test_an_oversized_upload_is_refused_with_a_message(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, simulation=False, max_upload_mb=0.01)
    with TestClient(create_app(s)) as c:
        r = upload(c, b"\x89MCAP0\r\n" + bytes(200_000))
        assert r.status_code == 413  # type: ignore[attr-defined]
        assert "upload too large" in r.json()["detail"]  # type: ignore[attr-defined]
    assert not any(p.suffix == ".mcap" for p in tmp_path.rglob("*"))


def test_read_demo_accepts_a_stream_with_limits() -> None:
    data = mcap_bytes(periodic_demo())
    demo = read_demo(io.BytesIO(data), limits=ReadLimits.for_file(len(data), 1 << 20))
    assert demo.n_samples == 800


def test_the_openapi_document_declares_the_error_schema_and_statuses(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert doc["components"]["schemas"]["Error"]["properties"]["detail"] == {
        "type": "string",
        "title": "Detail",
    }
    assert "HTTPValidationError" not in str(doc)
    upload_op = doc["paths"]["/api/demos"]["post"]["responses"]
    assert {"400", "401", "403", "413", "415", "422", "507"} <= set(upload_op)
    assert upload_op["422"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Error"
    }
    put_table = doc["paths"]["/api/collaboration/table"]["put"]["responses"]
    assert {"412", "422"} <= set(put_table)
    for path, item in doc["paths"].items():
        for method, op in item.items():
            for code, response in op["responses"].items():
                if int(code) >= 400:
                    schema = response["content"]["application/json"]["schema"]
                    assert schema == {"$ref": "#/components/schemas/Error"}, (path, method, code)


def test_docs_are_served_from_local_assets(client: TestClient) -> None:
    html = client.get("/docs").text
    assert "/docs-assets/swagger-ui-bundle.js" in html
    assert "cdn.jsdelivr" not in html and "unpkg" not in html
    js = client.get("/docs-assets/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 100_000


def test_the_decoding_limits_admit_a_long_recording_with_every_channel() -> None:
    """A minute at 500 Hz with stiffness and joint states, as the simulator records."""
    import numpy as np

    demo = periodic_demo(n_cycles=60, rate=500.0)
    n = len(demo.t)
    demo.joint_t = demo.t.copy()
    demo.joint_names = [f"j{i}" for i in range(9)]
    demo.joint_positions = np.zeros((n, 9))
    demo.joint_velocities = np.zeros((n, 9))
    demo.joint_efforts = np.zeros((n, 9))
    data = mcap_bytes(demo)
    back = read_demo(data, limits=ReadLimits.for_file(len(data), upload_limit=len(data)))
    assert back.n_samples == n
    assert back.joint_positions is not None and back.joint_positions.shape == (n, 9)


def test_allowed_origins_from_the_environment() -> None:
    s = Settings.from_env({"RPDMP_ALLOWED_ORIGINS": "https://UI.lab/, http://x:8000"})
    assert s.allowed_origins == ("https://ui.lab", "http://x:8000")
