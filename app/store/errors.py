"""What the store raises: each a domain error the API maps to one status (``app/api/errors.py``)."""

from __future__ import annotations

import contextlib
import errno
import os
from collections.abc import Iterator


class NotFoundError(LookupError):
    """No demo or model with that id; ``str(err)`` is the user-facing message."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "not found"


class StorageError(OSError):
    """The store cannot write (disk full, read-only, no permission); nothing was changed."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "the store cannot write"


class DamagedFileError(Exception):
    """A stored file (model, collaboration table) is unreadable; the message names it."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "a stored file is damaged"


class StaleWriteError(Exception):
    """A write conditioned on an ETag that is no longer current (``If-Match``)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "stale write"


#: errno values that mean the disk refuses writes, not a bug
DISK_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}
)


def disk_refusal(exc: BaseException) -> bool:
    """Whether ``exc`` (or what caused it) is a disk refusing a write."""
    seen: BaseException | None = exc
    for _ in range(8):  # a short chain: the cause of the cause ...
        if seen is None:
            return False
        if isinstance(seen, OSError) and seen.errno in DISK_ERRNOS:
            return True
        seen = seen.__cause__ or seen.__context__
    return False


@contextlib.contextmanager
def storage_errors(what: str) -> Iterator[None]:
    """Turn a refusing disk into :class:`StorageError` naming ``what`` was being written."""
    try:
        yield
    except StorageError:
        raise
    except OSError as exc:
        if exc.errno not in DISK_ERRNOS:
            raise
        reason = os.strerror(exc.errno) if exc.errno is not None else str(exc)
        raise StorageError(f"cannot store {what}: {reason} (nothing was changed)") from exc
