"""Expansion of a parsed sweep into runs: grid x stages x variants, dependencies, names.

:func:`expand_sweep` turns the :class:`~morph.sweep.schema.Experiment` or
:class:`~morph.sweep.schema.Composite` that :mod:`morph.sweep.load` read into the
:class:`~morph.sweep.schema.RunSpec` of every run, stage by stage, so that a run's ``init_from``
can name a run of an earlier stage. For each stage it stacks the layers of values (the
experiment's, the stage's, the variant's, ``sizes[size]``, then those of including composites),
crosses the grid axes, zips in the variants, and gives each run its automatic tags, its short
name and its dependency. A run's id (its directory) is that short name and a hash of what it
runs (:attr:`~morph.sweep.schema.RunSpec.run_id`), so re-expanding an unchanged YAML finds the
same run directories: this is what makes a sweep resumable. The precedence of the layers and the
matching of ``init_from`` are described in :mod:`morph.sweep.schema`.

The values it gets are already checked; what it refuses is what only shows once layers are
combined: a run that lacks a required argument, a variant that sets a grid axis, two runs with
one id, an ``init_from`` that matches no run or several. Included YAMLs are read through the
loader it is given, so this module does not read files.
"""

from __future__ import annotations

import itertools
import re
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from morph.sweep.schema import (
    DEFAULT_SIZE,
    NO_OVERRIDE,
    REQUIRED_ARGS,
    Composite,
    Experiment,
    InitFrom,
    InitSpec,
    Override,
    Resources,
    RunSpec,
    SpecError,
    Stage,
    Sweep,
    Variant,
    cli_string,
)

IncludeLoader = Callable[[Path, Path], Experiment | Composite]
"""Reads an included YAML: called with its path and the path of the composite that includes it."""

_UNSAFE_RE = re.compile(r"[^A-Za-z0-9_.+=-]+")
"""Characters a short name may not hold (it is part of a directory name); they become ``_``."""

_MAX_SHORT_NAME = 60


def expand_sweep(top: Experiment | Composite, size: str, load_include: IncludeLoader) -> Sweep:
    """The runs of ``top`` at ``size``, dependencies before dependents.

    A run that two included experiments both yield (same run id) is kept once, where it first
    appears.

    Raises:
        SpecError: for a size the YAML does not define, or a combination of layers that is not a
            valid run (see the module docstring).
    """
    if isinstance(top, Composite):
        runs = _expand_composite(top, size, (), load_include)
    else:
        runs = _expand_experiment(top, size, ())
    unique: dict[str, RunSpec] = {}
    for run in runs:
        unique.setdefault(run.run_id, run)
    experiments = tuple(dict.fromkeys(r.experiment for r in unique.values()))
    return Sweep(top.name, size, tuple(unique.values()), experiments, top.source)


def _size_layer(
    sizes: Mapping[str, Override] | None, size: str, where: Path, *, strict: bool
) -> list[Override]:
    if sizes is None:
        if strict and size != DEFAULT_SIZE:
            raise SpecError(
                f"{where}: defines no 'sizes', so only --size {DEFAULT_SIZE} is valid; got {size!r}"
            )
        return []
    if size not in sizes:
        raise SpecError(f"{where}: unknown size {size!r}; this YAML defines sizes {sorted(sizes)}")
    return [sizes[size]]


def _expand_composite(
    comp: Composite, size: str, outer: tuple[Override, ...], load_include: IncludeLoader
) -> list[RunSpec]:
    layers = (comp.base, *_size_layer(comp.sizes, size, comp.source, strict=False), *outer)
    runs: list[RunSpec] = []
    for inc in comp.includes:
        part = load_include(inc, comp.source)
        if isinstance(part, Composite):
            runs += _expand_composite(part, size, layers, load_include)
        else:
            runs += _expand_experiment(part, size, layers)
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


def _stage_layers(exp: Experiment, stage: Stage, layers: Sequence[Override]) -> _StageLayers:
    grid: dict[str, list[Any]] = {**exp.base.grid, **stage.grid}
    args_after: list[Mapping[str, Any]] = []
    tags_after: list[Mapping[str, str]] = []
    res: dict[str, float] = {**exp.base.resources, **stage.resources}
    for layer in layers:
        sub = layer.stages.get(stage.name, NO_OVERRIDE)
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


def _check_variants(where: str, variants: Sequence[Variant], grid: Mapping[str, list[Any]]) -> None:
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


def _expand_experiment(exp: Experiment, size: str, outer: Sequence[Override]) -> list[RunSpec]:
    layers = [*_size_layer(exp.sizes, size, exp.source, strict=True), *outer]
    runs: list[RunSpec] = []
    by_stage: dict[str, list[RunSpec]] = {}
    for stage in exp.stages:
        where = f"{exp.source}: stage {stage.name!r}"
        shared = _stage_layers(exp, stage, layers)
        variants = stage.variants or (Variant(None, {}, {}, False, None),)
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
    exp: Experiment,
    stage: Stage,
    variant: Variant,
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
            axis_tags[axis[4:]] = cli_string(value)
        else:
            merged[axis] = value
            if axis in ("backbone", "seed"):
                continue
            axis_tags[axis] = cli_string(value)
        name_parts.append(cli_string(value))
    missing = [k for k in REQUIRED_ARGS if k not in merged]
    if missing:
        raise SpecError(
            f"{where}: a run lacks required argument(s) {missing}; set them in 'args' or 'grid' "
            f"(every run needs {', '.join(REQUIRED_ARGS)})"
        )
    sets = {k: cli_string(v) for k, v in merged.pop("set").items()}
    args = {k: cli_string(v) for k, v in merged.items()}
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
    stages: Sequence[Stage],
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
