"""Fine-tuning: what each mode freezes (the same part of every backbone), and the carried alpha."""

from __future__ import annotations

import math

import pytest
import torch

from morph.backbones import BACKBONES
from morph.sac import SACAgent, SACConfig

from .helpers import SPEC, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]


def _agent(name: str, **sac: object) -> SACAgent:
    return SACAgent(name, SPEC, "tiny", SACConfig(batch_size=8, **sac), seed=0)  # type: ignore[arg-type]


def _ids(module: torch.nn.Module) -> set[int]:
    return {id(p) for p in module.parameters()}


def _trainable(module: torch.nn.Module) -> set[int]:
    return {id(p) for p in module.parameters() if p.requires_grad}


@pytest.mark.parametrize("name", sorted(BACKBONES))
@pytest.mark.parametrize("mode", ["full", "frozen-trunk", "heads"])
def test_each_mode_freezes_the_trunks_it_names(name: str, mode: str) -> None:
    agent = _agent(name)
    agent.set_finetune_mode(mode)
    actor_out = _ids(agent.actor.output_layer)
    expect_actor = _ids(agent.actor) if mode == "full" else actor_out
    assert _trainable(agent.actor) == expect_actor
    for critic in agent.critics:
        expect = _ids(critic.output_layer) if mode == "heads" else _ids(critic)
        assert _trainable(critic) == expect
    counts = agent.parameter_counts()
    if mode != "full":
        # the frozen part is the bulk of the actor for every backbone, not a sliver
        assert counts["actor_trainable"] < 0.5 * counts["actor"]
    if mode == "heads":
        assert counts["critic_trainable"] < 0.5 * counts["critic"]


@pytest.mark.parametrize("name", sorted(BACKBONES))
def test_heads_mode_updates_only_the_output_layers(name: str) -> None:
    agent = _agent(name)
    agent.set_finetune_mode("heads")
    before = {
        n: p.detach().clone()
        for n, p in [*agent.actor.named_parameters(), *agent.critics.named_parameters()]
    }
    for seed in range(3):
        agent.update(make_batch(MIXED, seed=seed))
    changed = {
        n
        for n, p in [*agent.actor.named_parameters(), *agent.critics.named_parameters()]
        if not torch.equal(p, before[n])
    }
    trainable = {
        n
        for n, p in [*agent.actor.named_parameters(), *agent.critics.named_parameters()]
        if p.requires_grad
    }
    assert changed and changed <= trainable


@pytest.mark.parametrize(
    ("saved_groups", "new_groups", "mode"),
    [
        (1, 1, "auto-shared"),
        (2, 2, "auto-per-group"),
        (2, 1, "auto-shared"),
        (2, 3, "auto-per-group"),
    ],
)
def test_carry_alpha_copies_groups_or_their_mean(
    saved_groups: int, new_groups: int, mode: str
) -> None:
    pre = SACAgent("gru", SPEC, "tiny", SACConfig(alpha_mode="auto-per-group"), num_groups=2)
    values = torch.tensor([-3.0, -1.0])[:saved_groups]
    state = pre.state_dict()
    state["alpha"] = {**state["alpha"], "log_alpha": values}
    agent = SACAgent("gru", SPEC, "tiny", SACConfig(alpha_mode=mode), num_groups=new_groups)
    assert torch.allclose(agent.alpha.log_alpha(), torch.zeros(new_groups))  # init_alpha = 1
    carried = agent.carry_alpha(state)
    if saved_groups == new_groups and mode == "auto-per-group":
        expect = values.tolist()
    else:
        expect = [float(values.mean())] * new_groups
    assert carried == pytest.approx(expect)
    assert agent.alpha.log_alpha().tolist() == pytest.approx(expect)
    # the temperature keeps learning from there
    agent.update(make_batch(MIXED, group=[i % new_groups for i in range(len(MIXED))]))
    assert all(math.isfinite(v) for v in agent.alpha.log_alpha().tolist())


def test_carry_alpha_refuses_non_finite_values() -> None:
    agent = SACAgent("gru", SPEC, "tiny", SACConfig())
    state = agent.state_dict()
    state["alpha"] = {**state["alpha"], "log_alpha": torch.tensor([float("nan")])}
    with pytest.raises(ValueError, match="finite"):
        agent.carry_alpha(state)
