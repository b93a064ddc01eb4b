"""Policy-only export: a small weights-only file that acts exactly as the trained agent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from morph import export, train
from morph.envs import MultiMorphologyVectorEnv
from morph.evaluate import load_agent
from morph.run_dir import CHECKPOINT_FILE

TINY = ["--preset", "tiny", "--set", "sac.learning_starts=64", "--set", "sac.batch_size=32",
        "--eval-every", "0", "--final-eval-episodes", "1", "--no-progress"]  # fmt: skip


@pytest.mark.parametrize("backbone", ["gru", "mlp"])
def test_exported_policy_acts_as_the_agent(tmp_path: Path, backbone: str) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY, "--backbone", backbone, "--envs", "1-1,env4", "--eval-envs", "env4",
                       "--total-steps", "200", "--run-dir", str(run)]) == 0  # fmt: skip
    out = tmp_path / "policy.pt"
    assert export.main([str(run), "--out", str(out)]) == 0
    assert out.stat().st_size < (run / CHECKPOINT_FILE).stat().st_size / 5
    data = torch.load(out, weights_only=True)
    assert data["kind"] == export.POLICY_FORMAT and "critics" not in data
    agent, _ = load_agent(run)
    policy = export.load_policy(out)
    with MultiMorphologyVectorEnv(["1-1", "env4"], num_envs=4, n_max=3) as env:
        obs = env.reset(seed=1)
        for _ in range(5):
            expected = agent.act_np(obs, deterministic=True)
            np.testing.assert_array_equal(policy(obs), expected)
            obs = env.step(expected * 0.2)[0]
    # a checkpoint loads as a policy too; a policy file is not exported twice
    np.testing.assert_array_equal(export.load_policy(run)(obs), policy(obs))
    assert export.main([str(out), "--out", str(tmp_path / "again.pt")]) == 2


def test_collect_keeps_the_small_artifacts_and_a_policy(tmp_path: Path) -> None:
    from morph.sweep.collect import collect

    root = tmp_path / "runs"
    done = root / "exp" / "pretrain" / "gru-s0"
    unfinished = root / "exp" / "pretrain" / "gru-s1"
    assert train.main([*TINY, "--backbone", "gru", "--envs", "env4", "--eval-envs", "env4",
                       "--total-steps", "100", "--run-dir", str(done)]) == 0  # fmt: skip
    unfinished.mkdir(parents=True)
    (unfinished / "config.json").write_text("{}")
    out = tmp_path / "kept"
    assert collect(root, out) == [out / "exp" / "pretrain" / "gru-s0"]
    kept = out / "exp" / "pretrain" / "gru-s0"
    names = {p.name for p in kept.iterdir()}
    assert {"config.json", "metrics.csv", "eval.csv", "done.json", "policy.pt"} <= names
    assert "checkpoint.pt" not in names and not (out / "exp" / "pretrain" / "gru-s1").exists()
    assert collect(root, out) == []  # already collected
    export.load_policy(kept / "policy.pt")
