"""Where a result came from: the git commit of the code that produced it."""

from __future__ import annotations

import contextlib
import subprocess
from pathlib import Path

# Paths whose edits do not change what the code computes: the documentation, including the
# result reports a rebuild rewrites. A report rebuilt over its own tracked outputs, or beside an
# edited page, is still the committed code's report.
NOT_CODE = (":(top,exclude)docs", ":(top,exclude)*.md")


def git_commit(short: bool = True) -> str:
    """The commit of the morph checkout this module is in, with ``+dirty`` if tracked files other
    than documentation (``NOT_CODE``) are modified; ``"unknown"`` outside a git checkout (e.g. an
    installed wheel) or without git."""
    return describe(Path(__file__).resolve().parent, short)


def describe(checkout: Path, short: bool = True) -> str:
    """``git_commit`` for the git checkout that contains ``checkout``."""
    args = ["git", "rev-parse", *(["--short"] if short else []), "HEAD"]
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out = subprocess.run(args, capture_output=True, text=True, timeout=10, cwd=checkout)
        if out.returncode != 0:
            return "unknown"
        commit = out.stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ":/", *NOT_CODE],
            capture_output=True,
            text=True,
            timeout=10,
            cwd=checkout,
        )
        dirty = status.returncode == 0 and bool(status.stdout.strip())
        return commit + ("+dirty" if dirty else "")
    return "unknown"
