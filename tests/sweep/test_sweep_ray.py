"""The Ray executor: a local Ray with 2 CPUs in one test (one Ray start, a few fake jobs), and
the task wrapper that keeps a job cancellable."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from fake_train import pid_of  # tests/sweep/fake_train.py
from test_sweep_stop import alive

from morph.run_dir import CHECKPOINT_FILE
from morph.sweep import Job, RayExecutor, load_sweep, read_index, run_sweep
from morph.sweep.jobs import ERROR_FILE

HERE = Path(__file__).resolve().parent


def test_ray_executor_runs_jobs_isolates_a_failure_and_stops_gently(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    yaml_path = tmp_path / "ray.yaml"
    yaml_path.write_text(
        f"""
experiment: rayexp
program: fake_train
env: {{PYTHONPATH: "{HERE}", FAKE_TRAIN_FAIL_SEEDS: "1"}}
resources: {{cpus: 1, gpus: 0}}
args: {{backbone: gru, envs: env4, total_steps: 200, eval_every: 100}}
grid: {{seed: [0, 1]}}
stages: [{{name: train}}]
"""
    )
    sweep = load_sweep(yaml_path)
    executor = RayExecutor(workers=2)  # ray.init(num_cpus=2, include_dashboard=False)
    try:
        import ray

        assert ray.cluster_resources().get("CPU") == 2
        records = run_sweep(sweep, tmp_path / "runs", executor, progress=False)
        stopped, stopped_pid = _interrupt_a_sleeping_job(executor, tmp_path / "stopped")
    finally:
        executor.close()
    # interrupt(): the task forwarded SIGTERM, the program checkpointed and ended, no error.txt
    assert stopped.interrupted and not stopped.ok
    assert (tmp_path / "stopped" / CHECKPOINT_FILE).exists()
    assert not (tmp_path / "stopped" / ERROR_FILE).exists()
    assert not alive(stopped_pid)
    status = {r.name: r.status for r in records}
    assert status == {"gru-scratch-s0": "done", "gru-scratch-s1": "failed"}
    failed = next(r for r in read_index(tmp_path / "runs" / "rayexp") if r.status == "failed")
    assert failed.exit_code == 3 and "fake failure on purpose" in failed.error


def _interrupt_a_sleeping_job(executor: RayExecutor, run_dir: Path):
    """Submit a fake run that sleeps 120 s, interrupt it once it runs; its result and pid."""
    job = Job(
        run_id="rayexp/train/sleeper",
        run_dir=str(run_dir),
        program="fake_train",
        args=("--backbone", "gru", "--envs", "env4", "--run-dir", str(run_dir)),
        cwd=str(HERE),
        env={"PYTHONPATH": str(HERE), "FAKE_TRAIN_SLEEP": "120"},
    )
    executor.submit(job)
    pid = pid_of(run_dir)
    executor.interrupt()
    start = time.monotonic()
    (result,) = executor.wait_any()
    assert time.monotonic() - start < 60  # stopped, not slept out
    return result, pid


def test_a_ray_task_started_with_sigint_ignored_can_still_be_cancelled(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Ray's gentle cancel is a KeyboardInterrupt raised through SIGINT, which a worker started
    from a background shell ignores; the task handles SIGINT while it runs, and gives it back."""
    from morph.sweep import executors

    seen = []
    monkeypatch.setattr(
        executors, "run_job", lambda job: seen.append(signal.getsignal(signal.SIGINT))
    )
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        executors.run_job_in_ray_task(None)  # type: ignore[arg-type]
        assert seen == [signal.default_int_handler]
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)
