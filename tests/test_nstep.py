"""n-step returns: queued sums, episode ends (terminated / truncated) and the discounted target."""

from __future__ import annotations

import numpy as np
import pytest

from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs
from morph.nstep import NStepQueues
from morph.sac import SACConfig

N_MAX = 3


def _obs(values: list[float]) -> VecObs:
    """K arms whose every token entry holds ``values[k]`` (so a state is identified by it)."""
    k = len(values)
    tokens = (
        np.zeros((k, N_MAX, TOKEN_DIM), np.float32) + np.array(values, np.float32)[:, None, None]
    )
    return VecObs(tokens, np.ones((k, N_MAX), bool), np.zeros((k, GLOBAL_DIM), np.float32))


def _push(q: NStepQueues, t: int, rewards: list[float], term: list[bool], trunc: list[bool]):
    k = len(rewards)
    return q.push(
        _obs([t] * k),
        np.zeros((k, N_MAX), np.float32),
        np.array(rewards, np.float32),
        _obs([t + 1] * k),
        np.array(term),
        np.array(trunc),
        np.zeros(k, np.int64),
    )


def test_full_windows_then_a_truncated_end() -> None:
    q = NStepQueues(3, 0.5, num_envs=1)
    assert _push(q, 0, [1.0], [False], [False]) is None
    assert _push(q, 1, [2.0], [False], [False]) is None
    e = _push(q, 2, [4.0], [False], [False])
    assert e is not None and len(e.reward) == 1
    assert e.reward[0] == pytest.approx(1 + 0.5 * 2 + 0.25 * 4)
    assert e.discount[0] == pytest.approx(0.125)
    assert e.obs.tokens[0, 0, 0] == 0 and e.next_obs.tokens[0, 0, 0] == 3  # s_0 -> s_3
    assert not e.terminated[0] and not e.truncated[0]
    e = _push(q, 3, [8.0], [False], [True])  # the time limit: flush, bootstrapped
    assert e is not None
    assert e.reward.tolist() == pytest.approx([2 + 0.5 * 4 + 0.25 * 8, 4 + 0.5 * 8, 8])
    assert e.discount.tolist() == pytest.approx([0.125, 0.25, 0.5])
    assert e.obs.tokens[:, 0, 0].tolist() == [1, 2, 3]
    assert (e.next_obs.tokens[:, 0, 0] == 4).all()  # every one ends at the final observation
    assert e.truncated.all() and not e.terminated.any()
    assert all(len(queue) == 0 for queue in q.queues)


def test_a_success_ends_the_sum_and_arms_are_independent() -> None:
    q = NStepQueues(4, 0.9, num_envs=2)
    assert _push(q, 0, [1.0, 10.0], [False, False], [False, False]) is None
    e = _push(q, 1, [250.0, 20.0], [True, False], [False, False])  # arm 0 succeeds
    assert e is not None and len(e.reward) == 2  # only arm 0's two queued steps
    assert e.reward.tolist() == pytest.approx([1 + 0.9 * 250, 250])
    assert e.terminated.all()
    assert len(q.queues[1]) == 2 and len(q.queues[0]) == 0


def test_state_round_trip() -> None:
    q = NStepQueues(3, 0.5, num_envs=2)
    _push(q, 0, [1.0, 2.0], [False, False], [False, False])
    _push(q, 1, [3.0, 4.0], [False, False], [False, False])
    back = NStepQueues(3, 0.5, num_envs=2)
    back.load_state_dict(q.state_dict())
    a = _push(q, 2, [5.0, 6.0], [False, False], [False, False])
    b = _push(back, 2, [5.0, 6.0], [False, False], [False, False])
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(a.next_obs.tokens, b.next_obs.tokens)
    with pytest.raises(ValueError, match="n=3"):
        NStepQueues(2, 0.5, num_envs=2).load_state_dict(q.state_dict())


def test_bad_n_is_refused() -> None:
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        NStepQueues(0, 0.5, num_envs=1)
    with pytest.raises(ValueError, match="n_step must be >= 1"):
        SACConfig(n_step=0)
