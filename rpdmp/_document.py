"""The header every JSON document of the library carries: a format name and a version."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def check_header(d: Any, fmt: str, version: int) -> Mapping[str, Any]:
    """Return ``d`` if it is a mapping with ``format == fmt`` and ``version == version``.

    Raises ValueError naming the field otherwise.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"d: expected a dict, got {type(d).__name__}")
    if d.get("format") != fmt:
        raise ValueError(f"format: expected {fmt!r}, got {d.get('format')!r}")
    if d.get("version") != version:
        raise ValueError(
            f"version: unsupported version {d.get('version')!r} (this library reads {version})"
        )
    return d
