"""Item 1 of issue 13: one process per run directory. A second ``morph.train`` or sweep on a run
directory in use says "run DIR is in use by pid N" and leaves it alone; the lock of a killed
process does not block. Every test here runs two real processes."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from morph import train
from morph.run_dir import CHECKPOINT_FILE, CONFIG_FILE, DONE_FILE, METRICS_FILE
from morph.run_lock import LOCK_FILE, RUN_IN_USE_EXIT_CODE, RunInUse, RunLock, holder
from morph.sweep import LocalExecutor, load_sweep, read_index, run_job, run_sweep
from morph.sweep.jobs import ERROR_FILE, SWEEP_FILE
from morph.sweep.runner import _job, plan

from .tiny import REPO, SWEEP_DIR, TINY_RUN, wait_for

HOLD = (
    "import sys, time\n"
    "from morph.run_lock import RunLock\n"
    "RunLock(sys.argv[1]).acquire()\n"
    "print('locked', flush=True)\n"
    "time.sleep(300)\n"
)
"""A process that takes a run directory's lock and keeps it until it is killed."""


def _hold(run_dir: Path) -> subprocess.Popen[str]:
    run_dir.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run_dir)], stdout=subprocess.PIPE, text=True, cwd=REPO
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


def _kill(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)


def test_a_killed_holder_does_not_block(tmp_path: Path, capsys) -> None:
    run_dir = tmp_path / "run"
    proc = _hold(run_dir)
    try:
        busy = holder(run_dir)
        assert busy is not None and busy.pid == proc.pid
        with pytest.raises(RunInUse, match=f"run {run_dir} is in use by pid {proc.pid}"):
            RunLock(run_dir).acquire()
        rc = train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run_dir)])
        assert rc == RUN_IN_USE_EXIT_CODE
        err = capsys.readouterr().err.strip()
        assert err == f"morph.train: run {run_dir} is in use by pid {proc.pid}; skipped"
        assert not (run_dir / CONFIG_FILE).exists()
    finally:
        _kill(proc)
    assert (run_dir / LOCK_FILE).read_text().strip() == str(proc.pid)  # stale: its holder is dead
    assert holder(run_dir) is None
    rc = train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run_dir)])
    assert rc == 0 and (run_dir / DONE_FILE).exists()


@pytest.mark.slow
def test_a_second_training_of_a_running_run_is_refused(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    args = [*TINY_RUN, "--total-steps", "10000000", "--run-dir", str(run_dir)]
    first = subprocess.Popen(
        [sys.executable, "-m", "morph.train", *args],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_for(run_dir / CHECKPOINT_FILE, timeout=180)
        config = (run_dir / CONFIG_FILE).read_text()
        for extra in ([], ["--resume"]):
            second = subprocess.run(
                [sys.executable, "-m", "morph.train", *args, *extra],
                cwd=REPO,
                capture_output=True,
                text=True,
                timeout=120,
            )
            assert second.returncode == RUN_IN_USE_EXIT_CODE, second.stderr
            # (pybullet prints its build time first)
            assert second.stderr.strip().splitlines()[-1] == (
                f"morph.train: run {run_dir} is in use by pid {first.pid}; skipped"
            )
            assert "morph.train: backbone=" not in second.stdout  # it did not start
        assert (run_dir / CONFIG_FILE).read_text() == config
        assert first.poll() is None  # the first one trains on, undisturbed
    finally:
        _kill(first)
    assert holder(run_dir) is None  # SIGKILL released it
    with RunLock(run_dir):
        pass


def _sweep_yaml(tmp_path: Path, sleep: float) -> Path:
    """Three runs of the fake training program (a pretraining, a fine-tune of it, a run from
    scratch), each taking ``sleep`` seconds."""
    path = tmp_path / "exp.yaml"
    path.write_text(
        f"""
experiment: exp
program: fake_train
env:
  PYTHONPATH: "{SWEEP_DIR}"
  FAKE_TRAIN_LOG: "{tmp_path / "invocations.log"}"
  FAKE_TRAIN_SLEEP: "{sleep}"
args: {{backbone: gru, total_steps: 300, eval_every: 100, seed: 0}}
stages:
  - name: pretrain
    args: {{envs: env1}}
  - name: finetune
    args: {{envs: env4}}
    variants:
      - name: scratch
      - name: pretrained
        init_from: {{stage: pretrain}}
"""
    )
    return path


@pytest.mark.slow
def test_two_sweeps_on_one_root_train_each_run_once(tmp_path: Path) -> None:
    yaml_path = _sweep_yaml(tmp_path, sleep=2)
    root = tmp_path / "runs"
    cmd = [sys.executable, "-m", "morph.sweep", str(yaml_path), "--root", str(root),
           "--workers", "1", "--no-progress"]  # fmt: skip
    procs = [
        subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    for proc, (out, err) in zip(procs, outputs, strict=True):
        assert proc.returncode in (0, 1), (out, err)
        assert "failed" not in out and "Traceback" not in err, (out, err)
    started = [line.split()[0] for line in (tmp_path / "invocations.log").read_text().splitlines()]
    run_dirs = [r.run_dir(root.absolute()) for r in load_sweep(yaml_path).runs]
    assert sorted(started) == sorted(map(str, run_dirs))  # each run trained exactly once
    assert all((d / DONE_FILE).exists() for d in run_dirs)


def test_a_sweep_leaves_a_run_in_use_alone(tmp_path: Path) -> None:
    yaml_path = _sweep_yaml(tmp_path, sleep=0)
    root = tmp_path / "runs"
    sweep = load_sweep(yaml_path)
    pre = next(r for r in sweep.runs if r.stage == "pretrain")
    run_dir = pre.run_dir(root.absolute())
    run_dir.mkdir(parents=True)
    (run_dir / CONFIG_FILE).write_text("{}")  # what a fresh start would delete
    (run_dir / METRICS_FILE).write_text("step\n")
    proc = _hold(run_dir)
    try:
        executor = LocalExecutor(workers=1)
        try:
            records = {r.run_id: r for r in run_sweep(sweep, root, executor, progress=False)}
        finally:
            executor.close()
    finally:
        _kill(proc)
    statuses = {f"{r.stage}/{r.tags['condition']}": r.status for r in records.values()}
    assert statuses == {
        "pretrain/scratch": "in-progress-elsewhere",
        "finetune/pretrained": "in-progress-elsewhere",
        "finetune/scratch": "done",
    }
    busy = records[pre.run_id]
    assert busy.note == f"run {run_dir} is in use by pid {proc.pid}" and not busy.error
    assert (run_dir / CONFIG_FILE).read_text() == "{}" and (run_dir / METRICS_FILE).exists()
    assert not (run_dir / ERROR_FILE).exists() and not (run_dir / SWEEP_FILE).exists()
    index = {r.run_id: r.status for r in read_index(root / "exp")}
    assert index[pre.run_id] == "in-progress-elsewhere"


def test_a_job_decides_under_the_lock_from_what_is_on_disk(tmp_path: Path) -> None:
    """A run planned fresh that another process checkpointed meanwhile is resumed, not wiped;
    one finished meanwhile is not rerun."""
    yaml_path = _sweep_yaml(tmp_path, sleep=0)
    root = tmp_path / "runs"
    sweep = load_sweep(yaml_path)
    planned = {p.spec.run_id: p for p in plan(sweep, root)}
    pre = next(r for r in sweep.runs if r.stage == "pretrain")
    scratch = next(r for r in sweep.runs if r.stage == "finetune" and r.init_from is None)
    assert not planned[pre.run_id].resume
    pre_dir, scratch_dir = pre.run_dir(root.absolute()), scratch.run_dir(root.absolute())
    pre_dir.mkdir(parents=True)
    (pre_dir / CHECKPOINT_FILE).write_bytes(b"half-way")
    (pre_dir / CONFIG_FILE).write_text("{}")
    scratch_dir.mkdir(parents=True)
    (scratch_dir / DONE_FILE).write_text("{}")
    result = run_job(_job(pre, root.absolute(), False, str(REPO)))
    done = run_job(_job(scratch, root.absolute(), False, str(REPO)))
    assert result.ok, result.error
    lines = dict(line.split() for line in (tmp_path / "invocations.log").read_text().splitlines())
    assert lines == {str(pre_dir): "1"}  # resumed; the finished scratch run not started
    assert done.ok and done.elsewhere == "found finished"
    assert json.loads((scratch_dir / DONE_FILE).read_text()) == {}
