"""Restore a sweep's finished runs from collected results: ``python -m morph.sweep ... --restore-from``.

A run root holds checkpoints and replay buffers, which are not kept; a fresh machine or checkout
has only the committed results folder (:mod:`morph.sweep.collect`). Before planning, each run of
the sweep that is finished there (``DIR/<run id>/done.json``) and absent from the root is copied
into the root (its artifacts, ``policy.pt`` and, where collected, ``agent.pt``, plus
``restored.json`` saying from where), so the sweep counts it as done instead of training it again.

A run that a run still to do starts from (``init_from``) is restored only with its agent file,
the critics and temperature a fine-tune loads (:func:`morph.sweep.schema.RunSpec.checkpoint_arg`
passes it as ``--init-from``); without one it is left out, to be trained again, rather than
giving its fine-tunes a policy without critics (and a run left out that way is unfinished,
so its own source may need an agent file in turn). A run the root already has, finished or
not (an interrupted attempt keeps its checkpoint, a failed one its error), or whose lock
another process holds, is never touched; each copy is made under the run's lock
(:mod:`morph.run_lock`), ``done.json`` last and atomically.
"""

from __future__ import annotations

import datetime as dt
import shutil
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

from morph.atomic import atomic_write_bytes, atomic_write_json
from morph.run_dir import AGENT_FILE, DONE_FILE
from morph.run_lock import LOCK_FILE, RunInUse, RunLock
from morph.sweep.collect import ARTIFACTS, POLICY_FILE
from morph.sweep.schema import Sweep

RESTORED_FILE: str = "restored.json"
"""Written into each restored run: where it was restored from, and when."""

RESTORED: str = "restored"
MISSING_AGENT: str = "not restored: no agent file for the runs that start from it"
PRESENT: str = "not restored: the root has an attempt of this run (interrupted, failed or in use)"


@dataclass(frozen=True)
class Restored:
    """What :func:`restore` did with one finished run of the results folder.

    Attributes:
        run_id: the run.
        action: :data:`RESTORED`, :data:`MISSING_AGENT` or :data:`PRESENT`.
    """

    run_id: str
    action: str


def _occupied(dest: Path) -> bool:
    """Whether the root already has something of this run: any file but its lock, unless it is
    what an interrupted restore left (``restored.json`` without ``done.json``), which is redone."""
    if not dest.is_dir():
        return False
    names = {p.name for p in dest.iterdir()} - {LOCK_FILE}
    return bool(names) and not (RESTORED_FILE in names and DONE_FILE not in names)


def _decide(sweep: Sweep, root: Path, results: Path) -> tuple[set[str], set[str]]:
    """(to restore, left out for want of an agent file), over the whole sweep.

    A run is finished when the root has its ``done.json`` or it is restored; a run that starts
    from an unfinished one needs that one's agent file. Leaving a run out unfinishes it, which
    may make its own source need an agent file: repeated until nothing changes.
    """
    in_root = {s.run_id for s in sweep.runs if (s.run_dir(root) / DONE_FILE).exists()}
    restoring = {
        s.run_id
        for s in sweep.runs
        if (results / s.run_id / DONE_FILE).exists() and not _occupied(s.run_dir(root))
    }
    missing: set[str] = set()
    while True:
        finished = in_root | restoring
        sources = {
            s.init_from
            for s in sweep.runs
            if s.init_kind == "run" and s.init_from is not None and s.run_id not in finished
        }
        drop = {r for r in restoring & sources if not (results / r / AGENT_FILE).exists()}
        if not drop:
            return restoring, missing
        restoring -= drop
        missing |= drop


def restore(
    sweep: Sweep,
    root: str | Path,
    results: str | Path,
    *,
    only: Collection[str] | None = None,
    dry_run: bool = False,
) -> list[Restored]:
    """Copy the sweep's runs finished under ``results`` into ``root`` where ``root`` lacks them.

    Args:
        sweep: the sweep (its runs, dependencies first).
        root: its run root.
        results: a collected results folder (``python -m morph.sweep.collect``).
        only: with a selection (:func:`morph.sweep.select.select`), only these runs, and the
            runs they start from (``select`` includes them), are restored; which of them need an
            agent file is decided over the whole sweep, since a later selection may run the rest.
        dry_run: say what would be done; write nothing.

    Returns:
        One entry per selected run finished under ``results`` and not done in ``root``, in
        sweep order.

    Raises:
        FileNotFoundError: ``results`` is not a directory.
    """
    root, results = Path(root), Path(results)
    if not results.is_dir():
        raise FileNotFoundError(
            f"--restore-from {results} is not a directory; expected a folder of collected runs "
            "(python -m morph.sweep.collect ROOT --out DIR)"
        )
    restoring, missing = _decide(sweep, root, results)
    out = []
    for spec in sweep.runs:
        if only is not None and spec.run_id not in only:
            continue
        src, dest = results / spec.run_id, spec.run_dir(root)
        if not (src / DONE_FILE).exists() or (dest / DONE_FILE).exists():
            continue  # nothing to restore, or done here already (said by the plan)
        if spec.run_id in missing:
            out.append(Restored(spec.run_id, MISSING_AGENT))
        elif spec.run_id not in restoring or (not dry_run and not _copy(src, dest)):
            out.append(Restored(spec.run_id, PRESENT))
        else:
            out.append(Restored(spec.run_id, RESTORED))
    return out


def _copy(src: Path, dest: Path) -> bool:
    """Copy one finished run under its lock, ``done.json`` last; False if the root has it
    meanwhile (another process holds the lock, or has written into the directory)."""
    dest.mkdir(parents=True, exist_ok=True)
    try:
        with RunLock(dest):
            if _occupied(dest) or (dest / DONE_FILE).exists():
                return False
            for name in (*ARTIFACTS, POLICY_FILE, AGENT_FILE):
                if name != DONE_FILE and (src / name).exists():
                    shutil.copy2(src / name, dest / name)
            stamp = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
            atomic_write_json(dest / RESTORED_FILE, {"from": str(src.absolute()), "at": stamp})
            # last, and atomically: the run counts as done only now
            atomic_write_bytes(dest / DONE_FILE, (src / DONE_FILE).read_bytes())
    except RunInUse:
        return False
    return True
