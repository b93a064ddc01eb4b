"""``gru``: Rec-SAC, the seed paper's sequence networks over the links (base to tip).

Actor (the paper's Fig. "architecture"): an *encoder* GRU reads the link tokens, each concatenated
with the arm's globals, base to tip; its hidden state after the last real link is the arm's context.
A deep MLP transforms the context; a *decoder* GRU then runs over the links again, its input at link
``i`` being ``[MLP(context), token_i, globals]``, and a linear head turns its per-link output into
that joint's ``(mean, log_std)``. Feeding the context to every decoder step (rather than only as
its initial state) keeps the whole-arm summary equally close to the base and the tip joints.

Critic: a GRU over ``[token_i, action_i]``, its hidden state after the last real link concatenated
with the globals, then a deep MLP to Q.

Both GRUs are :class:`MaskedGRU`: an unrolled loop over the links with a masked update
``h = where(mask_i, step(x_i, h), h)``, so a padded link leaves the state untouched wherever it sits
(no ``pack_padded_sequence``, no gather by lengths, no reliance on real links coming first). The
input projections of all links are computed in one matrix product before the loop, and the
decoder's context, the same at every link, is projected once per arm instead of once per link; the
gate arithmetic is PyTorch's GRU (checked against ``nn.GRU`` in ``tests/backbones/test_gru.py``)
on the weights of an ``nn.GRUCell``. Unlike ``nn.GRU`` (no vmap batching rule) and ``nn.GRUCell``
(a slow per-sample vmap fallback) it runs natively under :func:`torch.func.vmap`. As the decoder
it projects the context once instead of feeding ``[context, link]`` to every step
(``python -m morph.bench backbones --cases gru:default --compare-gru`` compares it with
``nn.GRU`` and an ``nn.GRUCell`` loop; figures in ``docs/benchmarks.md``).

``trunk`` is the encoder GRU (the actor's) or the GRU (the critic's): the modules that read tokens.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from morph.backbones.base import BackboneSpec, check_config, check_inputs, check_positive
from morph.backbones.layers import (
    broadcast_globals,
    check_critic_norm,
    gru_step,
    make_mlp,
    mask_links,
)


@dataclass(frozen=True)
class GRUConfig:
    """Hyper-parameters of the ``gru`` backbone."""

    gru_hidden: int = 32
    """Hidden units of every GRU (per direction)."""
    mlp_hidden: int = 256
    """Width of the deep MLP's hidden layers (actor: on the context; critic: to Q)."""
    mlp_layers: int = 2
    """Hidden layers of the deep MLP."""
    bidirectional: bool = False
    """Also run each GRU tip to base and concatenate both directions. The context is then
    ``[h_fwd after the last real link, h_bwd after the first]``; per-link outputs see the whole arm.
    Off in the paper."""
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
        check_positive(
            gru_hidden=self.gru_hidden, mlp_hidden=self.mlp_hidden, mlp_layers=self.mlp_layers
        )
        if not isinstance(self.bidirectional, bool):
            raise ValueError(f"bidirectional must be a bool; got {self.bidirectional!r}")
        check_critic_norm(self)


def _scan(
    cell: nn.GRUCell, gates_x: torch.Tensor, mask: torch.Tensor, order: Sequence[int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """Run the GRU of ``cell``'s weights over links in ``order``, skipping padded links.

    Args:
        cell: holds ``weight_hh [3H, H]`` and ``bias_hh [3H]`` (gate order r, z, n as in PyTorch).
        gates_x: ``[B, N, 3H]`` input projections ``W_ih x_i + b_ih`` of every link.
        mask: ``[B, N]`` bool, True = real link.
        order: link indices in scan order.

    Returns:
        ``(outputs [B, N, H], last [B, H])``: the state after each link (padded links repeat the
        previous state) and the state after the last real link in ``order``.
    """
    hidden = cell.hidden_size
    # Split and unbind once: slicing inside the loop would zero-fill a full-size gradient per slice.
    x_rz, x_n = gates_x.split((2 * hidden, hidden), dim=-1)  # [B, N, 2H], [B, N, H]
    x_rz, x_n, links = x_rz.unbind(1), x_n.unbind(1), mask.unsqueeze(-1).unbind(1)
    h = gates_x.new_zeros(gates_x.shape[0], hidden)  # [B, H]
    outputs: list[torch.Tensor] = [h] * gates_x.shape[1]
    for i in order:
        h = torch.where(links[i], gru_step(cell, x_rz[i], x_n[i], h), h)  # [B, H]
        outputs[i] = h
    return torch.stack(outputs, dim=1), h


class MaskedGRU(nn.Module):
    """A (bi)directional GRU over links whose padded links leave the hidden state unchanged.

    The input at link ``i`` is ``[static, x_i]``: an optional per-arm vector ``static [B, S]``
    (the same at every link, projected once) followed by the link's own features ``x_i``.

    Args:
        input_size: features per link (``x_i``).
        hidden_size: hidden units per direction.
        bidirectional: also run tip to base and concatenate.
        static_size: features of ``static`` (0: no static input).
    """

    def __init__(
        self, input_size: int, hidden_size: int, bidirectional: bool = False, static_size: int = 0
    ) -> None:
        super().__init__()
        self.static_size = static_size
        self.forward_cell = nn.GRUCell(static_size + input_size, hidden_size)
        self.backward_cell = (
            nn.GRUCell(static_size + input_size, hidden_size) if bidirectional else None
        )
        self.output_size = hidden_size * (2 if bidirectional else 1)

    def _gates_x(
        self, cell: nn.GRUCell, x: torch.Tensor, static: torch.Tensor | None
    ) -> torch.Tensor:
        """``W_ih [static, x_i] + b_ih`` for every link: ``[B, N, 3H]``."""
        if self.static_size == 0:
            return F.linear(x, cell.weight_ih, cell.bias_ih)
        if static is None or static.shape[-1] != self.static_size:
            raise ValueError(f"static must have shape [B, {self.static_size}]")
        w_static, w_link = cell.weight_ih.split((self.static_size, x.shape[-1]), dim=1)
        per_arm = F.linear(static, w_static).unsqueeze(1)  # [B, 1, 3H]
        return F.linear(x, w_link, cell.bias_ih) + per_arm  # [B, N, 3H]

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor, static: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Scan ``x [B, N, I]`` (and ``static [B, S]``) under ``mask [B, N]``.

        Returns:
            ``(outputs [B, N, D], last [B, D])`` with ``D = output_size``: the per-link states and
            the final state of each direction.
        """
        n = x.shape[1]
        gates = self._gates_x(self.forward_cell, x, static)  # [B, N, 3H]
        out, last = _scan(self.forward_cell, gates, mask, range(n))  # [B, N, H], [B, H]
        if self.backward_cell is None:
            return out, last
        gates = self._gates_x(self.backward_cell, x, static)  # [B, N, 3H]
        out_b, last_b = _scan(self.backward_cell, gates, mask, range(n - 1, -1, -1))
        return torch.cat((out, out_b), dim=-1), torch.cat((last, last_b), dim=-1)


class GRUActor(nn.Module):
    """Rec-SAC actor: encoder GRU -> deep MLP on the context -> decoder GRU -> per-link head."""

    def __init__(self, spec: BackboneSpec, config: GRUConfig) -> None:
        super().__init__()
        check_config(config, GRUConfig)
        self.spec = spec
        link_dim = spec.token_dim + spec.global_dim
        self.trunk = MaskedGRU(link_dim, config.gru_hidden, config.bidirectional)
        self.context_mlp = make_mlp(
            self.trunk.output_size, config.mlp_hidden, config.mlp_layers, out_dim=None
        )
        self.decoder = MaskedGRU(
            link_dim, config.gru_hidden, config.bidirectional, static_size=config.mlp_hidden
        )
        self.head = nn.Linear(self.decoder.output_size, 2)

    @property
    def output_layer(self) -> nn.Module:
        """The layer that turns the decoder's per-link state into ``(mean, log_std)``."""
        return self.head

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-link ``(mean [B, N], log_std [B, N])``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_)
        n = tokens.shape[1]
        links = torch.cat(
            (mask_links(tokens, mask), broadcast_globals(globals_, n)), dim=-1
        )  # [B, N, F + G]
        _, context = self.trunk(links, mask)  # [B, D]
        context = self.context_mlp(context)  # [B, C]
        per_link, _ = self.decoder(links, mask, static=context)  # [B, N, D]; input [C, F + G]
        out = self.head(per_link)  # [B, N, 2]
        return out[..., 0], out[..., 1]


class GRUCritic(nn.Module):
    """Rec-SAC critic: GRU over ``[token, action]`` -> last real state + globals -> deep MLP -> Q."""

    def __init__(self, spec: BackboneSpec, config: GRUConfig) -> None:
        super().__init__()
        check_config(config, GRUConfig)
        self.spec = spec
        self.trunk = MaskedGRU(spec.token_dim + 1, config.gru_hidden, config.bidirectional)
        self.head = make_mlp(
            self.trunk.output_size + spec.global_dim,
            config.mlp_hidden,
            config.mlp_layers,
            1,
            layer_norm=config.critic_layer_norm,
            batch_renorm=config.critic_batch_renorm,
        )

    @property
    def output_layer(self) -> nn.Module:
        """The last ``Linear`` of the deep MLP, which gives Q."""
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
        links = torch.cat(
            (mask_links(tokens, mask), mask_links(actions, mask).unsqueeze(-1)), dim=-1
        )  # [B, N, F + 1]
        _, summary = self.trunk(links, mask)  # [B, D]
        return self.head(torch.cat((summary, globals_), dim=-1)).squeeze(-1)  # [B]


class GRUBackbone:
    """Registry entry ``"gru"`` (Rec-SAC)."""

    name: ClassVar[str] = "gru"
    Config: ClassVar[type] = GRUConfig
    compile_by_default: ClassVar[bool] = True
    """``torch.compile`` of the update pays for its one-off compilation here
    (``docs/benchmarks.md``, "Training throughput"); ``morph.train`` compiles runs of at least
    :data:`morph.train.AUTO_COMPILE_MIN_STEPS` steps on the CPU."""
    fixed_width: ClassVar[bool] = False
    presets: ClassVar[dict[str, GRUConfig]] = {
        # CPU-friendly: hidden 32 (not 64) halves the two recurrences, which dominate the actor.
        "default": GRUConfig(gru_hidden=32, mlp_hidden=256, mlp_layers=2),
        # Exactly the paper's networks: GRU hidden 28, 4 x 1024 MLPs, plain critics.
        "paper": GRUConfig(gru_hidden=28, mlp_hidden=1024, mlp_layers=4, critic_layer_norm=False),
        # The paper's sizes with morph's LayerNorm critics (a deviation, hence its own name).
        "paper-ln": GRUConfig(gru_hidden=28, mlp_hidden=1024, mlp_layers=4),
        "tiny": GRUConfig(gru_hidden=8, mlp_hidden=16, mlp_layers=1),
    }

    @staticmethod
    def build_actor(spec: BackboneSpec, config: GRUConfig) -> GRUActor:
        """Build the actor for ``spec``."""
        return GRUActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: GRUConfig) -> GRUCritic:
        """Build the critic for ``spec``."""
        return GRUCritic(spec, config)
