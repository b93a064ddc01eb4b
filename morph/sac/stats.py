"""What one SAC update measured (:class:`UpdateStats`, and :class:`LoggedStats` as floats).

The fields stay tensors on the agent's device: converting to python floats forces a host-device
synchronisation, so the trainer converts only the updates it logs (:meth:`UpdateStats.to_floats`,
one synchronisation for all fields).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch


@dataclass(frozen=True)
class UpdateStats:
    """What one :meth:`SACAgent.update` measured; tensors on the agent's device, not synced."""

    critic_loss: torch.Tensor  # [] L(Q1, y) + L(Q2, y)
    actor_loss: torch.Tensor  # [] mean(alpha log pi - min Q)
    alpha: torch.Tensor  # [num_groups] temperature per group after the step
    alpha_loss: torch.Tensor | None  # [] temperature loss; None with alpha_mode="fixed"
    entropy: torch.Tensor  # [] mean over the batch of -log pi(a~|s) / n_real_joints
    q_mean: torch.Tensor  # [] mean of Q_1(s, a) and Q_2(s, a) over the batch

    @classmethod
    def of_step(
        cls,
        critic_loss: torch.Tensor,
        actor_loss: torch.Tensor,
        q_mean: torch.Tensor,
        log_prob: torch.Tensor,
        n_real: torch.Tensor,
        alpha: torch.Tensor,
        alpha_loss: torch.Tensor | None,
    ) -> UpdateStats:
        """The stats of one update from its terms: ``log_prob`` [B] of the actor's sample,
        ``n_real`` [B] real joints per sample (the entropy is per joint), ``alpha``
        [num_groups] the temperatures after the step (copied, so later steps leave it)."""
        return cls(
            critic_loss=critic_loss.detach(),
            actor_loss=actor_loss.detach(),
            alpha=alpha.detach().clone(),
            alpha_loss=alpha_loss,
            entropy=(-log_prob.detach() / n_real.to(log_prob.dtype)).mean(),
            q_mean=q_mean,
        )

    def to_floats(self) -> tuple[dict[str, float], list[float]]:
        """``({name: value} for the scalar fields, alpha per group)``, with one host sync."""
        names = ["critic_loss", "actor_loss", "entropy", "q_mean"]
        if self.alpha_loss is not None:
            names.append("alpha_loss")
        scalars = torch.stack([getattr(self, n).detach().float() for n in names])  # [S]
        flat = torch.cat([scalars, self.alpha.detach().float().reshape(-1)]).tolist()
        return dict(zip(names, flat[: len(names)], strict=True)), flat[len(names) :]


@dataclass(frozen=True)
class LoggedStats:
    """An update's stats as python floats: what a checkpoint keeps of the latest update, so the
    metrics rows after a resume carry it as the uninterrupted run's do."""

    scalars: dict[str, float]
    alphas: list[float]  # [num_groups]

    @classmethod
    def of_saved(cls, saved: Any) -> LoggedStats:
        """From ``list(stats.to_floats())`` as a checkpoint holds it: ``[{name: value}, [alpha]]``."""
        if not (isinstance(saved, list | tuple) and len(saved) == 2):
            raise ValueError(f"expected [scalars, alphas] of an update's stats; got {saved!r}")
        scalars, alphas = saved
        return cls({str(k): float(v) for k, v in dict(scalars).items()}, [float(a) for a in alphas])

    def to_floats(self) -> tuple[dict[str, float], list[float]]:
        """``({name: value}, alpha per group)``, as :meth:`UpdateStats.to_floats` gives them."""
        return dict(self.scalars), list(self.alphas)
