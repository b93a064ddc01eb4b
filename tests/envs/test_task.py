"""Tests of morph.envs.task: goal placement, initial states, action checks (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from morph.envs.task import (
    FIRST_JOINT_RANGE,
    GOAL_SIZE,
    JOINT_RANGE,
    ReachEpisode,
    check_action,
    goal_radius_range,
    goal_side,
)
from morph.morphology import PAPER_ENVS, THETA_MAX, L, Morphology


@pytest.mark.parametrize("name", ["env1", "env7", "env9"])
def test_goals_fill_the_reachable_annulus_uniformly_by_area(name: str) -> None:
    m = PAPER_ENVS[name]
    episode = ReachEpisode(m)
    rng = np.random.default_rng(0)
    goals = []
    for _ in range(4000):
        episode.reset(rng)
        goals.append(episode.goal)
    g = np.array(goals)
    r = np.hypot(g[:, 0], g[:, 1])
    lo, hi = goal_radius_range(m)
    half_diagonal = goal_side(m) / math.sqrt(2)
    assert lo == pytest.approx(m.inner_reach + half_diagonal)
    assert hi == pytest.approx(m.reach - half_diagonal)
    # Every corner of every square is reachable.
    assert r.min() >= lo - 1e-12 and r.max() <= hi + 1e-12
    # Uniform by area: r^2 is uniform on [lo^2, hi^2] (mean and spread within 5 standard errors).
    u = (r**2 - lo**2) / (hi**2 - lo**2)
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / len(u))
    assert abs(u.std() - math.sqrt(1 / 12)) < 0.02
    bearing = np.arctan2(g[:, 1], g[:, 0])
    assert abs(bearing.mean()) < 5 * math.pi / math.sqrt(3 * len(u))


def test_degenerate_annulus_puts_the_goal_on_the_middle_radius() -> None:
    one_link = Morphology((L,))
    assert goal_radius_range(one_link) == (L, L)
    episode = ReachEpisode(one_link)
    episode.reset(np.random.default_rng(3))
    assert math.hypot(*episode.goal) == pytest.approx(L)
    assert goal_side(one_link) == pytest.approx(GOAL_SIZE * L)


def test_initial_angles_follow_the_documented_ranges() -> None:
    episode = ReachEpisode(PAPER_ENVS["env1"])
    rng = np.random.default_rng(0)
    q = np.array([episode.reset(rng) for _ in range(2000)])  # [E, N]
    assert np.abs(q[:, 0]).max() <= FIRST_JOINT_RANGE
    assert np.abs(q[:, 0]).max() > 0.95 * FIRST_JOINT_RANGE
    assert np.abs(q[:, 1:]).max() <= JOINT_RANGE
    assert np.abs(q[:, 1:]).max() > 0.95 * JOINT_RANGE


def test_check_action_clips_and_rejects() -> None:
    np.testing.assert_allclose(check_action([0.5, -0.5, 0.1], 3), [THETA_MAX, -THETA_MAX, 0.1])
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        check_action([0.1, 0.1], 3)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        check_action(np.zeros((1, 3)), 3)
    with pytest.raises(ValueError, match=r"shape \(3,\).*finite"):
        check_action([0.1, math.nan, 0.0], 3)
    with pytest.raises(ValueError, match=r"shape \(3,\).*finite"):
        check_action([0.1, math.inf, 0.0], 3)
    with pytest.raises(ValueError, match=r"shape \(3,\).*non-numeric"):
        check_action(["a", "b", "c"], 3)


def test_horizon_must_be_positive() -> None:
    with pytest.raises(ValueError, match="horizon"):
        ReachEpisode(PAPER_ENVS["env1"], horizon=0)
    with pytest.raises(ValueError, match="horizon"):
        ReachEpisode(PAPER_ENVS["env1"], horizon=2.5)  # type: ignore[arg-type]
