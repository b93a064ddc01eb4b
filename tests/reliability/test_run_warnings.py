"""Items 7 (first part) and 8 of issue 13: a run that cannot be resumed (``--checkpoint-every 0``)
or that makes no gradient update (``--total-steps`` not above ``sac.learning_starts``) says so
loudly, and ``done.json`` records the number of updates."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from morph import train
from morph.run_dir import DONE_FILE

from .tiny import TINY_RUN


def _done(run: Path) -> dict:
    return json.loads((run / DONE_FILE).read_text())


def test_a_run_without_updates_warns_and_records_zero(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    # TINY_RUN: sac.learning_starts=64; 60 steps collect transitions and never update.
    assert train.main([*TINY_RUN, "--total-steps", "60", "--run-dir", str(run)]) == 0
    err = capsys.readouterr().err
    assert "WARNING: this run makes 0 gradient update(s)" in err
    assert "not above sac.learning_starts 64" in err
    done = _done(run)
    assert done["num_updates"] == 0
    assert any("0 gradient update(s)" in w for w in done["warnings"])


def test_a_learning_run_records_its_updates_and_does_not_warn(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, "--total-steps", "200", "--run-dir", str(run)]) == 0
    assert "WARNING" not in capsys.readouterr().err
    done = _done(run)
    # one update per arm-step from transition 64 on: 200 - 64 + 1
    assert done["num_updates"] == 137 and done["warnings"] == []


def test_checkpoint_every_zero_warns_that_the_run_cannot_resume(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    args = [*TINY_RUN, "--total-steps", "100", "--checkpoint-every", "0", "--run-dir", str(run)]
    assert train.main(args) == 0
    err = capsys.readouterr().err
    assert "WARNING: --checkpoint-every 0: no checkpoint is written before the end" in err
    assert any("--checkpoint-every 0" in w for w in _done(run)["warnings"])


@pytest.mark.parametrize("flag", ["--checkpoint-every", "--eval-every"])
def test_negative_schedules_are_refused(tmp_path: Path, capsys, flag: str) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, "--total-steps", "100", flag, "-5", "--run-dir", str(run)]) == 2
    assert "must be >= 0" in capsys.readouterr().err
    assert not run.exists()
