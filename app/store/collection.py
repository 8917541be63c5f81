"""One kind of stored item (demos, models) in one folder: ``<id><suffix>`` is the item and
``<id>.meta.json`` its summary (the sidecar).

Writing order makes a kill at any point recoverable: the sidecar first, then the item (the
commit point), then the index. A sidecar without its item is removed at the next start; an
item without an index entry is listed from its sidecar; an item without a valid sidecar is
rebuilt from the item file or quarantined (``quarantine/``), once.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.store.atomic import atomic_write_json, keep_aside, read_json
from app.store.errors import NotFoundError
from app.store.summaries import valid_id

logger = logging.getLogger(__name__)

SIDECAR = ".meta.json"

#: (id, item path) -> summary rebuilt from the item file, or None (then it is quarantined)
Rebuild = Callable[[str, Path], "dict[str, Any] | None"]
#: (summary, id) -> whether it is a summary of that item
Validate = Callable[[Any, str], bool]


class Collection:
    """The items of one kind and their summaries (the caller holds the store's lock)."""

    def __init__(
        self,
        kind: str,
        folder: Path,
        suffix: str,
        *,
        valid: Validate,
        rebuild: Rebuild,
        quarantine: Path,
    ) -> None:
        self.kind = kind
        self.folder = folder
        self.suffix = suffix
        self._valid = valid
        self._rebuild = rebuild
        self._quarantine_dir = quarantine
        self.entries: dict[str, dict[str, Any]] = {}

    # ------------------------------------------------------------------ paths
    def path(self, item_id: str) -> Path:
        """The item's file (``item_id`` must be a store id, never a user path)."""
        if not valid_id(item_id):
            raise NotFoundError(f"{self.kind} {item_id!r} not found")
        return self.folder / f"{item_id}{self.suffix}"

    def sidecar(self, item_id: str) -> Path:
        return self.folder / f"{item_id}{SIDECAR}"

    def ids_on_disk(self) -> set[str]:
        """Ids of the regular files holding items (symbolic links are never items)."""
        n = len(self.suffix)
        return {
            e.name[:-n]
            for e in os.scandir(self.folder)
            if e.name.endswith(self.suffix)
            and not e.name.endswith(SIDECAR)
            and valid_id(e.name[:-n])
            and e.is_file(follow_symlinks=False)
        }

    def holds(self, item_id: str) -> bool:
        """Whether the item's file is there as a regular file (not a link, not a folder)."""
        try:
            return self.path(item_id).is_file() and not self.path(item_id).is_symlink()
        except NotFoundError:
            return False

    # ------------------------------------------------------------------ index entries
    def adopt(self, entries: dict[str, Any]) -> int:
        """Take the valid entries of an index section; the number dropped (they are rebuilt
        from their files by :meth:`sync`)."""
        self.entries = {i: s for i, s in entries.items() if self._valid(s, i)}
        return len(entries) - len(self.entries)

    def stale(self) -> bool:
        return self.ids_on_disk() != set(self.entries)

    def sync(self) -> None:
        """Make the entries name exactly the items on disk."""
        on_disk = self.ids_on_disk()
        self.entries = {i: s for i, s in self.entries.items() if i in on_disk}
        for i in sorted(on_disk - set(self.entries)):
            summary = self.summary_from_files(i)
            if summary is not None:
                self.entries[i] = summary
        self.remove_orphan_sidecars()

    def remove_orphan_sidecars(self) -> None:
        """Sidecars whose item is gone (a write cut short, a file removed)."""
        for e in os.scandir(self.folder):
            if not e.name.endswith(SIDECAR):
                continue
            item = self.folder / (e.name[: -len(SIDECAR)] + self.suffix)
            if not item.exists():
                logger.info("removing orphan sidecar %s", e.path)
                with contextlib.suppress(OSError):
                    os.unlink(e.path)

    def summary_from_files(self, item_id: str) -> dict[str, Any] | None:
        """The item's sidecar when valid; else a summary rebuilt from the item (and written as
        its sidecar), or None when the item is quarantined."""
        sidecar = self.sidecar(item_id)
        if sidecar.exists():
            try:
                summary = read_json(sidecar)
            except (OSError, ValueError) as exc:
                summary, problem = None, f"unreadable: {exc}"
            else:
                problem = f"not a summary of this {self.kind}"
            if self._valid(summary, item_id):
                return dict(summary)
            keep_aside(sidecar, problem)
        path = self.path(item_id)
        try:
            rebuilt = self._rebuild(item_id, path)
        except Exception as exc:  # a file must never stop the store from opening
            logger.exception("reading %s failed", path)
            rebuilt, reason = None, f"{type(exc).__name__}: {exc}"
        else:
            reason = f"no {self.kind} could be read from it"
        if rebuilt is None:
            self.quarantine(path, reason)
            return None
        with contextlib.suppress(OSError):
            atomic_write_json(sidecar, rebuilt)
        return rebuilt

    def quarantine(self, path: Path, reason: str) -> None:
        """Move an unreadable item out of the listing, once (it stays for inspection)."""
        try:
            self._quarantine_dir.mkdir(parents=True, exist_ok=True)
            os.replace(path, self._quarantine_dir / path.name)
        except OSError as exc:
            logger.warning("cannot quarantine %s (%s): %s", path, reason, exc)
            return
        logger.warning("quarantined %s: %s", path, reason)

    # ------------------------------------------------------------------ changes
    def write(
        self, item_id: str, summary: dict[str, Any], put_item: Callable[[Path], None]
    ) -> None:
        """Sidecar, then the item (``put_item(path)`` writes it atomically); the entry is added.
        On any failure neither file stays behind."""
        sidecar, path = self.sidecar(item_id), self.path(item_id)
        try:
            atomic_write_json(sidecar, summary)
            put_item(path)
        except BaseException:
            self.discard(item_id)
            raise
        self.entries[item_id] = summary

    def discard(self, item_id: str) -> None:
        """Remove an item and its sidecar (a write that could not be committed)."""
        self.path(item_id).unlink(missing_ok=True)
        self.sidecar(item_id).unlink(missing_ok=True)
        self.entries.pop(item_id, None)

    def get(self, item_id: str) -> dict[str, Any]:
        summary = self.entries.get(item_id)
        if summary is None or not self.holds(item_id):
            raise NotFoundError(f"{self.kind} {item_id!r} not found")
        return dict(summary)

    def listing(self) -> list[dict[str, Any]]:
        """Every summary, oldest first."""
        return sorted(
            (dict(s) for s in self.entries.values()), key=lambda s: (s["created"], s["id"])
        )

    def delete(self, item_id: str) -> None:
        self.get(item_id)
        self.path(item_id).unlink(missing_ok=True)
        self.sidecar(item_id).unlink(missing_ok=True)
        self.entries.pop(item_id, None)
