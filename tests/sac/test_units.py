"""``sac.token_units``: the networks read tokens in metres or in units of the arm's reach."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from morph import export, train
from morph.envs import MultiMorphologyVectorEnv
from morph.envs.kinematics import link_points
from morph.evaluate import load_agent
from morph.morphology import parse_spec
from morph.run_dir import CONFIG_FILE
from morph.sac import SACAgent, SACConfig
from morph.sac import units as units_module
from morph.sac.units import TOKEN_UNITS, apply_token_units, arm_reach, to_reach_units

from .helpers import SPEC, LinkMLPBackbone, make_batch

ARMS = ["env6", "0.6-1.4-1.4-0.6", "env4", "1-1"]  # env6 and env6 scaled by 2 first
"""Arms the tests observe; the first two differ only in scale."""


def _obs(arms: list[str], n_max: int = 4, seed: int = 3):
    with MultiMorphologyVectorEnv(arms, num_envs=len(arms), n_max=n_max) as env:
        env.reset(seed=seed)
        return env.step(np.full((len(arms), n_max), 0.3, dtype=np.float32))[0]


def _tensors(obs) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return torch.as_tensor(obs.tokens), torch.as_tensor(obs.mask), torch.as_tensor(obs.globals)


def test_arm_reach_is_the_sum_of_link_lengths_and_ignores_padding() -> None:
    tokens, mask, _ = _tensors(_obs(ARMS, n_max=5))
    expected = torch.tensor([parse_spec(a).reach for a in ARMS], dtype=torch.float32)
    torch.testing.assert_close(arm_reach(tokens, mask), expected)
    garbage = torch.where(mask[..., None], tokens, torch.tensor(7.0))  # [B, N, F]
    torch.testing.assert_close(arm_reach(garbage, mask), expected)
    scaled = to_reach_units(tokens, mask)  # [B, N, F]
    torch.testing.assert_close(arm_reach(scaled, mask), torch.ones(len(ARMS)))
    assert bool((scaled[~mask] == 0).all())  # padded slots stay 0
    empty = to_reach_units(torch.zeros(1, 3, 4), torch.zeros(1, 3, dtype=torch.bool))  # no link
    assert bool((empty == 0).all())  # the reach's floor: 0, not 0 / 0


def test_reach_units_make_every_network_blind_to_scale(backbone_case) -> None:
    backbone, preset = backbone_case
    agent = SACAgent(backbone, SPEC, preset, SACConfig(token_units="reach"), seed=0)
    batch = make_batch([3, 2, 4, 1], seed=1)
    actions = batch.actions
    for scale in (0.5, 3.0):
        big = batch.tokens * scale  # [B, N, F]: every arm and goal scaled
        for mean, mean_scaled in zip(
            agent.actor(batch.tokens, batch.mask, batch.globals),
            agent.actor(big, batch.mask, batch.globals),
            strict=True,
        ):
            torch.testing.assert_close(mean_scaled, mean, rtol=1e-5, atol=1e-5)
        for critic in (*agent.critics, *agent.target_critics):
            q = critic(batch.tokens, batch.mask, batch.globals, actions)  # [B]
            q_scaled = critic(big, batch.mask, batch.globals, actions)  # [B]
            torch.testing.assert_close(q_scaled, q, rtol=1e-5, atol=1e-5)


def _pose_tokens(lengths: tuple[float, ...], angles: list[float], goal: np.ndarray) -> np.ndarray:
    points = np.reshape(link_points(lengths, angles), (-1, 2))  # [N, 2]
    return np.concatenate((points, np.asarray(goal) - points), axis=-1)  # [N, F]


def test_env6_reads_as_env6_scaled_by_two() -> None:
    agent = SACAgent("gru", SPEC, "tiny", SACConfig(token_units="reach"), seed=0)
    small, big = (parse_spec(a) for a in ARMS[:2])
    angles, goal = [0.3, -0.5, 0.9, 0.2], np.array([0.4, 0.3])
    tokens = torch.tensor(
        np.stack([_pose_tokens(m.lengths, angles, goal * m.reach) for m in (small, big)]),
        dtype=torch.float32,
    )  # [2, N, F]
    torch.testing.assert_close(tokens[1], 2 * tokens[0])  # the same pose, twice the size
    mask, globals_ = torch.ones(2, 4, dtype=torch.bool), torch.zeros(2, 1)
    mean, _ = agent.actor(tokens, mask, globals_)  # [2, N]
    torch.testing.assert_close(mean[1], mean[0], rtol=1e-5, atol=1e-6)
    metres = SACAgent("gru", SPEC, "tiny", SACConfig(), seed=0)
    assert not torch.allclose(*metres.actor(tokens, mask, globals_)[0], atol=1e-3)


def test_metres_is_the_network_as_built() -> None:
    agent = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(), seed=0)
    assert SACConfig().token_units == "metres" == TOKEN_UNITS[0]
    for module in (agent.actor, *agent.critics, *agent.target_critics):
        assert not module._forward_pre_hooks
    with pytest.raises(ValueError, match=r"token_units must be one of \('metres', 'reach'\)"):
        SACConfig(token_units="feet")
    with pytest.raises(ValueError, match="token_units must be one of"):
        apply_token_units(agent.actor, "feet")


def test_weights_of_other_units_do_not_load() -> None:
    metres = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(), seed=0)
    reach = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(token_units="reach"), seed=0)
    with pytest.raises(ValueError, match=r"in 'metres' units.*sac.token_units=metres"):
        reach.load_weights(metres.state_dict())
    reach.load_weights(
        SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(token_units="reach")).state_dict()
    )


def test_compiled_update_keeps_the_units(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    batch = make_batch([3, 2, 4, 1], seed=4)
    losses = {}
    for units, flag in (("reach", False), ("reach", True), ("metres", False)):
        config = SACConfig(token_units=units, compile=flag)
        agent = SACAgent(LinkMLPBackbone, SPEC, "tiny", config, seed=6)
        losses[units, flag] = agent.update(batch).critic_loss.item()
    assert losses["reach", True] == pytest.approx(losses["reach", False], rel=1e-5)
    assert losses["reach", False] != pytest.approx(losses["metres", False], rel=1e-3)


def test_the_hook_takes_keywords_converts_once_and_leaves_bad_input_to_the_backbone(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    agent = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(token_units="reach"), seed=0)
    batch = make_batch([3, 2, 4, 1], seed=1)
    obs = (batch.tokens, batch.mask, batch.globals)
    expected, _ = agent.actor(*obs)  # [B, N]
    by_name, _ = agent.actor(tokens=batch.tokens, mask=batch.mask, globals_=batch.globals)
    torch.testing.assert_close(by_name, expected)
    # A second division by the reach would change almost nothing (the reach is then 1), so count
    # the conversions instead of comparing outputs.
    calls = []

    def counting(tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        calls.append(tokens.shape)
        return to_reach_units(tokens, mask)

    monkeypatch.setattr(units_module, "to_reach_units", counting)
    apply_token_units(agent.actor, "reach")  # a second time: still one conversion
    torch.testing.assert_close(agent.actor(*obs)[0], expected)
    assert calls == [batch.tokens.shape]
    gru = SACAgent("gru", SPEC, "tiny", SACConfig(token_units="reach"), seed=0)
    with pytest.raises(ValueError, match="tokens"):
        gru.actor(batch.tokens[0], batch.mask, batch.globals)  # [N, F]: the backbone's error


def test_states_and_policy_files_from_before_the_field_read_as_metres() -> None:
    metres = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(), seed=0)
    old = metres.state_dict()
    del old["sac_config"]["token_units"]
    SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(), seed=1).load_weights(old)
    reach = SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(token_units="reach"), seed=1)
    with pytest.raises(ValueError, match="'metres' units"):
        reach.load_weights(old)
    gru = SACAgent("gru", SPEC, "tiny", SACConfig(), seed=0)
    payload = export.policy_payload({"agent": gru.state_dict()}, "memory")
    assert payload.pop("token_units") == "metres"
    obs = _obs(["1-1", "env4"])
    np.testing.assert_array_equal(
        export.policy_from_payload(payload)(obs), gru.act_np(obs, deterministic=True)
    )


def test_policy_files_and_fine_tunes_carry_the_units(tmp_path: Path, capsys) -> None:
    tiny = ["--preset", "tiny", "--backbone", "gru", "--eval-envs", "env4", "--eval-every", "0",
            "--final-eval-episodes", "1", "--no-progress", "--set", "sac.learning_starts=64",
            "--set", "sac.batch_size=32"]  # fmt: skip
    run = tmp_path / "run"
    args = [*tiny, "--envs", "1-1,env4", "--total-steps", "200", "--run-dir", str(run)]
    assert train.main([*args, "--set", "sac.token_units=reach"]) == 0
    out = export.export_policy(run, tmp_path / "policy.pt")
    assert torch.load(out, weights_only=True)["token_units"] == "reach"
    agent, _ = load_agent(run)
    assert agent.config.token_units == "reach"
    obs = _obs(["1-1", "env4"], n_max=3)
    np.testing.assert_array_equal(
        export.load_policy(out)(obs), agent.act_np(obs, deterministic=True)
    )
    # A fine-tune reads the units its weights were trained in, unless it sets others.
    tune = [*tiny, "--envs", "env4", "--total-steps", "100", "--init-from", str(run)]
    assert train.main([*tune, "--run-dir", str(tmp_path / "tune")]) == 0
    config = json.loads((tmp_path / "tune" / CONFIG_FILE).read_text())
    assert config["sac"]["token_units"] == config["carried"]["token_units"] == "reach"
    capsys.readouterr()
    bad = [*tune, "--run-dir", str(tmp_path / "bad"), "--set", "sac.token_units=metres"]
    assert train.main(bad) != 0
    assert "set --set sac.token_units=reach" in capsys.readouterr().err
