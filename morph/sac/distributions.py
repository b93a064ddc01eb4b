"""The tanh-squashed diagonal Gaussian policy over a padded, masked set of joints.

For a sample with real joints ``i`` (``mask[b, i]`` True) the action is ``a_i = tanh(u_i)`` with
``u_i = mean_i + std_i * eps_i`` (reparameterised, ``eps ~ N(0, 1)``) and::

    log pi(a) = sum_{real i} [ log N(u_i; mean_i, std_i) - log(1 - tanh(u_i)^2) ]
    log(1 - tanh(u)^2) = 2 * (log 2 - u - softplus(-2 u))        (stable for any u)

Padded slots are cut out with ``torch.where`` twice: the inputs ``mean``/``log_std`` are replaced
by 0 at padded slots *before* any arithmetic (so a NaN or inf a backbone leaves there never reaches
the computation, and their gradient is exactly 0 rather than ``0 * nan``), and the outputs are
replaced by exact zeros afterwards (padded actions are 0, padded log-prob terms are 0). Multiplying
by the mask would do neither: ``nan * 0`` is NaN.

The functions here are pure: noise comes from the ``generator`` handed in.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


class PolicySample(NamedTuple):
    """One reparameterised draw of the masked tanh-Gaussian."""

    action: torch.Tensor  # [B, N] in (-1, 1) at real slots, exactly 0 at padded slots
    log_prob: torch.Tensor  # [B] summed over real slots only
    pre_tanh: torch.Tensor  # [B, N] u = mean + std * eps; 0 at padded slots


def tanh_log_det_jacobian(u: torch.Tensor) -> torch.Tensor:
    """``log(1 - tanh(u)^2)`` in the stable form ``2 * (log 2 - u - softplus(-2u))``."""
    return 2.0 * (_LOG_2 - u - F.softplus(-2.0 * u))


def sample_masked_tanh_gaussian(
    mean: torch.Tensor,
    log_std: torch.Tensor,
    mask: torch.Tensor,
    *,
    generator: torch.Generator | None = None,
    noise: torch.Tensor | None = None,
) -> PolicySample:
    """Draw ``a = tanh(mean + std * eps)`` at real slots, with its log-probability.

    Args:
        mean: ``[B, N]`` Gaussian means (pre-tanh).
        log_std: ``[B, N]`` Gaussian log standard deviations (already bounded by the caller).
        mask: ``[B, N]`` bool, True at real joints.
        generator: source of the noise ``eps``; the default generator when ``None``.
        noise: ``[B, N]`` standard normal ``eps`` drawn by the caller (then ``generator`` is not
            used). The SAC update draws the noise of all its samples up front, in one place.

    Returns:
        A :class:`PolicySample`; gradients reach ``mean`` and ``log_std`` at real slots only.
    """
    _check_shapes(mean, log_std, mask)
    zero = mean.new_zeros(())
    mean = torch.where(mask, mean, zero)  # [B, N]
    log_std = torch.where(mask, log_std, zero)  # [B, N]
    if noise is None:
        noise = torch.randn(
            mean.shape, generator=generator, device=mean.device, dtype=mean.dtype
        )  # [B, N]
    elif noise.shape != mean.shape:
        raise ValueError(f"noise must have shape {tuple(mean.shape)}; got {tuple(noise.shape)}")
    eps = torch.where(mask, noise, zero)  # [B, N]
    u = mean + log_std.exp() * eps  # [B, N]
    # log N(u; mean, std) with (u - mean) / std == eps exactly.
    per_joint = -0.5 * eps.square() - log_std - _LOG_SQRT_2PI - tanh_log_det_jacobian(u)  # [B, N]
    log_prob = torch.where(mask, per_joint, zero).sum(dim=-1)  # [B]
    action = torch.where(mask, torch.tanh(u), zero)  # [B, N]
    return PolicySample(action=action, log_prob=log_prob, pre_tanh=u)


def masked_tanh_gaussian_log_prob(
    pre_tanh: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor, mask: torch.Tensor
) -> torch.Tensor:
    """``log pi(tanh(u))`` summed over real slots, for given pre-tanh values ``u``.

    Takes ``u`` rather than the action so that no ``atanh`` of a value near +-1 is needed.

    Args:
        pre_tanh: ``[B, N]`` pre-tanh values ``u``.
        mean: ``[B, N]`` Gaussian means.
        log_std: ``[B, N]`` Gaussian log standard deviations.
        mask: ``[B, N]`` bool, True at real joints.

    Returns:
        ``[B]`` log-probabilities; padded slots contribute exactly 0.
    """
    _check_shapes(mean, log_std, mask)
    if pre_tanh.shape != mean.shape:
        raise ValueError(
            f"pre_tanh must have shape {tuple(mean.shape)}; got {tuple(pre_tanh.shape)}"
        )
    zero = mean.new_zeros(())
    u = torch.where(mask, pre_tanh, zero)  # [B, N]
    mean = torch.where(mask, mean, zero)  # [B, N]
    log_std = torch.where(mask, log_std, zero)  # [B, N]
    z = (u - mean) * torch.exp(-log_std)  # [B, N]
    per_joint = -0.5 * z.square() - log_std - _LOG_SQRT_2PI - tanh_log_det_jacobian(u)  # [B, N]
    return torch.where(mask, per_joint, zero).sum(dim=-1)  # [B]


def deterministic_action(mean: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The mode used for evaluation: ``tanh(mean)`` at real slots, exactly 0 at padded slots."""
    if mean.shape != mask.shape:
        raise ValueError(
            f"mean and mask must have the same shape; got {tuple(mean.shape)} and {tuple(mask.shape)}"
        )
    zero = mean.new_zeros(())
    return torch.where(mask, torch.tanh(torch.where(mask, mean, zero)), zero)  # [B, N]


def _check_shapes(mean: torch.Tensor, log_std: torch.Tensor, mask: torch.Tensor) -> None:
    if mean.dim() != 2 or mean.shape != log_std.shape or mean.shape != mask.shape:
        raise ValueError(
            "mean, log_std and mask must all have shape [B, N]; got "
            f"{tuple(mean.shape)}, {tuple(log_std.shape)} and {tuple(mask.shape)}"
        )
    if mask.dtype != torch.bool:
        raise ValueError(f"mask must be a bool tensor (True = real joint); got {mask.dtype}")
