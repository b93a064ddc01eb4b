"""``gnn``: message passing over the arm's chain graph (SMP-style shared weights), torch-geometric.

Graph: one node per *real* link (``mask.nonzero()``, so padded slots never become nodes), edges
between consecutive real links of the same arm in both directions, built for the whole padded batch
at once (:func:`chain_graph`). The rows of the batch are disjoint graphs: torch-geometric's batching
(a flat node set, one ``edge_index``, a ``batch`` vector of row ids).

Node features: ``[token, globals, (i / n, 1 / n)]`` with ``i`` the 1-based link index and ``n`` the
link count (:func:`morph.backbones.layers.link_position_features`), so each node knows where it
sits; the critic appends the node's action. A linear layer with ReLU embeds them, then
``rounds`` rounds of one message-passing layer with the *same* weights each round (``conv``):

* ``"gated"`` (the default preset, which runs it dense: :class:`DenseGatedChainConv`):
  :class:`GatedChainConv`, a gated graph network with one
  weight matrix per direction; a node's message is its parent's state through ``W_down`` plus
  its child's through ``W_up``, and a GRU cell updates its state from it.
* ``"smp"`` (preset ``smp``): :class:`ChainConv`, SMP-style; a node receives one message from
  its parent and one from its child, from separate MLPs per direction over ``[source, target]``,
  and a GRU cell updates its state from the pair. About twice the arithmetic per round.

Information travels ``rounds`` links per forward pass; the goal is in every token, so each node
sees it directly. ``rounds="auto"`` gives each arm of ``n`` links ``n - 1`` rounds, so that every
link hears from every other, on any arm (the batch's longest arm sets how many rounds run, the
padded width under ``graph="dense"``; an arm's states stop changing after its own).

Actor: an MLP head per node gives ``(mean, log_std)``, scattered back into ``[B, N]``. Critic,
``q_aggregate``: ``"mean"`` pools the node states per arm (``global_mean_pool``) and an MLP maps the
pooled state to Q; ``"sum"`` applies an MLP per node and sums the per-node values per arm.

``trunk`` is the embedding plus the shared message-passing layer (:class:`ChainEncoder`).

That is ``graph="sparse"``, the field's default (the formulation of checkpoints from before the
dense one existed). ``graph="dense"``, the ``default`` preset's, computes the same function in the
padded ``[B, N, H]`` layout instead (:func:`dense_chain`, :class:`DenseChainEncoder`), over
``[B, N, N]`` parent and child adjacencies, padded slots zeroed: for ``conv="smp"`` through
torch-geometric's ``DenseGraphConv`` (:class:`DenseChainConv`), for ``conv="gated"`` by
gathering each slot's parent and child (:func:`dense_neighbours`, :class:`DenseGatedChainConv`). Its shapes are static (no
``nonzero``), so ``torch.compile`` takes the whole update as one graph (``morph.train``
compiles it by default, as it does the ``gru``'s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Literal

import torch
import torch.nn.functional as F
from torch import nn
from torch_geometric.nn import DenseGraphConv, MessagePassing, global_mean_pool
from torch_geometric.utils import scatter

from morph.backbones.base import BackboneSpec, check_config, check_inputs, check_positive
from morph.backbones.layers import (
    POSITION_DIM,
    Q_AGGREGATES,
    check_critic_norm,
    gru_step,
    link_position_features,
    make_mlp,
    mask_links,
)


@dataclass(frozen=True)
class GNNConfig:
    """Hyper-parameters of the ``gnn`` backbone."""

    hidden: int = 64
    """Node state size (embedding, messages, GRU update, heads)."""
    rounds: int | Literal["auto"] = 3
    """Rounds of message passing, all with the same weights; or ``"auto"``: as many rounds as each
    arm needs for every link's state to reach every other link (``n - 1`` for an arm of ``n``
    links, at least 1), so the receptive field spans any arm, including arms longer than any
    trained on (an arm's states stop changing after its own rounds: the output does not depend on
    the padding). Its time grows with the batch's longest arm (with the padded width under
    ``graph="dense"``, whose shapes stay static). Needs ``shared_rounds``."""
    head_layers: int = 1
    """Hidden layers of the output MLPs (actor per node; critic on the pooled state or per node)."""
    q_aggregate: str = "mean"
    """``"mean"``: mean-pool node states, then an MLP to Q; ``"sum"``: per-node Q values, summed."""
    conv: str = "smp"
    """The message-passing layer (:data:`CONVS`). ``"smp"``: :class:`ChainConv`, SMP-style, a
    one-hidden-layer MLP over ``[source, target]`` per direction and a GRU update (15 H^2
    multiply-adds per link and round). ``"gated"``: :class:`GatedChainConv`, a gated graph
    network (Li et al., 2016) with one weight matrix per direction: linear messages from the
    parent and the child, summed, then a GRU update (8 H^2 per link and round)."""
    shared_rounds: bool = True
    """One message-passing layer for every round (SMP's weight sharing: rounds cost time, not
    parameters), or, with ``False``, a layer of its own per round (``rounds`` times the layer's
    parameters at the same arithmetic; a way to match another backbone's parameter count)."""
    graph: str = "sparse"
    """How the chain is executed (:data:`GRAPH_MODES`): ``"sparse"`` builds the SMP-style flat
    graph of real links (:func:`chain_graph`) and runs the ``conv`` layer on it; ``"dense"`` keeps the
    padded ``[B, N, H]`` layout and passes messages with torch-geometric's
    :class:`~torch_geometric.nn.DenseGraphConv` over ``[B, N, N]`` parent and child adjacencies
    (:func:`dense_chain`). Both compute the same function, for either ``conv``
    (``tests/backbones/test_gnn.py``). Sparse computes real
    links only; dense computes every slot, with static shapes in the actor and the
    ``q_aggregate="mean"`` critic (no ``nonzero``: no host synchronisation, no graph break under
    ``torch.compile``; the ``"sum"`` critic selects the real links). The ``default`` preset
    runs dense; sparse is the reference formulation (SMP's flat graph; the ``smp`` preset's), which
    ``morph.train`` runs eager: its data-dependent shapes break a compiled graph and recompile it
    as a batch's link counts change. Their update times are in ``docs/benchmarks.md``."""
    critic_layer_norm: bool = True
    """``LayerNorm`` after every hidden ``Linear`` of the critic's Q MLP (see
    :attr:`morph.backbones.mlp.MLPConfig.critic_layer_norm` for why it is on by default)."""
    critic_batch_renorm: bool = False
    """Batch renormalisation instead, after every hidden ``Linear`` of the critic's Q MLP: the
    critics of CrossQ (``sac.critic_mode="crossq"``), which needs it (and
    ``critic_layer_norm=false``)."""

    @property
    def execution_fields(self) -> tuple[str, ...]:
        """Fields that change how the networks compute, never their function or their
        parameters, so weights load across them (:func:`morph.sac.state.check_compatible`):
        ``graph`` for the gated layer, whose two forms share every parameter (the ``smp`` layer's
        dense form splits its first message layer into ``DenseGraphConv``'s two)."""
        return ("graph",) if self.conv == "gated" else ()

    @property
    def static_shapes(self) -> bool:
        """Whether the networks' tensor shapes depend only on the batch's padded shape: dense,
        with the mean-pooled critic (the sparse graph and the ``"sum"`` critic select the real
        links). ``morph.train`` compiles only such a ``gnn`` by default."""
        return self.graph == "dense" and self.q_aggregate == "mean"

    def __post_init__(self) -> None:
        check_positive(hidden=self.hidden)
        if self.rounds != AUTO_ROUNDS:
            if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
                raise ValueError(
                    f"rounds must be a positive int or {AUTO_ROUNDS!r}; got {self.rounds!r}"
                )
        check_critic_norm(self)
        if isinstance(self.head_layers, bool) or not isinstance(self.head_layers, int):
            raise ValueError(f"head_layers must be an int >= 0; got {self.head_layers!r}")
        if self.head_layers < 0:
            raise ValueError(f"head_layers must be an int >= 0; got {self.head_layers!r}")
        if self.q_aggregate not in Q_AGGREGATES:
            raise ValueError(f"q_aggregate must be one of {Q_AGGREGATES}; got {self.q_aggregate!r}")
        if not isinstance(self.shared_rounds, bool):
            raise ValueError(f"shared_rounds must be a bool; got {self.shared_rounds!r}")
        if self.rounds == AUTO_ROUNDS and not self.shared_rounds:
            raise ValueError(
                f"rounds={AUTO_ROUNDS!r} needs shared_rounds=true (the number of rounds, and so of "
                "per-round layers, depends on the arm)"
            )
        if self.conv not in CONVS:
            raise ValueError(f"conv must be one of {CONVS}; got {self.conv!r}")
        if self.graph not in GRAPH_MODES:
            raise ValueError(f"graph must be one of {GRAPH_MODES}; got {self.graph!r}")


AUTO_ROUNDS = "auto"
"""The :attr:`GNNConfig.rounds` value that spans each arm (``n - 1`` rounds for ``n`` links)."""

CONVS: tuple[str, ...] = ("smp", "gated")
"""Accepted values of :attr:`GNNConfig.conv`."""

GRAPH_MODES: tuple[str, ...] = ("sparse", "dense")
"""Accepted values of :attr:`GNNConfig.graph`."""


def chain_graph(
    mask: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The batch's chain graphs over real links, vectorised.

    Args:
        mask: ``[B, N]`` bool, True = real link.

    Returns:
        ``(row [M], col [M], edge_index [2, E], edge_dir [E])``: the row and link slot of each of
        the ``M`` real links (node ``k`` is link ``col[k]`` of arm ``row[k]``, in row-major order);
        the directed edges, first every parent -> child edge then the reverse ones; and each edge's
        direction (0 = parent -> child, 1 = child -> parent). Consecutive real links of a row are
        parent and child even if padded slots sit between them.
    """
    row, col = mask.nonzero(as_tuple=True)  # [M], [M] row-major
    same_arm = row[1:] == row[:-1]  # [M - 1]
    parent = same_arm.nonzero(as_tuple=True)[0]  # [E / 2]
    child = parent + 1  # [E / 2]
    edge_index = torch.stack(
        (torch.cat((parent, child)), torch.cat((child, parent)))
    )  # [2, E] (source, target)
    edge_dir = torch.cat((torch.zeros_like(parent), torch.ones_like(parent)))  # [E]
    return row, col, edge_index, edge_dir


class ChainConv(MessagePassing):
    """One round of direction-aware message passing on a chain, with a GRU node update.

    A node's incoming messages are ``[from its parent, from its child]`` (zeros where there is
    none), each from its own MLP over ``[source state, target state]``; the node's new state is
    ``GRUCell(messages, state)`` (computed by :func:`~morph.backbones.layers.gru_step`, which has
    vmap batching rules).

    Args:
        hidden: node state size.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__(aggr="sum")
        self.from_parent = make_mlp(2 * hidden, hidden, 1, hidden)
        self.from_child = make_mlp(2 * hidden, hidden, 1, hidden)
        self.update_cell = nn.GRUCell(2 * hidden, hidden)

    def forward(
        self, x: torch.Tensor, edge_index: torch.Tensor, edge_dir: torch.Tensor
    ) -> torch.Tensor:
        """New node states ``[M, H]`` from states ``x [M, H]``."""
        messages = self.propagate(edge_index, x=x, edge_dir=edge_dir)  # [M, 2H]
        gates = F.linear(messages, self.update_cell.weight_ih, self.update_cell.bias_ih)  # [M, 3H]
        x_rz, x_n = gates.split((2 * x.shape[-1], x.shape[-1]), dim=-1)
        return gru_step(self.update_cell, x_rz, x_n, x)  # = self.update_cell(messages, x)

    def message(self, x_i: torch.Tensor, x_j: torch.Tensor, edge_dir: torch.Tensor) -> torch.Tensor:
        """Message to target ``i`` from source ``j``: ``[E, 2H]``, one half zero by direction.

        Each direction's MLP runs on that direction's edges only.
        """
        pair = torch.cat((x_j, x_i), dim=-1)  # [E, 2H]
        hidden = x_i.shape[-1]
        down = (edge_dir == 0).nonzero(as_tuple=True)[0]  # [E_down] parent -> child
        up = (edge_dir != 0).nonzero(as_tuple=True)[0]  # [E_up] child -> parent
        out = pair.new_zeros(pair.shape[0], 2 * hidden)  # [E, 2H]
        out = out.index_put((down,), F.pad(self.from_parent(pair[down]), (0, hidden)))
        return out.index_put((up,), F.pad(self.from_child(pair[up]), (hidden, 0)))


class GatedChainConv(MessagePassing):
    """One round of a gated graph network on a chain, direction-aware.

    Each node's state is lifted once per direction (``[W_down h; W_up h]``, one ``[2H, H]``
    product per node, before any gather); a node receives its parent's ``W_down`` half and its
    child's ``W_up`` half, summed, and its new state is ``GRUCell(message, state)``.

    Args:
        hidden: node state size.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__(aggr="sum")
        self.lift = nn.Linear(hidden, 2 * hidden, bias=False)
        self.update_cell = nn.GRUCell(hidden, hidden)

    def forward(
        self, x: torch.Tensor, edge_index: torch.Tensor, edge_dir: torch.Tensor
    ) -> torch.Tensor:
        """New node states ``[M, H]`` from states ``x [M, H]``."""
        lifted = self.lift(x)  # [M, 2H]: (down half, up half)
        messages = self.propagate(edge_index, lifted=lifted, edge_dir=edge_dir)  # [M, H]
        gates = F.linear(messages, self.update_cell.weight_ih, self.update_cell.bias_ih)  # [M, 3H]
        x_rz, x_n = gates.split((2 * x.shape[-1], x.shape[-1]), dim=-1)
        return gru_step(self.update_cell, x_rz, x_n, x)  # = self.update_cell(messages, x)

    def message(self, lifted_j: torch.Tensor, edge_dir: torch.Tensor) -> torch.Tensor:
        """Message from source ``j``: its ``W_down`` half on parent -> child edges, else its
        ``W_up`` half; ``[E, H]``."""
        down, up = lifted_j.chunk(2, dim=-1)  # [E, H] each
        return torch.where((edge_dir == 0).unsqueeze(-1), down, up)


def _fixed(rounds: int | Literal["auto"]) -> int:
    """``rounds`` as the number of per-round layers (``shared_rounds=false``)."""
    if isinstance(rounds, bool) or not isinstance(rounds, int):
        raise ValueError(f"a layer per round needs a fixed number of rounds; got {rounds!r}")
    return rounds


class _Rounds(nn.Module):
    """What both encoders share: the node embedding, and their layer per round, one shared
    ``conv`` or the ``convs`` (``layer(hidden)`` each)."""

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        rounds: int | Literal["auto"],
        layer: Callable[[int], nn.Module],
        shared: bool,
    ) -> None:
        super().__init__()
        self.embed = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU())
        self.conv: nn.Module | None = layer(hidden) if shared else None
        self.convs: nn.ModuleList | None = (
            None if shared else nn.ModuleList(layer(hidden) for _ in range(_fixed(rounds)))
        )
        self.rounds = rounds

    def round_layers(self, auto: int) -> list[nn.Module]:
        """The layer of each round: the shared ``conv`` ``rounds`` times (``auto`` times under
        ``rounds="auto"``), or the ``convs``."""
        if self.convs is not None:
            return list(self.convs)
        assert self.conv is not None
        return [self.conv] * (auto if self.rounds == AUTO_ROUNDS else _fixed(self.rounds))

    def arm_rounds(self, mask: torch.Tensor) -> torch.Tensor | None:
        """``[B]`` rounds each arm takes under ``rounds="auto"`` (``n - 1``, at least 1); None
        for a fixed number of rounds (every arm takes them all)."""
        if self.rounds != AUTO_ROUNDS:
            return None
        return (mask.sum(dim=-1) - 1).clamp(min=1)  # [B]


class ChainEncoder(_Rounds):
    """Embed node features, then ``rounds`` rounds of one shared :class:`ChainConv` (``conv="smp"``)
    or :class:`GatedChainConv` (``conv="gated"``).

    Args:
        in_dim: node features.
        hidden: node state size.
        rounds: rounds of message passing, or ``"auto"`` (:attr:`GNNConfig.rounds`).
        conv: :data:`CONVS` entry.
        shared: one layer for every round (``conv``), or one per round (``convs``).
    """

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        rounds: int | Literal["auto"],
        conv: str = "smp",
        shared: bool = True,
    ) -> None:
        super().__init__(
            in_dim, hidden, rounds, GatedChainConv if conv == "gated" else ChainConv, shared
        )

    def forward(
        self,
        x: torch.Tensor,
        edge_index: torch.Tensor,
        edge_dir: torch.Tensor,
        mask: torch.Tensor,
        row: torch.Tensor,
    ) -> torch.Tensor:
        """Node states ``[M, H]`` from node features ``x [M, in_dim]`` of the real links of
        ``mask [B, N]`` (node ``m`` in arm ``row[m]``)."""
        h = self.embed(x)  # [M, H]
        per_arm = self.arm_rounds(mask)  # [B] or None
        node_rounds = None if per_arm is None else per_arm[row].unsqueeze(-1)  # [M, 1]
        # The longest arm's rounds, not the padded width's: the graph's nonzero has synchronised
        # already, and padding for test arms longer than any trained on costs nothing here.
        longest = 1 if per_arm is None or per_arm.numel() == 0 else int(per_arm.max())
        for r, conv in enumerate(self.round_layers(longest)):
            new = conv(h, edge_index, edge_dir)  # [M, H]
            h = new if node_rounds is None else torch.where(node_rounds > r, new, h)
        return h


def _node_features(
    tokens: torch.Tensor,
    mask: torch.Tensor,
    globals_: torch.Tensor,
    row: torch.Tensor,
    col: torch.Tensor,
) -> torch.Tensor:
    """``[M, F + G + 2]``: token, the arm's globals and the link's position, per real link."""
    position = link_position_features(mask, tokens.dtype)  # [B, N, 2]
    return torch.cat((tokens[row, col], globals_[row], position[row, col]), dim=-1)


def dense_neighbours(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each slot's parent and child slot in the padded layout, as gather indices.

    Args:
        mask: ``[B, N]`` bool, True = real link.

    Returns:
        ``(parent [B, N], child [B, N])`` long: the slot of the previous and of the next real link
        of the row (padded slots between them skipped, as in :func:`dense_chain`), ``-1`` where
        a slot has none or is itself padded.
    """
    n = mask.shape[1]
    slots = torch.arange(n, device=mask.device).expand_as(mask)  # [B, N]
    last_real = torch.cummax(torch.where(mask, slots, -1), dim=1).values  # [B, N] <= i
    parent = F.pad(last_real[:, :-1], (1, 0), value=-1)  # [B, N] last real slot < i
    first_real = torch.where(mask, slots, n).flip(1).cummin(dim=1).values.flip(1)  # >= i
    child = F.pad(first_real[:, 1:], (0, 1), value=n)  # [B, N] first real slot > i
    none = torch.full_like(parent, -1)
    parent = torch.where(mask & (parent >= 0), parent, none)
    child = torch.where(mask & (child < n), child, none)
    return parent, child


def _gather_slots(h: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``h[b, index[b, i]]`` per slot, 0 where ``index`` is ``-1``: ``[B, N, H]``."""
    found = (index >= 0).unsqueeze(-1)  # [B, N, 1]
    picked = torch.gather(h, 1, index.clamp(min=0).unsqueeze(-1).expand_as(h))  # [B, N, H]
    return torch.where(found, picked, picked.new_zeros(()))


def dense_chain(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The batch's chain adjacencies in the padded layout.

    Args:
        mask: ``[B, N]`` bool, True = real link.

    Returns:
        ``(down [B, N, N], up [B, N, N])`` float: ``down[b, i, j] = 1`` when real link ``j`` is
        the parent of real link ``i`` (the previous real link of the row, even with padded slots
        between them), so ``down @ h`` gives each link its parent's state; ``up`` is its
        transpose (each link's child). Padded slots have no edges.
    """
    parent, _ = dense_neighbours(mask)  # [B, N], -1 where none
    down = F.one_hot(parent.clamp(min=0), mask.shape[1]).to(torch.get_default_dtype())  # [B, N, N]
    down = down * (parent >= 0).unsqueeze(-1)
    return down, down.transpose(1, 2)


class DenseChainConv(nn.Module):
    """:class:`ChainConv` in the padded layout: the same messages and GRU update, dense.

    A direction's message to link ``i`` from its neighbour ``j`` is ``W2 relu(W_rel h_j +
    W_root h_i + b)`` (a one-hidden-layer MLP over ``[h_j, h_i]``, whose first layer is a
    :class:`~torch_geometric.nn.DenseGraphConv` over that direction's adjacency), zero where there
    is no such neighbour; the new state is ``GRUCell([from parent, from child], h)``.

    Args:
        hidden: node state size.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.parent_in = DenseGraphConv(hidden, hidden)
        self.parent_out = nn.Linear(hidden, hidden)
        self.child_in = DenseGraphConv(hidden, hidden)
        self.child_out = nn.Linear(hidden, hidden)
        self.update_cell = nn.GRUCell(2 * hidden, hidden)

    def forward(
        self, h: torch.Tensor, down: torch.Tensor, up: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """New states ``[B, N, H]`` (0 at padded slots) from ``h [B, N, H]``."""
        has_parent = down.sum(-1, keepdim=True)  # [B, N, 1] 1 where a parent exists
        has_child = up.sum(-1, keepdim=True)  # [B, N, 1]
        from_parent = self.parent_out(F.relu(self.parent_in(h, down))) * has_parent
        from_child = self.child_out(F.relu(self.child_in(h, up))) * has_child  # [B, N, H]
        messages = torch.cat((from_parent, from_child), dim=-1)  # [B, N, 2H]
        gates = F.linear(messages, self.update_cell.weight_ih, self.update_cell.bias_ih)
        x_rz, x_n = gates.split((2 * h.shape[-1], h.shape[-1]), dim=-1)
        return mask_links(gru_step(self.update_cell, x_rz, x_n, h), mask)  # [B, N, H]


class DenseGatedChainConv(nn.Module):
    """:class:`GatedChainConv` in the padded layout: the same parameters and the same function.

    Each slot's state is lifted once (``[W_down h; W_up h]``); link ``i`` receives its parent's
    ``W_down`` half plus its child's ``W_up`` half, gathered along the slots
    (:func:`dense_neighbours`: the same neighbours as the adjacencies of :func:`dense_chain`, in
    ``O(N)`` rather than ``O(N^2)`` per arm), and its new state is ``GRUCell(message, h)``;
    padded slots stay 0.

    Args:
        hidden: node state size.
    """

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.lift = nn.Linear(hidden, 2 * hidden, bias=False)
        self.update_cell = nn.GRUCell(hidden, hidden)

    def forward(
        self, h: torch.Tensor, parent: torch.Tensor, child: torch.Tensor, mask: torch.Tensor
    ) -> torch.Tensor:
        """New states ``[B, N, H]`` (0 at padded slots) from ``h [B, N, H]`` and the
        :func:`dense_neighbours` indices ``[B, N]``."""
        to_child, to_parent = self.lift(h).chunk(2, dim=-1)  # [B, N, H] each
        messages = _gather_slots(to_child, parent) + _gather_slots(to_parent, child)  # [B, N, H]
        gates = F.linear(messages, self.update_cell.weight_ih, self.update_cell.bias_ih)
        x_rz, x_n = gates.split((2 * h.shape[-1], h.shape[-1]), dim=-1)
        return mask_links(gru_step(self.update_cell, x_rz, x_n, h), mask)  # [B, N, H]


class DenseChainEncoder(_Rounds):
    """Embed node features, then ``rounds`` rounds of one shared :class:`DenseChainConv`
    (``conv="smp"``) or :class:`DenseGatedChainConv` (``conv="gated"``)."""

    def __init__(
        self,
        in_dim: int,
        hidden: int,
        rounds: int | Literal["auto"],
        conv: str = "smp",
        shared: bool = True,
    ) -> None:
        gated = conv == "gated"
        layer = DenseGatedChainConv if gated else DenseChainConv
        super().__init__(in_dim, hidden, rounds, layer, shared)
        self.gated = gated

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Node states ``[B, N, H]`` (0 at padded slots) from features ``x [B, N, in_dim]``."""
        h = mask_links(self.embed(x), mask)  # [B, N, H]
        per_arm = self.arm_rounds(mask)  # [B] or None
        arm_rounds = None if per_arm is None else per_arm[:, None, None]  # [B, 1, 1]
        if self.gated:
            parent, child = dense_neighbours(mask)  # [B, N] each
            args: tuple[torch.Tensor, ...] = (parent, child, mask)
        else:
            down, up = dense_chain(mask)
            args = (down.to(h.dtype), up.to(h.dtype), mask)
        for r, conv in enumerate(self.round_layers(max(mask.shape[1] - 1, 1))):
            new = conv(h, *args)  # [B, N, H]
            h = new if arm_rounds is None else torch.where(arm_rounds > r, new, h)
        return h


def _dense_features(
    tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
) -> torch.Tensor:
    """``[B, N, F + G + 2]``: token, the arm's globals and the link's position; 0 when padded."""
    position = link_position_features(mask, tokens.dtype)  # [B, N, 2]
    arm = globals_.unsqueeze(1).expand(-1, mask.shape[1], -1)  # [B, N, G]
    return mask_links(torch.cat((tokens, arm, position), dim=-1), mask)


def _encoder(in_dim: int, config: GNNConfig) -> nn.Module:
    if config.graph == "dense":
        return DenseChainEncoder(
            in_dim, config.hidden, config.rounds, config.conv, config.shared_rounds
        )
    return ChainEncoder(in_dim, config.hidden, config.rounds, config.conv, config.shared_rounds)


class GNNActor(nn.Module):
    """Chain-GNN actor: per-node ``(mean, log_std)`` scattered back into ``[B, N]``."""

    def __init__(self, spec: BackboneSpec, config: GNNConfig) -> None:
        super().__init__()
        check_config(config, GNNConfig)
        self.spec = spec
        in_dim = spec.token_dim + spec.global_dim + POSITION_DIM
        self.dense = config.graph == "dense"
        self.trunk = _encoder(in_dim, config)
        self.head = make_mlp(config.hidden, config.hidden, config.head_layers, 2)

    @property
    def output_layer(self) -> nn.Module:
        """The last ``Linear`` of the node head, which gives ``(mean, log_std)``."""
        return self.head[-1]

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-link ``(mean [B, N], log_std [B, N])``; padded links get 0."""
        check_inputs(self.spec, tokens, mask, globals_)
        if self.dense:
            h = self.trunk(_dense_features(tokens, mask, globals_), mask)  # [B, N, H]
            out = mask_links(self.head(h), mask)  # [B, N, 2]
            return out[..., 0], out[..., 1]
        row, col, edge_index, edge_dir = chain_graph(mask)
        x = _node_features(tokens, mask, globals_, row, col)  # [M, F + G + 2]
        h = self.trunk(x, edge_index, edge_dir, mask, row)  # [M, H]
        out = self.head(h)  # [M, 2]
        dense = out.new_zeros(*mask.shape, 2).index_put((row, col), out)  # [B, N, 2]
        return dense[..., 0], dense[..., 1]


class GNNCritic(nn.Module):
    """Chain-GNN critic: node states from ``[features, action]``, aggregated per arm to Q."""

    def __init__(self, spec: BackboneSpec, config: GNNConfig) -> None:
        super().__init__()
        check_config(config, GNNConfig)
        self.spec = spec
        self.q_aggregate = config.q_aggregate
        in_dim = spec.token_dim + spec.global_dim + POSITION_DIM + 1
        self.dense = config.graph == "dense"
        self.trunk = _encoder(in_dim, config)
        self.head = make_mlp(
            config.hidden,
            config.hidden,
            config.head_layers,
            1,
            layer_norm=config.critic_layer_norm,
            batch_renorm=config.critic_batch_renorm,
        )

    @property
    def output_layer(self) -> nn.Module:
        """The last ``Linear`` of the Q head."""
        return self.head[-1]

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor:
        """``q [B]``; see :mod:`morph.backbones.base`."""
        check_inputs(self.spec, tokens, mask, globals_, actions)
        if self.dense:
            x = torch.cat((_dense_features(tokens, mask, globals_), actions.unsqueeze(-1)), -1)
            h = self.trunk(mask_links(x, mask), mask)  # [B, N, H], 0 at padded slots
            real = mask.unsqueeze(-1).to(h.dtype)  # [B, N, 1]
            if self.q_aggregate == "mean":
                pooled = h.sum(1) / real.sum(1).clamp(min=1)  # [B, H]
                return self.head(pooled).squeeze(-1)  # [B]
            # per real node only (batch renormalisation must not see padded slots)
            row = mask.nonzero(as_tuple=True)[0]  # [M]
            values = self.head(h[mask]).squeeze(-1)  # [M]
            return h.new_zeros(mask.shape[0]).index_add(0, row, values)  # [B]
        row, col, edge_index, edge_dir = chain_graph(mask)
        x = torch.cat(
            (_node_features(tokens, mask, globals_, row, col), actions[row, col].unsqueeze(-1)),
            dim=-1,
        )  # [M, F + G + 2 + 1]
        h = self.trunk(x, edge_index, edge_dir, mask, row)  # [M, H]
        b = mask.shape[0]
        if self.q_aggregate == "mean":
            return self.head(global_mean_pool(h, row, size=b)).squeeze(-1)  # [B]
        return scatter(self.head(h), row, dim=0, dim_size=b, reduce="sum").squeeze(-1)  # [B]


class GNNBackbone:
    """Registry entry ``"gnn"`` (chain message passing, torch-geometric)."""

    name: ClassVar[str] = "gnn"
    Config: ClassVar[type] = GNNConfig
    fixed_width: ClassVar[bool] = False
    compile_by_default: ClassVar[bool] = True
    presets: ClassVar[dict[str, GNNConfig]] = {
        # A gated graph network of a width whose update costs about what the gru's does (the
        # backbone comparison is at matched compute; docs/benchmarks.md has the times). Dense:
        # static shapes, so the compiled update is one graph (the sparse graph's per-batch
        # nonzero breaks it and recompiles it as the link counts change).
        "default": GNNConfig(conv="gated", hidden=48, rounds=3, head_layers=1, graph="dense"),
        # SMP-style MLP messages at hidden 64: the default until the comparison at matched compute.
        # (sparse: SMP's own formulation; its dense form has other parameters, DenseGraphConv's)
        "smp": GNNConfig(conv="smp", hidden=64, rounds=3, head_layers=1),
        "tiny": GNNConfig(hidden=8, rounds=2, head_layers=1),
    }

    @staticmethod
    def build_actor(spec: BackboneSpec, config: GNNConfig) -> GNNActor:
        """Build the actor for ``spec`` (accepts any ``N``)."""
        return GNNActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: GNNConfig) -> GNNCritic:
        """Build the critic for ``spec`` (accepts any ``N``)."""
        return GNNCritic(spec, config)
