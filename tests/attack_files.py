"""Hostile MCAP files for the security tests and the attack bench (built without the studio)."""

from __future__ import annotations

import io
import json
import zlib

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema

MAGIC = b"\x89MCAP0\r\n"


def _file(records: list[object]) -> bytes:
    b = RecordBuilder()
    for r in [Header(profile="", library="attack"), *records, DataEnd(0), Footer(0, 0, 0)]:
        r.write(b)  # type: ignore[attr-defined]
    return MAGIC + b.end() + MAGIC


def _channel_records() -> list[object]:
    return [
        Schema(id=1, name="foxglove.PoseInFrame", encoding="jsonschema", data=b"{}"),
        Channel(id=1, schema_id=1, topic="/ee_pose", message_encoding="json", metadata={}),
    ]


def zeros_zstd(n_bytes: int) -> bytes:
    """``n_bytes`` of zeros, zstd-compressed in a stream (no buffer of that size is built)."""
    cctx = zstandard.ZstdCompressor(level=1)
    out = io.BytesIO()
    with cctx.stream_writer(out, closefd=False, size=n_bytes) as w:
        block = bytes(1 << 20)
        left = n_bytes
        while left:
            w.write(block[: min(left, len(block))])
            left -= min(left, len(block))
    return out.getvalue()


def zstd_bomb(n_bytes: int = 2 << 30, declared: int | None = None) -> bytes:
    """One zstd chunk inflating to ``n_bytes`` of zeros; ``declared`` is the header's size."""
    data = zeros_zstd(n_bytes)
    size = n_bytes if declared is None else declared
    chunk = Chunk("zstd", data, 0, 0, 0, size)
    return _file([*_channel_records(), chunk])


def lz4_bomb(n_bytes: int = 400 << 20, declared: int | None = None) -> bytes:
    """One lz4 chunk inflating to ``n_bytes`` of zeros."""
    data = lz4.frame.compress(bytes(n_bytes))
    size = n_bytes if declared is None else declared
    return _file([*_channel_records(), Chunk("lz4", data, 0, 0, 0, size)])


def many_messages_bomb(n_messages: int = 20_000_000) -> bytes:
    """One zstd chunk of ``n_messages`` empty messages (a tiny file, a huge count)."""
    b = RecordBuilder()
    Message(channel_id=1, sequence=0, log_time=1, publish_time=1, data=b"").write(b)
    one = b.end()
    cctx = zstandard.ZstdCompressor(level=3)
    out = io.BytesIO()
    with cctx.stream_writer(out, closefd=False, size=len(one) * n_messages) as w:
        block = one * 100_000
        left = n_messages
        while left:
            k = min(left, 100_000)
            w.write(block[: k * len(one)])
            left -= k
    size = len(one) * n_messages
    return _file([*_channel_records(), Chunk("zstd", out.getvalue(), 0, 0, 0, size)])


def pose_messages(messages: list[bytes], log_times: list[int] | None = None) -> bytes:
    """An unchunked file of raw ``/ee_pose`` JSON messages (any bytes, any log time)."""
    times = log_times or [1_000_000_000 + i * 10_000_000 for i in range(len(messages))]
    msgs = [
        Message(channel_id=1, sequence=i, log_time=t, publish_time=t, data=d)
        for i, (t, d) in enumerate(zip(times, messages, strict=True))
    ]
    return _file([*_channel_records(), *msgs])


def pose_json(sec: int, nsec: int, x: float = 0.0) -> bytes:
    return json.dumps(
        {
            "timestamp": {"sec": sec, "nsec": nsec},
            "frame_id": "world",
            "pose": {
                "position": {"x": x, "y": 0.0, "z": 0.4},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
    ).encode()


def uncompressed_chunk_file(payload: bytes) -> bytes:
    """A file whose one uncompressed chunk holds ``payload`` (CRC correct)."""
    chunk = Chunk("", payload, 0, 0, zlib.crc32(payload), len(payload))
    return _file([*_channel_records(), chunk])
