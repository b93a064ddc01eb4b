"""The throughput and scaling tables: every row run over interleaved repeats, then medians.

:func:`throughput` runs the rows of :func:`morph.bench.train.cases.default_cases` (SB3's and
morph's) ``--repeats`` times, one repeat after the other so that all rows share the machine's
load alike, and reduces each row to medians, with its floors and its ratio to SB3.
:func:`scaling` does the same for the morph rows as the link count grows and as morphologies mix.
Printing is in :mod:`morph.bench.train.report`.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Sequence
from typing import Any

from morph.bench.shared_graphs import fused_graph_warning
from morph.bench.train.cases import SCALING_ARMS, SCALING_LINKS, SCALING_MIXES, Case, default_cases
from morph.bench.train.floors import floor_ms, update_gemm_floor_ms
from morph.bench.train.machine import load_average
from morph.bench.train.morph_rows import run_morph
from morph.bench.train.sb3_rows import run_sb3


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def throughput(args: argparse.Namespace) -> dict[str, Any]:
    """Run every case ``args.repeats`` times, interleaved; medians per case."""
    cases = default_cases(args)
    warning = fused_graph_warning(
        [
            (c.label, c.backbone_config(), c.compile and c.fused)
            for c in cases
            if c.backbone != "sb3"
        ]
    )
    if warning is not None:
        print(warning, file=sys.stderr)
    runs: dict[str, list[dict]] = {c.label: [] for c in cases}
    loads = [load_average()]
    for repeat in range(args.repeats):
        for case in cases:
            if case.backbone == "sb3":
                result = run_sb3(args.steps, args.learning_starts, args.seed, args.device)
            else:
                result = run_morph(case, args.steps, args.learning_starts, args.seed, args.device)
            runs[case.label].append(result)
            print(
                f"  repeat {repeat + 1}/{args.repeats} {case.label:<28} "
                f"{result['steps_per_s']:8.1f} env steps/s (load {load_average()[0]:.2f})",
                flush=True,
            )
        loads.append(load_average())
    rows = []
    sb3 = _median([r["steps_per_s"] for r in runs.get("sb3 mlp", [])]) if args.sb3 else None
    floors: dict[str, dict[str, float]] = {}
    gemm_floors: dict[str, dict[str, float]] = {}
    for case in cases:
        results = runs[case.label]
        row: dict[str, Any] = {
            "case": case.label,
            "backbone": case.backbone,
            "arms": case.arms,
            "precision": case.precision,
            "compile": case.compile,
            "steps_per_s": _median([r["steps_per_s"] for r in results]),
            "steps_per_s_all": [r["steps_per_s"] for r in results],
            "timed_steps": results[0]["timed_steps"],
        }
        row["ratio_to_sb3"] = row["steps_per_s"] / sb3 if sb3 else None
        if case.backbone != "sb3":
            keys = results[0]["ms_per_step"].keys()
            row["ms_per_step"] = {k: _median([r["ms_per_step"][k] for r in results]) for k in keys}
            row["update_ms"] = _median([r["update_ms"] for r in results])
            row["run_s"] = _median([r["run_s"] for r in results])
            row["first_update_s"] = _median([r["first_update_s"] for r in results])
            if args.device == "cpu":  # bench_case builds on the CPU: no floor for other devices
                if case.backbone not in floors:
                    floors[case.backbone] = floor_ms(case.backbone, n_links=3)
                    gemm_floors[case.backbone] = update_gemm_floor_ms(case.backbone, n_links=3)
                row["floor_ms"] = floors[case.backbone]
                row["gemm_floor_ms"] = gemm_floors[case.backbone]
        rows.append(row)
    return {"rows": rows, "load_average": loads, "sb3_steps_per_s": sb3}


def scaling(args: argparse.Namespace) -> dict[str, Any]:
    """Env steps/s per backbone as the link count grows and as morphologies mix (medians)."""
    steps = args.scaling_learning_starts + args.scaling_steps
    by_links: dict[str, dict[int, list[float]]] = {
        b: {n: [] for n in SCALING_LINKS} for b in args.backbones
    }
    by_mix: dict[str, dict[int, list[float]]] = {
        b: {len(m): [] for m in SCALING_MIXES} for b in args.backbones
    }
    for _ in range(args.repeats):
        for name in args.backbones:
            for n in SCALING_LINKS:
                case = Case.of(name, envs=("-".join(["1"] * n),))
                r = run_morph(case, steps, args.scaling_learning_starts, args.seed, args.device)
                by_links[name][n].append(r["steps_per_s"])
                print(f"  {name:<12} N={n:<3} K=1  {r['steps_per_s']:8.1f} env steps/s", flush=True)
            for mix in SCALING_MIXES:
                case = Case.of(name, arms=SCALING_ARMS, envs=mix)
                r = run_morph(case, steps, args.scaling_learning_starts, args.seed, args.device)
                by_mix[name][len(mix)].append(r["steps_per_s"])
                print(
                    f"  {name:<12} {len(mix)} morphologies K={SCALING_ARMS}  "
                    f"{r['steps_per_s']:8.1f} env steps/s",
                    flush=True,
                )
    return {
        "links": {b: {n: _median(v) for n, v in d.items()} for b, d in by_links.items()},
        "mix": {b: {m: _median(v) for m, v in d.items()} for b, d in by_mix.items()},
        "timed_steps": args.scaling_steps,
    }
