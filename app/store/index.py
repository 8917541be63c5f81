"""``index.json``: every summary in one file, so a listing reads one file.

The index is a cache of the sidecars: when it is missing, unreadable or not an index, it is
kept aside and the collections rebuild it from their files.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from app.store.atomic import atomic_write_json, keep_aside, read_json

logger = logging.getLogger(__name__)

INDEX_VERSION = 1


class StoreIndex:
    """The index file of a store holding the named ``sections`` (``demos``, ``models``)."""

    def __init__(self, path: Path, sections: tuple[str, ...]) -> None:
        self.path = path
        self.sections = sections

    def read(self) -> dict[str, dict[str, Any]] | None:
        """Each section's entries (not yet validated), or None when there is no usable index
        (a damaged one is kept aside)."""
        try:
            index = read_json(self.path)
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            keep_aside(self.path, f"unreadable: {exc}")
            return None
        problem = self._problem(index)
        if problem is not None:
            keep_aside(self.path, problem)
            return None
        return {name: index[name] for name in self.sections}

    def _problem(self, index: Any) -> str | None:
        if not isinstance(index, dict):
            return f"expected an object, got {type(index).__name__}"
        if index.get("version") != INDEX_VERSION:
            return f"index version {index.get('version')!r}, expected {INDEX_VERSION}"
        if not all(isinstance(index.get(name), dict) for name in self.sections):
            return " and ".join(repr(s) for s in self.sections) + " must be objects"
        return None

    def write(self, entries: dict[str, dict[str, Any]]) -> None:
        atomic_write_json(self.path, {"version": INDEX_VERSION, **entries})
