"""Item 3 of issue 13: every CLI answers bad input with one line and exit status 2, never a
traceback (train, evaluate, render, export, sweep, collect, bench, analysis.report)."""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from morph import train
from morph.run_dir import CONFIG_FILE, DONE_FILE

from .tiny import REPO, TINY_RUN

ENTRY_POINTS = {
    "morph.train": "morph.train",
    "morph.evaluate": "morph.evaluate",
    "morph.render": "morph.render",
    "morph.export": "morph.export",
    "morph.sweep": "morph.sweep.__main__",
    "morph.sweep.collect": "morph.sweep.collect",
    "morph.bench": "morph.bench.__main__",
    "analysis.report": "analysis.report",
}
"""``python -m`` name -> the module whose ``main(argv)`` it runs."""


class _Os:
    """A hostile pickle: it unpickles to ``os.system(...)``."""

    def __reduce__(self):
        return (os.system, ("echo pwned",))


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A finished tiny run and the bad inputs made from it."""
    root = tmp_path_factory.mktemp("cli")
    run = root / "run"
    assert train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run)]) == 0
    out = {"run": run, "file": root / "a_file", "dir": root / "a_dir", "evil": root / "evil.pt"}
    out["file"].write_text("not a directory\n")
    out["dir"].mkdir()
    torch.save({"format_version": 1, "backbone": "mlp", "x": _Os()}, out["evil"])
    for name, changes in (("abc", {"total_steps": "abc"}), ("b42", {"backbone": 42})):
        bad = root / name  # an unfinished copy whose config.json was edited by hand
        shutil.copytree(run, bad)
        (bad / DONE_FILE).unlink()
        config = json.loads((bad / CONFIG_FILE).read_text())
        (bad / CONFIG_FILE).write_text(json.dumps({**config, **changes}))
        out[name] = bad
    out["paper"] = root / "paper.csv"
    out["paper"].write_text('experiment,stage\n"unclosed\n')
    out["yaml"] = root / "ok.yaml"
    out["yaml"].write_text(
        "experiment: e\nstages: [{name: s, args: {backbone: gru, envs: env4, seed: 0}}]\n"
    )
    return out


F = Callable[[dict[str, Path]], list[str]]
CASES: list[tuple[str, F]] = [
    ("morph.train", lambda f: ["--resume", "--run-dir", str(f["abc"])]),
    ("morph.train", lambda f: ["--resume", "--run-dir", str(f["b42"])]),
    ("morph.train", lambda f: ["--resume", "--run-dir", str(f["file"])]),
    ("morph.train", lambda f: ["--run-dir", str(f["file"])]),
    ("morph.train", lambda f: ["--init-from", str(f["evil"]), "--run-dir", str(f["dir"] / "t")]),
    ("morph.train", lambda f: ["--device", "tpu", "--run-dir", str(f["dir"] / "t")]),
    ("morph.train", lambda f: ["--total-steps", "abc"]),
    ("morph.train", lambda f: ["--threads", "-2"]),
    ("morph.train", lambda f: ["--resume", "--run-dir", str(f["run"]), "--backbone", "gru"]),
    ("morph.train", lambda f: ["--resume", "--run-dir", str(f["run"]), "--envs", "env99"]),
    ("morph.evaluate", lambda f: [str(f["run"]), "--device", "cuda:7"]),
    ("morph.evaluate", lambda f: [str(f["run"]), "--device", "tpu"]),
    ("morph.evaluate", lambda f: [str(f["run"]), "--episodes", "0"]),
    ("morph.evaluate", lambda f: [str(f["run"]), "--envs", "env4", "--out", str(f["dir"])]),
    ("morph.evaluate", lambda f: [str(f["evil"])]),
    ("morph.evaluate", lambda f: ["scripted", "--envs", "1-1", "--out", str(f["file"] / "x.csv")]),
    ("morph.evaluate", lambda f: [str(f["file"])]),
    ("morph.export", lambda f: [str(f["run"]), "--out", str(f["dir"])]),
    ("morph.export", lambda f: [str(f["run"]), "--out", str(f["file"] / "x.pt")]),
    ("morph.export", lambda f: [str(f["paper"]), "--out", "x.pt"]),
    ("morph.sweep.collect", lambda f: [str(f["run"].parent), "--out", str(f["file"])]),
    ("morph.sweep.collect", lambda f: [str(f["dir"]), "--out", str(f["dir"] / "kept")]),
    ("morph.render", lambda f: ["--morphology", "env4", "--out", str(f["file"] / "a.gif")]),
    ("morph.render", lambda f: ["--morphology", "env4", "--out", "a.gif", "--seed", "-1"]),
    ("morph.render", lambda f: ["--morphology", "env99", "--out", "a.gif"]),
    ("morph.sweep", lambda f: [str(f["dir"])]),
    ("morph.sweep", lambda f: [str(f["paper"])]),
    ("morph.sweep", lambda f: [str(f["yaml"]), "--root", str(f["file"])]),
    ("morph.sweep", lambda f: [str(f["yaml"]), "--root", str(f["file"]), "--dry-run"]),
    ("morph.bench", lambda f: ["nope"]),
    ("morph.bench", lambda f: ["env", "--quick", "--json", str(f["dir"])]),
    ("morph.bench", lambda f: ["env", "--quick", "--json", str(f["file"] / "x.json")]),
    ("morph.bench", lambda f: ["train", "--json", str(f["dir"])]),
    ("morph.bench", lambda f: ["backbones", "--cases", "gru:nopreset"]),
    ("analysis.report", lambda f: [str(f["run"]), "--out", str(f["file"])]),
    (
        "analysis.report",
        lambda f: [str(f["run"]), "--out", str(f["dir"]), "--paper", str(f["paper"])],
    ),
    (
        "analysis.report",
        lambda f: [str(f["run"]), "--out", str(f["dir"]), "--paper", str(f["dir"])],
    ),
    ("analysis.report", lambda f: [str(f["dir"] / "missing"), "--out", str(f["dir"])]),
    ("analysis.report", lambda f: [str(f["file"]), "--out", str(f["dir"])]),
    ("analysis.report", lambda f: [str(f["dir"]), "--out", str(f["dir"] / "r")]),
    ("analysis.report", lambda f: [str(f["run"]), "--out", str(f["dir"]), "--where", "size=no"]),
]


def _message_lines(stderr: str) -> list[str]:
    """Stderr without pybullet's banner and argparse's usage block: what the CLI said."""
    lines = []
    in_usage = False
    for line in stderr.splitlines():
        if line.startswith("pybullet build time"):
            continue
        if line.startswith("usage:"):
            in_usage = True
            continue
        if in_usage and line.startswith(" "):
            continue
        in_usage = False
        if line.strip():
            lines.append(line)
    return lines


@pytest.mark.parametrize(("cli", "argv"), CASES, ids=[f"{c}-{i}" for i, (c, _) in enumerate(CASES)])
def test_bad_input_is_one_line_and_exit_status_2(
    files: dict[str, Path], capsys, monkeypatch: pytest.MonkeyPatch, cli: str, argv: F
) -> None:
    monkeypatch.chdir(files["dir"])
    main = importlib.import_module(ENTRY_POINTS[cli]).main
    try:
        rc = main(argv(files))  # an exception escaping here is the traceback a user would see
    except SystemExit as exit_:  # argparse's errors
        rc = exit_.code
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    assert "Traceback" not in out + err
    assert len(_message_lines(err)) == 1, err


def test_outputs_are_checked_before_the_work_and_a_text_file_is_no_checkpoint(
    files: dict[str, Path], capsys
) -> None:
    from morph import evaluate

    out = str(files["file"] / "x.csv")
    assert evaluate.main(["scripted", "--envs", "1-1", "--episodes", "1", "--out", out]) == 2
    printed, err = capsys.readouterr()
    assert printed == "" and f"{files['file']} is a file, not a directory" in err  # no table
    assert evaluate.main([str(files["paper"]), "--envs", "1-1"]) == 2
    assert "not the zip archive torch.save writes" in capsys.readouterr().err


SUBPROCESS_CASES = {
    "morph.train": lambda f: ["--resume", "--run-dir", str(f["abc"])],
    "morph.evaluate": lambda f: [str(f["run"]), "--device", "cuda:7"],
    "morph.render": lambda f: ["--morphology", "env4", "--out", str(f["file"] / "a.gif")],
    "morph.sweep": lambda f: [str(f["dir"])],
    "morph.bench": lambda f: ["env", "--quick", "--json", str(f["dir"])],
    "analysis.report": lambda f: [str(f["run"]), "--out", str(f["file"])],
}


@pytest.mark.slow
@pytest.mark.parametrize("cli", sorted(SUBPROCESS_CASES))
def test_the_real_commands_print_no_traceback(files: dict[str, Path], cli: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", cli, *SUBPROCESS_CASES[cli](files)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert len(_message_lines(proc.stderr)) == 1, proc.stderr
