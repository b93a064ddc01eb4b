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


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``(default: X)`` after each flag's help, unless the help states its default itself."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default:" in text or action.default is None:
            return text
        if isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction):
            return f"{text} (default: off)"
        return super()._get_help_string(action)
