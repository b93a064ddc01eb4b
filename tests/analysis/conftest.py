"""Fixtures of the analysis tests: synthetic run directories (the morph.run_dir format)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pytest

from morph.atomic import atomic_write_json
from morph.run_dir import (
    CONFIG_FILE,
    DONE_FILE,
    EVAL_FILE,
    METRICS_FILE,
    MetricsWriter,
    write_eval_csv,
)


def _make_run(
    root: Path,
    *,
    experiment: str,
    stage: str,
    condition: str,
    backbone: str,
    seed: int,
    curve: Sequence[tuple[int, float]] = (),
    target: str | None = None,
    evals: Mapping[str, float] | None = None,
    total_steps: int = 1000,
    finished: bool = True,
    init_from: str | None = None,
    preset: str | None = None,
    suffix: str = "",
    config: Mapping[str, object] | None = None,
    rows: Sequence[tuple[int, str, str, float]] = (),
) -> Path:
    """One run directory: ``curve`` is (step, success_rate) on ``target``; ``evals`` the eval.csv.

    ``suffix`` ends the directory name (as a sweep's hash does), ``config`` adds or replaces
    ``config.json`` keys, ``rows`` adds ``(step, morphology, metric, value)`` rows to
    ``metrics.csv`` after the curve's.
    """
    model = f"{backbone}-{preset}" if preset else backbone
    run_dir = root / experiment / stage / f"{model}-{condition}-s{seed}{suffix}"
    run_dir.mkdir(parents=True)
    tags = {
        "experiment": experiment,
        "stage": stage,
        "condition": condition,
        "backbone": backbone,
        "seed": str(seed),
        "size": "full",
    }
    if target is not None:
        tags["target"] = target
    atomic_write_json(
        run_dir / CONFIG_FILE,
        {
            "backbone": backbone,
            "preset": preset,
            "seed": seed,
            "total_steps": total_steps,
            "tags": tags,
            "init_from": init_from,
            "envs": ["env1"],
            "eval_envs": list(evals or [target]),
            **(config or {}),
        },
    )
    writer = MetricsWriter(run_dir / METRICS_FILE)
    for step, value in curve:
        writer.write(
            step,
            step / 100.0,
            [(target or "env1", "success_rate", value), ("all", "critic_loss", 1.0)],
        )
    for step, morphology, metric, value in rows:
        writer.write(step, step / 100.0, [(morphology, metric, value)])
    writer.close()
    if evals is not None:
        write_eval_csv(
            run_dir / EVAL_FILE,
            [
                {
                    "morphology": m,
                    "episodes": 200,
                    "success_rate": v,
                    "success_ci_low": 0.0,
                    "success_ci_high": 1.0,
                    "mean_return": 0.0,
                    "mean_steps_to_success": 50.0,
                }
                for m, v in evals.items()
            ],
        )
    if finished:
        atomic_write_json(run_dir / DONE_FILE, {"steps": total_steps})
    return run_dir


def _crossing_curve(first_step: int, steps: Sequence[int]) -> list[tuple[int, float]]:
    """A success curve below 0.9 before ``first_step`` and at 0.95 from it on."""
    return [(s, 0.95 if s >= first_step else 0.5 * s / first_step) for s in steps]


@pytest.fixture()
def make_run():
    """:func:`_make_run`: write one synthetic run directory."""
    return _make_run


@pytest.fixture()
def crossing_curve():
    """:func:`_crossing_curve`: a success curve first at or above 0.9 at a given step."""
    return _crossing_curve
