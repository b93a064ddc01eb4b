"""The scheduler: plan a sweep against what is on disk, run what is due, keep the index current.

Planning (:func:`plan`), for each run in dependency order:

* ``done.json`` exists: ``done``, not rerun;
* another process holds the run's lock (:mod:`morph.run_lock`): ``in-progress-elsewhere``, left
  alone, and so are the runs that depend on it (also ``in-progress-elsewhere``);
* ``error.txt`` exists (a failed earlier attempt): ``failed``, rerun only with ``retry_failed``;
* otherwise: due (with ``--resume`` when ``checkpoint.pt`` is there, i.e. it was interrupted).

The plan is a snapshot; each job checks again under the run's lock (:func:`morph.sweep.jobs.run_job`),
so two sweeps started on one root at once never work on one run together.

Running (:func:`run_sweep`): a due run becomes ready as soon as its dependency is ``done`` (so a
fine-tune can start while other pretraining runs are still going); a run whose dependency failed,
or was itself skipped, becomes ``skipped-dependency-failed``. When the executor has a free slot,
the ready run that comes first in :func:`priority` starts: replicate-major (the lowest seed first),
then a run that other runs start from (the most of them first), then the later stage, then a run
that starts from another before one that does not, then an interrupted run before a fresh one,
then sweep order. So one slot runs a seed as pretraining, its fine-tune, its scratch baseline: a
sweep cut short leaves whole seeds rather than every pretraining and no fine-tune, and within the
seed it was cut in, the pretraining (the zero-shot result) and its fine-tune before the baseline.
Every change is written to the index at once, so a killed sweep leaves an index that is true up
to the kill.

Stopping (SIGTERM, SIGINT, SIGHUP: :mod:`morph.signals`): within a second the sweep starts no
more runs and forwards SIGTERM to the running ones (:meth:`Executor.interrupt <morph.sweep.executors.Executor.interrupt>`),
which write a checkpoint and exit; they become ``interrupted`` (so do the tasks a Ray cluster
had queued), the runs not started stay ``pending``, the index is written, and :func:`run_sweep` raises :class:`SweepStopped`. A run
interrupted on its own (its program got the signal, the sweep did not) is ``interrupted`` too,
and the runs that start from it stay ``pending``. Either way the next sweep resumes them, with no
``--retry-failed``.
"""

from __future__ import annotations

import datetime as dt
import os
import sys
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from tqdm import tqdm

from morph.run_dir import CHECKPOINT_FILE, DONE_FILE
from morph.run_lock import holder
from morph.signals import StopRequest
from morph.sweep.executors import Executor
from morph.sweep.index import (
    STATUS_DONE,
    STATUS_ELSEWHERE,
    STATUS_FAILED,
    STATUS_INTERRUPTED,
    STATUS_PENDING,
    STATUS_SKIPPED,
    RunRecord,
    read_index,
    write_index,
)
from morph.sweep.jobs import ERROR_FILE, Job, JobResult
from morph.sweep.schema import RunSpec, Sweep
from morph.zoo import is_zoo

STOP_POLL_S: float = 1.0
"""How often the scheduler, waiting for its runs, looks whether it was asked to stop."""


class SweepStopped(Exception):
    """The sweep stopped on signal ``signum``; ``records`` are the index rows it wrote."""

    def __init__(self, signum: int, records: list[RunRecord]) -> None:
        super().__init__(f"the sweep stopped on signal {signum}")
        self.signum = signum
        self.records = records


@dataclass(frozen=True)
class PlannedRun:
    """A run and what the sweep will do with it.

    Attributes:
        spec: the run.
        record: its index row as planned (``done``, ``failed`` or ``pending``).
        due: whether it will be started (if its dependency finishes).
        resume: whether it restarts from its own checkpoint.
    """

    spec: RunSpec
    record: RunRecord
    due: bool
    resume: bool


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def _previous(root: Path, experiments: Sequence[str]) -> dict[str, RunRecord]:
    out: dict[str, RunRecord] = {}
    for exp in experiments:
        for rec in read_index(root / exp):
            out[rec.run_id] = rec
    return out


def plan(
    sweep: Sweep,
    root: str | Path,
    *,
    retry_failed: bool = False,
    only: Collection[str] | None = None,
) -> list[PlannedRun]:
    """What :func:`run_sweep` would do, from the files under ``root``; writes nothing.

    With ``only`` (run ids, :func:`morph.sweep.select.select`), a run outside it is never due: it
    keeps its status on disk, ``pending`` with the note ``not selected`` where it has not run.
    """
    root = Path(root).absolute()
    previous = _previous(root, sweep.experiments)
    planned = []
    for spec in sweep.runs:
        run_dir = spec.run_dir(root)
        resume = (run_dir / CHECKPOINT_FILE).exists()
        record = RunRecord(
            run_id=spec.run_id,
            experiment=spec.experiment,
            stage=spec.stage,
            name=spec.name,
            status=STATUS_PENDING,
            run_dir=str(run_dir),
            init_from=spec.init_from or "",
            args=spec.command_args(root, resume=resume),
            tags=dict(spec.tags),
        )
        prev = previous.get(spec.run_id)
        if prev is not None:
            record.exit_code, record.wall_time_s = prev.exit_code, prev.wall_time_s
        due = False
        busy = holder(run_dir)
        if (run_dir / DONE_FILE).exists():
            record.status, record.note = STATUS_DONE, "already done"
            record.args = spec.command_args(root)
        elif busy is not None:
            record.status, record.note = STATUS_ELSEWHERE, str(busy)
        elif (run_dir / ERROR_FILE).exists():
            record.error = (run_dir / ERROR_FILE).read_text().strip()
            record.status = STATUS_FAILED
            record.note = "to retry" if retry_failed else "failed earlier (use --retry-failed)"
            due = retry_failed
        else:
            record.note = "to resume" if resume else "to run"
            due = True
        if due and only is not None and spec.run_id not in only:
            due = False  # left as on disk: pending, or failed (then not retried)
            record.note = NOT_SELECTED if record.status == STATUS_PENDING else "failed earlier"
        if due:
            record.status = STATUS_PENDING
        planned.append(PlannedRun(spec, record, due, resume))
    return planned


NOT_SELECTED: str = "not selected"
"""The note of a run left out by a selection (``--where``) that has yet to run."""


def priority(planned: Sequence[PlannedRun]) -> dict[str, tuple[int, ...]]:
    """Each run's start order among ready runs (smaller starts first); see the module docstring.

    Seeds and stages are ranked by their first appearance in sweep order, so a seed that is not an
    integer and a composite sweep of several experiments rank the same way as a plain grid. A
    run's dependents are the due runs that start from it, directly or through another run.
    """
    seeds: dict[str, int] = {}
    stages: dict[tuple[str, str], int] = {}
    for p in planned:
        seeds.setdefault(p.spec.tags.get("seed", ""), len(seeds))
        stages.setdefault((p.spec.experiment, p.spec.stage), len(stages))
    specs = {p.spec.run_id: p.spec for p in planned}
    dependents = dict.fromkeys(specs, 0)
    for p in planned:
        if not p.due:
            continue
        dep = _parent(p.spec)
        while dep in specs:  # init_from names an earlier stage, so each chain ends
            dependents[dep] += 1
            dep = _parent(specs[dep])
    return {
        p.spec.run_id: (
            seeds[p.spec.tags.get("seed", "")],
            -dependents[p.spec.run_id],
            -stages[(p.spec.experiment, p.spec.stage)],
            0 if _parent(p.spec) is not None else 1,
            0 if p.resume else 1,
            i,
        )
        for i, p in enumerate(planned)
    }


def _parent(spec: RunSpec) -> str | None:
    """The run id ``spec`` starts from, if it starts from a run of the sweep."""
    return spec.init_from if spec.init_kind == "run" else None


def _job(spec: RunSpec, root: Path, resume: bool, cwd: str) -> Job:
    return Job(
        run_id=spec.run_id,
        run_dir=str(spec.run_dir(root)),
        program=spec.program,
        args=tuple(spec.command_args(root, resume=resume)),
        cwd=cwd,
        env=dict(spec.env),
        cpus=spec.resources.cpus,
        gpus=spec.resources.gpus,
        fresh=not resume,
        metadata={"run_id": spec.run_id, "hash": spec.hash, "hash_input": spec.hash_input()},
    )


class _Progress:
    def __init__(self, total: int, name: str, enabled: bool) -> None:
        self.counts = {"done": 0, "failed": 0, "skipped": 0, "elsewhere": 0, "interrupted": 0}
        self.bar = tqdm(total=total, desc=name, unit="run", disable=not enabled, file=sys.stderr)

    def count(self, status: str) -> None:
        key = {
            STATUS_DONE: "done",
            STATUS_FAILED: "failed",
            STATUS_SKIPPED: "skipped",
            STATUS_ELSEWHERE: "elsewhere",
            STATUS_INTERRUPTED: "interrupted",
        }.get(status)
        if key is None:  # pending: not run, and not to run in this sweep
            self.bar.update(1)
            return
        self.counts[key] += 1
        self.bar.update(1)
        self.bar.set_postfix(self.counts, refresh=True)

    def close(self) -> None:
        self.bar.close()


def run_sweep(
    sweep: Sweep,
    root: str | Path,
    executor: Executor,
    *,
    retry_failed: bool = False,
    progress: bool = True,
    only: Collection[str] | None = None,
) -> list[RunRecord]:
    """Run the due runs of ``sweep`` on ``executor`` and write the indices.

    Args:
        sweep: the expanded sweep.
        root: the run root; run directories are ``root/<run_id>``.
        executor: where jobs run (it is not closed here).
        retry_failed: rerun runs that failed in an earlier sweep.
        progress: show a tqdm bar on stderr (done/failed/skipped).
        only: run only these run ids (:func:`plan`); the others stay as they are on disk.

    Returns:
        The index rows of every run of the sweep, in sweep order.

    Raises:
        SweepStopped: on SIGTERM or SIGINT, once the running runs have stopped and the index is
            written.
    """
    root = Path(root).absolute()
    cwd = os.getcwd()
    planned_runs = plan(sweep, root, retry_failed=retry_failed, only=only)
    planned = {p.spec.run_id: p for p in planned_runs}
    order = priority(planned_runs)
    records: dict[str, RunRecord] = {rid: replace(p.record) for rid, p in planned.items()}
    for rec in records.values():
        rec.updated_at = rec.updated_at or _now()
    due = [rid for rid, p in planned.items() if p.due]
    counted = [r for r in records.values() if only is None or r.run_id in only]
    bar = _Progress(len(counted), sweep.name, progress)
    for rec in counted:
        if rec.run_id not in due:
            bar.count(rec.status)

    def save() -> None:
        by_exp: dict[str, list[RunRecord]] = {}
        for rec in records.values():
            by_exp.setdefault(rec.experiment, []).append(rec)
        for exp, recs in by_exp.items():
            write_index(root / exp, recs)
        if sweep.name not in by_exp:
            write_index(root / sweep.name, records.values())

    def finish(rid: str, status: str, **changes: object) -> None:
        rec = records[rid]
        rec.status = status
        for key, value in changes.items():
            setattr(rec, key, value)
        rec.updated_at = _now()
        bar.count(status)

    waiting = list(due)
    running: set[str] = set()

    def start(rid: str) -> None:
        spec = planned[rid].spec
        ckpt = spec.checkpoint_arg(root)
        if ckpt is not None and not is_zoo(ckpt) and not Path(cwd, ckpt).exists():
            finish(
                rid,
                STATUS_FAILED,
                error=f"init_from checkpoint {ckpt} does not exist",
                note="not started",
            )
            return
        executor.submit(_job(spec, root, planned[rid].resume, cwd))
        running.add(rid)
        records[rid].note = "running"

    slots = executor.slots
    stop = StopRequest(
        f"morph.sweep {sweep.name}",
        "stopping the running runs (each writes a checkpoint), starting no more",
    )

    def dispatch() -> None:
        """Skip the waiting runs whose dependency will not be done; start ready ones by priority."""
        if stop.requested:
            for rid in waiting:
                records[rid].note = "not started: the sweep was stopped"
            waiting.clear()
            return
        moved = True
        while moved:  # a skip or a failed start can skip dependents in the next pass
            moved = False
            ready = []
            for rid in list(waiting):
                dep, state = _dependency(planned[rid].spec, records)
                if state == STATUS_PENDING:
                    continue
                if state == STATUS_DONE:
                    ready.append(rid)
                    continue
                waiting.remove(rid)
                moved = True
                if state == STATUS_ELSEWHERE:  # left to the process that has its dependency
                    note = f"dependency {dep} is in progress elsewhere"
                    finish(rid, STATUS_ELSEWHERE, note=note, error="")
                elif state == STATUS_INTERRUPTED:  # it resumes in the next sweep, then this runs
                    finish(rid, STATUS_PENDING, note=f"dependency {dep} interrupted", error="")
                else:
                    finish(rid, STATUS_SKIPPED, note=f"dependency {dep} {state}", error="")
            for rid in sorted(ready, key=order.__getitem__):
                if stop.requested or (slots is not None and len(running) >= slots):
                    break
                waiting.remove(rid)
                moved = True
                start(rid)

    try:
        with stop:
            save()
            forwarded = False
            while True:
                dispatch()
                save()
                if not running:
                    break
                results = executor.wait_any(timeout=STOP_POLL_S)
                while not results and (forwarded or not stop.requested):  # nothing new to write
                    results = executor.wait_any(timeout=STOP_POLL_S)
                if stop.requested and not forwarded:  # (here, not in the handler: Ray re-entry)
                    executor.interrupt()
                    forwarded = True
                for result in results:
                    running.discard(result.run_id)
                    _record_result(records[result.run_id], result, planned[result.run_id].resume)
                    bar.count(records[result.run_id].status)
    finally:
        bar.close()
        for rec in records.values():
            # Another process may have finished it meanwhile: the index should say so.
            if rec.status == STATUS_ELSEWHERE and (Path(rec.run_dir) / DONE_FILE).exists():
                rec.status, rec.note, rec.updated_at = STATUS_DONE, "done elsewhere", _now()
        save()
    rows = [records[r.run_id] for r in sweep.runs]
    if stop.signum is not None:
        raise SweepStopped(stop.signum, rows)
    return rows


def _dependency(spec: RunSpec, records: Mapping[str, RunRecord]) -> tuple[str | None, str]:
    """The dependency's run id and status: ``done`` when there is none to wait for."""
    if spec.init_kind != "run" or spec.init_from is None:
        return None, STATUS_DONE
    rec = records.get(spec.init_from)
    return spec.init_from, STATUS_FAILED if rec is None else rec.status


def _record_result(rec: RunRecord, result: JobResult, resumed: bool) -> None:
    rec.updated_at = _now()
    if result.elsewhere:
        rec.status = STATUS_DONE if result.ok else STATUS_ELSEWHERE
        rec.note, rec.error = result.elsewhere, ""
        return
    rec.note = "resumed" if resumed else "ran"
    rec.exit_code = result.exit_code
    rec.wall_time_s = round(result.wall_time_s, 3)
    if result.interrupted:
        rec.status, rec.error = STATUS_INTERRUPTED, result.error or "interrupted"
    elif result.ok:
        rec.status, rec.error = STATUS_DONE, ""
    else:
        rec.status, rec.error = STATUS_FAILED, result.error or "failed"


def summarise(records: Sequence[RunRecord]) -> Mapping[str, int]:
    """Count records by status."""
    counts: dict[str, int] = {}
    for rec in records:
        counts[rec.status] = counts.get(rec.status, 0) + 1
    return counts
