"""The store's folder checked before use: what stands where the store needs its own folders
and files is moved aside (``<name>.broken-<time>``, with a warning), never followed.

- a file or a symbolic link where a folder belongs (``models/``, ``.tmp/``, ``quarantine/``);
- a folder where a file belongs (``index.json``, ``collaboration.json``);
- every symbolic link among the stored files, so a link out of the data folder is never
  followed or served;
- leftovers of writes cut short (hidden ``.<name>.<random>.tmp`` files, ``.tmp/`` contents).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path

from app.store.atomic import keep_aside


@dataclass(frozen=True)
class Layout:
    """Where a store keeps what: ``folders`` it creates, ``files`` it owns at the top, and the
    ``scanned`` folders whose entries are stored items (no link allowed among them)."""

    folders: tuple[Path, ...]
    optional_folders: tuple[Path, ...]
    files: tuple[Path, ...]
    scanned: tuple[Path, ...]
    tmp: Path

    def check(self) -> list[str]:
        """Move aside whatever is in the way, create the folders; what was moved, in words."""
        repairs: list[str] = []

        def move(path: Path, reason: str) -> None:
            aside = keep_aside(path, reason)
            repairs.append(f"{path.name}: {reason}" + (f" (now {aside.name})" if aside else ""))

        for folder in (*self.folders, *self.optional_folders):
            if folder.is_symlink():
                move(folder, f"a symbolic link (to {os.readlink(folder)}) where a folder belongs")
            elif folder.exists() and not folder.is_dir():
                move(folder, "a file where the store's folder belongs")
        for folder in self.folders:
            folder.mkdir(exist_ok=True)
        for path in self.files:
            if path.is_dir() and not path.is_symlink():
                move(path, "a folder where the store's file belongs")
        for folder in self.scanned:
            for e in os.scandir(folder):
                if e.is_symlink():
                    move(Path(e.path), f"a symbolic link (to {os.readlink(e.path)}), not followed")
        return repairs

    def intact(self) -> bool:
        """Whether the folders are still folders (cheap: checked before each write)."""
        return all(f.is_dir() and not f.is_symlink() for f in self.folders)

    def clean_tmp(self) -> None:
        """Remove what writes cut short left behind (never a stored file: those never end in
        ``.tmp`` and never live in ``.tmp/``)."""
        leftovers = [*self.tmp.iterdir()]
        for folder in self.scanned:
            leftovers += folder.glob(".*.tmp")
        for p in leftovers:
            with contextlib.suppress(OSError):
                p.unlink()
