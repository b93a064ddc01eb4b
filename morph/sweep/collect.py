"""Keep what finished runs leave: ``python -m morph.sweep.collect ROOT --out docs/results/runs``.

For every run under ``ROOT`` that has finished (``done.json``), copy its small artifacts into the
same relative place under ``--out`` (``config.json``, ``metrics.csv``, ``eval.csv``, ``done.json``,
``sweep.json``) and write its policy-only weights, ``policy.pt`` (:mod:`morph.export`): what
``python -m analysis.report`` needs to rebuild every figure and table, and an agent to start from,
without the checkpoints and replay buffers. A run that another run of the root's sweeps starts
from (its ``init_from`` in ``ROOT/<experiment>/index.json``) also gets its agent file,
``agent.pt`` (the critics, their targets and the temperature as well), so that a sweep on a new
machine can restore it (``python -m morph.sweep ... --restore-from``, :mod:`morph.sweep.restore`)
and still start its fine-tunes. Runs already collected with the same ``done.json`` (and the
agent file where one is wanted) are left as they are, so the command can run after every
finished run.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from morph.atomic import check_output_dir
from morph.cli import HelpFormatter
from morph.export import export_policy
from morph.run_dir import (
    AGENT_FILE,
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    EVAL_FILE,
    METRICS_FILE,
)
from morph.sweep.index import INDEX_JSON, read_index

ARTIFACTS: tuple[str, ...] = (CONFIG_FILE, METRICS_FILE, EVAL_FILE, DONE_FILE, "sweep.json")
"""The files copied from each finished run (those present)."""

POLICY_FILE: str = "policy.pt"
"""The policy-only weights written beside them."""


def init_sources(root: Path) -> set[str]:
    """The run ids that runs of the sweeps under ``root`` start from (their ``init_from``)."""
    return {
        rec.init_from
        for index in sorted(root.glob(f"*/{INDEX_JSON}"))
        for rec in read_index(index)
        if rec.init_from
    }


def collect(root: Path, out: Path) -> list[Path]:
    """Collect every finished run under ``root`` into ``out``; returns the run dirs written."""
    if not root.is_dir():
        raise FileNotFoundError(f"{root} is not a directory of runs")
    check_output_dir(out, "--out")
    if not any(root.rglob(CONFIG_FILE)):
        raise ValueError(
            f"{root} holds no run (no {CONFIG_FILE} under it): is it a sweep's --root?"
        )
    sources = init_sources(root)
    written = []
    for done in sorted(root.rglob(DONE_FILE)):
        run = done.parent
        rel = run.relative_to(root)
        dest = out / rel
        checkpoint = run / CHECKPOINT_FILE
        wants_agent = rel.as_posix() in sources and checkpoint.exists()
        same = (dest / DONE_FILE).exists() and (dest / DONE_FILE).read_bytes() == done.read_bytes()
        if same and (not wants_agent or (dest / AGENT_FILE).exists()):
            continue
        dest.mkdir(parents=True, exist_ok=True)
        for name in ARTIFACTS:
            if (run / name).exists():
                shutil.copy2(run / name, dest / name)
        if checkpoint.exists():
            export_policy(checkpoint, dest / POLICY_FILE)
        else:  # a run restored from collected results (morph.sweep.restore): its files as they are
            for name in (POLICY_FILE, AGENT_FILE):
                if (run / name).exists():
                    shutil.copy2(run / name, dest / name)
        if wants_agent:
            export_policy(checkpoint, dest / AGENT_FILE, with_critics=True)
        written.append(dest)
    return written


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.sweep.collect",
        description=__doc__.split("\n\n")[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument("root", type=Path, help="a sweep's run root (or any directory of runs)")
    p.add_argument("--out", type=Path, required=True, help="where the artifacts go")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.sweep.collect``."""
    args = build_parser().parse_args(argv)
    try:
        written = collect(args.root, args.out)
    except (ValueError, OSError) as err:
        print(f"morph.sweep.collect: error: {err}", file=sys.stderr)
        return 2
    for dest in written:
        print(f"collected {dest}")
    print(f"morph.sweep.collect: {len(written)} run(s) collected into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
