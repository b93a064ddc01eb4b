"""Restoring finished runs from collected results: a new machine goes on without retraining."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from test_sweep_run import fake_yaml

from morph.export import AGENT_FORMAT, POLICY_FORMAT
from morph.run_dir import AGENT_FILE, CHECKPOINT_FILE, CONFIG_FILE, DONE_FILE
from morph.sweep import LocalExecutor, load_sweep, read_index, run_sweep
from morph.sweep.__main__ import main
from morph.sweep.collect import POLICY_FILE, collect
from morph.sweep.restore import MISSING_AGENT, PRESENT, RESTORED, RESTORED_FILE, restore
from morph.sweep.select import parse_where, select

TINY_YAML = """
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
    args: {envs: env4, total_steps: 150}
    variants:
      - name: scratch
      - name: pretrained
        init_from: {stage: pretrain, match: [seed]}
"""


def _run(yaml_path: Path, root: Path, where: list[str] | None = None) -> dict[str, str]:
    sweep = load_sweep(yaml_path)
    only = select(sweep, parse_where(where)) if where else None
    executor = LocalExecutor(workers=1)
    try:
        records = run_sweep(sweep, root, executor, progress=False, only=only)
    finally:
        executor.close()
    return {r.run_id: r.status for r in records}


def test_a_new_root_restores_the_pretraining_and_fine_tunes_from_its_agent_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = tmp_path / "tiny.yaml"
    yaml_path.write_text(TINY_YAML)
    sweep = load_sweep(yaml_path)
    pre = next(s for s in sweep.runs if s.stage == "pretrain")
    ft, scratch = (
        next(s for s in sweep.runs if s.stage == "finetune" and s.tags["condition"] == name)
        for name in ("pretrained", "scratch")
    )

    # the old machine: everything ran; its results were collected
    old = tmp_path / "old"
    assert set(_run(yaml_path, old).values()) == {"done"}
    results = tmp_path / "results"
    collect(old, results)
    kept = results / pre.run_id
    assert torch.load(kept / AGENT_FILE, weights_only=True)["kind"] == AGENT_FORMAT
    assert torch.load(kept / POLICY_FILE, weights_only=True)["kind"] == POLICY_FORMAT
    assert not (results / scratch.run_id / AGENT_FILE).exists()  # nothing starts from it
    # the fine-tunes are lost (not collected), as when a session ended during them
    for spec in (ft, scratch):
        for path in (results / spec.run_id).iterdir():
            path.unlink()
        (results / spec.run_id).rmdir()

    new = tmp_path / "new"
    assert main([str(yaml_path), "--root", str(new), "--workers", "1", "--no-progress",
                 "--restore-from", str(results)]) == 0  # fmt: skip
    assert "restored 1 finished run(s)" in capsys.readouterr().out
    assert not (new / pre.run_id / CHECKPOINT_FILE).exists()  # not trained again
    assert json.loads((new / pre.run_id / RESTORED_FILE).read_text())["from"].endswith(pre.run_id)
    assert {r.run_id: r.status for r in read_index(new / "tiny")} == {
        pre.run_id: "done",
        ft.run_id: "done",
        scratch.run_id: "done",
    }
    config = json.loads((new / ft.run_id / CONFIG_FILE).read_text())
    assert config["init_from"] == str(new / pre.run_id / AGENT_FILE)

    # the agent file starts the same fine-tune as the checkpoint did, bit for bit
    a = torch.load(old / ft.run_id / CHECKPOINT_FILE, weights_only=True)["agent"]
    b = torch.load(new / ft.run_id / CHECKPOINT_FILE, weights_only=True)["agent"]
    for key, value in a["actor"].items():
        torch.testing.assert_close(b["actor"][key], value, rtol=0, atol=0)
    for ca, cb in zip(a["critics"], b["critics"], strict=True):
        for key, value in ca.items():
            torch.testing.assert_close(cb[key], value, rtol=0, atol=0)
    assert a["alpha"]["log_alpha"] == b["alpha"]["log_alpha"]


def _fake_done(results: Path, run_id: str, *, agent: bool) -> None:
    run = results / run_id
    run.mkdir(parents=True)
    (run / CONFIG_FILE).write_text("{}")
    (run / POLICY_FILE).write_bytes(b"policy")
    if agent:
        (run / AGENT_FILE).write_bytes(b"agent")
    (run / DONE_FILE).write_text('{"step": 300}')


def test_restore_rules_sources_without_agent_files_present_runs_and_dry_runs(
    tmp_path: Path,
) -> None:
    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0, 1, 2]"))
    pre = {s.tags["seed"]: s for s in sweep.runs if s.stage == "pretrain"}
    results, root = tmp_path / "results", tmp_path / "runs"
    _fake_done(results, pre["0"].run_id, agent=False)  # its fine-tune is still to do
    _fake_done(results, pre["1"].run_id, agent=True)
    _fake_done(results, pre["2"].run_id, agent=True)
    (root / pre["2"].run_id).mkdir(parents=True)
    (root / pre["2"].run_id / CHECKPOINT_FILE).write_bytes(b"interrupted")

    dry = restore(sweep, root, results, dry_run=True)
    assert not (root / pre["1"].run_id / DONE_FILE).exists()  # a dry run writes nothing
    real = restore(sweep, root, results)
    assert dry == real  # and says what the real one does
    actions = {r.run_id: r.action for r in real}
    assert actions == {
        pre["0"].run_id: MISSING_AGENT,
        pre["1"].run_id: RESTORED,
        pre["2"].run_id: PRESENT,  # an interrupted attempt here is left to resume
    }
    assert not (root / pre["0"].run_id).exists()
    assert (root / pre["1"].run_id / AGENT_FILE).read_bytes() == b"agent"
    assert not (root / pre["2"].run_id / DONE_FILE).exists()
    # the fine-tune of seed 1 starts from the restored agent file
    ft1 = next(s for s in sweep.runs if s.init_from == pre["1"].run_id)
    assert ft1.checkpoint_arg(root) == str(root / pre["1"].run_id / AGENT_FILE)
    again = {r.run_id: r.action for r in restore(sweep, root, results)}  # a second time:
    assert pre["1"].run_id not in again and again[pre["2"].run_id] == PRESENT  # nothing new

    # a selection restores only its runs
    other = tmp_path / "other"
    only = select(sweep, parse_where(["seed=1"]))
    assert [r.run_id for r in restore(sweep, other, results, only=only)] == [pre["1"].run_id]


def test_restore_from_a_missing_folder_is_a_clear_cli_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = fake_yaml(tmp_path)
    missing = tmp_path / "nowhere"
    assert main([str(yaml_path), "--root", str(tmp_path / "runs"),
                 "--restore-from", str(missing)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert f"--restore-from {missing} is not a directory" in err and "morph.sweep.collect" in err


def test_cli_dry_run_shows_what_would_be_restored_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = fake_yaml(tmp_path, seeds="[0]")
    sweep = load_sweep(yaml_path)
    pre = next(s for s in sweep.runs if s.stage == "pretrain")
    results, root = tmp_path / "results", tmp_path / "runs"
    _fake_done(results, pre.run_id, agent=True)
    assert main([str(yaml_path), "--root", str(root), "--restore-from", str(results),
                 "--dry-run"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "would restore 1 finished run(s)" in out
    assert f"restore  {pre.run_id}" in out and "2 to run, 1 not" in out
    # the fine-tune's command as the real run will have it: from the restored agent file
    assert f"--init-from {root.absolute() / pre.run_id / AGENT_FILE}" in out
    assert not root.exists()


def test_a_source_whose_dependent_is_unfinished_here_needs_its_agent_file(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0]"))
    pre = next(s for s in sweep.runs if s.stage == "pretrain")
    ft = next(s for s in sweep.runs if s.init_from == pre.run_id)
    results, root = tmp_path / "results", tmp_path / "runs"
    _fake_done(results, pre.run_id, agent=False)
    _fake_done(results, ft.run_id, agent=False)
    (root / ft.run_id).mkdir(parents=True)  # here, the fine-tune was interrupted: it resumes,
    (root / ft.run_id / CHECKPOINT_FILE).write_bytes(b"x")  # so it still needs its source
    actions = {r.run_id: r.action for r in restore(sweep, root, results)}
    assert actions[pre.run_id] == MISSING_AGENT and actions[ft.run_id] == PRESENT
    assert not (root / pre.run_id).exists()


def test_failed_runs_locked_runs_and_interrupted_restores(tmp_path: Path) -> None:
    from morph.run_lock import RunLock
    from morph.sweep.jobs import ERROR_FILE

    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0, 1, 2]"))
    pre = {s.tags["seed"]: s for s in sweep.runs if s.stage == "pretrain"}
    results, root = tmp_path / "results", tmp_path / "runs"
    for seed in pre:
        _fake_done(results, pre[seed].run_id, agent=True)
    failed, locked, crashed = (root / pre[k].run_id for k in ("0", "1", "2"))
    failed.mkdir(parents=True)
    (failed / ERROR_FILE).write_text("exit code 3")
    locked.mkdir(parents=True)
    crashed.mkdir(parents=True)
    (crashed / RESTORED_FILE).write_text("{}")  # a restore killed before its done.json
    (crashed / CONFIG_FILE).write_text("{}")
    with RunLock(locked):  # another sweep is starting this run
        actions = {r.run_id: r.action for r in restore(sweep, root, results)}
    assert actions == {
        pre["0"].run_id: PRESENT,
        pre["1"].run_id: PRESENT,
        pre["2"].run_id: RESTORED,
    }
    assert not (failed / DONE_FILE).exists() and not (locked / DONE_FILE).exists()
    assert (crashed / DONE_FILE).read_text() == '{"step": 300}'
