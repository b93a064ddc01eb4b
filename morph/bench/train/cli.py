"""Benchmark: training throughput of morph's SAC beside Stable-Baselines3 SAC, on equal work.

Run ``python -m morph.bench train`` (``--help`` for every option)::

    --steps 1500 --learning-starts 1000     env steps per run; the first 1000 are random warm-up
    --backbones mlp,gru,gnn,transformer     morph rows (each backbone's "default" preset; the mlp
                                            without its critic LayerNorm: SB3's network)
    --sb3 / --no-sb3                        the Stable-Baselines3 row (skipped, with a message,
                                            when stable-baselines3 is not installed)
    --arms 4,8                              extra morph `mlp` rows with K arms stepped together
    --bf16                                  extra rows with SACConfig.matmul_precision="medium"
    --compile                               extra rows with SACConfig.compile=True (and with
                                            both, given both flags)
    --fused                                 extra rows with SACConfig.fused=True, compiled (and
                                            in bf16 too, with --bf16)
    --repeats 3 --threads 1 --device cpu --json PATH
    --scaling                               env steps/s as N grows and as morphologies mix
    --memory                                peak RSS of a default training run, bytes/transition

Equal work: every row trains on the same env (``env4``, a 3-link arm) with the same batch (256),
one gradient update per env step, the same number of steps and the same warm-up; SB3 and morph's
``mlp`` use the same network (two hidden layers of 256), Adam at 3e-4, a learned temperature with
target entropy -3, gamma 0.99, tau 0.005. SB3 runs ``SAC("MlpPolicy", gymnasium.make(
"morph/PlanarReacher-v0", morphology="env4"))``; morph runs its real training loop,
:class:`morph.train.Trainer` (a short run in a temporary directory), whose loop sections (env,
act, buffer add, buffer sample, update: :mod:`morph.hooks`) and whose agent's update sections are
timed by one :class:`morph.bench.timing.SectionTimer`, through the trainer's hooks
(:mod:`morph.bench.train.morph_rows`). Rows with K arms make K updates per vector step (one per
arm-step): the same work per transition.

Printed per row: env steps/s after the first update (the median over the repeats; the rows of one
repeat run back to back, so SB3 and morph share the machine's load), the ratio to SB3, and for
morph the time per env step split into env, act, buffer add, buffer sample and the update's
sections (critic and actor, or the fused step; temperature, target update, rest of the
update), beside a floor: the bare forward+backward time of the same networks at the same batch (actor fwd+bwd + 2 x critic fwd+bwd,
:func:`morph.bench.backbones.bench_case`), and the wall time of the first update (which includes
``torch.compile``'s compilation in ``--compile`` rows). Per backbone, the GEMM floor of one update
(:func:`morph.bench.train.floors.update_gemm_floor_ms`, :mod:`morph.bench.gemm`: its matrix
products alone, timed in float32, in bfloat16 and each in its faster dtype) and the update time
that 3x SB3's env steps/s would leave. The load average is printed before, after each run and at
the end: other jobs on the machine slow runs down by different amounts, so compare rows of one
invocation.

``--scaling`` adds env steps/s per backbone for one arm of N = 2, 4, 8, 16 links
(:data:`morph.bench.train.cases.SCALING_LINKS`) and for K = 4 arms drawn from 1, 2 or 4 distinct
morphologies (:data:`morph.bench.train.cases.SCALING_MIXES`). ``--memory`` runs
:func:`morph.bench.train.memory.memory_child` in a fresh process: the peak RSS of a default
training run and the replay buffer's bytes per transition.

This module is the command line; the parts it runs are the other modules of
:mod:`morph.bench.train`.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch

from morph.backbones import BACKBONES
from morph.bench import output_path_error
from morph.bench.train.cases import BATCH_SIZE, BENCH_ENV
from morph.bench.train.machine import load_average, machine_info
from morph.bench.train.memory import memory
from morph.bench.train.report import print_memory, print_scaling, print_throughput
from morph.bench.train.sb3_rows import sb3_available
from morph.bench.train.tables import scaling, throughput
from morph.cli import HelpFormatter
from morph.sac.config import MATMUL_PRECISIONS, SACConfig


def _csv(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    def parse(text: str) -> list[Any]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError("expected a comma-separated list")
        try:
            return [kind(t) for t in items]
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def _backbone(row: str) -> str:
    """A ``--backbones`` item, checked: ``NAME`` or ``NAME:FIELD=VALUE[:...]`` (a variant)."""
    name, *overrides = row.split(":")
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; registered: {', '.join(sorted(BACKBONES))}")
    if overrides:
        from morph.backbones import resolve_preset

        resolve_preset(name, overrides=overrides)  # a bad field fails here
    return row


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.bench train",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument("--steps", type=int, default=1500, help="env steps per run (all arms)")
    p.add_argument("--learning-starts", type=int, default=1000, help="random warm-up steps")
    p.add_argument(
        "--backbones",
        type=_csv(_backbone),
        default=list(BACKBONES),
        help="morph rows, comma-separated: NAME, or NAME:FIELD=VALUE[:FIELD=VALUE] for a variant "
        f"of its default preset, e.g. gnn:graph=sparse (default: {','.join(BACKBONES)})",
    )
    p.add_argument("--sb3", action=argparse.BooleanOptionalAction, default=True, help="SB3 row")
    p.add_argument(
        "--arms",
        type=_csv(int),
        default=[4, 8],
        help="extra mlp rows with K arms, comma-separated (default: 4,8)",
    )
    p.add_argument("--bf16", action="store_true", help="extra rows with matmul_precision=medium")
    p.add_argument("--compile", action="store_true", help="extra rows with SACConfig.compile")
    p.add_argument(
        "--fused",
        action="store_true",
        help="extra rows with SACConfig.fused and compile: the whole step one compiled graph",
    )
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats (medians reported)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (0: keep)")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--seed", type=int, default=0, help="seed of every run")
    p.add_argument(
        "--no-throughput", dest="throughput", action="store_false", help="skip the main table"
    )
    p.add_argument("--scaling", action="store_true", help="also the scaling tables")
    p.add_argument("--scaling-steps", type=int, default=100, help="timed steps per scaling run")
    p.add_argument(
        "--scaling-learning-starts",
        type=int,
        default=300,
        help="random warm-up steps of each scaling run",
    )
    p.add_argument("--memory", action="store_true", help="also the memory probe")
    p.add_argument("--memory-steps", type=int, default=200, help="steps with updates in the probe")
    p.add_argument(
        "--json", type=Path, default=None, help="write every result here (default: none)"
    )
    return p


def _check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    for name in ("steps", "repeats", "scaling_steps"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}")
    if args.learning_starts < BATCH_SIZE or args.scaling_learning_starts < BATCH_SIZE:
        p.error(f"--learning-starts must be >= the batch size {BATCH_SIZE} (no burst of updates)")
    if args.steps <= args.learning_starts:
        p.error(f"--steps ({args.steps}) must exceed --learning-starts ({args.learning_starts})")
    if any(k < 1 for k in args.arms):
        p.error(f"--arms must be positive ints; got {args.arms}")
    if args.threads < 0:
        p.error(f"--threads must be >= 0; got {args.threads}")
    if args.device not in ("cpu", "cuda") and not args.device.startswith("cuda:"):
        p.error(f"--device must be cpu or cuda[:N]; got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        p.error("--device cuda was asked for but torch.cuda.is_available() is False")
    if args.json is not None and (problem := output_path_error(args.json)):
        p.error(f"--json: {problem}")
    assert "medium" in MATMUL_PRECISIONS and SACConfig().matmul_precision in MATMUL_PRECISIONS


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit status."""
    p = build_parser()
    args = p.parse_args(argv)
    _check_args(p, args)
    if args.sb3 and args.throughput and not sb3_available():
        print(
            "stable-baselines3 is not installed: skipping the SB3 row "
            '(pip install -e ".[bench]" to add it)'
        )
        args.sb3 = False
    if args.threads:
        torch.set_num_threads(args.threads)
    info = machine_info()
    print(
        f"morph.bench train: {info['cpu']} ({info['cpu_count']} cores; {info['cpu_flags']}), "
        f"torch {info['torch']}, {torch.get_num_threads()} threads, device {args.device}, "
        f"commit {info['git_commit']}, {info['date']}, load average {load_average()[0]:.2f}"
    )
    print(
        f"env {BENCH_ENV}, batch {BATCH_SIZE}, 1 update per env step, {args.steps} steps of which "
        f"{args.learning_starts} warm-up, {args.repeats} interleaved repeats"
    )
    out: dict[str, Any] = {"machine": info, "args": _jsonable(vars(args))}
    if args.throughput:
        out["throughput"] = throughput(args)
        print_throughput(out["throughput"])
    if args.scaling:
        out["scaling"] = scaling(args)
        print_scaling(out["scaling"])
    if args.memory:
        out["memory"] = memory(args)
        print_memory(out["memory"])
    out["load_average_end"] = load_average()
    print(f"\nload average at the end: {out['load_average_end'][0]:.2f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
    return 0


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in values.items()}
