"""A scoped ``torch.set_float32_matmul_precision`` (``SACConfig.matmul_precision``)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch


@contextmanager
def matmul_precision(precision: str) -> Iterator[None]:
    """Run the block with ``torch.set_float32_matmul_precision(precision)``, then restore it.

    A no-op (no call into torch) when the process already uses ``precision``.
    """
    before = torch.get_float32_matmul_precision()
    if before == precision:
        yield
        return
    torch.set_float32_matmul_precision(precision)
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)
