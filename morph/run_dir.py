"""The run directory: the files a training run writes, which sweeps and analysis read.

A run directory holds::

    config.json       everything needed to rerun it (the CLI arguments, the resolved configs,
                      parameter counts, the command line, the morph version)
    metrics.csv       long format, one row per (step, morphology, metric): see METRIC_COLUMNS
    eval.csv          the final evaluation (see EVAL_COLUMNS), written by train and by evaluate
    checkpoint.pt     the latest checkpoint, replaced atomically (see morph.checkpoint)
    done.json         written last, atomically, when the run finished: its presence means done
    run.lock          held by the one process working on the run (see morph.run_lock)
    tb/               TensorBoard event files mirroring metrics.csv (unless --no-tensorboard)
    wandb_id.txt      the Weights & Biases run id (only with --wandb), so a resume continues it

``metrics.csv`` columns: ``step`` (env steps over all arms so far), ``wall_time`` (seconds since the
run first started, summed over resumes), ``morphology`` (a preset name or spec string, or ``all``
for training losses), ``metric`` and ``value``. Metrics written by training: ``success_rate`` and
``mean_return`` (periodic deterministic evaluation, per evaluation morphology), ``episodes``,
``train_success_rate`` and ``train_return`` (per training morphology, from the rollouts),
``critic_loss``, ``actor_loss``, ``alpha`` (per alpha group: morphology ``all`` or a label),
``entropy`` and ``env_steps_per_s``.

Every row can also go to live dashboards, through writers passed to :class:`MetricsWriter` as
``mirrors``: :class:`TensorBoardWriter` (tag ``MORPHOLOGY/METRIC``, e.g. ``env4/success_rate`` or
``all/critic_loss``, at ``step``) and :class:`WandbWriter`. A resumed run hides the events its
killed predecessor wrote after the checkpoint (TensorBoard's ``purge_step``), as
:meth:`MetricsWriter.truncate_after` drops those rows from ``metrics.csv``.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from morph.atomic import atomic_write_bytes, temporary_glob

CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.csv"
EVAL_FILE = "eval.csv"
CHECKPOINT_FILE = "checkpoint.pt"
DONE_FILE = "done.json"
AGENT_FILE = "agent.pt"  # a finished run's agent file (morph.export), where no checkpoint is kept
TENSORBOARD_DIR = "tb"
WANDB_ID_FILE = "wandb_id.txt"

WANDB_DEFAULT_PROJECT: str = "morph"
"""The Weights & Biases project of a run unless ``$WANDB_PROJECT`` names another."""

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


def temporary_files(run_dir: Path, names: Iterable[str] = RUN_FILES) -> list[Path]:
    """The temporary files that atomic writes of ``names`` in ``run_dir`` left behind.

    Every atomic write (:mod:`morph.atomic`, also used by :func:`morph.checkpoint.save_checkpoint`)
    writes ``.<name>.<random>.tmp`` beside the target and removes it unless the process is killed
    during the write; whoever holds the run's lock (:mod:`morph.run_lock`) may delete what is left.
    """
    run_dir = Path(run_dir)
    found: list[Path] = []
    for name in names:
        found += sorted(p for p in run_dir.glob(temporary_glob(name)) if p.is_file())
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


class MetricSink(Protocol):
    """Anything that takes metrics rows as :meth:`MetricsWriter.write` does."""

    def write(
        self, step: int, wall_time: float, rows: Sequence[tuple[str, str, float]]
    ) -> None: ...

    def close(self) -> None: ...


class MetricsWriter:
    """Appends rows to ``metrics.csv``; on resume, drops rows past the checkpoint's step.

    Rows are flushed at once, so a killed run loses nothing written before the kill; rows written
    after the last checkpoint are removed by :meth:`truncate_after` when the run resumes, so the
    file is neither duplicated nor truncated relative to the resumed state. Every row written is
    passed on to each of ``mirrors`` (see :func:`open_mirrors`), which are closed with the file.
    """

    def __init__(self, path: Path, mirrors: Sequence[MetricSink] = ()) -> None:
        self.path = Path(path)
        self.mirrors = tuple(mirrors)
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
        """Append ``(morphology, metric, value)`` rows at ``step`` (and pass them to the mirrors)."""
        rows = list(rows)
        for morphology, metric, value in rows:
            self._writer.writerow(
                (step, f"{wall_time:.3f}", morphology, metric, f"{float(value):.6g}")
            )
        self._file.flush()
        for mirror in self.mirrors:
            mirror.write(step, wall_time, rows)

    def close(self) -> None:
        """Close the file and the mirrors."""
        self._file.close()
        for mirror in self.mirrors:
            mirror.close()


class TensorBoardWriter:
    """Writes metrics rows as TensorBoard scalars, tag ``MORPHOLOGY/METRIC`` at ``step``.

    Args:
        log_dir: the event files' directory (a run's is ``RUN_DIR/tb``).
        purge_step: hide the events at this step and later that earlier sessions wrote into
            ``log_dir`` (``SummaryWriter(purge_step=...)``): a resumed run passes its checkpoint's
            step + 1, a new run 0.
    """

    def __init__(self, log_dir: Path, purge_step: int | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter  # imports tensorboard: only when used

        self._writer = SummaryWriter(log_dir=str(log_dir), purge_step=purge_step)

    def write(self, step: int, wall_time: float, rows: Sequence[tuple[str, str, float]]) -> None:
        """Add one scalar per row and flush, so that a dashboard shows it at once."""
        for morphology, metric, value in rows:
            self._writer.add_scalar(f"{morphology}/{metric}", float(value), global_step=step)
        self._writer.flush()

    def close(self) -> None:
        """Flush and close the event file."""
        self._writer.close()


class WandbWriter:
    """Logs metrics rows to a Weights & Biases run, key ``MORPHOLOGY/METRIC``, at ``step``.

    The run's id is kept in ``RUN_DIR/wandb_id.txt``, so a resumed morph run continues the same
    W&B run (``resume="allow"``); W&B ignores points logged at a step below its latest one, so
    the steps a killed run logged after its checkpoint are not logged twice (an exact resume
    recomputes the same values there).

    Args:
        run_dir: the run directory (W&B's own files go to ``RUN_DIR/wandb``).
        config: the run's ``config.json`` content, stored as the W&B run config.
        resume: continue the W&B run whose id ``wandb_id.txt`` holds, if any.
    """

    def __init__(self, run_dir: Path, config: Mapping[str, Any], resume: bool) -> None:
        import wandb

        run_dir = Path(run_dir)
        id_file = run_dir / WANDB_ID_FILE
        run_id = id_file.read_text().strip() if resume and id_file.exists() else ""
        if not run_id:
            run_id = str(wandb.util.generate_id())
            atomic_write_bytes(id_file, (run_id + "\n").encode())
        self._run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", WANDB_DEFAULT_PROJECT),
            name=run_dir.name,
            id=run_id,
            resume="allow",
            dir=str(run_dir),
            config=dict(config),
        )

    def write(self, step: int, wall_time: float, rows: Sequence[tuple[str, str, float]]) -> None:
        """Log the rows as one W&B step (rows of one step written apart are merged by W&B)."""
        self._run.log({f"{m}/{metric}": float(value) for m, metric, value in rows}, step=step)

    def close(self) -> None:
        """Finish the W&B run."""
        self._run.finish()


def check_mirrors(*, tensorboard: bool, wandb: bool) -> None:
    """Raise a one-line ``ValueError`` if a dashboard asked for lacks its package.

    Called before a run writes anything, so that a missing package does not leave a run
    directory behind.
    """
    if tensorboard and importlib.util.find_spec("tensorboard") is None:
        raise ValueError(
            "TensorBoard logging needs the tensorboard package (pip install tensorboard); "
            "pass --no-tensorboard to train without it"
        )
    if wandb and importlib.util.find_spec("wandb") is None:
        raise ValueError(
            "--wandb needs the wandb package, which is not installed (pip install wandb)"
        )


def open_mirrors(
    run_dir: Path,
    *,
    tensorboard: bool,
    wandb: bool,
    resume_step: int | None,
    config: Mapping[str, Any],
) -> list[MetricSink]:
    """The dashboards a run writes its metrics rows to, besides ``metrics.csv``.

    Args:
        run_dir: the run directory.
        tensorboard: write ``RUN_DIR/tb`` (see :class:`TensorBoardWriter`).
        wandb: log to Weights & Biases (see :class:`WandbWriter`).
        resume_step: the checkpoint's step when the run resumes (events after it, written by the
            killed run, are hidden as its ``metrics.csv`` rows are dropped), None for a new run
            (events of anything that ran in ``run_dir`` before are hidden).
        config: the run's ``config.json`` content (for W&B).
    """
    check_mirrors(tensorboard=tensorboard, wandb=wandb)
    mirrors: list[MetricSink] = []
    if tensorboard:
        purge = 0 if resume_step is None else resume_step + 1
        mirrors.append(TensorBoardWriter(Path(run_dir) / TENSORBOARD_DIR, purge_step=purge))
    if wandb:
        mirrors.append(WandbWriter(Path(run_dir), config, resume=resume_step is not None))
    return mirrors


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
