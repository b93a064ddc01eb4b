"""``transformer``: self-attention over the link tokens (Amorpheus / MetaMorph style).

Each link's input is ``[token, globals]`` (critic: also the link's action), linearly projected to
``d_model`` and given a link-position encoding (``position``):

* ``"fraction"`` (default): the features ``(i / n, 1 / n)`` (1-based link index ``i`` of ``n``
  links, :func:`morph.backbones.layers.link_position_features`) are appended before the projection.
  Defined for any ``n``, and tells each link both its index and the arm's size.
* ``"learned"``: a learned embedding of the 0-based real-link index, added after the projection;
  supports at most :data:`morph.morphology.MAX_LINKS` links.

A pre-norm transformer encoder mixes the links (:class:`PreNormEncoder`: the arithmetic, and the
parameter names, of ``nn.TransformerEncoder(norm_first=True, batch_first=True)`` with a final
``LayerNorm``, written over :func:`torch.nn.functional.scaled_dot_product_attention` with a
boolean key mask, which skips the generic multi-head-attention path and its mask conversions;
``tests/backbones/test_transformer.py`` checks it against ``nn.TransformerEncoder``). Padded
slots are masked as keys, so they cannot reach real links, and their own (query) outputs stay
finite because every arm has at least one real link to attend to.

Actor: a linear head per link gives ``(mean, log_std)``. Critic, ``q_aggregate``: ``"mean"``
mean-pools the real links' outputs and an MLP maps the pooled vector to Q; ``"sum"`` applies the MLP
per link and sums over real links.

``trunk`` is the projection, the position encoding and the encoder (:class:`LinkEncoder`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from morph.backbones.base import BackboneSpec, check_config, check_inputs, check_positive
from morph.backbones.layers import (
    POSITION_DIM,
    Q_AGGREGATES,
    broadcast_globals,
    check_critic_norm,
    link_position_features,
    make_mlp,
    mask_links,
    masked_mean,
)
from morph.morphology import MAX_LINKS

POSITIONS: tuple[str, ...] = ("fraction", "learned")
"""Accepted values of ``TransformerConfig.position``."""


@dataclass(frozen=True)
class TransformerConfig:
    """Hyper-parameters of the ``transformer`` backbone."""

    d_model: int = 64
    """Width of the link embeddings."""
    layers: int = 2
    """Encoder layers."""
    heads: int = 4
    """Attention heads; must divide ``d_model``."""
    ff: int = 128
    """Hidden width of each layer's feed-forward block."""
    dropout: float = 0.0
    """Dropout inside the encoder (0 for RL: train and eval mode then give the same outputs)."""
    position: str = "fraction"
    """Link-position encoding: ``"fraction"`` (any link count) or ``"learned"`` (<= MAX_LINKS)."""
    head_layers: int = 1
    """Hidden layers (width ``d_model``) of the critic's Q MLP."""
    q_aggregate: str = "mean"
    """``"mean"``: mean-pool link outputs, then an MLP to Q; ``"sum"``: per-link Q values, summed."""
    critic_layer_norm: bool = True
    """``LayerNorm`` after every hidden ``Linear`` of the critic's Q MLP (see
    :attr:`morph.backbones.mlp.MLPConfig.critic_layer_norm` for why it is on by default; the
    encoder itself is pre-norm with a final ``LayerNorm``)."""
    critic_batch_renorm: bool = False
    """Batch renormalisation instead, after every hidden ``Linear`` of the critic's Q MLP (with ``q_aggregate="mean"``: a per-link head would normalise over padded links): the
    critics of CrossQ (``sac.critic_mode="crossq"``), which needs it (and
    ``critic_layer_norm=false``)."""

    def __post_init__(self) -> None:
        check_positive(d_model=self.d_model, layers=self.layers, heads=self.heads, ff=self.ff)
        if self.d_model % self.heads != 0:
            raise ValueError(f"heads={self.heads} must divide d_model={self.d_model}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1); got {self.dropout!r}")
        if self.position not in POSITIONS:
            raise ValueError(f"position must be one of {POSITIONS}; got {self.position!r}")
        if isinstance(self.head_layers, bool) or not isinstance(self.head_layers, int):
            raise ValueError(f"head_layers must be an int >= 0; got {self.head_layers!r}")
        if self.head_layers < 0:
            raise ValueError(f"head_layers must be an int >= 0; got {self.head_layers!r}")
        if self.q_aggregate not in Q_AGGREGATES:
            raise ValueError(f"q_aggregate must be one of {Q_AGGREGATES}; got {self.q_aggregate!r}")
        check_critic_norm(self)
        if self.critic_batch_renorm and self.q_aggregate != "mean":
            raise ValueError(
                "critic_batch_renorm needs q_aggregate='mean' (a per-link Q head would normalise "
                f"over padded links); got q_aggregate={self.q_aggregate!r}"
            )


class SelfAttention(nn.Module):
    """Multi-head self-attention with ``nn.MultiheadAttention``'s parameters (``in_proj_weight``,
    ``in_proj_bias``, ``out_proj``), over :func:`~torch.nn.functional.scaled_dot_product_attention`.
    """

    def __init__(self, d_model: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.in_proj_weight = nn.Parameter(torch.empty(3 * d_model, d_model))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * d_model))
        self.out_proj = nn.Linear(d_model, d_model)
        nn.init.xavier_uniform_(self.in_proj_weight)  # as nn.MultiheadAttention initialises
        nn.init.zeros_(self.out_proj.bias)

    def forward(self, x: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """``[B, N, D]`` from ``x [B, N, D]``; ``keys [B, 1, 1, N]`` bool, True = may attend."""
        b, n, d = x.shape
        qkv = F.linear(x, self.in_proj_weight, self.in_proj_bias)  # [B, N, 3D]
        q, k, v = qkv.view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        p = self.dropout if self.training else 0.0
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=keys, dropout_p=p)  # [B, h, N, dh]
        return self.out_proj(out.transpose(1, 2).reshape(b, n, d))  # [B, N, D]


class PreNormLayer(nn.Module):
    """``x + attn(norm1(x))``, then ``+ linear2(relu(linear1(norm2(x))))``, with dropout as
    ``nn.TransformerEncoderLayer(norm_first=True)`` places it (and its parameter names)."""

    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        d, self.dropout = config.d_model, config.dropout
        self.self_attn = SelfAttention(d, config.heads, config.dropout)
        self.linear1 = nn.Linear(d, config.ff)
        self.linear2 = nn.Linear(config.ff, d)
        self.norm1 = nn.LayerNorm(d)
        self.norm2 = nn.LayerNorm(d)

    def forward(self, x: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """``[B, N, D]``; ``keys [B, 1, 1, N]`` bool, True = may attend."""
        p = self.dropout if self.training else 0.0
        x = x + F.dropout(self.self_attn(self.norm1(x), keys), p, self.training)
        ff = self.linear2(F.dropout(F.relu(self.linear1(self.norm2(x))), p, self.training))
        return x + F.dropout(ff, p, self.training)


class PreNormEncoder(nn.Module):
    """``layers`` :class:`PreNormLayer` (separate weights), then a final ``LayerNorm``.

    The layers start as copies of one initialised layer, as ``nn.TransformerEncoder`` makes them,
    so a seed gives the same initial weights as that module did.
    """

    def __init__(self, config: TransformerConfig) -> None:
        super().__init__()
        layer = PreNormLayer(config)
        self.layers = nn.ModuleList(copy.deepcopy(layer) for _ in range(config.layers))
        self.norm = nn.LayerNorm(config.d_model)

    def forward(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``[B, N, D]`` from ``h [B, N, D]``; padded links (``mask`` False) are never keys."""
        keys = mask[:, None, None, :]  # [B, 1, 1, N]
        for layer in self.layers:
            h = layer(h, keys)
        return self.norm(h)


class LinkEncoder(nn.Module):
    """Project per-link inputs, add the position encoding, run the masked transformer encoder.

    Args:
        in_dim: features per link (before position features).
        config: the backbone config.
    """

    def __init__(self, in_dim: int, config: TransformerConfig) -> None:
        super().__init__()
        self.position = config.position
        fraction = config.position == "fraction"
        self.proj = nn.Linear(in_dim + (POSITION_DIM if fraction else 0), config.d_model)
        self.index_embedding = None if fraction else nn.Embedding(MAX_LINKS, config.d_model)
        self.encoder = PreNormEncoder(config)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Link embeddings ``[B, N, d_model]`` from ``x [B, N, in_dim]`` (padded rows zeroed)."""
        if self.index_embedding is None:
            x = torch.cat((x, link_position_features(mask, x.dtype)), dim=-1)  # [B, N, in + 2]
            h = self.proj(x)  # [B, N, D]
        else:
            if x.shape[1] > MAX_LINKS:
                raise ValueError(
                    f"position='learned' supports at most MAX_LINKS={MAX_LINKS} links; got N="
                    f"{x.shape[1]} (use position='fraction')"
                )
            index = (mask.cumsum(dim=1) - 1).clamp(min=0)  # [B, N] 0-based real-link index
            h = self.proj(x) + self.index_embedding(index)  # [B, N, D]
        return self.encoder(h, mask)  # [B, N, D]


class TransformerActor(nn.Module):
    """Transformer actor: per-link ``(mean, log_std)`` from a linear head."""

    def __init__(self, spec: BackboneSpec, config: TransformerConfig) -> None:
        super().__init__()
        check_config(config, TransformerConfig)
        self.spec = spec
        self.trunk = LinkEncoder(spec.token_dim + spec.global_dim, config)
        self.head = nn.Linear(config.d_model, 2)

    @property
    def output_layer(self) -> nn.Module:
        """The layer that gives each link's ``(mean, log_std)``."""
        return self.head

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-link ``(mean [B, N], log_std [B, N])``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_)
        x = torch.cat(
            (mask_links(tokens, mask), broadcast_globals(globals_, tokens.shape[1])), dim=-1
        )  # [B, N, F + G]
        out = self.head(self.trunk(x, mask))  # [B, N, 2]
        return out[..., 0], out[..., 1]


class TransformerCritic(nn.Module):
    """Transformer critic over ``[token, globals, action]`` per link, aggregated to Q."""

    def __init__(self, spec: BackboneSpec, config: TransformerConfig) -> None:
        super().__init__()
        check_config(config, TransformerConfig)
        self.spec = spec
        self.q_aggregate = config.q_aggregate
        self.trunk = LinkEncoder(spec.token_dim + spec.global_dim + 1, config)
        self.head = make_mlp(
            config.d_model,
            config.d_model,
            config.head_layers,
            1,
            layer_norm=config.critic_layer_norm,
            batch_renorm=config.critic_batch_renorm,
        )

    @property
    def output_layer(self) -> nn.Module:
        """The last ``Linear`` of the Q head."""
        return self.head[-1]

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor:
        """``q [B]``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_, actions)
        x = torch.cat(
            (
                mask_links(tokens, mask),
                broadcast_globals(globals_, tokens.shape[1]),
                mask_links(actions, mask).unsqueeze(-1),
            ),
            dim=-1,
        )  # [B, N, F + G + 1]
        h = self.trunk(x, mask)  # [B, N, D]
        if self.q_aggregate == "mean":
            return self.head(masked_mean(h, mask)).squeeze(-1)  # [B]
        return mask_links(self.head(h).squeeze(-1), mask).sum(dim=1)  # [B]


class TransformerBackbone:
    """Registry entry ``"transformer"`` (masked self-attention over links)."""

    name: ClassVar[str] = "transformer"
    Config: ClassVar[type] = TransformerConfig
    fixed_width: ClassVar[bool] = False
    compile_by_default: ClassVar[bool] = False
    presets: ClassVar[dict[str, TransformerConfig]] = {
        "default": TransformerConfig(d_model=64, layers=2, heads=4, ff=128),
        "tiny": TransformerConfig(d_model=8, layers=1, heads=2, ff=16),
    }

    @staticmethod
    def build_actor(spec: BackboneSpec, config: TransformerConfig) -> TransformerActor:
        """Build the actor for ``spec`` (any ``N`` with ``position="fraction"``)."""
        return TransformerActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: TransformerConfig) -> TransformerCritic:
        """Build the critic for ``spec`` (any ``N`` with ``position="fraction"``)."""
        return TransformerCritic(spec, config)
