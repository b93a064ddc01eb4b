"""The sweep schema: what a sweep YAML may say, and the frozen types it is read and expanded into.

This module holds definitions only: the constants and types that :mod:`morph.sweep.load` (reading
and checking a YAML) and :mod:`morph.sweep.expand` (turning it into runs) share, and that the
runner consumes. Keeping them apart lets either side, and the runner, use one definition without
importing the other. It has two layers of types:

- the parsed YAML, as :mod:`morph.sweep.load` returns it: :class:`Experiment` (or a
  :class:`Composite` of included YAMLs), its :class:`Stage` and :class:`Variant` entries, and the
  :class:`Override` layers (``args``/``grid``/``tags``/``resources``, ``sizes[size]``);
- the result of expansion: one :class:`RunSpec` per run (its identity, command line and
  dependency), gathered in a :class:`Sweep`.

An *experiment* YAML (read with ``yaml.safe_load``)::

    experiment: a_transfer_2+4_to_3        # required: names ROOT/<experiment>/
    description: free text
    program: morph.train                   # run as [sys.executable, "-m", program, *args]
    env: {OMP_NUM_THREADS: "1"}            # extra environment of every run (not hashed)
    resources: {cpus: 1, gpus: 0}          # per run: the Ray request, the local thread count
    args:                                  # training arguments (flag names with '_'); null unsets
      preset: paper
      set: {sac.gamma: 0.98}               # repeated --set KEY=VALUE
    grid:                                  # axes, crossed: a flag, set.KEY, or init_from
      backbone: [gru]
      seed: [0, 1, 2]
    tags: {paper: rec-sac}                 # --tag KEY=VALUE of every run
    stages:                                # run in order; a later stage may start from an earlier
      - name: pretrain
        args: {envs: ["1-1", env1], total_steps: 1000000}
        variants:                          # alternatives, zipped (not crossed) with the grid
          - name: train-2+4                # also the default of tags.condition
            args: {eval_envs: ["1-1", env1, env4]}
      - name: finetune
        tags: {target: env4}
        variants:
          - name: scratch
          - name: pretrained-2+4
            init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-2+4}}
    sizes:                                 # --size NAME overrides, applied last
      smoke: {args: {preset: tiny, total_steps: 300}, grid: {seed: [0]},
              stages: {finetune: {args: {total_steps: 200}}}}
      full: {}
    extends: base.yaml                     # or a list: parents merged first (see below)

Training arguments (in ``args``, and as grid axes) are the flags of ``morph.train``, read from its
parser (:func:`train_flags`), so a new training flag is a sweep key at once: every flag but
``--help``, ``--set`` (the ``set`` mapping) and :data:`MANAGED_FLAGS`, named with ``_`` for ``-``
(``log_every: 500``). A switch (``no_progress``) takes ``true`` or ``false``, and so does a
``--x/--no-x`` flag (``compile: false`` passes ``--no-compile``); a value is checked against the
flag's type and choices when the YAML is read.

A *composite* YAML has ``include: [a.yaml, b.yaml]`` instead of ``stages``: each included
experiment is expanded under its own name, with the composite's ``args``/``grid``/``tags``/
``resources`` (and its ``sizes[size]``) applied on top, e.g. ``grid: {backbone: [gru, mlp]}``.

Resolution of one run, lowest to highest precedence: ``args`` of the experiment, of the stage, of
the variant, of ``sizes[size]``, of ``sizes[size].stages[stage]``, then the layers of including
composites; then the grid values (a grid axis replaces a fixed argument of the same name; a
variant may not set a grid axis). Later grids replace earlier axes of the same name.

``extends`` merges mappings recursively (the child wins), replaces lists, except ``stages``, which
are merged by ``name`` (a child stage of a known name is merged into the parent's; new names are
appended). Paths in ``extends`` and ``include`` are relative to the YAML file.

Automatic tags: ``experiment``, ``stage``, ``size``, ``backbone``, ``seed`` (these may not be set
by hand), ``condition`` (default: the variant name, else ``scratch``/``pretrained``), and one tag
per other grid axis (``set.sac.gamma`` is tagged ``sac.gamma``).

``init_from`` is ``null`` (from scratch), a checkpoint path (relative to the directory the sweep
starts in), or ``{stage: S, match: [keys], where: {key: value}}``: the one run of the earlier
stage ``S`` whose values of the ``match`` keys equal this run's and whose values of the ``where``
keys are as given (a key names a tag, else a training argument). Its ``checkpoint.pt`` is passed as
``--init-from``.

A run is identified by a hash of its resolved arguments (program, flags, ``--set`` and ``--tag``
values as the strings passed, and ``init_from`` as the dependency's run id or the given path): the
order of keys does not matter, the root directory and ``env`` do not enter it. Its directory is
``ROOT/<experiment>/<stage>/<short-name>-<hash8>``, which is also its run id.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

DEFAULT_PROGRAM: str = "morph.train"
"""The training program a sweep runs unless the YAML names another (``python -m PROGRAM``)."""

DEFAULT_SIZE: str = "full"
"""The size used without ``--size``: the paper's protocol."""

HASH_LENGTH: int = 8
"""Hex digits of the run hash in directory names (32 bits: collisions need ~65k runs)."""


@dataclass(frozen=True)
class TrainFlag:
    """One flag of ``morph.train`` as a YAML key, read from its parser (:func:`train_flags`).

    Attributes:
        name: the YAML key: the long option without ``--``, ``-`` as ``_`` (``total_steps``).
        option: the option, ``--total-steps``.
        kind: ``value`` (takes one argument), ``switch`` (``store_true``: ``true`` passes it,
            ``false`` leaves it out) or ``boolean`` (``--x`` / ``--no-x``: ``true`` passes the
            first, ``false`` the second).
        parse: the parser's ``type`` of a value flag (``int``, ``float`` ...), or None for text;
            used to refuse a bad value when the YAML is read, not when its run starts.
        choices: the values the flag accepts, or None for any.
    """

    name: str
    option: str
    kind: str
    parse: Any = None
    choices: tuple[Any, ...] | None = None

    def command(self, value: str) -> list[str]:
        """The command-line arguments for the YAML value ``value`` (a :func:`cli_string`)."""
        if self.kind == "switch":
            return [self.option] if value == "true" else []
        if self.kind == "boolean":
            return [self.option if value == "true" else f"--no-{self.option[2:]}"]
        return [self.option, value]


@functools.cache
def train_flags() -> Mapping[str, TrainFlag]:
    """The flags a YAML may set, by name, in the order of ``morph.train``'s parser.

    Read from :func:`morph.train.build_parser` itself (generated from ``TrainConfig``'s fields), so
    that every training flag is accepted and no second list can fall behind: all but
    ``--help``, ``--set`` (the YAML's ``set:``) and :data:`MANAGED_FLAGS`.
    """
    from morph.train import build_parser

    flags: dict[str, TrainFlag] = {}
    for action in build_parser()._actions:
        longs = [o for o in action.option_strings if o.startswith("--")]
        if not longs or isinstance(action, argparse._HelpAction):
            continue
        name = longs[0][2:].replace("-", "_")
        if name in MANAGED_FLAGS or name == "set":
            continue
        if isinstance(action, argparse.BooleanOptionalAction):
            kind = "boolean"
        elif action.nargs == 0:
            kind = "switch"
        else:
            kind = "value"
        choices = tuple(action.choices) if action.choices is not None else None
        flags[name] = TrainFlag(name, longs[0], kind, action.type, choices)
    return MappingProxyType(flags)


UNHASHED_FLAGS: tuple[str, ...] = ("no_progress",)
"""Flags that change only what a run prints, so they are not part of its identity."""

MANAGED_FLAGS: Mapping[str, str] = MappingProxyType(
    {
        "run_dir": "the sweep chooses the run directory",
        "init_from": "use 'init_from:' at the stage or variant level",
        "tag": "use 'tags:'",
        "resume": "the sweep adds --resume itself when a checkpoint exists",
    }
)
"""Flags the sweep sets itself, with the reason given when a YAML tries to set them."""

REQUIRED_ARGS: tuple[str, ...] = ("backbone", "envs", "seed")
"""Arguments every run must end up with."""

AUTO_TAGS: tuple[str, ...] = ("experiment", "stage", "size", "backbone", "seed")
"""Tags set by the sweep that a YAML may not set."""


def cli_string(value: Any) -> str:
    """The CLI string of a scalar or a list of scalars (lists are joined by commas).

    Every YAML value reaches a run as this string: a :class:`RunSpec` holds it, the command line
    passes it and the run hash is computed from it.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(cli_string(v) for v in value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


class SpecError(ValueError):
    """A sweep YAML that does not follow the schema; the message says what was expected."""


# ----------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class Resources:
    """What one run asks for.

    Attributes:
        cpus: CPUs per run: the Ray ``num_cpus`` and the default ``OMP_NUM_THREADS`` of the run.
        gpus: GPUs per run: the Ray ``num_gpus`` (the local executor does not schedule GPUs).
    """

    cpus: float = 1.0
    gpus: float = 0.0


@dataclass(frozen=True)
class InitFrom:
    """Start a run from the checkpoint of one run of an earlier stage.

    Attributes:
        stage: name of the earlier stage.
        match: keys (tags, else training arguments) whose values must equal the dependent's.
        where: keys whose values the dependency must have, as strings.
    """

    stage: str
    match: tuple[str, ...] = ()
    where: Mapping[str, str] = field(default_factory=dict)

    def describe(self) -> str:
        """A short human-readable form, e.g. ``pretrain[condition=train-4; match backbone,seed]``."""
        parts = [f"{k}={v}" for k, v in sorted(self.where.items())]
        if self.match:
            parts.append("match " + ",".join(self.match))
        return f"{self.stage}[{'; '.join(parts)}]"


InitSpec = InitFrom | str | None


@dataclass(frozen=True)
class RunSpec:
    """One fully resolved run of a sweep.

    Attributes:
        experiment: the experiment it belongs to (its directory under the root).
        stage: its stage name.
        name: the short readable name (backbone, condition, other grid values, seed).
        program: the module run as ``python -m program``.
        args: training flags (YAML names) to their CLI strings, without the managed flags.
        sets: ``--set`` keys to their CLI strings.
        tags: ``--tag`` keys to their CLI strings (automatic tags included).
        init_from: the run id of the dependency (``init_kind == "run"``), a checkpoint path
            (``"path"``) or ``None``.
        init_kind: ``"run"``, ``"path"`` or ``None``.
        resources: what the run asks for.
        env: extra environment variables of the run (not part of its identity).
    """

    experiment: str
    stage: str
    name: str
    program: str
    args: Mapping[str, str]
    sets: Mapping[str, str]
    tags: Mapping[str, str]
    init_from: str | None = None
    init_kind: str | None = None
    resources: Resources = field(default_factory=Resources)
    env: Mapping[str, str] = field(default_factory=dict)

    def hash_input(self) -> dict[str, Any]:
        """What the run hash is computed from (JSON with sorted keys)."""
        init: dict[str, str] | None = None
        if self.init_kind == "run" and self.init_from is not None:
            init = {"run": self.init_from}
        elif self.init_kind == "path" and self.init_from is not None:
            init = {"checkpoint": self.init_from}
        return {
            "program": self.program,
            "args": {k: v for k, v in sorted(self.args.items()) if k not in UNHASHED_FLAGS},
            "set": dict(sorted(self.sets.items())),
            "tags": dict(sorted(self.tags.items())),
            "init_from": init,
        }

    @property
    def hash(self) -> str:
        """The full SHA-256 hex digest of :meth:`hash_input`."""
        text = json.dumps(self.hash_input(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def run_id(self) -> str:
        """``<experiment>/<stage>/<name>-<hash8>``: the run directory relative to the root."""
        return f"{self.experiment}/{self.stage}/{self.name}-{self.hash[:HASH_LENGTH]}"

    def run_dir(self, root: Path) -> Path:
        """The run directory under ``root``."""
        return Path(root) / self.run_id

    def checkpoint_arg(self, root: Path) -> str | None:
        """The ``--init-from`` value: the dependency's checkpoint, else its agent file where only
        that is there (a run restored from collected results, :mod:`morph.sweep.restore`), or
        the given path."""
        from morph.run_dir import AGENT_FILE, CHECKPOINT_FILE

        if self.init_kind == "run" and self.init_from is not None:
            source = Path(root) / self.init_from
            if not (source / CHECKPOINT_FILE).exists() and (source / AGENT_FILE).exists():
                return str(source / AGENT_FILE)
            return str(source / CHECKPOINT_FILE)
        return self.init_from

    def command_args(self, root: Path, *, resume: bool = False) -> list[str]:
        """The program's command-line arguments (after ``python -m program``)."""
        out: list[str] = []
        for name, flag in train_flags().items():
            if name in self.args:
                out += flag.command(self.args[name])
        out += ["--run-dir", str(self.run_dir(root))]
        ckpt = self.checkpoint_arg(root)
        if ckpt is not None:
            out += ["--init-from", ckpt]
        for key, value in sorted(self.sets.items()):
            out += ["--set", f"{key}={value}"]
        for key, value in sorted(self.tags.items()):
            out += ["--tag", f"{key}={value}"]
        if resume:
            out.append("--resume")
        return out

    def lookup(self, key: str) -> str | None:
        """The value of ``key`` as a tag, else as a training argument, else ``None``."""
        if key in self.tags:
            return self.tags[key]
        return self.args.get(key)


@dataclass(frozen=True)
class Sweep:
    """The runs of one YAML at one size.

    Attributes:
        name: the top-level experiment name (``ROOT/<name>/index.csv``).
        size: the size it was expanded at.
        runs: every run, dependencies before dependents.
        experiments: the experiments the runs belong to (more than one for a composite).
        source: the YAML file.
    """

    name: str
    size: str
    runs: tuple[RunSpec, ...]
    experiments: tuple[str, ...]
    source: Path

    def by_id(self) -> dict[str, RunSpec]:
        """Runs keyed by run id."""
        return {r.run_id: r for r in self.runs}


# ----------------------------------------------------------------------------- the parsed YAML


@dataclass(frozen=True)
class Override:
    """One layer of values put over an experiment's: its top level, a ``sizes`` entry, a composite.

    Attributes:
        args: training arguments (YAML names; ``set`` maps config fields); ``None`` unsets.
        grid: axes to their lists of values; an axis replaces a lower layer's of the same name.
        tags: tags to their CLI strings.
        resources: ``cpus``/``gpus`` to numbers.
        stages: stage name to the layer applied to that stage only (``args`` and ``grid``).
    """

    args: Mapping[str, Any]
    grid: Mapping[str, list[Any]]
    tags: Mapping[str, str]
    resources: Mapping[str, float]
    stages: Mapping[str, Override]


NO_OVERRIDE = Override({}, {}, {}, {}, {})
"""The layer that changes nothing: what an absent ``sizes`` entry or stage override reads as."""


@dataclass(frozen=True)
class Variant:
    """One of a stage's ``variants``, zipped (not crossed) with the grid.

    Attributes:
        name: the variant name (the default ``condition`` tag), or ``None``.
        args: training arguments over the stage's.
        tags: tags over the stage's.
        has_init: whether the variant names ``init_from`` (even as ``null``), replacing the stage's.
        init: its ``init_from``.
    """

    name: str | None
    args: Mapping[str, Any]
    tags: Mapping[str, str]
    has_init: bool
    init: InitSpec


@dataclass(frozen=True)
class Stage:
    """One entry of an experiment's ``stages``, run after the stages before it.

    Attributes:
        name: the stage name (its directory under the experiment's).
        args: training arguments over the experiment's.
        grid: axes over the experiment's.
        tags: tags over the experiment's.
        variants: its variants; empty for one run per grid point.
        init: its ``init_from``, unless a variant or the grid gives one.
        resources: ``cpus``/``gpus`` over the experiment's.
    """

    name: str
    args: Mapping[str, Any]
    grid: Mapping[str, list[Any]]
    tags: Mapping[str, str]
    variants: tuple[Variant, ...]
    init: InitSpec
    resources: Mapping[str, float]


@dataclass(frozen=True)
class Experiment:
    """An experiment YAML, after ``extends`` is merged and every value is checked.

    Attributes:
        name: the experiment name (its directory under the root).
        program: the module every run executes.
        env: extra environment variables of every run, as strings.
        base: the top-level ``args``/``grid``/``tags``/``resources``.
        stages: its stages, in order.
        sizes: size name to its layer, or ``None`` when the YAML defines no ``sizes``.
        source: the YAML file.
    """

    name: str
    program: str
    env: Mapping[str, str]
    base: Override
    stages: tuple[Stage, ...]
    sizes: Mapping[str, Override] | None
    source: Path


@dataclass(frozen=True)
class Composite:
    """A composite YAML: experiments (or composites) included with layers of its own on top.

    Attributes:
        name: the sweep name (the root's ``<name>/index.csv``).
        includes: the included YAML paths, resolved against the composite's folder; they are read
            while expanding (see :mod:`morph.sweep.expand`).
        base: the top-level ``args``/``grid``/``tags``/``resources``, over the included ones.
        sizes: size name to its layer, or ``None``.
        source: the YAML file.
    """

    name: str
    includes: tuple[Path, ...]
    base: Override
    sizes: Mapping[str, Override] | None
    source: Path
