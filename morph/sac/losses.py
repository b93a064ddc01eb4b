"""The SAC losses as pure functions of (networks, batch, noise, alpha, config).

Every term is per sample, with ``alpha_b = alpha[group_b]`` looked up by the caller:

* critic target ``y = r + discount * (1 - terminated) * (min_j Q'_j(s', a') - alpha_b log pi(a'|s'))``
  with ``a' ~ pi(.|s')`` (the entropy term only with ``sac.backup_entropy``, the default): a time-limit step (``truncated``) still bootstraps, a success
  (``terminated``) does not. ``discount`` is ``gamma``, or the batch's ``gamma ** m`` for m-step
  transitions (``sac.n_step``), whose ``r`` is then the m-step return;
* critic loss ``L(Q_1(s, a), y) + L(Q_2(s, a), y)`` with ``L`` MSE (default) or Huber;
* CrossQ's critic loss (``sac.critic_mode="crossq"``): no target critics; ``(s, a)`` and
  ``(s', a')`` go through each critic in one batch-normalised pass, and ``y`` is built from that
  pass's ``Q(s', a')`` (without gradient);
* actor loss ``mean(alpha_b log pi(a~|s) - min_j Q_j(s, a~))`` with ``a~ ~ pi(.|s)``
  reparameterised;
* temperature loss ``-mean_b(log_alpha_b * (log pi(a~_b|s_b) + target_b))`` (the log-prob term
  detached), with the per-sample target entropy ``target_entropy_per_joint * n_real_b``.

The policy noise is an argument (standard normal ``[B, N]``) rather than drawn here, so every
function is a deterministic tensor program: the eager and the ``torch.compile`` paths of
:class:`morph.sac.agent.SACAgent` run this one definition, and a test can replay an update.

Padded joints never carry gradient: sampled actions are 0 there (:mod:`morph.sac.distributions`),
and the batch's stored actions are masked the same way before they reach a critic.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from morph.buffer import Batch
from morph.sac.config import SACConfig
from morph.sac.distributions import sample_masked_tanh_gaussian
from morph.sac.networks import Networks


class CriticTerms(NamedTuple):
    """What a critic loss computed."""

    loss: torch.Tensor  # [] L(Q1, y) + L(Q2, y)
    q_mean: torch.Tensor  # [] mean of Q_1(s, a) and Q_2(s, a) over the batch, detached
    target: torch.Tensor  # [B] y, without gradient


class ActorTerms(NamedTuple):
    """What the actor loss computed."""

    loss: torch.Tensor  # [] mean(alpha log pi - min Q)
    log_prob: torch.Tensor  # [B] log pi(a~|s) of the reparameterised sample


CriticLoss = Callable[[Networks, Batch, torch.Tensor, torch.Tensor, SACConfig], CriticTerms]


def policy(
    actor: nn.Module,
    tokens: torch.Tensor,
    mask: torch.Tensor,
    globals_: torch.Tensor,
    config: SACConfig,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor's ``(mean [B, N], log_std [B, N])``, ``log_std`` clamped to
    ``[config.log_std_min, config.log_std_max]`` (a hard clamp: no gradient beyond them)."""
    mean, log_std = actor(tokens, mask, globals_)  # [B, N], [B, N]
    return mean, log_std.clamp(config.log_std_min, config.log_std_max)


def stored_actions(batch: Batch) -> torch.Tensor:
    """The batch's actions with exactly 0 at padded joints: ``[B, N]``."""
    return torch.where(batch.mask, batch.actions, batch.actions.new_zeros(()))


def bootstrap(batch: Batch, soft_value: torch.Tensor, config: SACConfig) -> torch.Tensor:
    """``y = r + discount * (1 - terminated) * soft_value``: ``[B]`` from ``soft_value [B]``."""
    not_done = (~batch.terminated).to(soft_value.dtype)  # [B]
    discount = config.gamma if batch.discount is None else batch.discount  # [] or [B]
    return batch.reward + discount * not_done * soft_value  # [B]


def soft_value(
    q_next: torch.Tensor, alpha: torch.Tensor, log_prob: torch.Tensor, config: SACConfig
) -> torch.Tensor:
    """The value the target bootstraps from: ``min Q'(s', a') - alpha_b log pi(a'|s')``, or
    ``min Q'(s', a')`` alone without ``config.backup_entropy``; ``[B]`` from three ``[B]``."""
    return q_next - alpha * log_prob if config.backup_entropy else q_next


def regression(
    q1: torch.Tensor, q2: torch.Tensor, y: torch.Tensor, config: SACConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(L(q1, y) + L(q2, y), mean Q)`` with ``L`` the configured MSE or Huber loss."""
    if config.critic_loss == "huber":
        delta = config.huber_delta
        loss = F.huber_loss(q1, y, delta=delta) + F.huber_loss(q2, y, delta=delta)
    else:
        loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
    return loss, 0.5 * (q1.detach().mean() + q2.detach().mean())


@torch.no_grad()
def critic_target(
    nets: Networks, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor, config: SACConfig
) -> torch.Tensor:
    """``y [B]`` from the target critics, the next-state policy noise ``[B, N]`` and ``alpha [B]``."""
    mean, log_std = policy(nets.actor, batch.next_tokens, batch.mask, batch.next_globals, config)
    nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
    obs = (batch.next_tokens, batch.mask, batch.next_globals)
    q_next = torch.minimum(
        nets.target_critics[0](*obs, nxt.action), nets.target_critics[1](*obs, nxt.action)
    )  # [B]
    return bootstrap(batch, soft_value(q_next, alpha, nxt.log_prob, config), config)  # [B]


def critic_loss(
    nets: Networks, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor, config: SACConfig
) -> CriticTerms:
    """The twin critics' regression on :func:`critic_target` at the batch's stored actions."""
    y = critic_target(nets, batch, noise, alpha, config)  # [B]
    obs, actions = (batch.tokens, batch.mask, batch.globals), stored_actions(batch)
    q1 = nets.critics[0](*obs, actions)  # [B]
    q2 = nets.critics[1](*obs, actions)  # [B]
    loss, q_mean = regression(q1, q2, y, config)
    return CriticTerms(loss, q_mean, y)


def crossq_critic_loss(
    nets: Networks, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor, config: SACConfig
) -> CriticTerms:
    """CrossQ's critic loss: ``[(s, a); (s', a')]`` through each critic in one pass in training
    mode (batch renormalisation sees both), the target from that pass's ``Q(s', a')``.

    The critics are put back in eval mode afterwards: everywhere else (the actor loss, acting)
    they use their running statistics.
    """
    with torch.no_grad():
        mean, log_std = policy(
            nets.actor, batch.next_tokens, batch.mask, batch.next_globals, config
        )
        nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
    b = batch.reward.shape[0]
    tokens = torch.cat((batch.tokens, batch.next_tokens))  # [2B, N, F]
    mask = torch.cat((batch.mask, batch.mask))  # [2B, N]
    globals_ = torch.cat((batch.globals, batch.next_globals))  # [2B, G]
    both = torch.cat((stored_actions(batch), nxt.action))  # [2B, N]
    nets.critics.train()
    try:
        q1, q1_next = nets.critics[0](tokens, mask, globals_, both).split(b)  # [B] x2
        q2, q2_next = nets.critics[1](tokens, mask, globals_, both).split(b)  # [B] x2
    finally:
        nets.critics.eval()
    with torch.no_grad():
        q_next = torch.minimum(q1_next, q2_next)  # [B]
        y = bootstrap(batch, soft_value(q_next, alpha, nxt.log_prob, config), config)  # [B]
    loss, q_mean = regression(q1, q2, y, config)
    return CriticTerms(loss, q_mean, y)


CRITIC_LOSSES: dict[str, CriticLoss] = {"polyak": critic_loss, "crossq": crossq_critic_loss}
"""The critic loss of each ``SACConfig.critic_mode``."""


def actor_loss(
    nets: Networks, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor, config: SACConfig
) -> ActorTerms:
    """The actor loss for the reparameterised sample of policy noise ``[B, N]``."""
    obs = (batch.tokens, batch.mask, batch.globals)
    mean, log_std = policy(nets.actor, *obs, config)  # [B, N] x2
    pi = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
    q = torch.minimum(nets.critics[0](*obs, pi.action), nets.critics[1](*obs, pi.action))  # [B]
    return ActorTerms((alpha * pi.log_prob - q).mean(), pi.log_prob)


def target_entropy(n_real: torch.Tensor, per_joint: float) -> torch.Tensor:
    """Per-sample target entropy ``per_joint * n_real``: ``[B]`` float from ``n_real [B]``."""
    return n_real.to(torch.get_default_dtype()) * per_joint  # [B]


def temperature_loss(
    log_alpha: torch.Tensor, log_prob: torch.Tensor, n_real: torch.Tensor, per_joint: float
) -> torch.Tensor:
    """The temperature loss, differentiable w.r.t. ``log_alpha`` (``[B]`` per sample, or ``[]``
    shared); ``log_prob [B]`` is the actor's, ``n_real [B]`` the real joints of each sample.

    Its gradient lowers alpha when the policy's entropy ``-log pi`` is above the target and raises
    it when below.
    """
    target = target_entropy(n_real, per_joint).to(log_prob)  # [B]
    return -(log_alpha * (log_prob + target).detach()).mean()
