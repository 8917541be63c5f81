"""CSV and C3D recordings: poses from named columns, or from three markers of a rigid cluster.

CSV: a header names the columns (``t, x, y, z, qx, qy, qz, qw`` in any order, optionally with
a unit in brackets, ``x [mm]``); ``q0..q3`` columns take the order the caller states (``xyzw``
or ``wxyz``). Lines are at most :data:`MAX_LINE_BYTES` long and are checked as the file is
streamed, before anything is parsed.

C3D (through ``ezc3d``): the caller names three markers of a rigid cluster; the pose is
position = their mean, x along marker 1 -> 2, z normal to the three (y = z x x). Gaps (frames
where a marker is missing) are interpolated linearly per marker and reported; frames before
the first or after the last complete frame are dropped.
"""

from __future__ import annotations

import io
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from app.recordings.errors import CorruptRecordingError, DecodeLimitError, UnusableDemoError
from app.recordings.reader import ReadLimits

Array = NDArray[np.float64]

MAX_LINE_BYTES = 64 * 1024
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_HEAD = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*([A-Za-z]+)\s*\])?\s*$")
CSV_COLUMNS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")
_ALIASES = {"time": "t", "timestamp": "t", "stamp": "t"}


@dataclass
class Poses:
    """Stamps (ns), positions (m) and x-y-z-w quaternions, plus what was done to them."""

    ns: NDArray[np.int64]
    position: Array
    xyzw: Array
    notes: dict[str, str]


def _scan_lines(stream: IO[bytes], limits: ReadLimits) -> int:
    """Count lines, refusing any longer than MAX_LINE_BYTES, reading 1 MiB at a time."""
    lines, run = 0, 0
    while block := stream.read(1 << 20):
        parts = block.split(b"\n")
        for k, part in enumerate(parts):
            run += len(part)
            if run > MAX_LINE_BYTES:
                raise UnusableDemoError(
                    f"CSV line {lines + 1} is longer than {MAX_LINE_BYTES} bytes: not a table "
                    "of numbers (one row per sample, columns t, x, y, z, qx, qy, qz, qw)"
                )
            if k < len(parts) - 1:
                lines += 1
                run = 0
        if lines > limits.max_messages:
            raise DecodeLimitError(
                f"too many rows: more than {limits.max_messages} for a file of this size"
            )
    return lines + (1 if run else 0)


def read_csv(
    stream: IO[bytes], limits: ReadLimits, quaternion_order: str = "xyzw", units: str = ""
) -> Poses:
    if quaternion_order not in ("xyzw", "wxyz"):
        raise UnusableDemoError(f"quaternion_order {quaternion_order!r}: expected 'xyzw' or 'wxyz'")
    _scan_lines(stream, limits)
    stream.seek(0)
    head = stream.readline(MAX_LINE_BYTES + 1).decode("utf-8", "replace").lstrip("\ufeff")
    names: list[str] = []
    col_units: dict[str, str] = {}
    for cell in head.strip().split(","):
        m = _HEAD.match(cell)
        if m is None:
            names.append(cell.strip())
            continue
        key = _ALIASES.get(m.group(1).lower(), m.group(1).lower())
        names.append(key)
        if m.group(2):
            col_units[key] = m.group(2).lower()
    if {"q0", "q1", "q2", "q3"} <= set(names):
        order = "xyzw" if quaternion_order == "xyzw" else "wxyz"
        for i, n in enumerate(names):
            if n in ("q0", "q1", "q2", "q3"):
                names[i] = "q" + order[int(n[1])]
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise UnusableDemoError(
            f"CSV header names columns {', '.join(names) or 'none'}; missing "
            f"{', '.join(missing)}: the first line must name t, x, y, z, qx, qy, qz, qw "
            "(any order; q0..q3 with quaternion_order xyzw or wxyz; units as 'x [mm]')"
        )
    if units:
        for part in units.split(","):
            key, _, unit = part.partition("=")
            if not unit:  # one unit for positions
                key, unit = "position", key
            col_units[key.strip()] = unit.strip()
    idx = [names.index(c) for c in CSV_COLUMNS]
    try:
        data = np.loadtxt(
            stream,
            delimiter=",",
            usecols=idx,
            ndmin=2,
            encoding="utf-8",
            max_rows=limits.max_messages,
        )
    except (ValueError, IndexError) as exc:
        raise CorruptRecordingError(
            f"a CSV row is not numbers in every named column ({exc})"
        ) from exc
    if data.shape[0] == 0:
        raise UnusableDemoError("the CSV holds a header and no rows")
    scale: dict[str, float] = {}
    for key in ("t", "x", "y", "z"):
        unit = (
            col_units.get(key)
            or col_units.get("position" if key != "t" else "time")
            or ("s" if key == "t" else "m")
        )
        if unit not in _UNITS or (key == "t") != (unit in ("s", "ms", "us", "ns")):
            raise UnusableDemoError(
                f"CSV column {key}: unit {unit!r} unknown (time: s, ms, us, ns; position: m, "
                "cm, mm)"
            )
        scale[key] = _UNITS[unit]
    t = data[:, 0] * scale["t"]
    if not np.isfinite(t).all():
        raise UnusableDemoError("CSV column t holds NaN or infinite values")
    ns = np.round(t * 1e9).astype(np.int64)
    pos = data[:, 1:4] * np.array([scale["x"], scale["y"], scale["z"]])
    notes = {
        "csv_columns": ",".join(names),
        "quaternion_order": quaternion_order,
        "units": ",".join(f"{k}={col_units.get(k, 's' if k == 't' else 'm')}" for k in "txyz"),
    }
    return Poses(ns, pos, data[:, 4:8].copy(), notes)


# --- C3D ------------------------------------------------------------------------------


def _check_c3d_header(head: bytes, size: int) -> None:
    """Refuse a header whose declared frames need more bytes than the file holds."""
    if len(head) < 512 or head[1] != 0x50:
        raise CorruptRecordingError("not a C3D file (the header's second byte is not 0x50)")
    n_points, n_analog, first, last = struct.unpack_from("<HHHH", head, 2)
    scale = struct.unpack_from("<f", head, 12)[0]
    word = 4 if scale < 0 else 2
    frames = max(0, last - first + 1)
    need = frames * (4 * n_points + n_analog) * word
    if need > size:
        raise CorruptRecordingError(
            f"the C3D header declares {frames} frames of {n_points} markers and {n_analog} "
            f"analog samples ({need} bytes); the file holds {size}"
        )


def read_c3d(path: Path, markers: list[str], limits: ReadLimits) -> Poses:
    """The pose of the rigid cluster ``markers`` (three labels) in every frame."""
    if len(markers) != 3:
        raise UnusableDemoError(
            f"markers: name three markers of a rigid cluster, got {len(markers)}"
        )
    size = path.stat().st_size
    with open(path, "rb") as f:
        _check_c3d_header(f.read(512), size)
    import ezc3d

    try:
        c = ezc3d.c3d(str(path))
    except (RuntimeError, ValueError, OSError, IndexError) as exc:
        raise CorruptRecordingError(f"the C3D file cannot be read ({exc})") from exc
    point = c["parameters"]["POINT"]
    labels = [str(s).strip() for s in point["LABELS"]["value"]]
    rate = float(np.asarray(point["RATE"]["value"]).ravel()[0])
    unit = str(point["UNITS"]["value"][0]).strip().lower() if point.get("UNITS") else "mm"
    missing = [m for m in markers if m not in labels]
    if missing:
        raise UnusableDemoError(
            f"markers {', '.join(missing)} are not in the C3D file; markers found: "
            f"{', '.join(labels) or 'none'} (pass three of them)"
        )
    if not rate > 0:
        raise CorruptRecordingError(f"the C3D point rate is {rate}")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n_points, n_frames)
    xyz = pts[:3, [labels.index(m) for m in markers], :].transpose(2, 1, 0)  # (F, 3, 3)
    res = c["data"].get("meta_points", {}).get("residuals")
    if res is not None:
        r = np.asarray(res)[0][[labels.index(m) for m in markers], :].T
        xyz[r < 0] = np.nan
    xyz = xyz * _UNITS.get(unit, 1e-3)
    n = len(xyz)
    t = np.arange(n) / rate
    notes: dict[str, str] = {"markers": ",".join(markers), "c3d_rate_hz": f"{rate:g}"}
    seen: NDArray[np.bool_] = np.asarray(np.isfinite(xyz).all(axis=2))  # (F, 3)
    for j, m in enumerate(markers):
        ok = seen[:, j]
        if ok.sum() < 2:
            raise UnusableDemoError(f"marker {m} is seen in {int(ok.sum())} of {n} frames")
        gaps = int((~ok).sum())
        if gaps:
            for k in range(3):
                xyz[~ok, j, k] = np.interp(t[~ok], t[ok], xyz[ok, j, k])
            runs = np.diff(np.r_[0, (~ok).astype(np.int8), 0])
            longest = int((np.flatnonzero(runs == -1) - np.flatnonzero(runs == 1)).max(initial=0))
            notes[f"gaps_{m}"] = f"{gaps} frames interpolated, longest {longest}"
    complete: NDArray[np.bool_] = np.asarray(seen.all(axis=1))
    first, last = int(np.argmax(complete)), n - int(np.argmax(complete[::-1]))
    if not complete.any():
        raise UnusableDemoError(f"no frame shows all of {', '.join(markers)}")
    xyz, t = xyz[first:last], t[first:last]
    if first or last < n:
        notes["frames_dropped"] = f"{first} at the start, {n - last} at the end"
    pos, xyzw = cluster_pose(xyz)
    return Poses(np.round(t * 1e9).astype(np.int64) + 1, pos, xyzw, notes)


def cluster_pose(xyz: Array) -> tuple[Array, Array]:
    """Pose of three markers per frame (F, 3 markers, 3): mean, and x along 1 -> 2, z normal
    to the three; quaternions x, y, z, w."""
    a, b, c = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    x = b - a
    z = np.cross(x, c - a)
    nx, nz = np.linalg.norm(x, axis=1), np.linalg.norm(z, axis=1)
    bad = (nx < 1e-9) | (nz < 1e-12)
    if bad.any():
        raise UnusableDemoError(
            f"the three markers are collinear or coincide in frame {int(np.argmax(bad))}"
        )
    x /= nx[:, None]
    z /= nz[:, None]
    y = np.cross(z, x)
    r = np.stack([x, y, z], axis=2)  # columns are the axes
    return xyz.mean(axis=1), _xyzw_from_matrix(r)


def _xyzw_from_matrix(r: Array) -> Array:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()  # type: ignore[no-any-return]


def open_bytes(data: bytes) -> IO[bytes]:
    return io.BytesIO(data)
