"""Tests of morph.envs.PlanarReacherEnv: gymnasium API, layout, kinematics, task, rendering."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

import morph.envs
from morph.envs import ENV_ID, HORIZON, PlanarReacherEnv, ScriptedReacher
from morph.envs.kinematics import link_points
from morph.envs.task import goal_side
from morph.layout import HOLD_STEPS, SUCCESS_BONUS
from morph.morphology import PAPER_ENVS, THETA_MAX, Morphology


@pytest.fixture
def env3() -> PlanarReacherEnv:
    env = PlanarReacherEnv("env3")
    yield env
    env.close()


def _tokens(obs: np.ndarray, n: int) -> np.ndarray:
    return obs[: 4 * n].reshape(n, 4).astype(np.float64)  # [N, 4]


def test_gymnasium_make_and_check_env() -> None:
    env = gymnasium.make(ENV_ID, morphology="env3", render_mode="rgb_array")
    try:
        assert env.unwrapped.morphology == PAPER_ENVS["env3"]
        assert env.unwrapped.horizon == HORIZON
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # check_env warnings count as failures
            check_env(env.unwrapped)
    finally:
        env.close()


def test_make_accepts_a_morphology_instance_and_registration_is_idempotent() -> None:
    morph.envs.register()
    morph.envs.register()
    arm = Morphology((0.2, 0.3, 0.1, 0.4, 0.25), beta=1.0)
    env = gymnasium.make(ENV_ID, morphology=arm)
    try:
        assert env.unwrapped.morphology is arm
        assert env.observation_space.shape == (4 * 5 + 1,)
        assert env.action_space.shape == (5,)
        assert env.action_space.low.min() == pytest.approx(-THETA_MAX)
        assert env.action_space.high.max() == pytest.approx(THETA_MAX)
        assert env.action_space.dtype == np.float32
    finally:
        env.close()


@pytest.mark.parametrize("name", ["env1", "env7", "1-2-0.3-0.8-1.1-0.6-0.9"])
def test_observation_layout_and_geometry(name: str) -> None:
    env = PlanarReacherEnv(name)
    try:
        obs, info = env.reset(seed=4)
        n = env.n_links
        rng = np.random.default_rng(0)
        for _ in range(6):
            assert obs.dtype == np.float32 and obs.shape == (4 * n + 1,)
            tokens = _tokens(obs, n)
            joints = np.vstack((np.zeros((1, 2)), tokens[:, :2]))
            np.testing.assert_allclose(
                np.linalg.norm(np.diff(joints, axis=0), axis=1), env.morphology.lengths, atol=1e-6
            )
            goal_seen = tokens[:, :2] + tokens[:, 2:]  # p_i + (g - p_i) is g for every link
            np.testing.assert_allclose(goal_seen, np.tile(env.goal, (n, 1)), atol=1e-6)
            assert info["distance"] == pytest.approx(np.hypot(*tokens[-1, 2:]), abs=1e-6)
            assert obs[-1] == info["hold"] / HOLD_STEPS
            obs, reward, _, _, info = env.step(rng.uniform(-THETA_MAX, THETA_MAX, n))
            assert reward == pytest.approx(-info["distance"] / env.morphology.reach)
    finally:
        env.close()


def test_analytic_kinematics_match_pybullet(env3: PlanarReacherEnv) -> None:
    obs, _ = env3.reset(seed=11)
    rng = np.random.default_rng(2)
    n = env3.n_links
    client, body = env3.client_id, env3.body_id
    for _ in range(5):
        obs, *_ = env3.step(rng.uniform(-THETA_MAX, THETA_MAX, n))
        q = [s[0] for s in p.getJointStates(body, range(n), physicsClientId=client)]
        assert q == env3.joint_angles
        analytic = np.array(link_points(env3.morphology.lengths, q)).reshape(n, 2)
        # The end of link i is the frame of link i + 1 (the fingertip frame for the last).
        states = p.getLinkStates(
            body, list(range(1, n + 1)), computeForwardKinematics=True, physicsClientId=client
        )
        world = np.array([s[4] for s in states])  # [N, 3] link frame positions
        np.testing.assert_allclose(world[:, :2], analytic, atol=1e-6)
        np.testing.assert_allclose(world[:, 2], 0.0, atol=1e-9)  # planar
        np.testing.assert_allclose(_tokens(obs, n)[:, :2], analytic, atol=1e-6)


@pytest.mark.parametrize("name", sorted(PAPER_ENVS))
def test_scripted_controller_succeeds_on_every_preset(name: str) -> None:
    env = PlanarReacherEnv(name)
    controller = ScriptedReacher(env.n_links)
    try:
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            for _ in range(HORIZON):
                obs, reward, terminated, truncated, info = env.step(controller(obs))
                if terminated or truncated:
                    break
            assert terminated and not truncated, (name, seed)
            assert info["is_success"] and info["hold"] == HOLD_STEPS
            assert obs[-1] == 1.0
            assert reward == pytest.approx(SUCCESS_BONUS - info["distance"] / env.morphology.reach)
            assert info["distance"] <= math.sqrt(2) * 0.5 * goal_side(env.morphology)
    finally:
        env.close()


def test_truncates_at_the_horizon_without_success() -> None:
    env = PlanarReacherEnv("env4", horizon=25)
    try:
        obs, info = env.reset(seed=0)
        assert info["distance"] > goal_side(env.morphology)  # still arm, far goal: no success
        zero = np.zeros(3, dtype=np.float32)
        for t in range(1, 26):
            obs, _, terminated, truncated, info = env.step(zero)
            assert not terminated and not info["is_success"]
            assert truncated == (t == 25)
    finally:
        env.close()


def test_reset_is_reproducible(env3: PlanarReacherEnv) -> None:
    def rollout(seed: int) -> list[np.ndarray]:
        obs, _ = env3.reset(seed=seed)
        out = [obs]
        actions = np.random.default_rng(7).uniform(-THETA_MAX, THETA_MAX, size=(30, 4))
        for a in actions:
            obs, reward, *_ = env3.step(a)
            out.append(np.append(obs, reward))
        return out

    a, b, c = rollout(5), rollout(5), rollout(6)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)  # same seed: same angles, goal and noise
    assert not np.array_equal(a[0], c[0])


def test_rgb_array_rendering() -> None:
    env = PlanarReacherEnv("env8", render_mode="rgb_array", render_size=64)
    try:
        env.reset(seed=1)
        frame = env.render()
        assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
        green = (frame[..., 1] > 150) & (frame[..., 0] < 100) & (frame[..., 2] < 100)
        assert green.any()  # the goal square
        assert (frame.sum(axis=-1) < 400).any()  # the (dark-coloured) arm on a light background
        first = frame.copy()
        env.reset(seed=2)
        assert not np.array_equal(env.render(), first)  # the goal marker moved with the goal
    finally:
        env.close()


def test_render_without_mode_returns_none() -> None:
    env = PlanarReacherEnv("env4")
    try:
        env.reset(seed=0)
        with pytest.warns(UserWarning, match="render_mode"):
            assert env.render() is None
    finally:
        env.close()


@pytest.mark.parametrize(
    "action",
    [np.zeros(3), np.zeros((1, 4)), [0.1, 0.1, 0.1, 0.1, 0.1], [0.0, math.nan, 0.0, 0.0]],
)
def test_bad_actions_raise_value_error_naming_the_shape(env3: PlanarReacherEnv, action) -> None:
    env3.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(4,\)"):
        env3.step(action)


def test_inf_and_non_numeric_actions(env3: PlanarReacherEnv) -> None:
    env3.reset(seed=0)
    with pytest.raises(ValueError, match=r"\(4,\)"):
        env3.step(np.array([0.0, np.inf, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"\(4,\)"):
        env3.step("left")  # type: ignore[arg-type]
    env3.step(np.full(4, 10.0))  # out of range: clipped, not an error


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"morphology": "env10"}, "unknown preset 'env10'.*env1, env2"),
        ({"morphology": "1-x-1"}, "invalid morphology spec"),
        ({"morphology": "1-1+Q"}, "flags are U and F"),
        ({"morphology": "env1", "render_mode": "ansi"}, "render_mode"),
        ({"morphology": "env1", "horizon": 0}, "horizon"),
        ({"morphology": "env1", "render_size": 4}, "render_size"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*not in the possible render_modes:UserWarning")
def test_bad_constructor_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gymnasium.make(ENV_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        PlanarReacherEnv(**kwargs)


def test_close_disconnects_and_is_idempotent() -> None:
    env = PlanarReacherEnv("env1")
    client = env.client_id
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    assert p.isConnected(physicsClientId=client)
    env.close()
    assert not p.isConnected(physicsClientId=client)
    assert env.client_id == -1
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(4))


def test_envs_have_independent_clients() -> None:
    def trajectory(env: PlanarReacherEnv, steps: int) -> list[np.ndarray]:
        env.reset(seed=0)
        return [env.step(np.full(4, -0.1))[0] for _ in range(steps)]

    reference = PlanarReacherEnv("env1")
    try:
        expected = trajectory(reference, 3)
    finally:
        reference.close()
    a, b = PlanarReacherEnv("env1"), PlanarReacherEnv("env1")
    try:
        assert a.client_id != b.client_id
        b.reset(seed=0)
        a.reset(seed=7)
        # Interleave: a steps its own arm between b's steps; b must follow the untouched
        # reference exactly, so a's simulation never reaches b's.
        got = [b.step(np.full(4, -0.1))[0]]
        for _ in range(2):
            for _ in range(5):
                a.step(np.full(4, 0.1))
            got.append(b.step(np.full(4, -0.1))[0])
        for want, have in zip(expected, got, strict=True):
            np.testing.assert_array_equal(have, want)
    finally:
        a.close()
        b.close()
