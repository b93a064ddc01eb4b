"""The Ray executor on a local Ray with 2 CPUs: one test, a couple of fake jobs."""

from __future__ import annotations

from pathlib import Path

import pytest

from morph.sweep import RayExecutor, load_sweep, read_index, run_sweep

HERE = Path(__file__).resolve().parent


def test_ray_executor_runs_jobs_and_isolates_a_failure(tmp_path: Path) -> None:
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
    finally:
        executor.close()
    status = {r.name: r.status for r in records}
    assert status == {"gru-scratch-s0": "done", "gru-scratch-s1": "failed"}
    failed = next(r for r in read_index(tmp_path / "runs" / "rayexp") if r.status == "failed")
    assert failed.exit_code == 3 and "fake failure on purpose" in failed.error
