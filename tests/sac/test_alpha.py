"""Entropy temperature strategies: per-sample targets, loss sign, per-group updates."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from morph.sac import SACAgent, SACConfig
from morph.sac.alpha import AutoAlpha, FixedAlpha, make_alpha
from morph.sac.losses import target_entropy

from .helpers import SPEC, LinkMLPBackbone


def _auto(per_group: bool = False, num_groups: int = 3, lr: float = 0.1) -> AutoAlpha:
    return AutoAlpha(
        init_alpha=0.5,
        target_entropy_per_joint=-1.0,
        lr=lr,
        num_groups=num_groups,
        per_group=per_group,
    )


def test_per_sample_target_counts_real_joints():
    mask = torch.tensor([[True, True, False, False], [True, True, True, True]])
    assert target_entropy(mask.sum(-1), -1.0).tolist() == [-2.0, -4.0]
    assert target_entropy(mask.sum(-1), -0.5).tolist() == [-1.0, -2.0]


def test_loss_is_the_per_sample_formula():
    alpha = _auto(per_group=True)
    per_group = torch.tensor([math.log(0.5), math.log(0.2), math.log(0.05)])  # [G]
    alpha.set_log_alpha(per_group)
    log_prob = torch.tensor([1.0, -3.0, 0.5])
    n_real = torch.tensor([2, 4, 3])
    group = torch.tensor([0, 2, 1])
    log_a = per_group[group]  # each sample's own group's temperature
    expected = -(log_a * (torch.tensor([1.0, -3.0, 0.5]) - torch.tensor([2.0, 4.0, 3.0]))).mean()
    torch.testing.assert_close(alpha.loss(log_prob, n_real, group), expected)


@pytest.mark.parametrize("per_group", [False, True])
def test_alpha_falls_when_entropy_is_above_target_and_rises_below(per_group):
    n_real = torch.tensor([2, 2])
    group = torch.tensor([0, 0])
    high = _auto(per_group)  # entropy -log pi = 5 per sample > target -2
    high.update(torch.tensor([-5.0, -5.0]), n_real, group)
    assert high.values()[0] < 0.5
    low = _auto(per_group)  # entropy -log pi = -10 < target -2
    low.update(torch.tensor([10.0, 10.0]), n_real, group)
    assert low.values()[0] > 0.5


def test_per_group_alpha_only_moves_groups_present_in_the_batch():
    alpha = _auto(per_group=True, num_groups=3)
    n_real = torch.tensor([2, 4])
    # Step 1 touches groups 0 and 2 (building Adam momentum for both) ...
    alpha.update(torch.tensor([-5.0, 10.0]), n_real, torch.tensor([0, 2]))
    after_first = alpha.values().clone()
    assert after_first[0] < 0.5 and after_first[2] > 0.5 and after_first[1] == 0.5
    # ... step 2 only group 0: group 2 must not move on stale momentum, group 1 stays put.
    alpha.update(torch.tensor([-5.0, -5.0]), n_real, torch.tensor([0, 0]))
    after_second = alpha.values()
    assert after_second[0] < after_first[0]
    assert after_second[2] == after_first[2]
    assert after_second[1] == 0.5


def test_a_mixed_batch_uses_each_samples_own_target():
    # Sample 0 (2 joints) is below its target (-2), sample 1 (4 joints) above its target (-4):
    # with one group each, the two temperatures move in opposite directions.
    alpha = _auto(per_group=True, num_groups=2)
    alpha.update(torch.tensor([2.5, -3.5]), torch.tensor([2, 4]), torch.tensor([0, 1]))
    values = alpha.values()
    assert values[0] > 0.5 and values[1] < 0.5


def test_shared_alpha_is_one_value_for_every_group():
    alpha = _auto(per_group=False, num_groups=3)
    alpha.update(torch.tensor([-5.0, 1.0]), torch.tensor([2, 2]), torch.tensor([0, 2]))
    values = alpha.values()
    assert values.shape == (3,) and values[0] == values[1] == values[2] != 0.5
    assert alpha.per_sample(torch.tensor([2, 1, 0])).shape == (3,)


def test_fixed_alpha_never_changes():
    alpha = FixedAlpha(0.2, num_groups=2)
    assert alpha.update(torch.tensor([-5.0]), torch.tensor([2]), torch.tensor([1])) is None
    torch.testing.assert_close(alpha.values(), torch.tensor([0.2, 0.2]))


def test_make_alpha_follows_the_config_and_state_round_trips():
    assert isinstance(make_alpha(SACConfig(alpha_mode="fixed"), 2), FixedAlpha)
    shared = make_alpha(SACConfig(), 2)
    assert isinstance(shared, AutoAlpha) and shared.mode == "auto-shared"
    per = make_alpha(SACConfig(alpha_mode="auto-per-group", init_alpha=0.3), 4)
    assert per.mode == "auto-per-group" and per.values().shape == (4,)
    per.update(torch.tensor([-5.0]), torch.tensor([2]), torch.tensor([1]))
    copy = make_alpha(SACConfig(alpha_mode="auto-per-group", init_alpha=0.3), 4)
    copy.load_state_dict(per.state_dict())
    assert torch.equal(copy.values(), per.values())
    for a in (per, copy):  # identical next step: the optimiser state came along
        a.update(torch.tensor([-1.0]), torch.tensor([2]), torch.tensor([1]))
    assert torch.equal(copy.values(), per.values())
    with pytest.raises(ValueError, match="mode"):
        shared.load_state_dict(per.state_dict())


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="alpha must be a finite number > 0"):
        FixedAlpha(0.0)
    with pytest.raises(ValueError, match="num_groups must be an int >= 1"):
        _auto(num_groups=0)


def test_shared_alpha_loads_a_state_saved_from_sparse_adam():
    """Checkpoints written when "auto-shared" used SparseAdam resume with Adam unchanged."""
    alpha = SACAgent(LinkMLPBackbone, SPEC, seed=0).alpha
    log_prob, n_real, group = torch.tensor([-5.0, 1.0]), torch.tensor([2, 2]), torch.tensor([0, 0])
    alpha.update(log_prob, n_real, group)
    state = copy.deepcopy(alpha.state_dict())
    old_style = copy.deepcopy(state)
    for g in old_style["optimizer"]["param_groups"]:  # SparseAdam's keys only
        for key in list(g):
            if key not in ("lr", "betas", "eps", "maximize", "params"):
                del g[key]
    for saved in (state, old_style):
        fresh = SACAgent(LinkMLPBackbone, SPEC, seed=1).alpha
        fresh.load_state_dict(saved)
        fresh.update(log_prob, n_real, group)
        reference = copy.deepcopy(alpha)
        reference.update(log_prob, n_real, group)
        assert torch.equal(fresh.values(), reference.values())
