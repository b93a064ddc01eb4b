"""Resuming and extending a run from its directory (``--resume``, ``--resume --total-steps N``).

A resumed run is rebuilt from its ``config.json`` and continues from its checkpoint; a
``metrics.csv`` that lacks rows logged before that checkpoint (deleted, truncated) is refused, not
continued. An extension rewrites ``config.json`` with the larger budget.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Collection
from pathlib import Path
from typing import Any

from morph.atomic import atomic_write_json
from morph.checkpoint import load_checkpoint
from morph.config import RunLayout, TrainConfig
from morph.run_dir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    METRICS_FILE,
    curve_gaps,
    metric_steps,
    read_json,
)


def check_metrics_cover(path: Path, step: int, max_gap: int) -> None:
    """Refuse to resume at ``step`` when ``metrics.csv`` lacks rows the run logged before it.

    A deleted or truncated file would otherwise go on from the checkpoint's step and leave the
    run's curve silently partial. ``max_gap`` is the longest span a complete file has without a
    row (:func:`morph.run_dir.curve_gaps`).
    """
    gaps = curve_gaps(metric_steps(path), step, max_gap)
    if not gaps:
        return
    a, b = gaps[0]
    what = f"has no rows between steps {a} and {b}" if path.exists() else "does not exist"
    raise ValueError(
        f"cannot resume: {path} {what}, but the checkpoint is at step {step} (the metrics were "
        "deleted or truncated); restore that file, or start the run again in a new --run-dir"
    )


def extend(
    run_dir: Path, config: TrainConfig, saved: dict[str, Any], total_steps: int
) -> TrainConfig:
    """The config of ``run_dir`` with a larger ``total_steps``, written back to its config.json.

    The continuation is the run it would have been with that budget from the start: the
    evaluations draw nothing from the training RNGs, and the replay buffer, which a run sizes to
    ``min(sac.buffer_size, total_steps)``, grows without reordering. What differs: the old final
    evaluation's rows stay in ``metrics.csv`` at the old last step.
    """
    if total_steps < config.total_steps:
        raise ValueError(
            f"--total-steps {total_steps} is below the run's {config.total_steps}: a run can be "
            "extended, not shortened"
        )
    extended = dataclasses.replace(config, total_steps=total_steps)
    atomic_write_json(
        run_dir / CONFIG_FILE,
        {
            **saved,
            **extended.to_json(),
            "extended_from": [*saved.get("extended_from", []), config.total_steps],
        },
    )
    (run_dir / DONE_FILE).unlink(missing_ok=True)
    print(f"morph.train: extending {run_dir} from {config.total_steps} to {total_steps} steps")
    return extended


RESUME_MAY_CHANGE: frozenset[str] = frozenset({"total_steps", "init_from"})
"""Fields a ``--resume`` command line may give other values for: ``total_steps`` extends the run;
``init_from``'s path only matters at a run's start (a resumed run continues from its checkpoint,
and a sweep passes another path to the same pretraining once it was restored or moved), though
a scratch run cannot become a fine-tune or the other way round."""


def check_resume_flags(
    run_config: TrainConfig, given: TrainConfig, fields: Collection[str], config_path: Path
) -> None:
    """Refuse a ``--resume`` command line that sets one of ``fields`` (the config fields its
    flags set) to another value than the run's ``config.json``: the run continues as it started,
    so such a flag would be ignored. The same values pass (a sweep resumes a run with the flags
    it started it with). Overrides compare as the configs they resolve to (``--set
    sac.gamma=.98`` is ``sac.gamma=0.98``; ``--updates-per-step 2`` is ``--set
    sac.updates_per_step=2``), on the fields the command line names (so ``--compile`` is
    compared with the run's recorded decision, automatic or not, only when it is given); tags as
    the labels they leave."""
    differ: list[str] = []
    plain = set(fields) - RESUME_MAY_CHANGE - {"sac_overrides", "backbone_overrides", "tags"}
    for name in sorted(plain):
        if getattr(given, name) != getattr(run_config, name):
            differ.append(
                f"{name}={getattr(given, name)!r} (the run's: {getattr(run_config, name)!r})"
            )
    if "init_from" in fields and (given.init_from is None) != (run_config.init_from is None):
        started = "from scratch" if run_config.init_from is None else "as a fine-tune"
        differ.append(f"init_from={given.init_from!r} (the run started {started})")
    if "tags" in fields and dict(given.tags) != dict(run_config.tags):
        differ.append(f"tags={dict(given.tags)} (the run's: {dict(run_config.tags)})")
    if "sac_overrides" in fields:
        named = _named(given.sac_overrides)
        mine, theirs = (dataclasses.asdict(c.sac_config()) for c in (given, run_config))
        differ += _differing("sac", named, mine, theirs)
    if "backbone_overrides" in fields:
        named = _named(given.backbone_overrides)
        mine, theirs = (dataclasses.asdict(c.backbone_config()) for c in (given, run_config))
        differ += _differing("backbone", named, mine, theirs)
    if differ:
        raise ValueError(
            f"--resume continues the run as {config_path} describes it, and these flags give "
            f"other values: {'; '.join(differ)}. Drop them (--total-steps may change, to extend "
            "the run), or start a new run in another --run-dir"
        )


def _named(overrides: Collection[str]) -> set[str]:
    """The fields ``FIELD=VALUE`` overrides name."""
    return {o.partition("=")[0].strip() for o in overrides}


def _differing(
    scope: str, named: Collection[str], given: dict[str, Any], run: dict[str, Any]
) -> list[str]:
    """``scope.FIELD=given (the run's: value)`` for every ``named`` field whose resolved values
    differ (a field the command line does not name is the run's, whatever it is)."""
    return [
        f"{scope}.{k}={given.get(k)!r} (the run's: {run.get(k)!r})"
        for k in sorted(named)
        if given.get(k) != run.get(k)
    ]


def resumed_config(
    args: argparse.Namespace,
    run_dir: Path,
    given: TrainConfig | None = None,
    fields: Collection[str] = (),
) -> TrainConfig | None:
    """The config of the run in ``run_dir`` (extended to ``--total-steps``), or None when it has
    finished; call it holding the run's lock. ``given`` is the config the command line's flags
    describe and ``fields`` the fields those flags set (:func:`check_resume_flags`)."""
    config_path = run_dir / CONFIG_FILE
    saved = read_json(config_path)
    names = set(TrainConfig.__dataclass_fields__)
    try:
        config = TrainConfig.from_json({k: v for k, v in saved.items() if k in names})
    except ValueError as err:
        raise ValueError(f"{config_path}: {err}") from None
    if given is not None:
        check_resume_flags(config, given, fields, config_path)
    checkpoint = run_dir / CHECKPOINT_FILE
    if not checkpoint.exists():
        raise ValueError(f"{run_dir} has no {CHECKPOINT_FILE} to resume from")
    extending = args.total_steps is not None and args.total_steps != config.total_steps
    if (run_dir / DONE_FILE).exists() and not extending:
        return None
    ckpt = load_checkpoint(checkpoint, expected_backbone=config.backbone, mmap=True)
    step = int(ckpt["step"])
    num_envs = RunLayout.from_config(config).num_envs
    check_metrics_cover(run_dir / METRICS_FILE, step, config.log_every + num_envs)
    if extending:
        config = extend(run_dir, config, saved, args.total_steps)
    return with_recorded_networks(config, (ckpt.get("agent") or {}).get("backbone_config"))


def with_recorded_networks(config: TrainConfig, recorded: object) -> TrainConfig:
    """``config`` resolving to the networks a run was built with (``recorded``, the checkpoint's
    backbone config): a derived ``backbone.FIELD`` value for every field where today's preset
    differs (a preset changed since the run began), so the run resumes as it ran. ``config.json``
    keeps what the run was started with (the analysis groups by it); the checkpoint's and the
    exported weights' ``train_config`` record the pins."""
    from morph.sac.state import upgrade_backbone_config  # (imports torch)

    if not isinstance(recorded, dict):
        return config
    try:
        today = config.backbone_config()
    except ValueError:
        return config  # the Trainer reports why
    upgraded = upgrade_backbone_config(recorded, type(today)) or {}
    now = dataclasses.asdict(today)
    pins = [(k, v) for k, v in upgraded.items() if k in now and now[k] != v]
    if not pins:
        return config
    print(
        "morph.train: resuming with the networks the run was built with ("
        + ", ".join(f"{k}={v}" for k, v in pins)
        + f"; the {config.backbone} preset {config.preset!r} has changed since)"
    )
    derived = tuple((f"backbone.{k}", yaml_scalar(v)) for k, v in pins)
    return dataclasses.replace(config, derived=(*config.derived, *derived))


def yaml_scalar(value: object) -> str:
    """``value`` as a ``--set`` value that :func:`yaml.safe_load` reads back as the same value
    (``1e-05`` would read as a string, ``1.0e-05`` does not)."""
    import yaml

    return str(yaml.safe_dump(value, default_flow_style=True)).removesuffix("...\n").strip()
