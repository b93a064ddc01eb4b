"""Floors beside each morph row: the least its networks' work can take on this machine.

:func:`floor_ms` is the bare forward+backward time of the row's actor and critic
(:func:`morph.bench.backbones.bench_case`); :func:`update_gemm_floor_ms` is the time of the matrix
products of one eager SAC update alone (:mod:`morph.bench.gemm`). A row's update time reads
against them: what the update spends beyond its floors is overhead that code could remove.
"""

from __future__ import annotations

import torch

from morph.backbones.base import BackboneSpec
from morph.bench.backbones import bench_case, parse_case
from morph.bench.gemm import gemm_floor_ms, record_gemms
from morph.bench.train.cases import BATCH_SIZE, MLP_AS_SB3
from morph.layout import GLOBAL_DIM, TOKEN_DIM
from morph.sac.config import SACConfig


def _row_case(backbone: str) -> str:
    """The ``morph.bench.backbones`` case of a row's networks: the default preset, and for the mlp
    SB3's network (:data:`MLP_AS_SB3`)."""
    return f"{backbone}:default" + (":" + ",".join(MLP_AS_SB3) if backbone == "mlp" else "")


def floor_ms(backbone: str, n_links: int, repeats: int = 5) -> dict[str, float]:
    """Bare fwd+bwd ms of the row's networks at batch 256: actor, critic, and ``actor + 2 *
    critic``; the best of ``repeats`` (a floor: other processes only ever slow a repeat down)."""
    result = bench_case(_row_case(backbone), BATCH_SIZE, n_links, repeats, iters=10, warmup=3)
    actor, critic = result.actor_ms[1], result.critic_ms[1]  # (median, min): the min
    return {"actor": actor, "critic": critic, "total": actor + 2.0 * critic}


def update_gemm_floor_ms(backbone: str, n_links: int) -> dict[str, float]:
    """The GEMM floor (:mod:`morph.bench.gemm`) of one eager SAC update of the row's networks, at
    batch 256 of full ``n_links``-link arms: ``{"float32": ms, "bfloat16": ms, "calls": n,
    "gflop": g}``."""
    from morph.bench.update import synthetic_batch
    from morph.sac.agent import SACAgent

    _, _, config = parse_case(_row_case(backbone))
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=n_links)
    agent = SACAgent(backbone, spec, config, SACConfig(batch_size=BATCH_SIZE), seed=0)
    batch = synthetic_batch(BATCH_SIZE, n_links)
    full = torch.ones_like(batch.mask)  # [B, N] every link real, as on env4
    batch = batch._replace(mask=full, group=torch.zeros_like(batch.group))
    return gemm_floor_ms(record_gemms(lambda: agent.update(batch)))
