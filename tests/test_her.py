"""Hindsight relabelling: every relabelled transition is one the env produces with that goal."""

from __future__ import annotations

import numpy as np
import pytest

from morph.envs import PlanarReacherEnv
from morph.envs.task import goal_side
from morph.her import EpisodeRecord, hold_counts, relabel_episode, window_centres
from morph.layout import HOLD_STEPS, SUCCESS_BONUS, split_flat_obs
from morph.morphology import THETA_MAX, parse_spec

N_MAX = 5


def _pad(tokens: np.ndarray) -> np.ndarray:
    out = np.zeros((N_MAX, tokens.shape[1]), dtype=np.float32)
    out[: tokens.shape[0]] = tokens
    return out


def _actions(t: int, n: int, stop_at: int) -> np.ndarray:
    """Random unit actions, then (from ``stop_at``) none: the arm comes to rest, so some
    relabelled goals are held for 50 steps and pay the bonus."""
    if t >= stop_at:
        return np.zeros(n, dtype=np.float32)
    return np.random.default_rng(t).uniform(-1.0, 1.0, n).astype(np.float32)


def _record(spec: str, seed: int, steps: int, stop_at: int) -> EpisodeRecord:
    """Play an episode and return its record."""
    env = PlanarReacherEnv(spec, horizon=steps)
    n = env.n_links
    obs, _ = env.reset(seed=seed)
    record = EpisodeRecord(parse_spec(spec), group=1)
    record.tokens.append(_pad(split_flat_obs(obs, n)[0]))
    for t in range(steps):
        a = _actions(t, n, stop_at)
        obs, _, term, trunc, _ = env.step(a * THETA_MAX)
        record.actions.append(np.concatenate([a, np.zeros(N_MAX - n, np.float32)]))
        record.tokens.append(_pad(split_flat_obs(obs, n)[0]))
        if term or trunc:
            break
    env.close()
    return record


def _replay(spec: str, seed: int, steps: int, stop_at: int, goal: np.ndarray) -> list:
    """The same episode (same seed, same actions) with the goal set to ``goal``."""
    env = PlanarReacherEnv(spec, horizon=steps)
    n = env.n_links
    env.reset(seed=seed)
    env._task.goal = (float(goal[0]), float(goal[1]))
    obs, _ = env._task.observation()
    out = [obs]
    for t in range(steps):
        obs, reward, term, trunc, _ = env.step(_actions(t, n, stop_at) * THETA_MAX)
        out.append((obs, reward, term, trunc))
        if term or trunc:
            break
    env.close()
    return out


@pytest.mark.parametrize("strategy", ["future", "window"])
@pytest.mark.parametrize("spec", ["env4", "env3", "0.5-1.5"])
def test_relabelled_transitions_are_what_the_env_gives_for_that_goal(
    spec: str, strategy: str
) -> None:
    steps, stop_at, seed = 150, 40, 3
    record = _record(spec, seed, steps, stop_at)
    n = parse_spec(spec).n_links
    out = relabel_episode(record, 4, np.random.default_rng(0), horizon=steps, strategy=strategy)
    assert out is not None and len(out) > 0
    if not parse_spec(spec).noisy:  # (a noisy arm drifts even at rest)
        assert out.terminated.any(), "a resting arm holds some relabelled goal for 50 steps"
    assert (out.reward[out.terminated] > SUCCESS_BONUS - 2).all()
    # group the relabelled transitions by goal and check each against a replay with that goal
    goals = out.obs.tokens[:, n - 1, 0:2] + out.obs.tokens[:, n - 1, 2:4]  # [M, 2]
    checked = 0
    for goal in np.unique(np.round(goals, 5), axis=0)[::7]:
        rows = np.flatnonzero((np.abs(goals - goal) < 1e-5).all(axis=1))
        exact = goals[rows[0]].astype(np.float64)
        replay = _replay(spec, seed, steps, stop_at, exact)
        for r in rows:
            t = int(out.step[r])
            np.testing.assert_array_equal(out.actions[r], record.actions[t])
            s = replay[0] if t == 0 else replay[t][0]
            tok, glob = split_flat_obs(s, n)
            np.testing.assert_allclose(out.obs.tokens[r, :n], tok, atol=2e-6)
            np.testing.assert_allclose(out.obs.globals[r], glob, atol=1e-7)
            nxt, reward, term, trunc = replay[t + 1]
            tok, glob = split_flat_obs(nxt, n)
            np.testing.assert_allclose(out.next_obs.tokens[r, :n], tok, atol=2e-6)
            np.testing.assert_allclose(out.next_obs.globals[r], glob, atol=1e-7)
            assert out.reward[r] == pytest.approx(reward, abs=1e-5)
            assert (bool(out.terminated[r]), bool(out.truncated[r])) == (term, trunc)
            assert not out.obs.tokens[r, n:].any() and out.obs.mask[r].sum() == n
            checked += 1
    assert checked > 20


def test_transitions_after_a_relabelled_success_are_dropped() -> None:
    record = _record("env4", 3, 150, 40)
    out = relabel_episode(record, 8, np.random.default_rng(1), horizon=150)
    assert out is not None
    # a resting arm holds every late goal from step ~41 on: none of those goals may appear in a
    # transition whose state already holds it for HOLD_STEPS steps
    assert (out.obs.globals[:, 0] < 1.0).all()
    assert (out.next_obs.globals[out.terminated, 0] == 1.0).all()
    assert out.next_obs.globals[:, 0].max() <= HOLD_STEPS / HOLD_STEPS


def test_hold_counts_match_a_direct_loop() -> None:
    rng = np.random.default_rng(5)
    tips = rng.uniform(-1, 1, size=(30, 2)) * 0.2
    goals = rng.uniform(-1, 1, size=(6, 2)) * 0.2
    got = hold_counts(tips, goals, 0.1)
    for g, goal in enumerate(goals):
        hold = 0
        for step, tip in enumerate(tips):
            inside = step > 0 and bool((np.abs(tip - goal) <= 0.1).all())
            hold = hold + 1 if inside else 0
            assert got[g, step] == hold


def test_record_round_trips_through_its_state() -> None:
    record = _record("env3", 0, 10, 5)
    back = EpisodeRecord.from_state(record.state())
    assert back.morphology == record.morphology and back.group == record.group
    for a, b in zip(back.tokens, record.tokens, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(back.actions, record.actions, strict=True):
        np.testing.assert_array_equal(a, b)


def test_nothing_to_relabel() -> None:
    record = EpisodeRecord(parse_spec("env4"), 0)
    assert relabel_episode(record, 4, np.random.default_rng(0)) is None


def test_window_centres_match_a_direct_loop() -> None:
    tips = np.random.default_rng(2).uniform(-1, 1, size=(80, 2))
    got = window_centres(tips, span=7)
    np.testing.assert_array_equal(got[0], tips[0])
    for e in range(1, 80):
        window = tips[max(1, e - 6) : e + 1]
        np.testing.assert_allclose(got[e], 0.5 * (window.min(0) + window.max(0)))


def _oscillating(spec: str, amplitude: float, steps: int = 120) -> EpisodeRecord:
    """An episode whose first two joints swing one way and back, every other step, by
    ``amplitude`` of the action range (the others at rest): the fingertip jumps between two
    points and never stops in between."""
    env = PlanarReacherEnv(spec, horizon=steps)
    n = env.n_links
    obs, _ = env.reset(seed=0)
    record = EpisodeRecord(parse_spec(spec), group=0)
    record.tokens.append(_pad(split_flat_obs(obs, n)[0]))
    for t in range(steps):
        a = np.zeros(n, dtype=np.float32)
        a[:2] = amplitude if t % 2 == 0 else -amplitude
        obs, *_ = env.step(a * THETA_MAX)
        record.actions.append(np.concatenate([a, np.zeros(N_MAX - n, np.float32)]))
        record.tokens.append(_pad(split_flat_obs(obs, n)[0]))
    env.close()
    return record


def test_window_goals_turn_a_jitter_into_successes_that_future_goals_miss() -> None:
    spec = "env4"
    record = _oscillating(spec, amplitude=0.6)
    n = parse_spec(spec).n_links
    tips = np.stack(record.tokens)[1:, n - 1, 0:2].astype(np.float64)  # [T, 2] after the reset
    jitter = (tips.max(axis=0) - tips.min(axis=0)).max()  # the widest swing along either axis
    half = 0.5 * goal_side(parse_spec(spec))
    assert half < jitter < 2 * half, "the swing must fit the square, but not half of it"
    rng = np.random.default_rng(0)
    future = relabel_episode(record, 4, rng, horizon=120, strategy="future")
    window = relabel_episode(record, 4, rng, horizon=120, strategy="window")
    assert future is not None and window is not None
    assert not future.terminated.any()
    assert window.terminated.any()
    assert (window.reward[window.terminated] > SUCCESS_BONUS - 2).all()


def test_an_unknown_strategy_names_the_accepted_ones() -> None:
    record = _record("env4", 0, 10, 5)
    with pytest.raises(ValueError, match=r"strategy must be one of \('future', 'window'\)"):
        relabel_episode(record, 4, np.random.default_rng(0), strategy="final")
