"""Read run directories into long-format pandas tables; only what runs wrote is read.

A run is any directory under the root with a ``config.json`` (see :mod:`morph.run_dir`). Its
identity columns come from ``config.json``: ``backbone``, ``seed`` and the ``tags`` a sweep sets
(``experiment``, ``stage``, ``condition``, ``target``, ``size``); ``backbone`` and ``preset`` give
the model label (:func:`model_label`). Runs without ``done.json`` are
left out unless asked for; unreadable files are skipped with a note, never a crash.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from morph.run_dir import (
    CONFIG_FILE,
    DONE_FILE,
    EVAL_COLUMNS,
    EVAL_FILE,
    METRIC_COLUMNS,
    METRICS_FILE,
    curve_gaps,
    read_json,
)

RUN_COLUMNS: tuple[str, ...] = (
    "run",
    "run_dir",
    "experiment",
    "stage",
    "condition",
    "backbone",
    "preset",
    "seed",
    "target",
    "size",
    "total_steps",
    "init_from",
    "finished",
)
"""Columns of :attr:`RunTable.runs`: ``run`` is the run directory relative to the root;
``backbone`` is the model label of :func:`model_label`."""

DEFAULT_PRESET: str = "default"
"""The preset whose runs are labelled by the bare backbone name."""


def model_label(backbone: object, preset: object) -> str:
    """``gru`` for the default preset (or none recorded), else ``gru[paper]``, ``mlp[tiny]``...

    Runs of one backbone at different sizes are different models; the label keeps them apart in
    every table and figure.
    """
    if preset is None or preset == "" or preset == DEFAULT_PRESET:
        return str(backbone)
    return f"{backbone}[{preset}]"


UNTAGGED: str = "untagged"
"""The experiment of a run whose config has no ``tags.experiment`` (a run made by hand)."""


@dataclass(frozen=True)
class RunTable:
    """Everything read from a root of runs.

    Attributes:
        root: the directory that was walked.
        runs: one row per run (:data:`RUN_COLUMNS`).
        metrics: ``metrics.csv`` of every run, long format, with a ``run`` column.
        evals: ``eval.csv`` of every run, with a ``run`` column.
        notes: what was skipped and why.
        gaps: per run whose ``metrics.csv`` lacks rows it logged (its curve has a hole), the
            spans ``(step_a, step_b)`` without rows (:func:`morph.run_dir.curve_gaps`).
    """

    root: Path
    runs: pd.DataFrame
    metrics: pd.DataFrame
    evals: pd.DataFrame
    notes: tuple[str, ...]
    gaps: Mapping[str, list[tuple[int, int]]] = field(default_factory=dict)

    def with_runs(
        self, frame: pd.DataFrame, columns: tuple[str, ...] = RUN_COLUMNS
    ) -> pd.DataFrame:
        """``frame`` (with a ``run`` column) joined with the run identity columns."""
        keep = [c for c in columns if c not in ("run_dir",)]
        return frame.merge(self.runs[keep], on="run", how="inner")


def _tag(tags: Mapping[str, object], key: str, default: str | None) -> str | None:
    value = tags.get(key)
    return default if value is None or value == "" else str(value)


def relative_to(path: object, base: Path) -> object:
    """``path`` relative to ``base`` (POSIX separators) when it lies under it, else unchanged:
    portable tables and provenance (a sweep passes absolute checkpoint paths)."""
    if not isinstance(path, str | Path) or not str(path):
        return path
    try:
        return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()
    except (OSError, ValueError):
        return path


def load_runs(
    root: str | Path,
    *,
    include_unfinished: bool = False,
    where: Mapping[str, str] | None = None,
) -> RunTable:
    """Walk ``root`` for run directories and read them.

    Args:
        root: the run root (e.g. a sweep's ``--root``).
        include_unfinished: also keep runs without ``done.json`` (partial curves, no eval.csv).
        where: keep only runs whose tag (or identity column) ``key`` equals ``value``.

    Raises:
        FileNotFoundError: if ``root`` is not a directory.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"runs directory {root} does not exist")
    notes: list[str] = []
    rows: list[dict[str, object]] = []
    metric_frames: list[pd.DataFrame] = []
    eval_frames: list[pd.DataFrame] = []
    unfinished = 0
    filtered = 0
    gaps: dict[str, list[tuple[int, int]]] = {}
    for config_path in sorted(root.rglob(CONFIG_FILE)):
        run_dir = config_path.parent
        run = run_dir.relative_to(root).as_posix() or "."
        try:
            config = read_json(config_path)
        except ValueError as err:
            notes.append(f"skipped {run}: {err}")
            continue
        tags = config.get("tags") or {}
        if not isinstance(tags, dict):
            tags = {}
        finished = (run_dir / DONE_FILE).exists()
        init_from = relative_to(config.get("init_from"), root)
        row: dict[str, object] = {
            "run": run,
            "run_dir": str(run_dir),
            "experiment": _tag(tags, "experiment", UNTAGGED),
            "stage": _tag(tags, "stage", "train"),
            "condition": _tag(tags, "condition", "pretrained" if init_from else "scratch"),
            "backbone": model_label(
                config.get("backbone", tags.get("backbone", "?")), config.get("preset")
            ),
            "preset": config.get("preset"),
            "seed": int(config.get("seed", tags.get("seed", -1))),
            "target": _tag(tags, "target", None),
            "size": _tag(tags, "size", None),
            "total_steps": config.get("total_steps"),
            "init_from": init_from,
            "finished": finished,
        }
        if where and any(str(tags.get(k, row.get(k))) != str(v) for k, v in where.items()):
            filtered += 1
            continue
        if not finished and not include_unfinished:
            unfinished += 1
            continue
        rows.append(row)
        frames = _read_csv(run_dir / METRICS_FILE, run, METRIC_COLUMNS, notes)
        metric_frames += frames
        run_gaps = _gaps(config, run_dir, frames)
        if run_gaps:
            gaps[run] = run_gaps
            spans = ", ".join(f"{a}-{b}" for a, b in run_gaps)
            notes.append(
                f"{run}: its curve has a gap: {METRICS_FILE} has no rows between steps {spans} "
                "(rows lost: a deleted or truncated file, resumed)"
            )
        eval_frames += _read_csv(run_dir / EVAL_FILE, run, EVAL_COLUMNS, notes, missing_ok=False)
    if unfinished:
        notes.append(
            f"left out {unfinished} unfinished run(s) (no {DONE_FILE}); see --include-unfinished"
        )
    if filtered:
        notes.append(f"left out {filtered} run(s) not matching {dict(where or {})}")
    if not rows:
        notes.append(f"no finished runs under {root}")
    runs = pd.DataFrame(rows, columns=list(RUN_COLUMNS))
    metrics = _concat(metric_frames, ("run", *METRIC_COLUMNS))
    evals = _concat(eval_frames, ("run", *EVAL_COLUMNS))
    sizes = sorted(str(s) for s in runs["size"].dropna().unique())
    if len(sizes) > 1:
        notes.append(
            f"runs of several sizes are mixed ({', '.join(sizes)}); filter with --where size=NAME"
        )
    return RunTable(root, runs, metrics, evals, tuple(notes), gaps)


def _gaps(
    config: Mapping[str, object], run_dir: Path, frames: list[pd.DataFrame]
) -> list[tuple[int, int]]:
    """The spans of a run's curve without rows, from its logging schedule in ``config.json``
    (``log_every`` and ``num_envs_resolved``; a run that records neither is not checked)."""
    log_every, k = config.get("log_every"), config.get("num_envs_resolved")
    if not isinstance(log_every, int) or not isinstance(k, int) or log_every <= 0 or k <= 0:
        return []
    steps: list[int] = []
    for frame in frames:
        steps += pd.to_numeric(frame["step"], errors="coerce").dropna().astype(int).tolist()
    end = max(steps, default=0)
    if (run_dir / DONE_FILE).exists():
        try:
            done_step = read_json(run_dir / DONE_FILE).get("step")
        except ValueError:
            done_step = None
        if isinstance(done_step, int):
            end = done_step
    return curve_gaps(steps, end, log_every + k)


def _read_csv(
    path: Path, run: str, columns: tuple[str, ...], notes: list[str], *, missing_ok: bool = True
) -> list[pd.DataFrame]:
    if not path.exists():
        if not missing_ok:
            notes.append(f"{run}: no {path.name}")
        return []
    try:
        frame = pd.read_csv(path, dtype={"morphology": str}, keep_default_na=False, na_values=[""])
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        notes.append(f"{run}: unreadable {path.name} ({err.__class__.__name__}); skipped")
        return []
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        notes.append(f"{run}: {path.name} lacks columns {missing}; skipped")
        return []
    frame = frame[list(columns)].copy()
    frame.insert(0, "run", run)
    return [frame]


def _concat(frames: list[pd.DataFrame], columns: tuple[str, ...]) -> pd.DataFrame:
    frames = [f for f in frames if not f.empty]
    if not frames:
        return pd.DataFrame(columns=list(columns))
    return pd.concat(frames, ignore_index=True)
