"""``python -m morph.sweep baselines/NAME.yaml``: expand a sweep YAML and run it.

Example::

    python -m morph.sweep baselines/a_transfer_2+4_to_3.yaml --size smoke --workers 2
    python -m morph.sweep baselines/e_backbones.yaml --executor ray --address auto
    python -m morph.sweep baselines/d_domain_randomisation.yaml --dry-run
    python -m morph.sweep baselines/a_transfer_2+4_to_3.yaml --size cpu-morph --where seed=0
    python -m morph.sweep baselines/a_transfer_2+4_to_3.yaml --size cpu-morph \
        --restore-from docs/results/runs   # a new machine: the collected runs count as done

Exit status: 0 when every run of the sweep (with ``--where``, every selected run) is done, 1 when
some failed or were skipped, 2 for a bad YAML or bad arguments, 128 + N when stopped by signal N
(SIGTERM, SIGINT: the running runs checkpoint and resume in the next sweep).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from morph.cli import HelpFormatter
from morph.run_dir import AGENT_FILE, CHECKPOINT_FILE, DONE_FILE
from morph.signals import exit_code
from morph.sweep.executors import EXECUTORS, make_executor
from morph.sweep.index import INDEX_CSV, STATUS_DONE, RunRecord
from morph.sweep.load import load_sweep
from morph.sweep.restore import RESTORED, restore
from morph.sweep.runner import SweepStopped, plan, run_sweep, summarise
from morph.sweep.schema import DEFAULT_SIZE, RunSpec, Sweep
from morph.sweep.select import parse_where, select

DEFAULT_ROOT: str = "runs"
"""Run root used without ``--root``."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog="python -m morph.sweep",
        description="Expand a sweep YAML (grid x stages) into runs and execute them idempotently.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("yaml", type=Path, help="experiment or composite YAML, e.g. baselines/a_*.yaml")
    p.add_argument(
        "--executor",
        choices=sorted(EXECUTORS),
        default="local",
        help="where runs execute: local (a process pool) or ray",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="runs at once (local) or CPUs of a local Ray (default: the CPU count)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="join this Ray cluster (ray executor), e.g. 'auto' or 'ray://host:10001' "
        "(default: none, start a local Ray)",
    )
    p.add_argument(
        "--size",
        default=DEFAULT_SIZE,
        help="a size of the YAML, e.g. smoke or full",
    )
    p.add_argument(
        "--root", type=Path, default=Path(DEFAULT_ROOT), help="run root: the runs go under it"
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="rerun runs that failed before (not-yet-run runs always run)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="print the runs and what would happen; run and write nothing",
    )
    p.add_argument(
        "--where",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="run only the runs tagged KEY=VALUE (repeat it: values of one key are alternatives, "
        "different keys all apply), and the runs they start from, e.g. --where backbone=gnn "
        "--where seed=0 (default: every run)",
    )
    p.add_argument(
        "--restore-from",
        type=Path,
        default=None,
        metavar="DIR",
        help="first copy the sweep's runs finished in DIR (a folder written by python -m "
        "morph.sweep.collect, e.g. docs/results/runs) into --root where it lacks them, so they "
        "count as done (morph/sweep/restore.py; default: restore nothing)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        sweep = load_sweep(args.yaml, size=args.size)
        only = select(sweep, parse_where(args.where)) if args.where else None
        check_runs(sweep, args.root, only, args.restore_from)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.root.exists() and not args.root.is_dir():
        print(f"error: --root {args.root} is a file; expected a directory", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"error: --workers must be >= 1; got {args.workers}", file=sys.stderr)
        return 2
    to_restore: set[str] = set()  # a dry run's restorable runs (a real run has copied them)
    if args.restore_from is not None:
        try:
            restored = restore(sweep, args.root, args.restore_from, only=only, dry_run=args.dry_run)
        except OSError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        verb = "would restore" if args.dry_run else "restored"
        count = sum(r.action == RESTORED for r in restored)
        print(f"{verb} {count} finished run(s) from {args.restore_from}")
        for r in restored:
            if r.action != RESTORED:
                print(f"  {r.run_id}: {r.action}")
            elif args.dry_run:
                to_restore.add(r.run_id)
    if args.dry_run:
        planned = plan(sweep, args.root, retry_failed=args.retry_failed, only=only)
        for p in planned:
            if only is not None and p.spec.run_id not in only:
                continue
            due_here = p.due and p.spec.run_id not in to_restore
            action = ("resume" if p.resume else "run") if due_here else p.record.status
            action = "restore" if p.spec.run_id in to_restore else action
            print(f"{action:8s} {p.spec.run_id}")
            if due_here:
                args_ = _as_restored(p.record.args, p.spec, to_restore, args)
                print(f"         python -m {p.spec.program} {' '.join(args_)}")
        due = sum(p.due and p.spec.run_id not in to_restore for p in planned)
        shown = len(planned) if only is None else len(only)
        chosen = "" if only is None else f" selected of {len(planned)}"
        print(
            f"{shown} runs{chosen} ({sweep.name}, size {sweep.size}): {due} to run, "
            f"{shown - due} not"
        )
        return 0
    try:
        executor = make_executor(args.executor, workers=args.workers, address=args.address)
    except (ValueError, ImportError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    stopped_by: int | None = None
    try:
        records = run_sweep(
            sweep,
            args.root,
            executor,
            retry_failed=args.retry_failed,
            progress=not args.no_progress,
            only=only,
        )
    except SweepStopped as stopped:
        records, stopped_by = stopped.records, stopped.signum
    finally:
        executor.close()
    if only is not None:
        records = [r for r in records if r.run_id in only]
    counts = summarise(records)
    index = args.root.absolute() / sweep.name / INDEX_CSV
    print(
        f"{sweep.name} ({sweep.size}): "
        + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
        + f"; index {index}"
    )
    for rec in records:
        if rec.status != STATUS_DONE:
            print(f"  {rec.status}: {rec.run_id}: {failure_line(rec)}", file=sys.stderr)
    if stopped_by is not None:
        print(
            "stopped: rerun the same command to resume the interrupted runs and start the rest",
            file=sys.stderr,
        )
        return exit_code(stopped_by)
    return 0 if counts.get(STATUS_DONE, 0) == len(records) else 1


def check_runs(
    sweep: Sweep, root: Path, only: frozenset[str] | None, restore_from: Path | None = None
) -> None:
    """Check the arguments of every (selected) ``morph.train`` run that may still start before
    any does (:func:`morph.train.cli.check_args`), so that a typo in the YAML is one error naming
    the run and the value, at once and in a dry run too, rather than a failed run per grid
    point. Finished runs (``done.json`` in ``root``, or in ``restore_from`` to be restored) are
    never started again, so they are not checked: today's code may refuse what they ran with."""
    from morph.train.cli import build_parser, check_args

    parser = build_parser()
    homes = [root] if restore_from is None else [root, restore_from]
    for spec in sweep.runs:
        if spec.program != "morph.train" or (only is not None and spec.run_id not in only):
            continue
        if any((home / spec.run_id / DONE_FILE).exists() for home in homes):
            continue
        try:
            check_args(spec.command_args(root), parser)
        except ValueError as err:
            raise ValueError(f"{sweep.name}: run {spec.run_id}: {err}") from None


def failure_line(rec: RunRecord) -> str:
    """One line for a run that did not finish: the exit code and the last line its program
    wrote to stderr (its error message), else the record's note."""
    if not rec.error:
        return rec.note
    first, *rest = rec.error.split("\n")  # (not splitlines: a progress bar's \r is no line)
    last = next((line.strip() for line in reversed(rest) if line.strip()), "")
    return f"{first}: {last}" if last else first


def _as_restored(
    argv: list[str], spec: RunSpec, to_restore: set[str], args: argparse.Namespace
) -> list[str]:
    """A dry run's command line as the real run would have it: a fine-tune whose source is to be
    restored with its agent file starts from that file (:meth:`RunSpec.checkpoint_arg`)."""
    if spec.init_kind != "run" or spec.init_from not in to_restore:
        return argv
    if not (args.restore_from / spec.init_from / AGENT_FILE).exists():
        return argv
    source = args.root.absolute() / spec.init_from
    old, new = str(source / CHECKPOINT_FILE), str(source / AGENT_FILE)
    return [new if a == old else a for a in argv]


if __name__ == "__main__":
    sys.exit(main())
