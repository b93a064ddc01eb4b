"""Markdown and CSV tables, and ours beside the paper's numbers (``baselines/paper_results.csv``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

PAPER_COLUMNS: tuple[str, ...] = (
    "experiment",
    "stage",
    "model",
    "condition",
    "train_envs",
    "eval_env",
    "metric",
    "value",
    "source",
    "note",
)
"""Columns of ``paper_results.csv``: one reported number a row; success rates in percent."""

SC_METRICS: dict[str, str] = {
    "sample_complexity_improvement_pct": "improvement_pct",
    "sample_complexity_reduction_factor": "reduction_factor",
}
"""Paper sample-complexity metrics and the :func:`analysis.stats.summarise_sample_complexity`
column that computes the same quantity from our runs."""


def default_paper_results() -> Path:
    """``baselines/paper_results.csv`` of this checkout."""
    return Path(__file__).resolve().parents[1] / "baselines" / "paper_results.csv"


def load_paper_results(path: str | Path) -> pd.DataFrame:
    """Read the paper's numbers, checking the columns.

    Raises:
        ValueError: when the file is not a CSV, a column of :data:`PAPER_COLUMNS` is missing, or
            a value is not a number.
        OSError: when it cannot be read.
    """
    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ValueError(
            f"{path}: not a CSV of the paper's numbers ({' '.join(str(err).split())})"
        ) from None
    missing = [c for c in PAPER_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing columns {missing}; expected {list(PAPER_COLUMNS)}")
    try:
        frame["value"] = frame["value"].astype(float)
    except ValueError as err:
        raise ValueError(f"{path}: column 'value' must hold numbers ({err})") from None
    return frame[list(PAPER_COLUMNS)]


COMPARISON_COLUMNS: tuple[str, ...] = (
    "experiment",
    "stage",
    "model",
    "condition",
    "eval_env",
    "metric",
    "paper",
    "backbone",
    "variant",
    "ours",
    "ours_q25",
    "ours_q75",
    "n",
    "source",
    "note",
)
"""Columns of :func:`paper_comparison`."""


def canonical_env(name: object) -> object:
    """One name per arm, so that ``1-1`` (a spec as typed) and ``1.0-1.0`` (the label a run
    wrote) match: :attr:`morph.morphology.Morphology.label` of the parsed spec; a name that is not
    a spec (a sampler, a typo) stays as it is."""
    from morph.morphology import parse_spec

    if not isinstance(name, str):
        return name
    try:
        return parse_spec(name).label
    except ValueError:
        return name


def paper_comparison(
    paper: pd.DataFrame, final: pd.DataFrame, sample: pd.DataFrame
) -> pd.DataFrame:
    """Each paper number beside ours, one row per group of seeds that ran it (``n`` 0 and ours
    empty if none did; :func:`not_run` leaves those out).

    Args:
        paper: :func:`load_paper_results`.
        final: :func:`analysis.stats.final_success` (success in percent, mean over seeds).
        sample: :func:`analysis.stats.summarise_sample_complexity`.
    """
    rows = []
    for _, p in paper.iterrows():
        base = {
            "experiment": p["experiment"],
            "stage": p["stage"],
            "model": p["model"],
            "condition": p["condition"],
            "eval_env": p["eval_env"],
            "metric": p["metric"],
            "paper": p["value"],
            "source": p["source"],
            "note": p["note"],
        }
        ours: list[dict[str, object]] = []
        if p["metric"] == "success_rate_pct" and not final.empty:
            m = final[
                (final["experiment"] == p["experiment"])
                & (final["stage"] == p["stage"])
                & (final["condition"] == p["condition"])
                & (final["morphology"].map(canonical_env) == canonical_env(p["eval_env"]))
            ]
            ours = [
                {
                    "backbone": r["backbone"],
                    "variant": r.get("variant", ""),
                    "ours": r["mean_pct"],
                    "ours_q25": r["q25_pct"],
                    "ours_q75": r["q75_pct"],
                    "n": r["n"],
                }
                for _, r in m.iterrows()
            ]
        elif p["metric"] in SC_METRICS and not sample.empty:
            m = sample[
                (sample["experiment"] == p["experiment"])
                & (sample["stage"] == p["stage"])
                & (sample["condition"] == p["condition"])
                & (sample["target"].map(canonical_env) == canonical_env(p["eval_env"]))
            ]
            ours = [
                {
                    "backbone": r["backbone"],
                    "variant": r.get("variant", ""),
                    "ours": r[SC_METRICS[p["metric"]]],
                    "ours_q25": np.nan,
                    "ours_q75": np.nan,
                    "n": r["n"],
                }
                for _, r in m.iterrows()
            ]
        if not ours:
            ours = [
                {
                    "backbone": "",
                    "variant": "",
                    "ours": np.nan,
                    "ours_q25": np.nan,
                    "ours_q75": np.nan,
                    "n": 0,
                }
            ]
        rows += [{**base, **o} for o in ours]
    return pd.DataFrame(rows, columns=list(COMPARISON_COLUMNS))


GROUP_COLUMNS: tuple[str, ...] = (
    "group",
    "experiment",
    "stage",
    "condition",
    "variant",
    "backbone",
    "target",
    "total_steps",
    "parameters",
    "n",
    "seeds",
)
"""Columns of :func:`seed_groups`; ``parameters`` is the actor's and one critic's
(:func:`analysis.load.parameters`)."""


def seed_groups(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per group of seeds of :attr:`analysis.load.RunTable.runs`: its cell, its variant,
    its networks' parameter counts, how many seeds it pools and which."""
    if runs.empty:
        return pd.DataFrame(columns=list(GROUP_COLUMNS))
    rows = []
    for group, g in runs.groupby("group", sort=False):
        first = g.iloc[0]
        rows.append(
            {
                **{c: first.get(c, "") for c in GROUP_COLUMNS[1:-2]},
                "group": group,
                "n": len(g),
                "seeds": ", ".join(str(s) for s in sorted(g["seed"])),
            }
        )
    out = pd.DataFrame(rows, columns=list(GROUP_COLUMNS))
    return out.sort_values(["experiment", "stage", "backbone", "condition", "variant"]).reset_index(
        drop=True
    )


def not_run(comparison: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """The rows of :func:`paper_comparison` that have ours, and a line naming the rest.

    A paper number that no run of the report's selection matches (``n`` 0) is left out of the
    table: the report may select one size or one backbone on purpose. The line lists the
    experiments none of whose numbers ran (``c_sample_complexity (all 3 numbers)``), then the
    (experiment, stage, condition) cells of the others (``... / train-4 (2 numbers)``). Empty
    when every number has ours.
    """
    ran = comparison["n"].fillna(0).astype(int) > 0
    missing = comparison[~ran]
    parts = []
    for exp, g in missing.groupby("experiment", sort=True):
        if not ran[comparison["experiment"] == exp].any():
            parts.append(f"{exp} (all {len(g)} numbers)")
            continue
        for (stage, condition), c in g.groupby(["stage", "condition"], sort=True):
            count = f"{len(c)} number{'s' if len(c) > 1 else ''}"
            parts.append(f"{exp} / {stage} / {condition} ({count})")
    head = "Not in this report's runs (the paper's numbers that no selected run matches): "
    line = head + "; ".join(parts) + "."
    return comparison[ran].reset_index(drop=True), line if parts else ""


INTERVAL_COLUMNS: tuple[str, ...] = (
    "q25",
    "q75",
    "q25_pct",
    "q75_pct",
    "ours_q25",
    "ours_q75",
    "ci_low",
    "ci_high",
    "ci_low_pct",
    "ci_high_pct",
)
"""Bounds of intervals over seeds: shown as :data:`analysis.stats.NO_INTERVAL` in Markdown where
a count column (:data:`COUNT_COLUMNS`) of the row is 1."""

COUNT_COLUMNS: tuple[str, ...] = ("n", "n_runs", "n_x", "n_y")
"""Columns that count the seeds (runs) behind a row."""


def show_no_interval(frame: pd.DataFrame, floatfmt: str = ".1f") -> pd.DataFrame:
    """``frame`` for display: the NaN interval bounds of rows over one seed read
    :data:`analysis.stats.NO_INTERVAL` (the other numbers of those columns formatted with
    ``floatfmt``)."""
    from analysis.stats import NO_INTERVAL

    counts = [c for c in COUNT_COLUMNS if c in frame.columns]
    bounds = [c for c in INTERVAL_COLUMNS if c in frame.columns]
    if frame.empty or not counts or not bounds:
        return frame
    one = np.logical_or.reduce([pd.to_numeric(frame[c], errors="coerce") == 1 for c in counts])
    out = frame.copy()
    for col in bounds:
        values = pd.to_numeric(frame[col], errors="coerce")
        blank = one & values.isna()
        if not blank.any():
            continue
        out[col] = [
            NO_INTERVAL if b else ("nan" if pd.isna(v) else format(v, floatfmt))
            for v, b in zip(values, blank, strict=True)
        ]
    return out


def to_markdown(
    frame: pd.DataFrame, title: str, footer: str, floatfmt: str = ".1f", note: str = ""
) -> str:
    """A Markdown section: a heading, the table (``pandas.to_markdown``), ``note``, the footer.

    Interval bounds of a row over one seed read :data:`analysis.stats.NO_INTERVAL`.
    """
    shown = show_no_interval(frame, floatfmt)
    body = shown.to_markdown(index=False, floatfmt=floatfmt) if not frame.empty else "_(no rows)_"
    if note:
        body += f"\n\n{note}"
    return f"## {title}\n\n{body}\n\n_{footer}_\n"


def write_table(
    frame: pd.DataFrame,
    out_dir: Path,
    stem: str,
    title: str,
    footer: str,
    floatfmt: str = ".1f",
    note: str = "",
) -> list[Path]:
    """Write ``stem.csv`` and ``stem.md`` (with ``note`` and the footer line) under ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{stem}.csv"
    md_path = out_dir / f"{stem}.md"
    frame.to_csv(csv_path, index=False)
    md_path.write_text(to_markdown(frame, title, footer, floatfmt, note))
    return [csv_path, md_path]
