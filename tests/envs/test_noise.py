"""The joint-noise model as realised by the simulated servos: measured joint increments.

The servos use PyBullet's exact constraint solver and deadbeat gains (``morph.envs.physics``), so a
commanded increment is realised to float precision; ``python -m morph.bench env`` measures the
largest tracking error over random steps at below 1e-13 rad for 2 ... 16 links. ``SERVO_TOL``
leaves several orders of magnitude of room above that and is still far below every noise effect
tested here (the smallest, ``beta * theta**2`` at ``theta = 0.01``, is 1e-4 rad).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from morph.envs import PlanarReacherEnv
from morph.morphology import DEFAULT_BETA, DEFAULT_NOISE_U, PAPER_ENVS, THETA_MAX, L, Morphology

SERVO_TOL = 1e-9
"""Largest accepted |realised - commanded| joint increment, in radians (see the docstring)."""


def _realised(env: PlanarReacherEnv, actions: np.ndarray) -> np.ndarray:
    """Joint increments ``[T, N]`` realised by stepping ``actions [T, N]``."""
    out = []
    for action in actions:
        before = np.array(env.joint_angles)
        env.step(action)
        out.append(np.array(env.joint_angles) - before)
    return np.array(out)


def _actions(n: int, steps: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-THETA_MAX, THETA_MAX, size=(steps, n))


@pytest.mark.parametrize("arm", [PAPER_ENVS["env1"], Morphology((L,) * 16)])
def test_without_noise_the_joints_move_as_asked(arm: Morphology) -> None:
    env = PlanarReacherEnv(arm)
    try:
        env.reset(seed=0)
        theta = _actions(arm.n_links, 60, seed=1)
        np.testing.assert_allclose(_realised(env, theta), theta, rtol=0, atol=SERVO_TOL)
        # Out-of-range requests are clipped to the action box.
        big = np.full((3, arm.n_links), 5.0 * THETA_MAX)
        big[1] *= -1
        np.testing.assert_allclose(
            _realised(env, big), np.clip(big, -THETA_MAX, THETA_MAX), atol=SERVO_TOL
        )
    finally:
        env.close()


def test_quadratic_term_alone() -> None:
    env = PlanarReacherEnv(Morphology(PAPER_ENVS["env4"].lengths, beta=DEFAULT_BETA))
    try:
        env.reset(seed=0)
        theta = _actions(3, 60, seed=2)
        theta[0] = [THETA_MAX, -THETA_MAX, 0.01]
        delta = _realised(env, theta)
        np.testing.assert_allclose(delta, theta - DEFAULT_BETA * theta**2, rtol=0, atol=SERVO_TOL)
        # The documented asymmetry: 20 % less at +THETA_MAX, 20 % more at -THETA_MAX.
        assert delta[0, 0] == pytest.approx(0.8 * THETA_MAX, abs=SERVO_TOL)
        assert delta[0, 1] == pytest.approx(-1.2 * THETA_MAX, abs=SERVO_TOL)
    finally:
        env.close()


@pytest.mark.parametrize("name", ["env8", "env3", "env9"])
def test_additive_term_is_uniform_on_its_interval(name: str) -> None:
    arm = PAPER_ENVS[name]
    assert arm.noise_u == DEFAULT_NOISE_U
    lo, hi = DEFAULT_NOISE_U
    env = PlanarReacherEnv(arm, horizon=1_000)  # 400 steps in one episode (step raises past it)
    try:
        env.reset(seed=3)
        theta = _actions(arm.n_links, 400, seed=4)
        u = (_realised(env, theta) - arm.realised_delta(theta)).ravel()  # realised minus F
    finally:
        env.close()
    assert u.min() >= lo - SERVO_TOL and u.max() <= hi + SERVO_TOL
    # Mean and spread of Uniform[lo, hi], within 5 standard errors / 10 %.
    std = (hi - lo) / math.sqrt(12)
    assert abs(u.mean() - 0.5 * (lo + hi)) < 5 * std / math.sqrt(len(u))
    assert u.std() == pytest.approx(std, rel=0.1)
    assert u.min() < lo + 0.05 * (hi - lo) and u.max() > hi - 0.05 * (hi - lo)  # fills it


def test_noise_sequence_follows_the_seed() -> None:
    env = PlanarReacherEnv("env8")
    try:
        theta = _actions(4, 20, seed=5)
        env.reset(seed=9)
        a = _realised(env, theta)
        env.reset(seed=9)
        b = _realised(env, theta)
        env.reset(seed=10)
        c = _realised(env, theta)
    finally:
        env.close()
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
