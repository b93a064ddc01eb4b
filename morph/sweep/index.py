"""The sweep index: one row per run, ``ROOT/<experiment>/index.csv`` and ``index.json``.

The JSON file is the source of truth (a list of objects with ``args`` a list and ``tags`` a
mapping); the CSV has the same columns with ``args`` and ``tags`` as JSON strings. Writing merges
with what is there, by run id, so the index of an experiment covers every run any sweep of it
(or a composite including it) has seen, each with its latest status.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from morph.atomic import atomic_write_bytes, atomic_write_json

INDEX_CSV: str = "index.csv"
"""File name of the CSV index under ``ROOT/<experiment>/``."""

INDEX_JSON: str = "index.json"
"""File name of the JSON index under ``ROOT/<experiment>/``."""

STATUS_DONE: str = "done"
STATUS_FAILED: str = "failed"
STATUS_SKIPPED: str = "skipped-dependency-failed"
STATUS_PENDING: str = "pending"
STATUS_ELSEWHERE: str = "in-progress-elsewhere"
STATUS_INTERRUPTED: str = "interrupted"
STATUSES: tuple[str, ...] = (
    STATUS_DONE,
    STATUS_FAILED,
    STATUS_SKIPPED,
    STATUS_PENDING,
    STATUS_ELSEWHERE,
    STATUS_INTERRUPTED,
)
"""Run statuses: finished; failed (see ``error``); not run because its dependency failed;
not run yet (interrupted sweep, a dependency interrupted, or a dry run); left alone because
another process holds its run directory, or that of its dependency (another sweep, or a
``morph.train`` started by hand); stopped by SIGTERM or SIGINT, to resume in the next sweep."""

INDEX_COLUMNS: tuple[str, ...] = (
    "run_id",
    "experiment",
    "stage",
    "name",
    "status",
    "run_dir",
    "init_from",
    "args",
    "tags",
    "error",
    "exit_code",
    "wall_time_s",
    "note",
    "updated_at",
)
"""Columns of the index, in order."""


@dataclass
class RunRecord:
    """The index row of one run.

    Attributes:
        run_id: ``<experiment>/<stage>/<name>-<hash8>``.
        experiment: experiment name.
        stage: stage name.
        name: short name.
        status: one of :data:`STATUSES`.
        run_dir: absolute run directory.
        init_from: the dependency's run id, a checkpoint path, or ``""``.
        args: the program's arguments.
        tags: the run's tags.
        error: the failure (exit code and stderr tail), or ``""``.
        exit_code: the last exit code, or ``None``.
        wall_time_s: seconds the last attempt took, or ``None``.
        note: what the sweep did (``ran``, ``already done``, ``resumed``, ...).
        updated_at: ISO time of the last change.
    """

    run_id: str
    experiment: str
    stage: str
    name: str
    status: str
    run_dir: str
    init_from: str = ""
    args: list[str] = field(default_factory=list)
    tags: dict[str, str] = field(default_factory=dict)
    error: str = ""
    exit_code: int | None = None
    wall_time_s: float | None = None
    note: str = ""
    updated_at: str = ""


def read_index(path: str | Path) -> list[RunRecord]:
    """Read ``index.json`` (or the ``index.json`` beside a given ``index.csv``)."""
    path = Path(path)
    if path.name == INDEX_CSV:
        path = path.with_name(INDEX_JSON)
    if path.is_dir():
        path = path / INDEX_JSON
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise ValueError(f"{path} is not a sweep index (expected {{'runs': [...]}})")
    known = set(INDEX_COLUMNS)
    return [RunRecord(**{k: v for k, v in row.items() if k in known}) for row in data["runs"]]


def write_index(directory: str | Path, records: Iterable[RunRecord]) -> Path:
    """Merge ``records`` into ``directory/index.json`` and rewrite ``index.csv``, atomically.

    Returns:
        The path of ``index.csv``.
    """
    directory = Path(directory)
    merged: dict[str, RunRecord] = {r.run_id: r for r in read_index(directory / INDEX_JSON)}
    for record in records:
        merged[record.run_id] = record
    rows = sorted(merged.values(), key=lambda r: r.run_id)
    atomic_write_json(directory / INDEX_JSON, {"runs": [asdict(r) for r in rows]})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=INDEX_COLUMNS)
    writer.writeheader()
    for row in rows:
        flat: dict[str, Any] = asdict(row)
        flat["args"] = json.dumps(row.args)
        flat["tags"] = json.dumps(row.tags, sort_keys=True)
        flat["exit_code"] = "" if row.exit_code is None else row.exit_code
        flat["wall_time_s"] = "" if row.wall_time_s is None else f"{row.wall_time_s:.3f}"
        writer.writerow(flat)
    csv_path = directory / INDEX_CSV
    atomic_write_bytes(csv_path, buf.getvalue().encode())
    return csv_path
