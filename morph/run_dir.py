"""The run directory: the files a training run writes, which sweeps and analysis read.

A run directory holds::

    config.json       everything needed to rerun it (the CLI arguments, the resolved configs,
                      parameter counts, the command line, the morph version)
    metrics.csv       long format, one row per (step, morphology, metric): see METRIC_COLUMNS
    eval.csv          the final evaluation (see EVAL_COLUMNS), written by train and by evaluate
    checkpoint.pt     the latest checkpoint, replaced atomically (see morph.checkpoint)
    done.json         written last, atomically, when the run finished: its presence means done
    run.lock          held by the one process working on the run (see morph.run_lock)

``metrics.csv`` columns: ``step`` (env steps over all arms so far), ``wall_time`` (seconds since the
run first started, summed over resumes), ``morphology`` (a preset name or spec string, or ``all``
for training losses), ``metric`` and ``value``. Metrics written by training: ``success_rate`` and
``mean_return`` (periodic deterministic evaluation, per evaluation morphology), ``episodes``,
``train_success_rate`` and ``train_return`` (per training morphology, from the rollouts),
``critic_loss``, ``actor_loss``, ``alpha`` (per alpha group: morphology ``all`` or a label),
``entropy`` and ``env_steps_per_s``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.csv"
EVAL_FILE = "eval.csv"
CHECKPOINT_FILE = "checkpoint.pt"
DONE_FILE = "done.json"

RUN_FILES: tuple[str, ...] = (CONFIG_FILE, METRICS_FILE, EVAL_FILE, CHECKPOINT_FILE, DONE_FILE)
"""The files a training run writes atomically (through a temporary file beside each)."""

METRIC_COLUMNS: tuple[str, ...] = ("step", "wall_time", "morphology", "metric", "value")
EVAL_COLUMNS: tuple[str, ...] = (
    "morphology",
    "episodes",
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "mean_return",
    "mean_steps_to_success",
)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def temporary_files(run_dir: Path, names: Iterable[str] = RUN_FILES) -> list[Path]:
    """The temporary files that atomic writes of ``names`` in ``run_dir`` left behind.

    :func:`atomic_write_bytes` and :func:`morph.checkpoint.save_checkpoint` write
    ``.<name>.<random>.tmp`` beside the target and remove it unless the process is killed during
    the write; whoever holds the run's lock (:mod:`morph.run_lock`) may delete what is left.
    """
    run_dir = Path(run_dir)
    found: list[Path] = []
    for name in names:
        found += sorted(p for p in run_dir.glob(f".{name}.*.tmp") if p.is_file())
    return found


def remove_temporary_files(run_dir: Path, names: Iterable[str] = RUN_FILES) -> list[Path]:
    """Delete :func:`temporary_files`; returns those removed (call it holding the run's lock)."""
    removed = []
    for path in temporary_files(run_dir, names):
        try:
            path.unlink()
        except FileNotFoundError:
            continue
        removed.append(path)
    return removed


def atomic_write_json(path: Path, payload: Mapping[str, Any]) -> None:
    """Write ``payload`` as indented JSON, atomically."""
    atomic_write_bytes(Path(path), (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode())


def read_json(path: Path) -> dict[str, Any]:
    """Read a JSON object, with a clear error for a missing or malformed file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} must hold a JSON object; got {type(data).__name__}")
    return data


class MetricsWriter:
    """Appends rows to ``metrics.csv``; on resume, drops rows past the checkpoint's step.

    Rows are flushed at once, so a killed run loses nothing written before the kill; rows written
    after the last checkpoint are removed by :meth:`truncate_after` when the run resumes, so the
    file is neither duplicated nor truncated relative to the resumed state.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._file = self.path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(METRIC_COLUMNS)
            self._file.flush()

    @staticmethod
    def truncate_after(path: Path, step: int) -> None:
        """Keep only the header and the rows with ``step <= step`` (atomically)."""
        path = Path(path)
        if not path.exists():
            return
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            return
        header, body = rows[0], rows[1:]
        kept = [r for r in body if len(r) == len(header) and _is_int(r[0]) and int(r[0]) <= step]
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        w.writerows(kept)
        atomic_write_bytes(path, buf.getvalue().encode())

    def write(self, step: int, wall_time: float, rows: Iterable[tuple[str, str, float]]) -> None:
        """Append ``(morphology, metric, value)`` rows at ``step``."""
        for morphology, metric, value in rows:
            self._writer.writerow(
                (step, f"{wall_time:.3f}", morphology, metric, f"{float(value):.6g}")
            )
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def metric_steps(path: Path) -> list[int]:
    """The distinct steps of ``metrics.csv`` rows, sorted (empty when the file does not exist)."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return sorted({int(r[0]) for r in rows[1:] if r and _is_int(r[0])})


def curve_gaps(steps: Iterable[int], end: int, max_gap: int) -> list[tuple[int, int]]:
    """The spans ``(a, b)`` of ``[0, end]`` longer than ``max_gap`` without a metrics row.

    Training rows come every ``log_every`` env steps (at the first vector step at or past each
    multiple), so in a complete ``metrics.csv`` consecutive steps, counted from 0 to the run's
    last step ``end``, are at most ``log_every + num_envs`` apart; a longer span is rows lost
    (a deleted or truncated file resumed from a later checkpoint). Steps past ``end`` are ignored.
    """
    points = [0, *sorted(s for s in set(steps) if 0 < s <= end)]
    if points[-1] != end:
        points.append(end)
    return [(a, b) for a, b in zip(points, points[1:], strict=False) if b - a > max_gap]


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


def write_eval_csv(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """Write evaluation rows (keys :data:`EVAL_COLUMNS`) atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=EVAL_COLUMNS)
    w.writeheader()
    for row in rows:
        w.writerow({k: row[k] for k in EVAL_COLUMNS})
    atomic_write_bytes(Path(path), buf.getvalue().encode())
