"""Policy backbones behind one contract (:mod:`morph.backbones.base`), chosen by registry.

Use::

    from morph.backbones import BackboneSpec, get_backbone

    backbone = get_backbone("gru")
    config = backbone.presets["default"]  # or dataclasses.replace(..., gru_hidden=32)
    spec = BackboneSpec(token_dim=4, global_dim=1, n_max=4)
    actor, critic = backbone.build_actor(spec, config), backbone.build_critic(spec, config)

A new backbone is one new module with a class following :class:`~morph.backbones.base.Backbone`
and one entry in :data:`BACKBONES`; the contract tests in ``tests/backbones/`` run on every entry.
"""

from __future__ import annotations

from typing import Any

from torch import nn

from morph.backbones.base import Backbone, BackboneSpec
from morph.backbones.gnn import GNNBackbone
from morph.backbones.gru import GRUBackbone
from morph.backbones.mlp import MLPBackbone
from morph.backbones.transformer import TransformerBackbone

__all__ = [
    "BACKBONES",
    "Backbone",
    "BackboneSpec",
    "count_parameters",
    "get_backbone",
    "get_preset",
]

BACKBONES: dict[str, type] = {
    "gru": GRUBackbone,
    "mlp": MLPBackbone,
    "gnn": GNNBackbone,
    "transformer": TransformerBackbone,
}
"""Registered backbones by name."""


def get_backbone(name: str) -> Any:
    """The backbone class registered as ``name``.

    Raises:
        ValueError: if ``name`` is not registered; the message lists the registered names.
    """
    try:
        return BACKBONES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown backbone {name!r}; registered backbones: {', '.join(sorted(BACKBONES))}"
        ) from None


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


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    """Number of scalar parameters of ``module`` (only those with ``requires_grad`` if asked)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)
