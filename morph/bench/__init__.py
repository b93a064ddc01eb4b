"""Benchmarks, run as ``python -m morph.bench SUBCOMMAND [ARGS]`` (``--help`` lists them).

Each subcommand is a module of this package with a ``main(argv: Sequence[str] | None) -> int``
function; :data:`SUBCOMMANDS` maps the subcommand to its module. To add one, write the module and
add its line here: the dispatcher (``morph/bench/__main__.py``) imports it only when it is asked
for, so a subcommand whose module does not exist yet fails with a clear message.
"""

from __future__ import annotations

from pathlib import Path

SUBCOMMANDS: dict[str, str] = {
    "env": "morph.bench.env",
    "backbones": "morph.bench.backbones",
    "train": "morph.bench.train",
    "update": "morph.bench.update",
}
"""Subcommand name -> module path (the module's ``main(argv)`` runs it)."""


def output_path_error(path: str | Path) -> str | None:
    """Why a results file cannot be written at ``path`` (a directory, or below a file), or None:
    checked before a benchmark runs, not found out after it."""
    path = Path(path)
    if path.is_dir():
        return f"{path} is a directory; expected a file path"
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else f"{parent} is a file, so {path} cannot be written"
    return None
