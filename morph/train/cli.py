"""The command line of ``python -m morph.train``: its flags, turning them into a
:class:`~morph.config.TrainConfig`, and running (or resuming) the run they describe.

Every flag of a :class:`~morph.config.TrainConfig` field is generated from the field
(:func:`morph.cli.add_config_flags`); the rest are options of the invocation (``--run-dir``,
``--resume``, ``--set``, ``--tag``, ...). This module imports neither torch nor the training loop
until a run starts, so ``--help`` is quick.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from morph.cli import HelpFormatter, add_config_flags, config_values, given_dests
from morph.config import RunLayout, TrainConfig
from morph.recipes import RECIPES
from morph.run_dir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    check_mirrors,
    temporary_files,
)
from morph.run_lock import RUN_IN_USE_EXIT_CODE, RunInUse, RunLock

if TYPE_CHECKING:
    from morph.train.loop import Trainer

UPDATES_PER_STEP_DEFAULT: float = 1.0
"""``SACConfig.updates_per_step``'s default, as ``--help`` states it without importing the SAC
package (and so torch); ``tests/test_cli_help.py`` checks that the two agree."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface: a flag per :class:`TrainConfig` field (its ``help`` and
    default come from the field), plus the options of the invocation itself."""
    p = argparse.ArgumentParser(
        prog="python -m morph.train",
        description=__doc__.split("\n\n")[0],
        formatter_class=HelpFormatter,
    )
    add_config_flags(p, TrainConfig)
    p.add_argument(
        "--run-dir",
        type=Path,
        default=None,
        help="the run directory (default: runs/<backbone>-s<seed>-<time>)",
    )
    p.add_argument(
        "--updates-per-step",
        type=float,
        default=None,
        help="gradient updates per arm-step (default: the recipe's; "
        + ", ".join(
            f"{name} {r.sac.get('updates_per_step', UPDATES_PER_STEP_DEFAULT)}"
            for name, r in RECIPES.items()
        )
        + ")",
    )
    p.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="torch.compile the SAC update (sac.compile); default: auto, on for backbones that "
        "gain from it (gru, transformer, and the gnn where its shapes are static: its default "
        f"preset) in CPU runs of at least {AUTO_COMPILE_MIN_STEPS} steps when a C++ "
        "compiler is found, off otherwise",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field of the SAC config (morph/sac/config.py) or of the backbone's "
        "preset: sac.FIELD=V or backbone.FIELD=V (repeatable; default: none)",
    )
    p.add_argument(
        "--tag",
        dest="tags",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="label stored in config.json (repeatable; default: none)",
    )
    p.add_argument(
        "--resume", action="store_true", help="continue the run in --run-dir from its checkpoint"
    )
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch CPU threads (1 is fastest for these small networks; 0: torch's default)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Turn parsed arguments into a :class:`TrainConfig` (with clear errors)."""
    values = config_values(args, TrainConfig)
    total_steps = values.get("total_steps", TrainConfig.total_steps)
    sac_over: list[str] = []
    bb_over: list[str] = []
    derived: list[tuple[str, str]] = []
    for item in args.overrides:
        scope, dot, rest = item.partition(".")
        if not dot or scope not in ("sac", "backbone"):
            raise ValueError(f"--set {item!r}: expected sac.FIELD=VALUE or backbone.FIELD=VALUE")
        (sac_over if scope == "sac" else bb_over).append(rest)
    if args.updates_per_step is not None:
        sac_over.append(f"updates_per_step={args.updates_per_step}")
    explicit = [o for o in sac_over if o.partition("=")[0].strip() == "compile"]
    if args.compile is not None:
        if explicit:
            raise ValueError(
                f"--compile/--no-compile and --set sac.{explicit[0]}: give one of them"
            )
        sac_over.append(f"compile={str(args.compile).lower()}")
    elif not explicit:
        crossq = any(
            o.partition("=")[0].strip() == "critic_mode" and "crossq" in o for o in sac_over
        )  # (CrossQ's update is not compiled)
        if not crossq and auto_compile(values["backbone"], total_steps, values["device"]):
            # Recorded in the run's config, so that a resumed or extended run keeps the decision.
            derived.append(("sac.compile", "true"))
            if not any(o.partition("=")[0].strip() == "fused" for o in sac_over):
                # the whole step one compiled graph (morph/sac/fused.py): the same update, for
                # networks without buffers (batch renormalisation keeps running statistics)
                derived.append(("sac.fused", "true"))
    tags = []
    for item in args.tags:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"--tag {item!r}: expected KEY=VALUE")
        tags.append((key, value))
    init_from = values["init_from"]
    if init_from is not None and Path(init_from).is_dir():
        init_from = str(Path(init_from) / CHECKPOINT_FILE)
    values.update(init_from=init_from, total_steps=total_steps)
    values.setdefault("eval_at_start", init_from is not None)
    config = TrainConfig(
        **values,
        sac_overrides=tuple(sac_over),
        backbone_overrides=tuple(bb_over),
        tags=tuple(sorted(tags)),
        derived=tuple(derived),
    )
    if derived:
        kept = _compilable(config, derived)
        if kept != derived:
            config = dataclasses.replace(config, derived=tuple(kept))
    return config


def check_args(argv: list[str], parser: argparse.ArgumentParser | None = None) -> None:
    """Check the arguments of a ``morph.train`` run as a run would before it starts, without
    starting it (a ValueError saying what is wrong): the flags, the backbone and its preset, the
    ``--set`` overrides, the recipe and the training and evaluation arms. What needs files
    (``--init-from``, a ``--resume``'s run directory) is left to the run. ``python -m
    morph.sweep`` checks every run of a sweep this way before it runs any."""
    parser = parser or build_parser()
    parser.exit_on_error = False
    try:
        args = parser.parse_args(argv)
    except argparse.ArgumentError as err:
        raise ValueError(str(err)) from None
    _check_invocation(args)
    config = config_from_args(args)
    config.backbone_config()
    config.sac_config()
    RunLayout.from_config(config)


def _check_invocation(args: argparse.Namespace) -> None:
    """The options of the invocation that no config field checks."""
    if args.threads < 0:
        raise ValueError(f"--threads must be >= 0 (0: torch's default); got {args.threads}")


def _compilable(config: TrainConfig, derived: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """The automatic ``derived`` choices that the run's networks allow: no compile where their
    shapes depend on the data (a backbone config whose ``static_shapes`` is False: the graph
    breaks and recompiles, slower than eager), no fused step where the critics keep running
    statistics (batch renormalisation, which it refuses). All of them where the backbone config
    does not resolve (the Trainer reports why)."""
    try:
        networks = config.backbone_config()
    except ValueError:
        return derived
    if not getattr(networks, "static_shapes", True):
        return [d for d in derived if d[0] not in ("sac.compile", "sac.fused")]
    if getattr(networks, "critic_batch_renorm", False):
        return [d for d in derived if d[0] != "sac.fused"]
    return derived


AUTO_COMPILE_MIN_STEPS: int = 20_000
"""Shortest run that ``--compile`` auto compiles: compiling costs a one-off delay, which the
cheaper updates repay within this many steps even with an empty inductor cache
(``docs/benchmarks.md``, "Training throughput")."""


def cxx_compiler() -> str | None:
    """The C++ compiler torch.compile's CPU backend would use (``$CXX``, else ``g++``, ``c++`` or
    ``clang++`` on the PATH), or None."""
    names = [os.environ["CXX"]] if os.environ.get("CXX") else ["g++", "c++", "clang++"]
    for name in names:
        found = shutil.which(name)
        if found:
            return found
    return None


def auto_compile(backbone: str, total_steps: int, device: str) -> bool:
    """Whether a run compiles its update when neither ``--compile`` nor ``--no-compile`` (nor
    ``--set sac.compile=...``) is given: for a backbone whose class sets ``compile_by_default``,
    on the CPU (where the gain was measured), for runs of at least :data:`AUTO_COMPILE_MIN_STEPS`
    steps, on Linux or macOS with a C++ compiler (:func:`cxx_compiler`)."""
    from morph.backbones import get_backbone  # (imports torch)

    try:
        by_default = get_backbone(backbone).compile_by_default
    except ValueError:
        return False  # an unknown backbone: the Trainer reports it
    return (
        by_default
        and device == "cpu"
        and total_steps >= AUTO_COMPILE_MIN_STEPS
        and sys.platform in ("linux", "darwin")
        and cxx_compiler() is not None
    )


def _default_run_dir(config: TrainConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{config.backbone}-s{config.seed}-{stamp}"


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.train``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.resume and args.run_dir is None:
        parser.error("--resume needs --run-dir")
    try:
        _check_invocation(args)
    except ValueError as err:
        parser.error(str(err))
    import torch  # (here, not at the top: --help and the sweep's flag reading stay light)

    from morph.evaluation import format_table
    from morph.signals import exit_code
    from morph.train.loop import Stopped, Trainer
    from morph.train.resume import resumed_config

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    try:
        if args.resume:
            run_dir = args.run_dir
            if not run_dir.is_dir():
                raise FileNotFoundError(f"{run_dir} is not a run directory: nothing to resume")
            given, fields = _resume_flags(parser, argv, args)
            with RunLock(run_dir):
                config = resumed_config(args, run_dir, given, fields)
                if config is None:
                    print(f"{run_dir} has already finished ({DONE_FILE} exists)")
                    return 0
                _remove_temporaries(run_dir)
                trainer = Trainer(config, run_dir, progress=not args.no_progress)
                _print_warnings(trainer)
                results = trainer.run(resume=True)
        else:
            config = config_from_args(args)
            run_dir = args.run_dir or _default_run_dir(config)
            if run_dir.exists() and not run_dir.is_dir():
                raise ValueError(f"--run-dir {run_dir} is a file; expected a directory")
            trainer = Trainer(config, run_dir, progress=not args.no_progress)
            # (a missing --wandb package is refused before the run directory is made)
            check_mirrors(tensorboard=config.tensorboard, wandb=config.wandb)
            run_dir.mkdir(parents=True, exist_ok=True)
            with RunLock(run_dir):
                if (run_dir / CONFIG_FILE).exists():
                    raise ValueError(
                        f"{run_dir} already holds a run; pass --resume to continue it, or "
                        "choose another --run-dir"
                    )
                _remove_temporaries(run_dir)
                _print_warnings(trainer)
                results = trainer.run()
    except Stopped as stopped:
        name = signal.Signals(stopped.signum).name
        print(
            f"morph.train: stopped by {name} at step {stopped.step:,} of {stopped.total_steps:,}; "
            f"the checkpoint is written: resume with python -m morph.train --resume --run-dir "
            f"{run_dir}",
            file=sys.stderr,
            flush=True,
        )
        return exit_code(stopped.signum)
    except KeyboardInterrupt:  # a second Ctrl-C while the first was being handled
        print(
            "morph.train: stopped at once; the last periodic checkpoint holds the run "
            "(--resume continues from it)",
            file=sys.stderr,
        )
        return exit_code(signal.SIGINT)
    except RunInUse as err:
        print(f"morph.train: {err}; skipped", file=sys.stderr)
        return RUN_IN_USE_EXIT_CODE
    except (ValueError, OSError) as err:
        print(f"morph.train: error: {err}", file=sys.stderr)
        return 2
    print(f"\nFinal evaluation ({config.final_eval_episodes} episodes per morphology, seeds 0..):")
    print(format_table(results))
    print(f"run directory: {run_dir}")
    return 0


_INVOCATION_DESTS = frozenset({"resume", "run_dir", "threads", "no_progress"})
"""Flags of the invocation itself, which a resumed run may be given freely."""

_OVERRIDE_DESTS = frozenset({"overrides", "updates_per_step", "compile"})
"""Flags that become ``--set`` overrides (``sac_overrides``, ``backbone_overrides``)."""


def _resume_flags(
    parser: argparse.ArgumentParser, argv: list[str] | None, args: argparse.Namespace
) -> tuple[TrainConfig | None, set[str]]:
    """The config a ``--resume`` command line's flags describe, and the config fields they set
    (None and no fields when it gives only ``--run-dir``, ``--total-steps`` and the options of
    the invocation); their values are checked as for a new run."""
    dests = given_dests(parser, sys.argv[1:] if argv is None else argv) - _INVOCATION_DESTS
    fields = {d for d in dests if d in TrainConfig.__dataclass_fields__}
    if dests & _OVERRIDE_DESTS:
        fields |= {"sac_overrides", "backbone_overrides"}
    if "tags" in dests:
        fields.add("tags")
    if not fields - {"total_steps"}:
        return None, set()
    return config_from_args(args), fields


def _print_warnings(trainer: Trainer) -> None:
    """Print :func:`morph.train.loop.run_warnings` to stderr (``done.json`` records them too)."""
    from morph.train.loop import run_warnings

    for warning in run_warnings(trainer.config, trainer.sac_config, trainer.layout.num_envs):
        print(f"morph.train: WARNING: {warning}", file=sys.stderr, flush=True)


def _remove_temporaries(run_dir: Path) -> None:
    """Delete the temporary files of writes a killed run left (holding the run's lock)."""
    found = temporary_files(run_dir)
    size = sum(p.stat().st_size for p in found)
    for path in found:
        path.unlink(missing_ok=True)
    if found:
        print(
            f"morph.train: removed {len(found)} temporary file(s) ({size / 1e6:.1f} MB) left "
            f"in {run_dir} by an interrupted write: {', '.join(p.name for p in found)}",
            flush=True,
        )
