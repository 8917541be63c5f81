"""The demo store: MCAP files, fitted models and the collaboration table on disk.

:class:`DemoStore` (``app.store.demo_store``) is the one entry point; it composes the index
(:mod:`app.store.index`), one :class:`~app.store.collection.Collection` for demos and one for
models, the table store (:mod:`app.store.table`) and the atomic-file helpers
(:mod:`app.store.atomic`); :mod:`app.store.layout` checks the folder before use. The layout on
disk is described in :mod:`app.store.demo_store`.
"""

from app.store.atomic import atomic_write_bytes, atomic_write_json, keep_aside
from app.store.collection import Collection
from app.store.demo_store import CACHE_SIZE, QUARANTINE_DIR, TMP_DIR, DemoStore, file_sha256
from app.store.errors import (
    DamagedFileError,
    NotFoundError,
    StaleWriteError,
    StorageError,
    disk_refusal,
    storage_errors,
)
from app.store.index import INDEX_VERSION, StoreIndex
from app.store.summaries import (
    ID_PATTERN,
    DemoSummary,
    demo_summary,
    estimate_demo_period,
    new_id,
    utc_now,
    valid_demo_summary,
    valid_id,
    valid_model_summary,
)
from app.store.table import TableStore, table_etag

__all__ = [
    "CACHE_SIZE",
    "ID_PATTERN",
    "INDEX_VERSION",
    "QUARANTINE_DIR",
    "TMP_DIR",
    "Collection",
    "DamagedFileError",
    "DemoStore",
    "DemoSummary",
    "NotFoundError",
    "StaleWriteError",
    "StorageError",
    "StoreIndex",
    "TableStore",
    "atomic_write_bytes",
    "atomic_write_json",
    "demo_summary",
    "disk_refusal",
    "estimate_demo_period",
    "file_sha256",
    "keep_aside",
    "new_id",
    "storage_errors",
    "table_etag",
    "utc_now",
    "valid_demo_summary",
    "valid_id",
    "valid_model_summary",
]
