"""``mlp``: the fixed-size baseline, one MLP over the flattened, zero-padded arm.

The input vector is ``[tokens zeroed at padded links and padded to n_max, flattened; mask as 0/1;
globals]`` (critic: also the actions, zeroed at padded links and padded to n_max). The actor's last
layer emits ``(mean, log_std)`` for each of the ``n_max`` slots; the critic's emits Q. Zeroing uses
``torch.where``, so whatever padded slots hold has no effect. ``n_max`` is fixed when the network is
built (``spec.n_max``): inputs with fewer links are padded inside ``forward``, more are rejected.

The default preset (two hidden layers of 256) is the network of the Stable-Baselines3 comparison.
``trunk`` is the stack of hidden layers; the head is the output layer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from morph.backbones.base import BackboneSpec, check_config, check_inputs, check_positive
from morph.backbones.layers import check_critic_norm, make_mlp, mask_links


@dataclass(frozen=True)
class MLPConfig:
    """Hyper-parameters of the ``mlp`` backbone."""

    hidden: int = 256
    """Width of every hidden layer."""
    layers: int = 2
    """Number of hidden layers."""
    critic_layer_norm: bool = True
    """``LayerNorm`` after every hidden ``Linear`` of the critic's MLP (the actor's is unchanged),
    as in the LayerNorm critics of recent off-policy work: it bounds the features that a jump of
    the TD targets (the first +250 success bonuses) can blow up. On by default: without it, runs
    on ``env4`` collapsed once the first bonuses entered the buffer (``docs/learning.md``)."""
    critic_batch_renorm: bool = False
    """Batch renormalisation instead, after every hidden ``Linear`` of the critic's MLP: the
    critics of CrossQ (``sac.critic_mode="crossq"``), which needs it (and
    ``critic_layer_norm=false``)."""

    def __post_init__(self) -> None:
        check_positive(hidden=self.hidden, layers=self.layers)
        check_critic_norm(self)


def _pad_links(x: torch.Tensor, n_max: int) -> torch.Tensor:
    """Zero-pad the link axis (dim 1) of ``x [B, N, ...]`` up to ``n_max``."""
    missing = n_max - x.shape[1]
    if missing == 0:
        return x
    pad = [0, 0] * (x.dim() - 2) + [0, missing]  # F.pad lists the last dim first
    return F.pad(x, pad)


def _flat_input(
    spec: BackboneSpec, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
) -> torch.Tensor:
    """``[B, n_max * F + n_max + G]``: padded-and-zeroed tokens, the mask as 0/1, the globals."""
    if tokens.shape[1] > spec.n_max:
        raise ValueError(
            f"the mlp backbone was built for at most n_max={spec.n_max} links; got a batch with "
            f"N={tokens.shape[1]} links (build it with a larger BackboneSpec.n_max)"
        )
    flat_tokens = _pad_links(mask_links(tokens, mask), spec.n_max).flatten(1)  # [B, n_max * F]
    flat_mask = _pad_links(mask.to(tokens.dtype), spec.n_max)  # [B, n_max]
    return torch.cat((flat_tokens, flat_mask, globals_), dim=-1)


class MLPActor(nn.Module):
    """Flat MLP actor: ``(mean, log_std)`` for all ``n_max`` slots, cut to the batch's ``N``."""

    def __init__(self, spec: BackboneSpec, config: MLPConfig) -> None:
        super().__init__()
        check_config(config, MLPConfig)
        self.spec = spec
        in_dim = spec.n_max * (spec.token_dim + 1) + spec.global_dim
        self.trunk = make_mlp(in_dim, config.hidden, config.layers, out_dim=None)
        self.head = nn.Linear(config.hidden, 2 * spec.n_max)

    @property
    def output_layer(self) -> nn.Module:
        """The layer that gives every slot's ``(mean, log_std)``."""
        return self.head

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-link ``(mean [B, N], log_std [B, N])``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_)
        n = tokens.shape[1]
        x = _flat_input(self.spec, tokens, mask, globals_)  # [B, D_in]
        out = self.head(self.trunk(x)).unflatten(-1, (self.spec.n_max, 2))  # [B, n_max, 2]
        return out[:, :n, 0], out[:, :n, 1]


class MLPCritic(nn.Module):
    """Flat MLP critic over ``[tokens, mask, globals, actions]`` -> Q."""

    def __init__(self, spec: BackboneSpec, config: MLPConfig) -> None:
        super().__init__()
        check_config(config, MLPConfig)
        self.spec = spec
        in_dim = spec.n_max * (spec.token_dim + 2) + spec.global_dim
        self.trunk = make_mlp(
            in_dim,
            config.hidden,
            config.layers,
            out_dim=None,
            layer_norm=config.critic_layer_norm,
            batch_renorm=config.critic_batch_renorm,
        )
        self.head = nn.Linear(config.hidden, 1)

    @property
    def output_layer(self) -> nn.Module:
        """The layer that gives Q."""
        return self.head

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor:
        """``q [B]``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_, actions)
        x = _flat_input(self.spec, tokens, mask, globals_)  # [B, D_in - n_max]
        flat_actions = _pad_links(mask_links(actions, mask), self.spec.n_max)  # [B, n_max]
        x = torch.cat((x, flat_actions), dim=-1)  # [B, D_in]
        return self.head(self.trunk(x)).squeeze(-1)  # [B]


class MLPBackbone:
    """Registry entry ``"mlp"`` (fixed ``n_max`` baseline)."""

    name: ClassVar[str] = "mlp"
    Config: ClassVar[type] = MLPConfig
    fixed_width: ClassVar[bool] = True
    """Its networks accept at most ``spec.n_max`` links (one input slot per link)."""
    compile_by_default: ClassVar[bool] = False
    presets: ClassVar[dict[str, MLPConfig]] = {
        "default": MLPConfig(hidden=256, layers=2),
        "tiny": MLPConfig(hidden=16, layers=1),
    }

    @staticmethod
    def build_actor(spec: BackboneSpec, config: MLPConfig) -> MLPActor:
        """Build the actor for ``spec`` (accepts ``N <= spec.n_max``)."""
        return MLPActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: MLPConfig) -> MLPCritic:
        """Build the critic for ``spec`` (accepts ``N <= spec.n_max``)."""
        return MLPCritic(spec, config)
