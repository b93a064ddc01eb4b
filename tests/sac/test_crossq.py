"""CrossQ critics (``sac.critic_mode="crossq"``): joint pass, no target critics, clear errors."""

from __future__ import annotations

import io

import pytest
import torch

from morph.backbones import BACKBONES, get_backbone
from morph.sac import SACAgent, SACConfig, losses

from .helpers import SPEC, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]
CROSSQ = {"critic_layer_norm": False, "critic_batch_renorm": True}


def _crossq_agent(name: str, **sac: object) -> SACAgent:
    config = get_backbone(name).Config(**{**vars(get_backbone(name).presets["tiny"]), **CROSSQ})
    return SACAgent(name, SPEC, config, SACConfig(critic_mode="crossq", **sac), seed=0)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", sorted(BACKBONES))
def test_updates_without_target_critics_and_with_shared_statistics(name: str) -> None:
    agent = _crossq_agent(name)
    targets = [t.detach().clone() for t in agent.target_critics.parameters()]
    norms = [m for m in agent.critics[0].modules() if type(m).__name__ == "BatchRenorm1d"]
    assert norms and all(int(m.steps) == 0 for m in norms)
    for seed in range(3):
        stats = agent.update(make_batch(MIXED, seed=seed))
        assert torch.isfinite(stats.critic_loss) and torch.isfinite(stats.actor_loss)
    # one joint pass per update: the statistics saw (s, a) and (s', a') together
    assert all(int(m.steps) == 3 for m in norms)
    assert not agent.critics.training  # the actor's loss reads the running statistics
    for before, after in zip(targets, agent.target_critics.parameters(), strict=True):
        assert torch.equal(before, after)  # never Polyak-updated


def test_the_joint_pass_is_what_the_target_bootstraps_from() -> None:
    agent = _crossq_agent("gru")
    batch = make_batch(MIXED, seed=1, terminated=[True] + [False] * 7)
    noise = torch.zeros(len(MIXED), SPEC.n_max)
    alpha = torch.full((len(MIXED),), 0.2)
    loss = losses.crossq_critic_loss(agent.nets, batch, noise, alpha, agent.config).loss
    # the same numbers by hand: both halves through one training-mode pass
    agent2 = _crossq_agent("gru")
    mean, log_std = agent2.policy(batch.next_tokens, batch.mask, batch.next_globals)
    from morph.sac.distributions import sample_masked_tanh_gaussian

    nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
    cat = lambda a, b: torch.cat((a, b))  # noqa: E731
    agent2.critics.train()
    qs = [
        c(cat(batch.tokens, batch.next_tokens), cat(batch.mask, batch.mask),
          cat(batch.globals, batch.next_globals), cat(batch.actions, nxt.action)).split(8)
        for c in agent2.critics
    ]  # fmt: skip
    soft_v = torch.minimum(qs[0][1], qs[1][1]) - alpha * nxt.log_prob
    y = batch.reward + 0.99 * (~batch.terminated).float() * soft_v
    expected = sum(((q[0] - y.detach()) ** 2).mean() for q in qs)
    torch.testing.assert_close(loss, expected)


def test_state_round_trip_keeps_the_statistics() -> None:
    agent = _crossq_agent("mlp")
    for seed in range(2):
        agent.update(make_batch(MIXED, seed=seed))
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    buf.seek(0)
    back = SACAgent.from_state_dict(torch.load(buf, weights_only=True))
    assert not back.critics.training
    a = agent.update(make_batch(MIXED, seed=9))
    b = back.update(make_batch(MIXED, seed=9))
    assert torch.equal(a.critic_loss, b.critic_loss) and torch.equal(a.actor_loss, b.actor_loss)


def test_bad_combinations_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match="needs critics with batch renormalisation"):
        SACAgent("gru", SPEC, "tiny", SACConfig(critic_mode="crossq"))
    with pytest.raises(ValueError, match="does not support compile"):
        SACConfig(critic_mode="crossq", compile=True)
    with pytest.raises(ValueError, match="critic_mode must be one of"):
        SACConfig(critic_mode="targetless")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="exclusive"):
        get_backbone("gru").Config(critic_batch_renorm=True)  # LayerNorm is on by default
    with pytest.raises(ValueError, match="q_aggregate='mean'"):
        get_backbone("transformer").Config(q_aggregate="sum", **CROSSQ)


def test_without_backup_entropy_the_joint_pass_target_ignores_alpha() -> None:
    batch = make_batch(MIXED, seed=2)
    noise = torch.zeros(len(MIXED), SPEC.n_max)
    targets = [
        losses.crossq_critic_loss(
            (agent := _crossq_agent("gru", backup_entropy=False)).nets,
            batch, noise, torch.full((len(MIXED),), a), agent.config,
        ).target
        for a in (0.1, 2.0)
    ]  # fmt: skip
    torch.testing.assert_close(targets[0], targets[1])
    soft = _crossq_agent("gru")
    with_entropy = losses.crossq_critic_loss(
        soft.nets, batch, noise, torch.full((len(MIXED),), 2.0), soft.config
    ).target
    assert not torch.allclose(with_entropy, targets[0])
