"""The help formatter every morph command line shares.

``--help`` lists every flag with what it does and its default: argparse's
:class:`~argparse.ArgumentDefaultsHelpFormatter` appends ``(default: X)``, except where the help
text says ``default:`` itself, which is how a flag whose default is computed (``None`` standing
for "auto", "from the run", "none") states it in words rather than as ``(default: None)``.
An on/off flag (``store_true``, ``store_false``) shows ``(default: off)``: it does nothing unless
given, which ``(default: True)`` after ``--no-something`` would not say. ``tests/test_cli_help.py``
checks all this for every command.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from collections.abc import Sequence
from typing import Any


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``(default: X)`` after each flag's help, unless the help states its default itself."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default:" in text or action.default is None:
            return text
        if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
            return f"{text} (default: off)"
        return super()._get_help_string(action)


def add_config_flags(parser: argparse.ArgumentParser, cls: type) -> None:
    """Add ``--FIELD-NAME`` for each field of the dataclass ``cls`` made with
    :func:`morph.config.option`, typed from its annotation, with its help and default.

    A ``bool`` field becomes ``--x/--no-x`` (or the one switch its ``flag`` names); a field with
    ``unset`` defaults to ``None`` on the command line, so that :func:`config_values` can tell
    "not given" from the default; fields with ``cli=False`` are left to other flags.
    """
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if "help" not in meta or meta.get("cli", True) is False:
            continue
        flag = meta.get("flag", "--" + f.name.replace("_", "-"))
        kwargs: dict[str, Any] = {"dest": f.name, "help": meta["help"]}
        kind = hints[f.name]
        if kind is bool and "flag" in meta:  # one switch that sets the opposite of the default
            kwargs.update(action="store_false" if f.default else "store_true")
        elif kind is bool:
            kwargs.update(action=argparse.BooleanOptionalAction, default=f.default)
        else:
            scalar = next((t for t in (int, float) if kind is t), None)
            shown = ",".join(f.default) if isinstance(f.default, tuple) else f.default
            kwargs.update(default=shown, type=scalar)
            if "choices" in meta:
                kwargs["choices"] = meta["choices"]
        if meta.get("unset"):
            kwargs["default"] = None
        parser.add_argument(flag, **kwargs)


def config_values(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields of ``cls`` that :func:`add_config_flags` made flags for, from parsed ``args``:
    each parsed by its ``parse``; ``None`` (an ``unset`` flag not given) is left out."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if "help" not in f.metadata or f.metadata.get("cli", True) is False:
            continue
        value = getattr(args, f.name)
        if value is None and f.metadata.get("unset"):
            continue
        parse = f.metadata.get("parse")
        out[f.name] = parse(value) if parse is not None and isinstance(value, str) else value
    return out


def given_dests(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The ``dest`` of every option ``argv`` gives, whether or not its value equals the default.

    Parses ``argv`` once more into a namespace that holds ``None`` for every destination:
    argparse only fills in defaults for destinations the namespace lacks, so whatever is not
    ``None`` afterwards was on the command line (none of these flags can set ``None`` itself).
    """
    namespace = argparse.Namespace(
        **{a.dest: None for a in parser._actions if a.dest != argparse.SUPPRESS}
    )
    parser.parse_args(list(argv), namespace)
    return {dest for dest, value in vars(namespace).items() if value is not None}
