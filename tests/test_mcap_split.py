"""Chunks split with numpy at their message index offsets read exactly as record by record,
and a message index that does not match its chunk is ignored."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer

from app.recordings import read_demo, reader, write_demo
from app.recordings.reader import read_raw_from
from tests.conftest import periodic_demo


def studio_file() -> bytes:
    buf = io.BytesIO()
    write_demo(periodic_demo(15.0, rate=500.0), buf)
    return buf.getvalue()


def mixed_file() -> bytes:
    """Two wanted channels and one unknown, interleaved, chunks of a few kB, a schema and
    channel registered mid-file (so a later chunk opens with them)."""
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=4096, compression=CompressionType.NONE)
    w.start()
    sid = w.register_schema("foxglove.PoseInFrame", "jsonschema", b"{}")
    a = w.register_channel("/a", "json", sid)
    other = w.register_schema("x.Other", "jsonschema", b"{}")
    b = w.register_channel("/other", "json", other)
    c = None
    for i in range(600):
        ns = 10**9 + i * 10**7
        x = float(np.sin(i / 7.0))
        msg = (
            f'{{"timestamp":{{"sec":{ns // 10**9},"nsec":{ns % 10**9}}},"frame_id":"w",'
            f'"pose":{{"position":{{"x":{x!r},"y":0.0,"z":0.0}},"orientation":'
            '{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}}'
        ).encode()
        w.add_message(a, ns, msg, ns)
        w.add_message(b, ns + 1, b"{}", ns + 1)
        if i == 300:
            c = w.register_channel("/c", "json", sid)
        if c is not None:
            w.add_message(c, ns + 2, msg, ns + 2)
    w.finish()
    return buf.getvalue()


def kept(raw: Any) -> dict[str, tuple[list[int], list[bytes], int, int, int]]:
    return {
        tp.topic: (list(tp.log_ns), list(tp.data), tp.count, tp.first_ns, tp.last_ns)
        for tp in raw.topics.values()
    }


def slow(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reader._Collector, "_split_indexed", lambda self, buf, index: False)


@pytest.mark.parametrize("make", [studio_file, mixed_file])
def test_indexed_split_equals_the_record_by_record_split(
    make: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = make()
    calls: list[bool] = []
    real = reader._Collector._split_indexed

    def spy(self: Any, buf: bytes, index: Any) -> bool:
        calls.append(real(self, buf, index))
        return calls[-1]

    monkeypatch.setattr(reader._Collector, "_split_indexed", spy)
    fast = read_raw_from(data, wanted=lambda tp: True)
    # the studio's chunks all take the numpy path; in the mixed file the chunk where /c is
    # registered between messages is split record by record
    assert all(calls) if make is studio_file else (calls.count(False) == 1 and any(calls))
    fast_demo = read_demo(data) if make is studio_file else None
    slow(monkeypatch)
    ref = read_raw_from(data, wanted=lambda tp: True)
    assert kept(fast) == kept(ref)
    assert fast.n_messages == ref.n_messages
    if fast_demo is not None:
        ref_demo = read_demo(data)
        for name in ("t", "position", "orientation", "stiffness"):
            assert np.array_equal(getattr(fast_demo, name), getattr(ref_demo, name))


@pytest.mark.parametrize(
    "lie",
    [
        lambda o: o + 1,  # every offset shifted
        lambda o: o[1:],  # a message left out
        lambda o: np.r_[o, o[:1]],  # a message twice
        lambda o: np.r_[o, np.uint64(2**63)],  # beyond the chunk
        lambda o: np.r_[o, np.uint64(2**64 - 1)],  # beyond int64
        lambda o: o[:0],  # empty
    ],
)
def test_a_message_index_that_does_not_fit_its_chunk_is_ignored(
    lie: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = mixed_file()
    ref = kept(read_raw_from(data, wanted=lambda tp: True))
    real = reader._index_offsets

    def lying(body: bytes, index: Any) -> Any:
        out = real(body, index)
        if out:
            out[-1] = lie(out[-1].astype(np.uint64)).astype(np.uint64)
        return out

    monkeypatch.setattr(reader, "_index_offsets", lying)
    assert kept(read_raw_from(data, wanted=lambda tp: True)) == ref


def test_malformed_message_index_records_are_ignored() -> None:
    assert reader._index_offsets(b"\x01\x00", []) is None
    assert reader._index_offsets(b"\x01\x00" + (20).to_bytes(4, "little") + bytes(16), []) is None
    assert reader._index_offsets(b"\x01\x00" + (15).to_bytes(4, "little") + bytes(15), []) is None
    one = b"\x01\x00" + (16).to_bytes(4, "little") + bytes(8) + b"\x07" + bytes(7)
    got = reader._index_offsets(one, [])
    assert got is not None and got[0].tolist() == [7]
