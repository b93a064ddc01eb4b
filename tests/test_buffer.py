"""ReplayBuffer: storage layout, ring wrap-around, reproducible sampling, exact resume."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from morph.buffer import Batch, ReplayBuffer
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs

N_MAX = 4


def _obs(k: int, n_links: list[int], value: float, n: int = N_MAX) -> VecObs:
    mask = np.arange(n)[None, :] < np.asarray(n_links)[:, None]  # [K, N]
    tokens = np.where(mask[..., None], value, 0.0).astype(np.float32)
    tokens = np.broadcast_to(tokens, (k, n, TOKEN_DIM)).copy()
    globals_ = np.full((k, GLOBAL_DIM), value, dtype=np.float32)
    return VecObs(tokens, mask, globals_)


def _add(buf: ReplayBuffer, start: int, k: int, n_links: list[int] | None = None) -> None:
    """Add K transitions whose every field encodes its index ``start + j``."""
    n_links = n_links if n_links is not None else [1 + (start + j) % N_MAX for j in range(k)]
    ids = np.arange(start, start + k, dtype=np.float32)
    obs = _obs(k, n_links, 0.0)
    obs.tokens[:] = np.where(obs.mask[..., None], ids[:, None, None], 0.0)
    obs.globals[:] = ids[:, None]
    nxt = VecObs(obs.tokens + 0.5 * obs.mask[..., None], obs.mask.copy(), obs.globals + 0.5)
    actions = np.where(obs.mask, 0.5, 7.0).astype(np.float32)  # padded garbage: ignored
    buf.add(
        obs,
        actions,
        ids,
        nxt,
        terminated=(ids % 3 == 0),
        truncated=(ids % 5 == 0),
        group=(ids % 2).astype(np.int64),
    )


def _stored_ids(buf: ReplayBuffer) -> list[int]:
    state = buf.state_dict()
    return state["storage"]["reward"].to(torch.int64).tolist()


def test_add_and_sample_shapes_and_contents():
    buf = ReplayBuffer(10, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0, num_groups=2)
    _add(buf, 0, 6)
    assert len(buf) == 6 and buf.total_added == 6
    batch = buf.sample(32)
    assert isinstance(batch, Batch)
    assert batch.tokens.shape == (32, N_MAX, TOKEN_DIM) and batch.tokens.dtype == torch.float32
    assert batch.mask.shape == (32, N_MAX) and batch.mask.dtype == torch.bool
    assert batch.globals.shape == batch.next_globals.shape == (32, GLOBAL_DIM)
    assert batch.actions.shape == (32, N_MAX) and batch.reward.shape == (32,)
    assert batch.terminated.dtype == batch.truncated.dtype == torch.bool
    assert batch.group.dtype == torch.int64
    ids = batch.reward.to(torch.int64)
    # Every field of a sampled row belongs to the same transition.
    assert torch.equal(batch.globals[:, 0], batch.reward)
    assert torch.equal(batch.next_globals[:, 0], batch.reward + 0.5)
    assert torch.equal(batch.terminated, ids % 3 == 0)
    assert torch.equal(batch.truncated, ids % 5 == 0)
    assert torch.equal(batch.group, ids % 2)
    assert torch.equal(batch.mask.sum(-1), 1 + ids % N_MAX)
    assert torch.all(batch.actions[~batch.mask] == 0.0)
    assert torch.all(batch.actions[batch.mask] == 0.5)


def test_ring_wraps_around_and_keeps_the_newest():
    buf = ReplayBuffer(5, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    _add(buf, 0, 3)
    _add(buf, 3, 3)  # wraps: slot 0 now holds transition 5
    assert len(buf) == 5 and buf.total_added == 6
    assert _stored_ids(buf) == [5, 1, 2, 3, 4]
    _add(buf, 6, 12)  # more arms than capacity at once: the last 5 survive, in ring order
    assert sorted(_stored_ids(buf)) == [13, 14, 15, 16, 17]
    assert _stored_ids(buf) == [15, 16, 17, 13, 14]  # as if added one by one from slot 1
    assert buf.total_added == 18
    assert set(buf.sample(200).reward.to(torch.int64).tolist()) == {13, 14, 15, 16, 17}


def test_narrower_observations_are_zero_padded_to_n_max():
    buf = ReplayBuffer(4, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    obs = _obs(2, [1, 2], 1.0, n=2)
    buf.add(obs, np.zeros((2, 2), np.float32), [0.0, 1.0], obs, [False, True], [False, False], 0)
    batch = buf.sample(8)
    assert batch.tokens.shape == (8, N_MAX, TOKEN_DIM)
    assert torch.all(batch.tokens[:, 2:] == 0.0) and not batch.mask[:, 2:].any()


def test_torch_inputs_are_accepted():
    buf = ReplayBuffer(4, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    obs = _obs(2, [3, 4], 1.0)
    t = VecObs(*(torch.as_tensor(x) for x in obs))
    buf.add(
        t,
        torch.zeros(2, N_MAX),
        torch.ones(2),
        t,
        torch.tensor([True, False]),
        torch.tensor([False, False]),
        torch.tensor([0, 0]),
    )
    assert len(buf) == 2


def test_sampling_is_reproducible_and_resumable():
    def filled(seed):
        buf = ReplayBuffer(50, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=seed)
        _add(buf, 0, 40)
        return buf

    a, b = filled(3), filled(3)
    assert torch.equal(a.sample(16).reward, b.sample(16).reward)
    assert not torch.equal(filled(3).sample(64).reward, filled(4).sample(64).reward)
    # Round trip through weights_only serialisation mid-stream, then continue identically.
    a.sample(7)
    state_bytes = io.BytesIO()
    torch.save(a.state_dict(), state_bytes)
    state_bytes.seek(0)
    resumed = ReplayBuffer(50, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=999)
    resumed.load_state_dict(torch.load(state_bytes, weights_only=True))
    assert len(resumed) == len(a) and resumed.total_added == a.total_added
    for x, y in zip(a.sample(16)[:-1], resumed.sample(16)[:-1], strict=True):
        assert torch.equal(x, y)
    _add(a, 40, 15)  # wraps in both
    _add(resumed, 40, 15)
    assert _stored_ids(a) == _stored_ids(resumed)


def test_a_full_buffer_that_never_wrapped_grows_into_a_larger_one_exactly():
    small = ReplayBuffer(40, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=5)
    large = ReplayBuffer(70, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=5)
    for buf in (small, large):
        _add(buf, 0, 40)  # exactly fills the small one
        buf.sample(8)
    grown = ReplayBuffer(70, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    grown.load_state_dict(small.state_dict(), grow=True)
    # Now it is the buffer that was large from the start: same rows, sampling, pointer.
    for buf in (grown, large):
        _add(buf, 40, 20)
    assert _stored_ids(grown) == _stored_ids(large) == list(range(60))
    for x, y in zip(grown.sample(32)[:-1], large.sample(32)[:-1], strict=True):
        assert torch.equal(x, y)
    for buf in (grown, large):
        _add(buf, 60, 15)  # both wrap
    assert _stored_ids(grown) == _stored_ids(large)
    assert len(grown) == len(large) == 70


def test_growing_refuses_a_buffer_that_overwrote_transitions():
    small = ReplayBuffer(40, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=5)
    _add(small, 0, 41)
    with pytest.raises(ValueError, match="overwritten"):
        ReplayBuffer(70, N_MAX, TOKEN_DIM, GLOBAL_DIM).load_state_dict(
            small.state_dict(), grow=True
        )
    with pytest.raises(ValueError, match="capacity"):  # and growing is asked for, not assumed
        ReplayBuffer(70, N_MAX, TOKEN_DIM, GLOBAL_DIM).load_state_dict(
            ReplayBuffer(40, N_MAX, TOKEN_DIM, GLOBAL_DIM).state_dict()
        )


def test_state_only_holds_the_filled_part():
    buf = ReplayBuffer(1000, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    _add(buf, 0, 3)
    assert buf.state_dict()["storage"]["tokens"].shape == (3, N_MAX, TOKEN_DIM)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(999, N_MAX, TOKEN_DIM, GLOBAL_DIM).load_state_dict(buf.state_dict())


def test_memory_bytes_per_transition_formula():
    for n in (4, 16):
        buf = ReplayBuffer(3, n, TOKEN_DIM, GLOBAL_DIM)
        assert buf.memory_bytes_per_transition() == 37 * n + 22  # documented: 170 and 614 B
        total = sum(t.numel() * t.element_size() for t in buf._storage.values())
        assert total == 3 * buf.memory_bytes_per_transition()


def test_bad_input_raises_clear_errors():
    buf = ReplayBuffer(8, N_MAX, TOKEN_DIM, GLOBAL_DIM, num_groups=2)
    obs = _obs(2, [2, 3], 0.1)
    ok = dict(
        actions=np.zeros((2, N_MAX), np.float32),
        rewards=np.zeros(2, np.float32),
        terminated=np.zeros(2, bool),
        truncated=np.zeros(2, bool),
        group=0,
    )

    def add(o=obs, nxt=obs, **kw):
        args = {**ok, **kw}
        buf.add(
            o,
            args["actions"],
            args["rewards"],
            nxt,
            args["terminated"],
            args["truncated"],
            args["group"],
        )

    with pytest.raises(ValueError, match="cannot sample from an empty"):
        buf.sample(4)
    with pytest.raises(ValueError, match="next_obs.mask must equal obs.mask"):
        add(nxt=_obs(2, [2, 4], 0.1))
    with pytest.raises(ValueError, match="unit range"):
        add(actions=np.full((2, N_MAX), 0.2 * 10, np.float32))
    with pytest.raises(ValueError, match="more than n_max"):
        add(o=_obs(2, [2, 3], 0.1, n=5), nxt=_obs(2, [2, 3], 0.1, n=5))
    with pytest.raises(ValueError, match=r"rewards must have shape \[2\]"):
        add(rewards=np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="terminated must be a bool array"):
        add(terminated=np.zeros(2, np.int64))
    with pytest.raises(ValueError, match="group ids must be in"):
        add(group=np.array([0, 2]))
    with pytest.raises(ValueError, match="NaN or inf"):
        add(rewards=np.array([0.0, np.nan], np.float32))
    with pytest.raises(ValueError, match="at least one real link"):
        add(o=_obs(2, [0, 3], 0.1), nxt=_obs(2, [0, 3], 0.1))
    with pytest.raises(ValueError, match="capacity must be an int >= 1"):
        ReplayBuffer(0, N_MAX, TOKEN_DIM, GLOBAL_DIM)
    assert len(buf) == 0  # nothing half-written by the refused calls
    with pytest.raises(ValueError, match="batch_size must be an int >= 1"):
        buf.sample(0)


def test_discounts_are_stored_only_when_asked_for_and_checked():
    plain = ReplayBuffer(10, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0)
    _add(plain, 0, 4)
    assert plain.sample(3).discount is None
    with_d = ReplayBuffer(10, N_MAX, TOKEN_DIM, GLOBAL_DIM, seed=0, store_discount=True)
    with pytest.raises(ValueError, match="discount must be given exactly"):
        _add(with_d, 0, 2)
    obs = VecObs(
        np.zeros((2, 2, TOKEN_DIM), np.float32),
        np.ones((2, 2), bool),
        np.zeros((2, GLOBAL_DIM), np.float32),
    )
    zeros = np.zeros(2, np.float32)
    no = np.zeros(2, bool)
    with_d.add(obs, zeros[:, None].repeat(2, 1), zeros, obs, no, no, 0, np.array([0.9, 0.81]))
    batch = with_d.sample(64)
    assert batch.discount is not None
    assert set(batch.discount.tolist()) == {np.float32(0.9), np.float32(0.81)}
    with pytest.raises(ValueError, match=r"discount must lie in \[0, 1\]"):
        with_d.add(obs, zeros[:, None].repeat(2, 1), zeros, obs, no, no, 0, np.array([1.5, 0.5]))
    with pytest.raises(ValueError, match="no field 'discount'"):
        with_d.load_state_dict(plain.state_dict())


def test_buffer_write_path_stores_exactly_what_was_added():
    buf = ReplayBuffer(6, 4, TOKEN_DIM, GLOBAL_DIM, seed=0)
    rng = np.random.default_rng(0)
    added = []
    for start in range(0, 9, 3):  # wraps the ring
        n = 3  # narrower than n_max: zero-padded
        obs = VecObs(
            rng.normal(size=(3, n, TOKEN_DIM)).astype(np.float32),
            np.array([[True, True, True], [True, False, False], [True, True, False]]),
            rng.normal(size=(3, GLOBAL_DIM)).astype(np.float32),
        )
        actions = rng.uniform(-1, 1, size=(3, n)).astype(np.float32)
        rewards = np.arange(start, start + 3, dtype=np.float32)
        buf.add(obs, actions, rewards, obs, np.zeros(3, bool), np.ones(3, bool), [0, 1, 0])
        added.append((obs, actions, rewards))
    storage = buf.state_dict()["storage"]
    # The newest six transitions (ids 3..8) sit in ring order 6, 7, 8, 3, 4, 5.
    order = [6, 7, 8, 3, 4, 5]
    assert storage["reward"].tolist() == order
    for slot, tid in enumerate(order):
        obs, actions, _ = added[tid // 3]
        row = tid % 3
        mask = obs.mask[row]
        np.testing.assert_array_equal(storage["mask"][slot].numpy(), np.append(mask, False))
        np.testing.assert_array_equal(storage["tokens"][slot, :3].numpy(), obs.tokens[row])
        assert not storage["tokens"][slot, 3].any()
        np.testing.assert_array_equal(
            storage["actions"][slot, :3].numpy(), np.where(mask, actions[row], 0.0)
        )
    assert storage["truncated"].all() and not storage["terminated"].any()
    assert storage["group"].tolist() == [0, 1, 0, 0, 1, 0]
