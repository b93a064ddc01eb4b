"""SACAgent on synthetic batches: acting, the losses, one update, fine-tuning modes.

The core tests run on the test backbone and on every registered backbone's "tiny" preset.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch.distributions import Independent, Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

from morph.layout import VecObs
from morph.sac import SACAgent, SACConfig, losses
from morph.sac.distributions import sample_masked_tanh_gaussian

from .helpers import SPEC, FixedQBackbone, LinkMLPBackbone, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]
"""Link counts of a mixed synthetic batch (N_max = 4)."""


def _agent(backbone=LinkMLPBackbone, preset="default", **overrides) -> SACAgent:
    num_groups = overrides.pop("num_groups", 1)
    seed = overrides.pop("seed", 0)
    return SACAgent(
        backbone, SPEC, preset, SACConfig(**overrides), num_groups=num_groups, seed=seed
    )


def _changed(before, params) -> list[bool]:
    """Which of ``params`` differ from their copies ``before``."""
    return [not torch.equal(b, p) for b, p in zip(before, params, strict=True)]


# ---------------------------------------------------------------- acting


def test_act_is_in_unit_range_and_zero_at_padded_slots(backbone_case):
    agent = _agent(*backbone_case)
    batch = make_batch(MIXED, seed=1)
    for deterministic in (False, True):
        a = agent.act(batch.tokens, batch.mask, batch.globals, deterministic=deterministic)
        assert a.shape == batch.mask.shape and a.dtype == torch.float32
        assert torch.all(a[~batch.mask] == 0.0)
        assert torch.all(a.abs() < 1.0)
    mean, _ = agent.policy(batch.tokens, batch.mask, batch.globals)
    det = agent.act(batch.tokens, batch.mask, batch.globals, deterministic=True)
    torch.testing.assert_close(det[batch.mask], torch.tanh(mean[batch.mask]))


def test_act_np_takes_a_vec_obs():
    agent = _agent()
    batch = make_batch([2, 4, 1], seed=2)
    obs = VecObs(batch.tokens.numpy(), batch.mask.numpy(), batch.globals.numpy())
    a = agent.act_np(obs, deterministic=True)
    assert isinstance(a, np.ndarray) and a.dtype == np.float32 and a.shape == (3, 4)
    np.testing.assert_array_equal(a, agent.act(*obs, deterministic=True).numpy())
    with pytest.raises(ValueError, match="mask must be bool"):
        agent.act(obs.tokens, obs.mask.astype(np.float32), obs.globals)


def test_same_seed_same_agent_and_global_rng_untouched():
    torch.manual_seed(123)
    before = torch.get_rng_state()
    a, b = _agent(seed=7), _agent(seed=7)
    assert torch.equal(torch.get_rng_state(), before)
    for pa, pb in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
        assert torch.equal(pa, pb)
    batch = make_batch(MIXED, seed=3)
    assert torch.equal(
        a.act(batch.tokens, batch.mask, batch.globals),
        b.act(batch.tokens, batch.mask, batch.globals),
    )
    c = _agent(seed=8)
    assert not torch.equal(next(a.actor.parameters()), next(c.actor.parameters()))


# ---------------------------------------------------------------- masked log-prob


def test_policy_log_prob_matches_torch_distributions(backbone_case):
    agent = _agent(*backbone_case)
    batch = make_batch(MIXED, seed=4)
    mean, log_std = agent.policy(batch.tokens, batch.mask, batch.globals)
    s = sample_masked_tanh_gaussian(mean, log_std, batch.mask, generator=agent.generator)
    for b, n in enumerate(MIXED):
        dist = Independent(
            TransformedDistribution(
                Normal(mean[b, :n], log_std[b, :n].exp()), TanhTransform(cache_size=1)
            ),
            1,
        )
        action = dist.base_dist.transforms[0](s.pre_tanh[b, :n])
        torch.testing.assert_close(s.log_prob[b], dist.log_prob(action), rtol=1e-5, atol=1e-5)
        assert torch.all(s.action[b, n:] == 0.0)


# ---------------------------------------------------------------- zero gradients at padded slots


def test_actor_loss_gives_exactly_zero_gradient_to_padded_outputs(backbone_case):
    agent = _agent(*backbone_case)
    batch = make_batch(MIXED, seed=5)
    seen: dict[str, torch.Tensor] = {}

    def poison(module, inputs, outputs):
        mask = inputs[1]
        nan = torch.tensor(float("nan"))
        mean, log_std = (torch.where(mask, o, nan) for o in outputs)  # NaN at every padded slot
        mean.retain_grad()
        log_std.retain_grad()
        seen["mean"], seen["log_std"] = mean, log_std
        return mean, log_std

    def grab_critic_actions(module, args):
        args[3].retain_grad()
        seen.setdefault("critic_actions", args[3])

    hooks = [agent.actor.register_forward_hook(poison)]
    hooks += [c.register_forward_pre_hook(grab_critic_actions) for c in agent.critics]
    loss, _ = agent.actor_loss(batch)
    loss.backward()
    for h in hooks:
        h.remove()
    assert torch.isfinite(loss)
    for name in ("mean", "log_std", "critic_actions"):
        grad = seen[name].grad
        assert torch.isfinite(grad).all(), name
        assert torch.all(grad[~batch.mask] == 0.0), name
        assert torch.any(grad[batch.mask] != 0.0), name
    for p in agent.actor.parameters():
        assert p.grad is None or torch.isfinite(p.grad).all()
    # update() keeps the actor's gradient out of the critics (backward(inputs=actor params)):
    # tests/sac/test_update.py::test_update_is_bitwise_the_sequence_of_its_losses_and_steps.


def test_critic_loss_gives_exactly_zero_gradient_to_padded_actions(backbone_case):
    agent = _agent(*backbone_case)
    batch = make_batch(MIXED, seed=6)
    garbage = torch.where(batch.mask, batch.actions, torch.tensor(123.0))  # never reaches Q
    actions = garbage.clone().requires_grad_()
    batch = batch._replace(actions=actions)
    seen: list[torch.Tensor] = []

    def grab(module, args):
        args[3].retain_grad()
        seen.append(args[3])

    hooks = [c.register_forward_pre_hook(grab) for c in agent.critics]
    loss = agent.critic_loss(batch).loss
    loss.backward()
    for h in hooks:
        h.remove()
    assert torch.all(actions.grad[~batch.mask] == 0.0)
    assert torch.any(actions.grad[batch.mask] != 0.0)
    for critic_input in seen:
        assert torch.all(critic_input[~batch.mask] == 0.0)  # the core masked them
        assert torch.all(critic_input.grad[~batch.mask] == 0.0)


# ---------------------------------------------------------------- one update


def test_one_update_step(backbone_case):
    agent = _agent(*backbone_case, tau=0.25, batch_size=8)
    batch = make_batch(MIXED, seed=7, truncated=[True, False] * 4)
    actor_before = [p.clone() for p in agent.actor.parameters()]
    critic_before = [p.clone() for p in agent.critics.parameters()]
    target_before = [p.clone() for p in agent.target_critics.parameters()]
    stats = agent.update(batch)
    assert agent.num_updates == 1
    scalars, alphas = stats.to_floats()
    assert set(scalars) == {"critic_loss", "actor_loss", "entropy", "q_mean", "alpha_loss"}
    assert all(np.isfinite(v) for v in scalars.values()) and len(alphas) == 1
    assert alphas[0] != 1.0  # the temperature moved
    assert any(_changed(actor_before, agent.actor.parameters()))
    assert any(_changed(critic_before, agent.critics.parameters()))
    for old, online, new in zip(
        target_before, agent.critics.parameters(), agent.target_critics.parameters(), strict=True
    ):
        torch.testing.assert_close(new, old + 0.25 * (online.detach() - old))
        assert not new.requires_grad


def test_update_reduces_the_critic_loss_on_a_fixed_batch():
    agent = _agent(critic_lr=1e-2, actor_lr=1e-3)
    batch = make_batch(MIXED * 4, seed=8)
    first = agent.update(batch).critic_loss.item()
    for _ in range(60):
        last = agent.update(batch).critic_loss.item()
    assert last < 0.5 * first


def test_fixed_alpha_and_per_group_alpha_in_the_update():
    fixed = _agent(alpha_mode="fixed", init_alpha=0.2)
    stats = fixed.update(make_batch(MIXED, seed=9))
    assert stats.alpha_loss is None and "alpha_loss" not in stats.to_floats()[0]
    torch.testing.assert_close(stats.alpha, torch.tensor([0.2]))
    per = _agent(alpha_mode="auto-per-group", num_groups=3)
    stats = per.update(make_batch(MIXED, seed=9, group=[0, 2] * 4))
    alphas = stats.alpha.tolist()
    assert alphas[1] == 1.0 and alphas[0] != 1.0 and alphas[2] != 1.0


def test_out_of_range_groups_are_refused():
    agent = _agent(num_groups=2)
    with pytest.raises(ValueError, match=r"batch.group ids must be in \[0, 2\)"):
        agent.update(make_batch([1, 2], seed=0, group=[0, 2]))


def test_target_update_interval():
    agent = _agent(target_update_interval=2)
    batch = make_batch(MIXED, seed=10)
    before = [p.clone() for p in agent.target_critics.parameters()]
    agent.update(batch)
    assert not any(_changed(before, agent.target_critics.parameters()))
    agent.update(batch)
    assert any(_changed(before, agent.target_critics.parameters()))


# ---------------------------------------------------------------- the critic target


def test_critic_target_bootstraps_through_truncation_not_termination():
    agent = _agent(FixedQBackbone, gamma=0.9, alpha_mode="fixed", init_alpha=0.5)
    terminated = [True, False, False, True]
    truncated = [False, True, False, True]
    batch = make_batch([2, 3, 4, 1], seed=11, terminated=terminated, truncated=truncated)
    state = agent.generator.get_state()
    y = agent.critic_target(batch)
    # Hand computation with the same noise: Q'(s', a') = C + sum_real a'_i for both targets.
    agent.generator.set_state(state)
    mean, log_std = agent.policy(batch.next_tokens, batch.mask, batch.next_globals)
    nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, generator=agent.generator)
    for b in range(4):
        r = batch.reward[b].item()
        if terminated[b]:
            assert y[b].item() == r  # exactly r: no bootstrap after success
        else:
            q_next = FixedQBackbone.C + nxt.action[b].sum().item()
            expected = r + 0.9 * (q_next - 0.5 * nxt.log_prob[b].item())
            assert y[b].item() == pytest.approx(expected, rel=1e-6, abs=1e-6)
    assert y[1].item() != batch.reward[1].item()  # truncated only: bootstrapped


@pytest.mark.parametrize("kind", ["mse", "huber"])
def test_critic_loss_is_the_configured_regression_on_the_target(kind):
    agent = _agent(LinkMLPBackbone, critic_loss=kind, huber_delta=0.5)
    batch = make_batch(MIXED, seed=13)
    state = agent.generator.get_state()
    loss = agent.critic_loss(batch).loss
    agent.generator.set_state(state)
    y = agent.critic_target(batch)  # [B], the same noise
    expected = 0.0
    with torch.no_grad():
        for critic in agent.critics:
            q = critic(batch.tokens, batch.mask, batch.globals, batch.actions)  # [B]
            err = (q - y).abs()
            if kind == "mse":
                per = err**2
            else:  # by hand: 0.5 e^2 within delta, delta (e - 0.5 delta) beyond
                per = torch.where(err <= 0.5, 0.5 * err**2, 0.5 * (err - 0.25))
            expected += per.mean().item()
    assert loss.item() == pytest.approx(expected, rel=1e-5)


# ---------------------------------------------------------------- fine-tuning


def test_finetune_modes_freeze_the_documented_parts(backbone_case):
    agent = _agent(*backbone_case)
    batch = make_batch(MIXED, seed=12)

    def trainable(module):
        return {id(p) for p in module.parameters() if p.requires_grad}

    def optimised(optimizer):
        return {id(p) for g in optimizer.param_groups for p in g["params"]}

    for mode in ("frozen-trunk", "heads", "full"):
        agent.set_finetune_mode(mode)
        actor_trunk = not any(p.requires_grad for p in agent.actor.trunk.parameters())
        critic_trunks = not any(
            p.requires_grad for c in agent.critics for p in c.trunk.parameters()
        )
        assert actor_trunk == (mode != "full")
        assert critic_trunks == (mode == "heads")
        assert optimised(agent.actor_optimizer) == trainable(agent.actor)
        assert optimised(agent.critic_optimizer) == trainable(agent.critics)
        frozen = [p.clone() for p in agent.actor.trunk.parameters()]
        agent.update(batch)
        changed = _changed(frozen, agent.actor.trunk.parameters())
        assert not any(changed) if mode != "full" else any(changed)
    counts = agent.parameter_counts()
    assert counts["actor"] == sum(p.numel() for p in agent.actor.parameters())
    assert counts["critic"] == sum(p.numel() for p in agent.critics[0].parameters())
    agent.set_finetune_mode("heads")
    counts = agent.parameter_counts()
    assert (
        counts["actor_trainable"] < counts["actor"]
        and counts["critic_trainable"] < counts["critic"]
    )
    with pytest.raises(ValueError, match="fine-tune mode must be one of"):
        agent.set_finetune_mode("partial")


# ---------------------------------------------------------------- construction errors


def test_bad_construction_raises_clear_errors():
    with pytest.raises(ValueError, match="unknown backbone"):
        SACAgent("lstm", SPEC)
    with pytest.raises(ValueError, match="has no preset"):
        SACAgent(LinkMLPBackbone, SPEC, "huge")
    with pytest.raises(ValueError, match="spec must be a BackboneSpec"):
        SACAgent(LinkMLPBackbone, dataclasses.asdict(SPEC))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="num_groups must be an int >= 1"):
        SACAgent(LinkMLPBackbone, SPEC, num_groups=0)
    with pytest.raises(ValueError, match="lacks"):
        SACAgent(object(), SPEC)
    with pytest.raises(ValueError, match="seed must be an int"):
        SACAgent(LinkMLPBackbone, SPEC, seed=-1)


def test_the_target_bootstraps_with_the_batch_discount() -> None:
    agent = SACAgent("gru", SPEC, "tiny", SACConfig(gamma=0.9), seed=0)
    batch = make_batch([1, 2, 3, 2], seed=4, terminated=[False, True, False, False])
    noise = torch.zeros(4, SPEC.n_max)
    alpha = torch.full((4,), 0.1)
    one_step = losses.critic_target(agent.nets, batch, noise, alpha, agent.config)
    as_gamma = losses.critic_target(
        agent.nets, batch._replace(discount=torch.full((4,), 0.9)), noise, alpha, agent.config
    )
    torch.testing.assert_close(as_gamma, one_step)
    squared = losses.critic_target(
        agent.nets, batch._replace(discount=torch.full((4,), 0.81)), noise, alpha, agent.config
    )
    soft_v = (one_step - batch.reward) / 0.9
    torch.testing.assert_close(squared, batch.reward + 0.81 * soft_v)
    assert squared[1] == batch.reward[1]  # a success is not bootstrapped


def test_without_backup_entropy_the_target_is_the_hard_q_and_ignores_alpha() -> None:
    batch = make_batch(MIXED, seed=5, terminated=[True] + [False] * 7)
    noise = torch.randn(len(MIXED), SPEC.n_max, generator=torch.Generator().manual_seed(0))
    targets = {}
    for backup in (True, False):
        agent = _agent(FixedQBackbone, gamma=0.9, backup_entropy=backup)
        for a in (0.1, 2.0):
            alpha = torch.full((len(MIXED),), a)
            targets[backup, a] = losses.critic_target(agent.nets, batch, noise, alpha, agent.config)
    mean, log_std = agent.policy(batch.next_tokens, batch.mask, batch.next_globals)
    nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
    q_next = FixedQBackbone.C + nxt.action.sum(dim=-1)  # [B] (both target critics)
    hard = batch.reward + 0.9 * (~batch.terminated).float() * q_next
    torch.testing.assert_close(targets[False, 0.1], hard)
    torch.testing.assert_close(targets[False, 2.0], hard)
    soft = batch.reward + 0.9 * (~batch.terminated).float() * (q_next - 2.0 * nxt.log_prob)
    torch.testing.assert_close(targets[True, 2.0], soft)
    assert not torch.allclose(targets[True, 0.1], targets[True, 2.0])
