"""Item 4 of issue 13: a checkpoint that asks to run code is refused in plain words, and no
message passes on torch's advice to load it with ``weights_only=False``."""

from __future__ import annotations

import builtins
import os
import pickle
from pathlib import Path

import pytest
import torch

from morph import evaluate
from morph.checkpoint import FORMAT_VERSION, load_checkpoint


class _System:
    """Unpickles to ``os.system("...")``: a module torch's weights_only loader blocks."""

    def __reduce__(self):
        return (os.system, ("echo pwned",))


class _Eval:
    """Unpickles to ``eval("...")``: a builtin outside torch's allow-list."""

    def __reduce__(self):
        return (builtins.eval, ("1 + 1",))


def _hostile_files(tmp_path: Path) -> dict[str, Path]:
    files = {}
    for name, obj in (("system", _System()), ("eval", _Eval())):
        path = tmp_path / f"{name}.pt"
        torch.save({"format_version": FORMAT_VERSION, "backbone": "gru", "x": obj}, path)
        files[name] = path
    legacy = tmp_path / "legacy.pt"  # the pre-zip torch format
    torch.save({"x": _System()}, legacy, _use_new_zipfile_serialization=False)
    files["legacy"] = legacy
    raw = tmp_path / "raw.pt"  # a bare pickle stream
    raw.write_bytes(pickle.dumps({"x": _System()}, protocol=2))
    files["raw"] = raw
    return files


@pytest.mark.parametrize("kind", ["system", "eval", "legacy", "raw"])
def test_a_hostile_checkpoint_is_refused_in_plain_words(tmp_path: Path, kind: str) -> None:
    path = _hostile_files(tmp_path)[kind]
    with pytest.raises(ValueError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "holds code or objects that morph will not load" in message
    assert "corrupt" not in message
    assert "weights_only" not in message and "Weights only" not in message
    assert "\n" not in message


def test_the_evaluate_cli_reports_it_in_one_line(tmp_path: Path, capsys) -> None:
    path = _hostile_files(tmp_path)["system"]
    assert evaluate.main([str(path), "--envs", "env4", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "holds code or objects that morph will not load" in err
    assert "weights_only" not in err
