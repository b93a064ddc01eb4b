"""Benchmarks, run as ``python -m morph.bench SUBCOMMAND [ARGS]`` (``--help`` lists them).

Each subcommand is a module of this package with a ``main(argv: Sequence[str] | None) -> int``
function; :data:`SUBCOMMANDS` maps the subcommand to its module. To add one, write the module and
add its line here: the dispatcher (``morph/bench/__main__.py``) imports it only when it is asked
for, so a subcommand whose module does not exist yet fails with a clear message.
"""

from __future__ import annotations

SUBCOMMANDS: dict[str, str] = {
    "env": "morph.bench.env",
    "backbones": "morph.bench.backbones",
    "train": "morph.bench.train",
}
"""Subcommand name -> module path (the module's ``main(argv)`` runs it)."""
