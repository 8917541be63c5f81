"""A bounded MCAP record reader: every record in file order, with limits on decoded work.

The reader walks the file once, so it sees timestamps that go backwards, validates chunk CRCs,
and does not need the summary section, so it names how far a truncated file reads. Index
records (message and chunk indexes, statistics) are skipped unparsed: everything they say is in
the data section, and parsing them costs more than the data itself.

Limits (:class:`ReadLimits`) bound the work a small file can cause: a chunk's uncompressed size
is checked against the budget from its header, before anything is inflated, and inflation
itself stops at that size (a header that lies about it is refused, not trusted); the messages
and the decoded bytes are counted across the file.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, BinaryIO, NoReturn

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from numpy.typing import NDArray

from app.recordings.errors import (
    CorruptMcapError,
    DecodeLimitError,
    NotMcapError,
    UnusableDemoError,
)
from app.recordings.layout import FLAVOURS, MCAP_MAGIC, WANTED_SCHEMAS

Source = str | Path | bytes | bytearray | memoryview | BinaryIO

_RECORD_HEAD = struct.Struct("<BQ")
_RECORD_AND_MESSAGE = struct.Struct("<BQHIQ")
#: the same heads as a numpy record (unaligned, packed)
_HEADS = np.dtype(
    {
        "names": ["op", "size", "channel", "sequence", "log_time"],
        "formats": ["u1", "<u8", "<u2", "<u4", "<u8"],
        "offsets": [0, 1, 9, 11, 15],
        "itemsize": 23,
    }
)

#: decoded bytes allowed per byte of file (studio files inflate about 5x)
DECODE_RATIO = 32
#: decoded bytes always allowed, however small the file
MIN_DECODED_BYTES = 16 * 1024 * 1024
#: messages allowed per MiB of the decoded-bytes budget (a pose message is ~200 bytes)
MESSAGES_PER_MIB = 8192
#: memory a read may hold at once (inflated chunk, decoded columns) per byte of file ...
MEMORY_RATIO = 3
#: ... plus this fixed allowance: the process stays under 4x the file + 200 MB above idle
MEMORY_ALLOWANCE = 128 * 1024 * 1024


@dataclass(frozen=True)
class ReadLimits:
    """What reading one file may cost: decoded bytes (all chunks together), one chunk's
    uncompressed size and the number of messages."""

    max_decoded_bytes: int
    max_chunk_bytes: int
    max_messages: int
    #: bytes held at once (an inflated chunk plus the columns decoded so far); 0: no bound
    max_memory_bytes: int = 0

    @classmethod
    def for_file(cls, file_size: int | None, upload_limit: int | None = None) -> ReadLimits:
        """Limits scaled to the file's size and capped by the upload limit (bytes)."""
        size = file_size if file_size is not None else (upload_limit or MIN_DECODED_BYTES)
        budget = max(MIN_DECODED_BYTES, DECODE_RATIO * size)
        if upload_limit is not None:
            budget = min(budget, max(MIN_DECODED_BYTES, DECODE_RATIO * upload_limit))
        memory = MEMORY_RATIO * size + MEMORY_ALLOWANCE
        return cls(
            max_decoded_bytes=budget,
            max_chunk_bytes=min(budget, memory),
            max_messages=max(1, budget // (1024 * 1024)) * MESSAGES_PER_MIB,
            max_memory_bytes=memory,
        )


class MemoryBudget:
    """Bytes held at once by one read, checked as they are taken (not measured afterwards)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.used = 0
        self.peak = 0

    def take(self, n: int, what: str) -> None:
        if self.limit and self.used + n > self.limit:
            raise DecodeLimitError(
                f"{what} would hold {self.used + n} bytes at once; reading this file may hold "
                f"{self.limit} (3x its size + 128 MiB)"
            )
        self.used += n
        self.peak = max(self.peak, self.used)

    def give(self, n: int) -> None:
        self.used = max(0, self.used - n)


#: receives the messages of one channel, a chunk at a time: (topic, log times, payloads)
Sink = Callable[["Topic", list[int], list[bytes]], None]


@dataclass
class Topic:
    """One channel with the raw messages kept for it (only for channels the studio reads)."""

    channel: Channel
    schema: Schema | None
    flavour: str | None
    log_ns: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)
    #: every message of the channel, kept or not, and the first and last log time
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    wanted: bool = False

    @property
    def schema_name(self) -> str:
        return self.schema.name if self.schema is not None else ""

    @property
    def topic(self) -> str:
        return str(self.channel.topic)


@dataclass
class RawFile:
    """Everything the studio takes from a file: channels with their messages, metadata."""

    topics: dict[int, Topic]
    metadata: dict[str, dict[str, str]]
    n_messages: int = 0
    budget: MemoryBudget | None = None


class _Collector:
    """Gathers channels, schemas and metadata, and hands the messages of the wanted channels to
    a sink one chunk at a time, so that only one inflated chunk is held at once."""

    def __init__(
        self,
        limits: ReadLimits,
        sink: Sink | None = None,
        wanted: Callable[[Topic], bool] | None = None,
        budget: MemoryBudget | None = None,
    ) -> None:
        self.limits = limits
        self.budget = budget or MemoryBudget(limits.max_memory_bytes)
        self.sink = sink or _keep
        self.wanted = wanted or (lambda tp: tp.schema_name in WANTED_SCHEMAS)
        self.schemas: dict[int, Schema] = {}
        self.topics: dict[int, Topic] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.n_messages = 0
        self.decoded_bytes = 0
        self.loose: dict[int, tuple[list[int], list[bytes]]] = {}
        self.loose_bytes = 0

    def record(self, record: Any) -> None:
        if isinstance(record, Message):
            self._count(1)
            self.message(record.channel_id, record.log_time, record.data)
        elif isinstance(record, Chunk):
            self.flush()
            self.chunk(record)
        elif isinstance(record, Channel) and record.id not in self.topics:
            # The summary section repeats channels and schemas: keep the first.
            schema = self.schemas.get(record.schema_id)
            enc = (record.message_encoding, schema.encoding if schema else "")
            tp = Topic(record, schema, FLAVOURS.get(enc))
            tp.wanted = bool(self.wanted(tp))
            self.topics[record.id] = tp
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)

    def message(self, channel_id: int, log_time: int, data: bytes) -> None:
        """A message outside any chunk: kept until the next chunk or the end of the file."""
        tp = self.topics.get(channel_id)
        if tp is None:
            return
        _seen(tp, 1, log_time, log_time)
        if tp.wanted:
            lists = self.loose.setdefault(channel_id, ([], []))
            lists[0].append(log_time)
            lists[1].append(data)
            self.budget.take(len(data) + 64, "unchunked messages")
            self.loose_bytes += len(data) + 64
            if self.loose_bytes > CHUNK_FLUSH_BYTES:
                self.flush()

    def flush(self) -> None:
        for cid, (log_ns, datas) in self.loose.items():
            self.sink(self.topics[cid], log_ns, datas)
        self.loose = {}
        self.budget.give(self.loose_bytes)
        self.loose_bytes = 0

    def _count(self, n: int) -> None:
        self.n_messages += n
        if self.n_messages > self.limits.max_messages:
            raise DecodeLimitError(
                f"too many messages: more than {self.limits.max_messages} records for a file of "
                "this size (a limit derived from RPDMP_MAX_UPLOAD_MB and the file size)"
            )

    def chunk(self, chunk: Chunk, index: list[NDArray[np.uint64]] | None = None) -> None:
        """Split a chunk without building a record object per message (the hot path).

        ``index``: the message offsets of the chunk's message index records, if the file has
        them; when they tile the chunk exactly (checked against the chunk's own record heads)
        the chunk is split with numpy, else record by record."""
        buf = self._inflate(chunk)
        try:
            if not (index and self._split_indexed(buf, index)):
                self._split(buf)
        finally:
            self.budget.give(len(buf))

    def _split_indexed(self, buf: bytes, index: list[NDArray[np.uint64]]) -> bool:
        """Split ``buf`` at the indexed offsets when they are exactly its message records
        (after a leading run of schema and channel records); False (nothing done) otherwise.
        Opcodes, sizes, channels and log times are read from the chunk, never the index."""
        length = len(buf)
        offsets = np.concatenate(index)
        if not len(offsets) or int(offsets.max()) + _RECORD_AND_MESSAGE.size > length:
            return False
        o = np.sort(offsets.astype(np.int64))
        first = int(o[0])
        span = o[:, None] + np.arange(_RECORD_AND_MESSAGE.size)
        heads = np.frombuffer(buf, dtype=np.uint8)[span].view(_HEADS)[:, 0]
        size = heads["size"]
        if np.any(heads["op"] != int(Opcode.MESSAGE)) or np.any(size < 22) or np.any(size > length):
            return False
        ends = o + 9 + size.astype(np.int64)
        if not (np.array_equal(ends[:-1], o[1:]) and int(ends[-1]) == length):
            return False
        if first:  # the schemas and channels the chunk opens with, record by record
            self._split(buf[:first])
        self._count(len(o))
        channels = heads["channel"]
        log = heads["log_time"]
        ids, where = np.unique(channels, return_index=True)
        for cid in ids[np.argsort(where)].tolist():
            sel = np.flatnonzero(channels == cid)
            times = log[sel]
            tp = self.topics.get(cid)
            if tp is None:
                continue
            _seen(tp, len(sel), int(times.min()), int(times.max()))
            if tp.wanted:
                starts = (o[sel] + 31).tolist()  # record head 9, message head 22
                datas = [buf[a:b] for a, b in zip(starts, ends[sel].tolist(), strict=True)]
                self.sink(tp, times.tolist(), datas)
        return True

    def _split(self, buf: bytes) -> None:
        length = len(buf)
        # Every record counts against the message limit, so a chunk of empty records (zeros)
        # cannot keep this loop busy either.
        remaining = self.limits.max_messages - self.n_messages
        records = 0
        off = 0
        unpack_record, unpack_both = _RECORD_HEAD.unpack_from, _RECORD_AND_MESSAGE.unpack_from
        message_op = int(Opcode.MESSAGE)
        last_full = length - _RECORD_AND_MESSAGE.size
        kept: dict[int, tuple[list[int], list[bytes]]] = {}
        skipped: dict[int, list[int]] = {}  # channel -> [count, first, last log time]
        n = 0
        while off < length:
            records += 1
            if records > remaining:
                self._count(records)
            # one unpack for the record and message heads (a message is the usual record)
            if off <= last_full:
                opcode, size, channel_id, _seq, log_time = unpack_both(buf, off)
            else:
                opcode, size = unpack_record(buf, off)
            off += 9
            end = off + size
            if end > length:
                raise EndOfFile(f"a record overruns its chunk ({end} > {length} bytes)")
            if opcode == message_op:
                if size < 22:
                    raise EndOfFile(f"a message record of {size} bytes is shorter than its head")
                lists = kept.get(channel_id)
                if lists is not None:
                    lists[0].append(log_time)
                    lists[1].append(buf[off + 22 : end])
                else:
                    tp = self.topics.get(channel_id)
                    if tp is not None and tp.wanted:
                        kept[channel_id] = ([log_time], [buf[off + 22 : end]])
                    else:
                        st = skipped.get(channel_id)
                        if st is None:
                            skipped[channel_id] = [1, log_time, log_time]
                        else:
                            st[0] += 1
                            st[1] = min(st[1], log_time)
                            st[2] = max(st[2], log_time)
                n += 1
            elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                sub = ReadDataStream(io.BytesIO(buf[off:end]))
                self.record(Channel.read(sub) if opcode == Opcode.CHANNEL else Schema.read(sub))
            else:  # a chunk holds schemas, channels and messages only
                raise CorruptMcapError(f"a chunk holds a record with opcode {opcode:#04x}")
            off = end
        self._count(n)
        for cid, (count, first, last) in skipped.items():
            tp = self.topics.get(cid)
            if tp is not None:
                _seen(tp, count, first, last)
        for cid, (log_ns, datas) in kept.items():
            tp = self.topics[cid]
            _seen(tp, len(log_ns), min(log_ns), max(log_ns))
            self.sink(tp, log_ns, datas)

    def _inflate(self, chunk: Chunk) -> bytes:
        """The chunk's records, inflated no further than its declared (and budgeted) size."""
        size = int(chunk.uncompressed_size)
        limits = self.limits
        if size > limits.max_chunk_bytes or self.decoded_bytes + size > limits.max_decoded_bytes:
            raise DecodeLimitError(
                f"a chunk declares {size} uncompressed bytes; this file may inflate to "
                f"{limits.max_decoded_bytes} bytes in all ({self.decoded_bytes} used) and "
                f"{limits.max_chunk_bytes} in one chunk, limits derived from "
                "RPDMP_MAX_UPLOAD_MB and the file size"
            )
        self.budget.take(size, "an inflated chunk")
        self.decoded_bytes += size
        try:
            buf = _decompress(chunk.compression, chunk.data, size)
        except BaseException:
            self.budget.give(size)
            raise
        if len(buf) != size:
            self.budget.give(size)
            raise CorruptMcapError(
                f"a {chunk.compression or 'uncompressed'} chunk inflates to {len(buf)} bytes, "
                f"its header says {size}"
            )
        if chunk.uncompressed_crc != 0 and zlib.crc32(buf) != chunk.uncompressed_crc:
            self.budget.give(size)
            raise CorruptMcapError("a chunk fails its CRC check (the data is damaged)")
        return buf


#: loose (unchunked) messages held before they go to the sink
CHUNK_FLUSH_BYTES = 1 << 20


def _seen(tp: Topic, count: int, first: int, last: int) -> None:
    if tp.count == 0:
        tp.first_ns, tp.last_ns = first, last
    else:
        tp.first_ns, tp.last_ns = min(tp.first_ns, first), max(tp.last_ns, last)
    tp.count += count


def _keep(tp: Topic, log_ns: list[int], datas: list[bytes]) -> None:
    """The default sink: every message kept on its topic (for tests and small tools)."""
    tp.log_ns.extend(log_ns)
    tp.data.extend(datas)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """``data`` inflated to at most ``size`` bytes (one byte more proves a lying header)."""
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        reader = zstandard.ZstdDecompressor().stream_reader(
            io.BytesIO(data), read_across_frames=True
        )
        parts, got = [], 0
        while got <= size:
            part = reader.read(size + 1 - got)
            if not part:
                break
            parts.append(part)
            got += len(part)
        return b"".join(parts)
    if compression == "lz4":
        import lz4.frame

        dec = lz4.frame.LZ4FrameDecompressor()
        out = dec.decompress(data, max_length=size + 1)
        return bytes(out)
    raise CorruptMcapError(f"unknown chunk compression {compression!r} (known: zstd, lz4, none)")


def open_source(source: Source) -> tuple[IO[bytes], bool]:
    """A binary stream for ``source`` and whether the caller must close it."""
    if isinstance(source, (str, Path)):
        return open(source, "rb"), True
    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source)), True
    return source, False


def size_of(stream: IO[bytes]) -> int | None:
    try:
        here = stream.tell()
        end = stream.seek(0, io.SEEK_END)
        stream.seek(here)
        return int(end)
    except (OSError, AttributeError, ValueError):
        return None


_READERS: dict[int, Callable[[ReadDataStream, int], Any]] = {
    Opcode.CHUNK: lambda s, n: Chunk.read(s),
    Opcode.SCHEMA: lambda s, n: Schema.read(s),
    Opcode.CHANNEL: lambda s, n: Channel.read(s),
    Opcode.METADATA: lambda s, n: Metadata.read(s),
    Opcode.MESSAGE: lambda s, n: Message.read(s, n),
}


def read_raw(
    stream: IO[bytes],
    limits: ReadLimits | None = None,
    sink: Sink | None = None,
    wanted: Callable[[Topic], bool] | None = None,
    budget: MemoryBudget | None = None,
) -> RawFile:
    """Read every record of an MCAP file in file order, validating chunk CRCs and the closing
    magic; raise :class:`NotMcapError`, :class:`CorruptMcapError` (saying where the file was
    cut) or :class:`DecodeLimitError`.

    The messages of the channels ``wanted`` accepts (default: the schemas the studio reads)
    go to ``sink`` a chunk at a time (default: kept on their :class:`Topic`)."""
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        what = "an empty file" if not head else f"starts with {head[:8]!r}"
        raise NotMcapError(f"not an MCAP file: {what}, not the MCAP magic bytes")
    total = size_of(stream)
    out = _Collector(limits or ReadLimits.for_file(total), sink, wanted, budget)
    pos = len(MCAP_MAGIC)
    # a chunk waits for the message index records that follow it (their offsets let it be
    # split with numpy); any other record, or the footer, releases it
    pending: Chunk | None = None
    index: list[NDArray[np.uint64]] | None = []
    try:
        while True:
            head = stream.read(9)
            if len(head) < 9:
                raise EndOfFile("the file ends without a footer record")
            opcode, length = _RECORD_HEAD.unpack(head)
            if total is not None and pos + 9 + length > total:
                raise EndOfFile(f"a record of {length} bytes runs past the end of the file")
            body = stream.read(length)
            if len(body) < length:
                raise EndOfFile(f"a record of {length} bytes is cut short")
            if opcode == Opcode.MESSAGE_INDEX and pending is not None:
                if index is not None:
                    index = _index_offsets(body, index)
                pos += 9 + length
                continue
            if pending is not None:
                out.chunk(pending, index)
                pending, index = None, []
            if opcode == Opcode.CHUNK:
                out.flush()
                pending = Chunk.read(ReadDataStream(io.BytesIO(body)))
                pos += 9 + length
                continue
            if opcode == Opcode.FOOTER:
                pos += 9 + length
                tail = stream.read(len(MCAP_MAGIC))
                if tail != MCAP_MAGIC:
                    raise EndOfFile(
                        f"the closing magic is cut: {len(tail)} of {len(MCAP_MAGIC)} bytes "
                        "after the footer"
                        if MCAP_MAGIC.startswith(tail)
                        else "the footer is not followed by the MCAP magic"
                    )
                break
            read = _READERS.get(opcode)
            if read is not None:
                out.record(read(ReadDataStream(io.BytesIO(body)), length))
            pos += 9 + length
    except (DecodeLimitError, UnusableDemoError):
        raise
    except (McapError, struct.error, ValueError, EOFError, OSError, RuntimeError) as exc:
        _raise_corrupt(exc, pos, total, out.n_messages)
    except Exception as exc:  # zstandard and lz4 raise their own Exception subclasses
        if type(exc).__module__.split(".")[0] not in ("zstandard", "lz4", "_zstd"):
            raise
        _raise_corrupt(exc, pos, total, out.n_messages)
    out.flush()
    return RawFile(out.topics, out.metadata, out.n_messages, out.budget)


def _index_offsets(body: bytes, index: list[NDArray[np.uint64]]) -> list[NDArray[np.uint64]] | None:
    """``index`` with the offsets of one message index record added, or None when the record
    is malformed (the chunk is then split record by record)."""
    if len(body) < 6:
        return None
    (records_length,) = struct.unpack_from("<I", body, 2)
    if records_length != len(body) - 6 or records_length % 16:
        return None
    entries = np.frombuffer(body, dtype="<u8", offset=6)
    index.append(entries[1::2])
    return index


def read_raw_from(
    source: Source,
    limits: ReadLimits | None = None,
    sink: Sink | None = None,
    wanted: Callable[[Topic], bool] | None = None,
    budget: MemoryBudget | None = None,
) -> RawFile:
    stream, owned = open_source(source)
    try:
        return read_raw(stream, limits, sink, wanted, budget)
    finally:
        if owned:
            stream.close()


def _raise_corrupt(exc: Exception, pos: int, total: int | None, n_messages: int) -> NoReturn:
    if isinstance(exc, CorruptMcapError):
        reason = str(exc)
    else:
        reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    size = f"{pos} of {total} bytes" if total is not None else f"{pos} bytes"
    raise CorruptMcapError(
        f"MCAP file is truncated or corrupt ({reason}): the first {size} were readable, "
        f"holding {n_messages} messages; partial files are not salvaged automatically"
    ) from exc
