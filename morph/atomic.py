"""Atomic file writes: a reader sees the old file or the new one, never a part of either.

Run files, checkpoints, sweep indexes and the URDF cache are all written through
:func:`atomic_open`, because another process may read them at any moment and a kill may land
in the middle of a write (of a checkpoint the size of a replay buffer, say). The data goes to a
temporary file in the target's own folder (a rename across file systems would not be atomic), is
flushed and fsynced (so that a crash after the rename cannot leave an empty file under the final
name), and is then moved over the target with ``os.replace``.

If the write fails, the temporary file is removed and the target is left as it was. Only a
process killed during the write leaves its temporary behind; it is named ``.<name>.<random>.tmp``
(:func:`temporary_glob`), so that whoever owns the folder can find and delete it (see
:func:`morph.run_dir.remove_temporary_files`).

This module imports nothing of morph, so that any module may use it without an import cycle.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

TEMPORARY_SUFFIX: str = ".tmp"
"""The suffix of every temporary file an atomic write makes."""


def temporary_glob(name: str) -> str:
    """The glob pattern of the temporaries an atomic write of the file ``name`` makes."""
    return f".{name}.*{TEMPORARY_SUFFIX}"


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], *, permissions: int | None = None, sync_dir: bool = False
) -> Iterator[IO[bytes]]:
    """A binary file to write ``path``'s new content to; it replaces ``path`` when the block ends.

    The parent folders are created if needed. When the ``with`` block raises, the temporary file
    is removed, ``path`` is left untouched and the exception propagates.

    Args:
        path: the file to (re)write.
        permissions: mode bits given to the file before it is moved into place; by default it
            keeps those of a temporary file (readable by its owner only).
        sync_dir: also fsync the folder after the rename, so that the rename itself survives a
            power loss (for files that are expensive to lose, such as checkpoints).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMPORARY_SUFFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        if permissions is not None:
            os.chmod(tmp, permissions)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if sync_dir:
        _fsync_dir(path.parent)


def atomic_write_bytes(
    path: str | os.PathLike[str], data: bytes, *, permissions: int | None = None
) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_open`."""
    with atomic_open(path, permissions=permissions) as f:
        f.write(data)


def atomic_write_json(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> None:
    """Write ``payload`` as indented JSON with sorted keys (stable, diffable files), atomically."""
    atomic_write_bytes(path, (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode())


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable (a no-op where directories cannot be opened, e.g. Windows)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def check_output_file(path: Path, flag: str) -> None:
    """Refuse, before any work is done, an output file that cannot be written: ``path`` is a
    directory, or lies under a file (a ValueError naming ``flag``)."""
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory; give a file path")
    _check_parents(path, flag)


def check_output_dir(path: Path, flag: str) -> None:
    """Refuse an output directory that cannot be made: ``path`` is a file, or lies under one."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"{flag} {path} is a file; expected a directory")
    _check_parents(path, flag)


def _check_parents(path: Path, flag: str) -> None:
    """The nearest existing ancestor of ``path`` must be a directory."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"{flag} {path}: {parent} is a file, not a directory")
            return
