"""Seaborn (and rliable ``plot_utils``) figures, each saved as PNG and PDF with a provenance line.

Every function takes tidy frames from :mod:`analysis.stats` / :mod:`analysis.aggregate`, draws one
figure, and returns it; :func:`save` writes it and closes it. The caller picks the Agg backend.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.figure import Figure
from rliable import plot_utils

from analysis.stats import model_names

FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf")
"""Every figure is written in these formats."""

PNG_DPI: int = 150
"""Resolution of the PNG files."""


def save(fig: Figure, out_dir: Path, stem: str, provenance: str) -> list[Path]:
    """Stamp ``provenance`` at the bottom of ``fig``, write ``stem.png`` and ``stem.pdf``, close it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    box = fig.get_tightbbox()  # inches from the lower left; may extend past the figure
    x = box.x0 / fig.get_figwidth()
    y = box.y0 / fig.get_figheight() - 0.01
    fig.text(x, y, provenance, fontsize=5, color="0.4", ha="left", va="top")
    paths = []
    for ext in FIGURE_FORMATS:
        path = out_dir / f"{stem}.{ext}"
        fig.savefig(path, dpi=PNG_DPI, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths


def transfer_curves(
    aligned: pd.DataFrame, experiment: str, threshold: float | None = None
) -> Figure:
    """Success on the target vs env steps: median over seeds, 25-75 percentile band, per condition.

    One panel per (backbone, stage -> target); ``aligned`` is :func:`analysis.stats.align_curves`.
    """
    data = aligned.assign(
        panel=aligned["stage"].astype(str) + " \u2192 " + aligned["target"].astype(str),
        success=100.0 * aligned["value"],
        condition=model_names(aligned),
    )
    grid = sns.relplot(
        data=data,
        x="step",
        y="success",
        hue="condition",
        row="backbone",
        col="panel",
        kind="line",
        estimator="median",
        errorbar=("pi", 50),
        height=2.8,
        aspect=1.4,
        facet_kws={"sharex": False, "sharey": True},
    )
    if threshold is not None:
        for ax in grid.axes.flat:
            ax.axhline(100.0 * threshold, color="0.5", lw=0.8, ls="--")
    grid.set_axis_labels("env steps (arm-steps)", "success rate (%)")
    grid.set_titles("{row_name} | {col_name}")
    grid.figure.suptitle(f"{experiment}: median over seeds, band 25-75 %", y=1.02)
    return grid.figure


def sample_complexity_bars(per_run: pd.DataFrame, experiment: str, threshold: float) -> Figure:
    """Steps to ``threshold`` per condition: bars are medians, error bars the 25-75 percentiles."""
    data = per_run.assign(
        panel=per_run["stage"].astype(str) + " \u2192 " + per_run["target"].astype(str),
        condition=model_names(per_run),
    )
    grid = sns.catplot(
        data=data,
        x="condition",
        y="steps",
        hue="backbone",
        col="panel",
        kind="bar",
        estimator="median",
        errorbar=("pi", 50),
        height=3.0,
        aspect=1.2,
        sharex=False,
    )
    grid.set_axis_labels("", f"env steps to {100 * threshold:.0f} % success")
    grid.set_titles("{col_name}")
    grid.tick_params(axis="x", labelrotation=20)  # condition names such as pretrained-2+4 are long
    grid.figure.suptitle(
        f"{experiment}: sample complexity (median, IQR); runs that never got there count as their length",
        y=1.03,
        fontsize=9,
    )
    return grid.figure


def sample_complexity_ratios(
    summary: pd.DataFrame, experiment: str, paper: pd.DataFrame | None = None
) -> Figure:
    """Median steps pretrained / from scratch per condition (1 = no gain), with the paper's if given."""
    data = summary[summary["condition"] != "scratch"].assign(
        panel=summary["stage"].astype(str) + " \u2192 " + summary["target"].astype(str),
        source=summary["backbone"].astype(str),
        condition=model_names(summary),
    )[["panel", "condition", "source", "ratio_to_scratch"]]
    if paper is not None and not paper.empty:
        data = pd.concat(
            [data, paper[["panel", "condition", "source", "ratio_to_scratch"]]], ignore_index=True
        )
    grid = sns.catplot(
        data=data,
        x="condition",
        y="ratio_to_scratch",
        hue="source",
        col="panel",
        kind="bar",
        height=3.0,
        aspect=1.2,
        sharex=False,
    )
    for ax in grid.axes.flat:
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
    grid.set_axis_labels("", "median steps: pretrained / scratch")
    grid.set_titles("{col_name}")
    grid.figure.suptitle(
        f"{experiment}: sample-complexity ratio (lower is better)", y=1.03, fontsize=9
    )
    return grid.figure


def success_heatmaps(pivots: Mapping[str, pd.DataFrame], title: str) -> Figure:
    """Models x environments success (%) heatmaps side by side, one per source (backbone or paper)."""
    n = len(pivots)
    first = next(iter(pivots.values()))
    width = max(4.0, 0.7 * first.shape[1] + 2.0)
    fig, axes = plt.subplots(1, n, figsize=(width * n, 0.45 * first.shape[0] + 1.8), squeeze=False)
    for ax, (name, pivot) in zip(axes[0], pivots.items(), strict=True):
        sns.heatmap(
            pivot,
            ax=ax,
            annot=True,
            fmt=".1f",
            vmin=0,
            vmax=100,
            cmap="viridis",
            cbar=ax is axes[0][-1],
            annot_kws={"fontsize": 7},
        )
        ax.set_title(name)
        ax.set_xlabel("evaluation environment")
        ax.set_ylabel("model (condition)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def mean_success_bars(means: pd.DataFrame, title: str) -> Figure:
    """Mean success over environments per model (the paper's Fig. 7), hue = backbone or paper."""
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * means["condition"].nunique() + 2.0), 3.2))
    sns.barplot(data=means, x="condition", y="mean_success_pct", hue="source", ax=ax)
    ax.set_xlabel("model (condition)")
    ax.set_ylabel("mean success over environments (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    fig.tight_layout()
    return fig


def aggregate_intervals(
    point: Mapping[str, np.ndarray], interval: Mapping[str, np.ndarray], names: list[str]
) -> Figure:
    """rliable's interval-estimate plot: one panel per aggregate, one bar per backbone."""
    fig, _ = plot_utils.plot_interval_estimates(
        point,
        interval,
        metric_names=names,
        algorithms=sorted(point),
        xlabel="final success (%)",
        subfigure_width=3.4,
        row_height=0.8,
        max_ticks=3,
        xlabel_y_coordinate=-0.25 - 0.3 / max(len(point), 1),  # below the ticks for few rows
    )
    fig.subplots_adjust(wspace=0.3)  # the panels' edge tick labels would touch
    return fig


def improvement_probabilities(probs: Mapping[str, float], cis: Mapping[str, np.ndarray]) -> Figure:
    """rliable's probability-of-improvement plot, pairs ``X,Y``."""
    fig, ax = plt.subplots(figsize=(4.5, 0.5 * len(probs) + 1.2))
    plot_utils.plot_probability_of_improvement(
        {k: np.array([v]) for k, v in probs.items()},
        {k: np.asarray(v).reshape(2, 1) for k, v in cis.items()},
        ax=ax,
    )
    fig.tight_layout()
    return fig


def performance_profiles(
    profiles: Mapping[str, np.ndarray], cis: Mapping[str, np.ndarray], taus: np.ndarray
) -> Figure:
    """rliable's performance profiles: fraction of (run, task) scores above tau."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    plot_utils.plot_performance_profiles(
        profiles,
        taus,
        performance_profile_cis=cis,
        ax=ax,
        xlabel=r"final success $\tau$ (%)",
        ylabel=r"fraction of runs with success $> \tau$",
        legend=True,
    )
    fig.tight_layout()
    return fig
