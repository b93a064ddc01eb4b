"""The zoo: its committed entries act and fine-tune; adding an entry; clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from morph import evaluate, train
from morph.checkpoint import load_checkpoint
from morph.envs import MultiMorphologyVectorEnv
from morph.export import AGENT_FORMAT, load_policy
from morph.run_dir import CONFIG_FILE
from morph.zoo import entries, entry, resolve
from morph.zoo.__main__ import add_entry
from morph.zoo.__main__ import main as zoo_main

COMMITTED = ("gru-2+4", "gru-env4")
FAST = ["--no-progress", "--eval-episodes", "2", "--final-eval-episodes", "2", "--log-every", "100"]


def test_the_committed_entries_are_listed_with_their_evaluation_and_command() -> None:
    by_name = {e.name: e for e in entries()}
    assert set(COMMITTED) <= set(by_name)
    e = by_name["gru-2+4"]
    assert e.train_envs == ("1-1", "env1") and e.total_steps == 150_000
    assert set(e.success) == {"1.0-1.0", "env1", "env4"}
    assert (
        e.command.startswith("python -m morph.train --backbone gru")
        and "--run-dir" not in e.command
    )
    assert load_checkpoint(resolve("zoo:gru-2+4"))["kind"] == AGENT_FORMAT


def test_a_zoo_policy_acts_on_padded_and_flat_observations() -> None:
    policy = load_policy("zoo:gru-env4")
    env = MultiMorphologyVectorEnv(["env4"], num_envs=2, n_max=5)  # 3 links in 5 slots
    try:
        obs = env.reset(seed=0)
    finally:
        env.close()
    assert obs.mask[:, 3:].sum() == 0  # the last two slots are padding
    actions = policy(obs)  # [K, N_max]
    assert actions.shape == (2, 5) and np.all(np.abs(actions) <= 1.0)
    np.testing.assert_array_equal(actions[:, 3:], 0.0)
    flat = np.concatenate([obs.tokens[0, :3].reshape(-1), obs.globals[0]])  # (4 * 3 + 1,)
    np.testing.assert_allclose(policy(flat), actions[0, :3], rtol=1e-5, atol=1e-6)


def test_a_fine_tune_starts_from_a_zoo_agent(tmp_path: Path) -> None:
    run = tmp_path / "ft"
    argv = ["--init-from", "zoo:gru-2+4", "--envs", "env4", "--eval-envs", "env4",
            "--total-steps", "64", "--set", "sac.batch_size=32", "--no-compile",
            "--eval-every", "0", "--checkpoint-every", "0", "--run-dir", str(run), *FAST]  # fmt: skip
    assert train.main(argv) == 0
    carried = json.loads((run / CONFIG_FILE).read_text())["carried"]
    assert carried["init_from"] == "zoo:gru-2+4"
    saved = load_checkpoint(resolve("zoo:gru-2+4"))["agent"]["alpha"]["log_alpha"]
    assert carried["log_alpha"] == pytest.approx([float(torch.as_tensor(saved).mean())])


def test_evaluate_a_zoo_entry(tmp_path: Path) -> None:
    out = tmp_path / "eval.csv"
    argv = ["zoo:gru-env4", "--envs", "env4", "--episodes", "2", "--out", str(out)]
    assert evaluate.main(argv) == 0
    assert out.read_text().startswith("morphology,")


def test_add_an_entry_from_a_finished_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    argv = ["--backbone", "mlp", "--preset", "tiny", "--envs", "env4", "--eval-envs", "env4",
            "--total-steps", "64", "--set", "sac.batch_size=32", "--eval-every", "0",
            "--run-dir", str(run), *FAST]  # fmt: skip
    assert train.main(argv) == 0
    root = tmp_path / "zoo"
    folder = add_entry("mine", run, root)
    assert sorted(p.name for p in folder.iterdir()) == ["agent.pt", "config.json", "eval.csv"]
    assert entry("zoo:mine", root).success.keys() == {"env4"}
    assert "no-progress" not in entry("mine", root).command
    with pytest.raises(ValueError, match="exists"):
        add_entry("mine", run, root)
    add_entry("mine", run, root, force=True)
    with pytest.raises(ValueError, match="has not finished"):
        add_entry("other", tmp_path, root)
    with pytest.raises(ValueError, match="zoo names are"):
        add_entry("../escape", run, root)
    assert zoo_main(["--root", str(root)]) == 0
    assert "zoo:mine" in capsys.readouterr().out


def test_an_unknown_entry_names_the_ones_there_are() -> None:
    with pytest.raises(ValueError, match="no zoo entry 'nope'; the zoo has: .*gru-2\\+4"):
        resolve("zoo:nope")
    assert train.main(["--init-from", "zoo:nope", "--no-progress"]) == 2


def test_a_policy_file_is_refused_as_a_fine_tune_start(tmp_path: Path) -> None:
    from morph.checkpoint import save_checkpoint
    from morph.export import policy_payload

    policy = tmp_path / "policy.pt"
    save_checkpoint(policy, policy_payload(load_checkpoint(resolve("zoo:gru-env4")), "zoo"))
    argv = ["--init-from", str(policy), "--envs", "env4", "--eval-envs", "env4", "--no-progress"]
    assert train.main(argv) == 2
