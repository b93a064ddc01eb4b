"""Polyak averaging of the target critics."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from morph.sac import polyak_update


def _pair():
    torch.manual_seed(0)
    online = nn.Sequential(nn.Linear(3, 4), nn.BatchNorm1d(4), nn.Linear(4, 1))
    target = copy.deepcopy(online).requires_grad_(False)
    with torch.no_grad():
        for p in online.parameters():
            p.add_(torch.randn_like(p))
        online[1].running_mean.fill_(0.7)
    return online, target


def test_tau_one_copies():
    online, target = _pair()
    polyak_update(online, target, 1.0)
    for o, t in zip(online.state_dict().values(), target.state_dict().values(), strict=True):
        assert torch.equal(o, t)


def test_tau_half_averages_parameters_and_copies_buffers():
    online, target = _pair()
    before = [p.clone() for p in target.parameters()]
    polyak_update(online, target, 0.5)
    for b, o, t in zip(before, online.parameters(), target.parameters(), strict=True):
        torch.testing.assert_close(t, 0.5 * (b + o))
    assert torch.equal(target[1].running_mean, online[1].running_mean)


def test_small_tau_moves_the_target_a_little():
    online, target = _pair()
    before = [p.clone() for p in target.parameters()]
    polyak_update(online, target, 0.1)
    for b, o, t in zip(before, online.parameters(), target.parameters(), strict=True):
        torch.testing.assert_close(t, 0.9 * b + 0.1 * o)


def test_targets_stay_out_of_autograd():
    online, target = _pair()
    polyak_update(online, target, 0.3)
    assert all(not p.requires_grad and p.grad is None for p in target.parameters())
    assert all(p.requires_grad for p in online.parameters())


def test_bad_tau_and_mismatched_modules_raise():
    online, target = _pair()
    with pytest.raises(ValueError, match=r"tau must be in \(0, 1\]"):
        polyak_update(online, target, 0.0)
    with pytest.raises(ValueError, match="online and target differ"):
        polyak_update(online, nn.Linear(3, 1), 0.5)
