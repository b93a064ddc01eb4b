"""Checkpoint files: atomic save, safe load, clear errors, RNG state, an agent round trip."""

from __future__ import annotations

import os
import pickle
import random
from collections import namedtuple

import numpy as np
import pytest
import torch

from morph.backbones import BackboneSpec
from morph.buffer import ReplayBuffer
from morph.checkpoint import (
    FORMAT_VERSION,
    capture_rng_state,
    load_checkpoint,
    restore_rng_state,
    save_checkpoint,
)
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs
from morph.sac import SACAgent, SACConfig

SPEC = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=4)


def _payload(**extra):
    return {"backbone": "gru", "step": 12, "weights": {"w": torch.arange(6.0)}, **extra}


def test_round_trip_and_no_temporary_left(tmp_path):
    path = tmp_path / "run" / "checkpoint.pt"
    save_checkpoint(path, _payload(big=2**127 + 3, t=(1, "a"), none=None))
    data = load_checkpoint(path, expected_backbone="gru")
    assert data["format_version"] == FORMAT_VERSION
    assert data["step"] == 12 and data["big"] == 2**127 + 3 and data["t"] == (1, "a")
    assert torch.equal(data["weights"]["w"], torch.arange(6.0))
    assert os.listdir(path.parent) == ["checkpoint.pt"]
    save_checkpoint(path, _payload(step=13))  # replaced atomically
    assert load_checkpoint(path)["step"] == 13
    assert os.listdir(path.parent) == ["checkpoint.pt"]


def test_truncated_or_corrupt_files_give_a_clear_error(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, _payload())
    data = path.read_bytes()
    for cut in (len(data) // 2, 10, 0):
        path.write_bytes(data[:cut])
        with pytest.raises(
            ValueError, match=r"checkpoint .*checkpoint\.pt is truncated or corrupt"
        ):
            load_checkpoint(path)
    path.write_bytes(b"not a checkpoint at all" * 10)
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_checkpoint(path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"checkpoint .*nope\.pt does not exist"):
        load_checkpoint(tmp_path / "nope.pt")


def test_other_backbone_and_missing_version_are_refused(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, _payload())
    with pytest.raises(ValueError, match="backbone 'gru', but backbone 'mlp' was asked for"):
        load_checkpoint(path, expected_backbone="mlp")
    torch.save({"backbone": "gru"}, path)  # no format_version: not ours
    with pytest.raises(ValueError, match="no 'format_version' key"):
        load_checkpoint(path)
    torch.save({"backbone": "gru", "format_version": FORMAT_VERSION + 1}, path)
    with pytest.raises(ValueError, match="format_version=2"):
        load_checkpoint(path)


def test_unsafe_payloads_are_refused_at_save_time(tmp_path):
    path = tmp_path / "checkpoint.pt"
    point = namedtuple("point", "x y")
    for bad, where in (
        ({"a": np.zeros(3)}, r"payload\['a'\] is a ndarray"),
        ({"a": [1, np.float64(2.0)]}, r"payload\['a'\]\[1\] is a float64"),
        ({"a": point(1, 2)}, "is a point"),
        ({"a": SACConfig()}, "is a SACConfig"),
    ):
        with pytest.raises(ValueError, match=where):
            save_checkpoint(path, _payload(**bad))
    with pytest.raises(ValueError, match="needs a 'backbone' str"):
        save_checkpoint(path, {"step": 1})
    with pytest.raises(ValueError, match="format_version"):
        save_checkpoint(path, _payload(format_version=0))
    assert not path.exists()
    # A file holding objects weights_only refuses (written by plain torch.save) is reported so.
    torch.save({"format_version": FORMAT_VERSION, "backbone": "gru", "cfg": SACConfig()}, path)
    with pytest.raises(
        ValueError, match=r"will not load \(it refers to morph.sac.config.SACConfig\)"
    ):
        load_checkpoint(path)


def test_rng_state_round_trip_through_a_file(tmp_path):
    rng = np.random.default_rng(5)
    random.seed(1)
    np.random.seed(2)
    torch.manual_seed(3)
    rng.random(3)
    state = capture_rng_state(rng)
    assert isinstance(state["numpy_generator"]["state"]["state"], int)  # a 128-bit python int
    expected = (random.random(), np.random.rand(), rng.random(), torch.rand(()).item())
    save_checkpoint(tmp_path / "c.pt", {"backbone": "x", "rng": state})
    loaded = load_checkpoint(tmp_path / "c.pt")["rng"]
    random.seed(100)
    np.random.seed(100)
    torch.manual_seed(100)
    other = np.random.default_rng(100)
    restore_rng_state(loaded, other)
    assert (random.random(), np.random.rand(), other.random(), torch.rand(()).item()) == expected
    with pytest.raises(ValueError, match="bit generator 'PCG64'"):
        restore_rng_state(loaded, np.random.Generator(np.random.MT19937(0)))
    # Other bit generators (array-valued state) round-trip too.
    philox = np.random.Generator(np.random.Philox(9))
    philox.random(5)
    state = capture_rng_state(philox)
    after = philox.random(4)
    save_checkpoint(tmp_path / "p.pt", {"backbone": "x", "rng": state})
    again = np.random.Generator(np.random.Philox(0))
    restore_rng_state(load_checkpoint(tmp_path / "p.pt")["rng"], again)
    np.testing.assert_array_equal(again.random(4), after)


def _random_vec_obs(rng: np.random.Generator, n_links: list[int]) -> VecObs:
    mask = np.arange(SPEC.n_max)[None, :] < np.asarray(n_links)[:, None]  # [K, N]
    tokens = rng.normal(size=(len(n_links), SPEC.n_max, TOKEN_DIM)).astype(np.float32)
    tokens = np.where(mask[..., None], tokens, 0.0).astype(np.float32)  # [K, N, F]
    return VecObs(tokens, mask, rng.random((len(n_links), GLOBAL_DIM), dtype=np.float32))


def test_agent_and_buffer_resume_through_a_checkpoint_file(tmp_path):
    config = SACConfig(batch_size=8)
    agent = SACAgent("mlp", SPEC, "tiny", config, seed=0)
    buf = ReplayBuffer(64, SPEC.n_max, TOKEN_DIM, GLOBAL_DIM, seed=1)
    rng = np.random.default_rng(0)
    n_links = [1, 2, 3, 4] * 4
    obs = _random_vec_obs(rng, n_links)
    nxt = obs._replace(tokens=obs.tokens + 0.1 * obs.mask[..., None].astype(np.float32))
    actions = agent.act_np(obs)
    buf.add(obs, actions, rng.normal(size=16), nxt, rng.random(16) < 0.3, rng.random(16) < 0.3, 0)
    for _ in range(3):
        agent.update(buf.sample(config.batch_size))
    path = tmp_path / "checkpoint.pt"
    payload = {
        "backbone": agent.backbone_name,
        "agent": agent.state_dict(),
        "buffer": buf.state_dict(),
        "rng": capture_rng_state(rng),
    }
    save_checkpoint(path, payload)
    saved_action = agent.act(obs.tokens, obs.mask, obs.globals, deterministic=True)
    data = load_checkpoint(path, expected_backbone="mlp")
    agent2 = SACAgent("mlp", SPEC, "tiny", config, seed=123)
    agent2.load_state_dict(data["agent"])
    buf2 = ReplayBuffer(64, SPEC.n_max, TOKEN_DIM, GLOBAL_DIM, seed=7)
    buf2.load_state_dict(data["buffer"])
    for _ in range(2):
        s1 = agent.update(buf.sample(config.batch_size)).to_floats()
        s2 = agent2.update(buf2.sample(config.batch_size)).to_floats()
        assert s1 == s2
    for deterministic in (True, False):
        a1 = agent.act(obs.tokens, obs.mask, obs.globals, deterministic=deterministic)
        a2 = agent2.act(obs.tokens, obs.mask, obs.globals, deterministic=deterministic)
        assert torch.equal(a1, a2)
    # The agent rebuilt from the file alone acts as the agent did when it was saved (the two
    # updates above have since moved `agent` itself).
    rebuilt = SACAgent.from_state_dict(load_checkpoint(path)["agent"])
    rebuilt_action = rebuilt.act(obs.tokens, obs.mask, obs.globals, deterministic=True)
    assert torch.equal(rebuilt_action, saved_action)
    assert not torch.equal(rebuilt_action, agent.act(obs.tokens, obs.mask, obs.globals, True))


def test_pickle_error_class_is_what_torch_raises_for_unsafe_globals(tmp_path):
    # Guards the branch in load_checkpoint that tells "unsafe" from "corrupt".
    path = tmp_path / "x.pt"
    torch.save({"cfg": SACConfig()}, path)
    with pytest.raises(pickle.UnpicklingError, match="(?i)weights only"):
        torch.load(path, weights_only=True)
