"""``python -m morph.zoo`` lists the zoo; ``python -m morph.zoo add NAME RUN_DIR`` adds a run."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from morph.cli import HelpFormatter
from morph.zoo import AGENT_FILE, CONFIG_FILE, EVAL_FILE, NAME_PATTERN, ZOO_DIR, entries


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.zoo",
        description="List the zoo of trained agents, or add a finished run to it.",
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--root", type=Path, default=ZOO_DIR, help="the zoo folder (default: the package's zoo)"
    )
    sub = p.add_subparsers(dest="command", help="add: add a finished run (default: list the zoo)")
    add = sub.add_parser(
        "add", help="add a finished run as an entry", formatter_class=HelpFormatter
    )
    add.add_argument("name", help="the entry's name (zoo:NAME): letters, digits and _.+-")
    add.add_argument("run_dir", type=Path, help="a finished run directory (with done.json)")
    add.add_argument("--force", action="store_true", help="replace an entry of that name")
    return p


def add_entry(name: str, run_dir: Path, root: Path, *, force: bool = False) -> Path:
    """Write ``root/NAME/`` from the finished run in ``run_dir``; returns the folder."""
    from morph.export import export_policy
    from morph.run_dir import DONE_FILE

    if not NAME_PATTERN.match(name):
        raise ValueError(f"zoo names are letters, digits and _.+- (not first); got {name!r}")
    if not (run_dir / DONE_FILE).is_file():
        raise ValueError(f"{run_dir} has not finished ({DONE_FILE} missing): nothing to add")
    folder = root / name
    if folder.exists() and not force:
        raise ValueError(f"zoo entry {name!r} exists ({folder}); pass --force to replace it")
    folder.mkdir(parents=True, exist_ok=True)
    export_policy(run_dir, folder / AGENT_FILE, with_critics=True)
    for file in (EVAL_FILE, CONFIG_FILE):
        shutil.copyfile(run_dir / file, folder / file)
    return folder


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.zoo``."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == "add":
            folder = add_entry(args.name, args.run_dir, args.root, force=args.force)
            print(f"morph.zoo: added zoo:{args.name} ({folder})")
            return 0
        for e in entries(args.root):
            success = ", ".join(f"{m} {100 * v:.1f} %" for m, v in e.success.items())
            print(
                f"zoo:{e.name}\n  trained on {', '.join(e.train_envs)} for {e.total_steps:,} "
                f"steps; final success {success}\n  {e.command}"
            )
    except (ValueError, OSError) as err:
        print(f"morph.zoo: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
