"""Printing the benchmark's tables (:mod:`morph.bench.train.tables`, the memory probe).

Kept apart from the runs so that the printed layout (the columns, their order and widths) is in one
place; the JSON written by ``--json`` holds the same figures unformatted.
"""

from __future__ import annotations

from typing import Any

from morph.bench.train.cases import LOOP_SECTIONS, SCALING_ARMS, SCALING_LINKS, SCALING_MIXES


def print_throughput(result: dict[str, Any]) -> None:
    """The throughput table and the breakdown table."""
    rows = result["rows"]
    print(
        f"\n{'row':<30}{'env steps/s':>12}{'x SB3':>8}{'update ms':>11}{'floor ms':>10}"
        f"{'1st update s':>14}"
    )
    for r in rows:
        ratio = f"{r['ratio_to_sb3']:.2f}" if r["ratio_to_sb3"] else "-"
        upd = f"{r['update_ms']:.2f}" if "update_ms" in r else "-"
        floor = f"{r['floor_ms']['total']:.2f}" if "floor_ms" in r else "-"
        first = f"{r['first_update_s']:.2f}" if "first_update_s" in r else "-"
        print(f"{r['case']:<30}{r['steps_per_s']:>12.1f}{ratio:>8}{upd:>11}{floor:>10}{first:>14}")
    morph = [r for r in rows if "ms_per_step" in r]
    if not morph:
        return
    keys = list(morph[0]["ms_per_step"])
    print("\nms per env step (median over repeats):")
    print(f"{'row':<30}" + "".join(f"{k:>14}" for k in keys))
    for r in morph:
        print(f"{r['case']:<30}" + "".join(f"{r['ms_per_step'][k]:>14.3f}" for k in keys))
    print("\nfloor: bare fwd+bwd ms at batch 256, N=3 (actor, critic; floor = actor + 2 x critic)")
    for backbone, f in _per_backbone(morph, "floor_ms").items():
        print(
            f"  {backbone:<12} actor {f['actor']:.2f}  critic {f['critic']:.2f}  floor {f['total']:.2f}"
        )
    print_gemm_floor(result)


def _per_backbone(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """``row[key]`` of each backbone's rows (one value per backbone), in row order."""
    return {r["backbone"]: r[key] for r in rows if key in r}


def print_gemm_floor(result: dict[str, Any]) -> None:
    """The GEMM floor of one update per backbone, and what 3x SB3's env steps/s would leave."""
    floors = _per_backbone(result["rows"], "gemm_floor_ms")
    if not floors:
        return
    print(
        "\nGEMM floor of one eager update (its matrix products alone, each timed in isolation; "
        "morph.bench.gemm):"
    )
    print(
        f"{'backbone':<14}{'GEMMs':>8}{'GFLOP':>8}{'float32 ms':>12}{'bfloat16 ms':>13}"
        f"{'best of both ms':>17}"
    )
    for backbone, g in floors.items():
        print(
            f"{backbone:<14}{g['calls']:>8.0f}{g['gflop']:>8.3f}{g['float32']:>12.2f}"
            f"{g['bfloat16']:>13.2f}{g['best']:>17.2f}"
        )
    sb3 = result.get("sb3_steps_per_s")
    base = next((r for r in result["rows"] if r["case"] == "morph mlp K=1"), None)
    if sb3 and base is not None:
        loop = sum(base["ms_per_step"][k] for k in (*LOOP_SECTIONS, "loop other"))
        budget = 1e3 / (3.0 * sb3) - loop
        print(
            f"3x SB3 ({3.0 * sb3:.1f} env steps/s) leaves {budget:.2f} ms per update after the "
            f"mlp row's {loop:.2f} ms of env, act, buffer and loop"
        )


def print_scaling(result: dict[str, Any]) -> None:
    """The two scaling tables, with ms per step relative to N = 2 (linear growth would be N/2)."""
    print("\nenv steps/s by link count N (one arm; in brackets: time per step / time at N=2)")
    print(f"{'backbone':<14}" + "".join(f"{'N=' + str(n):>18}" for n in SCALING_LINKS))
    for b, d in result["links"].items():
        base = d[SCALING_LINKS[0]]
        cells = "".join(f"{d[n]:>10.1f} ({base / d[n]:4.2f}x)" for n in SCALING_LINKS)
        print(f"{b:<14}{cells}")
    print(f"\nenv steps/s by distinct morphologies in the batch (K={SCALING_ARMS}, N_max=4)")
    mixes = [len(m) for m in SCALING_MIXES]
    print(f"{'backbone':<14}" + "".join(f"{str(m) + ' morph.':>14}" for m in mixes))
    for b, d in result["mix"].items():
        print(f"{b:<14}" + "".join(f"{d[m]:>14.1f}" for m in mixes))


def print_memory(result: dict[str, Any]) -> None:
    """The memory figures."""
    print(f"\nmemory: {result['config']}")
    for stage, mb in result["peak_rss_mb"].items():
        print(f"  peak RSS at {stage:<26}{mb:9.1f} MiB")
    print(
        f"  replay buffer: {result['capacity']:,} transitions x {result['bytes_per_transition']} B "
        f"(N_max={result['n_max']}) = {result['buffer_mb']:.1f} MiB"
    )
    per_n = ", ".join(f"N={n}: {b} B" for n, b in result["bytes_per_transition_by_n"].items())
    print(f"  bytes per transition by N_max: {per_n}")
