"""Item 6 of issue 13: once an episode has ended, ``step`` raises until ``reset`` (stepping on
used to pay the success bonus again with ``terminated=True``)."""

from __future__ import annotations

import numpy as np
import pytest

from morph.envs import HORIZON, PlanarReacherEnv, ScriptedReacher


def test_step_after_success_raises_until_reset() -> None:
    env = PlanarReacherEnv("env4")
    controller = ScriptedReacher(env.n_links)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(HORIZON):
            obs, _, terminated, truncated, _ = env.step(controller(obs))
            if terminated or truncated:
                break
        assert terminated
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(controller(obs))
        with pytest.raises(RuntimeError, match="call reset"):  # still, not a one-off
            env.step(controller(obs))
        obs, _ = env.reset(seed=1)
        _, _, terminated, truncated, _ = env.step(controller(obs))
        assert not terminated and not truncated
    finally:
        env.close()


def test_step_after_truncation_raises_until_reset() -> None:
    env = PlanarReacherEnv("env4", horizon=3)
    zero = np.zeros(env.n_links, dtype=np.float32)
    try:
        env.reset(seed=0)
        for _ in range(3):
            _, _, _, truncated, _ = env.step(zero)
        assert truncated
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(zero)
        env.reset()
        env.step(zero)
    finally:
        env.close()
