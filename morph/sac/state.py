"""An agent's state: saving and exact restoring, partial loads for fine-tuning, compatibility.

:func:`save` holds the backbone's name and config and the data spec next to the weights, the
optimisers, the temperature, the update counter and the sampling generator, all as tensors and
plain values (readable by ``torch.load(weights_only=True)``). Before loading,
:func:`check_compatible` compares the saved backbone, config and spec with the agent's and names
the first mismatch, rather than letting ``load_state_dict`` fail on a tensor shape. Fields added
to a backbone config after a checkpoint was written get the value that reproduces what that
checkpoint's networks were (:func:`upgrade_backbone_config`).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import TYPE_CHECKING, Any, cast

import torch

from morph.backbones.base import BackboneSpec
from morph.sac.config import SACConfig, TokenUnits
from morph.sac.networks import resolve_backbone
from morph.sac.units import TOKEN_UNITS

if TYPE_CHECKING:
    from morph.sac.agent import SACAgent

# A backbone-config field added after checkpoints were written -> the value those had.
_ADDED_FIELDS: dict[str, Any] = {
    "critic_layer_norm": False,  # critics without LayerNorm (it is now on by default)
    "critic_batch_renorm": False,
    "graph": "sparse",  # the gnn's message passing before its dense variant existed
}


def config_dict(config: Any) -> dict[str, Any] | None:
    """A backbone config dataclass as a dict (``None`` for anything else)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return dataclasses.asdict(config)
    return None


def upgrade_backbone_config(
    saved: dict[str, Any] | None, config_cls: type
) -> dict[str, Any] | None:
    """A checkpoint's backbone config with the fields it predates set as its networks were."""
    if saved is None:
        return saved
    names = {f.name for f in dataclasses.fields(config_cls)}
    upgraded = dict(saved)
    for name, value in _ADDED_FIELDS.items():
        if name in names and name not in saved:
            upgraded[name] = value
    return upgraded


def check_compatible(
    state: dict[str, Any],
    *,
    backbone: str,
    backbone_config: Any,
    spec: BackboneSpec,
    same_n_max: bool = True,
) -> None:
    """Raise ValueError unless ``state`` is of this backbone, backbone config and data spec.

    The config's ``execution_fields`` (a property a backbone's ``Config`` may define, e.g. the
    gated ``gnn``'s ``graph``) are left out of the comparison: they change how the networks
    compute, not their function or parameters.

    With ``same_n_max=False`` the padded length may differ (fine-tuning or evaluating on longer
    arms: backbones whose weights do not depend on it load fine).
    """
    if state.get("backbone") != backbone:
        raise ValueError(
            f"state is of backbone {state.get('backbone')!r}; this agent uses {backbone!r}"
        )
    mine = config_dict(backbone_config)
    saved_config = state.get("backbone_config")
    if backbone_config is not None:
        saved_config = upgrade_backbone_config(saved_config, type(backbone_config))
    execution = getattr(backbone_config, "execution_fields", ())
    if mine is not None and isinstance(saved_config, dict):  # (how, not what, it computes)
        mine = {k: v for k, v in mine.items() if k not in execution}
        saved_config = {k: v for k, v in saved_config.items() if k not in execution}
    if saved_config != mine:
        raise ValueError(
            f"state has backbone config {state.get('backbone_config')}; this agent has {mine}"
        )
    expected = dataclasses.asdict(spec)
    saved = dict(state.get("spec") or {})
    if not same_n_max:
        saved.pop("n_max", None)
        expected.pop("n_max")
    if saved != expected:
        raise ValueError(f"state has spec {state.get('spec')}; this agent has {spec}")


def check_resumable(state: dict[str, Any], config: SACConfig, num_groups: int) -> None:
    """Raise ValueError unless ``state`` has this temperature mode and group count."""
    if state["alpha"]["mode"] != config.alpha_mode:
        raise ValueError(
            f"state uses alpha_mode {state['alpha']['mode']!r}; this agent uses "
            f"{config.alpha_mode!r}"
        )
    if state["num_groups"] != num_groups:
        raise ValueError(f"state has num_groups={state['num_groups']}; this agent has {num_groups}")


def save(agent: SACAgent) -> dict[str, Any]:
    """Everything an exact resume of ``agent`` needs, as tensors, numbers, strings, dicts, lists.

    Tensors are references (as with ``nn.Module.state_dict``); ``torch.save`` copies them.
    """
    return {
        "backbone": agent.backbone_name,
        "backbone_config": config_dict(agent.backbone_config),
        "spec": dataclasses.asdict(agent.spec),
        "sac_config": agent.config.to_dict(),
        "num_groups": agent.num_groups,
        "finetune_mode": agent.finetune_mode,
        "actor": agent.actor.state_dict(),
        "critics": [c.state_dict() for c in agent.critics],
        "target_critics": [c.state_dict() for c in agent.target_critics],
        "actor_optimizer": agent.actor_optimizer.state_dict(),
        "critic_optimizer": agent.critic_optimizer.state_dict(),
        "alpha": agent.alpha.state_dict(),
        "num_updates": agent.num_updates,
        "generator": agent.generator.get_state(),
    }


def restore(agent: SACAgent, saved: dict[str, Any]) -> None:
    """Restore :func:`save` exactly: networks, targets, optimisers, alpha, counter, generator.

    The optimisers' hyper-parameters (learning rates) come back from the saved state.

    Raises:
        ValueError: if the state is of another backbone, backbone config, spec, group count or
            alpha mode.
    """
    _check(agent, saved)
    check_resumable(saved, agent.config, agent.num_groups)
    load_weights(agent, saved)
    agent.set_finetune_mode(saved["finetune_mode"])
    # deepcopy: Optimizer.load_state_dict keeps the given moment tensors by reference.
    agent.actor_optimizer.load_state_dict(copy.deepcopy(saved["actor_optimizer"]))
    agent.critic_optimizer.load_state_dict(copy.deepcopy(saved["critic_optimizer"]))
    agent.alpha.load_state_dict(saved["alpha"])
    agent.num_updates = int(saved["num_updates"])
    agent.generator.set_state(saved["generator"])


def load_weights(agent: SACAgent, saved: dict[str, Any]) -> None:
    """Load only the actor, critics and target critics of ``saved`` (for fine-tuning).

    Keeps the agent's optimisers, temperature, counter, generator and fine-tune mode (a fine-tune
    carries the saved temperature over with :func:`carry_alpha`). ``spec.n_max`` may differ from
    the saved one (to fine-tune or evaluate on longer arms): backbones whose weights do not depend
    on it load fine, the others (``mlp``) fail with a ValueError naming the mismatch.
    """
    _check(agent, saved, same_n_max=False)
    pairs = [(agent.actor, saved["actor"], "actor")]
    pairs += [(m, sd, "critic") for m, sd in zip(agent.critics, saved["critics"], strict=True)]
    targets = zip(agent.target_critics, saved["target_critics"], strict=True)
    pairs += [(m, sd, "target critic") for m, sd in targets]
    for module, weights, what in pairs:
        try:
            module.load_state_dict(weights)
        except RuntimeError as err:
            raise ValueError(
                f"the saved {what} does not fit this agent (saved spec {saved.get('spec')}, "
                f"this agent's {dataclasses.asdict(agent.spec)}): {str(err).splitlines()[0]}"
            ) from None


def carry_alpha(agent: SACAgent, saved: dict[str, Any]) -> list[float]:
    """Start the agent's temperature from the one in ``saved`` (a fine-tune).

    With as many groups as the saved agent, group ``g`` gets the saved group ``g``; otherwise (a
    2+4-link agent fine-tuned on one arm, say) every group gets the mean of the saved
    ``log alpha``. The temperature's optimiser starts afresh.

    Returns:
        The carried ``log alpha`` per group.
    """
    log_alpha = torch.as_tensor(saved["alpha"]["log_alpha"], dtype=torch.float32).reshape(-1)
    if log_alpha.numel() == 0 or not bool(torch.isfinite(log_alpha).all()):
        raise ValueError(f"the saved log alpha must be finite numbers; got {log_alpha.tolist()}")
    if log_alpha.numel() != agent.num_groups:
        log_alpha = log_alpha.mean().expand(agent.num_groups)
    agent.alpha.set_log_alpha(log_alpha.to(agent.device))
    return [float(v) for v in agent.alpha.log_alpha().cpu()]


def rebuild(
    cls: type[SACAgent],
    saved: dict[str, Any],
    *,
    device: torch.device | str = "cpu",
    backbone: Any = None,
) -> SACAgent:
    """An agent of class ``cls`` rebuilt from :func:`save` alone (e.g. to evaluate a checkpoint).

    Args:
        cls: :class:`morph.sac.agent.SACAgent` or a subclass.
        saved: what :func:`save` returned (possibly through a checkpoint file).
        device: where to put it.
        backbone: the backbone class, if it is not in the registry as ``saved["backbone"]``.
    """
    bb = resolve_backbone(saved["backbone"] if backbone is None else backbone)
    config_cls = type(bb.presets["default"])
    config = upgrade_backbone_config(saved.get("backbone_config"), config_cls)
    agent = cls(
        bb,
        BackboneSpec(**saved["spec"]),
        config_cls(**config) if config is not None else None,
        SACConfig.from_dict(saved["sac_config"]),
        num_groups=int(saved["num_groups"]),
        device=device,
    )
    restore(agent, saved)
    return agent


def _check(agent: SACAgent, saved: dict[str, Any], *, same_n_max: bool = True) -> None:
    check_compatible(
        saved,
        backbone=agent.backbone_name,
        backbone_config=agent.backbone_config,
        spec=agent.spec,
        same_n_max=same_n_max,
    )
    units = saved_token_units(saved)
    if units != agent.config.token_units:
        raise ValueError(
            f"the saved networks read tokens in {units!r} units, this agent's in "
            f"{agent.config.token_units!r}: set --set sac.token_units={units}"
        )


def saved_token_units(saved: dict[str, Any]) -> TokenUnits:
    """The ``token_units`` the networks of ``saved`` were trained with (``"metres"`` for states
    written before the field existed)."""
    units = (saved.get("sac_config") or {}).get("token_units", "metres")
    if units not in TOKEN_UNITS:
        raise ValueError(f"the saved token_units must be one of {TOKEN_UNITS}; got {units!r}")
    return cast(TokenUnits, units)
