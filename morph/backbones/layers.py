"""Small building blocks shared by the backbones: an MLP builder and padding-safe link helpers."""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn


def make_mlp(
    in_dim: int,
    hidden: int,
    n_layers: int,
    out_dim: int | None,
    *,
    layer_norm: bool = False,
    batch_renorm: bool = False,
) -> nn.Sequential:
    """``n_layers`` blocks of ``Linear -> ReLU`` (in place) of width ``hidden``, then an optional
    output layer. With ``layer_norm`` each block is ``Linear -> LayerNorm -> ReLU``; with
    ``batch_renorm``, ``Linear -> BatchRenorm1d -> ReLU`` (the critics of CrossQ, whose layer is
    :func:`batch_renorm_layer`).

    Args:
        in_dim: input features.
        hidden: width of every hidden layer.
        n_layers: number of hidden ``Linear -> ReLU`` blocks (0 gives a single linear map).
        out_dim: features of a final ``Linear`` without activation, or ``None`` to end on the last
            hidden activation (a trunk).
        layer_norm: normalise every hidden layer's pre-activations (``nn.LayerNorm``, learned
            scale and shift), which keeps a critic's features bounded when its targets jump.
        batch_renorm: normalise them over the batch instead (batch renormalisation); the input
            must be ``[rows, features]``, one row per sample (or per real link).

    Returns:
        The ``nn.Sequential``; with ``n_layers == 0`` and ``out_dim is None``, the identity.
    """
    layers: list[nn.Module] = []
    width = in_dim
    for _ in range(n_layers):
        # In place: the Linear's output is not needed by its backward, so ReLU may overwrite it
        # (one allocation and one pass over memory less per layer; docs/benchmarks.md).
        layers.append(nn.Linear(width, hidden))
        if layer_norm and batch_renorm:
            raise ValueError("make_mlp: choose layer_norm or batch_renorm, not both")
        if layer_norm:
            layers.append(nn.LayerNorm(hidden))
        if batch_renorm:
            layers.append(batch_renorm_layer(hidden))
        layers.append(nn.ReLU(inplace=True))
        width = hidden
    if out_dim is not None:
        layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def batch_renorm_layer(features: int) -> nn.Module:
    """Batch renormalisation (Ioffe 2017) over ``[rows, features]``, as CrossQ's critics use it:
    ``sb3_contrib``'s ``BatchRenorm1d`` with its defaults (batch statistics for a warm-up, then
    the running ones, corrected). It needs the ``crossq`` extra (``pip install morph[crossq]``)."""
    try:
        from sb3_contrib.common.torch_layers import BatchRenorm1d
    except ImportError:
        raise ValueError(
            "critic_batch_renorm needs sb3-contrib's BatchRenorm1d: pip install -e '.[crossq]'"
        ) from None
    return BatchRenorm1d(features)


def check_critic_norm(config: Any) -> None:
    """Validate a backbone config's ``critic_layer_norm`` and ``critic_batch_renorm`` flags: both
    bools, at most one of them on."""
    layer = config.critic_layer_norm
    batch = config.critic_batch_renorm
    for name, value in (("critic_layer_norm", layer), ("critic_batch_renorm", batch)):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be a bool; got {value!r}")
    if layer and batch:
        raise ValueError(
            "critic_layer_norm and critic_batch_renorm are exclusive: a CrossQ critic "
            "(critic_batch_renorm=true) needs critic_layer_norm=false"
        )


def gru_step(
    cell: nn.GRUCell, x_rz: torch.Tensor, x_n: torch.Tensor, h: torch.Tensor
) -> torch.Tensor:
    """One GRU update with ``cell``'s weights, from precomputed input projections.

    The arithmetic of ``nn.GRUCell`` (gate order r, z, n), written with plain ops so that it has
    vmap batching rules and so that callers can compute the input projections in bulk.

    Args:
        cell: holds ``weight_hh [3H, H]`` and ``bias_hh [3H]``.
        x_rz: ``[B, 2H]`` reset and update parts of ``W_ih x + b_ih``.
        x_n: ``[B, H]`` candidate part of ``W_ih x + b_ih``.
        h: ``[B, H]`` previous state.

    Returns:
        ``[B, H]`` new state ``(1 - z) * n + z * h``.
    """
    hidden = cell.hidden_size
    h_rz, h_n = F.linear(h, cell.weight_hh, cell.bias_hh).split((2 * hidden, hidden), dim=-1)
    reset, update = torch.sigmoid(x_rz + h_rz).chunk(2, dim=-1)  # [B, H] each
    candidate = torch.tanh(x_n + reset * h_n)  # [B, H]
    return torch.lerp(candidate, h, update)


def mask_links(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Zero the padded links of ``x`` (``[B, N]`` or ``[B, N, F]``), whatever they hold.

    Uses ``torch.where`` rather than a product, so NaN or inf in padded slots cannot leak, and the
    gradient w.r.t. padded entries is exactly zero.
    """
    if x.dim() == mask.dim() + 1:
        return torch.where(mask.unsqueeze(-1), x, torch.zeros((), dtype=x.dtype, device=x.device))
    return torch.where(mask, x, torch.zeros((), dtype=x.dtype, device=x.device))


def broadcast_globals(globals_: torch.Tensor, n_links: int) -> torch.Tensor:
    """Repeat the per-arm features on every link: ``[B, G] -> [B, N, G]`` (a view)."""
    return globals_.unsqueeze(1).expand(-1, n_links, -1)  # [B, N, G]


Q_AGGREGATES: tuple[str, ...] = ("mean", "sum")
"""Accepted ``q_aggregate`` values of the set-style critics (``gnn``, ``transformer``): ``"mean"``
pools the link embeddings and maps the pooled vector to Q; ``"sum"`` maps each link's embedding to
a value and sums them over the real links."""

POSITION_DIM: int = 2
"""Features added by :func:`link_position_features`."""


def link_position_features(mask: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Where each link sits in its arm: ``(i / n, 1 / n)`` with ``i`` its 1-based real-link index.

    ``i`` counts real links only (``cumsum`` of the mask), so it does not depend on where padded
    slots are; ``n`` is the arm's real link count. The pair identifies both the index and the arm
    size for any ``n`` (the tip is ``i / n = 1``); padded slots get arbitrary finite values.

    Args:
        mask: ``[B, N]`` bool, True = real link.
        dtype: floating dtype of the result.

    Returns:
        ``[B, N, 2]`` features.
    """
    index = mask.cumsum(dim=1).to(dtype)  # [B, N] 1-based index of real links
    count = mask.sum(dim=1, keepdim=True).clamp(min=1).to(dtype)  # [B, 1]
    inv = (1.0 / count).expand_as(index)  # [B, N]
    return torch.stack((index * inv, inv), dim=-1)  # [B, N, 2]


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x [B, N, D]`` over the real links of each row -> ``[B, D]``."""
    total = mask_links(x, mask).sum(dim=1)  # [B, D]
    count = mask.sum(dim=1, keepdim=True).clamp(min=1).to(x.dtype)  # [B, 1]
    return total / count
