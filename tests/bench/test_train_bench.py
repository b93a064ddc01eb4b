"""``python -m morph.bench train`` end to end (tiny runs), and the exactness of the fast paths.

The speed-ups of the SAC update and the replay buffer must not change what is learned: the update
is checked to be *bitwise* the sequence of its public loss methods and optimiser steps, the
buffer's NumPy write path against its stored contents, and the two approximate options
(``matmul_precision``, ``compile``) to stay within a tolerance of float32 eager. No timing is
asserted here; the figures are in ``docs/benchmarks.md``.
"""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from sac.helpers import BACKBONE_CASES, SPEC, LinkMLPBackbone, make_batch  # tests/sac/helpers.py

from morph.bench import __main__ as dispatcher
from morph.bench import train as train_bench
from morph.buffer import ReplayBuffer
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs
from morph.sac import SACAgent, SACConfig, polyak_update
from morph.sac.agent import matmul_precision
from morph.sac.timing import NULL_TIMER, SectionTimer

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]


@pytest.fixture(params=BACKBONE_CASES, ids=lambda c: c[0] if isinstance(c[0], str) else "test")
def backbone_case(request) -> tuple[object, str]:
    """Each backbone (class or registry name) with the preset to build it with."""
    return request.param


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# ---------------------------------------------------------------- the update is exact


def _reference_update(agent: SACAgent, batch) -> None:
    """One update written as the plain sequence of the agent's public pieces."""
    critic_loss, _ = agent.critic_loss(batch)
    agent.critic_optimizer.zero_grad(set_to_none=True)
    critic_loss.backward()
    agent.critic_optimizer.step()
    actor_loss, log_prob = agent.actor_loss(batch)
    params = [p for p in agent.actor.parameters() if p.requires_grad]
    agent.actor_optimizer.zero_grad(set_to_none=True)
    actor_loss.backward(inputs=params)
    agent.actor_optimizer.step()
    agent.alpha.update(log_prob.detach(), batch.mask.sum(-1), batch.group)
    agent.num_updates += 1
    for online, target in zip(agent.critics, agent.target_critics, strict=True):
        polyak_update(online, target, agent.config.tau)


def _state_tensors(agent: SACAgent) -> list[torch.Tensor]:
    out = [
        t
        for m in (agent.actor, agent.critics, agent.target_critics)
        for t in m.state_dict().values()
    ]
    return [*out, agent.alpha.values(), agent.generator.get_state()]


@pytest.mark.parametrize("alpha_mode", ["auto-shared", "auto-per-group"])
def test_update_is_bitwise_the_sequence_of_its_losses_and_steps(backbone_case, alpha_mode):
    backbone, preset = backbone_case
    config = SACConfig(alpha_mode=alpha_mode, tau=0.1)
    fast = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=3)
    slow = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=3)
    for step in range(3):
        batch = make_batch(MIXED, seed=step, group=[0, 1] * 4)
        fast.update(batch)
        _reference_update(slow, batch)
    for a, b in zip(_state_tensors(fast), _state_tensors(slow), strict=True):
        assert torch.equal(a, b)


def test_section_labels_cost_nothing_unless_a_timer_is_set():
    agent = SACAgent(LinkMLPBackbone, SPEC, seed=0)
    assert agent.timer is NULL_TIMER
    assert NULL_TIMER.section("critic") is NULL_TIMER.section("actor")  # one shared no-op
    agent.timer = SectionTimer()
    agent.update(make_batch(MIXED, seed=0))
    assert set(agent.timer.seconds) == {"critic", "actor", "temperature", "target update"}
    assert all(v > 0 for v in agent.timer.seconds.values())
    assert all(n == 1 for n in agent.timer.calls.values())
    agent.timer.reset()
    assert not agent.timer.seconds


# ---------------------------------------------------------------- approximate options


def test_matmul_precision_is_scoped_to_the_agent_calls():
    seen: list[str] = []
    agent = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(matmul_precision="medium"), seed=0)
    agent.actor.register_forward_hook(lambda *_: seen.append(torch.get_float32_matmul_precision()))
    before = torch.get_float32_matmul_precision()
    batch = make_batch(MIXED, seed=1)
    agent.update(batch)
    agent.act(batch.tokens, batch.mask, batch.globals)
    assert seen == ["medium"] * 3  # target, actor loss, act
    assert torch.get_float32_matmul_precision() == before
    with pytest.raises(ValueError, match="matmul_precision must be one of"):
        SACConfig(matmul_precision="bf16")  # type: ignore[arg-type]
    with matmul_precision(before):  # already the process's precision: nothing to set
        assert torch.get_float32_matmul_precision() == before


def test_bf16_matmuls_stay_close_to_float32():
    batch = make_batch(MIXED * 4, seed=2)
    losses = {}
    for precision in ("highest", "medium"):
        agent = SACAgent("mlp", SPEC, "tiny", SACConfig(matmul_precision=precision), seed=5)
        losses[precision] = [agent.update(batch).critic_loss.item() for _ in range(3)]
    # bf16 products (8-bit mantissa, float32 accumulation): per cent, not per mille, agreement.
    np.testing.assert_allclose(losses["medium"], losses["highest"], rtol=0.05)


def test_compiled_update_equals_eager_within_tolerance(monkeypatch: pytest.MonkeyPatch):
    # Dynamo graph capture and AOT autograd (the parts the agent's code decides), with the
    # "aot_eager" backend: inductor's C++ code generation would take 20-40 s of this test file's
    # budget on a 2-core machine. The inductor build is exercised by `morph.bench train --compile`.
    monkeypatch.setattr(torch, "compile", functools.partial(torch.compile, backend="aot_eager"))
    batch = make_batch(MIXED, seed=4)
    agents = {
        flag: SACAgent(LinkMLPBackbone, SPEC, "tiny", SACConfig(compile=flag), seed=6)
        for flag in (False, True)
    }
    stats = {flag: [a.update(batch).to_floats()[0] for _ in range(2)] for flag, a in agents.items()}
    for eager, compiled in zip(stats[False], stats[True], strict=True):
        for key in eager:
            assert compiled[key] == pytest.approx(eager[key], rel=1e-4, abs=1e-5), key
    for a, b in zip(
        _state_tensors(agents[False])[:-1], _state_tensors(agents[True])[:-1], strict=True
    ):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


# ---------------------------------------------------------------- buffer and temperature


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


def test_shared_alpha_loads_a_state_saved_from_sparse_adam():
    """Checkpoints written when "auto-shared" used SparseAdam resume with Adam unchanged."""
    alpha = SACAgent(LinkMLPBackbone, SPEC, seed=0).alpha
    log_prob, n_real, group = torch.tensor([-5.0, 1.0]), torch.tensor([2, 2]), torch.tensor([0, 0])
    alpha.update(log_prob, n_real, group)
    state = copy.deepcopy(alpha.state_dict())
    old_style = copy.deepcopy(state)
    for g in old_style["optimizer"]["param_groups"]:  # SparseAdam's keys only
        for key in list(g):
            if key not in ("lr", "betas", "eps", "maximize", "params"):
                del g[key]
    for saved in (state, old_style):
        fresh = SACAgent(LinkMLPBackbone, SPEC, seed=1).alpha
        fresh.load_state_dict(saved)
        fresh.update(log_prob, n_real, group)
        reference = copy.deepcopy(alpha)
        reference.update(log_prob, n_real, group)
        assert torch.equal(fresh.values(), reference.values())


# ---------------------------------------------------------------- the benchmark CLI


def test_tiny_train_benchmark(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "train.json"
    argv = ["train", "--steps", "290", "--learning-starts", "256", "--repeats", "1"]
    argv += ["--backbones", "mlp", "--arms", "2", "--json", str(out)]
    if not train_bench.sb3_available():
        argv.append("--no-sb3")
    assert dispatcher.main(argv) == 0
    printed = capsys.readouterr().out
    assert "env steps/s" in printed and "floor" in printed and "load average" in printed
    assert "GEMM floor of one eager update" in printed
    result = json.loads(out.read_text())
    assert result["machine"]["cpu_count"] >= 1 and result["machine"]["git_commit"]
    rows = {r["case"]: r for r in result["throughput"]["rows"]}
    expected = {"morph mlp K=1", "morph mlp K=2"} | (
        {"sb3 mlp"} if train_bench.sb3_available() else set()
    )
    assert set(rows) == expected
    for name in ("morph mlp K=1", "morph mlp K=2"):
        row = rows[name]
        assert row["steps_per_s"] > 0 and row["floor_ms"]["total"] > 0
        gemm = row["gemm_floor_ms"]
        assert gemm["calls"] > 0 and 0 < gemm["best"] <= min(gemm["float32"], gemm["bfloat16"])
        parts = row["ms_per_step"]
        assert set(parts) >= {*train_bench.LOOP_SECTIONS, *train_bench.UPDATE_SECTIONS}
        assert all(parts[k] > 0 for k in ("env", "buffer sample", "critic", "actor"))
        # The window opens after the first update (at arm-step 256): steps 257..290, each with
        # one update per arm-step, for K = 1 and K = 2 alike.
        assert row["timed_steps"] == 34
    if train_bench.sb3_available():
        assert rows["sb3 mlp"]["timed_steps"] == 33 and rows["sb3 mlp"]["ratio_to_sb3"] == 1.0
        assert rows["morph mlp K=1"]["ratio_to_sb3"] > 0
        assert "3x SB3" in printed


def test_tiny_scaling_and_memory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scaling.json"
    argv = ["--no-throughput", "--no-sb3", "--backbones", "mlp", "--repeats", "1"]
    argv += ["--scaling", "--scaling-steps", "3", "--scaling-learning-starts", "256"]
    argv += ["--memory", "--memory-steps", "2", "--json", str(out)]
    assert train_bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert "by link count" in printed and "peak RSS" in printed
    result = json.loads(out.read_text())
    assert set(result["scaling"]["links"]["mlp"]) == {str(n) for n in train_bench.SCALING_LINKS}
    assert set(result["scaling"]["mix"]["mlp"]) == {"1", "2", "4"}
    memory = result["memory"]
    assert memory["bytes_per_transition"] == 37 * memory["n_max"] + 22
    peaks = memory["peak_rss_mb"]
    assert peaks["end of run + checkpoint"] >= peaks["buffer filled"] >= peaks["trainer built"] > 0


def test_bad_arguments_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (
        ["--steps", "100", "--learning-starts", "300"],
        ["--learning-starts", "10"],
        ["--backbones", "lstm"],
        ["--arms", "0"],
    ):
        with pytest.raises(SystemExit):
            train_bench.main(argv)
    assert "must" in capsys.readouterr().err
