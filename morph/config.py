"""The training run's configuration: a frozen dataclass tree, built from the command line.

``TrainConfig`` holds what the user chose, plus the few choices ``morph.train`` made for them
(:attr:`TrainConfig.derived`, e.g. ``--compile`` auto), kept apart; values derived from it (the largest link count of the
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
from morph.recipes import DEFAULT_RECIPE, LEGACY_RECIPE, RECIPES, get_recipe

FINETUNE_MODES: tuple[str, ...] = ("full", "frozen-trunk", "heads")


def split_specs(text: str | Sequence[str]) -> tuple[str, ...]:
    """Split a comma-separated spec list, keeping a sampler spec whole."""
    items = text.split(",") if isinstance(text, str) else list(text)
    items = [s.strip() for s in items if s.strip()]
    if any(is_sampler_spec(s) for s in items) and len(items) != 1:
        raise ValueError(f"a sampler spec must stand alone; got {items}")
    return tuple(items)


def option(default: Any, help: str, **cli: Any) -> Any:
    """A config field with its command-line help: the one place a training option is defined.

    :func:`morph.cli.add_config_flags` makes ``--FIELD-NAME`` from it (and the sweep's accepted
    keys come from that parser). ``cli`` holds optional ``flag`` (the option string, e.g. a
    negative switch ``--no-save-buffer`` for a field that defaults to True), ``choices``,
    ``parse`` (a callable from the command-line string), ``unset`` (the flag defaults to ``None``,
    resolved later: ``help`` says to what) and ``cli=False`` (set by other flags).
    """
    return dataclasses.field(default=default, metadata={"help": help, **cli})


@dataclass(frozen=True)
class TrainConfig:
    """What a training run does (everything needed to rerun it); each field's ``help`` says what
    it means, and is also its ``python -m morph.train --help`` text."""

    backbone: str = option("gru", "registered backbone (morph.backbones.BACKBONES)")
    preset: str = option(
        "default",
        "the backbone's size preset: default or tiny; for gru also paper (the paper's networks) "
        "and paper-ln (the same with LayerNorm critics)",
    )
    recipe: str = option(
        DEFAULT_RECIPE,
        "training recipe (morph/recipes.py), under --set and --num-envs: "
        + "; ".join(f"{name}: {r.summary}" for name, r in RECIPES.items()),
        choices=tuple(RECIPES),
    )
    envs: tuple[str, ...] = option(
        ("1-1", "env1"), "training morphologies: specs or one sampler", parse=split_specs
    )
    eval_envs: tuple[str, ...] = option(
        ("1-1", "env1", "env4"), "evaluation morphologies", parse=split_specs
    )
    total_steps: int = option(
        100_000,
        "env steps over all arms (default: 100000; with --resume, the run's own); with --resume, "
        "a larger value than the run's extends it, even once it has finished",
        unset=True,
    )
    seed: int = option(0, "seed of everything: envs, networks, buffer sampling, exploration")
    num_envs: int = option(
        0,
        "arms stepped together (0: the recipe's arms per training morphology; "
        + ", ".join(f"{name} {r.arms_per_morphology}" for name, r in RECIPES.items())
        + ")",
    )
    log_every: int = option(1_000, "env steps between rows of training metrics")
    eval_every: int = option(
        10_000, "env steps between periodic evaluations (0: only the final one)"
    )
    eval_at_start: bool = option(
        False,
        "also evaluate at step 0 (default: on with --init-from, where it is the zero-shot point "
        "of the fine-tune curve; off otherwise)",
        unset=True,
    )
    eval_episodes: int = option(
        50, "episodes per arm in each periodic evaluation (env seeds 0 ... E-1)"
    )
    final_eval_episodes: int = option(200, "episodes per arm in the final evaluation (eval.csv)")
    checkpoint_every: int = option(
        10_000,
        "env steps between checkpoints (0: only the final one, so a killed run cannot resume)",
    )
    save_buffer: bool = option(
        True,
        "leave the replay buffer out of checkpoints",
        flag="--no-save-buffer",
    )
    device: str = option("cpu", "cpu or cuda")
    init_from: str | None = option(
        None,
        "checkpoint, agent file, run directory or zoo:NAME (python -m morph.zoo) to fine-tune "
        "from (default: none, train from scratch)",
    )
    finetune: str = option(
        "full",
        "what a fine-tune trains: everything, all but the actor's trunk (frozen-trunk), or only "
        "the output layers (heads); a module's trunk is all but its output layer",
        choices=FINETUNE_MODES,
    )
    finetune_reset_alpha: bool = option(
        False,
        "start a fine-tune's entropy temperature at sac.init_alpha instead of the pretrained "
        "agent's",
        flag="--finetune-reset-alpha",
    )
    sac_overrides: tuple[str, ...] = option((), "FIELD=VALUE overrides of SACConfig", cli=False)
    backbone_overrides: tuple[str, ...] = option(
        (), "FIELD=VALUE overrides of the backbone preset", cli=False
    )
    tags: tuple[tuple[str, str], ...] = option((), "labels for sweeps and analysis", cli=False)
    derived: tuple[tuple[str, str], ...] = option(
        (),
        "SCOPE.FIELD=VALUE choices morph.train made for the user, not given by them (sac.compile "
        "by --compile auto); applied after the overrides and kept by a resumed or extended run",
        cli=False,
    )
    n_max: int = option(0, "largest link count the networks accept (0: from the envs)")
    max_wall_time: float = option(
        0.0,
        "stop training after this many seconds of wall clock (evaluations included) and make the "
        "final evaluation; 0: no limit. Such a run's length depends on the machine",
    )
    stop_at_success: float = option(
        0.0,
        "stop training once every training arm among --eval-envs has read at least this success "
        "rate (0-1) in --stop-patience periodic evaluations in a row, then make the final "
        "evaluation; done.json says stopped_by plateau (morph/train/plateau.py). 0: off",
    )
    stop_patience: int = option(
        3, "periodic evaluations in a row that --stop-at-success needs (default: 3)"
    )
    tensorboard: bool = option(
        True,
        "also write every metrics.csv row to TensorBoard event files in RUN_DIR/tb "
        "(tensorboard --logdir runs)",
    )
    wandb: bool = option(
        False,
        "also log every metrics.csv row to Weights & Biases (needs the wandb package; project "
        "$WANDB_PROJECT, else morph)",
    )

    def __post_init__(self) -> None:
        recipe = get_recipe(self.recipe)
        if recipe.backbones is not None and self.backbone not in recipe.backbones:
            raise ValueError(
                f"recipe {self.recipe!r} is defined for backbone {', '.join(recipe.backbones)} "
                f"only; got backbone {self.backbone!r} (use recipe sac or morph)"
            )
        if recipe.preset is not None and self.preset == "default":
            object.__setattr__(self, "preset", recipe.preset)  # the recipe's networks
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
        if (
            isinstance(self.stop_at_success, bool)
            or not isinstance(self.stop_at_success, int | float)
            or not 0 <= self.stop_at_success <= 1
        ):
            raise ValueError(
                f"stop_at_success must be a success rate in [0, 1] (0: off); got "
                f"{self.stop_at_success!r}"
            )
        if (
            isinstance(self.stop_patience, bool)
            or not isinstance(self.stop_patience, int)
            or self.stop_patience < 1
        ):
            raise ValueError(f"stop_patience must be an int >= 1; got {self.stop_patience!r}")
        if self.stop_at_success > 0 and self.eval_every == 0:
            raise ValueError(
                "stop_at_success reads the periodic evaluations, but eval_every is 0 (only the "
                "final one): set --eval-every"
            )
        if not 0 <= self.n_max <= MAX_LINKS:
            raise ValueError(f"n_max must lie in [0, {MAX_LINKS}]; got {self.n_max}")
        for key, _ in self.derived:
            if key.partition(".")[0] not in ("sac", "backbone") or "." not in key:
                raise ValueError(f"derived key {key!r} must be sac.FIELD or backbone.FIELD")

    def overrides(self, scope: str) -> tuple[str, ...]:
        """The ``FIELD=VALUE`` overrides of ``scope`` (``"sac"`` or ``"backbone"``), the last of a
        field winning: the recipe's (:mod:`morph.recipes`), the user's, then the :attr:`derived`
        ones (so a user's value beats the recipe's and a derived value is what the run uses)."""
        given = self.sac_overrides if scope == "sac" else self.backbone_overrides
        chosen = [
            f"{k.partition('.')[2]}={v}" for k, v in self.derived if k.startswith(scope + ".")
        ]
        recipe = get_recipe(self.recipe).overrides() if scope == "sac" else ()
        return (*recipe, *given, *chosen)

    def backbone_config(self) -> Any:
        """The network hyper-parameters this run builds: its backbone's :attr:`preset` with the
        backbone :meth:`overrides` applied.

        Raises:
            ValueError: for an unknown backbone or preset, or an override the preset refuses.
        """
        from morph.backbones import resolve_preset  # (imports torch)

        return resolve_preset(self.backbone, self.preset, self.overrides("backbone"))

    def sac_config(self) -> Any:
        """The :class:`morph.sac.SACConfig` this run's SAC :meth:`overrides` give (before a
        fine-tune's own warm-up, :func:`morph.train.loop.finetune_sac_config`).

        Raises:
            ValueError: for an unknown SAC field or a value it refuses.
        """
        from morph.sac import SACConfig  # (imports torch)

        return apply_overrides(SACConfig(), self.overrides("sac"), "sac")

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (tuples become lists, tags and derived values dicts)."""
        out = dataclasses.asdict(self)
        out["tags"] = dict(self.tags)
        out["derived"] = dict(self.derived)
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
        # A config.json from before recipes ran plain SAC: its recipe is the legacy one.
        kwargs: dict[str, Any] = {"recipe": LEGACY_RECIPE}
        for key, value in data.items():
            if key in ("tags", "derived") and isinstance(value, Mapping):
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
        arms = get_recipe(config.recipe).arms_per_morphology
        if not isinstance(evals, list):
            raise ValueError("eval_envs must list morphologies, not a sampler")
        if isinstance(train, list):
            train_max = max(m.n_links for m in train)
            num_groups = len(train)
            default_k = arms * len(train)
            train_value: tuple[Morphology, ...] | Sampler = tuple(train)
        else:
            train_max = train.max_links
            num_groups = train_max
            default_k = 4 * arms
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
