"""UpdateStats: the per-joint entropy, the copied temperatures, one host sync for the floats."""

from __future__ import annotations

import pytest
import torch

from morph.sac.stats import UpdateStats


def test_of_step_divides_the_entropy_by_each_sample_s_real_joints_and_copies_alpha() -> None:
    alpha = torch.tensor([0.5, 0.25])
    stats = UpdateStats.of_step(
        critic_loss=torch.tensor(2.0, requires_grad=True),
        actor_loss=torch.tensor(-1.0),
        q_mean=torch.tensor(3.0),
        log_prob=torch.tensor([-2.0, -6.0]),  # a 2-joint and a 3-joint sample
        n_real=torch.tensor([2, 3]),
        alpha=alpha,
        alpha_loss=None,
    )
    assert stats.entropy.item() == pytest.approx((1.0 + 2.0) / 2)
    assert not stats.critic_loss.requires_grad
    alpha.mul_(0.0)  # a later temperature step
    assert stats.alpha.tolist() == [0.5, 0.25]
    scalars, per_group = stats.to_floats()
    assert scalars == {"critic_loss": 2.0, "actor_loss": -1.0, "entropy": 1.5, "q_mean": 3.0}
    assert per_group == [0.5, 0.25]
