"""Benchmark: the time of one SAC update and one act of the agent, on synthetic batches.

Run ``python -m morph.bench update`` (``--help`` for every option), e.g.::

    python -m morph.bench update --backbone gru --preset default --batch-size 256 --n-max 4

It isolates :class:`morph.sac.SACAgent` from the env and the replay buffer (``python -m
morph.bench train`` times the whole training loop): the agent is updated on a random batch in the
padded layout, with link counts uniform in ``1..n_max``, ``--warmup`` times untimed and then
``--repeats`` times timed; likewise ``act`` on ``--num-envs`` observations. Prints one line per
measurement: the median and the interquartile range of the timed calls. Nothing here runs at
import time.

``--compare CASE ...`` times several agents in one process instead, on the same batch, in
``--rounds`` interleaved rounds of ``--repeats`` updates each (so that a load change on a shared
machine hits every case alike), and prints each case's median and its ratio to the first case::

    python -m morph.bench update --n-max 3 --threads 1 --compare gru gnn gnn:smp \
        transformer,layers=1 gru,compile gru,compile,fused

A CASE is ``backbone[:preset]`` followed by comma-separated ``FIELD=VALUE`` overrides of the
preset, ``compile`` for a compiled update and ``fused`` for the whole step as one function
(``SACConfig.fused``; one compiled graph with ``compile``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import torch

from morph.backbones import BACKBONES, resolve_preset
from morph.backbones.base import BackboneSpec
from morph.bench.shared_graphs import fused_graph_warning
from morph.buffer import Batch
from morph.cli import HelpFormatter
from morph.layout import GLOBAL_DIM, TOKEN_DIM
from morph.sac.agent import SACAgent
from morph.sac.config import ALPHA_MODES, SACConfig


def synthetic_batch(
    batch_size: int,
    n_max: int,
    *,
    seed: int = 0,
    device: torch.device | str = "cpu",
    min_links: int = 1,
    max_links: int | None = None,
) -> Batch:
    """A random :class:`Batch` with link counts uniform in ``min_links..max_links`` (``n_max``
    when None; real links first)."""
    gen = torch.Generator().manual_seed(seed)
    top = n_max if max_links is None else max_links
    n_links = torch.randint(min_links, top + 1, (batch_size,), generator=gen)  # [B]
    mask = torch.arange(n_max)[None, :] < n_links[:, None]  # [B, N]
    zero = torch.tensor(0.0)
    tokens = torch.where(
        mask[..., None], torch.randn(batch_size, n_max, TOKEN_DIM, generator=gen), zero
    )
    nxt = torch.where(
        mask[..., None], torch.randn(batch_size, n_max, TOKEN_DIM, generator=gen), zero
    )
    actions = torch.where(mask, torch.rand(batch_size, n_max, generator=gen) * 2 - 1, zero)
    batch = Batch(
        tokens=tokens,  # [B, N, F]
        mask=mask,  # [B, N]
        globals=torch.rand(batch_size, GLOBAL_DIM, generator=gen),  # [B, G]
        actions=actions,  # [B, N]
        reward=torch.randn(batch_size, generator=gen),  # [B]
        next_tokens=nxt,  # [B, N, F]
        next_globals=torch.rand(batch_size, GLOBAL_DIM, generator=gen),  # [B, G]
        terminated=torch.rand(batch_size, generator=gen) < 0.05,  # [B]
        truncated=torch.rand(batch_size, generator=gen) < 0.05,  # [B]
        group=n_links - 1,  # [B]
    )
    return batch.to(device)


def time_calls(
    fn: Callable[[], object], *, warmup: int, repeats: int, device: torch.device
) -> list[float]:
    """Seconds per call of ``fn`` (synchronising CUDA around each call)."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        start = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        times.append(time.perf_counter() - start)
    return times


def _summary(name: str, times: list[float]) -> str:
    q1, med, q3 = np.percentile(np.asarray(times) * 1e3, [25, 50, 75])
    return f"{name}: median {med:.2f} ms (IQR {q1:.2f}-{q3:.2f} ms, n={len(times)})"


def build_agent(
    args: argparse.Namespace,
    backbone: str,
    preset: str,
    overrides: Sequence[str],
    compile_: bool,
    fused: bool = False,
) -> SACAgent:
    """The agent of one measurement: ``backbone``'s ``preset`` with ``overrides``, at the batch
    size, link count, temperature mode and device of ``args``."""
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=args.n_max)
    config = SACConfig(
        batch_size=args.batch_size, alpha_mode=args.alpha_mode, compile=compile_, fused=fused
    )
    return SACAgent(
        backbone, spec, resolve_preset(backbone, preset, overrides), config, num_groups=args.n_max,
        device=torch.device(args.device), seed=0,
    )  # fmt: skip


def measure(args: argparse.Namespace) -> list[str]:
    """Build the agent, time its update and its act; returns (and prints) the result lines."""
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    agent = build_agent(args, args.backbone, args.preset, args.overrides, args.compile, args.fused)
    batch = synthetic_batch(
        args.batch_size, args.n_max, device=device, min_links=args.min_links,
        max_links=args.max_links,
    )  # fmt: skip
    obs = synthetic_batch(
        args.num_envs,
        args.n_max,
        seed=1,
        device=device,
        min_links=args.min_links,
        max_links=args.max_links,
    )
    counts = agent.parameter_counts()
    lines = [
        f"{args.backbone}/{args.preset}{''.join(' ' + o for o in args.overrides)}"
        f"{' compiled' if args.compile else ''}{' fused' if args.fused else ''} on {device} ({torch.get_num_threads()} threads), "
        f"batch {args.batch_size}, n_max {args.n_max}, links {args.min_links}-{args.max_links or args.n_max}, "
        f"actor {counts['actor']} / critic "
        f"{counts['critic']} parameters"
    ]
    update = time_calls(
        lambda: agent.update(batch), warmup=args.warmup, repeats=args.repeats, device=device
    )
    act = time_calls(
        lambda: agent.act(obs.tokens, obs.mask, obs.globals),
        warmup=args.warmup,
        repeats=args.repeats,
        device=device,
    )
    lines.append(_summary("update", update) + f", {1.0 / statistics.median(update):.1f} updates/s")
    lines.append(_summary(f"act (K={args.num_envs})", act))
    for line in lines:
        print(line)
    return lines


@dataclass(frozen=True)
class Case:
    """One agent of ``--compare``: a backbone preset, its overrides, compiled or not, fused or
    not."""

    backbone: str
    preset: str
    overrides: tuple[str, ...]
    compile: bool
    fused: bool = False

    def backbone_config(self) -> Any:
        """The preset with the overrides applied."""
        return resolve_preset(self.backbone, self.preset, self.overrides)

    @property
    def label(self) -> str:
        """``backbone:preset`` then the overrides, ``compile`` and ``fused``, as written on the
        command line."""
        flags = [name for name, on in (("compile", self.compile), ("fused", self.fused)) if on]
        extras = [*self.overrides, *flags]
        return ",".join([f"{self.backbone}:{self.preset}", *extras])


def parse_case(text: str) -> Case:
    """A :class:`Case` from ``backbone[:preset][,FIELD=VALUE...][,compile][,fused]``.

    Raises:
        ValueError: for an unknown backbone or preset, a token that is neither ``FIELD=VALUE``
            nor ``compile`` nor ``fused``, or an override the preset refuses.
    """
    head, *tokens = text.split(",")
    backbone, _, preset = head.partition(":")
    preset = preset or "default"
    flags = ("compile", "fused")
    bad = [t for t in tokens if t not in flags and "=" not in t]
    if bad:
        raise ValueError(
            f"case {text!r}: expected FIELD=VALUE, 'compile' or 'fused' after the backbone; got "
            f"{bad[0]!r}"
        )
    overrides = tuple(t for t in tokens if t not in flags)
    try:
        resolve_preset(backbone, preset, overrides)
    except ValueError as err:
        raise ValueError(f"case {text!r}: {err}") from None
    return Case(backbone, preset, overrides, "compile" in tokens, "fused" in tokens)


def compare(args: argparse.Namespace) -> list[str]:
    """Time the ``--compare`` cases' updates in interleaved rounds; returns (and prints) the lines."""
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    batch = synthetic_batch(
        args.batch_size, args.n_max, device=device, min_links=args.min_links,
        max_links=args.max_links,
    )  # fmt: skip
    warning = fused_graph_warning(
        [(c.label, c.backbone_config(), c.compile and c.fused) for c in args.compare]
    )
    if warning is not None:
        print(warning, file=sys.stderr)  # before the minutes of compiling
    agents = []
    for case in args.compare:
        agent = build_agent(
            args, case.backbone, case.preset, case.overrides, case.compile, case.fused
        )
        time_calls(partial(agent.update, batch), warmup=args.warmup, repeats=0, device=device)
        agents.append(agent)
    times: list[list[float]] = [[] for _ in agents]
    for _ in range(args.rounds):
        for agent, acc in zip(agents, times, strict=True):
            acc += time_calls(
                partial(agent.update, batch), warmup=0, repeats=args.repeats, device=device
            )
    lines = [
        f"update times on {device} ({torch.get_num_threads()} threads), batch {args.batch_size}, "
        f"n_max {args.n_max}, links {args.min_links}-{args.max_links or args.n_max}, {args.rounds} interleaved "
        f"rounds of {args.repeats}"
    ]
    first = statistics.median(times[0])
    for case, agent, acc in zip(args.compare, agents, times, strict=True):
        counts = agent.parameter_counts()
        lines.append(
            _summary(case.label, acc) + f", x{statistics.median(acc) / first:.2f} the first; "
            f"actor {counts['actor']} / critic {counts['critic']} parameters"
        )
    for line in lines:
        print(line)
    return lines


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.bench update",
        description=__doc__.splitlines()[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument("--backbone", default="gru", help="registered backbone name")
    p.add_argument("--preset", default="default", help="the backbone's size preset")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a field of the preset, e.g. graph=sparse for the gnn (repeatable; "
        "default: none)",
    )
    p.add_argument("--batch-size", type=int, default=256, help="transitions per update")
    p.add_argument("--n-max", type=int, default=4, help="links per arm at most (padded layout)")
    p.add_argument(
        "--min-links",
        type=int,
        default=1,
        help="fewest links of a synthetic arm: link counts are uniform in MIN_LINKS..N_MAX "
        "(--min-links N_MAX: every slot real)",
    )
    p.add_argument(
        "--max-links",
        type=int,
        default=None,
        help="most links of a synthetic arm (default: N_MAX): fewer leaves padded slots that no "
        "arm fills, as in a run whose test arms are longer than its training arms",
    )
    p.add_argument("--num-envs", type=int, default=16, help="K arms for the act() timing")
    p.add_argument(
        "--alpha-mode", default="auto-shared", choices=ALPHA_MODES, help="SACConfig.alpha_mode"
    )
    p.add_argument("--warmup", type=int, default=5, help="untimed calls before the timed ones")
    p.add_argument("--repeats", type=int, default=30, help="timed calls (median and IQR)")
    p.add_argument(
        "--threads", type=int, default=None, help="torch.set_num_threads (default: keep)"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the update (SACConfig.compile; the warm-up calls compile it)",
    )
    p.add_argument(
        "--fused",
        action="store_true",
        help="the whole step as one function (SACConfig.fused; one compiled graph with --compile)",
    )
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="CASE",
        default=None,
        help="time these agents' updates in interleaved rounds instead of --backbone's: "
        "backbone[:preset][,FIELD=VALUE...][,compile][,fused], e.g. gnn:smp or "
        "transformer,layers=1 or gru,compile,fused "
        "(default: none, time --backbone)",
    )
    p.add_argument(
        "--rounds", type=int, default=3, help="interleaved rounds of --repeats updates (--compare)"
    )
    return p


def _check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse what would fail or time nothing, with one line (before any work)."""
    if args.backbone not in BACKBONES:
        p.error(f"unknown backbone {args.backbone!r}; registered: {', '.join(sorted(BACKBONES))}")
    try:
        resolve_preset(args.backbone, args.preset, args.overrides)
    except ValueError as err:
        p.error(str(err))
    if args.compare is not None:
        try:
            args.compare = [parse_case(text) for text in args.compare]
        except ValueError as err:
            p.error(str(err))
    for name in ("batch_size", "n_max", "num_envs", "repeats", "rounds"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}")
    if args.warmup < 0:
        p.error(f"--warmup must be >= 0; got {args.warmup}")
    if not 1 <= args.min_links <= args.n_max:
        p.error(f"--min-links must lie in [1, --n-max={args.n_max}]; got {args.min_links}")
    if args.max_links is not None and not args.min_links <= args.max_links <= args.n_max:
        p.error(
            f"--max-links must lie in [--min-links={args.min_links}, --n-max={args.n_max}]; "
            f"got {args.max_links}"
        )
    if args.threads is not None and args.threads < 1:
        p.error(f"--threads must be >= 1; got {args.threads}")
    if args.device not in ("cpu", "cuda") and not args.device.startswith("cuda:"):
        p.error(f"--device must be cpu or cuda[:N]; got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        p.error("--device cuda was asked for but torch.cuda.is_available() is False")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark (``python -m morph.bench update``); returns the exit status."""
    p = build_parser()
    args = p.parse_args(argv)
    _check_args(p, args)
    if args.compare is not None:
        compare(args)
    else:
        measure(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
