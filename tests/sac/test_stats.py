"""UpdateStats: the per-joint entropy, the copied temperatures, one host sync for the floats;
LoggedStats: the floats a checkpoint keeps."""

from __future__ import annotations

import pytest
import torch

from morph.sac.stats import LoggedStats, UpdateStats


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


def test_logged_stats_round_trip_the_floats_a_checkpoint_keeps() -> None:
    stats = UpdateStats.of_step(
        critic_loss=torch.tensor(2.0),
        actor_loss=torch.tensor(-1.0),
        q_mean=torch.tensor(3.0),
        log_prob=torch.tensor([-2.0]),
        n_real=torch.tensor([2]),
        alpha=torch.tensor([0.5]),
        alpha_loss=torch.tensor(0.125),
    )
    saved = list(stats.to_floats())
    assert LoggedStats.of_saved(saved).to_floats() == stats.to_floats()
    with pytest.raises(ValueError, match=r"expected \[scalars, alphas\]"):
        LoggedStats.of_saved([{"critic_loss": 1.0}])
