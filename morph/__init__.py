"""morph: one Soft Actor-Critic agent for re-configurable planar robot arms.

``import morph`` is light: it imports nothing else and computes nothing. The public helpers load
on first use (a module ``__getattr__``):

* :func:`morph.load_policy` (:func:`morph.export.load_policy`): a trained policy as a callable on
  padded (:class:`morph.layout.VecObs`) or flat single-arm observations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["__version__", "load_policy"]

if TYPE_CHECKING:
    from morph.export import load_policy


def __getattr__(name: str) -> Any:
    if name == "load_policy":
        from morph.export import load_policy

        return load_policy
    raise AttributeError(f"module 'morph' has no attribute {name!r}")
