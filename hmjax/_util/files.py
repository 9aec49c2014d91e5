"""Atomic file writes: a temporary file beside the target, renamed onto it when complete.

A reader, a crash or a concurrent run never sees a half-written file under the final name
(``os.replace`` is atomic on POSIX), and a failed write leaves nothing behind. The file
ends up readable by all (``mkstemp`` would leave it private), like a normally created one.
:func:`staged_folder` does the same for a set of files that belong together.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_file", "atomic_path", "staged_folder"]


@contextmanager
def atomic_path(path: str | Path, *, fsync: bool = False) -> Iterator[str]:
    """Yield a temporary path beside ``path`` (an empty file) for a writer (a library, a
    subprocess) to fill; on a clean exit it replaces ``path``, else it is removed.

    ``fsync``: flush the data to disk before the rename (durable across power loss).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield tmp
        if fsync:
            with open(tmp, "rb") as handle:
                os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextmanager
def atomic_file(path: str | Path, mode: str = "wb", *, fsync: bool = False):
    """:func:`atomic_path` as an open file: ``with atomic_file(p, "w") as f: f.write(...)``."""
    with atomic_path(path, fsync=fsync) as tmp, open(tmp, mode) as handle:
        yield handle


@contextmanager
def staged_folder(folder: str | Path) -> Iterator[Path]:
    """Yield a new hidden folder inside ``folder`` (created) to write a set of files into;
    on a clean exit each entry is moved into ``folder`` (replacing one of the same name),
    else they are all removed, so a failure or an interruption part-way (an exception,
    ``SystemExit`` from a signal handler) leaves none of the set and no scratch files.

    A failure while moving (rare: renames in one folder) removes the entries already moved,
    so the set is never partly there; a file of the same name that an entry had replaced is
    then gone too.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=folder, prefix=".staged-", suffix=".tmp"))
    try:
        yield stage
        moved: list[Path] = []
        try:
            for entry in sorted(stage.iterdir()):
                os.replace(entry, folder / entry.name)
                moved.append(folder / entry.name)
        except BaseException:
            for path in moved:
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    path.unlink(missing_ok=True)
            raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)
