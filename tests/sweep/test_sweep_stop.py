"""Stopping a sweep: SIGTERM / SIGINT stop its runs with a checkpoint, the next sweep resumes them.

The sweep runs as a subprocess (it installs its signal handlers in its main thread) over the fake
training program, which sleeps while the test signals; every run it starts is checked to have
ended with it (no training left running without its sweep).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from fake_train import pid_of  # tests/sweep/fake_train.py
from test_sweep_run import fake_yaml, invocations

from morph.run_dir import CHECKPOINT_FILE, DONE_FILE
from morph.sweep import load_sweep, read_index
from morph.sweep.__main__ import main
from morph.sweep.jobs import ERROR_FILE

REPO = Path(__file__).resolve().parents[2]


def _start_sweep(yaml_path: Path, root: Path, sleep: float) -> subprocess.Popen[str]:
    """``python -m morph.sweep`` with one worker, each fake run sleeping ``sleep`` seconds; SIGINT
    reset to its default in the child (a test runner in the background may ignore it)."""
    env = {**os.environ, "FAKE_TRAIN_SLEEP": str(sleep)}
    cmd = [sys.executable, "-m", "morph.sweep", str(yaml_path), "--root", str(root),
           "--workers", "1", "--no-progress"]  # fmt: skip
    return subprocess.Popen(
        cmd,
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def alive(pid: int) -> bool:
    """Whether process ``pid`` still exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _statuses(root: Path) -> dict[str, str]:
    """Each run's status in the index, by its stage and condition (``finetune/scratch``)."""
    return {f"{r.stage}/{r.tags.get('condition', '')}": r.status for r in read_index(root / "exp")}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stopped_sweep_stops_its_runs_and_the_next_one_resumes_them(
    tmp_path: Path, sig: signal.Signals, capsys: pytest.CaptureFixture[str]
) -> None:
    yaml_path = fake_yaml(tmp_path, seeds="[0]")
    root = tmp_path / "runs"
    pretrain = next(r for r in load_sweep(yaml_path).runs if r.stage == "pretrain")
    run_dir = pretrain.run_dir(root)
    proc = _start_sweep(yaml_path, root, sleep=120)
    try:
        pid = pid_of(run_dir)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)  # well before the fake's 120 s sleep ends
    finally:
        proc.kill()
    assert proc.returncode == 128 + sig, err
    assert f"{sig.name} received" in err and "rerun the same command" in err
    assert not alive(pid)  # the sweep took its run down with it
    assert (run_dir / CHECKPOINT_FILE).exists() and not (run_dir / ERROR_FILE).exists()
    assert _statuses(root) == {
        "pretrain/scratch": "interrupted",
        "finetune/scratch": "pending",
        "finetune/pretrained": "pending",
    }

    # The same command again: the interrupted run resumes, the others start; all finish.
    assert main([str(yaml_path), "--root", str(root), "--no-progress"]) == 0
    assert "done 3" in capsys.readouterr().out
    resumed = dict(line.split() for line in invocations(tmp_path))
    assert resumed[str(run_dir.absolute())] == "1"
    assert (run_dir / DONE_FILE).exists()


def test_a_run_stopped_on_its_own_is_interrupted_not_failed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGTERM to one training (not its sweep): that run is ``interrupted``, the run that starts
    from it waits for the next sweep, the sweep goes on with the rest."""
    yaml_path = fake_yaml(tmp_path, seeds="[0]")
    root = tmp_path / "runs"
    pretrain = next(r for r in load_sweep(yaml_path).runs if r.stage == "pretrain")
    proc = _start_sweep(yaml_path, root, sleep=2)
    try:
        os.kill(pid_of(pretrain.run_dir(root)), signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 1, err  # not every run is done
    assert _statuses(root) == {
        "pretrain/scratch": "interrupted",
        "finetune/scratch": "done",
        "finetune/pretrained": "pending",
    }
    assert "interrupted (exit code 143)" in err
    assert not (pretrain.run_dir(root) / ERROR_FILE).exists()
    assert main([str(yaml_path), "--root", str(root), "--no-progress"]) == 0  # no --retry-failed
    assert "done 3" in capsys.readouterr().out
