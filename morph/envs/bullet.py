"""PyBullet, imported without the ``pybullet build time: ...`` line it prints on import.

The C extension writes that line to the process's standard error, below Python, so it cannot be
caught with ``sys.stderr``: file descriptors 1 and 2 are pointed at ``/dev/null`` for the import
(C's buffers flushed before they are restored). An import error is still raised as usual. Every
morph module imports PyBullet from here.
"""

from __future__ import annotations

import ctypes
import os
import sys
from types import ModuleType


def _import_quietly() -> ModuleType:
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):
            pass
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "wb") as null:
            for fd in saved:
                os.dup2(null.fileno(), fd)
            try:
                import pybullet
            finally:
                try:
                    ctypes.CDLL(None).fflush(None)
                except (OSError, AttributeError):
                    pass  # no C library to flush: the line may then appear
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
    return pybullet


p = _import_quietly()
"""The ``pybullet`` module."""
