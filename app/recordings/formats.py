"""One entry point for every recording format: :func:`read_demo` and :func:`inspect`.

Formats: ``mcap`` (the studio layout, Foxglove JSON/protobuf, ROS 2 CDR, ROS 2 bags in MCAP
storage), ``bag`` (ROS 1), ``db3`` (ROS 2 sqlite3), ``csv`` and ``c3d``. The format is taken
from :class:`ImportOptions` or detected from the first bytes (MCAP, ROS 1 and sqlite magic, the
C3D header), then from the file name. The same :class:`~app.recordings.reader.ReadLimits` bound
every format: decoded bytes, messages (rows) and the memory held at once.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from app.demo import Demonstration, clean_label
from app.quaternions import wxyz_from_xyzw
from app.recordings import bags, tables
from app.recordings.demonstration import (
    Decoded,
    check_poses,
    demo_from_decoded,
    pose_series,
    tf_links,
    times,
)
from app.recordings.errors import UnknownFormatError, UnusableDemoError
from app.recordings.layout import FLAVOURS, MCAP_MAGIC, METADATA_NAME, POSE_TOPIC
from app.recordings.reader import MemoryBudget, ReadLimits, Source, open_source, read_raw, size_of
from app.recordings.series import KIND_OF, SeriesSink

FORMATS = ("mcap", "bag", "db3", "csv", "c3d")
_SUFFIX = {".mcap": "mcap", ".bag": "bag", ".db3": "db3", ".csv": "csv", ".c3d": "c3d"}


@dataclass(frozen=True)
class ImportOptions:
    """What to read from a recording, where the file alone does not say.

    ``topic``: the pose channel; ``parent_frame``/``child_frame``: the pose of ``child_frame``
    in ``parent_frame`` composed from ``/tf`` and ``/tf_static``; ``markers``: three C3D marker
    labels of a rigid cluster; ``quaternion_order`` (``xyzw`` or ``wxyz``) and ``units``
    (``mm``, or ``t=ms,x=mm,...``) for CSV columns that do not say; ``filename`` helps detect
    the format.
    """

    format: str | None = None
    topic: str | None = None
    parent_frame: str | None = None
    child_frame: str | None = None
    markers: tuple[str, ...] = ()
    quaternion_order: str = "xyzw"
    units: str = ""
    filename: str | None = None
    extra: dict[str, str] = field(default_factory=dict)

    @property
    def converts(self) -> bool:
        """Whether the result must be stored in the studio layout (not the file as given)."""
        return self.parent_frame is not None or self.child_frame is not None


def detect_format(head: bytes, filename: str | None = None) -> str:
    """The format of a file from its first bytes, else from its name; UnknownFormatError."""
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(bags.ROS1_MAGIC):
        return "bag"
    if head.startswith(bags.SQLITE_MAGIC):
        return "db3"
    if (
        len(head) >= 2
        and head[1] == 0x50
        and head[0] in range(1, 128)
        and filename
        and (filename.lower().endswith(".c3d"))
    ):
        return "c3d"
    suffix = Path(filename).suffix.lower() if filename else ""
    if suffix in _SUFFIX:
        return _SUFFIX[suffix]
    first = head.split(b"\n", 1)[0]
    if b"\0" not in first and first.count(b",") >= 7:
        return "csv"
    what = "an empty file" if not head else f"starts with {head[:8]!r}"
    # The message stays the one MCAP uploads always had; the route's description lists the
    # other formats and the ``format`` field.
    raise UnknownFormatError(f"not an MCAP file: {what}, not the MCAP magic bytes")


@contextlib.contextmanager
def _as_path(stream: IO[bytes], source: Source, suffix: str) -> Iterator[Path]:
    """A path for readers that need one (sqlite, rosbags, ezc3d): the source's own, or a
    temporary copy of a stream."""
    if isinstance(source, (str, Path)):
        yield Path(source)
        return
    fd, name = tempfile.mkstemp(suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as out:
            stream.seek(0)
            while block := stream.read(1 << 20):
                out.write(block)
        yield Path(name)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(name)


def _options(options: ImportOptions | str | None, topic: str | None) -> ImportOptions:
    if isinstance(options, str):
        return ImportOptions(topic=options)
    opts = options or ImportOptions()
    if topic is not None and opts.topic is None:
        opts = ImportOptions(**{**opts.__dict__, "topic": topic})
    return opts


def decode(
    source: Source, opts: ImportOptions, limits: ReadLimits | None, count_all: bool = False
) -> tuple[str, Decoded | tables.Poses]:
    """Read ``source`` into decoded channels (containers) or poses (CSV, C3D)."""
    stream, owned = open_source(source)
    try:
        head = stream.read(4096)
        stream.seek(0)
        fmt = opts.format or detect_format(
            head, opts.filename or (str(source) if isinstance(source, (str, Path)) else None)
        )
        if fmt not in FORMATS:
            raise UnusableDemoError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
        size = size_of(stream)
        lim = limits or ReadLimits.for_file(size)
        budget = MemoryBudget(lim.max_memory_bytes)
        sink = SeriesSink(budget)
        if fmt == "mcap":
            raw = read_raw(
                stream,
                lim,
                sink.mcap,
                lambda tp: tp.schema_name in KIND_OF and tp.flavour is not None,
                budget,
            )
            channels = [(tp.topic, tp.schema_name, tp.count) for tp in raw.topics.values()]
            meta = raw.metadata.get(METADATA_NAME, {})
            return fmt, Decoded(sink.series, channels, dict(meta), "mcap")
        if fmt == "db3":
            with _as_path(stream, source, ".db3") as path:
                if path.is_dir():
                    files = sorted(path.glob("*.db3"))
                    if not files:
                        raise UnusableDemoError(f"{path}: a bag folder without a .db3 file")
                    path = files[0]
                channels = bags.read_db3(path, lim, sink, count_all)
            return fmt, Decoded(sink.series, channels, {}, "ros2 .db3")
        if fmt == "bag":
            with _as_path(stream, source, ".bag") as path:
                channels = bags.read_bag1(path, lim, sink, budget)
            return fmt, Decoded(sink.series, channels, {}, "ros1 .bag")
        if fmt == "csv":
            return fmt, tables.read_csv(stream, lim, opts.quaternion_order, opts.units)
        with _as_path(stream, source, ".c3d") as path:
            return fmt, tables.read_c3d(path, list(opts.markers), lim)
    finally:
        if owned:
            stream.close()


def read_demo(
    source: Source,
    options: ImportOptions | str | None = None,
    *,
    topic: str | None = None,
    limits: ReadLimits | None = None,
) -> Demonstration:
    """Read a demonstration from a recording of any format (path, bytes or binary stream).

    ``options`` (or a topic name) say what to read; see :class:`ImportOptions`. For MCAP and
    bags, ``topic`` picks the pose channel when there are several; otherwise ``/ee_pose`` is
    preferred, then PoseInFrame/PoseStamped channels over transforms, then the channel with the
    most messages. The choice is reported in ``demo.metadata["topic"]`` (with ``"flavour"``
    and ``"pose_topics"``). ``limits`` bound the decoding work (default: scaled to the size).

    Raises:
        NotMcapError: not a format the studio reads (:class:`UnknownFormatError`).
        CorruptMcapError: truncated or corrupt; the message says how much was readable.
        DecodeLimitError: the file would inflate, or hold in memory, beyond ``limits``.
        UnusableDemoError: no usable poses (naming the topics and frames found), NaN, non-unit
            quaternions, timestamps going backwards, too few samples, a missing frame, marker
            or column.
    """
    opts = _options(options, topic)
    fmt, got = decode(source, opts, limits)
    if isinstance(got, Decoded):
        demo = demo_from_decoded(got, opts.topic, opts.parent_frame, opts.child_frame)
        if fmt != "mcap":
            demo.source = f"{got.container}"
            demo.metadata["source_format"] = fmt
        return demo
    return _demo_from_poses(fmt, got, opts)


def _demo_from_poses(fmt: str, got: tables.Poses, opts: ImportOptions) -> Demonstration:
    name = "CSV" if fmt == "csv" else "C3D markers " + ",".join(opts.markers)
    ns = times(name, got.ns, got.ns, "pose")
    ns, p, q = check_poses(name, ns, got.position, got.xyzw)
    start = int(ns[0]) if int(ns[0]) > 0 else 0
    meta = {**got.notes, "source_format": fmt, "topic": POSE_TOPIC, "flavour": "json"}
    meta["pose_topics"] = POSE_TOPIC
    return Demonstration(
        t=(ns - ns[0]) / 1e9,
        position=p,
        orientation=q,
        name=(clean_label(Path(opts.filename).stem) if opts.filename else None) or "demo",
        robot="",
        source=fmt,
        frame_id="world",
        start_ns=start,
        metadata=meta,
    )


def as_stored(demo: Demonstration, filename: str | None = None) -> Demonstration:
    """``demo`` ready to be written in the studio layout: its pose channel is ``/ee_pose``,
    and its metadata names where it came from."""
    meta = dict(demo.metadata)
    if meta.get("topic") and meta["topic"] != POSE_TOPIC:
        meta["source_topic"] = meta.get("source_topic") or meta["topic"]
    meta.update(topic=POSE_TOPIC, flavour="json", pose_topics=POSE_TOPIC)
    if filename:
        meta["source_file"] = clean_label(Path(filename).name) or ""
    demo.metadata = meta
    demo.source = clean_label(f"import:{meta.get('source_format', demo.source)}") or demo.source
    return demo


# --- inspect --------------------------------------------------------------------------


def inspect(
    source: Source, options: ImportOptions | None = None, *, limits: ReadLimits | None = None
) -> dict[str, Any]:
    """What a recording holds, so a person can pick: its format; per topic the schema, message
    count, rate and whether it gives a pose; the frames of ``/tf`` with their parents; CSV
    columns or C3D markers."""
    opts = options or ImportOptions()
    if opts.format == "c3d" or (
        opts.filename and opts.filename.lower().endswith(".c3d") and not opts.markers
    ):
        return _inspect_c3d(source)
    try:
        fmt, got = decode(source, opts, limits, count_all=True)
    except UnusableDemoError as exc:
        if "markers" in str(exc):
            return _inspect_c3d(source)
        raise
    if isinstance(got, tables.Poses):
        return {
            "format": fmt,
            "topics": [],
            "frames": [],
            "samples": len(got.ns),
            "columns": got.notes.get("csv_columns", "").split(","),
            "pose_topics": [],
        }
    topics = []
    for topic, schema, count in sorted(got.channels):
        s = got.series.get(topic)
        rate = None
        if s is not None and s.stamp and count > 1:
            log, stamps = np.concatenate(s.log), np.concatenate(s.stamp)
            ns = np.where(stamps > 0, stamps, log)
            span = float(ns.max() - ns.min()) / 1e9
            rate = round((s.n_messages - 1) / span, 3) if span > 0 else None
        kind = KIND_OF.get(schema)
        topics.append(
            {
                "topic": topic,
                "schema": schema,
                "messages": count,
                "rate_hz": rate,
                "gives_pose": kind in ("pose", "transform", "tf"),
                "kind": kind or "other",
                "needs": "parent_frame, child_frame" if kind == "tf" else "",
            }
        )
    links = tf_links(got)
    frames = [
        {
            "frame": child,
            "parent": lk.parent,
            "static": lk.static,
            "transforms": len(lk.stamps),
        }
        for child, lk in sorted(links.items())
    ]
    return {
        "format": fmt,
        "topics": topics,
        "pose_topics": sorted(pose_series(got)),
        "frames": frames,
        "frame_names": sorted({f["frame"] for f in frames} | {f["parent"] for f in frames}),
        "gives_pose": bool(pose_series(got)) or bool(frames),
    }


def _inspect_c3d(source: Source) -> dict[str, Any]:
    import ezc3d

    stream, owned = open_source(source)
    try:
        head = stream.read(512)
        size = size_of(stream) or 0
        tables._check_c3d_header(head, size)
        with _as_path(stream, source, ".c3d") as path:
            c = ezc3d.c3d(str(path))
    except (RuntimeError, ValueError, OSError) as exc:
        raise UnusableDemoError(f"the C3D file cannot be read ({exc})") from exc
    finally:
        if owned:
            stream.close()
    point = c["parameters"]["POINT"]
    return {
        "format": "c3d",
        "topics": [],
        "frames": [],
        "markers": [str(s).strip() for s in point["LABELS"]["value"]],
        "rate_hz": float(np.asarray(point["RATE"]["value"]).ravel()[0]),
        "pose_topics": [],
        "gives_pose": True,
    }


__all__ = [
    "FLAVOURS",
    "FORMATS",
    "ImportOptions",
    "as_stored",
    "detect_format",
    "inspect",
    "read_demo",
    "wxyz_from_xyzw",
]
