"""Fixtures of the SAC core tests (helpers live in :mod:`.helpers`)."""

from __future__ import annotations

import pytest
import torch

from .helpers import BACKBONE_CASES


@pytest.fixture(params=BACKBONE_CASES, ids=lambda c: c[0] if isinstance(c[0], str) else "test")
def backbone_case(request) -> tuple[object, str]:
    """Each backbone (class or registry name) with the preset to build it with."""
    return request.param


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """Run these tests single-threaded: the tiny batches gain nothing from intra-op threads, and
    on an oversubscribed CPU (parallel pytest workers, other jobs) OpenMP's spinning threads
    slowed single updates from milliseconds to seconds."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
