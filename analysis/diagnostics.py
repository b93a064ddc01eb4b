"""Training diagnostics over seeds: why a group of runs learnt, dipped or collapsed.

The success curves say *that* a run collapsed; the quantities SAC logs while it trains say *how*:
whether the training episodes (the stochastic policy) ever succeed, whether the critics' mean Q
rises with the goal bonus or sinks below zero, where the temperature went and how far the policy's
entropy fell. This module puts those curves of every run on one step grid per group, so that the
report draws them as median and interquartile band over seeds, beside the success curves.

Each diagnostic reduces a run's rows at a step to one number first: the mean over the evaluation
arms (``success_rate``), over the training arms (``train_success_rate``) or over the temperature
groups (``alpha``, one per link count under per-sample target entropy); the losses are logged
once per step (morphology ``all``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.load import RunTable
from analysis.stats import GROUP

DEFAULT_BINS: int = 40
"""Step bins over the longest run of an experiment and stage: training rows arrive at uneven steps
(``train_success_rate`` when episodes end), so each run is averaged per bin before seeds meet."""


@dataclass(frozen=True)
class Diagnostic:
    """One curve of the diagnostics figure.

    Attributes:
        metric: the ``metrics.csv`` metric.
        label: the axis label.
        scale: multiplies the value (100 for a rate shown in %).
        log: draw it on a log axis (the temperature spans decades).
    """

    metric: str
    label: str
    scale: float = 1.0
    log: bool = False


DIAGNOSTICS: tuple[Diagnostic, ...] = (
    Diagnostic("success_rate", "evaluation success, mean over arms (%)", 100.0),
    Diagnostic("train_success_rate", "training-episode success (%)", 100.0),
    Diagnostic("q_mean", "mean Q of the critics"),
    Diagnostic("alpha", "temperature α", log=True),
    Diagnostic("entropy", "entropy per joint (−log π / joints)"),
)
"""The curves drawn, in panel order."""

COLUMNS: tuple[str, ...] = (*GROUP, "seed", "run", "metric", "bin", "value")
"""One row per run, diagnostic and step bin; ``bin`` is the bin's right edge in env steps."""


def run_curves(
    table: RunTable,
    diagnostics: Sequence[Diagnostic] = DIAGNOSTICS,
    bins: int = DEFAULT_BINS,
) -> pd.DataFrame:
    """Every run's diagnostics, one value per step bin (:data:`COLUMNS`).

    The bins split ``(0, longest run]`` of each experiment and stage into ``bins`` equal widths, so
    seeds of one group share them whatever their logging steps. A bin without rows of a run is
    absent for that run (never filled), so a band is over the seeds that logged there.
    """
    if bins < 1:
        raise ValueError(f"bins must be >= 1; got {bins}")
    wanted = {d.metric: d for d in diagnostics}
    m = table.metrics[table.metrics["metric"].isin(list(wanted))]
    if m.empty:
        return pd.DataFrame(columns=list(COLUMNS))
    m = m.merge(table.runs[["run", *GROUP, "seed"]], on="run", how="inner")
    # One number per run, step and metric: the mean over arms or temperature groups.
    per_step = m.groupby([*GROUP, "seed", "run", "metric", "step"], dropna=False, sort=False)[
        "value"
    ].mean()
    per_step = per_step.reset_index()
    pieces = []
    for _, g in per_step.groupby(["experiment", "stage"], dropna=False, sort=True):
        top = float(g["step"].max())
        width = max(top / bins, 1.0)
        right = np.ceil(g["step"].to_numpy(dtype=float) / width).clip(min=1) * width  # [rows]
        pieces.append(g.assign(bin=right.round().astype(np.int64)))
    binned = pd.concat(pieces, ignore_index=True)
    out = (
        binned.groupby([*GROUP, "seed", "run", "metric", "bin"], dropna=False, sort=True)["value"]
        .mean()
        .reset_index()
    )
    scale = out["metric"].map({k: d.scale for k, d in wanted.items()})
    out["value"] = out["value"] * scale
    return out[list(COLUMNS)].reset_index(drop=True)


def summary(curves: pd.DataFrame) -> pd.DataFrame:
    """Median and quartiles over seeds per group, diagnostic and bin (``n``: seeds there)."""
    keys = [*GROUP, "metric", "bin"]
    if curves.empty:
        return pd.DataFrame(columns=[*keys, "n", "median", "q25", "q75"])
    g = curves.groupby(keys, dropna=False, sort=True)["value"]
    out = pd.DataFrame(
        {"n": g.size(), "median": g.median(), "q25": g.quantile(0.25), "q75": g.quantile(0.75)}
    ).reset_index()
    out.loc[out["n"] == 1, ["q25", "q75"]] = np.nan
    return out
