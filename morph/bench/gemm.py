"""The GEMM floor of an SAC update: its matrix products alone, each timed in isolation.

An update cannot take less time than the matrix products it has to do. :func:`record_gemms` lists
them (``aten::mm``, ``addmm``, ``bmm``, ``baddbmm`` with their input shapes, from
``torch.profiler``); :func:`gemm_floor_ms` times each distinct product on fresh contiguous
operands, best of ``repeats`` means of ``iters`` calls, and sums count x time. Timed in float32
(``torch.set_float32_matmul_precision("highest")``) and in native bfloat16 (AMX where the CPU has
it), it bounds what any float32 or any bf16 scheme can reach; everything else an update does
(elementwise work, the optimisers, autograd's and Python's overhead) comes on top.

Used by ``python -m morph.bench train`` (the ``GEMM floor`` table). Nothing runs at import time.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import torch
from torch.profiler import ProfilerActivity, profile

from morph.sac.precision import matmul_precision

GEMM_OPS: dict[str, int] = {"aten::mm": 2, "aten::addmm": 3, "aten::bmm": 2, "aten::baddbmm": 3}
"""Profiler names of the matrix products counted, with the number of tensor operands each takes
(``addmm``/``baddbmm``: bias, mat1, mat2)."""


@dataclass(frozen=True)
class Gemm:
    """One kind of matrix product: the op and its operands' shapes."""

    op: str
    """A key of :data:`GEMM_OPS`."""
    shapes: tuple[tuple[int, ...], ...]
    """Shapes of the tensor operands, in call order."""

    @property
    def flops(self) -> int:
        """Multiply-adds x 2 of the product (bias additions not counted)."""
        a, b = self.shapes[-2], self.shapes[-1]
        batch = a[0] if len(a) == 3 else 1
        return 2 * batch * a[-2] * a[-1] * b[-1]


def record_gemms(fn: Callable[[], object], calls: int = 2) -> dict[Gemm, float]:
    """The matrix products of one call of ``fn``: ``{Gemm: count per call}``.

    ``fn`` is called once untimed (so that lazy initialisation is not counted), then ``calls``
    times under the profiler; counts are averaged over those calls.
    """
    if calls < 1:
        raise ValueError(f"calls must be >= 1; got {calls}")
    fn()
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(calls):
            fn()
    counts: collections.Counter[Gemm] = collections.Counter()
    for event in prof.events():
        operands = GEMM_OPS.get(event.name)
        if operands is None or not event.input_shapes:
            continue
        shapes = tuple(tuple(int(d) for d in s) for s in event.input_shapes[:operands])
        if len(shapes) == operands and all(shapes):
            counts[Gemm(event.name, shapes)] += 1
    return {gemm: n / calls for gemm, n in counts.items()}


def _operands(gemm: Gemm, dtype: torch.dtype) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    return [torch.randn(s, generator=gen).to(dtype) for s in gemm.shapes]


def time_gemm_s(gemm: Gemm, dtype: torch.dtype, *, repeats: int = 5, iters: int = 20) -> float:
    """Seconds per call of ``gemm`` on contiguous ``dtype`` operands: the best of ``repeats``
    means of ``iters`` calls (other processes only ever slow a repeat down)."""
    func = getattr(torch, gemm.op.removeprefix("aten::"))
    args = _operands(gemm, dtype)
    with matmul_precision("highest"):
        for _ in range(3):
            func(*args)
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(iters):
                func(*args)
            best = min(best, (time.perf_counter() - start) / iters)
    return best


def gemm_floor_ms(
    gemms: Mapping[Gemm, float],
    dtypes: tuple[torch.dtype, ...] = (torch.float32, torch.bfloat16),
    *,
    repeats: int = 5,
    iters: int = 20,
) -> dict[str, float]:
    """Sums of count x time in ms: one per dtype (``"float32"``, ``"bfloat16"``) and ``"best"``,
    each product in its fastest dtype (the floor of a mixed scheme); with ``"calls"``, the products
    per call, and ``"gflop"``, their GFLOP."""
    if not dtypes:
        raise ValueError("dtypes must name at least one dtype")
    seconds = {
        g: [time_gemm_s(g, dtype, repeats=repeats, iters=iters) for dtype in dtypes] for g in gemms
    }
    out: dict[str, float] = {
        "calls": float(sum(gemms.values())),
        "gflop": sum(n * g.flops for g, n in gemms.items()) / 1e9,
    }
    for i, dtype in enumerate(dtypes):
        out[str(dtype).removeprefix("torch.")] = 1e3 * sum(
            n * seconds[g][i] for g, n in gemms.items()
        )
    out["best"] = 1e3 * sum(n * min(seconds[g]) for g, n in gemms.items())
    return out
