"""ROS bags: ROS 1 ``.bag`` (through ``rosbags``' reader, its chunks inflated within the read's
limits) and ROS 2 ``.db3`` (sqlite3; a bare file as uploads carry it, or a bag folder).

Both feed :class:`~app.recordings.series.SeriesSink` in batches, like the MCAP reader, so the
same decoders, limits and memory budget apply. ROS 2 bags in MCAP storage are MCAP files and go
through the MCAP reader.
"""

from __future__ import annotations

import bz2
import sqlite3
import time
from operator import itemgetter
from pathlib import Path
from typing import Any

from app.recordings.errors import CorruptRecordingError, DecodeLimitError, UnusableDemoError
from app.recordings.layout import WANTED_SCHEMAS
from app.recordings.reader import MemoryBudget, ReadLimits
from app.recordings.series import SeriesSink

SQLITE_MAGIC = b"SQLite format 3\x00"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
#: fewest bytes of any pose, transform or joint state message in CDR (header, stamp, lengths)
MIN_CDR_BYTES = 12
#: rows fetched from sqlite at once
BATCH_ROWS = 20_000
_FIRST, _SECOND = itemgetter(0), itemgetter(1)
#: longest a sqlite query may run before it is stopped (a view or a damaged file)
SQLITE_DEADLINE_S = 60.0


def _limit_messages(n: int, limits: ReadLimits) -> None:
    if n > limits.max_messages:
        raise DecodeLimitError(
            f"too many messages: the bag holds {n}, more than {limits.max_messages} for a file "
            "of this size (a limit derived from RPDMP_MAX_UPLOAD_MB and the file size)"
        )


def read_db3(
    path: Path, limits: ReadLimits, sink: SeriesSink, count_all: bool = False
) -> list[tuple[str, str, int]]:
    """Feed the wanted topics of a ROS 2 sqlite3 bag to ``sink``; return every topic with its
    type and message count (-1 for topics not read, unless ``count_all``: counting them costs
    a pass over the whole table)."""
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)
    except sqlite3.Error as exc:
        raise CorruptRecordingError(f"not a readable ROS 2 .db3 bag ({exc})") from exc
    deadline = time.monotonic() + SQLITE_DEADLINE_S
    conn.set_progress_handler(lambda: int(time.monotonic() > deadline), 10_000)
    try:
        tables = dict(conn.execute("SELECT name, type FROM sqlite_master").fetchall())
        for name in ("topics", "messages"):
            if tables.get(name) != "table":
                raise CorruptRecordingError(
                    f"not a ROS 2 .db3 bag: no {name!r} table (tables: "
                    f"{', '.join(sorted(tables)) or 'none'})"
                )
        topics = conn.execute("SELECT id, name, type, serialization_format FROM topics").fetchall()
        counts: dict[int, int] = {}
        if count_all:
            counts = dict(
                conn.execute("SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id").fetchall()
            )
        by_id: dict[int, tuple[str, str, str]] = {}
        for tid, name, type_name, fmt in topics:
            if str(type_name) in WANTED_SCHEMAS:
                if fmt != "cdr":
                    raise UnusableDemoError(
                        f"topic {name}: serialization {fmt!r}, only cdr is read"
                    )
                by_id[int(tid)] = (str(name), str(type_name), "ros2")
        total = 0
        for tid, (name, type_name, flavour) in by_id.items():
            cur = conn.execute(
                "SELECT timestamp, data FROM messages WHERE topic_id = ? ORDER BY id", (tid,)
            )
            n = 0
            while rows := cur.fetchmany(BATCH_ROWS):
                log = list(map(_FIRST, rows))
                datas = list(map(_SECOND, rows))
                least = min(map(len, datas))
                if least < MIN_CDR_BYTES:
                    raise CorruptRecordingError(
                        f"{name}: a message of {least} bytes among rows {n + 1}-{n + len(rows)}: "
                        f"no {type_name} is shorter than {MIN_CDR_BYTES} bytes in CDR"
                    )
                n += len(rows)
                total += len(rows)
                _limit_messages(total, limits)
                sink.feed(name, type_name, flavour, log, datas)
            counts[tid] = n
        listing = [(str(name), str(t), int(counts.get(tid, -1))) for tid, name, t, _ in topics]
    except sqlite3.OperationalError as exc:
        if "interrupted" in str(exc):
            raise DecodeLimitError(
                f"reading the .db3 bag took longer than {SQLITE_DEADLINE_S:g} s"
            ) from exc
        raise CorruptRecordingError(f"the .db3 bag cannot be read ({exc})") from exc
    except (sqlite3.Error, TypeError, ValueError) as exc:
        if isinstance(exc, UnusableDemoError):
            raise
        raise CorruptRecordingError(f"the .db3 bag cannot be read ({exc})") from exc
    finally:
        conn.close()
    return listing


def _bounded(compression: str, size: int) -> Any:
    """A decompressor that refuses to inflate beyond the declared ``size``."""

    def inflate(data: bytes) -> bytes:
        if compression == "none":
            out = bytes(data)
        elif compression == "bz2":
            out = bz2.BZ2Decompressor().decompress(data, max_length=size + 1)
        elif compression == "lz4":
            import lz4.frame

            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        else:
            raise CorruptRecordingError(f"unknown chunk compression {compression!r}")
        if len(out) != size:
            raise CorruptRecordingError(
                f"a {compression} chunk inflates to {len(out)} bytes, its header says {size}"
            )
        return out

    return inflate


def read_bag1(
    path: Path, limits: ReadLimits, sink: SeriesSink, budget: MemoryBudget
) -> list[tuple[str, str, int]]:
    """Feed the wanted topics of a ROS 1 bag to ``sink`` through ``rosbags``' reader."""
    from rosbags.rosbag1 import reader as r1

    class Bounded(r1.Reader):  # type: ignore[misc]
        decoded = 0

        def read_chunk(self) -> Any:
            bio = self.bio
            assert bio is not None  # called by open() only
            start = bio.tell()
            header = r1.Header.read(bio, r1.RecordType.CHUNK)
            size = header.get_uint32("size")
            compression = header.get_string("compression")
            bio.seek(start)
            chunk = super().read_chunk()
            Bounded.decoded += size
            if size > limits.max_chunk_bytes or Bounded.decoded > limits.max_decoded_bytes:
                raise DecodeLimitError(
                    f"a chunk declares {size} uncompressed bytes; this file may inflate to "
                    f"{limits.max_decoded_bytes} bytes in all and {limits.max_chunk_bytes} in one "
                    "chunk, limits derived from RPDMP_MAX_UPLOAD_MB and the file size"
                )
            return r1.Chunk(chunk.datasize, chunk.datapos, _bounded(compression, size))

    try:
        bag = Bounded(path)
        bag.open()
    except DecodeLimitError:
        raise
    except (r1.ReaderError, ValueError, OSError, KeyError, IndexError) as exc:
        raise CorruptRecordingError(f"the ROS 1 bag cannot be read ({exc})") from exc
    try:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for c in bag.connections:
            counts[c.topic] = counts.get(c.topic, 0) + len(bag.indexes.get(c.id, []))
            types[c.topic] = c.msgtype
        _limit_messages(sum(counts.values()), limits)
        wanted = [c for c in bag.connections if c.msgtype in WANTED_SCHEMAS]
        batches: dict[str, tuple[str, list[int], list[bytes]]] = {}
        held = 0
        if wanted:
            for conn, stamp, data in bag.messages(connections=wanted):
                b = batches.setdefault(conn.topic, (conn.msgtype, [], []))
                b[1].append(int(stamp))
                b[2].append(data)
                held += len(data)
                if held > 1 << 20:
                    _flush(batches, sink)
                    held = 0
            _flush(batches, sink)
    except (DecodeLimitError, CorruptRecordingError, UnusableDemoError):
        raise
    except (r1.ReaderError, ValueError, OSError, KeyError, IndexError, EOFError) as exc:
        raise CorruptRecordingError(f"the ROS 1 bag cannot be read ({exc})") from exc
    finally:
        bag.close()
    return [(t, types[t], n) for t, n in counts.items()]


def _flush(batches: dict[str, tuple[str, list[int], list[bytes]]], sink: SeriesSink) -> None:
    for topic, (type_name, log, datas) in batches.items():
        sink.feed(topic, type_name, "ros1", log, datas)
    batches.clear()
