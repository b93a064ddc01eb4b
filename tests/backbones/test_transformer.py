"""Tests of the transformer backbone: masked attention, the position encodings, the config."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
import torch
from torch import nn

from morph.backbones.transformer import SMALL_N, TransformerBackbone, TransformerConfig, encode
from morph.morphology import MAX_LINKS

from .batches import make_batch, make_spec


def _actor(**overrides: Any) -> nn.Module:
    config = dataclasses.replace(TransformerBackbone.presets["tiny"], **overrides)
    torch.manual_seed(0)
    return TransformerBackbone.build_actor(make_spec(4), config).double()


@pytest.mark.parametrize(("preset", "layers"), [("default", 1), ("two-layer", 2)])
def test_encoder_is_a_torch_transformer_encoder(preset: str, layers: int) -> None:
    actor = TransformerBackbone.build_actor(make_spec(4), TransformerBackbone.presets[preset])
    encoder = actor.trunk.encoder
    assert isinstance(encoder, nn.TransformerEncoder)
    assert len(encoder.layers) == layers and not encoder.use_nested_tensor
    layer = encoder.layers[0]
    assert layer.self_attn.batch_first and layer.self_attn.num_heads == 4
    assert layer.linear1.out_features == 128 and layer.self_attn.embed_dim == 64


@pytest.mark.parametrize("position", ["fraction", "learned"])
def test_link_order_matters(position: str) -> None:
    """With a position encoding the actor is not permutation-equivariant over links."""
    actor = _actor(position=position)
    batch = make_batch([4], 4, seed=1)
    mean, _ = actor(batch.tokens, batch.mask, batch.globals_)
    flipped, _ = actor(batch.tokens.flip(1), batch.mask, batch.globals_)
    assert not torch.allclose(flipped.flip(1), mean)


def test_learned_positions_stop_at_max_links() -> None:
    actor = _actor(position="learned")
    batch = make_batch([MAX_LINKS + 1], MAX_LINKS + 1)
    with pytest.raises(ValueError, match="at most MAX_LINKS=16 links"):
        actor(batch.tokens, batch.mask, batch.globals_)
    ok = make_batch([MAX_LINKS], MAX_LINKS)
    assert torch.isfinite(actor(ok.tokens, ok.mask, ok.globals_)[0]).all()


def test_dropout_is_wired_and_off_by_default() -> None:
    batch = make_batch([4, 2], 4, seed=2)
    actor = _actor(dropout=0.5)
    train = actor(batch.tokens, batch.mask, batch.globals_)[0]
    actor.eval()
    with torch.no_grad():
        evaluated = actor(batch.tokens, batch.mask, batch.globals_)[0]
    assert not torch.allclose(train, evaluated)
    assert TransformerBackbone.presets["default"].dropout == 0.0


@pytest.mark.parametrize("q_aggregate", ["mean", "sum"])
def test_q_aggregate(q_aggregate: str) -> None:
    config = dataclasses.replace(TransformerBackbone.presets["tiny"], q_aggregate=q_aggregate)
    torch.manual_seed(3)
    critic = TransformerBackbone.build_critic(make_spec(5), config).double()
    batch = make_batch([5, 2], 5, seed=4)
    q = critic(batch.tokens, batch.mask, batch.globals_, batch.actions)
    x = torch.cat((batch.tokens, batch.globals_.unsqueeze(1).expand(-1, 5, -1)), dim=-1)
    h = critic.trunk(torch.cat((x, batch.actions.unsqueeze(-1)), dim=-1), batch.mask)  # [B, N, D]
    arms = [h[0, :5], h[1, :2]]
    if q_aggregate == "mean":
        expected = torch.stack([critic.head(a.mean(0)).squeeze(-1) for a in arms])
    else:
        expected = torch.stack([critic.head(a).sum() for a in arms])
    torch.testing.assert_close(q, expected)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"d_model": 10, "heads": 4}, "heads=4 must divide d_model=10"),
        ({"layers": 0}, "layers must be a positive int"),
        ({"dropout": 1.0}, "dropout must be in"),
        ({"position": "rotary"}, "position must be one of"),
        ({"attention": "flash"}, "attention must be one of"),
        ({"q_aggregate": "max"}, "q_aggregate must be one of"),
        ({"head_layers": -1}, "head_layers must be an int >= 0"),
    ],
)
def test_config_is_validated(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TransformerConfig(**overrides)  # type: ignore[arg-type]


@pytest.mark.parametrize("role", ["actor", "critic"])
def test_inference_mode_float32_matches_training_mode(role: str) -> None:
    """Acting uses eval + inference mode, where PyTorch may take its fused encoder fast path."""
    torch.manual_seed(5)
    config = TransformerBackbone.presets["default"]
    builder = (
        TransformerBackbone.build_actor if role == "actor" else TransformerBackbone.build_critic
    )
    module = builder(make_spec(6), config)
    batch = make_batch([6, 2, 1, 4], 6, seed=6, dtype=torch.float32).with_garbage(seed=7)
    args: tuple[torch.Tensor, ...] = (batch.tokens, batch.mask, batch.globals_)
    args += (batch.actions,) if role == "critic" else ()
    train = module(*args)
    module.eval()
    with torch.inference_mode():
        evaluated = module(*args)
    if role == "actor":
        for o_t, o_e in zip(train, evaluated, strict=True):
            assert torch.isfinite(o_e).all()
            torch.testing.assert_close(o_e[batch.mask], o_t[batch.mask], rtol=1e-5, atol=1e-5)
    else:
        torch.testing.assert_close(evaluated, train, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("n", [1, 3, SMALL_N, SMALL_N + 1])
def test_encode_is_the_torch_encoder_forward(n: int) -> None:
    """:func:`encode` (links-first attention up to SMALL_N links) equals the module's forward, in
    values and in gradients, whatever the padding."""
    config = dataclasses.replace(TransformerBackbone.presets["tiny"], layers=2, heads=2)
    torch.manual_seed(1)
    encoder = TransformerBackbone.build_actor(make_spec(n), config).trunk.encoder.double()
    h = torch.randn(6, n, config.d_model, dtype=torch.float64, requires_grad=True)
    mask = torch.rand(6, n, generator=torch.Generator().manual_seed(2)) < 0.6
    mask[:, 0] = True
    ours = encode(encoder, h, mask)
    theirs = encoder(h, src_key_padding_mask=~mask)
    torch.testing.assert_close(ours, theirs)
    weights = torch.randn_like(ours)
    grad_ours = torch.autograd.grad((ours * weights).sum(), (h, *encoder.parameters()))
    grad_theirs = torch.autograd.grad((theirs * weights).sum(), (h, *encoder.parameters()))
    for a, b in zip(grad_ours, grad_theirs, strict=True):
        torch.testing.assert_close(a, b)


def test_torch_attention_is_the_same_function() -> None:
    batch = make_batch([4, 2, 1], 4, seed=3)
    ours = _actor(layers=2)(batch.tokens, batch.mask, batch.globals_)
    theirs = _actor(layers=2, attention="torch")(batch.tokens, batch.mask, batch.globals_)
    for a, b in zip(ours, theirs, strict=True):
        torch.testing.assert_close(a[batch.mask], b[batch.mask])
