"""``python -m analysis.report RUNS_DIR --out DIR``: figures and tables from run directories.

Writes under ``DIR``:

* ``runs.{csv,md}``: the runs read (experiment, stage, condition, backbone, seed, group, ...);
* ``seed_groups.{csv,md}``: the groups of runs pooled as seeds (:mod:`analysis.load`);
* ``final_success.{csv,md}``: final success (``eval.csv``) over seeds per cell, in percent;
  ``final_success_runs.csv`` and ``final_success_by_seed.{csv,md}``: each run's, one column per
  seed, with its Wilson interval;
* ``transfer_curves.csv`` and ``transfer_curves_<experiment>.{png,pdf}``: success on the target
  versus env steps, median and 25-75 percentiles over seeds, per condition;
* ``sample_complexity_runs.csv``, ``sample_complexity.{csv,md}``,
  ``sample_complexity_<experiment>.{png,pdf}`` and ``sample_complexity_ratio_<experiment>.*``;
* ``success_heatmap_<experiment>_<stage>.*`` and ``mean_success_<experiment>_<stage>.*``: the
  models x environments table (the paper's Table II), ours per backbone beside the paper's;
* ``paper_comparison.{csv,md}``: every number of ``baselines/paper_results.csv`` that we ran,
  beside ours, and one line naming those not run;
* ``backbones_aggregates.{csv,md,png,pdf}``, ``backbones_by_experiment.{csv,md}``,
  ``backbones_improvement_probability.*``, ``backbones_performance_profile.*``: rliable;
* ``report.md`` (everything, with notes on what was skipped) and ``PROVENANCE.md``.

Every Markdown file ends with the command that produced it; every figure carries it in a footer.
A report run again into the same ``DIR`` removes the files the previous one listed in its
``PROVENANCE.md`` (with the digest of what it wrote) and this one did not write, where they are
unchanged, so the folder does not mix two reports; other files (a hand-written ``README.md``) are
left alone.
"""

from __future__ import annotations

import argparse
import datetime as dt
import hashlib
import re
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from analysis import aggregate, diagnostics, labels, stats, tables
from analysis.load import RunTable, load_runs, only_arms, relative_to, same_task
from morph.cli import HelpFormatter
from morph.provenance import git_commit

PROFILE_TAUS: int = 21
"""Thresholds (% success) of the performance profiles: ``np.linspace(0, 100, PROFILE_TAUS)``."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog="python -m analysis.report",
        description="Figures and tables from run directories.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("runs_dir", type=Path, help="root to walk for run directories (config.json)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--reps",
        type=int,
        default=aggregate.DEFAULT_REPS,
        help="bootstrap replications",
    )
    p.add_argument(
        "--bootstrap-seed",
        type=int,
        default=aggregate.DEFAULT_BOOTSTRAP_SEED,
        help="seed of every bootstrap",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=stats.DEFAULT_THRESHOLD,
        help="success rate (0-1) whose first crossing is a run's sample complexity",
    )
    p.add_argument(
        "--paper",
        type=Path,
        default=None,
        help="the paper's numbers (default: baselines/paper_results.csv)",
    )
    p.add_argument(
        "--where",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="keep runs with this tag, e.g. size=full; repeatable: every key must match, and a "
        "key given again accepts either value, as with morph.sweep --where (default: every run)",
    )
    p.add_argument(
        "--include-unfinished", action="store_true", help="also read runs without done.json"
    )
    p.add_argument(
        "--same-task",
        action="append",
        default=[],
        metavar="NEW=OLD",
        help="read the runs of condition NEW as condition OLD, so that their models (which must "
        "differ, e.g. gru+morph2 and gru+morph2+reach) are compared on one task, e.g. "
        "dr-reach=dr (repeatable; default: none)",
    )
    p.add_argument(
        "--arms",
        action="append",
        default=[],
        metavar="ARM[,ARM...]",
        help="keep the evaluations on these test arms only (names or specs as given to "
        "--eval-envs, e.g. 1-1-1-1-1,1-1-1-1-1-1), so that every table and aggregate is over "
        "that split (repeatable; default: every arm)",
    )
    return p


def _safe_stem(stem: str) -> str:
    """A file name stem of letters, digits and ``_.+=-`` (``gru[paper]`` becomes ``gru-paper``)."""
    return re.sub(r"[^A-Za-z0-9_.+=-]+", "-", stem).strip("-")


def _kv(items: Sequence[str], flag: str = "--where") -> dict[str, str | tuple[str, ...]]:
    """``KEY=VALUE`` items as ``{KEY: VALUE}``, or ``{KEY: (VALUE, ...)}`` for a repeated key."""
    out: dict[str, tuple[str, ...]] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"{flag} expects KEY=VALUE; got {item!r}")
        out[key] = (*out.get(key, ()), value)
    return {k: v[0] if len(v) == 1 else v for k, v in out.items()}


class _Report:
    """Collects outputs, sections and notes while the report is built."""

    def __init__(self, out: Path, command: str, date: str, n_runs: int, root: Path) -> None:
        self.out = out
        self.command = command
        self.date = date
        self.footer = f"Generated by `{command}` on {date} from {n_runs} runs under {root}."
        self.stamp = f"generated by: {command} ({date})"
        self.files: list[Path] = []
        self.sections: list[str] = []
        self.notes: list[str] = []
        # Read before anything is written: a rebuild rewrites tracked outputs.
        self.commit = git_commit()

    def table(
        self, frame: pd.DataFrame, stem: str, title: str, floatfmt: str = ".1f", note: str = ""
    ) -> None:
        stem = _safe_stem(stem)
        self.files += tables.write_table(frame, self.out, stem, title, self.footer, floatfmt, note)
        self.sections.append(tables.to_markdown(frame, title, self.footer, floatfmt, note))

    def figure(self, fig: object, stem: str, caption: str) -> None:
        from analysis import figures

        stem = _safe_stem(stem)
        self.files += figures.save(fig, self.out, stem, self.stamp)  # type: ignore[arg-type]
        self.sections.append(
            f"![{caption}]({stem}.png)\n\n_{caption} ([PDF]({stem}.pdf)). {self.footer}_\n"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        where = _kv(args.where)
        if args.reps < 1:
            raise ValueError(f"--reps must be >= 1; got {args.reps}")
        if not 0.0 < args.threshold <= 1.0:
            raise ValueError(f"--threshold must be in (0, 1]; got {args.threshold}")
        if args.out.exists() and not args.out.is_dir():
            raise ValueError(f"--out {args.out} is a file; expected a directory")
        if args.paper is not None:
            try:  # a bad file is an error now, not a traceback later
                tables.load_paper_results(args.paper)
            except OSError as err:
                raise ValueError(f"--paper {args.paper}: {err.strerror or err}") from None
        table = load_runs(args.runs_dir, include_unfinished=args.include_unfinished, where=where)
        if not len(table.runs):
            raise ValueError(_no_runs(args.runs_dir, args.where, args.include_unfinished))
        aliases = _kv(args.same_task, "--same-task")
        if any(not isinstance(v, str) for v in aliases.values()):
            raise ValueError("--same-task: each condition NEW may be given once")
        table = same_task(table, {k: str(v) for k, v in aliases.items()})
        if args.arms:
            table = only_arms(table, [a for item in args.arms for a in item.split(",") if a])
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    command = "python -m analysis.report " + shlex.join(argv)
    date = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    build_report(
        table,
        args.out,
        command=command,
        date=date,
        reps=args.reps,
        seed=args.bootstrap_seed,
        threshold=args.threshold,
        paper_path=args.paper,
    )
    for run, spans in sorted(table.gaps.items()):
        steps = ", ".join(f"{a}-{b}" for a, b in spans)
        print(
            f"warning: {run}: its curve has a gap (no metrics between steps {steps})",
            file=sys.stderr,
        )
    print(f"report: {args.out / 'report.md'} ({len(table.runs)} runs)")
    return 0


def _no_runs(root: Path, where: Sequence[str], include_unfinished: bool) -> str:
    """Why a report would be empty, and what to check."""
    runs = "run" if include_unfinished else "finished run (done.json)"
    if where:
        given = " ".join(f"--where {w}" for w in where)
        return (
            f"no {runs} under {root} matches {given}: check each key and value against the runs' "
            'tags (config.json\'s "tags": experiment, condition, size, seed, ...)'
        )
    hint = "" if include_unfinished else " (--include-unfinished also reads runs still going)"
    return f"no {runs} under {root}{hint}"


def build_report(
    table: RunTable,
    out: Path,
    *,
    command: str,
    date: str,
    reps: int = aggregate.DEFAULT_REPS,
    seed: int = aggregate.DEFAULT_BOOTSTRAP_SEED,
    threshold: float = stats.DEFAULT_THRESHOLD,
    paper_path: Path | None = None,
) -> list[Path]:
    """Write every table and figure of ``table`` under ``out``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    from analysis import figures

    out.mkdir(parents=True, exist_ok=True)
    previous = previous_outputs(out)
    rep = _Report(out, command, date, len(table.runs), table.root)
    rep.notes += table.notes
    runs = table.runs.drop(columns=["run_dir"])
    rep.table(runs, "runs", "Runs")
    rep.table(
        tables.seed_groups(table.runs),
        "seed_groups",
        "Seed groups: runs pooled as seeds (everything in config.json but the seed matches)",
    )

    final = stats.final_success(table)
    if final.empty:
        rep.notes.append("final success: no eval.csv rows; skipped")
    else:
        rep.table(final, "final_success", "Final success (%), over seeds")
        per_run = stats.final_success_runs(table)
        per_run.to_csv(out / "final_success_runs.csv", index=False)
        rep.files.append(out / "final_success_runs.csv")
        rep.table(
            stats.seed_columns(per_run),
            "final_success_by_seed",
            "Final success (%) per seed: each run's final evaluation with its Wilson 95 % "
            "interval (eval.csv)",
        )
        rep.table(
            aggregate.condition_intervals(table, reps, seed),
            "condition_iqm",
            f"IQM of final success (%) per model and arm over its seeds (rliable, 95 % bootstrap "
            f"CIs, {reps} reps, seed {seed}; none over one seed)",
        )

    # Transfer curves.
    curves = stats.align_curves(stats.target_curves(table))
    if curves.empty:
        rep.notes.append(
            "transfer curves and sample complexity: no run has a 'target' tag with success_rate rows; skipped"
        )
    else:
        q = stats.quantile_curves(curves)
        q.to_csv(out / "transfer_curves.csv", index=False)
        rep.files.append(out / "transfer_curves.csv")
        for exp, g in curves.groupby("experiment", sort=True):
            rep.figure(
                figures.transfer_curves(g, str(exp), threshold),
                f"transfer_curves_{exp}",
                f"{labels.experiment_title(exp)}: success on the target vs env steps "
                f"(median, {labels.INTERVAL_IQR})",
            )

    # What SAC logged while training: how a group learnt, dipped or collapsed.
    diag = diagnostics.run_curves(table)
    if diag.empty:
        rep.notes.append("training diagnostics: no run has training metrics; skipped")
    else:
        diagnostics.summary(diag).to_csv(out / "training_diagnostics.csv", index=False)
        rep.files.append(out / "training_diagnostics.csv")
        for (exp, stage), g in diag.groupby(["experiment", "stage"], sort=True):
            rep.figure(
                figures.training_diagnostics(g, diagnostics.DIAGNOSTICS, str(exp), str(stage)),
                f"training_diagnostics_{exp}_{stage}",
                f"{labels.experiment_title(exp)}, {labels.stage_words(stage)}: training "
                f"diagnostics per model (median, {labels.INTERVAL_IQR})",
            )

    # Paper numbers.
    paper_path = paper_path or tables.default_paper_results()
    paper = pd.DataFrame(columns=list(tables.PAPER_COLUMNS))
    if paper_path.exists():
        paper = tables.load_paper_results(paper_path)
    else:
        rep.notes.append(f"paper results {paper_path} not found; comparison skipped")

    # Sample complexity.
    per_run = stats.sample_complexity(curves, table, threshold)
    summary = stats.summarise_sample_complexity(per_run)
    if not per_run.empty:
        per_run.to_csv(out / "sample_complexity_runs.csv", index=False)
        rep.files.append(out / "sample_complexity_runs.csv")
        rep.table(
            summary,
            "sample_complexity",
            f"Env steps and wall-clock seconds (_s) to {labels.percent(threshold)} success (median, IQR) and ratio to scratch",
            floatfmt=".3g",
        )
        censored = int((~per_run["reached"].astype(bool)).sum())
        if censored:
            rep.notes.append(
                f"sample complexity: {censored} run(s) never reached {labels.percent(threshold)}; they count as their total steps (a lower bound)"
            )
        for exp, g in per_run.groupby("experiment", sort=True):
            s = summary[summary["experiment"] == exp]
            title = labels.experiment_title(exp)
            rep.figure(
                figures.sample_complexity_bars(g, s, str(exp), threshold),
                f"sample_complexity_{exp}",
                f"{title}: env steps to {labels.percent(threshold)} success "
                f"(median, {labels.INTERVAL_IQR}; groups that did not reach it are marked)",
            )
            if (s["condition"] != stats.SCRATCH).any() and s["ratio_to_scratch"].notna().any():
                rep.figure(
                    figures.sample_complexity_ratios(s, str(exp), _paper_ratios(paper, str(exp))),
                    f"sample_complexity_ratio_{exp}",
                    f"{title}: median steps pretrained / from scratch",
                )
            else:
                rep.notes.append(
                    f"{exp}: no sample-complexity ratio (no pretrained-vs-scratch pair, "
                    "or a median is censored)"
                )

    # Models x environments.
    if not final.empty:
        for (exp, stage), g in final.groupby(["experiment", "stage"], sort=True):
            if g["morphology"].nunique() < 2:
                continue
            where = f"{labels.experiment_title(exp)}, {labels.stage_words(stage)}"
            pivots = {
                f"ours: {b}": stats.success_pivot(gb) for b, gb in g.groupby("backbone", sort=True)
            }
            p = paper[
                (paper["experiment"] == exp)
                & (paper["stage"] == stage)
                & (paper["metric"] == "success_rate_pct")
            ]
            paper_means = None
            if not p.empty:
                pp = p.rename(columns={"value": "mean_pct"}).assign(
                    morphology=p["eval_env"].map(tables.canonical_env)
                )
                pivots["paper"] = stats.success_pivot(pp)
                paper_means = pd.DataFrame(
                    {
                        "source": "paper",
                        "condition": pivots["paper"].index,
                        "mean_pct": pivots["paper"].mean(axis=1).to_numpy(),
                    }
                )
            rep.figure(
                figures.success_heatmaps(
                    pivots,
                    f"{where}: final success (%) per model and environment",
                    f"ours: mean over {labels.n_seeds(g['n'])} per cell, no interval shown "
                    "(quartiles in final_success.md); paper: the reported number",
                ),
                f"success_heatmap_{exp}_{stage}",
                f"{where}: models x environments final success (%)",
            )
            per_seed = stats.mean_over_environments(table, str(exp), str(stage))
            per_seed = per_seed.assign(
                source="ours: " + per_seed["backbone"].astype(str),
                condition=stats.model_names(per_seed),
            )
            rep.figure(
                figures.mean_success_bars(
                    per_seed, paper_means, f"{where}: mean final success over environments"
                ),
                f"mean_success_{exp}_{stage}",
                f"{where}: mean final success over environments per model",
            )
            for b, gb in g.groupby("backbone", sort=True):
                rep.table(
                    stats.success_pivot(gb).reset_index(),
                    f"success_table_{exp}_{stage}_{b}",
                    f"{where}, {b}: final success (%) by model and environment",
                )

    # Ours beside the paper.
    if not paper.empty:
        comparison, missing = tables.not_run(tables.paper_comparison(paper, final, summary))
        if missing:
            rep.notes.append(f"paper comparison: {missing}")
        rep.table(comparison, "paper_comparison", "Ours beside the paper", note=missing)

    _backbone_section(table, rep, reps, seed)

    (out / "report.md").write_text(_report_md(rep))
    rep.files.append(out / "report.md")
    (out / "PROVENANCE.md").write_text(
        _provenance_md(rep, table, reps, seed, threshold, paper_path)
    )
    rep.files.append(out / "PROVENANCE.md")
    remove_stale(out, previous, rep.files)
    return rep.files


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def previous_outputs(out: Path) -> dict[str, str]:
    """The files an earlier report listed under "Outputs" in ``out/PROVENANCE.md``, each with
    the digest of the content it wrote (the list's lines up to the first that is not an item;
    items without a digest, as older reports wrote them, are left out)."""
    path = out / "PROVENANCE.md"
    if not path.is_file():
        return {}
    _, found, rest = path.read_text().partition("\n## Outputs\n")
    if not found:
        return {}
    listed: dict[str, str] = {}
    for line in rest.lstrip("\n").splitlines():
        item = _OUTPUT_ITEM.match(line)
        if item is None:
            if not line.startswith("- "):
                break
            continue
        listed[item["name"]] = item["digest"]
    return listed


_OUTPUT_ITEM = re.compile(r"^- (?P<name>[A-Za-z0-9_.+=-]+) `sha256:(?P<digest>[0-9a-f]{16})`$")
"""An output line of ``PROVENANCE.md``: a file name (stems through :func:`_safe_stem`) and the
first 16 hex digits of the SHA-256 of what the report wrote."""


def remove_stale(out: Path, previous: Mapping[str, str], written: Sequence[Path]) -> list[Path]:
    """Delete the files an earlier report wrote in ``out`` that this one did not (a table whose
    runs are no longer selected, say), so the folder holds one report. Only a file whose content
    is still what that report wrote (its digest) goes: anything else, a hand-written
    ``README.md`` or an output edited since, stays. Returns the files removed."""
    keep = {p.name for p in written}
    removed = []
    for name, digest in previous.items():
        path = out / name
        if name in keep or not path.is_file() or _digest(path) != digest:
            continue
        path.unlink()
        removed.append(path)
        print(f"removed {path}: written by the previous report, not by this one")
    return removed


def _paper_ratios(paper: pd.DataFrame, experiment: str) -> pd.DataFrame:
    p = paper[(paper["experiment"] == experiment) & paper["metric"].isin(list(tables.SC_METRICS))]
    if p.empty:
        return pd.DataFrame(columns=["panel", "condition", "source", "ratio_to_scratch"])
    ratio = np.where(
        p["metric"] == "sample_complexity_reduction_factor",
        1.0 / p["value"],
        1.0 - p["value"] / 100.0,
    )
    return pd.DataFrame(
        {
            "panel": [
                labels.panel_title(st, tables.canonical_env(e))
                for st, e in zip(p["stage"], p["eval_env"], strict=True)
            ],
            "condition": p["condition"],
            "source": "paper",
            "ratio_to_scratch": ratio,
        }
    )


def _backbone_section(table: RunTable, rep: _Report, reps: int, seed: int) -> None:
    from analysis import figures

    score_set = aggregate.score_matrices(table)
    rep.notes += list(score_set.notes)
    if not score_set.scores:
        rep.notes.append("backbone comparison: no scores; skipped")
        return
    point, interval = _aggregate_table(
        rep, score_set, "backbones_aggregates", "final success", reps, seed
    )
    n_runs = {g: int(m.shape[0]) for g, m in score_set.scores.items()}
    rep.figure(
        figures.aggregate_intervals(
            point, interval, list(aggregate.AGGREGATES), n_runs, len(score_set.tasks), reps
        ),
        "backbones_aggregates",
        "Backbones: IQM, median, mean, optimality gap of final success (95 % CIs)",
    )
    by_exp = []
    for exp in sorted(table.runs["experiment"].unique()):
        sub = aggregate.score_matrices(table, experiments=[exp])
        if sub.scores:
            a, _, _ = aggregate.aggregate_intervals(sub.scores, reps, seed)
            a = a[a["aggregate"] == "IQM"].assign(experiment=exp)
            by_exp.append(a)
    if by_exp:
        rep.table(
            pd.concat(by_exp, ignore_index=True).rename(columns=_PCT_COLUMNS),
            "backbones_by_experiment",
            "Backbones: IQM of final success (%) per experiment (95 % CIs)",
            floatfmt=".1f",
        )
    if len(score_set.scores) < 2:
        rep.notes.append("probability of improvement: needs two or more backbones; skipped")
    else:
        probs, cis = _improvement_table(
            rep, score_set, "backbones_improvement_probability", "", reps, seed
        )
        rep.figure(
            figures.improvement_probabilities(probs, cis, n_runs, reps),
            "backbones_improvement_probability",
            "Backbones: probability of improvement",
        )
    auc = aggregate.score_matrices(table, score="auc")
    if auc.scores:
        what = "mean success over the periodic evaluations (the normalised area under the curve)"
        _aggregate_table(rep, auc, "backbones_auc_aggregates", what, reps, seed)
        if len(auc.scores) >= 2:
            stem, of = "backbones_auc_improvement_probability", " of the mean periodic success"
            _improvement_table(rep, auc, stem, of, reps, seed)
    taus = np.linspace(0.0, 100.0, PROFILE_TAUS)
    profiles, pcis = aggregate.performance_profiles(score_set.scores, taus, reps, seed)
    rep.figure(
        figures.performance_profiles(profiles, pcis, taus, n_runs, reps),
        "backbones_performance_profile",
        "Backbones: performance profiles of final success (95 % bands)",
    )


def _aggregate_table(
    rep: _Report, score_set: aggregate.ScoreSet, stem: str, what: str, reps: int, seed: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Write the rliable aggregates of ``score_set`` as table ``stem``; returns their point
    estimates and intervals (for a figure)."""
    agg, point, interval = aggregate.aggregate_intervals(score_set.scores, reps, seed)
    rep.table(
        agg.rename(columns=_PCT_COLUMNS),
        stem,
        f"Backbones: aggregate {what} (%) over {len(score_set.tasks)} tasks (rliable, 95 % stratified-bootstrap CIs, {reps} reps, seed {seed})",
        floatfmt=".1f",
    )
    return point, interval


def _improvement_table(
    rep: _Report, score_set: aggregate.ScoreSet, stem: str, of: str, reps: int, seed: int
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Write the probability of improvement between every pair of ``score_set``'s backbones as
    table ``stem`` (``of`` says of what, after "P(X > Y)"); returns the probabilities and their
    intervals (for a figure)."""
    poi, probs, cis = aggregate.improvement_probabilities(score_set.scores, reps, seed)
    title = f"Backbones: probability of improvement P(X > Y){of} (95 % CIs)"
    rep.table(poi, stem, title, floatfmt=".3f")
    return probs, cis


_PCT_COLUMNS: dict[str, str] = {
    "group": "backbone",
    "estimate": "estimate_pct",
    "ci_low": "ci_low_pct",
    "ci_high": "ci_high_pct",
}
"""The rliable aggregate columns as the report's tables name them (success in percent)."""


def _report_md(rep: _Report) -> str:
    notes = "\n".join(f"- {n}" for n in rep.notes) or "- none"
    body = "\n".join(rep.sections)
    return f"# Report\n\n_{rep.footer}_\n\n## Notes (what was skipped or flagged)\n\n{notes}\n\n{body}\n_{rep.footer}_\n"


def _provenance_md(
    rep: _Report, table: RunTable, reps: int, seed: int, threshold: float, paper: Path
) -> str:
    import morph

    lines = [
        "# Provenance",
        "",
        f"- command: `{rep.command}`",
        f"- date (UTC): {rep.date}",
        f"- morph version: {morph.__version__}, commit {rep.commit}",
        f"- runs directory: {table.root}",
        f"- bootstrap: {reps} replications, numpy global seed {seed}",
        f"- sample-complexity threshold: {threshold}",
        f"- paper numbers: {relative_to(paper, Path.cwd())}",
        "",
        "## Input runs",
        "",
    ]
    lines += [
        f"- {r.run} ({r.experiment} / {r.stage} / {r.condition} / {r.backbone} / seed {r.seed}, "
        f"group {r.group})"
        for r in table.runs.itertuples()
    ]
    lines += ["", "## Outputs", ""]
    lines += [f"- {p.name} `sha256:{_digest(p)}`" for p in rep.files]
    lines += ["- PROVENANCE.md", "", f"_{rep.footer}_", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
