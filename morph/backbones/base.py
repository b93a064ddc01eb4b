"""The backbone contract: what every policy backbone builds, and what the SAC core may rely on.

A backbone is a small class registered in :data:`morph.backbones.BACKBONES`. It owns a frozen
dataclass of hyper-parameters with named presets, and builds two ``torch.nn.Module`` s:

* an **actor** ``(tokens [B, N, F], mask [B, N], globals [B, G]) -> (mean [B, N], log_std [B, N])``
* a **critic** ``(tokens [B, N, F], mask [B, N], globals [B, G], actions [B, N]) -> q [B]``

``N`` may be any value up to the network's supported maximum (``BackboneSpec.n_max`` for the
``mlp``; the others accept any ``N``). ``mask`` is True for real links, which come first (links
are ordered base to tip). ``actions`` are in the squashed unit range ``[-1, 1]``; padded entries
are arbitrary. Every module must be *padding invariant*: whatever is stored in padded slots of
``tokens`` and ``actions``, and however many padded slots follow the real links, the outputs at real
links (and Q) are unchanged. Outputs at padded links are arbitrary finite numbers: the SAC core masks
them. Neither module keeps per-batch state between calls.

Each module exposes ``trunk``: the sub-module(s) that encode the link tokens. Fine-tuning modes
freeze it (see :mod:`morph.sac`); everything else counts as the head.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import torch
from torch import nn


@dataclass(frozen=True)
class BackboneSpec:
    """Sizes fixed by the data, handed to every builder.

    Attributes:
        token_dim: features per link token (``morph.layout.TOKEN_DIM``).
        global_dim: features per arm (``morph.layout.GLOBAL_DIM``).
        n_max: the largest link count the networks must accept.
    """

    token_dim: int
    global_dim: int
    n_max: int


class ActorModule(Protocol):
    """``forward(tokens, mask, globals) -> (mean, log_std)``, all per link ``[B, N]``."""

    trunk: nn.Module

    def __call__(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]: ...


class CriticModule(Protocol):
    """``forward(tokens, mask, globals, actions) -> q [B]``."""

    trunk: nn.Module

    def __call__(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor: ...


class Backbone(Protocol):
    """A registered backbone: its config presets and its two builders."""

    name: ClassVar[str]
    presets: ClassVar[dict[str, Any]]
    """Named frozen-dataclass configs; must contain ``"default"`` (CPU-friendly)."""

    @staticmethod
    def build_actor(spec: BackboneSpec, config: Any) -> nn.Module: ...

    @staticmethod
    def build_critic(spec: BackboneSpec, config: Any) -> nn.Module: ...
