"""Reading sweep YAML files: ``extends`` merged, every key and value checked, then expanded.

:func:`load_sweep` is the entry point: it reads one experiment or composite YAML at one size and
hands the parsed :class:`~morph.sweep.schema.Experiment` or
:class:`~morph.sweep.schema.Composite` to :func:`morph.sweep.expand.expand_sweep`, which turns it
into runs. Everything a YAML can get wrong is refused here, when the file is read, with a message
that names the file, the key and what was expected (a :class:`~morph.sweep.schema.SpecError`):
unknown keys, bad names, a training flag's value that ``morph.train`` would refuse, an
``init_from`` of an unknown or later stage. Expansion then only has to combine checked values.

A composite's included YAMLs are read through :func:`load_include` while it is expanded, in the
order of its ``include`` list, so that expansion needs no knowledge of files. The YAML format
itself is described in :mod:`morph.sweep.schema`.
"""

from __future__ import annotations

import argparse
import copy
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from morph.sweep.expand import expand_sweep
from morph.sweep.schema import (
    AUTO_TAGS,
    DEFAULT_PROGRAM,
    DEFAULT_SIZE,
    MANAGED_FLAGS,
    NO_OVERRIDE,
    Composite,
    Experiment,
    InitFrom,
    InitSpec,
    Override,
    SpecError,
    Stage,
    Sweep,
    Variant,
    cli_string,
    train_flags,
)

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
"""Experiment, stage, variant and size names: they become directory names and tag values."""

# The keys each mapping of a YAML may hold, with the description an error quotes when a key is
# unknown or missing.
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
    return expand_sweep(_parse_document(_load_document(path, ()), path), size, load_include)


def load_include(path: Path, parent: Path) -> Experiment | Composite:
    """Read and check the YAML ``path`` that the composite ``parent`` includes."""
    return _parse_document(_load_document(path, (parent.resolve(),)), path)


def _parse_document(doc: dict[str, Any], path: Path) -> Experiment | Composite:
    """The experiment, or the composite when the YAML has ``include``."""
    if "include" in doc:
        return _parse_composite(doc, path)
    return _parse_experiment(doc, path)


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
    text = cli_string(value)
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
        out[key] = cli_string(value)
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
    return InitFrom(stage, tuple(match), {str(k): cli_string(v) for k, v in where_.items()})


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


def _parse_override(where: str, data: Any, *, stage_level: bool = False) -> Override:
    if data is None:
        return NO_OVERRIDE
    _check_keys(where, data, _STAGE_OVERRIDE_KEYS if stage_level else _OVERRIDE_KEYS)
    stages: dict[str, Override] = {}
    raw_stages = data.get("stages") or {}
    if not isinstance(raw_stages, dict):
        raise SpecError(f"{where}.stages: expected a mapping stage name -> {{args, grid}}")
    for name, sub in raw_stages.items():
        stages[str(name)] = _parse_override(f"{where}.stages.{name}", sub, stage_level=True)
    return Override(
        args=_parse_args(f"{where}.args", data.get("args")),
        grid=_parse_grid(f"{where}.grid", data.get("grid")),
        tags=_parse_tags(f"{where}.tags", data.get("tags")),
        resources=_parse_resources(f"{where}.resources", data.get("resources")),
        stages=stages,
    )


def _parse_sizes(where: str, data: Any) -> dict[str, Override] | None:
    if data is None:
        return None
    if not isinstance(data, dict) or not data:
        raise SpecError(f"{where}: expected a non-empty mapping size name -> overrides")
    return {
        _require_name(k, f"{where} key"): _parse_override(f"{where}.{k}", v)
        for k, v in data.items()
    }


def _parse_experiment(doc: dict[str, Any], path: Path) -> Experiment:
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
    stages: list[Stage] = []
    for i, raw in enumerate(raw_stages):
        swhere = f"{where}: stages[{i}]"
        _check_keys(swhere, raw, _STAGE_KEYS, required=("name",))
        sname = _require_name(raw["name"], f"{swhere}.name")
        if any(s.name == sname for s in stages):
            raise SpecError(f"{swhere}: duplicate stage name {sname!r}")
        swhere = f"{where}: stage {sname!r}"
        variants: list[Variant] = []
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
                    Variant(
                        name=vname,
                        args=_parse_args(f"{vwhere}.args", rv.get("args")),
                        tags=_parse_tags(f"{vwhere}.tags", rv.get("tags")),
                        has_init="init_from" in rv,
                        init=_parse_init(f"{vwhere}.init_from", rv.get("init_from")),
                    )
                )
        stages.append(
            Stage(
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
    return Experiment(
        name=name,
        program=program,
        env={k: cli_string(v) for k, v in env.items()},
        base=base,
        stages=tuple(stages),
        sizes=sizes,
        source=path,
    )


def _parse_composite(doc: dict[str, Any], path: Path) -> Composite:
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
    return Composite(
        name=name,
        includes=tuple(path.parent / p for p in includes),
        base=base,
        sizes=_parse_sizes(f"{where}: sizes", doc.get("sizes")),
        source=path,
    )
