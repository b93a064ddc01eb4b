"""The agent's networks: built from a backbone, frozen per fine-tune mode, counted.

The SAC core only talks to the backbone contract (:mod:`morph.backbones.base`): it never looks
inside a network except for its ``.output_layer``.

Fine-tune modes (:func:`freeze`). A module's *trunk* is every parameter but those of its
``output_layer``, so a mode freezes the same part of every backbone:

* ``"full"``: everything trains (the default);
* ``"frozen-trunk"``: the actor's trunk is frozen, so the policy is re-fitted as a linear read-out
  of the pretrained features; the critics train fully (the value function must re-fit to the new
  arm even when the policy's features are kept);
* ``"heads"``: the trunks of the actor and of both critics are frozen; only the three output
  layers train.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from morph.backbones.base import Backbone, BackboneSpec
from morph.sac.units import apply_token_units

FINETUNE_MODES: tuple[str, ...] = ("full", "frozen-trunk", "heads")
"""Accepted fine-tune modes (see the module docstring)."""


@dataclass(frozen=True)
class Networks:
    """The actor, the twin critics and their Polyak targets (what the losses read)."""

    actor: nn.Module
    critics: nn.ModuleList  # two critics
    target_critics: nn.ModuleList  # their targets, never trained (unused by CrossQ)


def build_networks(
    backbone: Backbone,
    spec: BackboneSpec,
    config: Any,
    device: torch.device,
    init_seed: int | None,
    token_units: str = "metres",
) -> Networks:
    """Build the actor, two critics and target copies, checked against the contract.

    With ``init_seed``, the initialisation runs under a forked CPU generator seeded with it, so
    torch's global generator is left untouched. Every network reads its tokens in
    ``token_units`` (:func:`morph.sac.units.apply_token_units`), the targets too.
    """
    seeded = torch.random.fork_rng(devices=[]) if init_seed is not None else nullcontext()
    with seeded:
        if init_seed is not None:
            torch.manual_seed(init_seed)
        actor = backbone.build_actor(spec, config)
        critics = [backbone.build_critic(spec, config) for _ in range(2)]
    for module in (actor, *critics):
        apply_token_units(module, token_units)
    critic_list = nn.ModuleList(critics).to(device)
    nets = Networks(actor.to(device), critic_list, copy.deepcopy(critic_list))
    nets.target_critics.requires_grad_(False)
    for module, what in ((nets.actor, "actor"), (nets.critics[0], "critic")):
        output_params(module, what, backbone.name)  # fails early without an output_layer
    return nets


def freeze(nets: Networks, mode: str) -> None:
    """Set ``requires_grad`` of the actor and critics for fine-tune ``mode``."""
    if mode not in FINETUNE_MODES:
        raise ValueError(f"fine-tune mode must be one of {FINETUNE_MODES}; got {mode!r}")
    nets.actor.requires_grad_(True)
    nets.critics.requires_grad_(True)
    frozen = {"full": [], "frozen-trunk": [nets.actor], "heads": [nets.actor, *nets.critics]}
    for module in frozen[mode]:
        module.requires_grad_(False)
        module.output_layer.requires_grad_(True)


def trainable(module: nn.Module) -> list[nn.Parameter]:
    """The parameters of ``module`` that train under the current fine-tune mode."""
    return [p for p in module.parameters() if p.requires_grad]


def parameter_counts(nets: Networks) -> dict[str, int]:
    """Parameters of the actor and of ONE critic, in total and trainable."""
    return {
        "actor": count(nets.actor.parameters()),
        "critic": count(nets.critics[0].parameters()),
        "actor_trainable": count(trainable(nets.actor)),
        "critic_trainable": count(trainable(nets.critics[0])),
    }


def count(params: Iterable[nn.Parameter]) -> int:
    """The number of scalars in ``params``."""
    return int(sum(p.numel() for p in params))


def resolve_backbone(backbone: str | Backbone) -> Backbone:
    """A backbone class from a registry name, or the class itself after a contract check."""
    if isinstance(backbone, str):
        from morph.backbones import get_backbone  # the registry imports every backbone

        return get_backbone(backbone)
    missing = [
        a for a in ("name", "presets", "build_actor", "build_critic") if not hasattr(backbone, a)
    ]
    if missing:
        raise ValueError(
            f"backbone must be a registered name or a class with name, presets, build_actor and "
            f"build_critic; {backbone!r} lacks {missing}"
        )
    return backbone


def resolve_backbone_config(backbone: Backbone, config: Any) -> Any:
    """``None`` -> the ``"default"`` preset; a string -> that preset; anything else as given."""
    if config is None:
        config = "default"
    if isinstance(config, str):
        if config not in backbone.presets:
            raise ValueError(
                f"backbone {backbone.name!r} has no preset {config!r}; presets: "
                f"{sorted(backbone.presets)}"
            )
        return backbone.presets[config]
    return config


def check_crossq_critics(critic: nn.Module, backbone: str) -> None:
    """CrossQ needs critics that batch-renormalise (and no LayerNorm in their Q layers)."""
    names = {type(m).__name__ for m in critic.modules()}
    if "BatchRenorm1d" not in names:
        raise ValueError(
            f"sac.critic_mode=crossq needs critics with batch renormalisation; backbone "
            f"{backbone!r} built one without: --set backbone.critic_batch_renorm=true "
            "--set backbone.critic_layer_norm=false"
        )


def output_params(module: nn.Module, what: str, backbone: str) -> set[int]:
    """Ids of the parameters of ``module.output_layer``, checked to be the module's own."""
    layer = getattr(module, "output_layer", None)
    if not isinstance(layer, nn.Module):
        raise ValueError(
            f"backbone {backbone!r} built a {what} without an output_layer module "
            "(see morph.backbones.base)"
        )
    own = {id(p) for p in module.parameters()}
    ids = {id(p) for p in layer.parameters()}
    if not ids or not ids <= own:
        raise ValueError(
            f"backbone {backbone!r}: the {what}'s output_layer must be a sub-module with "
            "parameters (see morph.backbones.base)"
        )
    return ids


def adam(params: list[nn.Parameter], lr: float) -> torch.optim.Optimizer:
    """Adam with the fused kernel where the device supports it, else the multi-tensor one."""
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


def derive_seeds(seed: int | None) -> tuple[int | None, int | None]:
    """Two independent 63-bit seeds (initialisation, sampling) from one, via a SeedSequence."""
    if seed is None:
        return None, None
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be an int >= 0 or None; got {seed!r}")
    words = np.random.SeedSequence(seed).generate_state(2, dtype=np.uint64)
    return int(words[0] >> np.uint64(1)), int(words[1] >> np.uint64(1))
