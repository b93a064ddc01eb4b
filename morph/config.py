"""The training run's configuration: a frozen dataclass tree, built from the command line.

``TrainConfig`` holds what the user chose; values derived from it (the largest link count of the
run, the resolved morphologies) live in :class:`RunLayout`, never written back into the config.
``--set sac.FIELD=VALUE`` and ``--set backbone.FIELD=VALUE`` override any field of the SAC config
or of the backbone preset; values are parsed as YAML scalars (``yaml.safe_load``) and type-checked
against the dataclass field.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from morph.morphology import MAX_LINKS, Morphology, Sampler, is_sampler_spec, parse_env_list

FINETUNE_MODES: tuple[str, ...] = ("full", "frozen-trunk", "heads")


@dataclass(frozen=True)
class TrainConfig:
    """What a training run does (everything needed to rerun it).

    Attributes:
        backbone: registered backbone name (``morph.backbones.BACKBONES``).
        preset: the backbone's named preset (``default``, ``tiny``, ``paper`` for gru).
        envs: training morphologies: spec strings, or one sampler spec.
        eval_envs: morphologies evaluated periodically and at the end.
        total_steps: environment steps summed over all arms. The default, 60k, sizes the main
            job for a laptop's half hour (measured times: ``docs/benchmarks.md``, "The default
            job's wall time").
        seed: seed of everything (envs, networks, buffer sampling, exploration).
        num_envs: arms stepped together (K); 0 means two per training morphology.
        log_every: env steps between two rows of training metrics (losses, alpha, returns).
        eval_every: env steps between periodic evaluations (0: only at the end).
        eval_at_start: also evaluate before the first step, with ``eval_episodes`` episodes: the
            step-0 point of a learning curve; for a fine-tune run, its zero-shot success.
        eval_episodes: episodes per morphology in periodic evaluations.
        final_eval_episodes: episodes per morphology in the final evaluation.
        checkpoint_every: env steps between checkpoints (0: only the final one, so a killed run
            cannot be resumed; ``morph.train`` warns).
        save_buffer: store the replay buffer in the checkpoint for an exact resume.
        device: ``cpu`` or ``cuda``.
        init_from: checkpoint to initialise the networks from (fine-tuning), or ``None``.
        finetune: what trains when ``init_from`` is set: ``full``, ``frozen-trunk`` or ``heads``
            (:mod:`morph.sac.agent`).
        finetune_reset_alpha: start a fine-tune's entropy temperature at ``sac.init_alpha``
            instead of carrying the pretrained one over.
        sac_overrides: ``FIELD=VALUE`` overrides of the SAC config.
        backbone_overrides: ``FIELD=VALUE`` overrides of the backbone preset.
        tags: free-form labels for sweeps and analysis.
        n_max: largest link count the networks accept; 0 means the largest of envs and eval_envs.
        max_wall_time: seconds of training (wall clock, evaluations included) after which the run
            stops early and makes its final evaluation; 0 means no limit. For time-to-result
            protocols: such a run's length depends on the machine, so it is not reproducible step
            for step.
        tensorboard: also write every ``metrics.csv`` row to TensorBoard event files in
            ``RUN_DIR/tb``, tagged ``MORPHOLOGY/METRIC`` (:class:`morph.run_dir.TensorBoardWriter`),
            so that ``tensorboard --logdir runs`` shows training live.
        wandb: also log every ``metrics.csv`` row to Weights & Biases
            (:class:`morph.run_dir.WandbWriter`); needs the ``wandb`` package, which morph does
            not depend on.
    """

    backbone: str = "gru"
    preset: str = "default"
    envs: tuple[str, ...] = ("1-1", "env1")
    eval_envs: tuple[str, ...] = ("1-1", "env1", "env4")
    total_steps: int = 60_000
    seed: int = 0
    num_envs: int = 0
    log_every: int = 1_000
    eval_every: int = 10_000
    eval_at_start: bool = False
    eval_episodes: int = 50
    final_eval_episodes: int = 200
    checkpoint_every: int = 10_000
    save_buffer: bool = True
    device: str = "cpu"
    init_from: str | None = None
    finetune: str = "full"
    finetune_reset_alpha: bool = False
    sac_overrides: tuple[str, ...] = ()
    backbone_overrides: tuple[str, ...] = ()
    tags: tuple[tuple[str, str], ...] = ()
    n_max: int = 0
    max_wall_time: float = 0.0
    tensorboard: bool = True
    wandb: bool = False

    def __post_init__(self) -> None:
        if self.total_steps <= 0:
            raise ValueError(f"total_steps must be positive; got {self.total_steps}")
        if self.log_every <= 0:
            raise ValueError(f"log_every must be positive; got {self.log_every}")
        if self.eval_every < 0 or self.checkpoint_every < 0:
            raise ValueError(
                "eval_every and checkpoint_every must be >= 0 (0: only at the end); got "
                f"{self.eval_every} and {self.checkpoint_every}"
            )
        if self.num_envs < 0:
            raise ValueError(f"num_envs must be >= 0; got {self.num_envs}")
        if self.finetune not in FINETUNE_MODES:
            raise ValueError(f"finetune must be one of {FINETUNE_MODES}; got {self.finetune!r}")
        if self.device not in ("cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ValueError(f"device must be 'cpu' or 'cuda[:N]'; got {self.device!r}")
        for name in (
            "eval_at_start",
            "finetune_reset_alpha",
            "save_buffer",
            "tensorboard",
            "wandb",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool; got {getattr(self, name)!r}")
        if self.eval_episodes <= 0 or self.final_eval_episodes <= 0:
            raise ValueError("eval_episodes and final_eval_episodes must be positive")
        if (
            isinstance(self.max_wall_time, bool)
            or not isinstance(self.max_wall_time, int | float)
            or not self.max_wall_time >= 0
        ):
            raise ValueError(
                f"max_wall_time must be a number of seconds >= 0; got {self.max_wall_time!r}"
            )
        if not 0 <= self.n_max <= MAX_LINKS:
            raise ValueError(f"n_max must lie in [0, {MAX_LINKS}]; got {self.n_max}")

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists, tags a dict)."""
        out = dataclasses.asdict(self)
        out["tags"] = dict(self.tags)
        return out

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_json`; every value is checked against its field's type (a
        hand-edited ``config.json`` with ``"total_steps": "abc"`` is a ValueError naming the
        field, not a TypeError later). Unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(
                f"unknown TrainConfig keys {sorted(unknown)}; expected {sorted(names)}"
            )
        hints = typing.get_type_hints(cls)
        kwargs = {}
        for key, value in data.items():
            if key == "tags" and isinstance(value, Mapping):
                value = sorted([k, v] for k, v in value.items())
            kwargs[key] = _coerce(value, hints[key], key)
        return cls(**kwargs)


@dataclass(frozen=True)
class RunLayout:
    """Values derived from a :class:`TrainConfig`: the resolved morphologies and sizes.

    Attributes:
        train: the training arms, or a sampler.
        eval: the evaluation arms.
        n_max: the largest link count the networks are built for.
        num_envs: arms stepped together.
        num_groups: entropy-temperature groups (training morphologies, or link counts).
    """

    train: tuple[Morphology, ...] | Sampler
    eval: tuple[Morphology, ...]
    n_max: int
    num_envs: int
    num_groups: int = 1

    @classmethod
    def from_config(cls, config: TrainConfig) -> RunLayout:
        """Resolve the specs of ``config``."""
        train = parse_env_list(list(config.envs))
        evals = parse_env_list(list(config.eval_envs))
        if not isinstance(evals, list):
            raise ValueError("eval_envs must list morphologies, not a sampler")
        if isinstance(train, list):
            train_max = max(m.n_links for m in train)
            num_groups = len(train)
            default_k = 2 * len(train)
            train_value: tuple[Morphology, ...] | Sampler = tuple(train)
        else:
            train_max = train.max_links
            num_groups = train_max
            default_k = 8
            train_value = train
        n_max = config.n_max or max([train_max, *(m.n_links for m in evals)])
        if n_max < train_max:
            raise ValueError(f"n_max={n_max} is smaller than the training arms' {train_max} links")
        return cls(
            train=train_value,
            eval=tuple(evals),
            n_max=n_max,
            num_envs=config.num_envs or default_k,
            num_groups=num_groups,
        )

    def group_of(self, morphology: Morphology) -> int:
        """The entropy-temperature group of a training arm."""
        if isinstance(self.train, tuple):
            return self.train.index(morphology)
        return morphology.n_links - 1


def split_specs(text: str | Sequence[str]) -> tuple[str, ...]:
    """Split a comma-separated spec list, keeping a sampler spec whole."""
    items = text.split(",") if isinstance(text, str) else list(text)
    items = [s.strip() for s in items if s.strip()]
    if any(is_sampler_spec(s) for s in items) and len(items) != 1:
        raise ValueError(f"a sampler spec must stand alone; got {items}")
    return tuple(items)


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Check ``value`` (parsed YAML) against a dataclass field annotation; ints widen to float."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        errors = []
        for arm in typing.get_args(annotation):
            try:
                return _coerce(value, arm, where)
            except ValueError as err:
                errors.append(str(err))
        raise ValueError(f"{where}: {value!r} fits none of {annotation} ({'; '.join(errors)})")
    if origin is typing.Literal:
        if value in typing.get_args(annotation):
            return value
        raise ValueError(f"{where}: expected one of {typing.get_args(annotation)}; got {value!r}")
    if annotation is type(None):
        if value is None:
            return None
        raise ValueError(f"{where}: expected null; got {value!r}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{where}: expected a list like [1, 2]; got {value!r}")
        args = typing.get_args(annotation)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], where) for v in value)
        if len(args) != len(value):
            raise ValueError(f"{where}: expected {len(args)} values; got {value!r}")
        return tuple(_coerce(v, a, where) for v, a in zip(value, args, strict=True))
    if annotation is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if annotation is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if annotation is bool and isinstance(value, bool):
        return value
    if annotation is str and isinstance(value, str):
        return value
    if annotation is typing.Any:
        return value
    raise ValueError(
        f"{where}: expected {getattr(annotation, '__name__', annotation)}; got {value!r}"
    )


def apply_overrides(base: Any, overrides: Sequence[str], what: str) -> Any:
    """Return ``base`` (a frozen dataclass) with ``FIELD=VALUE`` overrides applied, type-checked."""
    if not overrides:
        return base
    hints = typing.get_type_hints(type(base))
    names = [f.name for f in dataclasses.fields(base)]
    changes: dict[str, Any] = {}
    for item in overrides:
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"override {item!r} must look like FIELD=VALUE")
        if key not in names:
            raise ValueError(f"unknown {what} field {key!r}; valid fields: {', '.join(names)}")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as err:
            raise ValueError(f"override {item!r}: value is not valid YAML: {err}") from None
        changes[key] = _coerce(value, hints[key], f"{what}.{key}")
    return dataclasses.replace(base, **changes)
