"""Test-only backbones that follow the contract, and synthetic replay batches.

* ``LinkMLPBackbone``: a per-link MLP actor and a masked-mean-pool critic (fast, exact padding
  invariance), so the SAC core is tested without depending on the real backbones;
* ``FixedQBackbone``: the same actor with a critic whose value is known in closed form,
  ``Q(s, a) = c + sum_{real i} a_i``, for hand-checking the critic target.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch
from torch import nn

from morph.backbones import BACKBONES
from morph.backbones.base import BackboneSpec
from morph.buffer import Batch
from morph.layout import GLOBAL_DIM, TOKEN_DIM

N_MAX = 4
SPEC = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=N_MAX)


@dataclass(frozen=True)
class LinkMLPConfig:
    """Config of the test backbone."""

    hidden: int = 16
    """Width of the per-link encoder."""


class LinkMLPActor(nn.Module):
    """Per link: ``[token_i, globals] -> Linear -> tanh -> Linear -> (mean_i, log_std_i)``."""

    def __init__(self, spec: BackboneSpec, config: LinkMLPConfig) -> None:
        super().__init__()
        self.trunk = nn.Sequential(
            nn.Linear(spec.token_dim + spec.global_dim, config.hidden), nn.Tanh()
        )
        self.head = nn.Linear(config.hidden, 2)

    @property
    def output_layer(self) -> nn.Module:
        return self.head

    def forward(self, tokens, mask, globals_):
        g = globals_.unsqueeze(1).expand(-1, tokens.shape[1], -1)  # [B, N, G]
        out = self.head(self.trunk(torch.cat((tokens, g), dim=-1)))  # [B, N, 2]
        return out[..., 0], out[..., 1]


class PoolCritic(nn.Module):
    """``[token_i, a_i] -> Linear -> tanh``, masked mean over links, ``[pool, globals] -> Q``."""

    def __init__(self, spec: BackboneSpec, config: LinkMLPConfig) -> None:
        super().__init__()
        self.trunk = nn.Sequential(nn.Linear(spec.token_dim + 1, config.hidden), nn.Tanh())
        self.head = nn.Linear(config.hidden + spec.global_dim, 1)

    @property
    def output_layer(self) -> nn.Module:
        return self.head

    def forward(self, tokens, mask, globals_, actions):
        zero = tokens.new_zeros(())
        x = torch.cat(
            (
                torch.where(mask[..., None], tokens, zero),
                torch.where(mask, actions, zero)[..., None],
            ),
            -1,
        )
        e = torch.where(mask[..., None], self.trunk(x), zero)  # [B, N, H]
        pooled = e.sum(1) / mask.sum(1, keepdim=True).clamp(min=1)  # [B, H]
        return self.head(torch.cat((pooled, globals_), dim=-1)).squeeze(-1)  # [B]


class LinkMLPBackbone:
    """Registry-style test backbone."""

    name: ClassVar[str] = "test-linkmlp"
    presets: ClassVar[dict[str, LinkMLPConfig]] = {
        "default": LinkMLPConfig(),
        "tiny": LinkMLPConfig(hidden=8),
    }

    @staticmethod
    def build_actor(spec: BackboneSpec, config: LinkMLPConfig) -> nn.Module:
        return LinkMLPActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: LinkMLPConfig) -> nn.Module:
        return PoolCritic(spec, config)


class FixedQCritic(nn.Module):
    """``Q(s, a) = c + sum_{real i} a_i`` with ``c`` a (trainable) scalar parameter."""

    def __init__(self, spec: BackboneSpec, config: LinkMLPConfig) -> None:
        super().__init__()
        self.trunk = nn.Identity()
        self.c = nn.Parameter(torch.tensor(FixedQBackbone.C))

    @property
    def output_layer(self) -> nn.Module:
        return self  # its one parameter is its output

    def forward(self, tokens, mask, globals_, actions):
        return self.c + torch.where(mask, actions, actions.new_zeros(())).sum(-1)  # [B]


class FixedQBackbone(LinkMLPBackbone):
    """The test actor with :class:`FixedQCritic`."""

    name: ClassVar[str] = "test-fixedq"
    C: ClassVar[float] = 3.0

    @staticmethod
    def build_critic(spec: BackboneSpec, config: LinkMLPConfig) -> nn.Module:
        return FixedQCritic(spec, config)


BACKBONE_CASES: list[tuple[object, str]] = [(LinkMLPBackbone, "default")] + [
    (name, "tiny") for name in sorted(BACKBONES)
]
"""(backbone, preset) pairs the core tests run on: the test backbone and every registered one."""


def make_batch(
    n_links: Sequence[int],
    *,
    seed: int = 0,
    n_max: int = N_MAX,
    terminated: Sequence[bool] | None = None,
    truncated: Sequence[bool] | None = None,
    group: Sequence[int] | None = None,
    pad_value: float = 0.0,
) -> Batch:
    """A synthetic :class:`Batch` with one sample per entry of ``n_links`` (real links first)."""
    b = len(n_links)
    gen = torch.Generator().manual_seed(seed)
    mask = torch.arange(n_max)[None, :] < torch.tensor(n_links)[:, None]  # [B, N]
    tokens = torch.randn((b, n_max, TOKEN_DIM), generator=gen)  # [B, N, F]
    next_tokens = torch.randn((b, n_max, TOKEN_DIM), generator=gen)  # [B, N, F]
    actions = torch.rand((b, n_max), generator=gen) * 2 - 1  # [B, N]
    pad = torch.tensor(pad_value)
    tokens = torch.where(mask[..., None], tokens, pad)
    next_tokens = torch.where(mask[..., None], next_tokens, pad)
    actions = torch.where(mask, actions, torch.tensor(0.0))
    return Batch(
        tokens=tokens,
        mask=mask,
        globals=torch.rand((b, GLOBAL_DIM), generator=gen),
        actions=actions,
        reward=torch.randn((b,), generator=gen),
        next_tokens=next_tokens,
        next_globals=torch.rand((b, GLOBAL_DIM), generator=gen),
        terminated=torch.tensor(terminated if terminated is not None else [False] * b),
        truncated=torch.tensor(truncated if truncated is not None else [False] * b),
        group=torch.tensor(group if group is not None else [0] * b, dtype=torch.int64),
    )
