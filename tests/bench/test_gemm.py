"""The GEMM floor: which products an update does, and that each is timed on the right shapes."""

from __future__ import annotations

import pytest
import torch

from morph.backbones.base import BackboneSpec
from morph.bench.gemm import Gemm, gemm_floor_ms, record_gemms, time_gemm_s
from morph.bench.update import synthetic_batch
from morph.layout import GLOBAL_DIM, TOKEN_DIM
from morph.sac.agent import SACAgent
from morph.sac.config import SACConfig


def test_record_gemms_counts_each_product_per_call():
    a, b = torch.randn(4, 5), torch.randn(5, 6)
    bias, x, w = torch.randn(6), torch.randn(3, 5), torch.randn(5, 6)
    batched = torch.randn(2, 4, 5), torch.randn(2, 5, 3)

    def fn() -> None:
        torch.mm(a, b)
        torch.mm(a, b)
        torch.addmm(bias, x, w)
        torch.bmm(*batched)
        torch.relu(a)  # not a product

    gemms = record_gemms(fn, calls=3)
    assert gemms == {
        Gemm("aten::mm", ((4, 5), (5, 6))): 2.0,
        Gemm("aten::addmm", ((6,), (3, 5), (5, 6))): 1.0,
        Gemm("aten::bmm", ((2, 4, 5), (2, 5, 3))): 1.0,
    }
    assert Gemm("aten::bmm", ((2, 4, 5), (2, 5, 3))).flops == 2 * 2 * 4 * 5 * 3


def test_record_gemms_rejects_no_calls():
    with pytest.raises(ValueError, match="calls must be >= 1"):
        record_gemms(lambda: None, calls=0)


def test_mlp_update_products_match_the_networks():
    """A tiny mlp (one hidden layer) update: every product's shapes come from its layers."""
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=3)
    agent = SACAgent("mlp", spec, "tiny", SACConfig(batch_size=8), seed=0)
    batch = synthetic_batch(8, 3)
    batch = batch._replace(group=torch.zeros_like(batch.group))
    gemms = record_gemms(lambda: agent.update(batch))
    weights = {
        tuple(p.shape[::-1])  # a Linear multiplies by W.T: [in, out]
        for module in (agent.actor, agent.critics)
        for p in module.parameters()
        if p.dim() == 2
    }
    assert all(any(8 in s for s in g.shapes) for g in gemms)  # every product involves the batch
    forward = {g: n for g, n in gemms.items() if g.op == "aten::addmm"}
    assert {g.shapes[2] for g in forward} <= weights
    # Two layers per network; the actor runs at s' and s, the critics (target and online) at
    # (s', a'), (s, a) and (s, pi): 2 x 2 + 6 x 2 forward products of [8, in] x [in, out].
    assert sum(forward.values()) == 2 * 2 + 6 * 2


def test_floor_sums_count_times_time():
    gemm = Gemm("aten::mm", ((16, 16), (16, 16)))
    floor = gemm_floor_ms({gemm: 3.0}, (torch.float32,), repeats=1, iters=2)
    assert floor["calls"] == 3.0
    assert floor["gflop"] == pytest.approx(3 * 2 * 16**3 / 1e9)
    assert floor["float32"] > 0
    assert floor["best"] == floor["float32"]  # one dtype: its sum is the best
    assert time_gemm_s(gemm, torch.bfloat16, repeats=1, iters=1) > 0
    with pytest.raises(ValueError, match="at least one dtype"):
        gemm_floor_ms({gemm: 1.0}, ())
