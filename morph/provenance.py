"""Where a result came from: the git commit of the code that produced it."""

from __future__ import annotations

import contextlib
import subprocess
from pathlib import Path


def git_commit(short: bool = True) -> str:
    """The commit of the morph checkout this module is in, with ``+dirty`` if files are modified;
    ``"unknown"`` outside a git checkout (e.g. an installed wheel) or without git."""
    here = Path(__file__).resolve().parent
    args = ["git", "rev-parse", *(["--short"] if short else []), "HEAD"]
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        out = subprocess.run(args, capture_output=True, text=True, timeout=10, cwd=here)
        if out.returncode != 0:
            return "unknown"
        commit = out.stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            cwd=here,
        )
        dirty = status.returncode == 0 and bool(status.stdout.strip())
        return commit + ("+dirty" if dirty else "")
    return "unknown"
