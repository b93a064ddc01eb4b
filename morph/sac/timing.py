"""Wall-clock time per labelled section of the training step, for the throughput benchmark.

:class:`SACAgent` times the parts of its update with ``with self.timer.section("critic"):``. By
default the timer is :data:`NULL_TIMER`, whose ``section`` returns one shared, reusable
``contextlib.nullcontext``: no clock is read and nothing is recorded, so the labels cost a method
call per section when nobody is measuring. ``python -m morph.bench train`` swaps in a
:class:`SectionTimer` (``agent.timer = SectionTimer(agent.device)``) and wraps the trainer's env,
buffer and acting calls in the same timer.

On CUDA, :class:`SectionTimer` synchronises the device at each section boundary so that a section
is charged for the kernels it launched (this serialises the host and the device: a timed run is
slower than an untimed one). On the CPU no synchronisation is needed.
"""

from __future__ import annotations

import contextlib
import time
from collections import defaultdict
from collections.abc import Iterator

import torch

_NULL_CONTEXT = contextlib.nullcontext()


class NullTimer:
    """A timer that measures nothing (the agent's default)."""

    enabled = False

    def section(self, name: str) -> contextlib.AbstractContextManager[None]:
        """A no-op context manager (the same object every call)."""
        return _NULL_CONTEXT


NULL_TIMER = NullTimer()
"""The shared do-nothing timer."""


class SectionTimer:
    """Accumulates wall-clock seconds and call counts per section label.

    Args:
        device: the device whose work is being timed; CUDA is synchronised at section boundaries.
    """

    enabled = True

    def __init__(self, device: torch.device | str = "cpu") -> None:
        self.device = torch.device(device)
        self.seconds: dict[str, float] = defaultdict(float)
        """Total seconds per label."""
        self.calls: dict[str, int] = defaultdict(int)
        """Number of timed entries per label."""

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    @contextlib.contextmanager
    def section(self, name: str) -> Iterator[None]:
        """Time the ``with`` block under ``name`` (nested sections are each charged in full)."""
        self._sync()
        start = time.perf_counter()
        try:
            yield
        finally:
            self._sync()
            self.seconds[name] += time.perf_counter() - start
            self.calls[name] += 1

    def reset(self) -> None:
        """Forget everything recorded so far."""
        self.seconds.clear()
        self.calls.clear()
