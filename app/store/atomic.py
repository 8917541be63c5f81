"""Files written whole or not at all: a temporary file, fsynced, renamed over the target.

A process killed mid-write leaves either the old file or the new one (and at worst a hidden
``.<name>.<random>.tmp`` that the store removes at start). A damaged file is never deleted:
:func:`keep_aside` renames it to ``<name>.broken-<time>`` for inspection.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from app.store.errors import storage_errors

logger = logging.getLogger(__name__)


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (where the file system lets a folder be fsynced)."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def fsync_file(path: Path) -> None:
    with open(path, "rb+") as f:
        os.fsync(f.fileno())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsync and rename.

    A refusing disk raises :class:`~app.store.StorageError` and leaves ``path`` as it was."""
    with storage_errors(path.name):
        _atomic_write_bytes(path, data)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_dir(path.parent)


def json_bytes(obj: Any, *, indent: int | None = 1) -> bytes:
    return json.dumps(obj, indent=indent, allow_nan=False).encode()


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, json_bytes(obj))


def read_json(path: Path) -> Any:
    """The JSON in ``path``; ValueError when it is not JSON (OSError when unreadable)."""
    return json.loads(path.read_bytes())


def keep_aside(path: Path, reason: str) -> Path | None:
    """Rename a damaged file (or a file or folder where it does not belong) to
    ``<name>.broken-<time>``, with a warning; the new path, or None when it cannot be moved."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S%f")
    aside = path.with_name(f"{path.name}.broken-{stamp}")
    try:
        os.replace(path, aside)
    except OSError as exc:
        logger.warning("%s: %s; it could not be kept aside: %s", path, reason, exc)
        return None
    logger.warning("%s: %s; kept aside as %s", path, reason, aside.name)
    return aside
