"""Benchmark: parameter counts and forward+backward time of the backbones' actors and critics.

Run ``python -m morph.bench.backbones`` (or ``python -m morph.bench backbones``)::

    --cases gru:default gru:paper mlp:default ...   backbone:preset pairs (default: every
                                                    backbone's "default" and gru's "paper")
    --batch 256 --links 4                           batch size and links per arm (all arms full)
    --repeats 7 --iters 20 --warmup 5               timing: median over repeats of the mean of
                                                    iters forward+backward passes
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

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from morph.backbones import BACKBONES, BackboneSpec, count_parameters, get_backbone, get_preset
from morph.backbones.gru import MaskedGRU
from morph.layout import GLOBAL_DIM, TOKEN_DIM


def _default_cases() -> list[str]:
    return [f"{name}:default" for name in BACKBONES] + ["gru:paper"]


def _time_ms(step: Callable[[], None], repeats: int, iters: int, warmup: int) -> float:
    """Median over ``repeats`` of the mean wall time of ``iters`` calls of ``step``, in ms."""
    for _ in range(warmup):
        step()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(iters):
            step()
        samples.append((time.perf_counter() - start) / iters * 1e3)
    return statistics.median(samples)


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
        loss = sum(o.sum() for o in out) if isinstance(out, tuple) else out.sum()
        loss.backward()

    return step


def bench_case(
    case: str, batch: int, links: int, repeats: int, iters: int, warmup: int
) -> dict[str, object]:
    """Parameter counts and fwd+bwd times (ms) of one ``backbone:preset`` case."""
    name, _, preset = case.partition(":")
    backbone = get_backbone(name)
    config = get_preset(name, preset or "default")
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=links)
    torch.manual_seed(0)
    actor, critic = backbone.build_actor(spec, config), backbone.build_critic(spec, config)
    tokens, mask, globals_, actions = _batch(batch, links, seed=0)
    return {
        "case": f"{name}:{preset or 'default'}",
        "actor_params": count_parameters(actor),
        "critic_params": count_parameters(critic),
        "actor_ms": _time_ms(_step(actor, (tokens, mask, globals_)), repeats, iters, warmup),
        "critic_ms": _time_ms(
            _step(critic, (tokens, mask, globals_, actions)), repeats, iters, warmup
        ),
    }


def compare_gru(
    batch: int, links: int, hidden: int, repeats: int, iters: int, warmup: int
) -> dict[str, float]:
    """Fwd+bwd ms of four ways to get the GRU state after each arm's last real link.

    Every other arm is one link shorter (so lengths differ); inputs are ``token + globals``.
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

    results = {}
    for label, fn in (
        ("MaskedGRU (used)", masked_gru),
        ("nn.GRUCell loop + where", cell_loop),
        ("nn.GRU + gather at length-1", gru_gather),
        ("nn.GRU + pack_padded_sequence", gru_packed),
    ):

        def step(fn: Callable[[], torch.Tensor] = fn) -> None:
            x.grad = None
            fn().sum().backward()

        results[label] = _time_ms(step, repeats, iters, warmup)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a table; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="morph.bench backbones", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--cases", nargs="+", default=None, metavar="BACKBONE:PRESET")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--links", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--iters", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--threads", type=int, default=0)
    parser.add_argument("--compare-gru", action="store_true")
    args = parser.parse_args(argv)
    for flag in ("batch", "links", "repeats", "iters"):
        if getattr(args, flag) <= 0:
            parser.error(f"--{flag} must be a positive int; got {getattr(args, flag)}")
    if args.threads < 0 or args.warmup < 0:
        parser.error("--threads and --warmup must be >= 0")
    try:
        for case in args.cases or []:
            name, _, preset = case.partition(":")
            get_preset(name, preset or "default")
    except ValueError as err:
        parser.error(str(err))
    if args.threads:
        torch.set_num_threads(args.threads)

    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; batch {args.batch}, "
        f"N={args.links}; fwd+bwd ms = median of {args.repeats} x mean of {args.iters}"
    )
    print(f"{'case':<22}{'actor params':>14}{'critic params':>15}{'actor ms':>10}{'critic ms':>11}")
    for case in args.cases or _default_cases():
        r = bench_case(case, args.batch, args.links, args.repeats, args.iters, args.warmup)
        print(
            f"{r['case']:<22}{r['actor_params']:>14,}{r['critic_params']:>15,}"
            f"{r['actor_ms']:>10.2f}{r['critic_ms']:>11.2f}"
        )
    if args.compare_gru:
        hidden = get_preset("gru", "default").gru_hidden
        print(f"\nGRU encoder alone (hidden {hidden}), fwd+bwd ms:")
        for label, ms in compare_gru(
            args.batch, args.links, hidden, args.repeats, args.iters, args.warmup
        ).items():
            print(f"  {label:<34}{ms:>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
