"""Polyak (exponential moving average) update of target networks."""

from __future__ import annotations

import torch
from torch import nn


@torch.no_grad()
def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """``target <- target + tau * (online - target)`` for every parameter; buffers are copied.

    Uses the multi-tensor ``torch._foreach_lerp_`` (one kernel launch per dtype/device group
    instead of one per tensor; present in every torch this project supports, >= 2.4).

    Args:
        online: the trained network.
        target: its target copy (same architecture).
        tau: in ``(0, 1]``; 1 copies.
    """
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1]; got {tau}")
    target_params = list(target.parameters())
    online_params = list(online.parameters())
    if len(target_params) != len(online_params):
        raise ValueError(
            f"online and target differ: {len(online_params)} vs {len(target_params)} parameters"
        )
    online_data = [p.detach() for p in online_params]
    target_data = [p.detach() for p in target_params]
    if tau == 1.0:
        torch._foreach_copy_(target_data, online_data)
    else:
        torch._foreach_lerp_(target_data, online_data, tau)
    for tb, ob in zip(target.buffers(), online.buffers(), strict=True):
        tb.copy_(ob)
