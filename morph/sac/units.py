"""The units the agent's networks read link tokens in (``sac.token_units``).

Every token feature is a length (:mod:`morph.layout`: a link's end point ``p_i`` and the goal
relative to it, in metres). The reach task is nearly scale-free: scaling every link and the goal by
the same factor scales the goal square with them (``GOAL_SIZE * reach``), leaves the reward
``-d / reach`` and the joint-angle actions as they are. A network that reads metres still sees a
smaller arm than any it trained on as inputs outside its training range, even where the same arm
scaled up is one it handles.

* ``"metres"`` (the default): the tokens as the env gives them.
* ``"reach"``: every token divided by its arm's reach, computed from the tokens themselves
  (:func:`arm_reach`: the summed distances between consecutive end points, starting at the base),
  so arms that differ only in scale look the same to every backbone. Padded slots stay 0, and
  the reach counts real links only, so padding invariance is kept.

The conversion is a forward pre-hook on the actor and on every critic (:func:`apply_token_units`),
so every caller of the agent's networks (the losses, acting, evaluation, policy files) reads the
same units; it has no parameters and leaves state dicts unchanged. (The per-backbone benchmark,
``morph.bench backbones``, times the bare networks.)
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

TOKEN_UNITS: tuple[str, ...] = ("metres", "reach")
"""Accepted values of :attr:`morph.sac.SACConfig.token_units`."""

_MIN_REACH = 1e-6
"""Floor of the reach divided by (a row with no real link would otherwise divide by 0)."""


def arm_reach(tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Each arm's reach, the sum of its link lengths, from its tokens: ``[B]``.

    Args:
        tokens: ``[B, N, F]`` with ``tokens[..., :2]`` each link's end point relative to the base.
        mask: ``[B, N]`` bool, True at real links (real links first).
    """
    points = tokens[..., :2]  # [B, N, 2]
    previous = torch.cat((torch.zeros_like(points[:, :1]), points[:, :-1]), dim=1)  # [B, N, 2]
    lengths = torch.linalg.vector_norm(points - previous, dim=-1)  # [B, N]
    return torch.where(mask, lengths, lengths.new_zeros(())).sum(dim=-1)  # [B]


def to_reach_units(tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``tokens [B, N, F]`` divided by each arm's :func:`arm_reach`."""
    reach = arm_reach(tokens, mask).clamp_min(_MIN_REACH)  # [B]
    return tokens / reach[:, None, None]  # [B, N, F]


def _reach_units_hook(
    module: nn.Module, args: tuple[Any, ...], kwargs: dict[str, Any]
) -> tuple[tuple[Any, ...], dict[str, Any]] | None:
    """Divide the ``tokens`` argument (first positional or keyword) by the arm's reach. Inputs
    of the wrong shape pass through unchanged, for the backbone's own input check to reject."""
    tokens = args[0] if args else kwargs.get("tokens")
    mask = args[1] if len(args) > 1 else kwargs.get("mask")
    if not (
        isinstance(tokens, torch.Tensor)
        and isinstance(mask, torch.Tensor)
        and tokens.dim() == 3
        and tokens.shape[-1] >= 2
        and mask.shape == tokens.shape[:2]
        and mask.dtype == torch.bool
    ):
        return None
    scaled = to_reach_units(tokens, mask)  # [B, N, F]
    if args:
        return (scaled, *args[1:]), kwargs
    return args, {**kwargs, "tokens": scaled}


_APPLIED = "_morph_token_units"
"""Attribute that marks a module whose forward already converts its tokens."""


def apply_token_units(module: nn.Module, units: str) -> nn.Module:
    """Make ``module`` (an actor or critic, called as ``module(tokens, mask, ...)``) read its
    tokens in ``units``; returns ``module``. ``"metres"`` leaves it unchanged; applying
    ``"reach"`` twice converts once."""
    if units not in TOKEN_UNITS:
        raise ValueError(f"token_units must be one of {TOKEN_UNITS}; got {units!r}")
    if units == "reach" and getattr(module, _APPLIED, None) != "reach":
        module.register_forward_pre_hook(_reach_units_hook, with_kwargs=True)
        setattr(module, _APPLIED, "reach")
    return module
