"""The collaboration table: one JSON file with an ETag, replaced only through If-Match.

A stored table is checked on every read (``check`` raises ValueError for a table that parses
but is not valid): a damaged, invalid, linked or folder-shaped file answers
:class:`~app.store.DamagedFileError` naming the problem, and a PUT replaces it.
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.store.atomic import atomic_write_bytes, json_bytes, keep_aside
from app.store.errors import DamagedFileError, StaleWriteError, storage_errors

_REPLACE = "PUT a new table to replace it"


def table_etag(data: bytes) -> str:
    """The ETag of a stored table: a hash of its bytes, quoted as HTTP wants it."""
    return '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


def table_bytes(table: dict[str, Any]) -> bytes:
    return json_bytes(table)


def library_check(table: dict[str, Any]) -> None:
    """The library's own validation of a state-to-action table (ValueError names the row)."""
    from rpdmp.collaboration import CollaborationTable

    CollaborationTable.from_dict(table)


class TableStore:
    """The table at ``path`` (thread-safe through ``lock``, shared with the store)."""

    def __init__(
        self,
        path: Path,
        lock: threading.RLock,
        check: Callable[[dict[str, Any]], object] | None = library_check,
    ) -> None:
        self.path = path
        self._lock = lock
        self._check = check

    def _stored_bytes(self) -> bytes | None:
        """The file's bytes, None when there is none; DamagedFileError when it is no file."""
        if self.path.is_symlink():
            raise DamagedFileError(
                f"the stored collaboration table is a symbolic link (not followed); {_REPLACE}"
            )
        if self.path.is_dir():
            raise DamagedFileError(
                f"the stored collaboration table is a folder, not a file; {_REPLACE}"
            )
        try:
            return self.path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise DamagedFileError(
                f"the stored collaboration table cannot be read ({exc.strerror}); {_REPLACE}"
            ) from None

    def get_with_etag(self) -> tuple[dict[str, Any], str] | None:
        """The stored table and its ETag, or None when none was ever stored."""
        with self._lock:
            data = self._stored_bytes()
            if data is None:
                return None
            try:
                table = json.loads(data)
            except (ValueError, RecursionError) as exc:
                raise DamagedFileError(
                    f"the stored collaboration table is damaged ({exc}); {_REPLACE}"
                ) from None
            if not isinstance(table, dict):
                raise DamagedFileError(
                    f"the stored collaboration table is not a JSON object; {_REPLACE}"
                )
            if self._check is not None:
                try:
                    self._check(table)
                except (ValueError, TypeError, KeyError) as exc:
                    raise DamagedFileError(
                        f"the stored collaboration table is not a valid table ({exc}); {_REPLACE}"
                    ) from None
            return table, table_etag(data)

    def etag(self, default: dict[str, Any]) -> str:
        """The current table's ETag (of ``default`` when none is stored; of the damaged
        bytes when the file is damaged, so a PUT can still replace it)."""
        with self._lock:
            try:
                data = self._stored_bytes()
            except DamagedFileError:
                return table_etag(b"")
            return table_etag(table_bytes(default) if data is None else data)

    def put(
        self,
        table: dict[str, Any],
        *,
        if_match: str | None = None,
        default: dict[str, Any] | None = None,
    ) -> str:
        """Store ``table``; return its ETag. With ``if_match``, the write happens only if the
        current table (or ``default`` when none is stored) still has that ETag, else
        :class:`StaleWriteError`; ``*`` matches any stored table."""
        data = table_bytes(table)
        with self._lock:
            if if_match is not None:
                current = self.etag(default if default is not None else {})
                wanted = [t.strip() for t in if_match.split(",")]
                stored = self.path.exists() or self.path.is_symlink()
                if not (current in wanted or ("*" in wanted and stored)):
                    raise StaleWriteError(
                        f"the collaboration table changed since it was read (If-Match "
                        f"{if_match}, current ETag {current}): GET it again and reapply the edit"
                    )
            if self.path.is_dir() and not self.path.is_symlink():
                keep_aside(self.path, "a folder where the collaboration table belongs")
            with storage_errors("the collaboration table"):
                atomic_write_bytes(self.path, data)
            return table_etag(data)
