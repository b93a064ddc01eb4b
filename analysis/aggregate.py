"""Backbone comparison with rliable: IQM and friends with stratified-bootstrap intervals,
probability of improvement, performance profiles.

Scores are success rates in percent, so the optimality gap is taken against 100: the final
evaluation's (``eval.csv``, ``score="final"``), as everywhere in the report, or the mean over a
run's periodic evaluations (``metrics.csv``, ``score="auc"``: the normalised area under the
learning curve, which measures how early and how steadily a run succeeds, and which a late dip
or a lucky last evaluation moves less than it moves the final score). An interval needs two runs: for a group of one run (and a
pair with one) its bounds are NaN, never rliable's zero-width bootstrap. A *task* is one
(experiment, stage, condition, variant, morphology) cell that every compared backbone has; a backbone's
score matrix is ``[seeds, tasks]`` over the seeds that have every task.

Reproducibility: rliable 1.2.0 draws its bootstrap indices from numpy's *global* generator
(``np.random.choice`` in ``StratifiedBootstrap.update_indices``) whatever ``random_state`` is given,
so each estimate runs inside :func:`seeded_numpy`, which seeds the global generator and restores
its state afterwards.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from analysis.load import RunTable
from analysis.stats import FINAL_KEYS, no_interval

TASK_KEYS: tuple[str, ...] = ("experiment", "stage", "condition", "variant", "morphology")
"""Columns that identify one task (``variant``: which group of seeds, :mod:`analysis.load`)."""

SCORES: tuple[str, ...] = ("final", "auc")
"""What :func:`score_matrices` scores: the final evaluation, or the mean periodic evaluation."""

AGGREGATES: tuple[str, ...] = ("IQM", "Median", "Mean", "Optimality gap")
"""rliable aggregates reported, by name (optimality gap below 100 %: lower is better)."""


def aggregate_functions() -> dict[str, object]:
    """rliable's function of each of :data:`AGGREGATES` (rliable is imported here, on first use,
    as it pulls in arch and scipy: the report's ``--help`` stays quick)."""
    from rliable import metrics

    return {
        "IQM": metrics.aggregate_iqm,
        "Median": metrics.aggregate_median,
        "Mean": metrics.aggregate_mean,
        "Optimality gap": functools.partial(metrics.aggregate_optimality_gap, gamma=100.0),
    }


DEFAULT_REPS: int = 2_000
"""Bootstrap replications of ``python -m analysis.report`` (``--reps``)."""

DEFAULT_BOOTSTRAP_SEED: int = 0
"""Seed of numpy's global generator for every bootstrap (``--bootstrap-seed``)."""


@contextlib.contextmanager
def seeded_numpy(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for the block, then restore its previous state."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


@dataclass(frozen=True)
class ScoreSet:
    """Score matrices for rliable.

    Attributes:
        scores: ``[seeds, tasks]`` success (%) per group (backbone).
        tasks: the task keys, in column order.
        seeds: the seeds, in row order, per group.
        notes: what was dropped and why.
    """

    scores: Mapping[str, np.ndarray]
    tasks: tuple[tuple[str, ...], ...]
    seeds: Mapping[str, tuple[int, ...]]
    notes: tuple[str, ...]


def score_matrices(
    table: RunTable,
    by: str = "backbone",
    experiments: Sequence[str] | None = None,
    score: str = "final",
) -> ScoreSet:
    """Build ``[seeds, tasks]`` matrices of success (%) per value of ``by``: the final evaluation
    (``score="final"``) or the mean of each (run, morphology)'s periodic evaluations
    (``score="auc"``)."""
    if score not in SCORES:
        raise ValueError(f"score must be one of {SCORES}; got {score!r}")
    notes: list[str] = []
    if score == "auc":
        m = table.metrics
        curves = m[m["metric"] == "success_rate"] if not m.empty else m
        if curves.empty:
            return ScoreSet({}, (), {}, ("no periodic success_rate rows: nothing to compare",))
        ev = curves.assign(success_rate=curves["value"].astype(float))
        # one evaluation per step: a run that stops right after a periodic evaluation (its wall
        # clock), or is resumed after its final one, has rows twice at that step; the last wins
        ev = ev.drop_duplicates(["run", "morphology", "step"], keep="last")
        ev = ev.groupby(["run", "morphology"], as_index=False)["success_rate"].mean()
        ev = table.with_runs(ev)
    elif table.evals.empty:
        return ScoreSet({}, (), {}, ("no eval.csv rows: nothing to compare",))
    else:
        ev = table.with_runs(table.evals)
    if experiments is not None:
        ev = ev[ev["experiment"].isin(list(experiments))]
    ev = ev.assign(score=100.0 * ev["success_rate"].astype(float))
    groups = sorted(ev[by].astype(str).unique())
    task_sets = [
        {
            tuple(map(str, t))
            for t in ev[ev[by] == g][list(TASK_KEYS)].drop_duplicates().itertuples(index=False)
        }
        for g in groups
    ]
    common = sorted(set.intersection(*task_sets)) if task_sets else []
    dropped = sum(len(s) for s in task_sets) - len(common) * len(groups)
    if dropped:
        notes.append(
            f"{dropped} (group, task) cells not shared by every {by} were left out of the comparison"
        )
    if not common:
        return ScoreSet({}, (), {}, (*notes, f"no task is shared by every {by}"))
    scores: dict[str, np.ndarray] = {}
    seeds: dict[str, tuple[int, ...]] = {}
    for g in groups:
        sub = ev[ev[by] == g]
        key = sub[list(TASK_KEYS)].astype(str).agg("\x1f".join, axis=1)
        sub = sub.assign(task=key)
        wide = sub.pivot_table(index="seed", columns="task", values="score", aggfunc="mean")
        cols = ["\x1f".join(t) for t in common]
        wide = wide.reindex(columns=cols).dropna(axis=0, how="any")
        if wide.empty:
            notes.append(f"{by} {g}: no seed has every shared task; left out")
            continue
        scores[g] = wide.to_numpy(dtype=float)  # [seeds, tasks]
        seeds[g] = tuple(int(s) for s in wide.index)
    return ScoreSet(scores, tuple(common), seeds, tuple(notes))


def aggregate_intervals(
    scores: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = DEFAULT_BOOTSTRAP_SEED
) -> tuple[pd.DataFrame, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """IQM, median, mean and optimality gap with stratified-bootstrap 95 % intervals.

    Returns:
        A long table (group, aggregate, estimate, ci_low, ci_high, n_runs, n_tasks), and rliable's
        point and interval dictionaries (for ``plot_utils.plot_interval_estimates``); a group of
        one run has NaN bounds in both.
    """
    from rliable import library as rly

    funcs = list(aggregate_functions().values())

    def aggregate(x: np.ndarray) -> np.ndarray:
        return np.array([f(x) for f in funcs])  # type: ignore[operator]

    with seeded_numpy(seed):
        point, interval = rly.get_interval_estimates(dict(scores), aggregate, reps=reps)
    interval = {
        g: np.full_like(ci, np.nan, dtype=float) if scores[g].shape[0] < 2 else ci
        for g, ci in interval.items()
    }
    rows = []
    for g, est in point.items():
        for i, name in enumerate(AGGREGATES):
            rows.append(
                {
                    "group": g,
                    "aggregate": name,
                    "estimate": float(est[i]),
                    "ci_low": float(interval[g][0, i]),
                    "ci_high": float(interval[g][1, i]),
                    "n_runs": scores[g].shape[0],
                    "n_tasks": scores[g].shape[1],
                }
            )
    return pd.DataFrame(rows), point, interval


def condition_intervals(
    table: RunTable, reps: int = DEFAULT_REPS, seed: int = DEFAULT_BOOTSTRAP_SEED
) -> pd.DataFrame:
    """The IQM of final success (%) over the seeds of every cell of the final-success table
    (:data:`analysis.stats.FINAL_KEYS`: a model on one arm), with a 95 % bootstrap interval over
    those seeds (rliable, one task per cell).

    Where the backbone comparison pools tasks, this is the per-condition statistic a transfer
    table reports beside each run's Wilson interval: how far the seeds of one model on one arm
    spread (with two or three seeds the IQM is their mean and the interval their range). A cell of
    one run has NaN bounds. Columns: ``FINAL_KEYS``, ``n``, ``iqm_pct``, ``ci_low_pct``,
    ``ci_high_pct``.
    """
    from rliable import library as rly

    columns = [*FINAL_KEYS, "n", "iqm_pct", "ci_low_pct", "ci_high_pct"]
    if table.evals.empty:
        return pd.DataFrame(columns=columns)
    ev = table.with_runs(table.evals)
    ev = ev.assign(score=100.0 * ev["success_rate"].astype(float))
    cells: dict[str, np.ndarray] = {}
    keys: dict[str, tuple[object, ...]] = {}
    for key, g in ev.groupby(list(FINAL_KEYS), dropna=False, sort=True):
        per_seed = g.groupby("seed")["score"].mean().to_numpy(dtype=float)  # [seeds]
        name = "\x1f".join(map(str, key))
        cells[name] = per_seed[:, None]  # [seeds, 1]
        keys[name] = key
    iqm = aggregate_functions()["IQM"]

    def aggregate(x: np.ndarray) -> np.ndarray:
        return np.array([iqm(x)])  # type: ignore[operator]

    with seeded_numpy(seed):
        point, interval = rly.get_interval_estimates(cells, aggregate, reps=reps)
    rows = [
        (*key, cells[n].shape[0], float(point[n][0]), interval[n][0, 0], interval[n][1, 0])
        for n, key in keys.items()
    ]
    out = pd.DataFrame(rows, columns=columns)
    return no_interval(out, ["ci_low_pct", "ci_high_pct"])


def improvement_probabilities(
    scores: Mapping[str, np.ndarray], reps: int = DEFAULT_REPS, seed: int = DEFAULT_BOOTSTRAP_SEED
) -> tuple[pd.DataFrame, dict[str, float], dict[str, np.ndarray]]:
    """P(X > Y) for every pair of groups (X before Y in sorted order), with 95 % intervals.

    Returns:
        A table (x, y, probability, ci_low, ci_high, n_x, n_y) and rliable's dictionaries keyed
        ``"X,Y"``; a pair with a group of one run has NaN bounds.
    """
    from rliable import library as rly
    from rliable import metrics

    pairs = {
        f"{x},{y}": (scores[x], scores[y]) for x, y in itertools.combinations(sorted(scores), 2)
    }
    if not pairs:
        return (
            pd.DataFrame(columns=["x", "y", "probability", "ci_low", "ci_high", "n_x", "n_y"]),
            {},
            {},
        )

    def poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([metrics.probability_of_improvement(a, b)])

    with seeded_numpy(seed):
        point, interval = rly.get_interval_estimates(pairs, poi, reps=reps)
    rows = []
    probs: dict[str, float] = {}
    cis: dict[str, np.ndarray] = {}
    for key, est in point.items():
        x, y = key.split(",")
        ci = np.asarray(interval[key], dtype=float).reshape(2)
        n_x, n_y = scores[x].shape[0], scores[y].shape[0]
        if min(n_x, n_y) < 2:
            ci = np.full(2, np.nan)
        probs[key], cis[key] = float(np.ravel(est)[0]), ci
        rows.append(
            {
                "x": x,
                "y": y,
                "probability": probs[key],
                "ci_low": float(ci[0]),
                "ci_high": float(ci[1]),
                "n_x": n_x,
                "n_y": n_y,
            }
        )
    return pd.DataFrame(rows), probs, cis


def performance_profiles(
    scores: Mapping[str, np.ndarray],
    taus: np.ndarray,
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_BOOTSTRAP_SEED,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Score-distribution performance profiles at ``taus`` with 95 % bands (rliable); a group of
    one run has no band (it is left out of the second dictionary)."""
    from rliable import library as rly

    with seeded_numpy(seed):
        profiles, cis = rly.create_performance_profile(dict(scores), taus, reps=reps)
    return profiles, {g: ci for g, ci in cis.items() if scores[g].shape[0] >= 2}
