"""The studio's store: demonstrations, fitted models and the collaboration table in one folder.

Layout under ``root`` (default ``recordings/``)::

    <id>.mcap               one demonstration, exactly as uploaded or written by the studio
    <id>.meta.json          its summary (period estimated once, at insert; the file's SHA-256)
    models/<id>.json        a model, exactly ``Skill.to_dict()``
    models/<id>.meta.json   its summary (demo, options, metrics)
    collaboration.json      the state-to-action table
    index.json              every summary in one file, so listing reads one file
    .tmp/                   uploads being received (emptied at start)
    quarantine/             files that could not be read, kept for inspection

The folder is checked when the store opens (:mod:`app.store.layout`): a file where a
folder belongs, a folder where a file belongs and any symbolic link are moved aside as
``<name>.broken-<time>`` with a warning (listed in :attr:`DemoStore.repairs`), never followed
and never a reason to refuse to start. ``index.json`` is a cache of the sidecars
(:mod:`app.store.index`); every write is atomic (:mod:`app.store.atomic`) and ordered so that a
process killed at any point leaves the store consistent (:mod:`app.store.collection`). A full or
read-only disk raises :class:`StorageError` (the API answers 507) and leaves no partial entry.
Uploading bytes already stored answers with the stored demo instead of a copy
(``dedupe=True``). Ids are made here, never taken from user input as paths. One re-entrant lock
serialises changes: the simulator thread adds demos too.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import shutil
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from app.demo import Demonstration
from app.mcap import DemoFormatError, ReadLimits, read_demo, write_demo
from app.store.atomic import (
    atomic_write_bytes,
    fsync_dir,
    fsync_file,
    json_bytes,
    read_json,
)
from app.store.collection import Collection
from app.store.errors import DamagedFileError, NotFoundError, StorageError, storage_errors
from app.store.index import StoreIndex
from app.store.layout import Layout
from app.store.summaries import (
    demo_summary,
    model_summary_from_document,
    mtime_utc,
    new_id,
    utc_now,
    valid_demo_summary,
    valid_model_summary,
)
from app.store.table import TableStore, library_check

logger = logging.getLogger(__name__)

#: decoded demonstrations kept in memory (an upload is decoded to validate it; a fit follows)
CACHE_SIZE = 8
TMP_DIR = ".tmp"
QUARANTINE_DIR = "quarantine"
MODELS_DIR = "models"
_HASH_CHUNK = 1 << 20


def file_sha256(source: str | Path | bytes) -> str:
    """SHA-256 (hex) of ``source``'s bytes (a path is read in chunks)."""
    if isinstance(source, bytes):
        return hashlib.sha256(source).hexdigest()
    digest = hashlib.sha256()
    with open(source, "rb") as f:
        while chunk := f.read(_HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


class DemoStore:
    """Demonstrations, models and the collaboration table in one folder (thread-safe)."""

    def __init__(
        self,
        root: str | Path,
        *,
        table_check: Callable[[dict[str, Any]], object] | None = library_check,
    ) -> None:
        self.root = Path(root)
        self.models_dir = self.root / MODELS_DIR
        self.tmp_dir = self.root / TMP_DIR
        #: what the start-up check moved aside (also logged as warnings)
        self.repairs: list[str] = []
        self._lock = threading.RLock()
        self._cache: OrderedDict[str, Demonstration] = OrderedDict()
        quarantine = self.root / QUARANTINE_DIR
        self.demos = Collection(
            "demo",
            self.root,
            ".mcap",
            valid=valid_demo_summary,
            rebuild=self._demo_from_file,
            quarantine=quarantine,
        )
        self.models = Collection(
            "model",
            self.models_dir,
            ".json",
            valid=valid_model_summary,
            rebuild=self._model_from_file,
            quarantine=quarantine / MODELS_DIR,
        )
        self.index = StoreIndex(self.root / "index.json", ("demos", "models"))
        self.table = TableStore(self.root / "collaboration.json", self._lock, table_check)
        self.layout = Layout(
            folders=(self.models_dir, self.tmp_dir),
            optional_folders=(quarantine,),
            files=(self.index.path, self.table.path),
            scanned=(self.root, self.models_dir),
            tmp=self.tmp_dir,
        )
        self.root.mkdir(parents=True, exist_ok=True)
        self.check_layout()
        self.layout.clean_tmp()
        self._load_index()

    # ---------------------------------------------------------------------------- layout

    def check_layout(self) -> None:
        """Move aside what stands where the store needs its own folders and files (see
        :mod:`app.store.layout`); what was moved is added to :attr:`repairs`."""
        self.repairs += self.layout.check()

    def _ensure_folders(self) -> None:
        """Before a write: redo :meth:`check_layout` if a folder was replaced while running."""
        if not self.layout.intact():
            with self._lock:
                self.check_layout()

    # ---------------------------------------------------------------------------- index

    @property
    def index_path(self) -> Path:
        return self.index.path

    def _load_index(self) -> None:
        with self._lock:
            sections = self.index.read()
            if sections is not None:
                dropped = self.demos.adopt(sections["demos"]) + self.models.adopt(
                    sections["models"]
                )
                if dropped:
                    logger.warning(
                        "index %s: %d invalid entries, rebuilt from files", self.index.path, dropped
                    )
            else:
                self.demos.entries, self.models.entries = {}, {}
            for c in (self.demos, self.models):
                c.remove_orphan_sidecars()
            self._sync(force_write=sections is None)

    def _sync(self, *, force_write: bool = False) -> None:
        """Make the index name exactly the files on disk (cheap when it already does)."""
        if not (force_write or self.demos.stale() or self.models.stale()):
            return
        logger.info("index of %s is stale: rebuilding from the files", self.root)
        self.demos.sync()
        self.models.sync()
        try:
            self._write_index()
        except StorageError as exc:  # a read-only store still lists what it holds
            logger.warning("index not rewritten: %s", exc)

    def _write_index(self) -> None:
        self.index.write({"demos": self.demos.entries, "models": self.models.entries})

    def _demo_from_file(self, demo_id: str, path: Path) -> dict[str, Any] | None:
        """A file dropped in by hand: decode it once and keep its summary."""
        try:
            demo = read_demo(path)
        except (DemoFormatError, OSError) as exc:
            logger.warning("%s is no readable demonstration: %s", path, exc)
            return None
        summary = demo_summary(demo, demo_id, demo.name, path.stat().st_size, file_sha256(path))
        summary["created"] = mtime_utc(path.stat().st_mtime)
        return summary

    def _model_from_file(self, model_id: str, path: Path) -> dict[str, Any] | None:
        try:
            model = read_json(path)
        except (OSError, ValueError, RecursionError) as exc:
            logger.warning("%s is no readable model: %s", path, exc)
            return None
        summary = model_summary_from_document(model, model_id, mtime_utc(path.stat().st_mtime))
        if summary is not None:
            logger.warning("model %s had no summary: rebuilt from its file", model_id)
        return summary

    # ---------------------------------------------------------------------------- demos

    def demo_path(self, demo_id: str) -> Path:
        """Path of the stored MCAP file (``demo_id`` must be a store id, never a user path)."""
        return self.demos.path(demo_id)

    @contextlib.contextmanager
    def upload_file(self) -> Iterator[Path]:
        """A temporary (empty) file inside the store to stream an upload into; removed on exit
        unless :meth:`add_demo_file` moved it into place."""
        self._ensure_folders()
        with storage_errors("the upload"):
            fd, name = tempfile.mkstemp(dir=self.tmp_dir, suffix=".upload")
        os.close(fd)
        path = Path(name)
        try:
            yield path
        finally:
            with contextlib.suppress(OSError):
                path.unlink()

    def add_demo(self, demo: Demonstration, name: str | None = None) -> dict[str, Any]:
        """Store ``demo`` in the studio layout; return its summary."""
        buf = io.BytesIO()
        write_demo(demo, buf)
        data = buf.getvalue()
        demo_id = new_id()
        summary = demo_summary(
            demo, demo_id, name or demo.name, len(data), hashlib.sha256(data).hexdigest()
        )
        with self._lock, storage_errors(f"demo {summary['name']!r}"):
            self._commit_demo(demo_id, summary, demo, lambda p: atomic_write_bytes(p, data))
        logger.info("stored demo %s (%s, %d samples)", demo_id, summary["name"], demo.n_samples)
        return dict(summary)

    def find_identical(
        self, sha256: str, size: int, topic: str | None = None
    ) -> dict[str, Any] | None:
        """The stored demo whose file has exactly these bytes (and, when ``topic`` is given,
        reads that pose channel), or None. Entries stored before hashes were kept are hashed
        here when their size matches (and the hash is kept)."""
        with self._lock:
            for demo_id, s in sorted(self.demos.entries.items()):
                if s.get("size_bytes") != size or not self.demos.holds(demo_id):
                    continue
                if topic and s.get("topic") != topic:
                    continue
                known = s.get("sha256")
                if known is None:
                    with contextlib.suppress(OSError):
                        known = s["sha256"] = file_sha256(self.demos.path(demo_id))
                        with contextlib.suppress(OSError):
                            atomic_write_bytes(self.demos.sidecar(demo_id), json_bytes(s))
                            self._write_index()
                if known == sha256:
                    return dict(s)
            return None

    def add_demo_file(
        self,
        source: str | Path | bytes,
        name: str | None = None,
        topic: str | None = None,
        *,
        move: bool = False,
        default_name: str | None = None,
        limits: ReadLimits | None = None,
        check: Callable[[Demonstration], None] | None = None,
        dedupe: bool = False,
        sha256: str | None = None,
    ) -> dict[str, Any]:
        """Validate an MCAP file by reading it, then store it unchanged; return its summary.

        The name is ``name``, else the one recorded in the file, else ``default_name``, else
        the file's stem. ``move=True`` renames ``source`` (a path inside this store, see
        :meth:`upload_file`) instead of copying it. Raises
        :class:`~app.mcap.DemoFormatError` (a ValueError) and leaves the store unchanged
        when the file is no usable demonstration; ``limits`` bound the decoding work, and
        ``check`` (which raises ValueError) refuses a decoded demonstration before it is stored.
        With ``dedupe=True``, bytes already stored (read through the same ``topic``) are not
        stored again: the stored demo's summary comes back with ``"existing": True``.
        ``sha256``: the SHA-256 (hex) of ``source``'s bytes when the caller computed it while
        receiving them (else the file is read once more to hash it).
        """
        size = len(source) if isinstance(source, bytes) else Path(source).stat().st_size
        sha256 = sha256 or file_sha256(source)
        if dedupe:
            found = self.find_identical(sha256, size, topic)
            if found is not None:
                logger.info("upload identical to demo %s: not stored again", found["id"])
                return {**found, "existing": True}
        demo = read_demo(source, topic=topic, limits=limits)
        if check is not None:
            try:
                check(demo)
            except ValueError as exc:
                raise DemoFormatError(str(exc)) from exc
        demo_id = new_id()
        if default_name is None:
            default_name = "upload" if isinstance(source, bytes) or move else Path(source).stem
        label = name or (demo.name if demo.name != "demo" else default_name)
        summary = demo_summary(demo, demo_id, label, size, sha256)

        def put(path: Path) -> None:
            if isinstance(source, bytes):
                atomic_write_bytes(path, source)
            elif move:
                fsync_file(Path(source))
                os.replace(source, path)
                fsync_dir(self.root)
            else:
                self._ensure_folders()
                tmp = self.tmp_dir / f"{demo_id}.copy"
                try:
                    shutil.copyfile(source, tmp)
                    fsync_file(tmp)
                    os.replace(tmp, path)
                finally:
                    tmp.unlink(missing_ok=True)
                fsync_dir(self.root)

        with self._lock, storage_errors(f"demo {label!r}"):
            if dedupe:  # an identical upload may have landed while this one was decoded
                found = self.find_identical(sha256, size, topic)
                if found is not None:
                    return {**found, "existing": True}
            self._commit_demo(demo_id, summary, demo, put)
        logger.info("stored upload %s (%s, %s)", demo_id, label, summary["flavour"])
        return dict(summary)

    def _commit_demo(
        self,
        demo_id: str,
        summary: dict[str, Any],
        demo: Demonstration,
        put: Callable[[Path], None],
    ) -> None:
        """Sidecar, file and index; on any failure the file and sidecar go too."""
        self.demos.write(demo_id, summary, put)
        try:
            self._write_index()
        except BaseException:
            self.demos.discard(demo_id)
            raise
        self._remember(demo_id, demo)

    def _remember(self, demo_id: str, demo: Demonstration) -> None:
        self._cache[demo_id] = demo
        self._cache.move_to_end(demo_id)
        while len(self._cache) > CACHE_SIZE:
            self._cache.popitem(last=False)

    def list_demos(self) -> list[dict[str, Any]]:
        """Every demo summary, oldest first (from the index: no file is decoded)."""
        with self._lock:
            self._sync()
            return self.demos.listing()

    def get_demo(self, demo_id: str) -> dict[str, Any]:
        with self._lock:
            return self.demos.get(demo_id)

    def cached_demo(self, demo_id: str) -> Demonstration | None:
        """The decoded demonstration if it is held in memory (decoded when it was stored or
        last loaded), else None; nothing is read."""
        with self._lock:
            demo = self._cache.get(demo_id)
            if demo is not None:
                self._cache.move_to_end(demo_id)
            return demo

    def load_demo(self, demo_id: str) -> Demonstration:
        """The decoded demonstration (the pose topic chosen at insert)."""
        summary = self.get_demo(demo_id)
        with self._lock:
            cached = self._cache.get(demo_id)
            if cached is not None:
                self._cache.move_to_end(demo_id)
                return cached
        demo = read_demo(self.demo_path(demo_id), topic=summary.get("topic"))
        with self._lock:
            self._remember(demo_id, demo)
        return demo

    def delete_demo(self, demo_id: str) -> None:
        with self._lock, storage_errors(f"the deletion of demo {demo_id!r}"):
            self.demos.delete(demo_id)
            self._cache.pop(demo_id, None)
            self._write_index()
        logger.info("deleted demo %s", demo_id)

    # ---------------------------------------------------------------------------- models

    def model_path(self, model_id: str) -> Path:
        return self.models.path(model_id)

    def add_model(self, model: dict[str, Any], meta: dict[str, Any]) -> dict[str, Any]:
        """Store ``model`` (``Skill.to_dict()``) with its summary ``meta``; return the summary."""
        model_id = new_id()
        summary = {**meta, "id": model_id, "created": utc_now()}
        data = json_bytes(model, indent=None)
        with self._lock, storage_errors("the model"):
            self._ensure_folders()
            self.models.write(model_id, summary, lambda p: atomic_write_bytes(p, data))
            try:
                self._write_index()
            except BaseException:
                self.models.discard(model_id)
                raise
        logger.info("stored model %s", model_id)
        return dict(summary)

    def list_models(self) -> list[dict[str, Any]]:
        with self._lock:
            self._sync()
            return self.models.listing()

    def get_model_summary(self, model_id: str) -> dict[str, Any]:
        with self._lock:
            return self.models.get(model_id)

    def get_model(self, model_id: str) -> dict[str, Any]:
        """The model JSON (``Skill.to_dict()``) as stored."""
        self.get_model_summary(model_id)
        try:
            model = read_json(self.model_path(model_id))
        except FileNotFoundError:
            raise NotFoundError(f"model {model_id!r} not found") from None
        except (OSError, ValueError, RecursionError) as exc:
            raise DamagedFileError(
                f"model {model_id!r}: the stored file is damaged ({exc}); delete it and fit again"
            ) from None
        if not isinstance(model, dict):
            raise DamagedFileError(
                f"model {model_id!r}: the stored file holds {type(model).__name__}, not a model; "
                "delete it and fit again"
            )
        return model

    def delete_model(self, model_id: str) -> None:
        with self._lock, storage_errors(f"the deletion of model {model_id!r}"):
            self.models.delete(model_id)
            self._write_index()
        logger.info("deleted model %s", model_id)

    # ---------------------------------------------------------------------------- table

    @property
    def table_path(self) -> Path:
        return self.table.path

    def get_table(self) -> dict[str, Any] | None:
        """The stored collaboration table, or None when none was ever stored.

        Raises :class:`DamagedFileError` when the file is not a valid table (a PUT replaces it).
        """
        stored = self.table.get_with_etag()
        return None if stored is None else stored[0]

    def get_table_with_etag(self) -> tuple[dict[str, Any], str] | None:
        """The stored table and its ETag, or None when none was ever stored."""
        return self.table.get_with_etag()

    def table_etag(self, default: dict[str, Any]) -> str:
        """See :meth:`app.store.table.TableStore.etag`."""
        return self.table.etag(default)

    def put_table(
        self,
        table: dict[str, Any],
        *,
        if_match: str | None = None,
        default: dict[str, Any] | None = None,
    ) -> str:
        """See :meth:`app.store.table.TableStore.put`."""
        return self.table.put(table, if_match=if_match, default=default)
