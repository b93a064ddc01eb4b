"""One process per run directory: an exclusive, non-blocking OS lock on ``RUN_DIR/run.lock``.

``morph.train`` and the sweep's job runner (:func:`morph.sweep.jobs.run_job`) take this lock before
they read or change a run directory, and hold it until they are done with it. A second process that
asks for a held lock does not wait: it gets :class:`RunInUse` ("run DIR is in use by pid N") and
leaves the directory alone.

The lock is ``flock(LOCK_EX | LOCK_NB)`` on the lock file (Linux and macOS; on a platform without
``fcntl`` no lock is taken). The kernel releases it when the holding process exits, however it
dies (SIGKILL included), so the lock of a killed process never blocks a later one; the file stays,
holding the pid of its last holder, which is only used in the message.

A sweep passes its lock on to the training program it starts: the child inherits the locked file
descriptor (``subprocess`` ``pass_fds``) and finds its number in :data:`LOCK_FD_ENV`. A flock
belongs to the open file, not to the process, so the child holds the same lock, and the run
directory is never unlocked between the sweep's checks and the training.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # Windows: no flock; runs are not locked there
    fcntl = None  # type: ignore[assignment]

LOCK_FILE: str = "run.lock"
"""Name of the lock file in a run directory."""

LOCK_FD_ENV: str = "MORPH_RUN_LOCK_FD"
"""Environment variable through which a parent hands its locked descriptor to a child."""

RUN_IN_USE_EXIT_CODE: int = 75
"""Exit status of ``morph.train`` when its run directory is in use (``EX_TEMPFAIL``: retry later)."""


class RunInUse(RuntimeError):
    """The run directory is locked by another process."""

    def __init__(self, run_dir: Path, pid: int | None) -> None:
        holder = f"pid {pid}" if pid is not None else "another process"
        super().__init__(f"run {run_dir} is in use by {holder}")
        self.run_dir = run_dir
        self.pid = pid


class RunLock:
    """The lock of one run directory; a context manager (:meth:`acquire` on enter).

    Args:
        run_dir: the run directory; it must exist before :meth:`acquire`.
    """

    def __init__(self, run_dir: str | os.PathLike[str]) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK_FILE
        self.fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or adopt the one a parent passed down for this directory.

        Raises:
            RunInUse: if another process holds it.
        """
        if self.fd is not None or fcntl is None:
            return
        inherited = _inherited_fd(self.path)
        if inherited is not None:
            # The parent's open file: flock on it succeeds, since the lock is already that file's.
            try:
                fcntl.flock(inherited, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunInUse(self.run_dir, _read_pid(inherited)) from None
            self.fd = inherited
            return
        fd = _lock(self.path)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd

    def release(self) -> None:
        """Close the descriptor, which releases the lock unless a child still holds it open."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()

    def child_env(self) -> dict[str, str]:
        """Environment entries that hand this lock to a child started with ``pass_fds=[fd]``."""
        return {} if self.fd is None else {LOCK_FD_ENV: str(self.fd)}


def holder(run_dir: str | os.PathLike[str]) -> RunInUse | None:
    """``RunInUse`` if another process holds the lock of ``run_dir`` now, else None (a probe: it
    takes the lock and gives it back at once, so the answer may be stale by the time it is read)."""
    path = Path(run_dir) / LOCK_FILE
    if fcntl is None or not path.exists():
        return None
    try:
        os.close(_lock(path))
    except RunInUse as err:
        return err
    return None


def _lock(path: Path) -> int:
    """Open ``path`` (created if needed) and flock it; the descriptor, or :class:`RunInUse`."""
    assert fcntl is not None
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _read_pid(fd)
        os.close(fd)
        raise RunInUse(path.parent, pid) from None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _inherited_fd(path: Path) -> int | None:
    """The descriptor named by :data:`LOCK_FD_ENV` if it is open on ``path``'s file, else None."""
    text = os.environ.get(LOCK_FD_ENV)
    if not text:
        return None
    try:
        fd = int(text)
        held, here = os.fstat(fd), os.stat(path)
    except (ValueError, OSError):
        return None
    if (held.st_dev, held.st_ino) != (here.st_dev, here.st_ino):
        return None
    os.environ.pop(LOCK_FD_ENV, None)  # this process's own children get no lock through it
    return fd


def _read_pid(fd: int) -> int | None:
    try:
        return int(os.pread(fd, 32, 0).decode().strip())
    except (OSError, ValueError):
        return None
