"""``transformer``: self-attention over the link tokens (Amorpheus / MetaMorph style).

Each link's input is ``[token, globals]`` (critic: also the link's action), linearly projected to
``d_model`` and given a link-position encoding (``position``):

* ``"fraction"`` (default): the features ``(i / n, 1 / n)`` (1-based link index ``i`` of ``n``
  links, :func:`morph.backbones.layers.link_position_features`) are appended before the projection.
  Defined for any ``n``, and tells each link both its index and the arm's size.
* ``"learned"``: a learned embedding of the 0-based real-link index, added after the projection;
  supports at most :data:`morph.morphology.MAX_LINKS` links.

A pre-norm ``nn.TransformerEncoder`` (``batch_first=True``, ``src_key_padding_mask = ~mask``) mixes
the links; padded slots are masked as keys, so they cannot reach real links, and their own (query)
outputs stay finite because every arm has at least one real link to attend to.

Actor: a linear head per link gives ``(mean, log_std)``. Critic, ``q_aggregate``: ``"mean"``
mean-pools the real links' outputs and an MLP maps the pooled vector to Q; ``"sum"`` applies the MLP
per link and sums over real links.

``trunk`` is the projection, the position encoding and the encoder (:class:`LinkEncoder`). The
encoder's parameters are an ``nn.TransformerEncoder``'s; for up to :data:`SMALL_N` link slots its
forward runs through :func:`encode`, the same function with attention computed in the links-first
layout, where PyTorch's fused attention kernel spends most of its time on per-row overhead.
"""

from __future__ import annotations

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

ATTENTIONS: tuple[str, ...] = ("auto", "torch")
"""Accepted values of ``TransformerConfig.attention``."""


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
    attention: str = "auto"
    """How the encoder runs: ``"auto"`` through :func:`encode` (links-first attention up to
    :data:`SMALL_N` link slots, ``nn.TransformerEncoder``'s own forward above), ``"torch"``
    always through ``nn.TransformerEncoder``'s forward (PyTorch's fused attention). The same
    function and parameters either way."""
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
        if self.attention not in ATTENTIONS:
            raise ValueError(f"attention must be one of {ATTENTIONS}; got {self.attention!r}")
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


class LinkEncoder(nn.Module):
    """Project per-link inputs, add the position encoding, run the masked transformer encoder.

    Args:
        in_dim: features per link (before position features).
        config: the backbone config.
    """

    def __init__(self, in_dim: int, config: TransformerConfig) -> None:
        super().__init__()
        self.position = config.position
        self.attention = config.attention
        fraction = config.position == "fraction"
        self.proj = nn.Linear(in_dim + (POSITION_DIM if fraction else 0), config.d_model)
        self.index_embedding = None if fraction else nn.Embedding(MAX_LINKS, config.d_model)
        layer = nn.TransformerEncoderLayer(
            config.d_model,
            config.heads,
            dim_feedforward=config.ff,
            dropout=config.dropout,
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(
            layer, config.layers, norm=nn.LayerNorm(config.d_model), enable_nested_tensor=False
        )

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
        if self.attention == "torch":
            return self.encoder(h, src_key_padding_mask=~mask)  # [B, N, D]
        return encode(self.encoder, h, mask)  # [B, N, D]


SMALL_N: int = 8
"""Up to this many link slots, :func:`encode` computes attention by broadcasting in the links-first
layout; above it, through ``scaled_dot_product_attention``."""


def _attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, key_bias: torch.Tensor, dropout: float
) -> torch.Tensor:
    """Scaled dot-product attention in the links-first layout, for few links.

    Args:
        q, k, v: ``[N, B, heads, d]``.
        key_bias: ``[1, N, B, 1]``, 0 for real keys and ``-inf`` for padded ones.
        dropout: dropout on the attention weights (0 outside training).

    Returns:
        ``[N, B, heads, d]``. With ``N`` small, reductions over the key axis (axis 1 of the
        ``[N_query, N_key, B, heads]`` scores) run vectorised over the batch, where a softmax over
        a last axis of a few elements, or thousands of tiny batched products, would not.
    """
    scores = (q.unsqueeze(1) * k.unsqueeze(0)).sum(-1) * q.shape[-1] ** -0.5  # [Nq, Nk, B, h]
    weights = F.dropout((scores + key_bias).softmax(1), dropout)  # [Nq, Nk, B, h]
    return (weights.unsqueeze(-1) * v.unsqueeze(0)).sum(1)  # [Nq, B, h, d]


def _layer(
    layer: nn.TransformerEncoderLayer, x: torch.Tensor, key_bias: torch.Tensor
) -> torch.Tensor:
    """One pre-norm ``nn.TransformerEncoderLayer`` (ReLU) on ``x [N, B, D]``, with its weights."""
    attn = layer.self_attn
    n, b, d = x.shape
    qkv = F.linear(layer.norm1(x), attn.in_proj_weight, attn.in_proj_bias)  # [N, B, 3D]
    q, k, v = qkv.view(n, b, 3, attn.num_heads, d // attn.num_heads).unbind(2)  # [N, B, h, d/h]
    drop = attn.dropout if layer.training else 0.0
    mixed = _attention(q, k, v, key_bias, drop).reshape(n, b, d)  # [N, B, D]
    x = x + layer.dropout1(attn.out_proj(mixed))
    return x + layer.dropout2(layer.linear2(layer.dropout(F.relu(layer.linear1(layer.norm2(x))))))


def encode(encoder: nn.TransformerEncoder, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``encoder(h, src_key_padding_mask=~mask)`` for pre-norm ReLU layers, faster for few links.

    Args:
        encoder: pre-norm (``norm_first``) layers with ReLU, and a final norm.
        h: ``[B, N, D]`` link embeddings.
        mask: ``[B, N]`` bool, True = real link (at least one per row).

    Returns:
        ``[B, N, D]``: the same function as the module's own forward (``tests/backbones/
        test_transformer.py``), through :func:`_attention` when ``N <= SMALL_N``.
    """
    if h.shape[1] > SMALL_N:
        return encoder(h, src_key_padding_mask=~mask)
    key_bias = torch.zeros(mask.shape, dtype=h.dtype, device=h.device)
    key_bias = key_bias.masked_fill(~mask, float("-inf")).t()[None, :, :, None]  # [1, N, B, 1]
    x = h.transpose(0, 1)  # [N, B, D]
    for layer in encoder.layers:
        x = _layer(layer, x, key_bias)
    if encoder.norm is not None:
        x = encoder.norm(x)
    return x.transpose(0, 1)  # [B, N, D]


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
    compile_by_default: ClassVar[bool] = True
    presets: ClassVar[dict[str, TransformerConfig]] = {
        # One layer: an update that costs about what the gru's does (docs/benchmarks.md).
        "default": TransformerConfig(d_model=64, layers=1, heads=4, ff=128),
        # Two layers: the default until the comparison at matched compute.
        "two-layer": TransformerConfig(d_model=64, layers=2, heads=4, ff=128),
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
