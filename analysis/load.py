"""Read run directories into long-format pandas tables; only what runs wrote is read.

A run is any directory under the root with a ``config.json`` (see :mod:`morph.run_dir`). Its
identity columns come from ``config.json``: ``backbone``, ``seed`` and the ``tags`` a sweep sets
(``experiment``, ``stage``, ``condition``, ``target``, ``size``); ``backbone`` and ``preset`` give
the model label (:func:`model_label`). Runs without ``done.json`` are
left out unless asked for; unreadable files are skipped with a note, never a crash.

Runs are seeds of one *group* only when everything but the seed matches: the group key
(:func:`group_key`) is every :class:`morph.config.TrainConfig` field of ``config.json`` except
``seed``, with the ``seed`` tag left out of ``tags`` and ``init_from`` replaced by the group of the
run whose checkpoint it names, and the network the run built (``backbone_config``, so two versions
of one preset never pool). Where one (experiment, stage, condition, backbone) cell holds
several groups, each group's ``variant`` names the fields in which they differ; every statistic
over seeds is taken per group. A group with the same seed in two runs keeps the first by path.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import pandas as pd

from morph.config import TrainConfig
from morph.recipes import LEGACY_RECIPE, RECIPES
from morph.run_dir import (
    CONFIG_FILE,
    DONE_FILE,
    EVAL_COLUMNS,
    EVAL_FILE,
    METRIC_COLUMNS,
    METRICS_FILE,
    curve_gaps,
    read_json,
)

RUN_COLUMNS: tuple[str, ...] = (
    "run",
    "run_dir",
    "experiment",
    "stage",
    "condition",
    "variant",
    "backbone",
    "preset",
    "seed",
    "target",
    "size",
    "total_steps",
    "steps_done",
    "stopped_by",
    "init_from",
    "group",
    "finished",
)
"""Columns of :attr:`RunTable.runs`: ``run`` is the run directory relative to the root;
``backbone`` is the model label of :func:`model_label`; ``group`` the id of the run's seed group
(:func:`group_id`); ``variant`` what sets its group apart from the other groups of its cell
(:data:`VARIANT_CELL`), empty when the cell has one group."""

PLATEAU_FIELDS: tuple[str, ...] = ("stop_at_success", "stop_patience")
""":class:`morph.config.TrainConfig` fields that enter a group's key only where the run used the
plateau rule (``--stop-at-success``): a run without it keeps the key, and the group id, it had
before the rule existed.
"""

SEED_FIELDS: tuple[str, ...] = ("seed",)
""":class:`morph.config.TrainConfig` fields that vary between the seeds of one group."""

LOGGING_FIELDS: tuple[str, ...] = (
    "tensorboard",
    "wandb",
    "log_every",
    "checkpoint_every",
    "save_buffer",
)
""":class:`morph.config.TrainConfig` fields that change what a run records, never what it learns
(a resume is exact whatever the checkpoint schedule), so they do not split a group."""

SAME_UPDATE_SAC_FIELDS: tuple[str, ...] = ("compile", "fused")
"""``SACConfig`` fields that change how the update is computed, never what it computes (to
rounding: ``tests/sac/test_update.py``, ``tests/sac/test_fused.py``), so they do not split a
group: runs from before ``morph.train`` derived ``sac.compile`` or ``sac.fused`` for a backbone
and runs after it are seeds of one group. Their speed is ``morph.bench``'s to compare."""

SEED_TAGS: tuple[str, ...] = ("seed",)
"""Tags that vary between the seeds of one group (a sweep tags every run with its seed)."""

VARIANT_CELL: tuple[str, ...] = ("experiment", "stage", "condition", "backbone")
"""Columns of the cell whose groups are told apart by ``variant``: every table and figure keeps
these columns, so ``variant`` is the one more column that keeps two groups apart."""

DEFAULT_PRESET: str = "default"
"""The preset whose runs are labelled by the bare backbone name."""


def _is_plain_sac(recipe: object) -> bool:
    """Whether ``recipe`` trains as plain SAC (no SAC values and the arms of the legacy recipe):
    ``sac`` and ``paper``, whose runs carry no recipe in their label."""
    known = RECIPES.get(str(recipe))
    legacy = RECIPES[LEGACY_RECIPE]
    return (
        known is not None
        and not known.sac
        and (known.arms_per_morphology == legacy.arms_per_morphology)
    )


def model_label(
    backbone: object,
    preset: object,
    recipe: object = None,
    token_units: object = None,
    overrides: Sequence[str] = (),
    sac_overrides: Sequence[str] = (),
) -> str:
    """``gru`` for the default preset (or none recorded), else ``gru[paper]``, ``mlp[tiny]``...,
    then the network overrides the run applied to its preset, sorted and space-separated
    (``gnn(hidden=60 shared_rounds=false)``), then
    ``+RECIPE`` for a run that did not train with plain SAC (``gru+morph``), then the SAC
    overrides it applied to its recipe (``transformer+morph2(init_alpha=0.03)``; a plain-SAC run
    with overrides names its recipe, ``gru+sac(gamma=0.98)``), then ``+reach`` for networks that
    read their tokens in units of the arm's reach (``sac.token_units``).

    Runs of one backbone at different sizes, trained by different recipes or SAC settings, or
    reading their inputs in other units, are different models; the label keeps them apart in
    every table and figure, and the backbone comparison (rliable aggregates, probability of
    improvement) sets them side by side. ``overrides`` should hold only fields that change the
    network, not how it computes (:func:`network_overrides`), and ``sac_overrides`` only fields
    that change what the update computes (:func:`training_overrides`).
    """
    label = str(backbone)
    if preset is not None and preset != "" and preset != DEFAULT_PRESET:
        label = f"{label}[{preset}]"
    if overrides:
        label = f"{label}({_shown_fields(overrides)})"
    if sac_overrides:
        shown_recipe = LEGACY_RECIPE if recipe is None else recipe
        label = f"{label}+{shown_recipe}({_shown_fields(sac_overrides)})"
    elif recipe is not None and not _is_plain_sac(recipe):
        label = f"{label}+{recipe}"
    if token_units is not None and token_units != "metres":
        label = f"{label}+{token_units}"
    return label


def _shown_fields(overrides: Sequence[str]) -> str:
    """``FIELD=VALUE`` overrides sorted and space-separated for a label; rliable keys backbone
    pairs as ``"x,y"``, so a label holds no comma (``widths=[64;64]``)."""
    return " ".join(sorted(str(o).replace(",", ";") for o in overrides))


def parameters(config: Mapping[str, Any]) -> str:
    """``"106,370 / 79,521"``: the parameters of the run's actor and of one critic, from
    ``config.json``'s ``param_counts``; empty where the file has none."""
    counts = config.get("param_counts")
    if not isinstance(counts, dict) or not {"actor", "critic"} <= set(counts):
        return ""
    return f"{int(counts['actor']):,} / {int(counts['critic']):,}"


UNTAGGED: str = "untagged"
"""The experiment of a run whose config has no ``tags.experiment`` (a run made by hand)."""


@dataclass(frozen=True)
class RunTable:
    """Everything read from a root of runs.

    Attributes:
        root: the directory that was walked.
        runs: one row per run (:data:`RUN_COLUMNS`, then ``parameters``, :func:`parameters`).
        metrics: ``metrics.csv`` of every run, long format, with a ``run`` column.
        evals: ``eval.csv`` of every run, with a ``run`` column.
        notes: what was skipped and why.
        gaps: per run whose ``metrics.csv`` lacks rows it logged (its curve has a hole), the
            spans ``(step_a, step_b)`` without rows (:func:`morph.run_dir.curve_gaps`).
        duplicates: per run kept for a seed that another run of its group also has, the runs
            left out for it.
    """

    root: Path
    runs: pd.DataFrame
    metrics: pd.DataFrame
    evals: pd.DataFrame
    notes: tuple[str, ...]
    gaps: Mapping[str, list[tuple[int, int]]] = field(default_factory=dict)
    duplicates: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def with_runs(
        self, frame: pd.DataFrame, columns: tuple[str, ...] = RUN_COLUMNS
    ) -> pd.DataFrame:
        """``frame`` (with a ``run`` column) joined with the run identity columns."""
        keep = [c for c in columns if c not in ("run_dir",)]
        return frame.merge(self.runs[keep], on="run", how="inner")


def _tag(tags: Mapping[str, object], key: str, default: str | None) -> str | None:
    value = tags.get(key)
    return default if value is None or value == "" else str(value)


def relative_to(path: object, base: Path) -> object:
    """``path`` relative to ``base`` (POSIX separators) when it lies under it, else unchanged:
    portable tables and provenance (a sweep passes absolute checkpoint paths)."""
    if not isinstance(path, str | Path) or not str(path):
        return path
    try:
        return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()
    except (OSError, ValueError):
        return path


def _shown_init_from(init_from: object, root: Path, groups: _Groups) -> object:
    """``init_from`` as a table shows it: relative to ``root`` where it lies under it; where it
    names a run of ``root`` from another place (runs copied out of the sweep's root, as
    ``morph.sweep.collect`` does, without their checkpoints), that run's directory under
    ``root``; else unchanged."""
    shown = relative_to(init_from, root)
    if shown != init_from or not isinstance(init_from, str):
        return shown
    source = groups.source_run(init_from)
    return init_from if source is None else source


def _plain(value: object) -> Any:
    """``value`` as JSON would read it back (tuples become lists)."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


_TRAIN_DEFAULTS: dict[str, Any] = _plain(TrainConfig().to_json())
"""What a ``config.json`` without a field (written before the field existed) ran with."""


def group_key(config: Mapping[str, Any], init_group: str | None = None) -> dict[str, Any]:
    """What must match for two runs to be seeds of one group.

    Every :class:`morph.config.TrainConfig` field of ``config`` (its default where the file
    lacks it or holds null) except :data:`SEED_FIELDS`, :data:`LOGGING_FIELDS` and, for a run
    without the plateau rule, :data:`PLATEAU_FIELDS`, with
    :data:`SEED_TAGS` left out of ``tags``. A fine-tune
    names its own seed's checkpoint in ``init_from``, so ``init_from`` is replaced by
    ``init_group``, the group of the run that wrote that checkpoint, when it is known.
    """
    key: dict[str, Any] = {}
    derived = config.get("derived") or {}
    networks, execution = _network_key(config)
    how_not_what = {"sac": SAME_UPDATE_SAC_FIELDS, "backbone": execution}
    for f in dataclasses.fields(TrainConfig):
        if f.name in SEED_FIELDS or f.name in LOGGING_FIELDS or f.name == "derived":
            continue
        if f.name in PLATEAU_FIELDS and not config.get("stop_at_success"):
            continue  # the rule is off: its fields change nothing (and old runs lack them)
        value = config.get(f.name)
        if f.name == "recipe" and value is None:
            value = LEGACY_RECIPE  # (written before recipes existed: plain SAC)
        value = _TRAIN_DEFAULTS[f.name] if value is None else _plain(value)
        if f.name in ("sac_overrides", "backbone_overrides"):
            scope = f.name.partition("_")[0]
            value = _effective(value, derived, scope, ignore=how_not_what[scope])
        elif f.name == "tags":
            tags = value if isinstance(value, dict) else {}
            value = {k: str(v) for k, v in tags.items() if k not in SEED_TAGS}
        elif f.name == "init_from" and value and init_group is not None:
            value = {"group": init_group}
        key[f.name] = value
    if networks is not None:
        key["backbone_config"] = networks
    return key


def _network_key(config: Mapping[str, Any]) -> tuple[dict[str, Any] | None, tuple[str, ...]]:
    """The network a run built, and the fields of it that change only how it computes.

    The network is ``config.json``'s ``backbone_config`` (the preset with every override
    applied); a field the file lacks was written before that option existed, so it is filled in
    as such networks were (:func:`morph.sac.state.upgrade_backbone_config`), then with the
    backbone's ``Config`` defaults. A preset may change between versions (the ``gnn``'s
    ``default`` did), so the preset name alone does not tell two networks apart. The config's
    ``execution_fields`` (the gated ``gnn``'s ``graph``: the same function and parameters,
    computed sparse or dense) are left out, so they do not split a group. The network is
    ``None`` where the file has no ``backbone_config`` (not part of the key, as before the field
    was recorded); its execution fields are then the preset's, with the run's overrides.
    """
    given = config.get("backbone_config")
    try:
        from morph.backbones import get_backbone, resolve_preset
        from morph.sac.state import upgrade_backbone_config

        name = str(config.get("backbone") or _TRAIN_DEFAULTS["backbone"])
        config_cls = get_backbone(name).Config
        defaults = _plain(dataclasses.asdict(config_cls()))
    except (ValueError, KeyError, TypeError):  # an unregistered backbone, or no defaults
        return (_plain(given) if isinstance(given, dict) else None), ()
    if not isinstance(given, dict):
        preset = str(config.get("preset") or _TRAIN_DEFAULTS["preset"])
        overrides = [str(o) for o in config.get("backbone_overrides") or []]
        try:
            built = resolve_preset(name, preset, overrides)
        except (ValueError, KeyError, TypeError):
            return None, ()
        return None, tuple(getattr(built, "execution_fields", ()))
    network = {**defaults, **_plain(upgrade_backbone_config(given, config_cls))}
    try:
        known = {k: v for k, v in network.items() if k in defaults}
        execution = tuple(getattr(config_cls(**known), "execution_fields", ()))
    except (ValueError, KeyError, TypeError):
        execution = ()  # a config today's code refuses: the file as written
    return {k: v for k, v in network.items() if k not in execution}, execution


def network_overrides(config: Mapping[str, Any]) -> list[str]:
    """The ``FIELD=VALUE`` backbone overrides of a run's ``config.json`` that change its network,
    sorted: its ``backbone_overrides`` without the backbone config's execution fields (the gated
    ``gnn``'s ``graph``, which computes the same function either way)."""
    given = config.get("backbone_overrides")
    if not isinstance(given, list) or not given:
        return []
    _, execution = _network_key(config)
    kept = [str(o).strip() for o in given if str(o).partition("=")[0].strip() not in execution]
    return sorted(kept)


def training_overrides(config: Mapping[str, Any]) -> list[str]:
    """The ``FIELD=VALUE`` SAC overrides of a run's ``config.json`` that change what its update
    computes, sorted: its ``sac_overrides`` with the derived ones, without the fields that change
    only how it computes (:data:`SAME_UPDATE_SAC_FIELDS`) and without ``token_units``, which the
    label shows as ``+reach``."""
    derived = config.get("derived") or {}
    return _effective(
        config.get("sac_overrides"),
        derived if isinstance(derived, dict) else {},
        "sac",
        ignore=(*SAME_UPDATE_SAC_FIELDS, "token_units"),
    )


def _effective(
    given: object, derived: Mapping[str, Any], scope: str, ignore: Sequence[str] = ()
) -> list[str]:
    """The ``FIELD=VALUE`` overrides a run applied in ``scope`` (``sac``, ``backbone``): its own,
    then the derived ones (``config.json``'s ``derived``, e.g. ``--compile`` auto), the last
    value of a field winning, without the fields in ``ignore`` (those that change how a run
    computes, never what), sorted; so an override a run chose and the same one derived by
    ``morph.train``, and runs written before ``derived`` existed, compare equal."""
    values: dict[str, str] = {}
    items = [str(o) for o in given] if isinstance(given, list) else []
    items += [f"{k.partition('.')[2]}={v}" for k, v in derived.items() if k.startswith(scope + ".")]
    for item in items:
        name, _, value = item.partition("=")
        values[name.strip()] = value.strip()
    for name in ignore:
        values.pop(name, None)
    return sorted(f"{k}={v}" for k, v in values.items())


def group_id(key: Mapping[str, Any]) -> str:
    """Eight hex digits of the SHA-256 of ``key`` (JSON, sorted keys)."""
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:8]


class _Groups:
    """The group of every run under a root, ``init_from`` followed through the root's runs."""

    def __init__(self, root: Path, configs: Mapping[str, Mapping[str, Any]]) -> None:
        self.root = root
        self.configs = configs
        self.keys: dict[str, dict[str, Any]] = {}
        self._resolved = {self._resolve(root / run): run for run in configs}

    @staticmethod
    def _resolve(path: Path) -> str:
        try:
            return str(path.resolve())
        except OSError:
            return str(path)

    def source_run(self, init_from: object) -> str | None:
        """The run under the root whose directory holds checkpoint ``init_from``, if any."""
        if not isinstance(init_from, str) or not init_from:
            return None
        parent = Path(init_from).parent
        found = self._resolved.get(self._resolve(parent))
        if found is not None:
            return found
        tail = PurePosixPath(parent.as_posix()).as_posix()
        # a path written from another working directory or root: the longest run path it ends in
        matches = [
            run for run in self.configs if run != "." and (tail == run or tail.endswith("/" + run))
        ]
        return max(matches, key=len, default=None)

    def key(self, run: str, _seen: tuple[str, ...] = ()) -> dict[str, Any]:
        if run not in self.keys:
            config = self.configs[run]
            source = self.source_run(config.get("init_from"))
            init_group = None
            if source is not None and source not in (*_seen, run):
                init_group = group_id(self.key(source, (*_seen, run)))
            elif config.get("init_from"):
                # not a run of this root: the path, relative to the root where it lies under it
                config = {**config, "init_from": relative_to(config.get("init_from"), self.root)}
            self.keys[run] = group_key(config, init_group)
        return self.keys[run]


def _flatten(key: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in key.items():
        if isinstance(v, dict) and v:
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _show(value: Any) -> str:
    if isinstance(value, list):
        return ",".join(_show(v) for v in value) or "[]"
    if value is None:
        return "none"
    return str(value)


def variants(keys: Mapping[str, Mapping[str, Any]]) -> dict[str, str]:
    """Per group id of one cell, the fields in which the cell's groups differ, ``a=1, b=x``.

    Empty for a cell of one group. Groups whose shown values would read the same get their id.
    """
    if len(keys) < 2:
        return {g: "" for g in keys}
    flat = {g: _flatten(k) for g, k in keys.items()}
    names = sorted(set().union(*flat.values()))
    differ = [
        n for n in names if len({json.dumps(f.get(n), sort_keys=True) for f in flat.values()}) > 1
    ]
    out = {g: ", ".join(f"{n}={_show(f.get(n))}" for n in differ) for g, f in flat.items()}
    if len(set(out.values())) < len(out):
        out = {g: f"{v}, group {g}" if v else f"group {g}" for g, v in out.items()}
    return out


def _one_per_seed(
    rows: Sequence[dict[str, Any]], notes: list[str]
) -> tuple[list[dict[str, Any]], dict[str, tuple[str, ...]]]:
    """Keep the first run (in path order) of each (group, seed); note the others."""
    kept: list[dict[str, Any]] = []
    first: dict[tuple[str, int], dict[str, Any]] = {}
    dropped: dict[str, list[str]] = {}
    for row in rows:
        seen = first.get((row["group"], row["seed"]))
        if seen is None:
            first[(row["group"], row["seed"])] = row
            kept.append(row)
        else:
            dropped.setdefault(seen["run"], []).append(row["run"])
    for row in kept:
        others = dropped.get(row["run"])
        if not others:
            continue
        cell = " / ".join(str(row[c]) for c in VARIANT_CELL)
        variant = f" [{row['variant']}]" if row["variant"] else ""
        notes.append(
            f"seed group {row['group']} ({cell}{variant}): seed {row['seed']} appears in "
            f"{1 + len(others)} runs that match in everything else "
            f"({', '.join([row['run'], *others])}); kept {row['run']} (the first by path), "
            f"left out {', '.join(others)}"
        )
    return kept, {k: tuple(v) for k, v in dropped.items()}


def same_task(table: RunTable, aliases: Mapping[str, str]) -> RunTable:
    """``table`` with the runs of condition ``NEW`` read as condition ``OLD`` for each
    ``NEW -> OLD`` of ``aliases``: two conditions that train and test the same task with
    different models (``dr`` and ``dr-reach``), made one task so that the models are compared
    on it (aggregates, probability of improvement).

    Raises:
        ValueError: if a condition is unknown, or if a model has runs in both, so that merging
            would pool two different things as seeds of one.
    """
    runs = table.runs.copy()
    notes = list(table.notes)
    for new, old in aliases.items():
        if new == old:
            raise ValueError(f"--same-task {new}={old}: NEW and OLD must be two conditions")
        for name in (new, old):
            if not (runs["condition"] == name).any():
                raise ValueError(
                    f"--same-task {new}={old}: no run has condition {name!r}; conditions: "
                    f"{sorted(runs['condition'].unique())}"
                )
        keys = ["experiment", "stage", "backbone"]
        both = set(map(tuple, runs.loc[runs["condition"] == new, keys].values)) & set(
            map(tuple, runs.loc[runs["condition"] == old, keys].values)
        )
        if both:
            raise ValueError(
                f"--same-task {new}={old}: model(s) {sorted(b[2] for b in both)} have runs in "
                "both conditions; only conditions whose models differ can be one task"
            )
        runs.loc[runs["condition"] == new, "condition"] = old
        notes.append(f"condition {new!r} read as {old!r} (--same-task): one task, two models")
    return dataclasses.replace(table, runs=runs, notes=tuple(notes))


def only_arms(table: RunTable, arms: Sequence[str]) -> RunTable:
    """``table`` with the evaluations (final and periodic) on ``arms`` only, so that every
    statistic is over that split of the test arms (an extrapolation cell's "more links" or
    "lengths outside training"). An arm matches as typed or as the label a run wrote (``1-1``
    and ``1.0-1.0``, :func:`analysis.tables.canonical_env`); runs left with no evaluation on
    them are left out, with a note.

    Raises:
        ValueError: for an empty ``arms``, or an arm no run was evaluated on (the message lists
            the arms there are).
    """
    from analysis.tables import canonical_env

    if not arms:
        raise ValueError("--arms: expected at least one arm")
    canonical = {m: canonical_env(m) for m in table.evals["morphology"].unique()}
    wanted = {canonical_env(a) for a in arms}
    missing = [a for a in arms if canonical_env(a) not in canonical.values()]
    if missing:
        raise ValueError(
            f"--arms: no run was evaluated on {', '.join(missing)}; arms: "
            f"{', '.join(sorted(map(str, canonical)))}"
        )
    keep = {m for m, c in canonical.items() if c in wanted}  # every label a run gave them
    evals = table.evals[table.evals["morphology"].isin(keep)]
    dropped = set(canonical) - keep  # (metrics also hold "all" and the groups: kept)
    metrics = table.metrics[~table.metrics["morphology"].isin(dropped)]
    left = set(table.runs["run"]) - set(evals["run"])
    notes = [*table.notes, f"evaluations on {', '.join(map(str, sorted(keep)))} only (--arms)"]
    notes += [f"{run}: no evaluation on these arms, left out (--arms)" for run in sorted(left)]
    runs = table.runs[~table.runs["run"].isin(left)]
    return dataclasses.replace(
        table, runs=runs, metrics=metrics[~metrics["run"].isin(left)], evals=evals,
        notes=tuple(notes),
    )  # fmt: skip


def load_runs(
    root: str | Path,
    *,
    include_unfinished: bool = False,
    where: Mapping[str, str | Sequence[str]] | None = None,
) -> RunTable:
    """Walk ``root`` for run directories and read them.

    Args:
        root: the run root (e.g. a sweep's ``--root``).
        include_unfinished: also keep runs without ``done.json`` (partial curves, no eval.csv).
        where: keep only runs whose tag (or identity column) ``key`` equals ``value``, for every
            key; a sequence of values accepts any of them (``morph.sweep --where``'s rule).

    Raises:
        FileNotFoundError: if ``root`` is not a directory.
    """
    root = Path(root)
    if not root.is_dir():
        what = "is a file, not a directory" if root.exists() else "does not exist"
        raise FileNotFoundError(f"runs directory {root} {what}")
    accepted = {
        k: {str(v)} if isinstance(v, str) else {str(x) for x in v} for k, v in (where or {}).items()
    }
    notes: list[str] = []
    configs: dict[str, dict[str, Any]] = {}
    for config_path in sorted(root.rglob(CONFIG_FILE)):
        run = config_path.parent.relative_to(root).as_posix() or "."
        try:
            config = read_json(config_path)
        except ValueError as err:
            notes.append(f"skipped {run}: {err}")
            continue
        configs[run] = config
    groups = _Groups(root, configs)
    rows: list[dict[str, Any]] = []
    unfinished = 0
    filtered = 0
    for run, config in configs.items():
        run_dir = root / run
        tags = config.get("tags") or {}
        if not isinstance(tags, dict):
            tags = {}
        finished = (run_dir / DONE_FILE).exists()
        init_from = _shown_init_from(config.get("init_from"), root, groups)
        row: dict[str, Any] = {
            "run": run,
            "run_dir": str(run_dir),
            "experiment": _tag(tags, "experiment", UNTAGGED),
            "stage": _tag(tags, "stage", "train"),
            "condition": _tag(tags, "condition", "pretrained" if init_from else "scratch"),
            "variant": "",
            "backbone": model_label(
                config.get("backbone", tags.get("backbone", "?")),
                config.get("preset"),
                config.get("recipe"),
                (config.get("sac") or {}).get("token_units"),
                network_overrides(config),
                training_overrides(config),
            ),
            "preset": config.get("preset"),
            "seed": int(config.get("seed", tags.get("seed", -1))),
            "target": _tag(tags, "target", None),
            "size": _tag(tags, "size", None),
            "total_steps": config.get("total_steps"),
            **_done_fields(run_dir / DONE_FILE),
            "init_from": init_from,
            "group": group_id(groups.key(run)),
            "finished": finished,
        }
        if any(str(tags.get(k, row.get(k))) not in vs for k, vs in accepted.items()):
            filtered += 1
            continue
        if not finished and not include_unfinished:
            unfinished += 1
            continue
        rows.append(row)
    cells: dict[tuple[object, ...], dict[str, dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault(tuple(row[c] for c in VARIANT_CELL), {})[row["group"]] = groups.key(
            row["run"]
        )
    shown = {g: v for keys in cells.values() for g, v in variants(keys).items()}
    for row in rows:
        row["variant"] = shown[row["group"]]
    for cell, keys in cells.items():
        if len(keys) > 1:
            notes.append(
                f"{' / '.join(map(str, cell))}: {len(keys)} groups of runs differ in more than "
                f"the seed and are kept apart ({'; '.join(sorted(v for g, v in shown.items() if g in keys))})"
            )
    rows, duplicates = _one_per_seed(rows, notes)
    metric_frames: list[pd.DataFrame] = []
    eval_frames: list[pd.DataFrame] = []
    gaps: dict[str, list[tuple[int, int]]] = {}
    for row in rows:
        run, run_dir = row["run"], root / row["run"]
        frames = _read_csv(run_dir / METRICS_FILE, run, METRIC_COLUMNS, notes)
        metric_frames += frames
        run_gaps = _gaps(configs[run], run_dir, frames)
        if run_gaps:
            gaps[run] = run_gaps
            spans = ", ".join(f"{a}-{b}" for a, b in run_gaps)
            notes.append(
                f"{run}: its curve has a gap: {METRICS_FILE} has no rows between steps {spans} "
                "(rows lost: a deleted or truncated file, resumed)"
            )
        eval_frames += _read_csv(run_dir / EVAL_FILE, run, EVAL_COLUMNS, notes, missing_ok=False)
    if unfinished:
        notes.append(
            f"left out {unfinished} unfinished run(s) (no {DONE_FILE}); see --include-unfinished"
        )
    if filtered:
        accepted_shown: dict[str, object] = {
            k: sorted(vs) if len(vs) > 1 else next(iter(vs)) for k, vs in accepted.items()
        }
        notes.append(f"left out {filtered} run(s) not matching {accepted_shown}")
    if not rows:
        notes.append(f"no finished runs under {root}")
    runs = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
    runs["parameters"] = [parameters(configs[run]) for run in runs["run"]]
    metrics = _concat(metric_frames, ("run", *METRIC_COLUMNS))
    evals = _concat(eval_frames, ("run", *EVAL_COLUMNS))
    sizes = sorted(str(s) for s in runs["size"].dropna().unique())
    if len(sizes) > 1:
        notes.append(
            f"runs of several sizes are mixed ({', '.join(sizes)}); filter with --where size=NAME"
        )
    return RunTable(root, runs, metrics, evals, tuple(notes), gaps, duplicates)


def _done_fields(path: Path) -> dict[str, Any]:
    """``steps_done`` and ``stopped_by`` of a run's ``done.json`` (the steps it trained, and
    whether its budget, its wall-clock limit or ``--stop-at-success`` ended it); None for a run
    without one, or whose file lacks them."""
    out: dict[str, Any] = {"steps_done": None, "stopped_by": None}
    if not path.exists():
        return out
    try:
        done = read_json(path)
    except ValueError:
        return out
    if isinstance(done.get("step"), int):
        out["steps_done"] = done["step"]
    if isinstance(done.get("stopped_by"), str):
        out["stopped_by"] = done["stopped_by"]
    return out


def _gaps(
    config: Mapping[str, object], run_dir: Path, frames: list[pd.DataFrame]
) -> list[tuple[int, int]]:
    """The spans of a run's curve without rows, from its logging schedule in ``config.json``
    (``log_every`` and ``num_envs_resolved``; a run that records neither is not checked)."""
    log_every, k = config.get("log_every"), config.get("num_envs_resolved")
    if not isinstance(log_every, int) or not isinstance(k, int) or log_every <= 0 or k <= 0:
        return []
    steps: list[int] = []
    for frame in frames:
        steps += pd.to_numeric(frame["step"], errors="coerce").dropna().astype(int).tolist()
    end = max(steps, default=0)
    if (run_dir / DONE_FILE).exists():
        try:
            done_step = read_json(run_dir / DONE_FILE).get("step")
        except ValueError:
            done_step = None
        if isinstance(done_step, int):
            end = done_step
    return curve_gaps(steps, end, log_every + k)


def _read_csv(
    path: Path, run: str, columns: tuple[str, ...], notes: list[str], *, missing_ok: bool = True
) -> list[pd.DataFrame]:
    if not path.exists():
        if not missing_ok:
            notes.append(f"{run}: no {path.name}")
        return []
    try:
        frame = pd.read_csv(path, dtype={"morphology": str}, keep_default_na=False, na_values=[""])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        notes.append(f"{run}: unreadable {path.name} ({err.__class__.__name__}); skipped")
        return []
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        notes.append(f"{run}: {path.name} lacks columns {missing}; skipped")
        return []
    frame = frame[list(columns)].copy()
    frame.insert(0, "run", run)
    return [frame]


def _concat(frames: list[pd.DataFrame], columns: tuple[str, ...]) -> pd.DataFrame:
    frames = [f for f in frames if not f.empty]
    if not frames:
        return pd.DataFrame(columns=list(columns))
    return pd.concat(frames, ignore_index=True)
