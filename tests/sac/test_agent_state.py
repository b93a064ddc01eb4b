"""SACAgent state: exact resume in memory and through weights_only serialisation."""

from __future__ import annotations

import dataclasses
import io

import pytest
import torch

from morph.sac import SACAgent, SACConfig

from .helpers import SPEC, FixedQBackbone, LinkMLPBackbone, make_batch

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]


def _through_bytes(state: dict) -> dict:
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, map_location="cpu", weights_only=True)


def _assert_same_agents(a: SACAgent, b: SACAgent) -> None:
    for ma, mb in (
        (a.actor, b.actor),
        (a.critics, b.critics),
        (a.target_critics, b.target_critics),
    ):
        for (name, pa), pb in zip(ma.state_dict().items(), mb.state_dict().values(), strict=True):
            assert torch.equal(pa, pb), name
    assert torch.equal(a.alpha.values(), b.alpha.values())
    assert a.num_updates == b.num_updates


@pytest.mark.parametrize("alpha_mode", ["auto-shared", "auto-per-group", "fixed"])
def test_round_trip_gives_identical_actions_and_next_update(backbone_case, alpha_mode):
    backbone, preset = backbone_case
    config = SACConfig(alpha_mode=alpha_mode)
    agent = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=1)
    train = make_batch(MIXED, seed=0, group=[0, 1] * 4)
    for _ in range(2):  # non-trivial optimiser moments, alpha and counter
        agent.update(train)
    state = _through_bytes(agent.state_dict())
    fresh = SACAgent(backbone, SPEC, preset, config, num_groups=2, seed=99)
    fresh.load_state_dict(state)
    _assert_same_agents(agent, fresh)

    obs = make_batch(MIXED, seed=1)
    for deterministic in (True, False):  # stochastic: the sampling generator came along
        a = agent.act(obs.tokens, obs.mask, obs.globals, deterministic=deterministic)
        b = fresh.act(obs.tokens, obs.mask, obs.globals, deterministic=deterministic)
        assert torch.equal(a, b)
    sa, sb = agent.update(train).to_floats(), fresh.update(train).to_floats()
    assert sa == sb
    _assert_same_agents(agent, fresh)


def test_in_memory_round_trip_does_not_share_optimiser_state():
    agent = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(), seed=2)
    batch = make_batch(MIXED, seed=2)
    agent.update(batch)
    fresh = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(), seed=3)
    fresh.load_state_dict(agent.state_dict())
    agent.update(batch)
    fresh.update(batch)  # would differ if the Adam moments were shared and stepped twice
    _assert_same_agents(agent, fresh)


def test_finetune_mode_survives_the_round_trip():
    agent = SACAgent(LinkMLPBackbone, SPEC, seed=4)
    agent.set_finetune_mode("heads")
    agent.update(make_batch(MIXED, seed=4))
    fresh = SACAgent(LinkMLPBackbone, SPEC, seed=5)
    fresh.load_state_dict(_through_bytes(agent.state_dict()))
    assert fresh.finetune_mode == "heads"
    assert not any(p.requires_grad for p in fresh.actor.trunk.parameters())


def test_from_state_dict_rebuilds_the_agent(backbone_case):
    backbone, preset = backbone_case
    agent = SACAgent(backbone, SPEC, preset, SACConfig(gamma=0.95), seed=6)
    agent.update(make_batch(MIXED, seed=6))
    state = _through_bytes(agent.state_dict())
    rebuilt = SACAgent.from_state_dict(
        state, backbone=None if isinstance(backbone, str) else backbone
    )
    _assert_same_agents(agent, rebuilt)
    assert rebuilt.config == agent.config and rebuilt.backbone_config == agent.backbone_config


def test_load_weights_keeps_the_new_optimisers_and_temperature():
    pre = SACAgent(LinkMLPBackbone, SPEC, seed=7)
    for _ in range(3):
        pre.update(make_batch(MIXED, seed=7))
    ft = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(init_alpha=0.1, actor_lr=1e-5), seed=8)
    ft.load_weights(pre.state_dict())
    for pa, pb in zip(pre.actor.parameters(), ft.actor.parameters(), strict=True):
        assert torch.equal(pa, pb)
    assert ft.num_updates == 0 and ft.alpha.values().item() == pytest.approx(0.1)
    assert ft.actor_optimizer.param_groups[0]["lr"] == 1e-5


def test_load_weights_across_n_max(backbone_case):
    backbone, preset = backbone_case
    small = SACAgent(backbone, SPEC, preset, seed=10)
    wide_spec = dataclasses.replace(SPEC, n_max=SPEC.n_max + 2)
    wide = SACAgent(backbone, wide_spec, preset, seed=11)
    if backbone == "mlp":  # the flat MLP's weights depend on n_max
        with pytest.raises(ValueError, match="does not fit this agent"):
            wide.load_weights(small.state_dict())
        return
    wide.load_weights(small.state_dict())
    obs = make_batch(MIXED, seed=12)
    pad = torch.zeros(len(MIXED), 2, dtype=torch.bool)
    wide_obs = (
        torch.cat((obs.tokens, torch.zeros(len(MIXED), 2, obs.tokens.shape[2])), 1),
        torch.cat((obs.mask, pad), 1),
        obs.globals,
    )
    a_small = small.act(obs.tokens, obs.mask, obs.globals, deterministic=True)
    a_wide = wide.act(*wide_obs, deterministic=True)
    torch.testing.assert_close(a_wide[:, : SPEC.n_max], a_small, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="spec"):
        wide.load_state_dict(small.state_dict())  # an exact resume needs the same spec


def test_incompatible_states_are_refused_with_clear_errors():
    agent = SACAgent(LinkMLPBackbone, SPEC, seed=9)
    state = agent.state_dict()
    with pytest.raises(ValueError, match="backbone 'test-linkmlp'.*'test-fixedq'"):
        SACAgent(FixedQBackbone, SPEC).load_state_dict(state)
    with pytest.raises(ValueError, match="backbone config"):
        SACAgent(LinkMLPBackbone, SPEC, "tiny").load_state_dict(state)
    with pytest.raises(ValueError, match="alpha_mode"):
        SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(alpha_mode="fixed")).load_state_dict(state)
    with pytest.raises(ValueError, match="num_groups"):
        SACAgent(LinkMLPBackbone, SPEC, num_groups=3).load_state_dict(state)


def test_checkpoint_from_before_critic_layer_norm_loads_as_a_plain_critic():
    from morph.backbones import get_backbone

    mlp = get_backbone("mlp")
    plain = dataclasses.replace(mlp.presets["tiny"], critic_layer_norm=False)
    agent = SACAgent(mlp, SPEC, plain, SACConfig(), num_groups=1)
    state = _through_bytes(agent.state_dict())
    del state["backbone_config"]["critic_layer_norm"]  # as written before the field existed
    rebuilt = SACAgent.from_state_dict(state)
    assert rebuilt.backbone_config.critic_layer_norm is False
    _assert_same_agents(agent, rebuilt)


def test_a_gnn_state_from_before_the_graph_field_loads() -> None:
    agent = SACAgent("gnn", SPEC, "tiny", seed=0)
    saved = agent.state_dict()
    saved["backbone_config"] = {k: v for k, v in saved["backbone_config"].items() if k != "graph"}
    restored = SACAgent.from_state_dict(saved)  # the old message passing: graph="sparse"
    assert restored.backbone_config.graph == "sparse"


@pytest.mark.parametrize(("saved_graph", "graph"), [("sparse", "dense"), ("dense", "sparse")])
def test_a_gnn_state_loads_across_graph_modes(saved_graph: str, graph: str) -> None:
    """``graph`` is an execution field: the same function and parameters, so a checkpoint of
    either graph resumes and fine-tunes in the other; a real difference is still refused."""
    from morph.backbones import get_backbone

    tiny = dataclasses.replace(get_backbone("gnn").presets["tiny"], conv="gated")
    saved_agent = SACAgent("gnn", SPEC, dataclasses.replace(tiny, graph=saved_graph), seed=0)
    saved = _through_bytes(saved_agent.state_dict())
    agent = SACAgent("gnn", SPEC, dataclasses.replace(tiny, graph=graph), seed=1)
    agent.load_state_dict(saved)
    batch = make_batch([1, 2, 3, 4])
    with torch.no_grad():
        torch.testing.assert_close(
            agent.actor(batch.tokens, batch.mask, batch.globals),
            saved_agent.actor(batch.tokens, batch.mask, batch.globals),
        )
    fresh = SACAgent("gnn", SPEC, dataclasses.replace(tiny, graph=graph), seed=1)
    fresh.load_weights(saved)
    for mine, theirs in zip(fresh.actor.parameters(), saved_agent.actor.parameters(), strict=True):
        assert torch.equal(mine, theirs)
    wider = SACAgent("gnn", SPEC, dataclasses.replace(tiny, graph=graph, hidden=16), seed=1)
    with pytest.raises(ValueError, match="backbone config"):
        wider.load_weights(saved)
    # the smp layer's two forms have different parameters: refused with the config named
    smp = dataclasses.replace(tiny, conv="smp")
    smp_saved = SACAgent("gnn", SPEC, dataclasses.replace(smp, graph=saved_graph)).state_dict()
    with pytest.raises(ValueError, match="backbone config"):
        SACAgent("gnn", SPEC, dataclasses.replace(smp, graph=graph)).load_weights(smp_saved)
