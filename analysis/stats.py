"""Curves, sample complexity and final-success statistics over seeds (pandas/numpy).

Percentiles use numpy's default linear interpolation (``np.percentile``), the same as pandas'
``quantile``: the 25-75 band of ``[100, 200, 300, 400]`` is ``[175, 325]`` around a median 250.
Success is in percent in every output. An interval over seeds needs two seeds: where ``n`` is 1
its bounds are NaN (:data:`NO_INTERVAL` in the Markdown tables), never a zero-width interval.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from analysis.load import RunTable

SUCCESS_METRIC: str = "success_rate"
"""The periodic evaluation metric of ``metrics.csv`` that curves and sample complexity use."""

DEFAULT_THRESHOLD: float = 0.9
"""Success rate that defines sample complexity (the paper's 90 %)."""

NO_INTERVAL: str = "n = 1: no interval"
"""What a table or figure shows in place of an interval over one seed."""

SCRATCH: str = "scratch"
"""The ``condition`` tag of the from-scratch baseline that ratios are taken against."""

PANEL: tuple[str, ...] = ("experiment", "stage", "backbone", "target")
"""Columns identifying one transfer panel; ``condition``, ``variant`` and ``seed`` vary inside it."""

GROUP: tuple[str, ...] = (*PANEL, "condition", "variant")
"""Columns identifying one group of seeds in a panel (:mod:`analysis.load`)."""

CURVE_COLUMNS: tuple[str, ...] = (*GROUP, "seed", "run", "step", "value")
"""Columns of :func:`target_curves` and :func:`align_curves`."""


def target_curves(table: RunTable, metric: str = SUCCESS_METRIC) -> pd.DataFrame:
    """The ``metric`` of each run with a ``target`` tag, on that target morphology, by step."""
    runs = table.runs[table.runs["target"].notna()]
    if runs.empty or table.metrics.empty:
        return pd.DataFrame(columns=list(CURVE_COLUMNS))
    m = table.metrics[table.metrics["metric"] == metric]
    m = m.merge(runs[["run", *GROUP, "seed"]], on="run", how="inner")
    m = m[m["morphology"].astype(str) == m["target"].astype(str)]
    out = m[list(CURVE_COLUMNS[:-2])].copy()
    out["step"] = m["step"].astype(np.int64)
    out["value"] = m["value"].astype(float)
    return (
        out.sort_values(["run", "step"])
        .drop_duplicates(["run", "step"], keep="last")
        .reset_index(drop=True)
    )


def align_curves(curves: pd.DataFrame, group: Sequence[str] = PANEL) -> pd.DataFrame:
    """Put every run of a ``group`` on the union of its steps, by linear interpolation.

    A run is only interpolated between its own first and last evaluation (never extrapolated),
    so seeds with the same evaluation schedule are left exactly as written.
    """
    if curves.empty:
        return curves.copy()
    pieces = []
    for _, g in curves.groupby(list(group), dropna=False, sort=True):
        grid = np.unique(g["step"].to_numpy())  # [S]
        for _, r in g.groupby("run", sort=True):
            steps = r["step"].to_numpy(dtype=float)  # [s]
            values = r["value"].to_numpy(dtype=float)  # [s]
            inside = grid[(grid >= steps.min()) & (grid <= steps.max())]  # [S']
            piece = pd.DataFrame({"step": inside, "value": np.interp(inside, steps, values)})
            for col in CURVE_COLUMNS[:-2]:
                piece[col] = r[col].iloc[0]
            pieces.append(piece[list(CURVE_COLUMNS)])
    return pd.concat(pieces, ignore_index=True)


def no_interval(frame: pd.DataFrame, columns: Sequence[str], n: str = "n") -> pd.DataFrame:
    """``frame`` with ``columns`` NaN in the rows where ``n`` is 1 (no interval over one seed)."""
    out = frame.copy()
    if not out.empty:
        out[list(columns)] = out[list(columns)].astype(float)
        out.loc[out[n] == 1, list(columns)] = np.nan
    return out


def quantile_curves(aligned: pd.DataFrame) -> pd.DataFrame:
    """Median and 25/75 percentiles of success (%) over seeds per group and step."""
    cols = [*GROUP, "step"]
    if aligned.empty:
        return pd.DataFrame(columns=[*cols, "n", "median_pct", "q25_pct", "q75_pct"])
    g = (100.0 * aligned["value"]).groupby([aligned[c] for c in cols], dropna=False)
    out = pd.DataFrame(
        {
            "n": g.size(),
            "median_pct": g.median(),
            "q25_pct": g.quantile(0.25),
            "q75_pct": g.quantile(0.75),
        }
    ).reset_index()
    return no_interval(out, ["q25_pct", "q75_pct"])


def steps_to_threshold(
    steps: Sequence[float], values: Sequence[float], threshold: float, censor_at: float
) -> tuple[float, bool]:
    """The first step whose value is ``>= threshold``, or ``(censor_at, False)`` if none is.

    Args:
        steps: evaluation steps, increasing.
        values: the metric at those steps.
        threshold: e.g. 0.9.
        censor_at: what a run that never reached it counts as (its training length).
    """
    s = np.asarray(steps, dtype=float)  # [S]
    v = np.asarray(values, dtype=float)  # [S]
    hit = np.flatnonzero(v >= threshold)
    if hit.size == 0:
        return float(censor_at), False
    return float(s[hit[0]]), True


def sample_complexity(
    curves: pd.DataFrame, table: RunTable, threshold: float = DEFAULT_THRESHOLD
) -> pd.DataFrame:
    """Steps (and wall-clock seconds) to ``threshold`` per run; runs that never got there count
    as the steps they trained (and their whole wall time): ``done.json``'s step where the runs
    table has it (a run stopped by its wall clock or ``--stop-at-success`` trained fewer than its
    ``total_steps``), else ``total_steps``.

    ``seconds`` is the run's own ``metrics.csv`` ``wall_time`` at its first evaluation at or after
    the crossing step (evaluations included, as the run spent them); for a run that never got
    there, its last ``wall_time``; NaN where the run logged none.

    Returns:
        Columns ``GROUP + seed, run, steps, seconds, reached, budget`` (``budget``: what a run
        that never got there counts as, the steps it trained).
    """
    cols = [*GROUP, "seed", "run", "steps", "seconds", "reached", "budget"]
    if curves.empty:
        return pd.DataFrame(columns=cols)
    runs = table.runs.set_index("run")
    total = runs["steps_done"].where(runs["steps_done"].notna(), runs["total_steps"])
    clock = _evaluation_clock(table)
    rows = []
    for run, r in curves.groupby("run", sort=True):
        r = r.sort_values("step")
        censor = total.get(run)
        if censor is None or pd.isna(censor):
            censor = float(r["step"].max())
        steps, reached = steps_to_threshold(r["step"], r["value"], threshold, float(censor))
        first = r.iloc[0]
        rows.append(
            {
                **{c: first[c] for c in (*GROUP, "seed")},
                "run": run,
                "steps": steps,
                "seconds": _seconds_at(clock.get(run), steps, reached),
                "reached": reached,
                "budget": float(censor),
            }
        )
    return pd.DataFrame(rows, columns=cols)


def _evaluation_clock(table: RunTable) -> dict[str, pd.DataFrame]:
    """Per run, its ``(step, wall_time)`` rows of :data:`SUCCESS_METRIC` (any morphology) and
    its last ``wall_time`` of all rows, sorted by step."""
    m = table.metrics
    if m.empty or "wall_time" not in m.columns:
        return {}
    out = {}
    for run, g in m.groupby("run", sort=False):
        evals = g[g["metric"] == SUCCESS_METRIC][["step", "wall_time"]].astype(float)
        last = pd.DataFrame({"step": [np.inf], "wall_time": [float(g["wall_time"].max())]})
        out[str(run)] = pd.concat([evals.sort_values("step"), last], ignore_index=True)
    return out


def _seconds_at(clock: pd.DataFrame | None, steps: float, reached: bool) -> float:
    """The wall time of the first evaluation at or after ``steps`` (the last wall time of a run
    that never reached the threshold)."""
    if clock is None:
        return float("nan")
    if not reached:
        return float(clock["wall_time"].iloc[-1])
    after = clock[clock["step"] >= steps]
    return float(after["wall_time"].iloc[0])


def iqr_summary(values: Sequence[float]) -> tuple[float, float, float]:
    """``(median, 25th percentile, 75th percentile)`` of ``values``."""
    v = np.asarray(values, dtype=float)  # [n]
    q25, med, q75 = np.percentile(v, [25, 50, 75])
    return float(med), float(q25), float(q75)


def summarise_sample_complexity(per_run: pd.DataFrame) -> pd.DataFrame:
    """Median and IQR of steps-to-threshold per group of seeds (and of the wall-clock seconds:
    ``median_s``, ``q25_s``, ``q75_s``), and the ratio to scratch.

    ``ratio_to_scratch`` is the group's median over the ``scratch`` median of the same panel (the
    scratch group of the same ``variant``, or the panel's one scratch group);
    ``improvement_pct = 100 * (1 - ratio)`` (the paper's "about 35 %") and
    ``reduction_factor = 1 / ratio`` (its "nearly a factor of 10"). A median is exact only when
    more than half of the runs reached the threshold (censored runs are the longest); otherwise
    ``median_censored`` is true, the median is a lower bound, and the ratios involving it are NaN.
    ``q25`` and ``q75`` are NaN for a group of one seed.
    """
    cols = [
        *GROUP,
        "n",
        "n_reached",
        "budget",
        "median",
        "q25",
        "q75",
        "median_s",
        "q25_s",
        "q75_s",
        "median_censored",
        "ratio_to_scratch",
        "improvement_pct",
        "reduction_factor",
    ]
    if per_run.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for key, g in per_run.groupby(list(GROUP), dropna=False, sort=True):
        med, q25, q75 = iqr_summary(g["steps"])
        seconds = g["seconds"].astype(float)
        med_s, q25_s, q75_s = (
            iqr_summary(seconds) if seconds.notna().all() else (np.nan, np.nan, np.nan)
        )
        rows.append(
            {
                **dict(zip(GROUP, key, strict=True)),
                "n": len(g),
                "n_reached": int(g["reached"].sum()),
                "budget": float(g["budget"].max()),
                "median": med,
                "q25": q25,
                "q75": q75,
                "median_s": med_s,
                "q25_s": q25_s,
                "q75_s": q75_s,
                "median_censored": not 2 * int(g["reached"].sum()) > len(g),
            }
        )
    out = pd.DataFrame(rows)
    exact = out["median"].where(~out["median_censored"].astype(bool))
    base = [_scratch_median(out, exact, r) for _, r in out.iterrows()]
    out["ratio_to_scratch"] = exact / np.asarray(base, dtype=float)
    out["improvement_pct"] = 100.0 * (1.0 - out["ratio_to_scratch"])
    out["reduction_factor"] = 1.0 / out["ratio_to_scratch"]
    return no_interval(out[cols], ["q25", "q75", "q25_s", "q75_s"])


def _scratch_median(summary: pd.DataFrame, exact: pd.Series, row: pd.Series) -> float:
    """The exact median of ``row``'s scratch group: same panel and variant, else the panel's
    only scratch group; NaN when there is none (or several to choose from)."""
    same_panel = np.logical_and.reduce([summary[c] == row[c] for c in PANEL])
    scratch = summary[same_panel & (summary["condition"] == SCRATCH)]
    pick = scratch[scratch["variant"] == row["variant"]]
    if pick.empty and len(scratch) == 1:
        pick = scratch
    return float(exact[pick.index[0]]) if len(pick) == 1 else float("nan")


FINAL_KEYS: tuple[str, ...] = (
    "experiment",
    "stage",
    "backbone",
    "condition",
    "variant",
    "morphology",
)
"""Columns identifying one cell of the final-success tables."""


def final_success(table: RunTable) -> pd.DataFrame:
    """Final success (``eval.csv``) over seeds, in percent, per group of seeds and morphology."""
    cols = [*FINAL_KEYS, "n", "mean_pct", "median_pct", "q25_pct", "q75_pct"]
    if table.evals.empty or table.runs.empty:
        return pd.DataFrame(columns=cols)
    ev = table.with_runs(table.evals)
    ev = ev.assign(pct=100.0 * ev["success_rate"].astype(float))
    g = ev.groupby(list(FINAL_KEYS), dropna=False, sort=True)["pct"]
    out = pd.DataFrame(
        {
            "n": g.size(),
            "mean_pct": g.mean(),
            "median_pct": g.median(),
            "q25_pct": g.quantile(0.25),
            "q75_pct": g.quantile(0.75),
        }
    ).reset_index()
    return no_interval(out[cols], ["q25_pct", "q75_pct"])


def final_success_runs(table: RunTable) -> pd.DataFrame:
    """Each run's final success (``eval.csv``) and its Wilson 95 % interval, in percent: one row
    per cell of :data:`FINAL_KEYS` and seed (columns ``FINAL_KEYS, seed, run, episodes,
    success_pct, ci_low_pct, ci_high_pct``)."""
    cols = [*FINAL_KEYS, "seed", "run", "episodes", "success_pct", "ci_low_pct", "ci_high_pct"]
    if table.evals.empty or table.runs.empty:
        return pd.DataFrame(columns=cols)
    ev = table.with_runs(table.evals)
    ev = ev.assign(
        success_pct=100.0 * ev["success_rate"].astype(float),
        ci_low_pct=100.0 * ev["success_ci_low"].astype(float),
        ci_high_pct=100.0 * ev["success_ci_high"].astype(float),
    )
    keys = [*FINAL_KEYS, "seed", "run"]
    return ev[cols].sort_values(keys, kind="stable").reset_index(drop=True)


def seed_columns(runs: pd.DataFrame, floatfmt: str = ".1f") -> pd.DataFrame:
    """:func:`final_success_runs` as one row per cell and one column per seed (``seed 0``,
    ``seed 1``, ...), each cell ``success [low, high]``; a seed a cell lacks is left empty.

    A cell holds one run per seed (:mod:`analysis.load` keeps one run of a group per seed); where
    two groups share a cell, their runs of a seed are joined by `` / `` rather than one dropped.
    """
    if runs.empty:
        return pd.DataFrame(columns=list(FINAL_KEYS))

    def cell(row: pd.Series) -> str:
        pct, low, high = (
            format(row[c], floatfmt) for c in ("success_pct", "ci_low_pct", "ci_high_pct")
        )
        return f"{pct} [{low}, {high}]"

    text = runs.assign(text=runs.apply(cell, axis=1))
    keys = list(FINAL_KEYS)
    joined = (
        text.groupby([*keys, "seed"], dropna=False, sort=True)["text"].agg(" / ".join).reset_index()
    )
    wide = joined.pivot(index=keys, columns="seed", values="text").fillna("")
    seeds = sorted(wide.columns, key=int)
    wide = wide[seeds]
    wide.columns = [f"seed {s}" for s in seeds]
    return wide.reset_index()


def mean_over_environments(table: RunTable, experiment: str, stage: str) -> pd.DataFrame:
    """Per run of ``experiment`` / ``stage``: its final success (%) averaged over the
    morphologies its ``eval.csv`` has (columns ``run, backbone, condition, variant, seed,
    mean_pct, n_envs``)."""
    cols = ["run", "backbone", "condition", "variant", "seed"]
    if table.evals.empty or table.runs.empty:
        return pd.DataFrame(columns=[*cols, "mean_pct", "n_envs"])
    ev = table.with_runs(table.evals)
    ev = ev[(ev["experiment"] == experiment) & (ev["stage"] == stage)]
    g = (100.0 * ev["success_rate"].astype(float)).groupby(
        [ev[c] for c in cols], dropna=False, sort=True
    )
    return pd.DataFrame({"mean_pct": g.mean(), "n_envs": g.size()}).reset_index()


def success_pivot(final: pd.DataFrame, value: str = "mean_pct") -> pd.DataFrame:
    """Models x morphologies of one (experiment, stage, backbone) slice of :func:`final_success`.

    A model is its condition, with its variant in brackets where its cell has several groups.
    """
    order = list(dict.fromkeys(final["morphology"]))
    final = final.assign(condition=model_names(final))
    pivot = final.pivot_table(
        index="condition", columns="morphology", values=value, aggfunc="first"
    )
    pivot = pivot.reindex(index=_natural(list(pivot.index)))
    return pivot[[m for m in _natural(order) if m in pivot.columns]]


def _natural(labels: Sequence[str]) -> list[str]:
    """Sort ``env2`` before ``env10``; other labels keep their place after the presets."""

    def key(label: str) -> tuple[int, int, str]:
        if label.startswith("env") and label[3:].isdigit():
            return (0, int(label[3:]), label)
        return (1, 0, label)

    return sorted(labels, key=key)


def model_names(frame: pd.DataFrame, join: str = " ") -> pd.Series:
    """``condition``, or ``condition [variant]`` where the row has a variant (``join`` between)."""
    condition = frame["condition"].astype(str)
    if "variant" not in frame.columns:
        return condition
    variant = frame["variant"].fillna("").astype(str)
    return condition.where(variant == "", condition + join + "[" + variant + "]")
