"""Tests of the gnn backbone: the batched chain graph, direction-aware shared message passing."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch_geometric.nn import DenseGraphConv, MessagePassing

from morph.backbones import count_parameters
from morph.backbones.gnn import (
    GRAPH_MODES,
    ChainConv,
    DenseChainConv,
    DenseGatedChainConv,
    GatedChainConv,
    GNNBackbone,
    GNNConfig,
    _node_features,
    chain_graph,
    dense_chain,
)

from .batches import make_batch, make_spec


def test_chain_graph_links_consecutive_real_links_of_each_arm() -> None:
    mask = torch.tensor(
        [
            [True, True, True, False],  # nodes 0, 1, 2
            [True, False, False, False],  # node 3 (no edges)
            [True, False, True, True],  # nodes 4, 5, 6: a padded slot between links 1 and 2
        ]
    )
    row, col, edge_index, edge_dir = chain_graph(mask)
    assert row.tolist() == [0, 0, 0, 1, 2, 2, 2]
    assert col.tolist() == [0, 1, 2, 0, 0, 2, 3]
    down = [(0, 1), (1, 2), (4, 5), (5, 6)]
    expected = down + [(c, p) for p, c in down]
    assert list(map(tuple, edge_index.t().tolist())) == expected
    assert edge_dir.tolist() == [0] * 4 + [1] * 4


def test_chain_graph_of_single_links_has_no_edges() -> None:
    _, _, edge_index, edge_dir = chain_graph(torch.ones(3, 1, dtype=torch.bool))
    assert edge_index.shape == (2, 0) and edge_dir.shape == (0,)


SPARSE = dataclasses.replace(GNNBackbone.presets["smp"], graph="sparse")  # SMP formulation


def test_layer_is_a_message_passing_module_shared_across_rounds() -> None:
    actor = GNNBackbone.build_actor(make_spec(4), SPARSE)
    assert isinstance(actor.trunk.conv, ChainConv)
    assert isinstance(actor.trunk.conv, MessagePassing)
    assert sum(isinstance(m, ChainConv) for m in actor.modules()) == 1
    assert actor.trunk.rounds == SPARSE.rounds


@pytest.mark.parametrize(("conv", "graph"), [(c, g) for c in ("smp", "gated") for g in GRAPH_MODES])
@pytest.mark.parametrize("rounds", [1, 2, 3])
def test_information_travels_one_link_per_round(rounds: int, conv: str, graph: str) -> None:
    """The base link's action depends on tokens up to ``rounds`` links away, and no further."""
    config = dataclasses.replace(GNNBackbone.presets["tiny"], rounds=rounds, conv=conv, graph=graph)
    torch.manual_seed(0)
    actor = GNNBackbone.build_actor(make_spec(6), config).double()
    batch = make_batch([6], 6, seed=1)
    tokens = batch.tokens.clone().requires_grad_(True)
    actor(tokens, batch.mask, batch.globals_)[0][0, 0].backward()
    assert tokens.grad is not None
    reach = tokens.grad[0].abs().sum(dim=-1)  # [N]
    assert (reach[: rounds + 1] > 0).all()
    assert (reach[rounds + 1 :] == 0).all()


@pytest.mark.parametrize(("conv", "graph"), [(c, g) for c in ("smp", "gated") for g in GRAPH_MODES])
def test_auto_rounds_span_each_arm(conv: str, graph: str) -> None:
    """``rounds="auto"``: the base link of an n-link arm sees every link of its arm (n - 1
    rounds); in a batch with longer arms (more rounds run) each arm computes what ``rounds=n-1``
    computes for it alone, actor and critic."""
    tiny = GNNBackbone.presets["tiny"]
    auto = dataclasses.replace(tiny, rounds="auto", conv=conv, graph=graph)
    torch.manual_seed(0)
    actor = GNNBackbone.build_actor(make_spec(7), auto).double()
    batch = make_batch([6, 3, 1], 7, seed=1)
    tokens = batch.tokens.clone().requires_grad_(True)
    mean, _ = actor(tokens, batch.mask, batch.globals_)
    mean[0, 0].backward()
    assert tokens.grad is not None
    reach = tokens.grad[0].abs().sum(dim=-1)  # [N]
    assert (reach[:6] > 0).all()
    for n in (6, 3, 1):  # each arm alone at a fixed rounds = max(n - 1, 1)
        fixed = GNNBackbone.build_actor(
            make_spec(7), dataclasses.replace(auto, rounds=max(n - 1, 1))
        ).double()
        fixed.load_state_dict(actor.state_dict())
        arm = [6, 3, 1].index(n)
        alone = (batch.tokens[arm : arm + 1, :n], batch.mask[arm : arm + 1, :n],
                 batch.globals_[arm : arm + 1])  # fmt: skip
        got, want = actor(*alone)[0], fixed(*alone)[0]
        torch.testing.assert_close(got, want)  # alone, both run max(n - 1, 1) rounds
        torch.testing.assert_close(mean[arm : arm + 1, :n].detach(), want.detach())  # batched
    critic_auto = GNNBackbone.build_critic(make_spec(7), auto).double()
    q = critic_auto(batch.tokens, batch.mask, batch.globals_, batch.actions)  # [3]
    for arm, n in enumerate((6, 3, 1)):
        critic = GNNBackbone.build_critic(
            make_spec(7), dataclasses.replace(auto, rounds=max(n - 1, 1))
        ).double()
        critic.load_state_dict(critic_auto.state_dict())
        sl = slice(arm, arm + 1)
        want_q = critic(batch.tokens[sl, :n], batch.mask[sl, :n], batch.globals_[sl],
                        batch.actions[sl, :n])  # fmt: skip
        torch.testing.assert_close(q[sl], want_q)


def test_auto_rounds_need_shared_rounds() -> None:
    with pytest.raises(ValueError, match="rounds='auto' needs shared_rounds=true"):
        GNNConfig(rounds="auto", shared_rounds=False)


def test_messages_depend_on_direction() -> None:
    """Mirroring an arm's chain (swap parent and child roles) changes the node states."""
    torch.manual_seed(3)
    conv = ChainConv(5).double()
    x = torch.randn(2, 5, dtype=torch.float64)
    forward = torch.tensor([[0, 1], [1, 0]])  # 0 -> 1 down, 1 -> 0 up
    out = conv(x, forward, torch.tensor([0, 1]))
    swapped = conv(x, forward, torch.tensor([1, 0]))
    assert not torch.allclose(out, swapped)


def test_message_uses_the_mlp_of_its_direction() -> None:
    torch.manual_seed(6)
    conv = ChainConv(3).double()
    x_i = torch.randn(4, 3, dtype=torch.float64)  # targets
    x_j = torch.randn(4, 3, dtype=torch.float64)  # sources
    edge_dir = torch.tensor([0, 1, 1, 0])
    pair = torch.cat((x_j, x_i), dim=-1)
    got = conv.message(x_i, x_j, edge_dir)  # [E, 6]
    for e, direction in enumerate(edge_dir.tolist()):
        mlp = conv.from_parent if direction == 0 else conv.from_child
        used, unused = (got[e, :3], got[e, 3:]) if direction == 0 else (got[e, 3:], got[e, :3])
        torch.testing.assert_close(used, mlp(pair[e]))
        assert torch.equal(unused, torch.zeros(3, dtype=torch.float64))


@pytest.mark.parametrize("q_aggregate", ["mean", "sum"])
def test_q_aggregate(q_aggregate: str) -> None:
    config = dataclasses.replace(SPARSE, hidden=8, rounds=2, q_aggregate=q_aggregate)
    torch.manual_seed(4)
    critic = GNNBackbone.build_critic(make_spec(5), config).double()
    batch = make_batch([5, 2], 5, seed=5)
    q = critic(batch.tokens, batch.mask, batch.globals_, batch.actions)
    row, col, edge_index, edge_dir = chain_graph(batch.mask)
    x = torch.cat(
        (
            _node_features(batch.tokens, batch.mask, batch.globals_, row, col),
            batch.actions[row, col].unsqueeze(-1),
        ),
        dim=-1,
    )
    h = critic.trunk(x, edge_index, edge_dir, batch.mask, row)  # [M, H]
    arms = [h[row == b] for b in range(2)]
    if q_aggregate == "mean":
        expected = torch.stack([critic.head(a.mean(0)).squeeze(-1) for a in arms])
    else:
        expected = torch.stack([critic.head(a).sum() for a in arms])
    torch.testing.assert_close(q, expected)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"hidden": 0}, "hidden must be a positive int"),
        ({"rounds": 0}, "rounds must be a positive int or 'auto'"),
        ({"rounds": "all"}, "rounds must be a positive int or 'auto'"),
        ({"head_layers": -1}, "head_layers must be an int >= 0"),
        ({"q_aggregate": "max"}, "q_aggregate must be one of"),
        ({"conv": "gat"}, r"conv must be one of \('smp', 'gated'\)"),
    ],
)
def test_config_is_validated(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GNNConfig(**overrides)  # type: ignore[arg-type]


def test_dense_neighbours_are_the_dense_adjacency() -> None:
    from morph.backbones.gnn import dense_neighbours

    mask = torch.tensor(
        [
            [True, True, True, False],
            [True, False, True, True],
            [False] * 4,
            [True, False, False, False],
        ]
    )
    down, up = dense_chain(mask)
    parent, child = dense_neighbours(mask)
    for index, adjacency in ((parent, down), (child, up)):
        expected = torch.where(adjacency.sum(-1) > 0, adjacency.argmax(-1), -1)  # [B, N]
        assert torch.equal(index, expected)
    assert parent[1].tolist() == [-1, -1, 0, 2] and child[1].tolist() == [2, -1, 3, -1]


def test_dense_adjacency_is_the_chain_graph() -> None:
    mask = torch.tensor([[True, True, True, False], [True, False, False, False],
                         [True, False, True, True]])  # fmt: skip
    down, up = dense_chain(mask)
    row, col, edge_index, edge_dir = chain_graph(mask)
    expected = torch.zeros(3, 4, 4)
    for (src, dst), d in zip(edge_index.t().tolist(), edge_dir.tolist(), strict=True):
        if d == 0:  # parent -> child: the child (target) row reads the parent (source) column
            expected[row[dst], col[dst], col[src]] = 1.0
    torch.testing.assert_close(down, expected)
    torch.testing.assert_close(up, expected.transpose(1, 2))


def test_the_dense_layer_is_torch_geometric_and_shared_across_rounds() -> None:
    dense = dataclasses.replace(GNNBackbone.presets["smp"], graph="dense")
    actor = GNNBackbone.build_actor(make_spec(4), dense)
    assert isinstance(actor.trunk.conv, DenseChainConv)
    assert sum(isinstance(m, DenseGraphConv) for m in actor.modules()) == 2  # one per direction
    assert sum(isinstance(m, DenseChainConv) for m in actor.modules()) == 1


def _copy_sparse_into_dense(sparse: torch.nn.Module, dense: torch.nn.Module) -> None:
    """Give the dense model the sparse one's function: the same embedding, heads and GRU; each
    direction's first message layer ``W [h_src, h_tgt] + b`` split into ``W_rel h_src + b`` and
    ``W_root h_tgt``."""
    dense.load_state_dict(
        {k: v for k, v in sparse.state_dict().items() if not k.startswith("trunk.conv.from_")},
        strict=False,
    )
    conv_s, conv_d = sparse.trunk.conv, dense.trunk.conv
    with torch.no_grad():
        for mlp, first, last in ((conv_s.from_parent, conv_d.parent_in, conv_d.parent_out),
                                 (conv_s.from_child, conv_d.child_in, conv_d.child_out)):  # fmt: skip
            hidden = last.in_features
            first.lin_rel.weight.copy_(mlp[0].weight[:, :hidden])
            first.lin_rel.bias.copy_(mlp[0].bias)
            first.lin_root.weight.copy_(mlp[0].weight[:, hidden:])
            last.weight.copy_(mlp[2].weight)
            last.bias.copy_(mlp[2].bias)


@pytest.mark.parametrize("conv", ["smp", "gated"])
@pytest.mark.parametrize("q_aggregate", ["mean", "sum"])
def test_dense_and_sparse_compute_the_same_function(q_aggregate: str, conv: str) -> None:
    spec = make_spec(5)
    base = dataclasses.replace(
        GNNBackbone.presets["tiny"], rounds=3, q_aggregate=q_aggregate, conv=conv
    )
    batch = make_batch([1, 3, 5, 2], 5, seed=4)
    mask = batch.mask.clone()
    mask[2] = torch.tensor([True, False, True, True, False])  # a gap between real links
    for build in (GNNBackbone.build_actor, GNNBackbone.build_critic):
        torch.manual_seed(0)
        sparse = build(spec, dataclasses.replace(base, graph="sparse")).double()
        dense = build(spec, dataclasses.replace(base, graph="dense")).double()
        if conv == "smp":
            _copy_sparse_into_dense(sparse, dense)
        else:  # the same parameters, by name
            dense.load_state_dict(sparse.state_dict())
        args = (batch.tokens, mask, batch.globals_)
        if build is GNNBackbone.build_critic:
            args = (*args, batch.actions)
        out_s, out_d = sparse(*args), dense(*args)
        for a, b in zip(out_s if isinstance(out_s, tuple) else (out_s,),
                        out_d if isinstance(out_d, tuple) else (out_d,), strict=True):  # fmt: skip
            torch.testing.assert_close(b, a, rtol=1e-10, atol=1e-10)


def test_the_default_layer_is_a_gated_graph_network_in_the_padded_layout() -> None:
    default = GNNBackbone.presets["default"]
    assert default.static_shapes  # so morph.train compiles it (tests/train/test_train.py)
    actor = GNNBackbone.build_actor(make_spec(4), default)
    assert isinstance(actor.trunk.conv, DenseGatedChainConv)
    assert sum(isinstance(m, DenseGatedChainConv) for m in actor.modules()) == 1
    # its sparse formulation, a torch-geometric MessagePassing layer with the same parameters
    sparse = GNNBackbone.build_actor(make_spec(4), dataclasses.replace(default, graph="sparse"))
    assert isinstance(sparse.trunk.conv, GatedChainConv)
    assert isinstance(sparse.trunk.conv, MessagePassing)
    assert not dataclasses.replace(default, graph="sparse").static_shapes
    assert not dataclasses.replace(default, q_aggregate="sum").static_shapes
    assert [n for n, _ in sparse.named_parameters()] == [n for n, _ in actor.named_parameters()]


def test_gated_round_is_parent_and_child_messages_then_a_gru_cell() -> None:
    """Against a per-node loop: message = W_down h_parent + W_up h_child, state = GRUCell."""
    torch.manual_seed(7)
    hidden = 4
    conv = GatedChainConv(hidden).double()
    mask = torch.tensor([[True, True, True, False], [True, False, False, False],
                         [True, False, True, True]])  # fmt: skip
    row, col, edge_index, edge_dir = chain_graph(mask)
    x = torch.randn(row.numel(), hidden, dtype=torch.float64)  # [M, H]
    got = conv(x, edge_index, edge_dir)
    w_down, w_up = conv.lift.weight.split(hidden)  # [H, H] each
    for k in range(row.numel()):
        message = torch.zeros(hidden, dtype=torch.float64)
        same_arm = [j for j in range(row.numel()) if row[j] == row[k]]
        if k - 1 in same_arm:  # its parent
            message += w_down @ x[k - 1]
        if k + 1 in same_arm:  # its child
            message += w_up @ x[k + 1]
        expected = conv.update_cell(message[None], x[k][None])[0]
        torch.testing.assert_close(got[k], expected)


@pytest.mark.parametrize(("conv", "graph"), [(c, g) for c in ("smp", "gated") for g in GRAPH_MODES])
def test_unshared_rounds_have_a_layer_each(conv: str, graph: str) -> None:
    base = dataclasses.replace(GNNBackbone.presets["tiny"], rounds=3, conv=conv, graph=graph)
    shared = GNNBackbone.build_actor(make_spec(4), base)
    unshared = GNNBackbone.build_actor(make_spec(4), dataclasses.replace(base, shared_rounds=False))
    assert unshared.trunk.conv is None and len(unshared.trunk.convs) == 3
    layer = sum(p.numel() for p in shared.trunk.conv.parameters())
    assert count_parameters(unshared) == count_parameters(shared) + 2 * layer
    rounds = {id(m) for m in unshared.trunk.convs}
    assert len(rounds) == 3  # three distinct layers


def test_shared_rounds_is_validated() -> None:
    with pytest.raises(ValueError, match="shared_rounds must be a bool"):
        GNNConfig(shared_rounds="no")  # type: ignore[arg-type]
