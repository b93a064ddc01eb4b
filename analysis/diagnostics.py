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

from analysis import stats
from analysis.load import RunTable
from analysis.stats import GROUP

DEFAULT_BINS: int = 40
"""Step bins over the longest run of an experiment and stage: training rows arrive at uneven steps
(``train_success_rate`` only where an arm's episodes ended), so each run is averaged per bin
before seeds meet."""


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
"""One row per run, diagnostic and step bin; ``bin`` is the bin's right edge in env steps (0 for
an evaluation before the first update, a bin of its own)."""

EPISODES: str = "episodes"
"""The metric counting the training episodes behind each ``train_success_rate`` row."""


def run_curves(
    table: RunTable,
    diagnostics: Sequence[Diagnostic] = DIAGNOSTICS,
    bins: int = DEFAULT_BINS,
) -> pd.DataFrame:
    """Every run's diagnostics, one value per step bin (:data:`COLUMNS`).

    The bins split ``(0, longest run]`` of each experiment and stage into ``bins`` equal widths.
    A run's value in a bin is the mean of its rows there; ``train_success_rate`` is weighted by the
    episodes behind each row (the share of the bin's training episodes that succeeded). Where
    another seed of the group logged in a bin and this one did not, inside its own first and last
    bin, its value is interpolated from its neighbours (:func:`analysis.stats.align_curves`, as
    the success curves are), so every seed has a value wherever its group is drawn; nothing is
    extrapolated, and a bin in which no seed logged is absent.
    """
    if bins < 1:
        raise ValueError(f"bins must be >= 1; got {bins}")
    wanted = {d.metric: d for d in diagnostics}
    m = table.metrics[table.metrics["metric"].isin([*wanted, EPISODES])]
    if m.empty or not m["metric"].isin(list(wanted)).any():
        return pd.DataFrame(columns=list(COLUMNS))
    # A resumed run can log a step twice: the last row wins, as in the success curves.
    m = m.drop_duplicates(["run", "morphology", "metric", "step"], keep="last")
    m = _episode_weights(m)
    m = m.merge(table.runs[["run", *GROUP, "seed"]], on="run", how="inner")
    pieces = []
    for _, g in m.groupby(["experiment", "stage"], dropna=False, sort=True):
        width = max(float(g["step"].max()) / bins, 1.0)
        right = np.ceil(g["step"].to_numpy(dtype=float) / width) * width  # [rows]; 0 stays 0
        pieces.append(g.assign(bin=right.round().astype(np.int64)))
    binned = pd.concat(pieces, ignore_index=True)
    keys = [*GROUP, "seed", "run", "metric", "bin"]
    weighted = binned.assign(wv=binned["value"] * binned["weight"])
    sums = weighted.groupby(keys, dropna=False, sort=True)[["wv", "weight"]].sum()
    per_bin = (sums["wv"] / sums["weight"]).rename("value").reset_index()
    aligned = []
    for metric, g in per_bin.groupby("metric", sort=True):
        curves = g.drop(columns="metric").rename(columns={"bin": "step"})
        a = stats.align_curves(curves[list(stats.CURVE_COLUMNS)])
        aligned.append(a.rename(columns={"step": "bin"}).assign(metric=metric))
    out = pd.concat(aligned, ignore_index=True)
    out["value"] = out["value"] * out["metric"].map({k: d.scale for k, d in wanted.items()})
    out["bin"] = out["bin"].astype(np.int64)
    return out[list(COLUMNS)].sort_values(["run", "metric", "bin"]).reset_index(drop=True)


def _episode_weights(m: pd.DataFrame) -> pd.DataFrame:
    """``m`` without the episode counts, with a ``weight`` column: the episodes behind each
    ``train_success_rate`` row (1 where a run did not log them), 1 for every other row."""
    rows = m[m["metric"] != EPISODES]
    counts = m[m["metric"] == EPISODES][["run", "morphology", "step", "value"]]
    counts = counts.rename(columns={"value": "episodes"})
    rows = rows.merge(counts, on=["run", "morphology", "step"], how="left")
    train = rows["metric"] == "train_success_rate"
    weight = rows["episodes"].where(train & rows["episodes"].gt(0), 1.0)
    return rows.drop(columns="episodes").assign(weight=weight.astype(float))


def summary(curves: pd.DataFrame) -> pd.DataFrame:
    """Median and quartiles over seeds per group, diagnostic and bin (``n``: seeds with a value
    there; no quartiles over one)."""
    keys = [*GROUP, "metric", "bin"]
    if curves.empty:
        return pd.DataFrame(columns=[*keys, "n", "median", "q25", "q75"])
    g = curves.groupby(keys, dropna=False, sort=True)["value"]
    out = pd.DataFrame(
        {"n": g.count(), "median": g.median(), "q25": g.quantile(0.25), "q75": g.quantile(0.75)}
    ).reset_index()
    return stats.no_interval(out, ["q25", "q75"])
