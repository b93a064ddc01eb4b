"""Running sweeps with the fake training program: skip, resume, retry, failure isolation, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from morph.run_dir import CHECKPOINT_FILE, CONFIG_FILE, DONE_FILE, EVAL_FILE, METRICS_FILE
from morph.sweep import LocalExecutor, load_sweep, plan, read_index, run_sweep
from morph.sweep.__main__ import main
from morph.sweep.jobs import ERROR_FILE, PREVIOUS_ERROR_FILE

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def fake_yaml(
    tmp_path: Path, name: str = "exp.yaml", fail_seeds: str = "", seeds: str = "[0, 1, 2]"
) -> Path:
    """A two-stage sweep (pretrain, then scratch vs fine-tune) run by tests/sweep/fake_train.py."""
    text = f"""
experiment: exp
program: fake_train
env:
  PYTHONPATH: "{HERE}"
  FAKE_TRAIN_LOG: "{tmp_path / "invocations.log"}"
  FAKE_TRAIN_FAIL_SEEDS: "{fail_seeds}"
args: {{backbone: gru, total_steps: 300, eval_every: 100}}
grid: {{seed: {seeds}}}
stages:
  - name: pretrain
    args: {{envs: ["1-1", env1], eval_envs: [env1, env4]}}
  - name: finetune
    tags: {{target: env4}}
    args: {{envs: env4}}
    variants:
      - name: scratch
      - name: pretrained
        init_from: {{stage: pretrain, match: [seed]}}
"""
    path = tmp_path / name
    path.write_text(text)
    return path


def invocations(tmp_path: Path) -> list[str]:
    log = tmp_path / "invocations.log"
    return log.read_text().splitlines() if log.exists() else []


def sweep_once(yaml_path: Path, root: Path, retry_failed: bool = False) -> dict[str, str]:
    sweep = load_sweep(yaml_path)
    executor = LocalExecutor(workers=2)
    try:
        records = run_sweep(sweep, root, executor, retry_failed=retry_failed, progress=False)
    finally:
        executor.close()
    return {r.run_id: r.status for r in records}


def test_sweep_runs_everything_and_writes_run_dirs_and_index(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    statuses = sweep_once(fake_yaml(tmp_path), root)
    assert len(statuses) == 9 and set(statuses.values()) == {"done"}
    for run_id in statuses:
        run_dir = root / run_id
        for name in (CONFIG_FILE, METRICS_FILE, EVAL_FILE, CHECKPOINT_FILE, DONE_FILE):
            assert (run_dir / name).exists(), (run_id, name)
        config = json.loads((run_dir / CONFIG_FILE).read_text())
        assert config["tags"]["experiment"] == "exp" and config["tags"]["stage"] in (
            "pretrain",
            "finetune",
        )
        if config["tags"]["condition"] == "pretrained":
            assert (
                config["init_from"].endswith(CHECKPOINT_FILE)
                and "/exp/pretrain/" in config["init_from"]
            )
    index = pd.read_csv(root / "exp" / "index.csv")
    assert len(index) == 9 and set(index["status"]) == {"done"}
    assert set(index.columns) >= {
        "run_id",
        "stage",
        "args",
        "tags",
        "status",
        "run_dir",
        "error",
        "wall_time_s",
    }
    assert (index["wall_time_s"] > 0).all()
    assert {r.run_id for r in read_index(root / "exp" / "index.json")} == set(statuses)


def test_done_runs_are_not_rerun(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    yaml_path = fake_yaml(tmp_path)
    sweep_once(yaml_path, root)
    assert len(invocations(tmp_path)) == 9
    statuses = sweep_once(yaml_path, root)
    assert set(statuses.values()) == {"done"}
    assert len(invocations(tmp_path)) == 9  # nothing ran again
    assert {r.note for r in read_index(root / "exp")} == {"already done"}


def test_failure_is_isolated_recorded_and_retried(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    statuses = sweep_once(fake_yaml(tmp_path, fail_seeds="1"), root)
    by_status: dict[str, list[str]] = {}
    for run_id, status in statuses.items():
        by_status.setdefault(status, []).append(run_id)
    # seed 1: pretrain and scratch fail; the fine-tune that needs the failed pretrain is skipped
    assert sorted(by_status) == ["done", "failed", "skipped-dependency-failed"]
    assert len(by_status["done"]) == 6
    assert all("-s1-" in r for r in by_status["failed"]) and len(by_status["failed"]) == 2
    assert by_status["skipped-dependency-failed"] == [r for r in statuses if "pretrained-s1" in r]
    index = {r.run_id: r for r in read_index(root / "exp")}
    failed = index[next(r for r in by_status["failed"] if "/pretrain/" in r)]
    assert failed.exit_code == 3
    assert (
        failed.error.startswith("exit code 3")
        and "fake failure on purpose (seed 1)" in failed.error
    )
    assert "fake failure on purpose" in (Path(failed.run_dir) / ERROR_FILE).read_text()
    csv_index = pd.read_csv(root / "exp" / "index.csv")
    assert (csv_index["status"] == "failed").sum() == 2

    # A sweep without --retry-failed leaves failed runs alone (and so their dependents too).
    n = len(invocations(tmp_path))
    fixed = fake_yaml(tmp_path, name="fixed.yaml")  # same runs, the failure switched off
    assert sweep_once(fixed, root) == statuses
    assert len(invocations(tmp_path)) == n

    # --retry-failed reruns the failed ones and the skipped dependent, nothing else.
    statuses = sweep_once(fixed, root, retry_failed=True)
    assert set(statuses.values()) == {"done"}
    rerun = invocations(tmp_path)[n:]
    assert len(rerun) == 3 and all("-s1-" in line for line in rerun)
    assert not (Path(failed.run_dir) / ERROR_FILE).exists()
    # the failed attempt's config.json was cleared (the program refuses a used directory), its
    # error kept aside
    assert "fake failure" in (Path(failed.run_dir) / PREVIOUS_ERROR_FILE).read_text()
    assert all(r.status == "done" and not r.error for r in read_index(root / "exp"))


def test_interrupted_run_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    root = tmp_path / "runs"
    yaml_path = fake_yaml(tmp_path, seeds="[0]")
    sweep = load_sweep(yaml_path)
    pre = next(r for r in sweep.runs if r.stage == "pretrain")
    run_dir = pre.run_dir(root)
    run_dir.mkdir(parents=True)
    (run_dir / CHECKPOINT_FILE).write_bytes(b"half-way")
    planned = {p.spec.run_id: p for p in plan(sweep, root)}
    assert planned[pre.run_id].resume and planned[pre.run_id].due
    sweep_once(yaml_path, root)
    lines = dict(line.split() for line in invocations(tmp_path))
    assert lines[str(run_dir.absolute())] == "1"  # --resume was passed
    assert sum(flag == "1" for flag in lines.values()) == 1


def test_cli_dry_run_then_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    yaml_path = fake_yaml(tmp_path, seeds="[0]")
    root = tmp_path / "runs"
    assert main([str(yaml_path), "--root", str(root), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert (
        "3 runs (exp, size full): 3 to run" in out and "python -m fake_train --backbone gru" in out
    )
    assert not root.exists()
    assert main([str(yaml_path), "--root", str(root), "--workers", "2", "--no-progress"]) == 0
    assert "done 3" in capsys.readouterr().out
    assert main([str(yaml_path), "--root", str(root), "--size", "smoke"]) == 2
    assert "only --size full is valid" in capsys.readouterr().err


def test_cli_exit_status_reports_failures(tmp_path: Path) -> None:
    yaml_path = fake_yaml(tmp_path, seeds="[0, 1]", fail_seeds="1")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "morph.sweep",
            str(yaml_path),
            "--root",
            str(tmp_path / "runs"),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert proc.returncode == 1
    assert "done 3, failed 2, skipped-dependency-failed 1" in proc.stdout
    assert "fake failure" not in proc.stdout and "exit code 3" in proc.stderr


def test_bad_yaml_is_a_clear_cli_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("experiment: e\nstage: []\n")
    assert main([str(bad)]) == 2
    assert "unknown key(s) ['stage']" in capsys.readouterr().err
    assert main([str(tmp_path / "missing.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "named"),
    [
        ("{backbone: nope}", "unknown backbone 'nope'"),
        ("{envs: env99}", "env99"),
        ("{total_steps: -5}", "total_steps must be positive"),
        ("{set: {sac.nope: 1}}", "nope"),
        ("{set: {backbone.nope: 1}}", "unknown backbone field 'nope'"),
    ],
)
def test_a_bad_value_in_the_yaml_is_refused_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: str, named: str
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "experiment: e\nargs: {backbone: gru, envs: env4}\ngrid: {seed: [0, 1]}\n"
        f"stages: [{{name: s, args: {args}}}]\n"
    )
    root = tmp_path / "runs"
    for extra in (["--dry-run"], ["--no-progress"]):
        assert main([str(bad), "--root", str(root), *extra]) == 2
        err = capsys.readouterr().err
        assert "e: run e/s/" in err and named in err, err
    assert not root.exists()  # nothing started


def test_finished_runs_are_not_checked_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from morph.sweep.__main__ import check_runs
    from morph.train import cli as train_cli

    path = tmp_path / "e.yaml"
    path.write_text(
        "experiment: e\nargs: {backbone: gru, envs: env4}\ngrid: {seed: [0, 1]}\n"
        "stages: [{name: s}]\n"
    )
    sweep = load_sweep(path)
    checked: list[str] = []
    monkeypatch.setattr(train_cli, "check_args", lambda argv, parser=None: checked.append(argv))
    root, restore = tmp_path / "runs", tmp_path / "results"
    first, second = (spec.run_id for spec in sweep.runs)
    (root / first).mkdir(parents=True)
    (root / first / DONE_FILE).write_text("{}")  # finished here
    check_runs(sweep, root, None)
    assert len(checked) == 1 and str(root / second) in checked[0]
    (restore / second).mkdir(parents=True)
    (restore / second / DONE_FILE).write_text("{}")  # finished there, to be restored
    checked.clear()
    check_runs(sweep, root, None, restore)
    assert checked == []


def test_a_failed_run_is_reported_with_its_error_line() -> None:
    from morph.sweep.__main__ import failure_line
    from morph.sweep.index import RunRecord

    rec = RunRecord(
        run_id="e/s/x", experiment="e", stage="s", name="x", status="failed", run_dir=""
    )
    rec.error = "exit code 2\npybullet build time: ...\nmorph.train: error: bad --envs\n"
    assert failure_line(rec) == "exit code 2: morph.train: error: bad --envs"
    rec.error = "exit code -9\nrun  40%|####    | 4000/10000\r run  41%|####"
    assert failure_line(rec).startswith("exit code -9: run  40%")  # one line, not a fragment
    rec.error = "exit code 9"
    assert failure_line(rec) == "exit code 9"
    rec.error, rec.note = "", "failed earlier"
    assert failure_line(rec) == "failed earlier"


@pytest.mark.slow
def test_real_tiny_training_sweep(tmp_path: Path) -> None:
    pytest.importorskip("morph.train")
    text = """
experiment: tiny
args:
  backbone: gru
  preset: tiny
  total_steps: 200
  eval_every: 100
  eval_episodes: 2
  final_eval_episodes: 2
  no_progress: true
  set: {sac.learning_starts: 100}
grid: {seed: [0]}
stages:
  - name: pretrain
    args: {envs: ["1-1", env1], eval_envs: [env4]}
  - name: finetune
    tags: {target: env4}
    args: {envs: env4}
    variants:
      - name: pretrained
        init_from: {stage: pretrain, match: [seed]}
"""
    yaml_path = tmp_path / "tiny.yaml"
    yaml_path.write_text(text)
    root = tmp_path / "runs"
    statuses = sweep_once(yaml_path, root)
    errors = {r.run_id: r.error for r in read_index(root / "tiny") if r.error}
    assert set(statuses.values()) == {"done"}, errors
    for run_id in statuses:
        run_dir = root / run_id
        config = json.loads((run_dir / CONFIG_FILE).read_text())
        assert config["tags"]["experiment"] == "tiny"
        assert not pd.read_csv(run_dir / METRICS_FILE).empty
        assert set(pd.read_csv(run_dir / EVAL_FILE)["morphology"]) >= {"env4"}
