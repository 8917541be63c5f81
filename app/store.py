"""The demonstration store: MCAP files, fitted models and the collaboration table on disk.

Layout under ``root`` (default ``recordings/``)::

    <id>.mcap               one demonstration, exactly as uploaded or written by the studio
    <id>.meta.json          its summary (period estimated once, at insert)
    models/<id>.json        a model, exactly ``Skill.to_dict()``
    models/<id>.meta.json   its summary (demo, options, metrics)
    collaboration.json      the state-to-action table
    index.json              every summary in one file, so listing reads one file

``index.json`` is a cache: when it is missing, unreadable or names other files than the folder
holds, it is rebuilt from the sidecars (and, for an MCAP file dropped in by hand, from the file).
Every index entry and sidecar is validated on read; a damaged index or sidecar is kept aside as
``<name>.broken-<time>`` (with a warning) and rebuilt, never a reason to refuse to start. A
``.mcap`` file that cannot be read is moved to ``quarantine/`` once, with a warning, instead of
being decoded again at every listing. A full or read-only disk raises :class:`StorageError`
(the API answers 507) and leaves no partial entry behind. The collaboration table carries an
ETag (:func:`table_etag`); ``put_table(..., if_match=...)`` refuses a stale write with
:class:`StaleWriteError` (412).
Every write goes to a temporary file that is fsynced and renamed over the target, so a process
killed mid-write leaves either the old state or the new one; temporary files never end in
``.mcap`` and are removed at start-up. Ids are made here, never taken from user input as paths.
One re-entrant lock serialises changes: the simulator thread adds demos too.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import logging
import os
import re
import secrets
import shutil
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from app.demo import Demonstration
from app.mcap import DemoFormatError, ReadLimits, read_demo, write_demo

logger = logging.getLogger(__name__)

INDEX_VERSION = 1
ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
#: decoded demonstrations kept in memory (an upload is decoded to validate it; a fit follows)
CACHE_SIZE = 8
TMP_DIR = ".tmp"
QUARANTINE_DIR = "quarantine"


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
_DISK_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EIO}


@contextlib.contextmanager
def storage_errors(what: str) -> Iterator[None]:
    """Turn a refusing disk into :class:`StorageError` naming ``what`` was being written."""
    try:
        yield
    except StorageError:
        raise
    except OSError as exc:
        if exc.errno not in _DISK_ERRNOS:
            raise
        reason = os.strerror(exc.errno) if exc.errno is not None else str(exc)
        raise StorageError(f"cannot store {what}: {reason} (nothing was changed)") from exc


def table_etag(data: bytes) -> str:
    """The ETag of a stored table: a hash of its bytes, quoted as HTTP wants it."""
    return '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


def _is_text(v: Any) -> bool:
    return isinstance(v, str)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v == v


def valid_demo_summary(summary: Any, demo_id: str) -> bool:
    """Whether ``summary`` is a demo summary the API can serve for ``demo_id``."""
    if not isinstance(summary, dict) or summary.get("id") != demo_id:
        return False
    checks = {
        "name": _is_text,
        "created": _is_text,
        "duration_s": _is_number,
        "n_samples": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
        "channels": lambda v: isinstance(v, list) and all(isinstance(c, str) for c in v),
        "period_s": lambda v: v is None or (_is_number(v) and v > 0),
        "n_cycles": lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)),
        "source": _is_text,
        "flavour": _is_text,
        "topic": _is_text,
        "pose_topics": lambda v: isinstance(v, list) and all(isinstance(c, str) for c in v),
        "robot": _is_text,
        "scene": _is_text,
        "size_bytes": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
        "span": lambda v: (
            v is None
            or (isinstance(v, dict) and all(_is_number(v.get(k)) for k in ("start_s", "end_s")))
        ),
        "period_verified": lambda v: v is None or isinstance(v, bool),
    }
    optional = {
        "n_cycles",
        "pose_topics",
        "robot",
        "scene",
        "size_bytes",
        "span",
        "period_verified",
    }
    for key, ok in checks.items():
        if key not in summary:
            if key in optional:
                continue
            return False
        if not ok(summary[key]):
            return False
    return True


def valid_model_summary(summary: Any, model_id: str) -> bool:
    """Whether ``summary`` is a model summary (an id and a creation time; the rest is free)."""
    return (
        isinstance(summary, dict)
        and summary.get("id") == model_id
        and isinstance(summary.get("created"), str)
    )


def _read_json(path: Path) -> Any:
    """The JSON in ``path``; ValueError when it is not JSON (OSError when unreadable)."""
    return json.loads(path.read_bytes())


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def new_id() -> str:
    """A fresh id: creation time (sortable) plus random hex."""
    return datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S") + "-" + secrets.token_hex(4)


def valid_id(item_id: str) -> bool:
    return bool(ID_PATTERN.match(item_id))


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every file system lets a directory be fsynced
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsync and rename."""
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
    _fsync_dir(path.parent)


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=1, allow_nan=False).encode())


def estimate_demo_period(demo: Demonstration) -> float | None:
    """The demo's period (s) as a fit would find it (same channels and rules), or None."""
    from app.fitting import demo_period

    return demo_period(demo)["period_s"]  # type: ignore[no-any-return]


def demo_summary(demo: Demonstration, demo_id: str, name: str, size: int) -> dict[str, Any]:
    """The summary stored in the index for ``demo`` (period estimated here, once)."""
    from app.fitting import demo_period

    found = demo_period(demo)
    meta = demo.metadata
    return {
        "id": demo_id,
        "name": name,
        "created": utc_now(),
        "duration_s": demo.duration_s,
        "n_samples": demo.n_samples,
        "channels": demo.channels,
        "period_s": found["period_s"],
        "n_cycles": found["n_cycles"],
        "span": found["span"],
        "period_verified": found["period_verified"],
        "source": demo.source,
        "flavour": meta.get("flavour", "json"),
        "topic": meta.get("topic", "/ee_pose"),
        "pose_topics": [s for s in meta.get("pose_topics", "/ee_pose").split(",") if s],
        "robot": demo.robot,
        "scene": demo.scene,
        "size_bytes": size,
    }


class DemoStore:
    """Demonstrations, models and the collaboration table in one folder (thread-safe)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.models_dir = self.root / "models"
        self.tmp_dir = self.root / TMP_DIR
        for d in (self.root, self.models_dir, self.tmp_dir):
            d.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._cache: OrderedDict[str, Demonstration] = OrderedDict()
        self._demos: dict[str, dict[str, Any]] = {}
        self._models: dict[str, dict[str, Any]] = {}
        self._clean_tmp()
        self._load_index()

    # ---------------------------------------------------------------------------- index

    @property
    def index_path(self) -> Path:
        return self.root / "index.json"

    def _clean_tmp(self) -> None:
        for p in [
            *self.tmp_dir.iterdir(),
            *self.root.glob(".*.tmp"),
            *self.models_dir.glob(".*.tmp"),
        ]:
            with contextlib.suppress(OSError):
                p.unlink()

    def _ids_on_disk(self) -> tuple[set[str], set[str]]:
        demos = {
            e.name[:-5]
            for e in os.scandir(self.root)
            if e.name.endswith(".mcap") and valid_id(e.name[:-5]) and e.is_file()
        }
        models = {
            e.name[:-5]
            for e in os.scandir(self.models_dir)
            if e.name.endswith(".json")
            and not e.name.endswith(".meta.json")
            and valid_id(e.name[:-5])
        }
        return demos, models

    def _keep_aside(self, path: Path, reason: str) -> None:
        """Rename a damaged file to ``<name>.broken-<time>`` (kept for inspection), warn."""
        stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S%f")
        aside = path.with_name(f"{path.name}.broken-{stamp}")
        try:
            os.replace(path, aside)
        except OSError as exc:
            logger.warning("%s is damaged (%s) and could not be kept aside: %s", path, reason, exc)
            return
        logger.warning("%s is damaged (%s): kept aside as %s, rebuilding", path, reason, aside)

    def _load_index(self) -> None:
        with self._lock:
            self._demos, self._models = {}, {}
            try:
                index = _read_json(self.index_path)
            except FileNotFoundError:
                index = None
            except (OSError, ValueError) as exc:
                self._keep_aside(self.index_path, f"unreadable: {exc}")
                index = None
            if index is not None:
                problem = self._take_index(index)
                if problem is not None:
                    self._keep_aside(self.index_path, problem)
                    self._demos, self._models = {}, {}
            self._remove_orphan_sidecars()
            self._sync(force_write=index is None)

    def _take_index(self, index: Any) -> str | None:
        """Adopt the valid entries of ``index``; the problem when it is not an index at all.
        Invalid entries are dropped here and rebuilt by :meth:`_sync` from their files."""
        if not isinstance(index, dict):
            return f"expected an object, got {type(index).__name__}"
        if index.get("version") != INDEX_VERSION:
            return f"index version {index.get('version')!r}, expected {INDEX_VERSION}"
        demos, models = index.get("demos"), index.get("models")
        if not isinstance(demos, dict) or not isinstance(models, dict):
            return "'demos' and 'models' must be objects"
        self._demos = {i: s for i, s in demos.items() if valid_demo_summary(s, i)}
        self._models = {i: s for i, s in models.items() if valid_model_summary(s, i)}
        dropped = (len(demos) - len(self._demos)) + (len(models) - len(self._models))
        if dropped:
            logger.warning(
                "index %s: %d invalid entries, rebuilt from files", self.index_path, dropped
            )
        return None

    def _sync(self, *, force_write: bool = False) -> None:
        """Make the index name exactly the files on disk (cheap when it already does)."""
        demo_ids, model_ids = self._ids_on_disk()
        if demo_ids == set(self._demos) and model_ids == set(self._models) and not force_write:
            return
        logger.info("index of %s is stale: rebuilding from the files", self.root)
        self._demos = {i: s for i, s in self._demos.items() if i in demo_ids}
        for i in sorted(demo_ids - set(self._demos)):
            summary = self._summary_from_files(i)
            if summary is not None:
                self._demos[i] = summary
        self._models = {i: s for i, s in self._models.items() if i in model_ids}
        for i in sorted(model_ids - set(self._models)):
            self._models[i] = self._model_summary_from_files(i)
        self._remove_orphan_sidecars()
        try:
            self._write_index()
        except StorageError as exc:  # a read-only store still lists what it holds
            logger.warning("index not rewritten: %s", exc)

    def _remove_orphan_sidecars(self) -> None:
        """Sidecars whose MCAP or model file is gone (a write cut short, a file removed)."""
        for folder, suffix in ((self.root, ".mcap"), (self.models_dir, ".json")):
            for e in os.scandir(folder):
                if not e.name.endswith(".meta.json"):
                    continue
                item = e.name[: -len(".meta.json")]
                if not os.path.exists(os.path.join(folder, item + suffix)):
                    logger.info("removing orphan sidecar %s", e.path)
                    with contextlib.suppress(OSError):
                        os.unlink(e.path)

    def _summary_from_files(self, demo_id: str) -> dict[str, Any] | None:
        sidecar = self.root / f"{demo_id}.meta.json"
        if sidecar.exists():
            try:
                summary = _read_json(sidecar)
            except (OSError, ValueError) as exc:
                summary, problem = None, f"unreadable: {exc}"
            else:
                problem = "not a summary of this demo"
            if valid_demo_summary(summary, demo_id):
                return dict(summary)
            self._keep_aside(sidecar, problem)
        path = self.demo_path(demo_id)
        try:  # a file dropped in by hand: decode it once and keep its summary
            demo = read_demo(path)
        except (DemoFormatError, OSError) as exc:
            self._quarantine(path, str(exc))
            return None
        except Exception as exc:  # a file must never stop the store from opening
            logger.exception("decoding %s failed", path)
            self._quarantine(path, f"{type(exc).__name__}: {exc}")
            return None
        summary = demo_summary(demo, demo_id, demo.name, path.stat().st_size)
        created = datetime.fromtimestamp(path.stat().st_mtime, timezone.utc)
        summary["created"] = created.isoformat(timespec="milliseconds").replace("+00:00", "Z")
        try:
            atomic_write_json(sidecar, summary)
        except StorageError as exc:
            logger.warning("sidecar of %s not written: %s", demo_id, exc)
        return summary

    def _quarantine(self, path: Path, reason: str) -> None:
        """Move an unreadable MCAP file out of the listing, once (it stays for inspection)."""
        folder = self.root / QUARANTINE_DIR
        try:
            folder.mkdir(exist_ok=True)
            os.replace(path, folder / path.name)
        except OSError as exc:
            logger.warning("cannot quarantine %s (%s): %s", path, reason, exc)
            return
        logger.warning("quarantined %s: %s", path, reason)

    def _model_summary_from_files(self, model_id: str) -> dict[str, Any]:
        sidecar = self.models_dir / f"{model_id}.meta.json"
        if sidecar.exists():
            try:
                summary = _read_json(sidecar)
            except (OSError, ValueError) as exc:
                summary, problem = None, f"unreadable: {exc}"
            else:
                problem = "not a summary of this model"
            if valid_model_summary(summary, model_id):
                return dict(summary)
            self._keep_aside(sidecar, problem)
        path = self.models_dir / f"{model_id}.json"
        created = datetime.fromtimestamp(path.stat().st_mtime, timezone.utc)
        return {
            "id": model_id,
            "created": created.isoformat(timespec="milliseconds").replace("+00:00", "Z"),
        }

    def _write_index(self) -> None:
        atomic_write_json(
            self.index_path,
            {"version": INDEX_VERSION, "demos": self._demos, "models": self._models},
        )

    # ---------------------------------------------------------------------------- demos

    def demo_path(self, demo_id: str) -> Path:
        """Path of the stored MCAP file (``demo_id`` must be a store id, never a user path)."""
        if not valid_id(demo_id):
            raise NotFoundError(f"demo {demo_id!r} not found")
        return self.root / f"{demo_id}.mcap"

    @contextlib.contextmanager
    def upload_file(self) -> Iterator[Path]:
        """A temporary (empty) file inside the store to stream an upload into; removed on exit
        unless :meth:`add_demo_file` moved it into place."""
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
        summary = demo_summary(demo, demo_id, name or demo.name, len(data))
        with self._lock, storage_errors(f"demo {summary['name']!r}"):
            atomic_write_bytes(self.demo_path(demo_id), data)
            self._commit_demo(demo_id, summary, demo)
        logger.info("stored demo %s (%s, %d samples)", demo_id, summary["name"], demo.n_samples)
        return dict(summary)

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
    ) -> dict[str, Any]:
        """Validate an MCAP file by reading it, then store it unchanged; return its summary.

        The name is ``name``, else the one recorded in the file, else ``default_name``, else
        the file's stem. ``move=True`` renames ``source`` (a path inside this store, see
        :meth:`upload_file`) instead of copying it. Raises
        :class:`~app.mcap.DemoFormatError` (a ValueError) and leaves the store unchanged
        when the file is no usable demonstration; ``limits`` bound the decoding work, and
        ``check`` (which raises ValueError) refuses a decoded demonstration before it is stored.
        """
        demo = read_demo(source, topic=topic, limits=limits)
        if check is not None:
            try:
                check(demo)
            except ValueError as exc:
                raise DemoFormatError(str(exc)) from exc
        demo_id = new_id()
        path = self.demo_path(demo_id)
        if isinstance(source, bytes):
            size = len(source)
        else:
            size = Path(source).stat().st_size
        if default_name is None:
            default_name = "upload" if isinstance(source, bytes) or move else Path(source).stem
        label = name or (demo.name if demo.name != "demo" else default_name)
        summary = demo_summary(demo, demo_id, label, size)
        with self._lock, storage_errors(f"demo {label!r}"):
            try:
                if isinstance(source, bytes):
                    atomic_write_bytes(path, source)
                elif move:
                    with open(source, "rb+") as f:
                        os.fsync(f.fileno())
                    os.replace(source, path)
                    _fsync_dir(self.root)
                else:
                    tmp = self.tmp_dir / f"{demo_id}.copy"
                    try:
                        shutil.copyfile(source, tmp)
                        with open(tmp, "rb+") as f:
                            os.fsync(f.fileno())
                        os.replace(tmp, path)
                    finally:
                        tmp.unlink(missing_ok=True)
                    _fsync_dir(self.root)
            except BaseException:
                path.unlink(missing_ok=True)
                raise
            self._commit_demo(demo_id, summary, demo)
        logger.info("stored upload %s (%s, %s)", demo_id, label, summary["flavour"])
        return dict(summary)

    def _commit_demo(self, demo_id: str, summary: dict[str, Any], demo: Demonstration) -> None:
        """Sidecar and index for a stored file; on any failure the file and sidecar go too."""
        sidecar = self.root / f"{demo_id}.meta.json"
        try:
            atomic_write_json(sidecar, summary)
            self._demos[demo_id] = summary
            self._write_index()
        except BaseException:
            self.demo_path(demo_id).unlink(missing_ok=True)
            sidecar.unlink(missing_ok=True)
            self._demos.pop(demo_id, None)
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
            return sorted(
                (dict(s) for s in self._demos.values()), key=lambda s: (s["created"], s["id"])
            )

    def get_demo(self, demo_id: str) -> dict[str, Any]:
        with self._lock:
            summary = self._demos.get(demo_id)
            if summary is None or not self.demo_path(demo_id).exists():
                raise NotFoundError(f"demo {demo_id!r} not found")
            return dict(summary)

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
            self.get_demo(demo_id)
            self.demo_path(demo_id).unlink(missing_ok=True)
            (self.root / f"{demo_id}.meta.json").unlink(missing_ok=True)
            self._demos.pop(demo_id, None)
            self._cache.pop(demo_id, None)
            self._write_index()
        logger.info("deleted demo %s", demo_id)

    # ---------------------------------------------------------------------------- models

    def model_path(self, model_id: str) -> Path:
        if not valid_id(model_id):
            raise NotFoundError(f"model {model_id!r} not found")
        return self.models_dir / f"{model_id}.json"

    def add_model(self, model: dict[str, Any], meta: dict[str, Any]) -> dict[str, Any]:
        """Store ``model`` (``Skill.to_dict()``) with its summary ``meta``; return the summary."""
        model_id = new_id()
        summary = {**meta, "id": model_id, "created": utc_now()}
        data = json.dumps(model, allow_nan=False).encode()
        with self._lock, storage_errors("the model"):
            path = self.model_path(model_id)
            sidecar = self.models_dir / f"{model_id}.meta.json"
            atomic_write_bytes(path, data)
            try:
                atomic_write_json(sidecar, summary)
                self._models[model_id] = summary
                self._write_index()
            except BaseException:
                path.unlink(missing_ok=True)
                sidecar.unlink(missing_ok=True)
                self._models.pop(model_id, None)
                raise
        logger.info("stored model %s", model_id)
        return dict(summary)

    def list_models(self) -> list[dict[str, Any]]:
        with self._lock:
            self._sync()
            return sorted(
                (dict(s) for s in self._models.values()), key=lambda s: (s["created"], s["id"])
            )

    def get_model_summary(self, model_id: str) -> dict[str, Any]:
        with self._lock:
            summary = self._models.get(model_id)
            if summary is None or not self.model_path(model_id).exists():
                raise NotFoundError(f"model {model_id!r} not found")
            return dict(summary)

    def get_model(self, model_id: str) -> dict[str, Any]:
        """The model JSON (``Skill.to_dict()``) as stored."""
        self.get_model_summary(model_id)
        try:
            model = _read_json(self.model_path(model_id))
        except FileNotFoundError:
            raise NotFoundError(f"model {model_id!r} not found") from None
        except (OSError, ValueError) as exc:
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
            self.get_model_summary(model_id)
            self.model_path(model_id).unlink(missing_ok=True)
            (self.models_dir / f"{model_id}.meta.json").unlink(missing_ok=True)
            self._models.pop(model_id, None)
            self._write_index()
        logger.info("deleted model %s", model_id)

    # ---------------------------------------------------------------------------- table

    @property
    def table_path(self) -> Path:
        return self.root / "collaboration.json"

    def get_table(self) -> dict[str, Any] | None:
        """The stored collaboration table, or None when none was ever stored.

        Raises :class:`DamagedFileError` when the file is not a JSON object (a PUT replaces it).
        """
        stored = self.get_table_with_etag()
        return None if stored is None else stored[0]

    def get_table_with_etag(self) -> tuple[dict[str, Any], str] | None:
        """The stored table and its ETag, or None when none was ever stored."""
        with self._lock:
            try:
                data = self.table_path.read_bytes()
            except FileNotFoundError:
                return None
            try:
                table = json.loads(data)
            except ValueError as exc:
                raise DamagedFileError(
                    f"the stored collaboration table is damaged ({exc}); PUT a new table to "
                    "replace it"
                ) from None
            if not isinstance(table, dict):
                raise DamagedFileError(
                    "the stored collaboration table is not a JSON object; PUT a new table to "
                    "replace it"
                )
            return table, table_etag(data)

    def table_etag(self, default: dict[str, Any]) -> str:
        """The current table's ETag (of ``default`` when none is stored; of the damaged
        bytes when the file is damaged, so a PUT can still replace it)."""
        with self._lock:
            try:
                return table_etag(self.table_path.read_bytes())
            except FileNotFoundError:
                return table_etag(_table_bytes(default))

    def put_table(
        self,
        table: dict[str, Any],
        *,
        if_match: str | None = None,
        default: dict[str, Any] | None = None,
    ) -> str:
        """Store ``table``; return its ETag. With ``if_match``, the write happens only if the
        current table (or ``default`` when none is stored) still has that ETag, else
        :class:`StaleWriteError`; ``*`` matches any stored table."""
        data = _table_bytes(table)
        with self._lock:
            if if_match is not None:
                current = self.table_etag(default if default is not None else {})
                wanted = [t.strip() for t in if_match.split(",")]
                stored = self.table_path.exists()
                if not (current in wanted or ("*" in wanted and stored)):
                    raise StaleWriteError(
                        f"the collaboration table changed since it was read (If-Match "
                        f"{if_match}, current ETag {current}): GET it again and reapply the edit"
                    )
            with storage_errors("the collaboration table"):
                atomic_write_bytes(self.table_path, data)
            return table_etag(data)


def _table_bytes(table: dict[str, Any]) -> bytes:
    return json.dumps(table, indent=1, allow_nan=False).encode()
