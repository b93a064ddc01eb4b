"""Restore a sweep's finished runs from collected results: ``python -m morph.sweep ... --restore-from``.

A run root holds checkpoints and replay buffers, which are not kept; a fresh machine or checkout
has only the committed results folder (:mod:`morph.sweep.collect`). Before planning, each run of
the sweep that is finished there (``DIR/<run id>/done.json``) and absent from the root is copied
into the root (its artifacts, ``policy.pt`` and, where collected, ``agent.pt``, plus
``restored.json`` saying from where), so the sweep counts it as done instead of training it again.

A run that a run still to do starts from (``init_from``) is restored only with its agent file,
the critics and temperature a fine-tune loads (:func:`morph.sweep.schema.RunSpec.checkpoint_arg`
passes it as ``--init-from``); without one it is left out, to be trained again, rather than
giving its fine-tunes a policy without critics. A run the root already has, finished or not
(an interrupted attempt keeps its checkpoint), is never touched.
"""

from __future__ import annotations

import datetime as dt
import shutil
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

from morph.atomic import atomic_write_json
from morph.run_dir import AGENT_FILE, CHECKPOINT_FILE, CONFIG_FILE, DONE_FILE
from morph.sweep.collect import ARTIFACTS, POLICY_FILE
from morph.sweep.schema import Sweep

RESTORED_FILE: str = "restored.json"
"""Written into each restored run: where it was restored from, and when."""

RESTORED: str = "restored"
MISSING_AGENT: str = "not restored: no agent file for the runs that start from it"
PRESENT: str = "not restored: the root has this run"


@dataclass(frozen=True)
class Restored:
    """What :func:`restore` did with one finished run of the results folder.

    Attributes:
        run_id: the run.
        action: :data:`RESTORED`, :data:`MISSING_AGENT` or :data:`PRESENT`.
    """

    run_id: str
    action: str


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
            runs they start from (``select`` includes them), are restored.
        dry_run: say what would be done; write nothing.

    Returns:
        One entry per run finished under ``results``, in sweep order.

    Raises:
        FileNotFoundError: ``results`` is not a directory.
    """
    root, results = Path(root), Path(results)
    if not results.is_dir():
        raise FileNotFoundError(
            f"--restore-from {results} is not a directory; expected a folder of collected runs "
            "(python -m morph.sweep.collect ROOT --out DIR)"
        )
    finished = {s.run_id for s in sweep.runs if (results / s.run_id / DONE_FILE).exists()}
    finished |= {s.run_id for s in sweep.runs if (s.run_dir(root) / DONE_FILE).exists()}
    # over the whole sweep, not the selection: a later --where may start the fine-tunes
    sources = {s.init_from for s in sweep.runs if s.init_kind == "run" and s.run_id not in finished}
    out = []
    for spec in sweep.runs:
        if only is not None and spec.run_id not in only:
            continue
        src, dest = results / spec.run_id, spec.run_dir(root)
        if not (src / DONE_FILE).exists():
            continue
        if (
            (dest / DONE_FILE).exists()
            or (dest / CHECKPOINT_FILE).exists()
            or (dest / CONFIG_FILE).exists()
        ):
            out.append(Restored(spec.run_id, PRESENT))
            continue
        if spec.run_id in sources and not (src / AGENT_FILE).exists():
            out.append(Restored(spec.run_id, MISSING_AGENT))
            continue
        out.append(Restored(spec.run_id, RESTORED))
        if dry_run:
            continue
        dest.mkdir(parents=True, exist_ok=True)
        for name in (*ARTIFACTS, POLICY_FILE, AGENT_FILE):
            if name != DONE_FILE and (src / name).exists():
                shutil.copy2(src / name, dest / name)
        stamp = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
        atomic_write_json(dest / RESTORED_FILE, {"from": str(src.absolute()), "at": stamp})
        shutil.copy2(src / DONE_FILE, dest / DONE_FILE)  # last: the run counts as done only now
    return out
