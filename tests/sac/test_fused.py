"""``sac.fused``: the whole step as one function is the plain update, to rounding.

The fused step (:mod:`morph.sac.fused`) differentiates with ``torch.func`` and writes Adam and
Polyak as tensor arithmetic, so it is checked against the plain update, per backbone and with the
options that change the step (clipping, a target interval, per-group temperatures, a frozen
trunk); its optimiser state against ``torch.optim.Adam``'s (a checkpoint resumes on either path);
and its compiled form against its eager one.
"""

from __future__ import annotations

import dataclasses
import functools

import pytest
import torch

from morph.backbones import get_backbone
from morph.sac import SACAgent, SACConfig

from .helpers import BACKBONE_CASES, SPEC, LinkMLPBackbone, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]

DENSE_GNN = dataclasses.replace(get_backbone("gnn").presets["tiny"], conv="gated", graph="dense")
"""The gnn's default layer and graph (the dense gated network, which ``morph.train`` compiles
with the fused step), at the tiny size."""
CLOSE = {"rtol": 1e-4, "atol": 2e-5}


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _tensors(agent: SACAgent) -> list[torch.Tensor]:
    """Every network weight and the temperature.

    Attention's key bias is left out of ``in_proj_bias`` (its query and value parts kept): the
    softmax is invariant to it, so its gradient is zero up to rounding, and Adam, which divides
    by the gradient's running magnitude, turns that rounding into steps of about ``lr`` whose
    sign either path may draw.
    """
    nets = (agent.actor, agent.critics, agent.target_critics)
    out = []
    for module in nets:
        for name, t in module.state_dict().items():
            if name.endswith("in_proj_bias"):
                d = t.shape[0] // 3
                t = torch.cat((t[:d], t[2 * d :]))
            out.append(t)
    return [*out, agent.alpha.values()]


def _pair(backbone: object, preset: object, **fields: object) -> tuple[SACAgent, SACAgent]:
    plain, fused = (
        SACAgent(backbone, SPEC, preset, SACConfig(fused=flag, **fields), num_groups=2, seed=3)  # type: ignore[arg-type]
        for flag in (False, True)
    )
    return plain, fused


def _assert_close(a: SACAgent, b: SACAgent) -> None:
    for x, y in zip(_tensors(a), _tensors(b), strict=True):
        torch.testing.assert_close(y, x, **CLOSE)


@pytest.mark.parametrize(
    "case", [*BACKBONE_CASES, ("gnn", DENSE_GNN)], ids=lambda c: f"{getattr(c[0], 'name', c[0])}"
)
def test_fused_update_is_the_plain_update_to_rounding(case: tuple[object, object]) -> None:
    plain, fused = _pair(*case, tau=0.1)  # the shared temperature: stepped inside too
    for step in range(3):
        batch = make_batch(MIXED, seed=step, group=[0, 1] * 4)
        a, b = plain.update(batch).to_floats()[0], fused.update(batch).to_floats()[0]
        for key in a:
            assert b[key] == pytest.approx(a[key], **{"rel": 1e-4, "abs": 2e-5}), key
    _assert_close(plain, fused)
    assert fused.num_updates == plain.num_updates == 3


@pytest.mark.parametrize("alpha_mode", ["auto-shared", "auto-per-group", "fixed"])
def test_fused_update_steps_every_kind_of_temperature(alpha_mode: str) -> None:
    # auto-shared: stepped inside the fused function; the others by their own update
    plain, fused = _pair(LinkMLPBackbone, "default", alpha_mode=alpha_mode)
    for step in range(3):
        batch = make_batch(MIXED, seed=50 + step, group=[0, 1] * 4)
        a, b = plain.update(batch), fused.update(batch)
        if alpha_mode == "fixed":
            assert a.alpha_loss is None and b.alpha_loss is None
        else:
            assert b.alpha_loss is not None and a.alpha_loss is not None
            torch.testing.assert_close(b.alpha_loss, a.alpha_loss, **CLOSE)
    torch.testing.assert_close(fused.alpha.values(), plain.alpha.values(), **CLOSE)
    if alpha_mode != "fixed":
        assert not torch.equal(fused.alpha.values(), torch.full((2,), 1.0))  # it moved
    _assert_close(plain, fused)


@pytest.mark.parametrize(
    "fields",
    [{"max_grad_norm": 0.05}, {"target_update_interval": 2, "tau": 0.2}],
    ids=["clipped", "every-second-target-update"],
)
def test_fused_update_follows_clipping_and_the_target_interval(fields: dict) -> None:
    plain, fused = _pair(LinkMLPBackbone, "default", **fields)
    targets_before = [t.clone() for t in fused.target_critics.state_dict().values()]
    for step in range(3):
        batch = make_batch(MIXED, seed=10 + step)
        plain.update(batch)
        fused.update(batch)
        if step == 0 and "target_update_interval" in fields:  # no target update after update 1
            after = fused.target_critics.state_dict().values()
            for t0, t in zip(targets_before, after, strict=True):
                assert torch.equal(t0, t)
    _assert_close(plain, fused)


@pytest.mark.parametrize("mode", ["heads", "frozen-trunk"])
def test_fused_update_leaves_frozen_parameters_alone(mode: str) -> None:
    plain, fused = _pair(LinkMLPBackbone, "default", tau=0.1)
    for agent in (plain, fused):
        agent.set_finetune_mode(mode)
    frozen = {k: v.clone() for k, v in fused.actor.trunk.state_dict().items()}
    for step in range(2):
        batch = make_batch(MIXED, seed=20 + step)
        plain.update(batch)
        fused.update(batch)
    for key, value in fused.actor.trunk.state_dict().items():
        assert torch.equal(value, frozen[key])
    _assert_close(plain, fused)


def test_fused_state_resumes_on_either_path() -> None:
    batches = [make_batch(MIXED, seed=30 + i) for i in range(4)]
    through = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(fused=True), seed=4)
    for batch in batches:
        through.update(batch)
    for second in (True, False):  # two fused updates, then two on the fused or the plain path
        first = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(fused=True), seed=4)
        for batch in batches[:2]:
            first.update(batch)
        saved = first.state_dict()
        step = saved["critic_optimizer"]["state"][0]["step"]
        assert step.dtype == torch.float32 and float(step) == 2.0  # torch.optim.Adam's layout
        resumed = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(fused=second), seed=99)
        resumed.load_state_dict(saved)
        for batch in batches[2:]:
            resumed.update(batch)
        if second:
            for x, y in zip(_tensors(through), _tensors(resumed), strict=True):
                assert torch.equal(x, y)
        else:
            _assert_close(through, resumed)


def test_a_plain_state_resumes_on_the_fused_path() -> None:
    batches = [make_batch(MIXED, seed=60 + i) for i in range(4)]
    through = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(tau=0.1), seed=4)
    first = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(tau=0.1), seed=4)
    for batch in batches:
        through.update(batch)
    for batch in batches[:2]:
        first.update(batch)
    resumed = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(tau=0.1, fused=True), seed=99)
    resumed.load_state_dict(first.state_dict())  # Adam state made by torch.optim.Adam
    for batch in batches[2:]:
        resumed.update(batch)
    _assert_close(through, resumed)
    # and the fused path keeps each optimiser's own layout of ``step``
    for opt in (resumed.critic_optimizer, resumed.alpha.optimizer):
        step = next(iter(opt.state.values()))["step"]
        assert step.dtype == torch.float32 and step.device.type == "cpu" and float(step) == 4.0


@pytest.mark.parametrize(
    ("backbone", "config"), [(LinkMLPBackbone, "tiny"), ("gnn", DENSE_GNN)], ids=["mlp", "gnn"]
)
def test_compiled_fused_update_is_one_graph_and_equals_eager(
    monkeypatch: pytest.MonkeyPatch, backbone: object, config: object
) -> None:
    # Dynamo capture of torch.func and the in-place optimiser arithmetic as ONE graph
    # (fullgraph: a graph break is an error), with the "aot_eager" backend as in
    # test_update.py (inductor's code generation: `morph.bench train --fused`).
    compile_ = functools.partial(torch.compile, backend="aot_eager", fullgraph=True)
    monkeypatch.setattr(torch, "compile", compile_)
    agents = [
        SACAgent(backbone, SPEC, config, SACConfig(fused=True, compile=flag), seed=6)  # type: ignore[arg-type]
        for flag in (False, True)
    ]
    for step in range(2):
        batch = make_batch(MIXED, seed=40 + step)
        for agent in agents:
            agent.update(batch)
    _assert_close(*agents)


def test_fused_rejects_crossq_networks_with_buffers_and_non_bools() -> None:
    with pytest.raises(ValueError, match="critic_mode='crossq' does not support fused=true"):
        SACConfig(fused=True, critic_mode="crossq")
    with pytest.raises(ValueError, match="fused must be a bool"):
        SACConfig(fused="false")  # type: ignore[arg-type]
    tiny = get_backbone("mlp").presets["tiny"]
    renorm = dataclasses.replace(tiny, critic_layer_norm=False, critic_batch_renorm=True)  # type: ignore[type-var]
    with pytest.raises(ValueError, match="sac.fused needs networks without buffers"):
        SACAgent("mlp", SPEC, renorm, SACConfig(fused=True), seed=0)
