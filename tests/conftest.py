"""Project-wide test settings."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    """One intra-op thread: the test networks are tiny, and on a busy 2-core machine OpenMP's
    spinning threads turn millisecond updates into seconds."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


Scalars = dict[str, list[tuple[int, float]]]


@pytest.fixture
def tensorboard_scalars() -> Callable[[Path], Scalars]:
    """Reads a TensorBoard log directory as ``tag -> [(step, value), ...]``, as TensorBoard shows
    it (events hidden by a later session's ``purge_step`` left out)."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    def read(log_dir: Path) -> Scalars:
        acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0})
        acc.Reload()
        return {t: [(e.step, e.value) for e in acc.Scalars(t)] for t in acc.Tags()["scalars"]}

    return read
