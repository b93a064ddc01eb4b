"""``python -m morph.bench SUBCOMMAND [ARGS]``: dispatch to the subcommand's module (see
:data:`morph.bench.SUBCOMMANDS`)."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Sequence

from morph.bench import SUBCOMMANDS

_USAGE = "usage: python -m morph.bench {{{names}}} [ARGS]   (python -m morph.bench NAME --help)"


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the subcommand named by ``argv[0]`` with the remaining arguments."""
    args = list(sys.argv[1:] if argv is None else argv)
    usage = _USAGE.format(names=",".join(SUBCOMMANDS))
    if not args or args[0] in ("-h", "--help"):
        print(usage)
        for name, module in SUBCOMMANDS.items():
            state = "" if _available(module) else "  (not available yet)"
            print(f"  {name:<12}{module}{state}")
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(
            f"unknown benchmark {name!r}; expected one of {', '.join(SUBCOMMANDS)}", file=sys.stderr
        )
        print(usage, file=sys.stderr)
        return 2
    module = SUBCOMMANDS[name]
    if not _available(module):
        print(f"benchmark {name!r} is not available yet ({module} does not exist)", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(module).main(rest) or 0)
    except OSError as err:  # a results file that cannot be written, a full disk
        print(f"morph.bench {name}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
