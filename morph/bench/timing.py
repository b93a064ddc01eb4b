"""Wall-clock time per labelled section, for the throughput benchmarks.

:class:`SectionTimer` is a :class:`morph.hooks.Timer` that measures. ``python -m morph.bench
train`` sets one as the SAC update's timer (``agent.timer = SectionTimer(device)``) and times the
training loop's sections with the same one, through the trainer's hooks. The core's default,
:data:`morph.hooks.NULL_TIMER`, records nothing; this class lives with the benchmarks so that the
core holds no measuring code.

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


class SectionTimer:
    """Accumulates wall-clock seconds and call counts per section label.

    Args:
        device: the device whose work is being timed; CUDA is synchronised at section boundaries.
    """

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
