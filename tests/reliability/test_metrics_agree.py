"""Item 2 of issue 13: ``--resume`` refuses a run whose ``metrics.csv`` lost rows the checkpoint
had seen logged (deleted, or truncated), instead of going on with a silently partial curve; and
``analysis.report`` flags a run whose curve has such a gap."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from analysis import report
from analysis.load import load_runs
from morph import train
from morph.run_dir import CONFIG_FILE, DONE_FILE, METRICS_FILE, curve_gaps

from .tiny import TINY_RUN


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny run of 400 steps, logged every 100, checkpointed every 200."""
    run = tmp_path_factory.mktemp("metrics") / "run"
    assert train.main([*TINY_RUN, "--total-steps", "400", "--run-dir", str(run)]) == 0
    return run


def _copy(run: Path, dest: Path) -> Path:
    shutil.copytree(run, dest)  # (with its tb/ event files)
    return dest


def _keep_rows(path: Path, last_step: int) -> None:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    kept = [rows[0], *(r for r in rows[1:] if int(r[0]) <= last_step)]
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(kept)


@pytest.mark.parametrize("damage", ["deleted", "truncated"])
def test_resume_refuses_metrics_that_lost_rows(
    finished_run: Path, tmp_path: Path, capsys, damage: str
) -> None:
    run = _copy(finished_run, tmp_path / "run")
    metrics = run / METRICS_FILE
    if damage == "deleted":
        metrics.unlink()
    else:
        _keep_rows(metrics, 100)  # rows of steps 200..400 lost; the checkpoint is at 400
    config_before = (run / CONFIG_FILE).read_text()
    capsys.readouterr()
    rc = train.main(["--resume", "--total-steps", "600", "--run-dir", str(run)])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("morph.train: error: cannot resume")
    expected = "does not exist" if damage == "deleted" else "has no rows between steps 100 and 400"
    assert expected in err and "checkpoint is at step 400" in err
    # Refused means untouched: not extended, still finished.
    assert (run / CONFIG_FILE).read_text() == config_before
    assert (run / DONE_FILE).exists()
    assert metrics.exists() == (damage == "truncated")


def test_an_intact_run_still_resumes(finished_run: Path, tmp_path: Path) -> None:
    run = _copy(finished_run, tmp_path / "run")
    assert train.main(["--resume", "--total-steps", "600", "--run-dir", str(run)]) == 0
    assert json.loads((run / DONE_FILE).read_text())["step"] == 600


def test_curve_gaps() -> None:
    assert curve_gaps([100, 200, 300], end=300, max_gap=104) == []
    assert curve_gaps([100, 300], end=300, max_gap=104) == [(100, 300)]
    assert curve_gaps([300], end=300, max_gap=104) == [(0, 300)]
    assert curve_gaps([], end=300, max_gap=104) == [(0, 300)]
    assert curve_gaps([100, 200], end=400, max_gap=104) == [(200, 400)]
    assert curve_gaps([100, 200, 500], end=200, max_gap=104) == []  # rows past the end: ignored


def test_the_report_flags_a_run_whose_curve_has_a_gap(
    finished_run: Path, tmp_path: Path, capsys
) -> None:
    root = tmp_path / "runs"
    root.mkdir()
    _copy(finished_run, root / "whole")
    gappy = _copy(finished_run, root / "gappy")
    with (gappy / METRICS_FILE).open(newline="") as f:
        rows = list(csv.reader(f))
    with (gappy / METRICS_FILE).open("w", newline="") as f:  # rows of steps 200 and 300 lost
        csv.writer(f).writerows([rows[0], *(r for r in rows[1:] if r[0] not in ("200", "300"))])
    table = load_runs(root)
    assert dict(table.gaps) == {"gappy": [(100, 400)]}
    assert any("gappy: its curve has a gap" in note for note in table.notes)
    assert report.main([str(root), "--out", str(tmp_path / "report"), "--reps", "10"]) == 0
    err = capsys.readouterr().err
    assert "gappy: its curve has a gap (no metrics between steps 100-400)" in err
    assert "whole" not in err
    assert "gappy: its curve has a gap" in (tmp_path / "report" / "report.md").read_text()
