"""Tests of the gru backbone (Rec-SAC): the masked GRU is a GRU, and the presets are the paper's."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

from morph.backbones import count_parameters
from morph.backbones.gru import GRUActor, GRUBackbone, GRUConfig, GRUCritic, MaskedGRU

from .batches import make_batch, make_spec


def _reference(masked: MaskedGRU, bidirectional: bool) -> nn.GRU:
    """An ``nn.GRU`` with the same weights as ``masked``."""
    hidden = masked.forward_cell.hidden_size
    gru = nn.GRU(
        masked.forward_cell.input_size, hidden, batch_first=True, bidirectional=bidirectional
    )
    cells = [masked.forward_cell] + ([masked.backward_cell] if bidirectional else [])
    with torch.no_grad():
        for suffix, cell in zip(["", "_reverse"], cells, strict=False):
            assert cell is not None
            for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                getattr(gru, f"{name}_l0{suffix}").copy_(getattr(cell, name))
    return gru.double()


@pytest.mark.parametrize("bidirectional", [False, True])
def test_masked_gru_matches_packed_nn_gru(bidirectional: bool) -> None:
    torch.manual_seed(0)
    masked = MaskedGRU(5, 7, bidirectional).double()
    reference = _reference(masked, bidirectional)
    lengths = torch.tensor([4, 1, 6, 3])
    x = torch.randn(4, 6, 5, dtype=torch.float64)
    mask = torch.arange(6).expand(4, 6) < lengths.unsqueeze(1)
    out, last = masked(x, mask)
    packed = pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
    ref_packed, ref_h = reference(packed)
    ref_out, _ = pad_packed_sequence(ref_packed, batch_first=True, total_length=6)
    # h_n: [directions, B, H]; MaskedGRU's last concatenates the directions.
    torch.testing.assert_close(last, torch.cat(list(ref_h), dim=-1))
    torch.testing.assert_close(out[mask], ref_out[mask])
    assert out.shape == (4, 6, masked.output_size) == (4, 6, 7 * (2 if bidirectional else 1))


def test_static_input_is_a_constant_prefix_of_every_link_input() -> None:
    torch.manual_seed(2)
    with_static = MaskedGRU(3, 4, bidirectional=True, static_size=5).double()
    plain = MaskedGRU(5 + 3, 4, bidirectional=True).double()
    plain.load_state_dict(with_static.state_dict())
    x = torch.randn(3, 6, 3, dtype=torch.float64)
    static = torch.randn(3, 5, dtype=torch.float64)
    mask = torch.arange(6).expand(3, 6) < torch.tensor([[6], [2], [4]])
    concatenated = torch.cat((static.unsqueeze(1).expand(-1, 6, -1), x), dim=-1)  # [B, N, 8]
    for got, expected in zip(with_static(x, mask, static), plain(concatenated, mask), strict=True):
        torch.testing.assert_close(got, expected)
    with pytest.raises(ValueError, match="static must have shape"):
        with_static(x, mask)


def test_context_is_the_state_after_the_last_real_link() -> None:
    torch.manual_seed(1)
    masked = MaskedGRU(3, 4).double()
    x = torch.randn(2, 5, 3, dtype=torch.float64)
    mask = torch.tensor([[True] * 3 + [False] * 2, [True] * 5])
    out, last = masked(x, mask)
    torch.testing.assert_close(last[0], out[0, 2])
    torch.testing.assert_close(last[1], out[1, 4])
    torch.testing.assert_close(out[0, 3], out[0, 2])  # padded links keep the state


def test_paper_preset_is_gru_28_and_mlp_4x1024() -> None:
    config = GRUBackbone.presets["paper"]
    spec = make_spec(4)
    actor = GRUBackbone.build_actor(spec, config)
    critic = GRUBackbone.build_critic(spec, config)
    assert isinstance(actor, GRUActor) and isinstance(critic, GRUCritic)
    for gru in (actor.trunk, actor.decoder, critic.trunk):
        assert gru.forward_cell.hidden_size == 28 and gru.backward_cell is None
    widths = [m.out_features for m in actor.context_mlp if isinstance(m, nn.Linear)]
    assert widths == [1024] * 4
    widths = [m.out_features for m in critic.head if isinstance(m, nn.Linear)]
    assert widths == [1024] * 4 + [1]
    assert count_parameters(actor) > count_parameters(actor.trunk) > 0
    # the paper's critics have no LayerNorm; that deviation is the "paper-ln" preset
    assert not any(isinstance(m, nn.LayerNorm) for m in critic.modules())
    ln = GRUBackbone.build_critic(spec, GRUBackbone.presets["paper-ln"])
    assert any(isinstance(m, nn.LayerNorm) for m in ln.modules())
    assert GRUBackbone.presets["paper-ln"] == dataclasses.replace(config, critic_layer_norm=True)


def test_trunk_is_the_token_encoder() -> None:
    actor = GRUBackbone.build_actor(make_spec(3), GRUBackbone.presets["tiny"])
    critic = GRUBackbone.build_critic(make_spec(3), GRUBackbone.presets["tiny"])
    assert actor.trunk.forward_cell.input_size == 4 + 1  # token + globals
    assert critic.trunk.forward_cell.input_size == 4 + 1  # token + action


def test_actions_and_context_reach_every_link() -> None:
    """The base joint's action depends on the tip token (through the context), and Q on every action."""
    spec = make_spec(4)
    torch.manual_seed(2)
    actor = GRUBackbone.build_actor(spec, GRUBackbone.presets["tiny"]).double()
    critic = GRUBackbone.build_critic(spec, GRUBackbone.presets["tiny"]).double()
    batch = make_batch([4], 4, seed=3)
    tokens = batch.tokens.clone().requires_grad_(True)
    actions = batch.actions.clone().requires_grad_(True)
    actor(tokens, batch.mask, batch.globals_)[0][0, 0].backward()
    assert tokens.grad is not None and tokens.grad[0, 3].abs().sum() > 0
    critic(batch.tokens, batch.mask, batch.globals_, actions).sum().backward()
    assert actions.grad is not None and (actions.grad[0] != 0).all()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"gru_hidden": 0}, "gru_hidden must be a positive int"),
        ({"mlp_layers": 1.5}, "mlp_layers must be a positive int"),
        ({"mlp_hidden": True}, "mlp_hidden must be a positive int"),
        ({"bidirectional": 1}, "bidirectional must be a bool"),
    ],
)
def test_config_is_validated(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GRUConfig(**overrides)  # type: ignore[arg-type]
