"""Seaborn (and rliable ``plot_utils``) figures, each saved as PNG and PDF with a provenance line.

Every function takes tidy frames from :mod:`analysis.stats` / :mod:`analysis.aggregate`, draws one
figure, and returns it; :func:`save` writes it and closes it. The caller picks the Agg backend.

What every figure says: a title in words (:mod:`analysis.labels`), the number of seeds behind
each line or bar, and what its intervals are (25-75 % of seeds, or rliable's 95 % stratified
bootstrap). Success is in percent. An interval over one seed is not drawn: the figure says
``n = 1: no interval`` in its place. The headline goes above everything drawn and the provenance
line below it, and files are cut to what was drawn (``bbox_inches="tight"``), so no label is
clipped.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from rliable import plot_utils

from analysis import labels
from analysis.diagnostics import Diagnostic
from analysis.stats import NO_INTERVAL, model_names

FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf")
"""Every figure is written in these formats."""

PNG_DPI: int = 150
"""Resolution of the PNG files."""

TICK_SIZE: float = 8.0
"""Font size of the category tick labels (conditions, environments)."""

NOTE_SIZE: float = 7.0
"""Font size of the notes drawn inside axes (``n = 1: no interval``, not reached)."""

BOOTSTRAP_CI: str = "95 % stratified-bootstrap CIs"
"""How the rliable figures name their intervals."""


def save(fig: Figure, out_dir: Path, stem: str, provenance: str) -> list[Path]:
    """Stamp ``provenance`` at the bottom of ``fig``, write ``stem.png`` and ``stem.pdf``, close it."""
    out_dir.mkdir(parents=True, exist_ok=True)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # keep the layout drawn: the texts below are placed on it
    _pin_legends(fig)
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


def _pin_legends(fig: Figure) -> None:
    """Anchor each figure legend where it was drawn, in figure coordinates.

    A legend placed ``outside`` by constrained layout is anchored to the figure's box, which
    ``bbox_inches="tight"`` replaces by the cropped box when it writes the file; the legend then
    moves onto the provenance line. Pinned (and the layout engine off), it stays where the layout
    put it.
    """
    for legend in fig.legends:
        box = legend.get_window_extent().transformed(fig.transFigure.inverted())
        legend.set_bbox_to_anchor(box, transform=fig.transFigure)
        legend.set_loc("center")


def headline(fig: Figure, title: str, subtitle: str = "") -> None:
    """``title`` (and a smaller ``subtitle`` line under it) above everything drawn in ``fig``."""
    fig.canvas.draw()  # lay out (constrained layout, tick labels) before measuring
    box = fig.get_tightbbox()  # inches from the lower left
    x = (box.x0 + box.x1) / 2 / fig.get_figwidth()
    y = box.y1 / fig.get_figheight() + 0.01
    if subtitle:
        sub = fig.text(x, y, subtitle, ha="center", va="bottom", fontsize=8, color="0.25")
        fig.canvas.draw()
        y = sub.get_window_extent().y1 / fig.dpi / fig.get_figheight() + 0.005
    fig.text(x, y, title, ha="center", va="bottom", fontsize=11)


def _panel(frame: pd.DataFrame) -> pd.Series:
    return pd.Series(
        [labels.panel_title(s, t) for s, t in zip(frame["stage"], frame["target"], strict=True)],
        index=frame.index,
    )


def _slot_width(names: Iterable[str], n_bars: int) -> float:
    """Inches one category needs: its bars, or its longest label line at :data:`TICK_SIZE`."""
    longest = max((len(line) for n in names for line in str(n).split("\n")), default=1)
    return max(0.45 * n_bars, 0.075 * longest + 0.2)


def _slots(n_x: int, hues: Sequence[str], width: float = 0.8) -> dict[tuple[int, str], float]:
    """x position of the bar of (x index, hue) in a dodged bar chart."""
    step = width / max(len(hues), 1)
    return {
        (j, h): j - width / 2 + step * (i + 0.5) for j in range(n_x) for i, h in enumerate(hues)
    }


def _spread(x: float, k: int, half: float) -> np.ndarray:
    """``k`` x positions spread over ``x +- half`` (the runs' dots of one bar)."""
    return x + (np.linspace(-half, half, k) if k > 1 else np.zeros(k))  # [k]


def _whisker(ax: plt.Axes, x: float, center: float, low: float, high: float, n: int) -> None:
    """The 25-75 % whisker of a bar, or the :data:`NO_INTERVAL` note where ``n`` is 1."""
    if n >= 2 and np.isfinite(low) and np.isfinite(high):
        ax.errorbar(
            x,
            center,
            yerr=[[center - low], [high - center]],
            color="0.15",
            capsize=3,
            lw=1,
            zorder=4,
        )
    else:
        ax.annotate(
            NO_INTERVAL,
            (x, center),
            xytext=(0, 3),
            textcoords="offset points",
            rotation=90,
            ha="center",
            va="bottom",
            fontsize=NOTE_SIZE - 1,
        )


def transfer_curves(
    aligned: pd.DataFrame, experiment: str, threshold: float | None = None
) -> Figure:
    """Success on the target vs env steps: median over seeds, 25-75 percentile band, per condition.

    One panel per (backbone, stage and target); ``aligned`` is :func:`analysis.stats.align_curves`.
    Each panel title gives the seeds per line; groups of one seed are named, as they have no band.
    """
    data = aligned.assign(
        panel=_panel(aligned),
        success=100.0 * aligned["value"],
        condition=model_names(aligned),
    )
    grid = sns.relplot(
        data=data,
        x="step",
        y="success",
        hue="condition",
        hue_order=sorted(data["condition"].unique()),
        row="backbone",
        col="panel",
        kind="line",
        estimator="median",
        errorbar=("pi", 50),
        height=2.8,
        aspect=1.5,
        facet_kws={"sharex": False, "sharey": True, "margin_titles": False},
    )
    counts = data.groupby(["backbone", "panel", "condition"])["run"].nunique()
    for (backbone, panel), ax in grid.axes_dict.items():
        c = counts.loc[(backbone, panel)] if (backbone, panel) in counts.index else pd.Series()
        title = f"{backbone} | {panel}\n{labels.n_seeds(c)} per line"
        ones = sorted(str(m) for m, k in c.items() if k == 1)
        if ones:
            title += f"\n{NO_INTERVAL} for {', '.join(ones)}"
        ax.set_title(title, fontsize=9)
        if threshold is not None:
            ax.axhline(100.0 * threshold, color="0.5", lw=0.8, ls="--")
            ax.annotate(
                labels.percent(threshold),
                (1.0, 100.0 * threshold),
                xycoords=("axes fraction", "data"),
                xytext=(2, 0),
                textcoords="offset points",
                ha="left",
                va="center",
                fontsize=NOTE_SIZE,
                color="0.35",
            )
    grid.set(ylim=(-3, 103))
    grid.set_axis_labels("env steps (arm-steps)", "success on the target (%)")
    grid.tight_layout()  # room for the two-line panel titles
    headline(
        grid.figure,
        f"{labels.experiment_title(experiment)}: success on the target vs env steps",
        f"line: median over seeds; band: {labels.INTERVAL_IQR}"
        + (
            ""
            if threshold is None
            else f"; dashed: the {labels.percent(threshold)} sample-complexity threshold"
        ),
    )
    return grid.figure


def sample_complexity_bars(
    per_run: pd.DataFrame, summary: pd.DataFrame, experiment: str, threshold: float
) -> Figure:
    """Env steps to ``threshold`` per group: bars are medians, whiskers the 25-75 percentiles,
    dots the runs.

    A group whose median did not reach the threshold (half or more of its runs never did) has no
    bar: it reads "not reached within N steps", N its budget. A run that never got there is an
    open triangle at its budget. ``per_run`` and ``summary`` are
    :func:`analysis.stats.sample_complexity` and :func:`analysis.stats.summarise_sample_complexity`.
    """
    per_run = per_run.assign(panel=_panel(per_run), model=model_names(per_run, "\n"))
    summary = summary.assign(panel=_panel(summary), model=model_names(summary, "\n"))
    panels = sorted(summary["panel"].unique())
    backbones = sorted(summary["backbone"].astype(str).unique())
    palette = dict(zip(backbones, sns.color_palette(n_colors=len(backbones)), strict=True))
    n_models = max(summary.groupby("panel")["model"].nunique())
    width = max(3.2, _slot_width(summary["model"], len(backbones)) * n_models + 1.4)
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(max(width * len(panels), 6.0), 4.6),
        squeeze=False,
        layout="constrained",
    )
    step = 0.8 / len(backbones)
    for ax, panel in zip(axes[0], panels, strict=True):
        s = summary[summary["panel"] == panel]
        r = per_run[per_run["panel"] == panel]
        models = sorted(s["model"].unique())
        slots = _slots(len(models), backbones)
        top = float(s["budget"].max())
        for (j, backbone), x in slots.items():
            cell = s[(s["model"] == models[j]) & (s["backbone"] == backbone)]
            if cell.empty:
                continue
            row = cell.iloc[0]
            runs = r[(r["model"] == models[j]) & (r["backbone"] == backbone)]
            if bool(row["median_censored"]):
                ax.text(
                    x - 0.22 * step,
                    0.02 * top,
                    f"not reached within {labels.steps(row['budget'])} steps "
                    f"({int(row['n_reached'])}/{int(row['n'])} runs)",
                    rotation=90,
                    ha="center",
                    va="bottom",
                    fontsize=NOTE_SIZE,
                    color=palette[backbone],
                )
            else:
                ax.bar(x, row["median"], 0.9 * step, color=palette[backbone], zorder=2)
                _whisker(ax, x, row["median"], row["q25"], row["q75"], int(row["n"]))
            hit = runs[runs["reached"].astype(bool)]
            miss = runs[~runs["reached"].astype(bool)]
            # Without a bar, the note fills the slot's left part: the dots go right of it.
            censored = bool(row["median_censored"])
            dots = x + (0.2 if censored else 0.0) * step
            ax.scatter(
                _spread(dots, len(hit), (0.15 if censored else 0.25) * step),
                hit["steps"],
                s=10,
                color="k",
                zorder=5,
            )
            ax.scatter(
                _spread(dots, len(miss), 0.2 * step),
                miss["budget"],
                s=22,
                marker="^",
                facecolors="none",
                edgecolors="k",
                linewidths=0.8,
                zorder=5,
            )
        ax.set_xticks(range(len(models)), models, fontsize=TICK_SIZE)
        ax.set_xlim(-0.6, len(models) - 0.4)
        ax.set_ylim(0, 1.12 * top)
        ax.set_ylabel(f"env steps to {labels.percent(threshold)} success")
        ax.set_title(f"{panel}\n{labels.n_seeds(s['n'])} per bar", fontsize=9)
        sns.despine(ax=ax)
    handles = [Patch(color=palette[b], label=b) for b in backbones] + [
        Line2D([], [], ls="", marker="o", ms=4, color="k", label="run (reached)"),
        Line2D(
            [],
            [],
            ls="",
            marker="^",
            ms=5,
            mfc="none",
            mec="k",
            label="run not reached (at budget)",
        ),
    ]
    fig.legend(
        handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False
    )
    headline(
        fig,
        f"{labels.experiment_title(experiment)}: env steps to {labels.percent(threshold)} success",
        f"bar: median over seeds; whiskers: {labels.INTERVAL_IQR}; "
        "no bar: the median run did not reach it",
    )
    return fig


def sample_complexity_ratios(
    summary: pd.DataFrame, experiment: str, paper: pd.DataFrame | None = None
) -> Figure:
    """Median steps pretrained / from scratch per group (1 = no gain), beside the paper's if given.

    One bar per (condition, backbone) with a ratio (a censored median has none), labelled with
    its seeds; the paper's reported ratios are bars of their own, without an interval.
    """
    ours = summary[(summary["condition"] != "scratch") & summary["ratio_to_scratch"].notna()]
    data = pd.DataFrame(
        {
            "panel": _panel(ours),
            "condition": model_names(ours, "\n"),
            "source": ours["backbone"].astype(str),
            "ratio_to_scratch": ours["ratio_to_scratch"].astype(float),
            "n": ours["n"].astype(int),
        }
    )
    if paper is not None and not paper.empty:
        data = pd.concat(
            [data, paper[["panel", "condition", "source", "ratio_to_scratch"]].assign(n=0)],
            ignore_index=True,
        )
    panels = sorted(data["panel"].unique())
    sources = sorted(summary["backbone"].astype(str).unique())  # the colours of the other figures
    sources += ["paper"] if (data["source"] == "paper").any() else []
    palette = dict(zip(sources, sns.color_palette(n_colors=len(sources)), strict=True))
    n_models = int(data.groupby("panel")["condition"].nunique().max())
    width = max(3.4, _slot_width(data["condition"], len(sources)) * n_models + 1.4)
    fig, axes = plt.subplots(
        1, len(panels), figsize=(width * len(panels), 3.8), squeeze=False, layout="constrained"
    )
    step = 0.8 / len(sources)
    for ax, panel in zip(axes[0], panels, strict=True):
        d = data[data["panel"] == panel]
        models = sorted(d["condition"].unique())
        for (j, source), x in _slots(len(models), sources).items():
            cell = d[(d["condition"] == models[j]) & (d["source"] == source)]
            if cell.empty:
                continue
            row = cell.iloc[0]
            ax.bar(x, row["ratio_to_scratch"], 0.9 * step, color=palette[source], zorder=2)
            ax.annotate(
                "paper" if source == "paper" else f"n = {int(row['n'])}",
                (x, row["ratio_to_scratch"]),
                xytext=(0, 2),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=NOTE_SIZE - 1,
            )
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--")
        ax.annotate(
            "1 = no gain",
            (1.0, 1.0),
            xycoords=("axes fraction", "data"),
            xytext=(2, 0),
            textcoords="offset points",
            ha="left",
            va="center",
            fontsize=NOTE_SIZE,
            color="0.35",
        )
        ax.set_xticks(range(len(models)), models, fontsize=TICK_SIZE)
        ax.set_xlim(-0.6, len(models) - 0.4)
        ax.set_ylim(0, 1.15 * max(1.0, float(d["ratio_to_scratch"].max())))
        ax.set_ylabel("median steps: pretrained / scratch")
        ax.set_title(panel, fontsize=9)
        sns.despine(ax=ax)
    fig.legend(
        handles=[Patch(color=palette[s], label=s) for s in sources],
        loc="outside lower center",
        ncols=len(sources),
        fontsize=8,
        frameon=False,
    )
    headline(
        fig,
        f"{labels.experiment_title(experiment)}: sample-complexity ratio (lower is better)",
        "median of the group's seeds (n on the bar) over the median of its scratch group; "
        "no interval; paper: the reported ratio",
    )
    return fig


def success_heatmaps(pivots: Mapping[str, pd.DataFrame], title: str, subtitle: str) -> Figure:
    """Models x environments success (%) heatmaps side by side, one per source (backbone or paper)."""
    n = len(pivots)
    first = next(iter(pivots.values()))
    width = max(4.0, 0.85 * max(p.shape[1] for p in pivots.values()) + 2.4)
    fig, axes = plt.subplots(
        1,
        n,
        figsize=(width * n, 0.5 * first.shape[0] + 2.2),
        squeeze=False,
        layout="constrained",
    )
    for ax, (name, pivot) in zip(axes[0], pivots.items(), strict=True):
        shown = pivot.rename(columns=lambda m: labels.morphology_words(m, "\n"))
        sns.heatmap(
            shown,
            ax=ax,
            annot=True,
            fmt=".1f",
            vmin=0,
            vmax=100,
            cmap="viridis",
            cbar=ax is axes[0][-1],
            cbar_kws={"label": "success (%)"},
            annot_kws={"fontsize": 7},
        )
        ax.set_title(name)
        ax.set_xlabel("evaluation environment")
        ax.set_ylabel("model (condition)")
        ax.tick_params(axis="x", labelrotation=0, labelsize=TICK_SIZE)
    headline(fig, title, subtitle)
    return fig


def mean_success_bars(per_seed: pd.DataFrame, paper: pd.DataFrame | None, title: str) -> Figure:
    """Mean success over environments per model (the paper's Fig. 7), one bar per source.

    ``per_seed``: one row per run (``source``, ``condition``, ``mean_pct``, the run's mean over
    the environments); the bar is the mean over seeds, the whiskers the 25-75 percentiles, the
    dots the seeds. ``paper``: one reported number per (``source``, ``condition``), no interval.
    """
    frames = [per_seed.assign(reported=False)]
    if paper is not None and not paper.empty:
        frames.append(paper.assign(reported=True))
    data = pd.concat(frames, ignore_index=True)
    models = sorted(data["condition"].unique())
    sources = list(dict.fromkeys(data["source"]))
    palette = dict(zip(sources, sns.color_palette(n_colors=len(sources)), strict=True))
    fig, ax = plt.subplots(
        figsize=(max(5.5, 0.5 * len(models) * len(sources) + 1.5), 4.2),
        layout="constrained",
    )
    slots = _slots(len(models), sources)
    step = 0.8 / len(sources)
    for (j, source), x in slots.items():
        cell = data[(data["condition"] == models[j]) & (data["source"] == source)]
        if cell.empty:
            continue
        values = cell["mean_pct"].to_numpy(dtype=float)  # [seeds]
        center = float(values.mean())
        ax.bar(x, center, 0.9 * step, color=palette[source], zorder=2)
        if bool(cell["reported"].iloc[0]):
            continue
        low, high = np.percentile(values, [25, 75])
        _whisker(ax, x, center, float(low), float(high), len(values))
        ax.scatter(_spread(x, len(values), 0.25 * step), values, s=10, color="k", zorder=5)
    ax.set_xticks(range(len(models)), models)
    ax.set_xlim(-0.6, len(models) - 0.4)
    ax.set_xlabel("model (condition)")
    ax.set_ylabel("mean success over environments (%)")
    ax.set_ylim(0, 105)
    counts = per_seed.groupby(["source", "condition"])["mean_pct"].size()
    handles = [
        Patch(
            color=palette[s],
            label=f"{s} (reported)"
            if s not in counts.index.get_level_values(0)
            else f"{s} ({labels.n_seeds(counts.loc[s])} per bar)",
        )
        for s in sources
    ]
    fig.legend(
        handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False
    )
    sns.despine(ax=ax)
    headline(
        fig,
        title,
        f"bar: mean over seeds; whiskers: {labels.INTERVAL_IQR}; dots: seeds; "
        "paper: one reported number",
    )
    return fig


def _with_n(names: Iterable[str], n_runs: Mapping[str, int]) -> dict[str, str]:
    return {g: f"{g} ({labels.n_seeds([n_runs[g]])})" for g in names}


def aggregate_intervals(
    point: Mapping[str, np.ndarray],
    interval: Mapping[str, np.ndarray],
    names: list[str],
    n_runs: Mapping[str, int],
    n_tasks: int,
    reps: int,
) -> Figure:
    """rliable's interval-estimate plot: one panel per aggregate, one bar per backbone.

    Bars are the bootstrap intervals; a backbone of one run has none and reads
    :data:`analysis.stats.NO_INTERVAL`.
    """
    shown = _with_n(point, n_runs)
    order = sorted(shown.values())
    fig, axes = plot_utils.plot_interval_estimates(
        {shown[g]: v for g, v in point.items()},
        {shown[g]: v for g, v in interval.items()},
        metric_names=names,
        algorithms=order,
        xlabel="final success (%)",
        subfigure_width=3.6,
        row_height=0.8,
        max_ticks=3,
        xlabel_y_coordinate=-0.25 - 0.3 / max(len(point), 1),  # below the ticks for few rows
    )
    fig.subplots_adjust(wspace=0.35)  # the panels' edge tick labels would touch
    for g, ci in interval.items():
        if not np.isnan(ci).all():
            continue
        row = order.index(shown[g])
        for i, ax in enumerate(np.atleast_1d(axes)):
            ax.annotate(
                NO_INTERVAL,
                (float(point[g][i]), row),
                xytext=(4, 0),
                textcoords="offset points",
                va="center",
                fontsize=9,
            )
    headline(
        fig,
        f"Backbones: aggregate final success over {n_tasks} tasks",
        f"bars: {BOOTSTRAP_CI} ({reps} reps); line: point estimate; "
        "optimality gap: mean shortfall from 100 % (lower is better)",
    )
    return fig


def improvement_probabilities(
    probs: Mapping[str, float],
    cis: Mapping[str, np.ndarray],
    n_runs: Mapping[str, int],
    reps: int,
) -> Figure:
    """rliable's probability-of-improvement plot, pairs ``X,Y``, the backbones named."""
    fig, ax = plt.subplots(figsize=(5.5, 0.6 * len(probs) + 1.4))
    plot_utils.plot_probability_of_improvement(
        {k: np.array([v]) for k, v in probs.items()},
        {k: np.asarray(v).reshape(2, 1) for k, v in cis.items()},
        ax=ax,
        xlabel="P(X > Y): a run of X beats a run of Y",
        left_ylabel="backbone X",
        right_ylabel="backbone Y",
        labelsize="medium",
        ticklabelsize="medium",
    )
    pairs = [k.split(",") for k in probs]
    twin = next(a for a in fig.axes if a is not ax)
    twin.tick_params(axis="x", labelbottom=False, labeltop=False)  # ax has them
    ax.set_yticklabels([_with_n([x], n_runs)[x] for x, _ in pairs], fontsize="medium")
    twin.set_yticklabels([_with_n([y], n_runs)[y] for _, y in pairs], fontsize="medium")
    for row, (key, ci) in enumerate(cis.items()):
        if np.isnan(np.asarray(ci, dtype=float)).all():
            ax.annotate(
                NO_INTERVAL,
                (probs[key], row),
                xytext=(4, 0),
                textcoords="offset points",
                va="center",
                fontsize=8,
            )
    fig.tight_layout()
    headline(fig, "Backbones: probability of improvement", f"{BOOTSTRAP_CI} ({reps} reps)")
    return fig


def performance_profiles(
    profiles: Mapping[str, np.ndarray],
    cis: Mapping[str, np.ndarray],
    taus: np.ndarray,
    n_runs: Mapping[str, int],
    reps: int,
) -> Figure:
    """rliable's performance profiles: fraction of (run, task) scores above tau (%), with bands;
    a backbone of one run has no band (the legend says so)."""
    shown = {
        g: f"{g} ({labels.n_seeds([n_runs[g]])}" + (")" if g in cis else f", {NO_INTERVAL})")
        for g in profiles
    }
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    plot_utils.plot_performance_profiles(
        {shown[g]: p for g, p in profiles.items()},
        taus,
        performance_profile_cis={shown[g]: c for g, c in cis.items()},
        ax=ax,
        xlabel=r"final success $\tau$ (%)",
        ylabel=r"fraction of (run, task) pairs above $\tau$",
        legend=True,
        labelsize="medium",
        ticklabelsize="medium",
        legendsize="small",
    )
    fig.tight_layout()
    headline(
        fig,
        "Backbones: performance profiles of final success",
        f"bands: {BOOTSTRAP_CI} ({reps} reps)",
    )
    return fig


def training_diagnostics(
    curves: pd.DataFrame, diagnostics: Sequence[Diagnostic], experiment: str, stage: str
) -> Figure:
    """What SAC logged while training, one panel per diagnostic, one line per model.

    ``curves`` is :func:`analysis.diagnostics.run_curves` for one experiment and stage,
    ``diagnostics`` the :class:`analysis.diagnostics.Diagnostic` s to draw, in panel order. Line:
    median over seeds per step bin; band: 25-75 % of seeds (none over one seed).
    """
    shown = [d for d in diagnostics if (curves["metric"] == d.metric).any()]
    model = curves["backbone"].astype(str) + " " + model_names(curves)
    if curves["target"].nunique(dropna=False) > 1:  # groups that differ by target only
        model = model + " on " + curves["target"].astype(str)
    data = curves.assign(
        model=model, panel=curves["metric"].map({d.metric: d.label for d in shown})
    )
    order = [d.label for d in shown]
    models = sorted(data["model"].unique())
    grid = sns.relplot(
        data=data,
        x="bin",
        y="value",
        hue="model",
        hue_order=models,
        col="panel",
        col_order=order,
        col_wrap=min(3, len(order)),
        kind="line",
        estimator="median",
        errorbar=("pi", 50),
        height=2.6,
        aspect=1.35,
        facet_kws={"sharex": True, "sharey": False},
    )
    for d in shown:
        ax = grid.axes_dict[d.label]
        ax.set_title(d.label, fontsize=9)
        ax.set_ylabel("")
        if d.log:
            ax.set_yscale("log")
    grid.set_xlabels("env steps (arm-steps)")
    grid.tight_layout()
    seeds = data.groupby("model")["run"].nunique()
    ones = sorted(m for m, k in seeds.items() if k == 1)
    headline(
        grid.figure,
        f"{labels.experiment_title(experiment)}, {labels.stage_words(stage)}: "
        "what SAC logged while training",
        f"line: median over seeds per step bin; band: {labels.INTERVAL_IQR}; "
        f"{labels.n_seeds(seeds)} per model"
        + (f"; {NO_INTERVAL} for {', '.join(ones)}" if ones else ""),
    )
    return grid.figure
