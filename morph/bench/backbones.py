"""Benchmark: parameter counts and forward+backward time of the backbones' actors and critics.

Run ``python -m morph.bench.backbones`` (or ``python -m morph.bench backbones``)::

    --cases gru:default gru:paper mlp:default ...   backbone:preset pairs (default: every
                                                    backbone's "default" and gru's "paper"),
                                                    optionally with config overrides:
                                                    mlp:default:critic_layer_norm=false
    --batch 256 --links 4                           batch size and links per arm (all arms full)
    --repeats 7 --iters 20 --warmup 5               timing: median and min over repeats of the
                                                    mean of iters forward+backward passes
    --threads 0                                     torch intra-op threads (0: torch's default)
    --compare-gru                                   also time the GRU encoder implementations

One timed step is a forward pass, a scalar loss (sum of all outputs) and its backward pass, on
random float32 tokens; the critic's actions are random in [-1, 1]. Times are wall-clock on the
machine the command runs on: compare numbers from the same run only.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from morph.backbones import (
    BACKBONES,
    BackboneSpec,
    count_parameters,
    get_backbone,
    get_preset,
    resolve_preset,
)
from morph.backbones.gru import MaskedGRU
from morph.cli import HelpFormatter
from morph.layout import GLOBAL_DIM, TOKEN_DIM


@dataclass(frozen=True)
class CaseResult:
    """What :func:`bench_case` measured for one ``backbone:preset``."""

    case: str
    """``backbone:preset``."""
    actor_params: int
    """Scalar parameters of the actor."""
    critic_params: int
    """Scalar parameters of one critic."""
    actor_ms: tuple[float, float]
    """Actor forward+backward ``(median, min)`` in ms."""
    critic_ms: tuple[float, float]
    """Critic forward+backward ``(median, min)`` in ms."""


def _default_cases() -> list[str]:
    return [f"{name}:default" for name in BACKBONES] + ["gru:paper"]


def _time_ms(
    step: Callable[[], None], repeats: int, iters: int, warmup: int
) -> tuple[float, float]:
    """``(median, min)`` over ``repeats`` of the mean wall time of ``iters`` calls, in ms.

    The minimum is the better estimate on a machine shared with other jobs (contention only ever
    adds time); the median shows how noisy the run was.
    """
    for _ in range(warmup):
        step()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(iters):
            step()
        samples.append((time.perf_counter() - start) / iters * 1e3)
    return statistics.median(samples), min(samples)


def _batch(
    batch: int, links: int, seed: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    tokens = torch.randn(batch, links, TOKEN_DIM, generator=gen)  # [B, N, F]
    mask = torch.ones(batch, links, dtype=torch.bool)  # [B, N]
    globals_ = torch.rand(batch, GLOBAL_DIM, generator=gen)  # [B, G]
    actions = 2 * torch.rand(batch, links, generator=gen) - 1  # [B, N]
    return tokens, mask, globals_, actions


def _step(module: nn.Module, inputs: Sequence[torch.Tensor]) -> Callable[[], None]:
    def step() -> None:
        module.zero_grad(set_to_none=True)
        out = module(*inputs)
        if isinstance(out, tuple):
            loss = torch.stack([o.sum() for o in out]).sum()  # [] over every output
        else:
            loss = out.sum()  # []
        loss.backward()

    return step


def parse_case(case: str) -> tuple[str, Any, Any]:
    """``backbone:preset[:FIELD=VALUE,...]`` -> ``(name, backbone class, config)``; the overrides
    are type-checked like ``--set backbone.FIELD=VALUE`` of ``morph.train``."""
    name, _, rest = case.partition(":")
    preset, _, overrides = rest.partition(":")
    config = resolve_preset(name, preset or "default", overrides.split(",") if overrides else ())
    return name, get_backbone(name), config


def bench_case(
    case: str, batch: int, links: int, repeats: int, iters: int, warmup: int
) -> CaseResult:
    """Parameter counts and fwd+bwd times of one ``backbone:preset[:FIELD=V,...]`` case."""
    name, backbone, config = parse_case(case)
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=links)
    torch.manual_seed(0)
    actor, critic = backbone.build_actor(spec, config), backbone.build_critic(spec, config)
    tokens, mask, globals_, actions = _batch(batch, links, seed=0)
    return CaseResult(
        case=case if ":" in case else f"{name}:default",
        actor_params=count_parameters(actor),
        critic_params=count_parameters(critic),
        actor_ms=_time_ms(_step(actor, (tokens, mask, globals_)), repeats, iters, warmup),
        critic_ms=_time_ms(
            _step(critic, (tokens, mask, globals_, actions)), repeats, iters, warmup
        ),
    )


def compare_gru(
    batch: int, links: int, hidden: int, context: int, repeats: int, iters: int, warmup: int
) -> dict[str, tuple[float, float]]:
    """Fwd+bwd ``(median, min)`` ms of GRU implementations on the gru backbone's two jobs.

    Encoder: four ways to get the state after each arm's last real link from ``token + globals``.
    Decoder: per-link states from ``[context, token + globals]`` with a ``context``-wide per-arm
    vector, by :class:`MaskedGRU` (context projected once per arm) and by an ``nn.GRUCell`` loop
    on the concatenated input. Every other arm is one link shorter (so lengths differ).
    """
    torch.manual_seed(0)
    x = torch.randn(batch, links, TOKEN_DIM + GLOBAL_DIM, requires_grad=True)  # [B, N, I]
    mask = torch.ones(batch, links, dtype=torch.bool)  # [B, N]
    if links > 1:
        mask[::2, -1] = False  # every other arm is one link shorter
    lengths = mask.sum(dim=1)  # [B]
    masked = MaskedGRU(x.shape[-1], hidden)
    cell = nn.GRUCell(x.shape[-1], hidden)
    gru = nn.GRU(x.shape[-1], hidden, batch_first=True)
    rows = torch.arange(batch)

    def masked_gru() -> torch.Tensor:
        return masked(x, mask)[1]

    def cell_loop() -> torch.Tensor:
        h = x.new_zeros(batch, hidden)  # [B, H]
        for i in range(links):
            h = torch.where(mask[:, i, None], cell(x[:, i], h), h)
        return h

    def gru_gather() -> torch.Tensor:
        return gru(x)[0][rows, lengths - 1]

    def gru_packed() -> torch.Tensor:
        packed = pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        return gru(packed)[1][0]

    ctx = torch.randn(batch, context, requires_grad=True)  # [B, C]
    masked_dec = MaskedGRU(x.shape[-1], hidden, static_size=context)
    cell_dec = nn.GRUCell(context + x.shape[-1], hidden)

    def masked_decoder() -> torch.Tensor:
        return masked_dec(x, mask, static=ctx)[0]

    def cell_decoder() -> torch.Tensor:
        inputs = torch.cat((ctx.unsqueeze(1).expand(-1, links, -1), x), dim=-1)  # [B, N, C + I]
        h = x.new_zeros(batch, hidden)  # [B, H]
        outputs = []
        for i in range(links):
            h = torch.where(mask[:, i, None], cell_dec(inputs[:, i], h), h)
            outputs.append(h)
        return torch.stack(outputs, dim=1)

    results = {}
    for label, fn in (
        ("encoder: MaskedGRU (used)", masked_gru),
        ("encoder: nn.GRUCell loop + where", cell_loop),
        ("encoder: nn.GRU + gather", gru_gather),
        ("encoder: nn.GRU + packed", gru_packed),
        ("decoder: MaskedGRU static (used)", masked_decoder),
        ("decoder: nn.GRUCell loop on concat", cell_decoder),
    ):

        def step(fn: Callable[[], torch.Tensor] = fn) -> None:
            x.grad = ctx.grad = None
            fn().sum().backward()

        results[label] = _time_ms(step, repeats, iters, warmup)
    return results


def _fmt(times: tuple[float, float]) -> str:
    return f"{times[0]:.2f} / {times[1]:.2f}"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="python -m morph.bench backbones",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--cases",
        nargs="+",
        default=None,
        metavar="BACKBONE:PRESET[:F=V,...]",
        help="backbone:preset pairs, optionally with config overrides, e.g. "
        "mlp:default:critic_layer_norm=false (default: every backbone's default preset and "
        "gru:paper)",
    )
    parser.add_argument("--batch", type=int, default=256, help="batch size")
    parser.add_argument("--links", type=int, default=4, help="links per arm (all arms full)")
    parser.add_argument(
        "--repeats", type=int, default=7, help="timed repeats (median and min reported)"
    )
    parser.add_argument(
        "--iters", type=int, default=20, help="forward+backward passes per repeat (their mean)"
    )
    parser.add_argument("--warmup", type=int, default=5, help="untimed passes before timing")
    parser.add_argument(
        "--threads", type=int, default=0, help="torch intra-op threads (0: torch's default)"
    )
    parser.add_argument(
        "--compare-gru", action="store_true", help="also time the GRU encoder implementations"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a table; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for flag in ("batch", "links", "repeats", "iters"):
        if getattr(args, flag) <= 0:
            parser.error(f"--{flag} must be a positive int; got {getattr(args, flag)}")
    if args.threads < 0 or args.warmup < 0:
        parser.error("--threads and --warmup must be >= 0")
    try:
        for case in args.cases or []:
            parse_case(case)
    except ValueError as err:
        parser.error(str(err))
    if args.threads:
        torch.set_num_threads(args.threads)

    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; batch {args.batch}, "
        f"N={args.links}; fwd+bwd ms as median / min of {args.repeats} x mean of {args.iters}"
    )
    print(f"{'case':<22}{'actor params':>14}{'critic params':>15}{'actor ms':>16}{'critic ms':>16}")
    for case in args.cases or _default_cases():
        r = bench_case(case, args.batch, args.links, args.repeats, args.iters, args.warmup)
        print(
            f"{r.case:<22}{r.actor_params:>14,}{r.critic_params:>15,}"
            f"{_fmt(r.actor_ms):>16}{_fmt(r.critic_ms):>16}"
        )
    if args.compare_gru:
        config = get_preset("gru", "default")
        hidden, context = config.gru_hidden, config.mlp_hidden
        print(f"\nGRU layers alone (gru:default, hidden {hidden}, context {context}), fwd+bwd ms:")
        for label, ms in compare_gru(
            args.batch, args.links, hidden, context, args.repeats, args.iters, args.warmup
        ).items():
            print(f"  {label:<36}{_fmt(ms):>16}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
