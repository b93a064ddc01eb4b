"""The update is exact: bitwise the sequence of its losses and steps; approximate options close.

The speed-ups of :meth:`morph.sac.agent.SACAgent.update` (noise drawn up front, one pure loss
definition for the eager and compiled paths, the actor's backward restricted to its parameters)
must not change what is learned: the update is checked to be *bitwise* the plain sequence of the
agent's public loss methods and optimiser steps, and the two approximate options
(``matmul_precision``, ``compile``) to stay within a tolerance of float32 eager.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from morph.sac import SACAgent, SACConfig, polyak_update
from morph.sac.precision import matmul_precision

from .helpers import BACKBONE_CASES, SPEC, LinkMLPBackbone, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]


@pytest.fixture(params=BACKBONE_CASES, ids=lambda c: c[0] if isinstance(c[0], str) else "test")
def backbone_case(request) -> tuple[object, str]:
    """Each backbone (class or registry name) with the preset to build it with."""
    return request.param


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# ---------------------------------------------------------------- the update is exact


def _reference_update(agent: SACAgent, batch) -> None:
    """One update written as the plain sequence of the agent's public pieces."""
    critic_loss = agent.critic_loss(batch).loss
    agent.critic_optimizer.zero_grad(set_to_none=True)
    critic_loss.backward()
    agent.critic_optimizer.step()
    actor_loss, log_prob = agent.actor_loss(batch)
    params = [p for p in agent.actor.parameters() if p.requires_grad]
    agent.actor_optimizer.zero_grad(set_to_none=True)
    actor_loss.backward(inputs=params)
    agent.actor_optimizer.step()
    agent.alpha.update(log_prob.detach(), batch.mask.sum(-1), batch.group)
    agent.num_updates += 1
    for online, target in zip(agent.critics, agent.target_critics, strict=True):
        polyak_update(online, target, agent.config.tau)


def _state_tensors(agent: SACAgent) -> list[torch.Tensor]:
    out = [
        t
        for m in (agent.actor, agent.critics, agent.target_critics)
        for t in m.state_dict().values()
    ]
    return [*out, agent.alpha.values(), agent.generator.get_state()]


@pytest.mark.parametrize("alpha_mode", ["auto-shared", "auto-per-group"])
def test_update_is_bitwise_the_sequence_of_its_losses_and_steps(backbone_case, alpha_mode):
    backbone, preset = backbone_case
    config = SACConfig(alpha_mode=alpha_mode, tau=0.1)
    fast = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=3)
    slow = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=3)
    for step in range(3):
        batch = make_batch(MIXED, seed=step, group=[0, 1] * 4)
        fast.update(batch)
        _reference_update(slow, batch)
    for a, b in zip(_state_tensors(fast), _state_tensors(slow), strict=True):
        assert torch.equal(a, b)
    # The actor's backward stops at the actor: the critics keep the critic loss's gradients.
    for a, b in zip(fast.critics.parameters(), slow.critics.parameters(), strict=True):
        assert a.grad is not None and b.grad is not None and torch.equal(a.grad, b.grad)


# ---------------------------------------------------------------- approximate options


def test_matmul_precision_is_scoped_to_the_agent_calls():
    seen: list[str] = []
    agent = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(matmul_precision="medium"), seed=0)
    agent.actor.register_forward_hook(lambda *_: seen.append(torch.get_float32_matmul_precision()))
    before = torch.get_float32_matmul_precision()
    batch = make_batch(MIXED, seed=1)
    agent.update(batch)
    agent.act(batch.tokens, batch.mask, batch.globals)
    assert seen == ["medium"] * 3  # target, actor loss, act
    assert torch.get_float32_matmul_precision() == before
    with pytest.raises(ValueError, match="matmul_precision must be one of"):
        SACConfig(matmul_precision="bf16")  # type: ignore[arg-type]
    with matmul_precision(before):  # already the process's precision: nothing to set
        assert torch.get_float32_matmul_precision() == before


def test_bf16_matmuls_stay_close_to_float32():
    batch = make_batch(MIXED * 4, seed=2)
    losses = {}
    for precision in ("highest", "medium"):
        agent = SACAgent("mlp", SPEC, "tiny", SACConfig(matmul_precision=precision), seed=5)
        losses[precision] = [agent.update(batch).critic_loss.item() for _ in range(3)]
    # bf16 products (8-bit mantissa, float32 accumulation): per cent, not per mille, agreement.
    np.testing.assert_allclose(losses["medium"], losses["highest"], rtol=0.05)


def test_compiled_update_equals_eager_within_tolerance(monkeypatch: pytest.MonkeyPatch):
    # Dynamo graph capture and AOT autograd (the parts the agent's code decides), with the
    # "aot_eager" backend: inductor's C++ code generation would take 20-40 s of this test file's
    # budget on a 2-core machine. The inductor build is exercised by `morph.bench train --compile`.
    monkeypatch.setattr(torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    batch = make_batch(MIXED, seed=4)
    agents = {
        flag: SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(compile=flag), seed=6)
        for flag in (False, True)
    }
    stats = {flag: [a.update(batch).to_floats()[0] for _ in range(2)] for flag, a in agents.items()}
    for eager, compiled in zip(stats[False], stats[True], strict=True):
        for key in eager:
            assert compiled[key] == pytest.approx(eager[key], rel=1e-4, abs=1e-5), key
    for a, b in zip(
        _state_tensors(agents[False])[:-1], _state_tensors(agents[True])[:-1], strict=True
    ):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
