"""Every command's ``--help`` explains every flag and shows its default (``morph.cli``)."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

import pytest

from morph.bench import SUBCOMMANDS
from morph.cli import HelpFormatter

PARSERS: dict[str, str] = {
    "morph.train": "morph.train.cli",
    "morph.zoo": "morph.zoo.__main__",
    "morph.evaluate": "morph.evaluate",
    "morph.render": "morph.render",
    "morph.export": "morph.export",
    "morph.sweep": "morph.sweep.__main__",
    "morph.sweep.collect": "morph.sweep.collect",
    "morph.bench env": "morph.bench.env",
    "morph.bench backbones": "morph.bench.backbones",
    "morph.bench train": "morph.bench.train",
    "morph.bench update": "morph.bench.update",
    "analysis.report": "analysis.report",
}
"""Command -> the module whose ``build_parser()`` makes its parser."""

ROOT = Path(__file__).resolve().parents[1]


def _parser(command: str) -> argparse.ArgumentParser:
    return importlib.import_module(PARSERS[command]).build_parser()


def _flat(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("command", sorted(PARSERS))
def test_every_flag_has_help_and_shows_its_default(command: str) -> None:
    parser = _parser(command)
    assert parser.formatter_class is HelpFormatter
    shown = _flat(parser.format_help())
    formatter = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help.strip(), f"{command} {name}: no help text"
        text = _flat(formatter._expand_help(action))
        # (argparse wraps lines at hyphens too: compare without any whitespace)
        assert "".join(text.split()) in "".join(shown.split()), f"{command} {name}: not shown"
        if action.option_strings and not action.required:
            assert "default:" in text, f"{command} {name}: no default shown: {text!r}"
            assert "default: None" not in text, f"{command} {name}: say what None means"


def test_every_bench_subcommand_and_console_script_is_checked() -> None:
    assert {f"morph.bench {name}" for name in SUBCOMMANDS} <= set(PARSERS)
    tomllib = pytest.importorskip("tomllib")
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    modules = {target.partition(":")[0] for target in scripts.values()}
    modules.discard("morph.bench.__main__")  # a dispatcher to the bench subcommands above
    assert modules <= set(PARSERS.values())


def test_formatter_leaves_a_stated_default_alone() -> None:
    p = argparse.ArgumentParser(formatter_class=HelpFormatter)
    p.add_argument("--a", type=int, default=3, help="plain")
    p.add_argument("--b", default=None, help="computed (default: auto)")
    p.add_argument("--c", type=int, default=5, help="stated (default: five)")
    p.add_argument("--no-d", dest="d", action="store_false", help="no d")
    shown = _flat(p.format_help())
    assert "no d (default: off)" in shown and "True" not in shown
    assert "plain (default: 3)" in shown
    assert "computed (default: auto)" in shown and "None" not in shown
    assert "stated (default: five)" in shown and "(default: 5)" not in shown


def test_train_help_states_the_sac_default_it_does_not_import() -> None:
    from morph.sac import SACConfig
    from morph.train import cli

    assert cli.UPDATES_PER_STEP_DEFAULT == SACConfig().updates_per_step


def test_train_help_imports_no_torch() -> None:
    import subprocess
    import sys

    code = "import sys; from morph.train.cli import build_parser; build_parser().format_help(); "
    code += "assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
