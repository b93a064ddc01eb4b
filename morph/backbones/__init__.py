"""Policy backbones behind one contract (:mod:`morph.backbones.base`), chosen by registry.

Use::

    from morph.backbones import BackboneSpec, get_backbone

    backbone = get_backbone("gru")
    config = backbone.presets["default"]  # or dataclasses.replace(..., gru_hidden=32)
    spec = BackboneSpec(token_dim=4, global_dim=1, n_max=4)
    actor, critic = backbone.build_actor(spec, config), backbone.build_critic(spec, config)

A new backbone is one new module with a class following :class:`~morph.backbones.base.Backbone`
and one entry in :data:`BACKBONES`; the contract tests in ``tests/backbones/`` run on every entry.
Entries are ``"module:Class"`` paths, imported on first use: a run of the ``gru`` does not pay the
import of torch-geometric (most of the import time of ``morph.train``: ``python -X importtime``).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, MutableMapping, Sequence
from typing import Any

from torch import nn

from morph.backbones.base import Backbone, BackboneSpec

__all__ = [
    "BACKBONES",
    "Backbone",
    "BackboneSpec",
    "count_parameters",
    "get_backbone",
    "get_preset",
    "resolve_preset",
]


CONTRACT_MEMBERS: tuple[str, ...] = (
    "name",
    "Config",
    "presets",
    "fixed_width",
    "compile_by_default",
    "build_actor",
    "build_critic",
)
"""What every registered backbone class defines (:class:`morph.backbones.base.Backbone`)."""


class BackboneRegistry(MutableMapping[str, Backbone]):
    """Backbone classes by name; an entry may be a class or a ``"module:Class"`` path, which is
    imported (once) when the entry is first looked up. Iterating gives the names, importing
    nothing."""

    def __init__(self, entries: dict[str, Backbone | str]) -> None:
        self._entries: dict[str, Backbone | str] = dict(entries)

    def __getitem__(self, name: str) -> Backbone:
        entry = self._entries[name]
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            entry = getattr(importlib.import_module(module), attr)
            self._entries[name] = entry
        missing = [m for m in CONTRACT_MEMBERS if not hasattr(entry, m)]
        if missing:
            raise ValueError(
                f"backbone {name!r} ({entry!r}) lacks {', '.join(missing)} of the backbone "
                "contract (morph.backbones.base.Backbone)"
            )
        return entry

    def __setitem__(self, name: str, backbone: Backbone | str) -> None:
        self._entries[name] = backbone

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"BackboneRegistry({sorted(self._entries)})"


BACKBONES = BackboneRegistry(
    {
        "gru": "morph.backbones.gru:GRUBackbone",
        "mlp": "morph.backbones.mlp:MLPBackbone",
        "gnn": "morph.backbones.gnn:GNNBackbone",
        "transformer": "morph.backbones.transformer:TransformerBackbone",
    }
)
"""Registered backbones by name."""


def get_backbone(name: str) -> Backbone:
    """The backbone class registered as ``name``.

    Raises:
        ValueError: if ``name`` is not registered; the message lists the registered names.
    """
    if not isinstance(name, str) or name not in BACKBONES:
        raise ValueError(
            f"unknown backbone {name!r}; registered backbones: {', '.join(sorted(BACKBONES))}"
        )
    return BACKBONES[name]


def get_preset(name: str, preset: str = "default") -> Any:
    """The config preset ``preset`` of backbone ``name``.

    Raises:
        ValueError: for an unknown backbone or preset; the message lists the valid names.
    """
    backbone = get_backbone(name)
    try:
        return backbone.presets[preset]
    except (KeyError, TypeError):
        raise ValueError(
            f"backbone {name!r} has no preset {preset!r}; presets: "
            f"{', '.join(sorted(backbone.presets))}"
        ) from None


def resolve_preset(name: str, preset: str = "default", overrides: Sequence[str] = ()) -> Any:
    """The network config a run of backbone ``name`` builds: its ``preset`` with the
    ``FIELD=VALUE`` ``overrides`` applied (type-checked against the preset's dataclass).

    Raises:
        ValueError: for an unknown backbone or preset, or an override the preset refuses.
    """
    from morph.config import apply_overrides  # (morph.config imports this module lazily)

    return apply_overrides(get_preset(name, preset), list(overrides), "backbone")


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    """Number of scalar parameters of ``module`` (only those with ``requires_grad`` if asked)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
