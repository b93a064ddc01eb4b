"""Graceful stops: SIGTERM, SIGINT and SIGHUP ask a training or a sweep to stop at a safe point.

A cluster that preempts a job, ``kill PID``, Ctrl-C and a closed terminal all send one of these. The default
actions end the process at once: a training loses the steps since its last checkpoint and a sweep
leaves its trainings running without it. Inside :class:`StopRequest` the first such signal is
only recorded (:attr:`StopRequest.signum`); the loop that owns it checks it at a safe point, writes
what it must (a checkpoint, the sweep's index) and exits with :func:`exit_code`. The handler does
nothing else (the owner polls), and it restores the previous handlers, so a second signal takes
the default action: a stop that hangs can still be forced.

A signal whose disposition is "ignore" when the block starts stays ignored (``nohup`` ignores
SIGHUP, a background job may ignore SIGINT), and nothing is installed outside the main thread,
where Python cannot install handlers.
"""

from __future__ import annotations

import os
import signal
import threading
from types import FrameType, TracebackType
from typing import Any

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
"""The signals that ask for a graceful stop."""


def exit_code(signum: int) -> int:
    """The shell's exit status of a process ended by ``signum``: 128 + its number."""
    return 128 + int(signum)


def was_stopped(returncode: int | None) -> bool:
    """Whether a child's return code says it was stopped by a stop signal, gracefully (exit
    status 128 + N) or not (``subprocess``'s ``-N``); SIGKILL (an out-of-memory kill) is not."""
    if returncode is None:
        return False
    return any(returncode in (exit_code(s), -int(s)) for s in STOP_SIGNALS)


class StopRequest:
    """Record the first stop signal received inside the ``with`` block instead of dying.

    Args:
        label: who is stopping, for the one line written to stderr when the signal arrives
            (``"morph.train"``).
        action: what happens next, for that line (``"stopping after this step"``).
        enabled: with ``False`` the block installs nothing (a benchmark's training, which has
            nothing to keep).
    """

    def __init__(self, label: str, action: str, *, enabled: bool = True) -> None:
        self.label = label
        self.action = action
        self.enabled = enabled
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        """Whether a stop signal has arrived."""
        return self.signum is not None

    def __enter__(self) -> StopRequest:
        if not self.enabled or threading.current_thread() is not threading.main_thread():
            return self
        for sig in STOP_SIGNALS:
            current = signal.getsignal(sig)
            if current is signal.SIG_IGN:
                continue
            self._previous[sig] = current
            signal.signal(sig, self._handle)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._restore()

    def _restore(self) -> None:
        previous, self._previous = self._previous, {}  # (a signal may land in this loop)
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        self._restore()  # a second signal takes the previous action
        name = signal.Signals(signum).name
        # os.write: a print() here could interrupt another print() of the main thread
        line = f"{self.label}: {name} received: {self.action} (send it again to stop at once)\n"
        try:
            os.write(2, line.encode())
        except OSError:  # a hung-up terminal: the stop matters, not the line
            pass
