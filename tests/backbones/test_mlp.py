"""Tests of the mlp backbone: fixed n_max, padding inside forward, the SB3-sized default."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from morph.backbones.mlp import MLPBackbone, MLPConfig

from .batches import make_batch, make_spec


def test_default_is_256x256_and_trunk_is_the_hidden_layers() -> None:
    spec = make_spec(5)
    actor = MLPBackbone.build_actor(spec, MLPBackbone.presets["default"])
    critic = MLPBackbone.build_critic(spec, MLPBackbone.presets["default"])
    for module, out in ((actor, 2 * 5), (critic, 1)):
        widths = [m.out_features for m in module.trunk if isinstance(m, nn.Linear)]
        assert widths == [256, 256]
        assert module.head.out_features == out
    # Input: n_max tokens of 4, the mask (n_max), globals (1); the critic adds n_max actions.
    assert actor.trunk[0].in_features == 5 * 4 + 5 + 1
    assert critic.trunk[0].in_features == 5 * 4 + 5 + 1 + 5


@pytest.mark.parametrize("role", ["actor", "critic"])
def test_fewer_links_are_padded_inside_forward(role: str) -> None:
    spec = make_spec(6)
    torch.manual_seed(0)
    builder = MLPBackbone.build_actor if role == "actor" else MLPBackbone.build_critic
    module = builder(spec, MLPBackbone.presets["tiny"]).double()
    short = make_batch([3, 1], 3, seed=1)
    padded = short._replace(
        tokens=F.pad(short.tokens, (0, 0, 0, 3)),
        mask=F.pad(short.mask, (0, 3), value=False),
        actions=F.pad(short.actions, (0, 3)),
    )
    if role == "actor":
        out_short = module(short.tokens, short.mask, short.globals_)
        out_padded = module(padded.tokens, padded.mask, padded.globals_)
        for o_s, o_p in zip(out_short, out_padded, strict=True):
            assert o_s.shape == (2, 3)
            torch.testing.assert_close(o_s, o_p[:, :3], rtol=0, atol=0)
    else:
        q_short = module(short.tokens, short.mask, short.globals_, short.actions)
        q_padded = module(padded.tokens, padded.mask, padded.globals_, padded.actions)
        torch.testing.assert_close(q_short, q_padded, rtol=0, atol=0)


def test_mask_is_an_input() -> None:
    """Two arms with equal (zero) tokens but different link counts are told apart."""
    spec = make_spec(4)
    torch.manual_seed(2)
    actor = MLPBackbone.build_actor(spec, MLPBackbone.presets["tiny"]).double()
    tokens = torch.zeros(2, 4, 4, dtype=torch.float64)
    mask = torch.tensor([[True, True, False, False], [True, True, True, False]])
    mean, _ = actor(tokens, mask, torch.zeros(2, 1, dtype=torch.float64))
    assert not torch.equal(mean[0, :2], mean[1, :2])


@pytest.mark.parametrize("overrides", [{"hidden": 0}, {"layers": -1}, {"hidden": "256"}])
def test_config_is_validated(overrides: dict[str, object]) -> None:
    with pytest.raises(ValueError, match="must be a positive int"):
        MLPConfig(**overrides)  # type: ignore[arg-type]
