"""The masked tanh-squashed Gaussian against torch.distributions."""

from __future__ import annotations

import math

import pytest
import torch
from torch.distributions import Independent, Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

from morph.sac.distributions import (
    deterministic_action,
    masked_tanh_gaussian_log_prob,
    sample_masked_tanh_gaussian,
    tanh_log_det_jacobian,
)


def _random_inputs(seed: int, b: int = 64, n: int = 6):
    gen = torch.Generator().manual_seed(seed)
    mean = 2.0 * torch.randn((b, n), generator=gen, dtype=torch.float64)
    log_std = torch.empty((b, n), dtype=torch.float64).uniform_(-3.0, 1.0, generator=gen)
    mask = torch.rand((b, n), generator=gen) < 0.6  # arbitrary, not only prefix masks
    mask[:, 0] |= ~mask.any(dim=1)  # at least one real joint per row
    return mean, log_std, mask


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_prob_matches_torch_distributions(seed):
    mean, log_std, mask = _random_inputs(seed)
    sample = sample_masked_tanh_gaussian(
        mean, log_std, mask, generator=torch.Generator().manual_seed(seed)
    )
    for b in range(mean.shape[0]):
        real = mask[b]
        dist = Independent(
            TransformedDistribution(
                Normal(mean[b, real], log_std[b, real].exp()), TanhTransform(cache_size=1)
            ),
            1,
        )
        tanh = dist.base_dist.transforms[0]
        action = tanh(sample.pre_tanh[b, real])  # caches (u, a): log_prob needs no atanh
        torch.testing.assert_close(sample.action[b, real], action, rtol=0, atol=1e-12)
        torch.testing.assert_close(sample.log_prob[b], dist.log_prob(action), rtol=1e-5, atol=1e-5)
    # The same numbers from the given-u form, and the element-wise sum over real links only.
    again = masked_tanh_gaussian_log_prob(sample.pre_tanh, mean, log_std, mask)
    torch.testing.assert_close(again, sample.log_prob, rtol=1e-10, atol=1e-10)
    ref = TransformedDistribution(Normal(mean, log_std.exp()), TanhTransform(cache_size=1))
    per_joint = ref.log_prob(ref.transforms[0](sample.pre_tanh))  # [B, N]
    torch.testing.assert_close(
        sample.log_prob, torch.where(mask, per_joint, 0.0).sum(-1), rtol=1e-5, atol=1e-5
    )


def test_padded_slots_are_exact_zeros_and_contribute_nothing():
    mean, log_std, mask = _random_inputs(3)
    poisoned_mean = torch.where(mask, mean, torch.tensor(float("nan"), dtype=mean.dtype))
    poisoned_std = torch.where(mask, log_std, torch.tensor(float("inf"), dtype=mean.dtype))
    clean = sample_masked_tanh_gaussian(
        mean, log_std, mask, generator=torch.Generator().manual_seed(0)
    )
    dirty = sample_masked_tanh_gaussian(
        poisoned_mean, poisoned_std, mask, generator=torch.Generator().manual_seed(0)
    )
    assert torch.equal(dirty.action, clean.action)
    assert torch.equal(dirty.log_prob, clean.log_prob)
    assert torch.all(clean.action[~mask] == 0.0)
    assert torch.all(clean.action[mask].abs() < 1.0)
    # Adding padded slots does not change the log-probability of the real ones.
    wide = torch.cat((clean.pre_tanh, torch.randn(mean.shape[0], 3, dtype=mean.dtype)), dim=1)
    pad = torch.zeros(mean.shape[0], 3, dtype=mean.dtype)
    lp_wide = masked_tanh_gaussian_log_prob(
        wide,
        torch.cat((mean, pad + 5.0), 1),
        torch.cat((log_std, pad - 9.0), 1),
        torch.cat((mask, torch.zeros(mean.shape[0], 3, dtype=torch.bool)), 1),
    )
    torch.testing.assert_close(lp_wide, clean.log_prob, rtol=0, atol=1e-12)


def test_gradient_at_padded_slots_is_exactly_zero_even_for_nan_inputs():
    mean, log_std, mask = _random_inputs(4)
    mean = torch.where(mask, mean, torch.tensor(float("nan"), dtype=mean.dtype)).requires_grad_()
    log_std = torch.where(
        mask, log_std, torch.tensor(float("inf"), dtype=mean.dtype)
    ).requires_grad_()
    s = sample_masked_tanh_gaussian(mean, log_std, mask, generator=torch.Generator().manual_seed(1))
    (s.log_prob.sum() + s.action.square().sum()).backward()
    for grad in (mean.grad, log_std.grad):
        assert torch.isfinite(grad).all()
        assert torch.all(grad[~mask] == 0.0)
        assert torch.any(grad[mask] != 0.0)


def test_deterministic_action_is_tanh_mean_at_real_slots():
    mean, _, mask = _random_inputs(5)
    mean = torch.where(mask, mean, torch.tensor(float("nan"), dtype=mean.dtype))
    a = deterministic_action(mean, mask)
    assert torch.equal(a[mask], torch.tanh(mean[mask]))
    assert torch.all(a[~mask] == 0.0)


def test_tanh_correction_is_stable_for_large_pre_tanh_values():
    u = torch.tensor([-40.0, -20.0, 0.0, 0.5, 20.0, 40.0], dtype=torch.float32)
    out = tanh_log_det_jacobian(u)
    assert torch.isfinite(out).all()
    ref = torch.log1p(-(torch.tanh(u.double()) ** 2))  # exact where float64 can represent it
    torch.testing.assert_close(out[2:4].double(), ref[2:4], rtol=1e-6, atol=1e-6)
    # Asymptote: log(1 - tanh(u)^2) ~ log 4 - 2|u|.
    torch.testing.assert_close(out[[0, 5]], torch.full((2,), math.log(4.0) - 80.0))


def test_bad_inputs_raise():
    mean, log_std, mask = _random_inputs(6)
    with pytest.raises(ValueError, match="bool tensor"):
        sample_masked_tanh_gaussian(mean, log_std, mask.float())
    with pytest.raises(ValueError, match=r"shape \[B, N\]"):
        sample_masked_tanh_gaussian(mean, log_std[:, :2], mask)
