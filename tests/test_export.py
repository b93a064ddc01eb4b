"""Policy-only export: a small weights-only file that acts exactly as the trained agent."""

from __future__ import annotations

import csv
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


@pytest.mark.parametrize("backbone", ["gru", "mlp"])
def test_load_policy_acts_on_flat_single_arm_observations(tmp_path: Path, backbone: str) -> None:
    import morph
    from morph.envs import PlanarReacherEnv
    from morph.layout import pad_flat_obs
    from morph.morphology import THETA_MAX

    run = tmp_path / "run"
    assert train.main([*TINY, "--backbone", backbone, "--envs", "env4", "--eval-envs", "env4",
                       "--n-max", "4", "--total-steps", "100", "--run-dir", str(run)]) == 0  # fmt: skip
    out = tmp_path / "policy.pt"
    assert export.main([str(run), "--out", str(out)]) == 0
    assert morph.load_policy is export.load_policy
    unit, radians = morph.load_policy(out), morph.load_policy(out, radians=True)
    env = PlanarReacherEnv("env4")  # 3 links, one fewer than the networks' n_max
    obs, _ = env.reset(seed=2)
    flats = []
    for _ in range(3):
        action = unit(obs)  # (3,) unit actions
        assert action.shape == (3,) and np.abs(action).max() <= 1.0
        # the same as on the padded observation of that arm, padded to the run's n_max
        padded = unit(pad_flat_obs([obs], [3], 4))  # [1, 4]
        np.testing.assert_allclose(action, padded[0, :3], rtol=1e-5, atol=1e-6)
        assert padded[0, 3] == 0.0
        np.testing.assert_allclose(radians(obs), action * THETA_MAX, rtol=1e-6)
        flats.append(obs)
        obs, *_ = env.step(radians(obs))
    batch = unit(np.stack(flats))  # [B, 3]
    np.testing.assert_allclose(batch, [unit(f) for f in flats], rtol=1e-5, atol=1e-6)
    env.close()
    with pytest.raises(ValueError, match=r"flat observation must have shape \(4 \* N \+ 1,\)"):
        unit(np.zeros(12))


def test_import_morph_is_light() -> None:
    """``import morph`` loads no submodule and no torch; ``morph.load_policy`` loads on use."""
    import subprocess
    import sys

    code = (
        "import sys, morph\n"
        "heavy = [m for m in ('torch', 'numpy', 'morph.export', 'morph.envs') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert callable(morph.load_policy) and 'morph.export' in sys.modules\n"
        "try:\n    morph.no_such_thing\nexcept AttributeError as err:\n    print(err)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "module 'morph' has no attribute 'no_such_thing'"


def test_evaluate_reads_policy_files_and_the_scripted_controller(tmp_path: Path, capsys) -> None:
    from morph import evaluate

    run = tmp_path / "run"
    assert train.main([*TINY, "--backbone", "gru", "--envs", "env4", "--eval-envs", "env4",
                       "--total-steps", "100", "--run-dir", str(run)]) == 0  # fmt: skip
    policy = tmp_path / "policy.pt"
    assert export.main([str(run), "--out", str(policy)]) == 0
    common = ["--envs", "env4,1-1", "--episodes", "3"]
    assert evaluate.main([str(run), *common, "--out", str(tmp_path / "a.csv")]) == 0
    md = tmp_path / "b.md"
    assert evaluate.main([str(policy), *common, "--out", str(tmp_path / "b.csv"),
                          "--markdown", str(md)]) == 0  # fmt: skip
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    text = md.read_text()
    assert "| `env4` | 3 |" in text and f"Command: `python -m morph.evaluate {policy}" in text
    assert evaluate.main(["scripted", "--envs", "env4", "--episodes", "2"]) == 2  # needs --out
    assert "give --out" in capsys.readouterr().err
    out = tmp_path / "s.csv"
    assert evaluate.main(["scripted", "--envs", "env4", "--episodes", "2", "--out", str(out)]) == 0
    with out.open(newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert float(row["success_rate"]) == 1.0  # the controller reaches both goals
