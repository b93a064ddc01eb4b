"""``--where``: part of a sweep runs, with the runs it starts from; the rest is left as it is."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_sweep_run import fake_yaml, invocations

from morph.sweep import load_sweep, read_index
from morph.sweep.__main__ import main
from morph.sweep.runner import NOT_SELECTED
from morph.sweep.select import parse_where, select


def test_a_fine_tune_selected_alone_brings_its_pretraining(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path))
    chosen = select(sweep, parse_where(["condition=pretrained", "seed=1"]))
    stages = sorted((sweep.by_id()[r].stage, sweep.by_id()[r].tags["seed"]) for r in chosen)
    assert stages == [("finetune", "1"), ("pretrain", "1")]
    # values of one key are alternatives; keys all apply
    both = select(sweep, parse_where(["stage=finetune", "condition=scratch", "seed=0", "seed=2"]))
    assert {sweep.by_id()[r].tags["seed"] for r in both} == {"0", "2"} and len(both) == 2


def test_bad_selections_are_clear_errors(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path))
    with pytest.raises(ValueError, match="takes KEY=VALUE"):
        parse_where(["seed"])
    with pytest.raises(ValueError, match=r"no run of exp is tagged colour; tags: .*seed"):
        select(sweep, parse_where(["colour=red"]))
    with pytest.raises(ValueError, match=r"matches no run .* seed: 0, 1, 2"):
        select(sweep, parse_where(["seed=7"]))


def test_cli_runs_the_selection_and_keeps_the_rest_in_the_index(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path, root = fake_yaml(tmp_path), tmp_path / "runs"
    where = ["--where", "condition=pretrained", "--where", "seed=0"]
    assert main([str(yaml_path), "--root", str(root), "--dry-run", *where]) == 0
    assert "2 runs selected of 9 (exp, size full): 2 to run" in capsys.readouterr().out
    assert main([str(yaml_path), "--root", str(root), "--no-progress", *where]) == 0
    assert "done 2" in capsys.readouterr().out
    assert len(invocations(tmp_path)) == 2
    index = {r.run_id: r for r in read_index(root / "exp")}
    assert len(index) == 9
    assert sorted(r.status for r in index.values()) == ["done"] * 2 + ["pending"] * 7
    assert {r.note for r in index.values() if r.status == "pending"} == {NOT_SELECTED}
    # the whole sweep afterwards runs only what is left
    assert main([str(yaml_path), "--root", str(root), "--no-progress", "--workers", "2"]) == 0
    assert len(invocations(tmp_path)) == 9
    assert main([str(yaml_path), "--root", str(root), "--where", "seed=9"]) == 2
    assert "matches no run" in capsys.readouterr().err


def test_a_failed_run_outside_the_selection_stays_failed(tmp_path: Path) -> None:
    yaml_path, root = fake_yaml(tmp_path, seeds="[0, 1]", fail_seeds="1"), tmp_path / "runs"
    assert main([str(yaml_path), "--root", str(root), "--no-progress"]) == 1
    where = ["--where", "seed=0", "--retry-failed", "--no-progress"]
    assert main([str(yaml_path), "--root", str(root), *where]) == 0  # seed 0 was done already
    seed1 = [r for r in read_index(root / "exp") if r.tags["seed"] == "1"]
    assert {r.status for r in seed1} == {"failed", "pending"}  # (the skipped one never ran)
    assert "failed earlier" in {r.note for r in seed1}
