"""Tests of morph.envs.MultiMorphologyVectorEnv: equivalence with single envs, padding, resets."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from morph.envs import MultiMorphologyVectorEnv, PlanarReacherEnv, ScriptedReacher
from morph.envs.vector import LAYOUTS
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs
from morph.morphology import (
    PAPER_ENVS,
    THETA_MAX,
    ChoiceSampler,
    Morphology,
    MorphologySampler,
    parse_spec,
)
from morph.seeding import TASK, generator

MIXED = ["env1", "env4", "env9", "1-2-0.5+U", "0.6-0.8"]  # N = 4, 3, 3, 3, 2; noisy and not


def _flat(obs: VecObs, k: int, n: int) -> np.ndarray:
    return np.append(obs.tokens[k, :n].ravel(), obs.globals[k])


def _policy_actions(t: int, obs: list[np.ndarray], controllers: list[ScriptedReacher], n_max: int):
    """Scripted actions with a little random jitter (so episodes succeed) for most arms; random
    actions for arms 0 and 3 (so episodes are truncated); random pads."""
    rng = np.random.default_rng(t)
    actions = rng.uniform(-1.0, 1.0, size=(len(obs), n_max))
    for k, (o, c) in enumerate(zip(obs, controllers, strict=True)):
        if k % 3 != 0:
            actions[k, : c.n_links] = c(o) + rng.uniform(-0.01, 0.01, c.n_links)
    return actions


@pytest.mark.parametrize("layout", LAYOUTS)
def test_matches_single_envs_step_for_step(layout: str) -> None:
    k_envs, horizon, seed = 6, 60, 21
    vec = MultiMorphologyVectorEnv(
        MIXED, num_envs=k_envs, seed=seed, horizon=horizon, layout=layout
    )
    singles = [PlanarReacherEnv(MIXED[k % len(MIXED)], horizon=horizon) for k in range(k_envs)]
    try:
        assert vec.n_max == 4 and vec.num_envs == k_envs
        assert vec.morphologies == [parse_spec(MIXED[k % len(MIXED)]) for k in range(k_envs)]
        obs = vec.reset()
        single_obs = []
        for k, env in enumerate(singles):
            env.np_random = generator(seed, TASK, k)  # arm k's task stream
            single_obs.append(env.reset()[0])
        controllers = [ScriptedReacher(env.n_links) for env in singles]
        returns = np.zeros(k_envs)
        successes = truncations = 0
        for t in range(150):
            for k, env in enumerate(singles):
                np.testing.assert_array_equal(_flat(obs, k, env.n_links), single_obs[k])
                assert obs.mask[k].sum() == env.n_links and obs.mask[k, : env.n_links].all()
                assert not obs.tokens[k, env.n_links :].any()
            actions = _policy_actions(t, single_obs, controllers, vec.n_max)
            obs, reward, terminated, truncated, infos = vec.step(actions)
            for k, env in enumerate(singles):
                n = env.n_links
                o, r, term, trunc, info = env.step(actions[k, :n])
                returns[k] += r
                assert reward[k] == pytest.approx(r, abs=1e-5)  # float32 rewards
                assert (terminated[k], truncated[k]) == (term, trunc)
                assert infos["is_success"][k] == info["is_success"]
                assert infos["hold"][k] == info["hold"]
                assert infos["distance"][k] == pytest.approx(info["distance"], abs=1e-12)
                assert infos["n_links"][k] == n
                assert infos["morphology_label"][k] == env.morphology.label
                np.testing.assert_array_equal(_flat(infos["final_obs"], k, n), o)
                if term or trunc:
                    successes += term
                    truncations += trunc
                    assert infos["episode_length"][k] == env._task.steps
                    assert infos["episode_return"][k] == pytest.approx(returns[k])
                    returns[k] = 0.0
                    o, _ = env.reset()  # continues the seed + k stream, as the vector env does
                else:
                    assert infos["episode_length"][k] == 0
                single_obs[k] = o
        assert successes >= 3 and truncations >= 3  # both kinds of auto-reset happened
    finally:
        vec.close()
        for env in singles:
            env.close()


def test_output_types_and_final_obs_equals_obs_where_not_done() -> None:
    with MultiMorphologyVectorEnv(["env1", "env5"], seed=0, horizon=3) as vec:
        obs = vec.reset()
        assert obs.tokens.shape == (2, 4, TOKEN_DIM) and obs.tokens.dtype == np.float32
        assert obs.mask.shape == (2, 4) and obs.mask.dtype == bool
        assert obs.globals.shape == (2, GLOBAL_DIM) and obs.globals.dtype == np.float32
        for t in range(3):
            obs, reward, terminated, truncated, infos = vec.step(np.zeros((2, 4)))
            assert reward.dtype == np.float32 and reward.shape == (2,)
            assert terminated.dtype == bool and truncated.dtype == bool
            final = infos["final_obs"]
            if t < 2:
                for a, b in zip(final, obs, strict=True):
                    np.testing.assert_array_equal(a, b)
        assert truncated.all() and (infos["episode_length"] == 3).all()
        assert not np.array_equal(infos["final_obs"].tokens, obs.tokens)  # reset happened


def test_padded_actions_are_ignored() -> None:
    def run(pad: float) -> list[np.ndarray]:
        with MultiMorphologyVectorEnv(["env1", "0.5-0.5", "env7"], seed=3) as vec:
            out = [vec.reset().tokens]
            rng = np.random.default_rng(0)
            for _ in range(10):
                actions = np.where(vec.mask, rng.uniform(-THETA_MAX, THETA_MAX, (3, 4)), pad)
                obs, reward, *_ = vec.step(actions)
                out += [obs.tokens, reward]
        return out

    reference = run(0.0)
    for garbage in (math.nan, math.inf, 1e9):
        for a, b in zip(run(garbage), reference, strict=True):
            np.testing.assert_array_equal(a, b)


def test_bad_actions() -> None:
    with MultiMorphologyVectorEnv(["env1", "env4"], seed=0) as vec:
        vec.reset()
        with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
            vec.step(np.zeros((2, 3)))
        with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
            vec.step(np.zeros(8))
        bad = np.zeros((2, 4))
        bad[1, 2] = math.nan  # a real link of the 3-link arm
        with pytest.raises(ValueError, match=r"arm 1 \(3 links\)"):
            vec.step(bad)
        bad[1, 2] = math.inf
        with pytest.raises(ValueError, match="finite"):
            vec.step(bad)
        with pytest.raises(ValueError, match="non-numeric"):
            vec.step([["a"] * 4] * 2)


def test_sampler_redraws_arms_at_each_episode_start() -> None:
    sampler = MorphologySampler(n_links=(2, 5))
    with MultiMorphologyVectorEnv(sampler, num_envs=3, seed=8, horizon=5) as vec:
        assert vec.n_max == 5
        with pytest.raises(RuntimeError, match="reset"):
            vec.morphologies  # noqa: B018
        obs = vec.reset()
        first = vec.morphologies
        assert [m.n_links for m in first] == obs.mask.sum(axis=1).tolist()
        seen = set(first)
        for _ in range(10):
            before = vec.morphologies
            obs, _, _, truncated, infos = vec.step(np.zeros((3, 5)))
            assert infos["morphology_label"] == [m.label for m in before]
            assert (infos["final_obs"].mask.sum(axis=1) == [m.n_links for m in before]).all()
            assert (obs.mask.sum(axis=1) == [m.n_links for m in vec.morphologies]).all()
            seen.update(vec.morphologies)
        assert len(seen) == 3 * 3  # every episode start drew a new arm (continuous lengths)
    with MultiMorphologyVectorEnv(sampler, num_envs=3, seed=8, horizon=5) as again:
        again.reset()
        assert again.morphologies == first  # reproducible


def test_choice_sampler_and_spec_string_inputs() -> None:
    choice = ChoiceSampler((PAPER_ENVS["env4"], PAPER_ENVS["env1"]))
    with MultiMorphologyVectorEnv(choice, num_envs=4, seed=0) as vec:
        vec.reset()
        assert vec.n_max == 4 and set(vec.morphologies) <= set(choice.choices)
    with MultiMorphologyVectorEnv("env1,env4", num_envs=3, seed=0) as vec:
        vec.reset()
        assert [m.label for m in vec.morphologies] == ["env1", "env4", "env1"]
    with MultiMorphologyVectorEnv([PAPER_ENVS["env4"]], n_max=6, seed=0) as vec:
        assert vec.reset().tokens.shape == (1, 6, TOKEN_DIM)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([],), {}, "empty"),
        ((["env1"],), {"n_max": 3}, "more than n_max=3"),
        ((MorphologySampler(),), {}, "num_envs is required"),
        ((MorphologySampler(n_links=(2, 6)),), {"num_envs": 2, "n_max": 4}, "n_max=4"),
        ((["env1"],), {"num_envs": 0}, "num_envs"),
        ((["env11"],), {}, "unknown preset"),
        ((["env1"],), {"layout": "threads"}, "layout"),
        ((["env1"],), {"seed": -1}, "seed"),
        ((["env1"],), {"horizon": 0}, "horizon"),
    ],
)
def test_bad_constructor_arguments(args: tuple, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MultiMorphologyVectorEnv(*args, **kwargs)


def test_reset_seeding() -> None:
    with MultiMorphologyVectorEnv(["env3"], num_envs=2, seed=5) as vec:
        a = vec.reset()
        b = vec.reset(seed=5)
        c = vec.reset()  # continues the streams: new episodes
        np.testing.assert_array_equal(a.tokens, b.tokens)
        assert not np.array_equal(a.tokens, c.tokens)
        assert not np.array_equal(a.tokens[0], a.tokens[1])  # each arm has its own stream
        single = PlanarReacherEnv("env3")
        try:
            single.np_random = generator(5, TASK, 1)
            obs, _ = single.reset()
            np.testing.assert_array_equal(_flat(b, 1, 4), obs)
            e = vec.reset(episode_seeds=[11, 6])  # evaluation episodes: reset(seed=e) exactly
            obs, _ = single.reset(seed=6)
            np.testing.assert_array_equal(_flat(e, 1, 4), obs)
        finally:
            single.close()
        with pytest.raises(ValueError, match="one seed per arm"):
            vec.reset(episode_seeds=[1])
        with pytest.raises(ValueError, match="not both"):
            vec.reset(seed=1, episode_seeds=[1, 2])


def _first_goals(obs: VecObs) -> list[tuple[float, float]]:
    """Each arm's goal relative to its base, from its first link token's goal-minus-tip and tip."""
    goal = obs.tokens[:, 0, 0:2] + obs.tokens[:, 0, 2:4]  # [K, 2]
    return [tuple(np.round(g, 6)) for g in goal]


def test_seeds_do_not_replay_each_other_nor_the_evaluation_episodes() -> None:
    with MultiMorphologyVectorEnv(["env4"], num_envs=4, seed=0) as vec:
        runs = {s: _first_goals(vec.reset(seed=s)) for s in (0, 1)}
        evaluation = set()
        for start in range(0, 200, 4):
            evaluation |= set(_first_goals(vec.reset(episode_seeds=list(range(start, start + 4)))))
    # before: arm k + 1 of seed s started as arm k of seed s + 1
    assert runs[0][1:] != runs[1][:-1]
    assert len(set(runs[0]) | set(runs[1])) == 8
    # before: the training arms started from the goals of evaluation episodes 0 ... K - 1
    assert not (set(runs[0]) | set(runs[1])) & evaluation


def test_state_dict_round_trip_continues_exactly() -> None:
    sampler = MorphologySampler(n_links=(2, 4))
    actions = np.random.default_rng(1).uniform(-THETA_MAX, THETA_MAX, size=(40, 3, 4))
    with MultiMorphologyVectorEnv(sampler, num_envs=3, seed=2, horizon=15) as vec:
        vec.reset()
        for a in actions[:20]:
            obs, *_ = vec.step(a)
        state = vec.state_dict()
        expected = [vec.step(a) for a in actions[20:]]
    with MultiMorphologyVectorEnv(sampler, num_envs=3, seed=99, horizon=15) as restored:
        start = restored.load_state_dict(state)
        for a, b in zip(start, obs, strict=True):
            np.testing.assert_array_equal(a, b)
        for a, (obs_e, rew_e, term_e, trunc_e, _) in zip(actions[20:], expected, strict=True):
            obs_r, rew_r, term_r, trunc_r, _ = restored.step(a)
            np.testing.assert_allclose(obs_r.tokens, obs_e.tokens, atol=1e-6)
            np.testing.assert_array_equal(obs_r.mask, obs_e.mask)
            np.testing.assert_allclose(rew_r, rew_e, atol=1e-6)
            np.testing.assert_array_equal(term_r, term_e)
            np.testing.assert_array_equal(trunc_r, trunc_e)
    with MultiMorphologyVectorEnv(sampler, num_envs=2, seed=2) as other:
        with pytest.raises(ValueError, match="num_envs"):
            other.load_state_dict(state)


@pytest.mark.parametrize("layout", LAYOUTS)
def test_close_disconnects_every_client(layout: str) -> None:
    vec = MultiMorphologyVectorEnv(["env1", "env2"], seed=0, layout=layout)
    vec.reset()
    clients = list(vec._clients)
    assert len(clients) == (1 if layout == "shared" else 2)
    assert all(p.isConnected(physicsClientId=c) for c in clients)
    vec.close()
    assert not any(p.isConnected(physicsClientId=c) for c in clients)
    assert vec.closed
    vec.close()
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(np.zeros((2, 4)))


def test_an_arm_longer_than_n_max_from_a_list_is_rejected_at_load() -> None:
    with pytest.raises(ValueError, match="more than n_max"):
        MultiMorphologyVectorEnv([Morphology((0.1,) * 5), "env4"], n_max=4)
