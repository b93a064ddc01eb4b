"""morph.evaluation: the paper's seeding, batching that changes nothing, and the summary rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from morph.envs import PlanarReacherEnv
from morph.envs.scripted import ScriptedReacher
from morph.evaluation import EvalResult, evaluate_policy, format_table
from morph.layout import VecObs
from morph.morphology import THETA_MAX, parse_spec

ARM = parse_spec("env4")  # 3 links of L, no noise
N_MAX = 4


def scripted_policy(obs: VecObs) -> np.ndarray:
    """The damped-least-squares reacher on every arm, as unit actions ``[K, N_max]`` (the evaluator
    scales them back by THETA_MAX: float32 rounding, hence the 1e-6 tolerances below)."""
    out = np.zeros(obs.mask.shape, dtype=np.float32)
    for k in range(obs.mask.shape[0]):
        n = int(obs.mask[k].sum())
        flat = np.concatenate((obs.tokens[k, :n].ravel(), obs.globals[k]))
        out[k, :n] = ScriptedReacher(n)(flat) / THETA_MAX
    return out


def single_env_episode(seed: int) -> tuple[float, bool, int]:
    """Episode ``seed`` of the scripted policy in the single (gymnasium) env."""
    env = PlanarReacherEnv(ARM)
    try:
        obs, _ = env.reset(seed=seed)
        controller = ScriptedReacher(ARM.n_links)
        total, steps = 0.0, 0
        while True:
            obs, reward, terminated, truncated, info = env.step(controller(obs))
            total += float(reward)
            steps += 1
            if terminated or truncated:
                return total, bool(info["is_success"]), steps
    finally:
        env.close()


def test_episode_e_is_the_env_reset_with_seed_e_whatever_the_batching():
    episodes = 5
    expected = [single_env_episode(seed) for seed in range(episodes)]
    for num_envs in (1, 2, 5):
        (result,) = evaluate_policy(scripted_policy, [ARM], episodes, N_MAX, num_envs=num_envs)
        assert result.episodes == episodes
        assert result.success_rate == sum(s for _, s, _ in expected) / episodes
        assert result.mean_return == pytest.approx(np.mean([r for r, _, _ in expected]), rel=1e-6)
        wins = [n for _, s, n in expected if s]
        assert result.mean_steps_to_success == pytest.approx(np.mean(wins))
    assert any(s for _, s, _ in expected), "the scripted reacher should succeed on some seeds"


def test_seed0_shifts_the_episodes():
    (a,) = evaluate_policy(scripted_policy, [ARM], 2, N_MAX, seed0=3)
    b = [single_env_episode(seed) for seed in (3, 4)]
    assert a.mean_return == pytest.approx(np.mean([r for r, _, _ in b]), rel=1e-6)


def test_summary_has_the_wilson_interval_and_nan_steps_without_success():
    def still(obs: VecObs) -> np.ndarray:
        return np.zeros(obs.mask.shape, dtype=np.float32)

    (result,) = evaluate_policy(still, [ARM], 3, N_MAX)
    assert result.success_rate == 0.0 and math.isnan(result.mean_steps_to_success)
    # Wilson interval for 0 of 3 by hand: [0, z^2 / (n + z^2)].
    z2 = 1.959963984540054**2
    assert result.success_ci_low == pytest.approx(0.0, abs=1e-12)
    assert result.success_ci_high == pytest.approx(z2 / (3 + z2), rel=1e-9)
    last = format_table([result]).splitlines()[-1].split()
    assert last[0] == "env4" and last[-1] == "-"  # no success: no steps to success


def test_wilson_interval_matches_the_formula():
    from morph.evaluation import _summarise

    n, wins, z = 20, 7, 1.959963984540054
    p = wins / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    row = _summarise("x", [0.0] * n, [True] * wins + [False] * (n - wins), [10] * n)
    assert isinstance(row, EvalResult)
    assert (row.success_ci_low, row.success_ci_high) == pytest.approx(
        (centre - half, centre + half)
    )


def test_bad_episode_count_is_a_clear_error():
    with pytest.raises(ValueError, match="episodes must be positive"):
        evaluate_policy(scripted_policy, [ARM], 0, N_MAX)
