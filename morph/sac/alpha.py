"""The entropy temperature alpha, as a small strategy object (after Tianshou's ``Alpha``).

The target entropy is per *sample*: ``target_entropy_per_joint * n_real_joints(sample)``, so a
batch that mixes 2-link and 4-link arms asks each sample for the entropy its own action dimension
calls for (with the default ``-1.0``: -2 and -4 nats). The temperature loss of the learned modes is
likewise per sample::

    loss = -mean_b( log_alpha[group_b] * (log pi(a_b | s_b) + target_b).detach() )

so alpha falls when the policy's entropy ``-log pi`` is above the target and rises when below.

Modes (``SACConfig.alpha_mode``):

* ``"auto-shared"`` (the default): one learned ``log alpha`` for every sample. Because the target
  is normalised per joint, one temperature means the same thing for every link count; there is one
  moving part instead of one per morphology, and the pooled batch gives it a low-variance gradient.
  Updated with :class:`torch.optim.Adam` (a dense one-element parameter).
* ``"auto-per-group"``: one learned ``log alpha`` per group id (the batch's ``group [B]``: the index
  of the training morphology, or ``n_links - 1`` for a random sampler). Worth it when morphologies
  differ strongly in difficulty, so that an easy arm can go greedy while a hard one keeps exploring.
  Updated with :class:`torch.optim.SparseAdam` over an embedding table, so a group absent from a
  batch is not moved at all (plain Adam would keep moving it on stale momentum).
* ``"fixed"``: ``alpha = init_alpha`` for ever; no loss, no optimiser.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import torch
from torch import nn

from morph.sac.config import SACConfig
from morph.sac.losses import temperature_loss


class Temperature(NamedTuple):
    """A shared learned temperature that the fused step (:mod:`morph.sac.fused`) steps itself:
    its ``[1, 1]`` log alpha, the plain :class:`torch.optim.Adam` holding its state, and the
    target entropy per joint."""

    log_alpha: torch.Tensor  # [1, 1]
    optimizer: torch.optim.Optimizer
    target_entropy_per_joint: float


class Alpha(ABC):
    """Entropy temperature strategy: one alpha per group, looked up per sample."""

    mode: str
    num_groups: int

    @abstractmethod
    def log_alpha(self) -> torch.Tensor:
        """``log alpha`` per group, ``[num_groups]``, detached."""

    def values(self) -> torch.Tensor:
        """``alpha`` per group, ``[num_groups]``, detached."""
        return self.log_alpha().exp()  # [G]

    @abstractmethod
    def set_log_alpha(self, log_alpha: torch.Tensor) -> None:
        """Set ``log alpha`` per group from ``log_alpha [num_groups]``; a learned temperature's
        optimiser starts afresh (its moments belonged to the old values)."""

    def per_sample(self, group: torch.Tensor) -> torch.Tensor:
        """``alpha[group_b]`` for each sample: ``[B]`` from ``group [B]`` int64, detached."""
        return self.values()[group]  # [B]

    @abstractmethod
    def update(
        self, log_prob: torch.Tensor, n_real: torch.Tensor, group: torch.Tensor
    ) -> torch.Tensor | None:
        """One temperature step from the actor's ``log_prob [B]``; returns the loss (or None)."""

    def fusable(self) -> Temperature | None:
        """What the fused step (:mod:`morph.sac.fused`) needs to take this temperature's step
        itself, or ``None`` where :meth:`update` must take it (fixed, per-group)."""
        return None

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Tensors and plain values only (loadable with ``torch.load(weights_only=True)``)."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""

    def _check_state(self, state: dict[str, Any]) -> torch.Tensor:
        if state.get("mode") != self.mode:
            raise ValueError(
                f"alpha state is for mode {state.get('mode')!r}; this agent uses {self.mode!r}"
            )
        log_alpha = state["log_alpha"]
        if tuple(log_alpha.shape) != (self.num_groups,):
            raise ValueError(
                f"alpha state has {tuple(log_alpha.shape)} groups; this agent has {self.num_groups}"
            )
        return log_alpha


class FixedAlpha(Alpha):
    """A constant temperature (``alpha_mode="fixed"``)."""

    mode = "fixed"

    def __init__(self, alpha: float, num_groups: int = 1, device: torch.device | str = "cpu"):
        """Args:
        alpha: the temperature, > 0.
        num_groups: how many group ids batches may carry.
        device: where the value lives.
        """
        _check_args(alpha, num_groups)
        self.num_groups = num_groups
        self._log_alpha = torch.full((num_groups,), math.log(alpha), device=device)  # [G]

    def log_alpha(self) -> torch.Tensor:
        return self._log_alpha

    def set_log_alpha(self, log_alpha: torch.Tensor) -> None:
        self._log_alpha.copy_(_checked_log_alpha(log_alpha, self.num_groups))

    def update(
        self, log_prob: torch.Tensor, n_real: torch.Tensor, group: torch.Tensor
    ) -> torch.Tensor | None:
        return None

    def state_dict(self) -> dict[str, Any]:
        return {"mode": self.mode, "log_alpha": self._log_alpha.detach().cpu().clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._log_alpha.copy_(self._check_state(state))


class AutoAlpha(Alpha):
    """A learned temperature, shared by all samples or one per group."""

    def __init__(
        self,
        *,
        init_alpha: float,
        target_entropy_per_joint: float,
        lr: float,
        num_groups: int = 1,
        per_group: bool = False,
        device: torch.device | str = "cpu",
    ):
        """Args:
        init_alpha: starting temperature of every group, > 0.
        target_entropy_per_joint: target entropy per real joint.
        lr: learning rate of ``log alpha``.
        num_groups: how many group ids batches may carry (any of them may be absent).
        per_group: one temperature per group (``"auto-per-group"``) instead of one shared.
        device: where ``log alpha`` lives.
        """
        _check_args(init_alpha, num_groups)
        self.mode = "auto-per-group" if per_group else "auto-shared"
        self.num_groups = num_groups
        self.per_group = per_group
        self.target_entropy_per_joint = float(target_entropy_per_joint)
        rows = num_groups if per_group else 1
        # (from_pretrained: no random initialisation, so torch's global generator is not drawn.)
        start = torch.full((rows, 1), math.log(init_alpha), device=device)  # [rows, 1]
        if per_group:
            # An embedding table with sparse gradients: SparseAdam then moves only the rows a
            # batch touched (see the module docstring).
            self._table = nn.Embedding.from_pretrained(start, freeze=False, sparse=True)
            self.optimizer: torch.optim.Optimizer = torch.optim.SparseAdam(
                self._table.parameters(), lr=lr
            )
        else:
            # One row, present in every batch: lazy Adam would be plain Adam. A dense gradient
            # and torch.optim.Adam make the temperature step cheaper than a sparse gradient
            # through SparseAdam (docs/benchmarks.md, "What was done, what was measured and
            # dropped").
            self._table = nn.Embedding.from_pretrained(start, freeze=False, sparse=False)
            self.optimizer = torch.optim.Adam(self._table.parameters(), lr=lr, foreach=False)

    def log_alpha(self) -> torch.Tensor:
        weight = self._table.weight.detach()[:, 0]  # [rows]
        return weight if self.per_group else weight.expand(self.num_groups)  # [G]

    def loss(
        self, log_prob: torch.Tensor, n_real: torch.Tensor, group: torch.Tensor
    ) -> torch.Tensor:
        """:func:`morph.sac.losses.temperature_loss` on this strategy's ``log alpha``."""
        if self.per_group:
            log_alpha = self._table(group)[:, 0]  # [B]
        else:
            log_alpha = self._table.weight[0, 0]  # [] the one shared row
        return temperature_loss(log_alpha, log_prob, n_real, self.target_entropy_per_joint)

    def set_log_alpha(self, log_alpha: torch.Tensor) -> None:
        values = _checked_log_alpha(log_alpha, self.num_groups)
        if not self.per_group:
            values = values.mean().reshape(1)
        with torch.no_grad():
            self._table.weight.copy_(values.to(self._table.weight)[:, None])
        self.optimizer.state.clear()

    def fusable(self) -> Temperature | None:
        if self.per_group:
            return None
        return Temperature(self._table.weight, self.optimizer, self.target_entropy_per_joint)

    def update(
        self, log_prob: torch.Tensor, n_real: torch.Tensor, group: torch.Tensor
    ) -> torch.Tensor | None:
        loss = self.loss(log_prob, n_real, group)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss.detach()

    def state_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "log_alpha": self.log_alpha().cpu().clone(),
            "optimizer": self.optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        log_alpha = self._check_state(state)
        with torch.no_grad():
            rows = log_alpha if self.per_group else log_alpha[:1]
            self._table.weight.copy_(rows[:, None])
        # deepcopy: Optimizer.load_state_dict keeps the given moment tensors by reference, so an
        # in-memory round trip would otherwise share (and double-update) them.
        saved = copy.deepcopy(state["optimizer"])
        # States written before "auto-shared" moved from SparseAdam to Adam lack Adam's group
        # keys (weight_decay, amsgrad, ...); the moments and step count mean the same in both.
        for group in saved["param_groups"]:
            for key, value in self.optimizer.defaults.items():
                group.setdefault(key, value)
        self.optimizer.load_state_dict(saved)


def make_alpha(config: SACConfig, num_groups: int, device: torch.device | str = "cpu") -> Alpha:
    """The strategy ``config.alpha_mode`` names."""
    if config.alpha_mode == "fixed":
        return FixedAlpha(config.init_alpha, num_groups, device)
    return AutoAlpha(
        init_alpha=config.init_alpha,
        target_entropy_per_joint=config.target_entropy_per_joint,
        lr=config.alpha_lr,
        num_groups=num_groups,
        per_group=config.alpha_mode == "auto-per-group",
        device=device,
    )


def _checked_log_alpha(log_alpha: torch.Tensor, num_groups: int) -> torch.Tensor:
    values = torch.as_tensor(log_alpha).detach().reshape(-1)
    if values.numel() != num_groups or not bool(torch.isfinite(values).all()):
        raise ValueError(
            f"log_alpha must be {num_groups} finite numbers (one per group); got {values.tolist()}"
        )
    return values


def _check_args(alpha: float, num_groups: int) -> None:
    if not (isinstance(alpha, int | float) and math.isfinite(alpha) and alpha > 0):
        raise ValueError(f"alpha must be a finite number > 0; got {alpha!r}")
    if not isinstance(num_groups, int) or isinstance(num_groups, bool) or num_groups < 1:
        raise ValueError(f"num_groups must be an int >= 1; got {num_groups!r}")
