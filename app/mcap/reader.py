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

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema

from app.mcap.errors import CorruptMcapError, DecodeLimitError, NotMcapError
from app.mcap.layout import FLAVOURS, MCAP_MAGIC, WANTED_SCHEMAS

Source = str | Path | bytes | bytearray | memoryview | BinaryIO

_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")

#: decoded bytes allowed per byte of file (studio files inflate about 5x)
DECODE_RATIO = 32
#: decoded bytes always allowed, however small the file
MIN_DECODED_BYTES = 16 * 1024 * 1024
#: messages allowed per MiB of the decoded-bytes budget (a pose message is ~200 bytes)
MESSAGES_PER_MIB = 8192


@dataclass(frozen=True)
class ReadLimits:
    """What reading one file may cost: decoded bytes (all chunks together), one chunk's
    uncompressed size and the number of messages."""

    max_decoded_bytes: int
    max_chunk_bytes: int
    max_messages: int

    @classmethod
    def for_file(cls, file_size: int | None, upload_limit: int | None = None) -> ReadLimits:
        """Limits scaled to the file's size and capped by the upload limit (bytes)."""
        size = file_size if file_size is not None else (upload_limit or MIN_DECODED_BYTES)
        budget = max(MIN_DECODED_BYTES, DECODE_RATIO * size)
        if upload_limit is not None:
            budget = min(budget, max(MIN_DECODED_BYTES, DECODE_RATIO * upload_limit))
        return cls(
            max_decoded_bytes=budget,
            max_chunk_bytes=budget,
            max_messages=max(1, budget // (1024 * 1024)) * MESSAGES_PER_MIB,
        )


@dataclass
class Topic:
    """One channel with the raw messages kept for it (only for channels the studio reads)."""

    channel: Channel
    schema: Schema | None
    flavour: str | None
    log_ns: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)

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


class _Collector:
    """Gathers channels, schemas, metadata and the raw messages of the channels we can use."""

    def __init__(self, limits: ReadLimits) -> None:
        self.limits = limits
        self.schemas: dict[int, Schema] = {}
        self.topics: dict[int, Topic] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.n_messages = 0
        self.decoded_bytes = 0

    def record(self, record: Any) -> None:
        if isinstance(record, Message):
            self._count(1)
            self.message(record.channel_id, record.log_time, record.data)
        elif isinstance(record, Chunk):
            self.chunk(record)
        elif isinstance(record, Channel) and record.id not in self.topics:
            # The summary section repeats channels and schemas: keep the first.
            schema = self.schemas.get(record.schema_id)
            enc = (record.message_encoding, schema.encoding if schema else "")
            self.topics[record.id] = Topic(record, schema, FLAVOURS.get(enc))
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)

    def message(self, channel_id: int, log_time: int, data: bytes) -> None:
        tp = self.topics.get(channel_id)
        if tp is not None and tp.schema_name in WANTED_SCHEMAS:
            tp.log_ns.append(log_time)
            tp.data.append(data)

    def _count(self, n: int) -> None:
        self.n_messages += n
        if self.n_messages > self.limits.max_messages:
            raise DecodeLimitError(
                f"too many messages: more than {self.limits.max_messages} records for a file of "
                "this size (a limit derived from RPDMP_MAX_UPLOAD_MB and the file size)"
            )

    def _kept(self) -> dict[int, tuple[list[int], list[bytes]]]:
        return {
            cid: (tp.log_ns, tp.data)
            for cid, tp in self.topics.items()
            if tp.schema_name in WANTED_SCHEMAS
        }

    def chunk(self, chunk: Chunk) -> None:
        """Split a chunk without building a record object per message (the hot path)."""
        buf = self._inflate(chunk)
        length = len(buf)
        # Every record counts against the message limit, so a chunk of empty records (zeros)
        # cannot keep this loop busy either.
        remaining = self.limits.max_messages - self.n_messages
        records = 0
        off = 0
        unpack_record, unpack_message = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
        kept = self._kept()
        n = 0
        while off < length:
            records += 1
            if records > remaining:
                self._count(records)
            opcode, size = unpack_record(buf, off)
            off += 9
            end = off + size
            if end > length:
                raise EndOfFile(f"a record overruns its chunk ({end} > {length} bytes)")
            if opcode == Opcode.MESSAGE:
                channel_id, _seq, log_time, _pub = unpack_message(buf, off)
                lists = kept.get(channel_id)
                if lists is not None:
                    lists[0].append(log_time)
                    lists[1].append(buf[off + 22 : end])
                n += 1
            elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
                sub = ReadDataStream(io.BytesIO(buf[off:end]))
                self.record(Channel.read(sub) if opcode == Opcode.CHANNEL else Schema.read(sub))
                kept = self._kept()
            else:  # a chunk holds schemas, channels and messages only
                raise CorruptMcapError(f"a chunk holds a record with opcode {opcode:#04x}")
            off = end
        self._count(n)

    def _inflate(self, chunk: Chunk) -> bytes:
        """The chunk's records, inflated no further than its declared (and budgeted) size."""
        size = int(chunk.uncompressed_size)
        limits = self.limits
        if size > limits.max_chunk_bytes or self.decoded_bytes + size > limits.max_decoded_bytes:
            raise DecodeLimitError(
                f"a chunk declares {size} uncompressed bytes; this file may inflate to "
                f"{limits.max_decoded_bytes} bytes in all ({self.decoded_bytes} used), a limit "
                "derived from RPDMP_MAX_UPLOAD_MB and the file size"
            )
        self.decoded_bytes += size
        buf = _decompress(chunk.compression, chunk.data, size)
        if len(buf) != size:
            raise CorruptMcapError(
                f"a {chunk.compression or 'uncompressed'} chunk inflates to {len(buf)} bytes, "
                f"its header says {size}"
            )
        if chunk.uncompressed_crc != 0 and zlib.crc32(buf) != chunk.uncompressed_crc:
            raise CorruptMcapError("a chunk fails its CRC check (the data is damaged)")
        return buf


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


def read_raw(stream: IO[bytes], limits: ReadLimits | None = None) -> RawFile:
    """Read every record of an MCAP file in file order, validating chunk CRCs and the closing
    magic; raise :class:`NotMcapError`, :class:`CorruptMcapError` (saying where the file was
    cut) or :class:`DecodeLimitError`."""
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        what = "an empty file" if not head else f"starts with {head[:8]!r}"
        raise NotMcapError(f"not an MCAP file: {what}, not the MCAP magic bytes")
    total = size_of(stream)
    out = _Collector(limits or ReadLimits.for_file(total))
    pos = len(MCAP_MAGIC)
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
    except DecodeLimitError:
        raise
    except (McapError, struct.error, ValueError, EOFError, OSError, RuntimeError) as exc:
        _raise_corrupt(exc, pos, total, out.n_messages)
    except Exception as exc:  # zstandard and lz4 raise their own Exception subclasses
        if type(exc).__module__.split(".")[0] not in ("zstandard", "lz4", "_zstd"):
            raise
        _raise_corrupt(exc, pos, total, out.n_messages)
    return RawFile(out.topics, out.metadata, out.n_messages)


def read_raw_from(source: Source, limits: ReadLimits | None = None) -> RawFile:
    stream, owned = open_source(source)
    try:
        return read_raw(stream, limits)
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
