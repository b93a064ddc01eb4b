"""Sweep definitions: the YAML schema, ``extends``/``include``, and grid expansion into runs.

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
import copy
import functools
import hashlib
import itertools
import json
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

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
        """The command-line arguments for the YAML value ``value`` (as :func:`_cli` wrote it)."""
        if self.kind == "switch":
            return [self.option] if value == "true" else []
        if self.kind == "boolean":
            return [self.option if value == "true" else f"--no-{self.option[2:]}"]
        return [self.option, value]


@functools.cache
def train_flags() -> Mapping[str, TrainFlag]:
    """The flags a YAML may set, by name, in the order of ``morph.train``'s parser.

    Read from :func:`morph.train.build_parser` itself (imported here, on first use, as it pulls in
    torch), so that every training flag is accepted and no second list can fall behind: all but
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

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
_UNSAFE_RE = re.compile(r"[^A-Za-z0-9_.+=-]+")
_MAX_SHORT_NAME = 60

_TOP_KEYS = {
    "experiment": "the experiment name (letters, digits, '_.+=-')",
    "description": "free text",
    "program": f"module run as 'python -m PROGRAM' (default {DEFAULT_PROGRAM})",
    "env": "mapping of extra environment variables",
    "resources": "{cpus: N, gpus: N} per run",
    "args": "training arguments",
    "grid": "mapping axis -> list of values",
    "tags": "mapping of tags",
    "stages": "list of stages",
    "sizes": "mapping size name -> overrides",
    "extends": "a YAML path or a list of them",
    "include": "a list of experiment YAML paths (a composite)",
}
_COMPOSITE_KEYS = {
    k: _TOP_KEYS[k]
    for k in (
        "experiment",
        "description",
        "include",
        "args",
        "grid",
        "tags",
        "resources",
        "sizes",
        "extends",
    )
}
_STAGE_KEYS = {
    "name": "the stage name",
    "description": "free text",
    "args": "training arguments",
    "grid": "mapping axis -> list of values",
    "tags": "mapping of tags",
    "variants": "list of alternatives {name, args, tags, init_from}",
    "init_from": "null, a checkpoint path or {stage, match, where}",
    "resources": "{cpus: N, gpus: N} per run",
}
_VARIANT_KEYS = {
    "name": "the variant name (default condition tag)",
    "args": "training arguments",
    "tags": "mapping of tags",
    "init_from": "null, a checkpoint path or {stage, match, where}",
}
_OVERRIDE_KEYS = {
    "args": "training arguments",
    "grid": "mapping axis -> list of values",
    "tags": "mapping of tags",
    "resources": "{cpus: N, gpus: N} per run",
    "stages": "mapping stage name -> {args, grid}",
}
_STAGE_OVERRIDE_KEYS = {"args": "training arguments", "grid": "mapping axis -> list of values"}
_INIT_KEYS = {
    "stage": "name of an earlier stage",
    "match": "list of keys that must equal this run's",
    "where": "mapping key -> value the dependency must have",
}
_RESOURCE_KEYS = {"cpus": "CPUs per run (> 0)", "gpus": "GPUs per run (>= 0)"}

Scalar = str | int | float | bool


class SpecError(ValueError):
    """A sweep YAML that does not follow the schema; the message says what was expected."""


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
        """The ``--init-from`` value: the dependency's checkpoint or the given path."""
        from morph.run_dir import CHECKPOINT_FILE

        if self.init_kind == "run" and self.init_from is not None:
            return str(Path(root) / self.init_from / CHECKPOINT_FILE)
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


# ----------------------------------------------------------------------------- parsed schema


@dataclass(frozen=True)
class _Override:
    args: Mapping[str, Any]
    grid: Mapping[str, list[Any]]
    tags: Mapping[str, str]
    resources: Mapping[str, float]
    stages: Mapping[str, _Override]


_EMPTY = _Override({}, {}, {}, {}, {})


@dataclass(frozen=True)
class _Variant:
    name: str | None
    args: Mapping[str, Any]
    tags: Mapping[str, str]
    has_init: bool
    init: InitSpec


@dataclass(frozen=True)
class _Stage:
    name: str
    args: Mapping[str, Any]
    grid: Mapping[str, list[Any]]
    tags: Mapping[str, str]
    variants: tuple[_Variant, ...]
    init: InitSpec
    resources: Mapping[str, float]


@dataclass(frozen=True)
class _Experiment:
    name: str
    program: str
    env: Mapping[str, str]
    base: _Override
    stages: tuple[_Stage, ...]
    sizes: Mapping[str, _Override] | None
    source: Path


@dataclass(frozen=True)
class _Composite:
    name: str
    includes: tuple[Path, ...]
    base: _Override
    sizes: Mapping[str, _Override] | None
    source: Path


# ----------------------------------------------------------------------------- loading


def load_sweep(path: str | Path, size: str = DEFAULT_SIZE) -> Sweep:
    """Load a sweep YAML and expand it at ``size`` into runs.

    Args:
        path: the experiment or composite YAML.
        size: a key of its ``sizes`` (an experiment without ``sizes`` accepts only ``full``).

    Raises:
        SpecError: (a ``ValueError``) for any violation of the schema, saying what was expected.
        FileNotFoundError: when the YAML or a file it includes does not exist.
    """
    path = Path(path)
    doc = _load_document(path, ())
    if "include" in doc:
        comp = _parse_composite(doc, path)
        runs = _expand_composite(comp, size, ())
    else:
        exp = _parse_experiment(doc, path)
        runs = _expand_experiment(exp, size, ())
    unique: dict[str, RunSpec] = {}
    for run in runs:
        unique.setdefault(run.run_id, run)
    experiments = tuple(dict.fromkeys(r.experiment for r in unique.values()))
    name = _require_name(doc.get("experiment"), f"{path}: 'experiment'")
    return Sweep(name, size, tuple(unique.values()), experiments, path)


def _load_document(path: Path, chain: tuple[Path, ...]) -> dict[str, Any]:
    path = Path(path)
    resolved = path.resolve()
    if resolved in chain:
        cycle = " -> ".join(str(p) for p in (*chain, resolved))
        raise SpecError(f"'extends' cycle: {cycle}")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"sweep YAML {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SpecError(f"sweep YAML {path} cannot be read as text: {err}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise SpecError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise SpecError(f"{path}: the top level must be a mapping; got {type(doc).__name__}")
    parents = doc.pop("extends", None)
    if parents is None:
        return doc
    if isinstance(parents, str):
        parents = [parents]
    if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
        raise SpecError(f"{path}: 'extends' must be a path or a list of paths; got {parents!r}")
    merged: dict[str, Any] = {}
    for parent in parents:
        parent_doc = _load_document(path.parent / parent, (*chain, resolved))
        merged = _deep_merge(merged, parent_doc)
    return _deep_merge(merged, doc)


def _deep_merge(base: Any, over: Any, key: str | None = None) -> Any:
    """Mappings merge recursively, ``stages`` lists merge by name, other values are replaced."""
    if isinstance(base, dict) and isinstance(over, dict):
        out = dict(base)
        for k, v in over.items():
            out[k] = _deep_merge(base[k], v, k) if k in base else copy.deepcopy(v)
        return out
    if key == "stages" and isinstance(base, list) and isinstance(over, list):
        out_list = [copy.deepcopy(s) for s in base]
        names = [s.get("name") if isinstance(s, dict) else None for s in out_list]
        for stage in over:
            name = stage.get("name") if isinstance(stage, dict) else None
            if name is not None and name in names:
                i = names.index(name)
                out_list[i] = _deep_merge(out_list[i], stage)
            else:
                out_list.append(copy.deepcopy(stage))
                names.append(name)
        return out_list
    return copy.deepcopy(over)


# ----------------------------------------------------------------------------- parsing


def _check_keys(where: str, data: Any, allowed: Mapping[str, str], required: Sequence[str] = ()):
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping; got {type(data).__name__} {data!r}")
    unknown = sorted(str(k) for k in set(data) - set(allowed))
    if unknown:
        expected = "; ".join(f"{k}: {d}" for k, d in allowed.items())
        raise SpecError(f"{where}: unknown key(s) {unknown}; expected keys are {expected}")
    for key in required:
        if key not in data:
            raise SpecError(f"{where}: missing required key '{key}' ({allowed[key]})")


def _require_name(value: Any, where: str) -> str:
    if not isinstance(value, str) or not _NAME_RE.match(value):
        raise SpecError(
            f"{where} must be a non-empty name of letters, digits and '_.+=-' "
            f"(starting with a letter or digit); got {value!r}"
        )
    return value


def _is_scalar(value: Any) -> bool:
    return isinstance(value, (str, int, float, bool))


def _cli(value: Any) -> str:
    """The CLI string of a scalar or a list of scalars (lists are joined by commas)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(_cli(v) for v in value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse_args(where: str, data: Any) -> dict[str, Any]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping of training arguments; got {data!r}")
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key in MANAGED_FLAGS:
            raise SpecError(f"{where}: '{key}' may not be set here: {MANAGED_FLAGS[key]}")
        if key == "set":
            out["set"] = _parse_sets(f"{where}.set", value)
            continue
        if key not in train_flags():
            raise SpecError(
                f"{where}: unknown training argument {key!r}; expected one of "
                f"{', '.join(train_flags())} or 'set' (a mapping of config fields, e.g. "
                f"{{sac.gamma: 0.98}})"
            )
        out[key] = _check_flag_value(f"{where}.{key}", key, _check_value(f"{where}.{key}", value))
    return out


def _check_flag_value(where: str, key: str, value: Any) -> Any:
    """``value`` if ``morph.train`` would accept it for flag ``key`` (or it is null), else a
    :class:`SpecError` now, rather than a failed run later."""
    flag = train_flags()[key]
    if value is None:
        return value
    if flag.kind != "value":
        if not isinstance(value, bool):
            raise SpecError(f"{where}: a switch takes true or false; got {value!r}")
        return value
    text = _cli(value)
    try:
        parsed = flag.parse(text) if flag.parse is not None else text
    except (TypeError, ValueError, argparse.ArgumentTypeError) as err:
        kind = getattr(flag.parse, "__name__", "value")
        raise SpecError(
            f"{where}: expected {kind} for {flag.option}; got {value!r} ({err})"
        ) from None
    if flag.choices is not None and parsed not in flag.choices:
        raise SpecError(f"{where}: expected one of {list(flag.choices)}; got {value!r}")
    return value


def _check_value(where: str, value: Any) -> Any:
    if value is None or _is_scalar(value):
        return value
    if isinstance(value, list) and value and all(_is_scalar(v) for v in value):
        return list(value)
    raise SpecError(
        f"{where}: expected a scalar, a non-empty list of scalars, or null; got {value!r}"
    )


def _parse_sets(where: str, data: Any) -> dict[str, Any]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping KEY: VALUE of config fields; got {data!r}")
    out: dict[str, Any] = {}
    for key, value in data.items():
        if not isinstance(key, str) or not key:
            raise SpecError(f"{where}: config field names must be strings; got {key!r}")
        if value is not None and not _is_scalar(value):
            raise SpecError(f"{where}.{key}: expected a scalar or null; got {value!r}")
        out[key] = value
    return out


def _parse_tags(where: str, data: Any, *, allow_auto: bool = False) -> dict[str, str]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping KEY: VALUE of tags; got {data!r}")
    out: dict[str, str] = {}
    for key, value in data.items():
        if not isinstance(key, str) or not key or "=" in key:
            raise SpecError(
                f"{where}: tag names must be non-empty strings without '='; got {key!r}"
            )
        if key in AUTO_TAGS and not allow_auto:
            raise SpecError(
                f"{where}: tag '{key}' is set by the sweep; the automatic tags are {', '.join(AUTO_TAGS)}"
            )
        if not _is_scalar(value):
            raise SpecError(f"{where}.{key}: expected a scalar tag value; got {value!r}")
        out[key] = _cli(value)
    return out


def _parse_grid(where: str, data: Any) -> dict[str, list[Any]]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping axis -> list of values; got {data!r}")
    out: dict[str, list[Any]] = {}
    for key, values in data.items():
        ok_key = (
            key in train_flags()
            or key == "init_from"
            or (isinstance(key, str) and key.startswith("set.") and len(key) > 4)
        )
        if not ok_key:
            if key in MANAGED_FLAGS:
                raise SpecError(f"{where}: '{key}' may not be a grid axis: {MANAGED_FLAGS[key]}")
            raise SpecError(
                f"{where}: unknown grid axis {key!r}; expected a training argument "
                f"({', '.join(train_flags())}), 'set.<config field>' or 'init_from'"
            )
        if not isinstance(values, list) or not values:
            raise SpecError(f"{where}.{key}: a grid axis must be a non-empty list; got {values!r}")
        if key == "init_from":
            out[key] = [_parse_init(f"{where}.init_from[{i}]", v) for i, v in enumerate(values)]
        else:
            checked = [_check_value(f"{where}.{key}[{i}]", v) for i, v in enumerate(values)]
            if any(v is None for v in checked):
                raise SpecError(f"{where}.{key}: grid values may not be null")
            if key in train_flags():
                for i, v in enumerate(checked):
                    _check_flag_value(f"{where}.{key}[{i}]", key, v)
            out[key] = checked
        keys = [json.dumps(v, sort_keys=True, default=repr) for v in out[key]]
        if len(set(keys)) != len(keys):
            raise SpecError(f"{where}.{key}: grid values repeat: {values!r}")
    return out


def _parse_init(where: str, data: Any) -> InitSpec:
    if data is None:
        return None
    if isinstance(data, str):
        if not data:
            raise SpecError(f"{where}: an empty checkpoint path")
        return data
    _check_keys(where, data, _INIT_KEYS, required=("stage",))
    stage = _require_name(data["stage"], f"{where}.stage")
    match = data.get("match", []) or []
    if not isinstance(match, list) or not all(isinstance(k, str) for k in match):
        raise SpecError(f"{where}.match: expected a list of key names; got {match!r}")
    where_ = data.get("where", {}) or {}
    if not isinstance(where_, dict) or not all(_is_scalar(v) for v in where_.values()):
        raise SpecError(f"{where}.where: expected a mapping key -> scalar; got {where_!r}")
    return InitFrom(stage, tuple(match), {str(k): _cli(v) for k, v in where_.items()})


def _parse_resources(where: str, data: Any) -> dict[str, float]:
    if data is None:
        return {}
    _check_keys(where, data, _RESOURCE_KEYS)
    out: dict[str, float] = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{where}.{key}: expected a number; got {value!r}")
        if (key == "cpus" and value <= 0) or (key == "gpus" and value < 0):
            raise SpecError(f"{where}.{key}: {_RESOURCE_KEYS[key]}; got {value}")
        out[key] = float(value)
    return out


def _parse_override(where: str, data: Any, *, stage_level: bool = False) -> _Override:
    if data is None:
        return _EMPTY
    _check_keys(where, data, _STAGE_OVERRIDE_KEYS if stage_level else _OVERRIDE_KEYS)
    stages: dict[str, _Override] = {}
    raw_stages = data.get("stages") or {}
    if not isinstance(raw_stages, dict):
        raise SpecError(f"{where}.stages: expected a mapping stage name -> {{args, grid}}")
    for name, sub in raw_stages.items():
        stages[str(name)] = _parse_override(f"{where}.stages.{name}", sub, stage_level=True)
    return _Override(
        args=_parse_args(f"{where}.args", data.get("args")),
        grid=_parse_grid(f"{where}.grid", data.get("grid")),
        tags=_parse_tags(f"{where}.tags", data.get("tags")),
        resources=_parse_resources(f"{where}.resources", data.get("resources")),
        stages=stages,
    )


def _parse_sizes(where: str, data: Any) -> dict[str, _Override] | None:
    if data is None:
        return None
    if not isinstance(data, dict) or not data:
        raise SpecError(f"{where}: expected a non-empty mapping size name -> overrides")
    return {
        _require_name(k, f"{where} key"): _parse_override(f"{where}.{k}", v)
        for k, v in data.items()
    }


def _parse_experiment(doc: dict[str, Any], path: Path) -> _Experiment:
    where = str(path)
    _check_keys(where, doc, _TOP_KEYS, required=("experiment", "stages"))
    name = _require_name(doc["experiment"], f"{where}: 'experiment'")
    program = doc.get("program", DEFAULT_PROGRAM)
    if not isinstance(program, str) or not re.match(r"^[A-Za-z_][\w.]*$", program):
        raise SpecError(
            f"{where}: 'program' must be a module name like 'morph.train'; got {program!r}"
        )
    env = doc.get("env") or {}
    if not isinstance(env, dict) or not all(
        isinstance(k, str) and _is_scalar(v) for k, v in env.items()
    ):
        raise SpecError(f"{where}: 'env' must map variable names to scalar values; got {env!r}")
    base = _parse_override(
        where, {k: doc[k] for k in ("args", "grid", "tags", "resources") if k in doc}
    )
    raw_stages = doc["stages"]
    if not isinstance(raw_stages, list) or not raw_stages:
        raise SpecError(f"{where}: 'stages' must be a non-empty list of stages")
    stages: list[_Stage] = []
    for i, raw in enumerate(raw_stages):
        swhere = f"{where}: stages[{i}]"
        _check_keys(swhere, raw, _STAGE_KEYS, required=("name",))
        sname = _require_name(raw["name"], f"{swhere}.name")
        if any(s.name == sname for s in stages):
            raise SpecError(f"{swhere}: duplicate stage name {sname!r}")
        swhere = f"{where}: stage {sname!r}"
        variants: list[_Variant] = []
        raw_variants = raw.get("variants")
        if raw_variants is not None:
            if not isinstance(raw_variants, list) or not raw_variants:
                raise SpecError(f"{swhere}.variants: expected a non-empty list of variants")
            for j, rv in enumerate(raw_variants):
                vwhere = f"{swhere}.variants[{j}]"
                _check_keys(vwhere, rv, _VARIANT_KEYS)
                vname = rv.get("name")
                if vname is not None:
                    vname = _require_name(vname, f"{vwhere}.name")
                    if any(v.name == vname for v in variants):
                        raise SpecError(f"{vwhere}: duplicate variant name {vname!r}")
                variants.append(
                    _Variant(
                        name=vname,
                        args=_parse_args(f"{vwhere}.args", rv.get("args")),
                        tags=_parse_tags(f"{vwhere}.tags", rv.get("tags")),
                        has_init="init_from" in rv,
                        init=_parse_init(f"{vwhere}.init_from", rv.get("init_from")),
                    )
                )
        stages.append(
            _Stage(
                name=sname,
                args=_parse_args(f"{swhere}.args", raw.get("args")),
                grid=_parse_grid(f"{swhere}.grid", raw.get("grid")),
                tags=_parse_tags(f"{swhere}.tags", raw.get("tags")),
                variants=tuple(variants),
                init=_parse_init(f"{swhere}.init_from", raw.get("init_from")),
                resources=_parse_resources(f"{swhere}.resources", raw.get("resources")),
            )
        )
    for i, stage in enumerate(stages):
        inits = [stage.init, *(v.init for v in stage.variants), *stage.grid.get("init_from", [])]
        earlier = [s.name for s in stages[:i]]
        for init in inits:
            if isinstance(init, InitFrom) and init.stage not in earlier:
                if init.stage in (s.name for s in stages):
                    raise SpecError(
                        f"{where}: stage {stage.name!r}: init_from stage {init.stage!r} must come before stage {stage.name!r}"
                    )
                raise SpecError(
                    f"{where}: stage {stage.name!r}: init_from names unknown stage {init.stage!r}; stages are {[s.name for s in stages]}"
                )
    sizes = _parse_sizes(f"{where}: sizes", doc.get("sizes"))
    return _Experiment(
        name=name,
        program=program,
        env={k: _cli(v) for k, v in env.items()},
        base=base,
        stages=tuple(stages),
        sizes=sizes,
        source=path,
    )


def _parse_composite(doc: dict[str, Any], path: Path) -> _Composite:
    where = str(path)
    if "stages" in doc:
        raise SpecError(f"{where}: a YAML has either 'include' (a composite) or 'stages', not both")
    _check_keys(where, doc, _COMPOSITE_KEYS, required=("experiment", "include"))
    name = _require_name(doc["experiment"], f"{where}: 'experiment'")
    includes = doc["include"]
    if isinstance(includes, str):
        includes = [includes]
    if (
        not isinstance(includes, list)
        or not includes
        or not all(isinstance(p, str) for p in includes)
    ):
        raise SpecError(
            f"{where}: 'include' must be a non-empty list of YAML paths; got {includes!r}"
        )
    base = _parse_override(
        where, {k: doc[k] for k in ("args", "grid", "tags", "resources") if k in doc}
    )
    return _Composite(
        name=name,
        includes=tuple(path.parent / p for p in includes),
        base=base,
        sizes=_parse_sizes(f"{where}: sizes", doc.get("sizes")),
        source=path,
    )


# ----------------------------------------------------------------------------- expansion


def _size_layer(
    sizes: Mapping[str, _Override] | None, size: str, where: Path, *, strict: bool
) -> list[_Override]:
    if sizes is None:
        if strict and size != DEFAULT_SIZE:
            raise SpecError(
                f"{where}: defines no 'sizes', so only --size {DEFAULT_SIZE} is valid; got {size!r}"
            )
        return []
    if size not in sizes:
        raise SpecError(f"{where}: unknown size {size!r}; this YAML defines sizes {sorted(sizes)}")
    return [sizes[size]]


def _expand_composite(comp: _Composite, size: str, outer: tuple[_Override, ...]) -> list[RunSpec]:
    layers = (comp.base, *_size_layer(comp.sizes, size, comp.source, strict=False), *outer)
    runs: list[RunSpec] = []
    for inc in comp.includes:
        doc = _load_document(inc, (comp.source.resolve(),))
        if "include" in doc:
            runs += _expand_composite(_parse_composite(doc, inc), size, layers)
        else:
            runs += _expand_experiment(_parse_experiment(doc, inc), size, layers)
    return runs


def _merge_args(*layers: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    sets: dict[str, Any] = {}
    for layer in layers:
        for key, value in layer.items():
            if key == "set":
                for skey, svalue in value.items():
                    if svalue is None:
                        sets.pop(skey, None)
                    else:
                        sets[skey] = svalue
            elif value is None:
                out.pop(key, None)
            else:
                out[key] = value
    out["set"] = sets
    return out


def _short_name(parts: Sequence[str]) -> str:
    text = "-".join(p for p in parts if p)
    text = _UNSAFE_RE.sub("_", text).strip("_-.") or "run"
    return text[:_MAX_SHORT_NAME].rstrip("_-.")


@dataclass(frozen=True)
class _StageLayers:
    """What every run of one stage shares once the size and composite layers are applied."""

    grid: Mapping[str, list[Any]]
    args_before: tuple[Mapping[str, Any], ...]  # below the variant's args
    args_after: tuple[Mapping[str, Any], ...]  # above them
    tags_before: tuple[Mapping[str, str], ...]
    tags_after: tuple[Mapping[str, str], ...]
    resources: Mapping[str, float]


def _stage_layers(exp: _Experiment, stage: _Stage, layers: Sequence[_Override]) -> _StageLayers:
    grid: dict[str, list[Any]] = {**exp.base.grid, **stage.grid}
    args_after: list[Mapping[str, Any]] = []
    tags_after: list[Mapping[str, str]] = []
    res: dict[str, float] = {**exp.base.resources, **stage.resources}
    for layer in layers:
        sub = layer.stages.get(stage.name, _EMPTY)
        grid.update(layer.grid)
        grid.update(sub.grid)
        args_after += [layer.args, sub.args]
        tags_after.append(layer.tags)
        res.update(layer.resources)
    return _StageLayers(
        grid=grid,
        args_before=(exp.base.args, stage.args),
        args_after=tuple(args_after),
        tags_before=(exp.base.tags, stage.tags),
        tags_after=tuple(tags_after),
        resources=res,
    )


def _init_label(value: InitSpec) -> tuple[str, str]:
    """The tag and the short-name part of an ``init_from`` grid value."""
    if value is None:
        return "scratch", "scratch"
    if isinstance(value, InitFrom):
        return value.describe(), value.stage
    return value, Path(value).stem


def _check_variants(
    where: str, variants: Sequence[_Variant], grid: Mapping[str, list[Any]]
) -> None:
    for variant in variants:
        clash = sorted(set(variant.args) & set(grid))
        if clash:
            raise SpecError(
                f"{where}: variant {variant.name!r} sets {clash}, which are grid axes; a value "
                "may come from the variant or the grid, not both"
            )
        if variant.has_init and "init_from" in grid:
            raise SpecError(
                f"{where}: variant {variant.name!r} sets init_from, which is a grid axis"
            )


def _expand_experiment(exp: _Experiment, size: str, outer: Sequence[_Override]) -> list[RunSpec]:
    layers = [*_size_layer(exp.sizes, size, exp.source, strict=True), *outer]
    runs: list[RunSpec] = []
    by_stage: dict[str, list[RunSpec]] = {}
    for stage in exp.stages:
        where = f"{exp.source}: stage {stage.name!r}"
        shared = _stage_layers(exp, stage, layers)
        variants = stage.variants or (_Variant(None, {}, {}, False, None),)
        _check_variants(where, variants, shared.grid)
        axes = list(shared.grid)
        stage_runs = [
            _make_run(
                exp, stage, variant, shared, dict(zip(axes, combo, strict=True)), size, by_stage
            )
            for combo in itertools.product(*(shared.grid[a] for a in axes))
            for variant in variants
        ]
        counts = Counter(r.run_id for r in stage_runs)
        dupes = sorted(i for i, n in counts.items() if n > 1)
        if dupes:
            raise SpecError(
                f"{where}: the grid yields identical runs {dupes}; give the variants different "
                "arguments or tags"
            )
        by_stage[stage.name] = stage_runs
        runs += stage_runs
    return runs


def _make_run(
    exp: _Experiment,
    stage: _Stage,
    variant: _Variant,
    shared: _StageLayers,
    values: Mapping[str, Any],
    size: str,
    by_stage: Mapping[str, list[RunSpec]],
) -> RunSpec:
    """One run: the merged arguments and tags, the grid values on top, the dependency resolved."""
    where = f"{exp.source}: stage {stage.name!r}"
    merged = _merge_args(*shared.args_before, variant.args, *shared.args_after)
    init: InitSpec = variant.init if variant.has_init else stage.init
    axis_tags: dict[str, str] = {}
    name_parts: list[str] = []
    for axis, value in values.items():
        if axis == "init_from":
            init = value
            axis_tags["init_from"], part = _init_label(value)
            name_parts.append(part)
            continue
        if axis.startswith("set."):
            merged["set"][axis[4:]] = value
            axis_tags[axis[4:]] = _cli(value)
        else:
            merged[axis] = value
            if axis in ("backbone", "seed"):
                continue
            axis_tags[axis] = _cli(value)
        name_parts.append(_cli(value))
    missing = [k for k in REQUIRED_ARGS if k not in merged]
    if missing:
        raise SpecError(
            f"{where}: a run lacks required argument(s) {missing}; set them in 'args' or 'grid' "
            f"(every run needs {', '.join(REQUIRED_ARGS)})"
        )
    sets = {k: _cli(v) for k, v in merged.pop("set").items()}
    args = {k: _cli(v) for k, v in merged.items()}
    tags: dict[str, str] = {}
    for layer in (*shared.tags_before, variant.tags, *shared.tags_after):
        tags.update(layer)
    for key, value in axis_tags.items():
        tags.setdefault(key, value)
    tags.setdefault("condition", variant.name or ("scratch" if init is None else "pretrained"))
    tags.update(
        experiment=exp.name,
        stage=stage.name,
        size=size,
        backbone=args["backbone"],
        seed=args["seed"],
    )
    parts = [args["backbone"], variant.name or tags["condition"], *name_parts, f"s{args['seed']}"]
    init_id, kind = _resolve_init(where, init, args, tags, by_stage, exp.stages, stage.name)
    return RunSpec(
        experiment=exp.name,
        stage=stage.name,
        name=_short_name(parts),
        program=exp.program,
        args=args,
        sets=sets,
        tags=tags,
        init_from=init_id,
        init_kind=kind,
        resources=Resources(**shared.resources),
        env=dict(exp.env),
    )


def _resolve_init(
    where: str,
    init: InitSpec,
    args: Mapping[str, str],
    tags: Mapping[str, str],
    by_stage: Mapping[str, list[RunSpec]],
    stages: Sequence[_Stage],
    current: str,
) -> tuple[str | None, str | None]:
    if init is None:
        return None, None
    if isinstance(init, str):
        return init, "path"
    if init.stage not in by_stage:
        known = [s.name for s in stages]
        if init.stage == current or init.stage in known:
            raise SpecError(
                f"{where}: init_from stage {init.stage!r} must come before stage {current!r}"
            )
        raise SpecError(
            f"{where}: init_from names unknown stage {init.stage!r}; stages are {known}"
        )

    def own(key: str) -> str:
        value = tags.get(key, args.get(key))
        if value is None:
            raise SpecError(
                f"{where}: init_from.match key {key!r} is neither a tag nor an argument of this run"
            )
        return value

    wanted = {k: own(k) for k in init.match}
    wanted.update(init.where)
    found = [r for r in by_stage[init.stage] if all(r.lookup(k) == v for k, v in wanted.items())]
    desc = ", ".join(f"{k}={v}" for k, v in wanted.items()) or "(no constraint)"
    if not found:
        raise SpecError(f"{where}: init_from matches no run of stage {init.stage!r} with {desc}")
    if len(found) > 1:
        raise SpecError(
            f"{where}: init_from matches {len(found)} runs of stage {init.stage!r} with {desc} ({', '.join(r.run_id for r in found)}); add keys to 'match' or 'where'"
        )
    return found[0].run_id, "run"
