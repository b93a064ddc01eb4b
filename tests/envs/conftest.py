"""Shared fixtures of the env tests: a private URDF cache for the whole session."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True, scope="session")
def _urdf_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    old = os.environ.get("MORPH_CACHE_DIR")
    os.environ["MORPH_CACHE_DIR"] = str(tmp_path_factory.mktemp("morph-cache"))
    yield
    if old is None:
        os.environ.pop("MORPH_CACHE_DIR", None)
    else:
        os.environ["MORPH_CACHE_DIR"] = old
