"""Tests of morph.envs.gym_adapters: gymnasium's checks, the autoreset semantics of
``SyncVectorEnv`` and Stable-Baselines3 SAC training through the padded wrapper."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

from morph.envs import PlanarReacherEnv
from morph.envs.gym_adapters import (
    OBS_FORMATS,
    MorphVectorEnv,
    PaddedArmEnv,
    from_vecobs,
    padded_env_fns,
    to_vecobs,
)
from morph.layout import split_flat_obs
from morph.morphology import THETA_MAX, MorphologySampler


class RecordActions(gym.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray]):
    """Keeps every action that reaches the arm (radians)."""

    def __init__(self, env: gym.Env[np.ndarray, np.ndarray]) -> None:
        super().__init__(env)
        self.actions: list[np.ndarray] = []

    def step(self, action: np.ndarray) -> Any:
        self.actions.append(np.array(action, dtype=np.float64))
        return self.env.step(action)


@pytest.mark.parametrize("obs_format", OBS_FORMATS)
def test_padded_arm_passes_gymnasium_check_env(obs_format: str) -> None:
    env = PaddedArmEnv("env4", n_max=5, obs_format=obs_format)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # the one warning is that a wrapper was checked, not a bare env
    assert [w for w in caught if "different from the unwrapped" not in str(w.message)] == []


@pytest.mark.parametrize("obs_format", OBS_FORMATS)
def test_padded_observation_is_the_arm_s_padded(obs_format: str) -> None:
    env = PaddedArmEnv("env4", n_max=5, obs_format=obs_format)  # 3 links
    arm = PlanarReacherEnv("env4")
    obs, _ = env.reset(seed=3)
    flat, _ = arm.reset(seed=3)
    for _ in range(5):
        assert env.observation_space.contains(obs)
        tokens, globals_ = split_flat_obs(flat, 3)
        padded = to_vecobs(obs)
        np.testing.assert_array_equal(padded.tokens[0, :3], tokens)
        assert not padded.tokens[0, 3:].any()
        np.testing.assert_array_equal(padded.mask[0], [True] * 3 + [False] * 2)
        np.testing.assert_array_equal(padded.globals[0], globals_)
        action = env.action_space.sample()
        obs, *_ = env.step(action)
        flat, *_ = arm.step(action[:3].astype(np.float64) * THETA_MAX)


def test_unit_actions_reach_the_arm_times_theta_max() -> None:
    recorder = RecordActions(PlanarReacherEnv("env4"))
    env = PaddedArmEnv(recorder, n_max=4)
    env.reset(seed=0)
    env.step(np.array([0.5, -1.0, 0.25, 0.9], dtype=np.float32))  # the 4th entry is a pad
    env.step(np.array([3.0, -7.0, 0.0, 0.0]))  # clipped to [-1, 1]
    np.testing.assert_allclose(recorder.actions[0], [0.5 * THETA_MAX, -THETA_MAX, 0.25 * THETA_MAX])
    np.testing.assert_allclose(recorder.actions[1], [THETA_MAX, -THETA_MAX, 0.0])
    with pytest.raises(ValueError, match=r"shape \(4,\): unit actions in \[-1, 1\]"):
        env.step(np.zeros(3))


def test_bad_arguments_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match=r"n_max must be an integer in \[3, 16\]"):
        PaddedArmEnv("env4", n_max=2)
    with pytest.raises(ValueError, match="reach must be at least"):
        PaddedArmEnv("env4", reach=0.1)
    with pytest.raises(ValueError, match="wraps a PlanarReacherEnv"):
        PaddedArmEnv(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="obs_format must be one of"):
        PaddedArmEnv("env4", obs_format="tuple")
    with pytest.raises(ValueError, match="not a sampler"):
        padded_env_fns("random:n=2-3")
    with pytest.raises(ValueError, match="at least one arm"):
        padded_env_fns([])


@pytest.mark.parametrize("obs_format", OBS_FORMATS)
def test_vector_adapter_matches_sync_vector_env_same_step(obs_format: str) -> None:
    """Observations, rewards, terminations, truncations and the final observations and infos of
    auto-reset episodes equal those of gymnasium's SyncVectorEnv in SAME_STEP mode over padded
    single arms with the same episode seeds."""
    arms, horizon, seeds = ["1-1", "env4", "1-1-1-1+U+F"], 7, [11, 12, 13]
    ours = MorphVectorEnv(arms, horizon=horizon, obs_format=obs_format)
    ref = SyncVectorEnv(
        padded_env_fns(arms, obs_format=obs_format, horizon=horizon),
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    try:
        assert isinstance(ours, VectorEnv) and ours.num_envs == 3
        assert ours.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        assert ours.single_observation_space == ref.single_observation_space
        assert ours.observation_space == ref.observation_space
        assert ours.single_action_space == ref.single_action_space
        assert ours.action_space == ref.action_space
        obs, info = ours.reset(seed=seeds)
        ref_obs, ref_info = ref.reset(seed=seeds)
        _assert_obs_equal(obs, ref_obs)
        _assert_info_equal(info, ref_info)
        rng = np.random.default_rng(0)
        ended = 0
        for _ in range(2 * horizon + 3):
            actions = rng.uniform(-1.2, 1.2, size=(3, 4)).astype(np.float32)
            obs, reward, term, trunc, info = ours.step(actions)
            ref_obs, ref_reward, ref_term, ref_trunc, ref_info = ref.step(actions)
            assert ours.observation_space.contains(obs)
            _assert_obs_equal(obs, ref_obs)
            np.testing.assert_allclose(reward, ref_reward, rtol=1e-6)
            np.testing.assert_array_equal(term, ref_term)
            np.testing.assert_array_equal(trunc, ref_trunc)
            _assert_info_equal(info, ref_info)
            assert ("final_obs" in info) == ("final_obs" in ref_info)
            if "final_obs" in info:
                ended += 1
                np.testing.assert_array_equal(info["_final_obs"], ref_info["_final_obs"])
                for k in np.flatnonzero(info["_final_obs"]):
                    _assert_obs_equal(info["final_obs"][k], ref_info["final_obs"][k])
                _assert_info_equal(info["final_info"], ref_info["final_info"])
                assert info["final_info"]["episode_length"][info["_final_obs"]].tolist() == [
                    horizon
                ] * int(info["_final_obs"].sum())
        assert ended == 2  # two rounds of truncations, at steps 7 and 14
    finally:
        ours.close()
        ref.close()
    assert ours.morph_env.closed


def _assert_obs_equal(a: Any, b: Any) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-6, atol=1e-7)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)


def _assert_info_equal(ours: dict[str, Any], ref: dict[str, Any]) -> None:
    """The single arm's info keys that the vector env reports equal, masks included."""
    for key in ("distance", "hold", "is_success"):
        np.testing.assert_array_equal(ours[f"_{key}"], ref[f"_{key}"])
        np.testing.assert_allclose(ours[key], ref[key], rtol=1e-6)


def test_vector_adapter_with_a_sampler_and_bad_input() -> None:
    env = MorphVectorEnv(MorphologySampler(n_links=(2, 4)), num_envs=3, seed=1, horizon=5)
    try:
        obs, _ = env.reset()
        assert obs.shape == (3, 5 * 4 + 1)
        for _ in range(12):  # arms re-drawn at every auto-reset stay inside the space
            obs, *_ = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
        with pytest.raises(ValueError, match=r"shape \(3, 4\): unit actions"):
            env.step(np.zeros((3, 3)))
        with pytest.raises(ValueError, match="takes no options"):
            env.reset(options={"reset_mask": np.ones(3, bool)})
    finally:
        env.close()


def test_to_vecobs_inverts_from_vecobs() -> None:
    env = MorphVectorEnv(["1-1", "env4"], seed=0)
    try:
        inner = env.morph_env.reset(seed=4)
    finally:
        env.close()
    for obs_format in OBS_FORMATS:
        back = to_vecobs(from_vecobs(inner, obs_format))
        for got, expected in zip(back, inner, strict=True):
            np.testing.assert_array_equal(got, expected)
    with pytest.raises(ValueError, match="'box' observation must have shape"):
        to_vecobs(np.zeros(7), n_max=3)


@pytest.mark.parametrize(
    ("obs_format", "policy"), [("box", "MlpPolicy"), ("dict", "MultiInputPolicy")]
)
@pytest.mark.filterwarnings("ignore:Your observation tokens has an unconventional shape")
def test_stable_baselines3_sac_trains_through_the_wrapper(obs_format: str, policy: str) -> None:
    """SB3 SAC trains a few hundred steps on two arms padded alike, and the actions that reach
    the arms are its unit actions times THETA_MAX: within the joint limits, and spanning them
    (SB3's random warm-up samples the whole unit box)."""
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    recorders: list[RecordActions] = []

    def make(spec: str) -> PaddedArmEnv:
        recorder = RecordActions(PlanarReacherEnv(spec, horizon=50))
        recorders.append(recorder)
        return PaddedArmEnv(recorder, n_max=4, obs_format=obs_format, reach=1.0)

    sb3_check_env(PaddedArmEnv("env4", n_max=4, obs_format=obs_format))
    venv = DummyVecEnv([lambda: make("1-1"), lambda: make("env1")])
    model = sb3.SAC(
        policy,
        venv,
        learning_starts=100,
        batch_size=32,
        buffer_size=1_000,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300 and model.replay_buffer.size() == 150
    for recorder, n_links in zip(recorders, (2, 4), strict=True):
        actions = np.stack(recorder.actions)  # [T, N] radians
        assert actions.shape == (150, n_links)
        assert np.abs(actions).max() <= THETA_MAX + 1e-6
        assert np.abs(actions).max() > 0.9 * THETA_MAX
    venv.close()
