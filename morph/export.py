"""Policy and agent files: ``python -m morph.export RUN_OR_CHECKPOINT --out policy.pt``.

A training checkpoint holds the actor, both critics, their targets, the optimisers, the replay
buffer and every random state: megabytes to gigabytes. A *policy file* holds only what acting
needs, the actor's weights and how to rebuild it (backbone, its config, the data sizes); an
*agent file* (``--with-critics``) adds the critics, their targets and the temperature, which is
what a fine-tune starts from (``--init-from``). Both are written like a checkpoint (atomically,
loadable with ``torch.load(weights_only=True)``), so a trained agent can be shared, committed
beside its results or to the zoo (:mod:`morph.zoo`), and loaded with :func:`load_policy` (also
``morph.load_policy``), a callable on padded or flat observations.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from morph.atomic import check_output_file
from morph.cli import HelpFormatter
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs, pad_flat_obs
from morph.morphology import THETA_MAX
from morph.run_dir import CHECKPOINT_FILE

if TYPE_CHECKING:
    import torch

# torch and the backbones are imported where they are used, so --help is quick.

POLICY_FORMAT: str = "morph-policy"
"""The ``kind`` of a policy file (a training checkpoint has none)."""

AGENT_FORMAT: str = "morph-agent"
"""The ``kind`` of an agent file: a policy file plus the critics, targets and temperature."""

ACTING_FORMATS: tuple[str, ...] = (POLICY_FORMAT, AGENT_FORMAT)
"""File kinds that :func:`policy_from_payload` reads the actor of directly."""

Policy = Callable[[VecObs | np.ndarray], np.ndarray]
"""Observations -> deterministic actions: a padded :class:`VecObs` ``[K, N_max, ...]`` gives
``[K, N_max]``, a flat single-arm observation ``(4 N + 1,)`` (or ``[B, 4 N + 1]``) gives ``(N,)``
(or ``[B, N]``); see :func:`load_policy`."""


def policy_payload(ckpt: dict[str, Any], source: str) -> dict[str, Any]:
    """The policy file's content, from a loaded training checkpoint."""
    from morph.sac.state import saved_token_units

    agent = ckpt["agent"]
    return {
        "kind": POLICY_FORMAT,
        "backbone": agent["backbone"],
        "backbone_config": agent["backbone_config"],
        "spec": agent["spec"],
        "token_units": saved_token_units(agent),
        "actor": {k: v.detach().cpu().clone() for k, v in agent["actor"].items()},
        "source": {
            "checkpoint": source,
            "step": int(ckpt.get("step", 0)),
            "train_config": ckpt.get("train_config"),
        },
    }


def agent_payload(ckpt: dict[str, Any], source: str) -> dict[str, Any]:
    """The agent file's content: the policy file's, plus ``agent`` (the weights and temperature
    a fine-tune loads, in a checkpoint's layout) and ``n_max``; no optimiser, buffer or RNG."""
    agent = ckpt["agent"]

    def cpu(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().clone() for k, v in state.items()}

    payload = policy_payload(ckpt, source)
    payload["kind"] = AGENT_FORMAT
    payload["n_max"] = int(ckpt.get("n_max", agent["spec"]["n_max"]))
    payload["agent"] = {
        **{k: agent[k] for k in ("backbone", "backbone_config", "spec", "sac_config")},
        "num_groups": agent["num_groups"],
        "actor": payload["actor"],
        "critics": [cpu(c) for c in agent["critics"]],
        "target_critics": [cpu(c) for c in agent["target_critics"]],
        "alpha": {"mode": agent["alpha"]["mode"], "log_alpha": agent["alpha"]["log_alpha"]},
    }
    return payload


def export_policy(source: str | Path, out: str | Path, *, with_critics: bool = False) -> Path:
    """Write the policy (or, ``with_critics``, the agent file) of ``source`` (a run directory or
    checkpoint) to ``out``; returns ``out``."""
    from morph.checkpoint import load_checkpoint, save_checkpoint

    path = Path(source)
    if path.is_dir():
        path = path / CHECKPOINT_FILE
    ckpt = load_checkpoint(path)
    if ckpt.get("kind") in ACTING_FORMATS:
        raise ValueError(f"{path} is already a {ckpt['kind']} file; export from a checkpoint")
    make = agent_payload if with_critics else policy_payload
    save_checkpoint(out, make(ckpt, str(path)))
    return Path(out)


def flat_to_vecobs(obs: np.ndarray) -> VecObs:
    """Flat single-arm observations ``(4 N + G,)`` or ``[B, 4 N + G]`` (one ``N``) as a
    :class:`VecObs` ``[B, N, ...]``; the link count is read off the width."""
    flat = np.asarray(obs, dtype=np.float32)
    batch = flat[None] if flat.ndim == 1 else flat  # [B, 4 N + G]
    n, extra = divmod(batch.shape[-1] - GLOBAL_DIM, TOKEN_DIM)
    if batch.ndim != 2 or n < 1 or extra:
        raise ValueError(
            f"a flat observation must have shape ({TOKEN_DIM} * N + {GLOBAL_DIM},) or "
            f"(B, {TOKEN_DIM} * N + {GLOBAL_DIM}) for an N-link arm; got shape {flat.shape}"
        )
    return pad_flat_obs(list(batch), [n] * len(batch), n)


def load_policy(path: str | Path, device: str = "cpu", *, radians: bool = False) -> Policy:
    """The deterministic policy (``tanh`` of the actor's mean) of a policy file or a checkpoint.

    The returned function takes either

    * a :class:`morph.layout.VecObs` with ``N <= spec.n_max`` links (any ``N`` for backbones
      without a fixed width), as :class:`morph.envs.MultiMorphologyVectorEnv` returns it, and
      returns actions ``[K, N]`` (0 at padded links); or
    * a flat single-arm observation ``(4 N + 1,)``, as :class:`morph.envs.PlanarReacherEnv`
      returns it (:mod:`morph.layout`), or a batch ``[B, 4 N + 1]`` of arms with the same ``N``,
      and returns actions ``(N,)`` (or ``[B, N]``).

    Args:
        path: a policy or agent file (:func:`export_policy`), a checkpoint, a run directory, or
            ``zoo:NAME`` (:mod:`morph.zoo`).
        device: where the actor runs.
        radians: return radians (unit actions times :data:`morph.morphology.THETA_MAX`, what
            ``PlanarReacherEnv.step`` and ``MultiMorphologyVectorEnv.step`` take) instead of
            unit actions in ``[-1, 1]`` (what morph's evaluation and the adapters of
            :mod:`morph.envs.gym_adapters` take).
    """
    from morph.checkpoint import load_checkpoint

    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT_FILE
    data = load_checkpoint(p)
    if data.get("kind") not in ACTING_FORMATS:
        data = policy_payload(data, str(p))
    return policy_from_payload(data, device, radians=radians)


def policy_from_payload(
    data: dict[str, Any], device: str = "cpu", *, radians: bool = False
) -> Policy:
    """:func:`load_policy` on a policy file's content already loaded (see :func:`policy_payload`)."""
    import torch

    from morph.backbones import get_backbone
    from morph.backbones.base import BackboneSpec
    from morph.sac.distributions import deterministic_action
    from morph.sac.units import apply_token_units

    backbone = get_backbone(data["backbone"])
    config_cls = type(backbone.presets["default"])
    names = {f.name for f in dataclasses.fields(config_cls)}
    config = config_cls(**{k: v for k, v in data["backbone_config"].items() if k in names})
    actor = backbone.build_actor(BackboneSpec(**data["spec"]), config)
    apply_token_units(actor, data.get("token_units", "metres"))  # files before the field: metres
    actor.load_state_dict(data["actor"])
    actor.to(device).eval()

    scale = THETA_MAX if radians else 1.0

    @torch.no_grad()
    def act(obs: VecObs) -> np.ndarray:
        tokens = torch.as_tensor(obs.tokens, dtype=torch.float32, device=device)  # [K, N, F]
        mask = torch.as_tensor(obs.mask, dtype=torch.bool, device=device)  # [K, N]
        globals_ = torch.as_tensor(obs.globals, dtype=torch.float32, device=device)  # [K, G]
        mean, _ = actor(tokens, mask, globals_)  # [K, N]
        return deterministic_action(mean, mask).cpu().numpy() * scale  # [K, N]

    def policy(obs: VecObs | np.ndarray) -> np.ndarray:
        if isinstance(obs, VecObs):
            return act(obs)  # [K, N]
        flat = np.asarray(obs)
        actions = act(flat_to_vecobs(flat))  # [B, N]
        return actions[0] if flat.ndim == 1 else actions  # [N] or [B, N]

    return policy


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.export",
        description=__doc__.split("\n\n")[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument("source", type=Path, help="a run directory or a checkpoint file")
    p.add_argument("--out", type=Path, required=True, help="the policy file to write")
    p.add_argument(
        "--with-critics",
        action="store_true",
        help="write an agent file: the policy plus the critics, their targets and the "
        "temperature, which a fine-tune (--init-from) can start from",
    )
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.export``."""
    args = build_parser().parse_args(argv)
    try:
        check_output_file(Path(args.out), "--out")
        out = export_policy(args.source, args.out, with_critics=args.with_critics)
    except (ValueError, OSError) as err:
        print(f"morph.export: error: {err}", file=sys.stderr)
        return 2
    print(f"morph.export: wrote {out} ({out.stat().st_size:,} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
