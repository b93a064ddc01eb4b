"""The backbone contract: what every policy backbone builds, and what the SAC core may rely on.

A backbone is a small class registered in :data:`morph.backbones.BACKBONES`. It owns a frozen
dataclass of hyper-parameters with named presets, and builds two ``torch.nn.Module`` s:

* an **actor** ``(tokens [B, N, F], mask [B, N], globals [B, G]) -> (mean [B, N], log_std [B, N])``
* a **critic** ``(tokens [B, N, F], mask [B, N], globals [B, G], actions [B, N]) -> q [B]``

``N`` may be any value up to the network's supported maximum (``BackboneSpec.n_max`` for the
``mlp``; the others accept any ``N``). ``mask`` is True for real links, which come first (links
are ordered base to tip). ``actions`` are in the squashed unit range ``[-1, 1]``; padded entries
are arbitrary. Every module must be *padding invariant*: whatever is stored in padded slots of
``tokens`` and ``actions``, and however many padded slots follow the real links, the outputs at real
links (and Q) are unchanged. Outputs at padded links are arbitrary finite numbers: the SAC core masks
them. Neither module keeps per-batch state between calls.

Each module exposes ``output_layer``: the last ``nn.Linear``, the one that produces its outputs
(``(mean, log_std)`` per link, or Q). Everything else is the module's *trunk*, whatever its kind
(GRUs, message passing, attention, hidden MLP layers); the fine-tuning modes of :mod:`morph.sac`
freeze trunks, so they mean the same for every backbone. (The registered backbones also name their
token encoder ``.trunk``; the SAC core does not rely on it.)

``log_std`` is returned *raw* (unbounded): the SAC core clamps it to :data:`LOG_STD_BOUNDS` before
sampling. Backbones never clamp, so a backbone's output is exactly what its head computes.

Batching constraints, so that the SAC core can copy the critics with :func:`copy.deepcopy` and batch
twin critics with :func:`torch.func.stack_module_state` + :func:`torch.func.vmap`: ``forward`` writes
no state onto the module, calls no ``.item()``, and branches in Python only on shapes, never on
tensor values. (The ``gnn``'s sparse graph is built with ``mask.nonzero()``, a data-dependent shape; it is
vmap-able over *parameters* with an unbatched mask, which is what a twin-critic ensemble needs.)
All four registered backbones pass that ensemble check (``tests/backbones/test_contract.py``); the
``transformer``'s own attention (up to ``SMALL_N`` link slots) is plain tensor arithmetic, while
PyTorch's fused attention (more slots, or ``attention="torch"``) has no vmap batching rule in
PyTorch 2.13 and runs through the slower per-sample fallback there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import torch
from torch import nn


@dataclass(frozen=True)
class BackboneSpec:
    """Sizes fixed by the data, handed to every builder.

    Attributes:
        token_dim: features per link token (``morph.layout.TOKEN_DIM``).
        global_dim: features per arm (``morph.layout.GLOBAL_DIM``).
        n_max: the largest link count the networks must accept.
    """

    token_dim: int
    global_dim: int
    n_max: int

    def __post_init__(self) -> None:
        check_positive(token_dim=self.token_dim, n_max=self.n_max)
        if not isinstance(self.global_dim, int) or self.global_dim < 0:
            raise ValueError(f"global_dim must be an int >= 0; got {self.global_dim!r}")


LOG_STD_BOUNDS: tuple[float, float] = (-5.0, 2.0)
"""Range the SAC core clamps the actor's raw ``log_std`` to (as in CleanRL and SB3-style SAC)."""


def check_positive(**values: int) -> None:
    """Raise ``ValueError`` unless every keyword value is an ``int`` > 0 (``bool`` is rejected).

    Example: ``check_positive(hidden=config.hidden, layers=config.layers)``.
    """
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise ValueError(f"{name} must be a positive int; got {value!r}")


def check_config(config: Any, expected: type) -> None:
    """Raise ``ValueError`` unless ``config`` is an instance of the backbone's ``expected`` Config."""
    if not isinstance(config, expected):
        raise ValueError(f"expected a {expected.__name__}; got {type(config).__name__}: {config!r}")


def check_inputs(
    spec: BackboneSpec,
    tokens: torch.Tensor,
    mask: torch.Tensor,
    globals_: torch.Tensor,
    actions: torch.Tensor | None = None,
) -> None:
    """Raise ``ValueError`` unless the batch has the contract's shapes (shapes only, no values).

    Args:
        spec: the sizes the module was built for.
        tokens: ``[B, N, spec.token_dim]`` link tokens.
        mask: ``[B, N]`` bool, True = real link.
        globals_: ``[B, spec.global_dim]`` per-arm features.
        actions: ``[B, N]`` per-link actions (critic only).
    """
    if tokens.dim() != 3 or tokens.shape[-1] != spec.token_dim:
        raise ValueError(
            f"tokens must have shape [B, N, {spec.token_dim}]; got {tuple(tokens.shape)}"
        )
    b, n = tokens.shape[0], tokens.shape[1]
    if n == 0:
        raise ValueError("tokens must hold at least one link (N >= 1); got N = 0")
    if mask.shape != (b, n) or mask.dtype != torch.bool:
        raise ValueError(
            f"mask must be a bool tensor of shape [B, N] = {(b, n)}; "
            f"got {mask.dtype} {tuple(mask.shape)}"
        )
    if globals_.shape != (b, spec.global_dim):
        raise ValueError(
            f"globals_ must have shape [B, {spec.global_dim}] = {(b, spec.global_dim)}; "
            f"got {tuple(globals_.shape)}"
        )
    if actions is not None and actions.shape != (b, n):
        raise ValueError(f"actions must have shape [B, N] = {(b, n)}; got {tuple(actions.shape)}")


class ActorModule(Protocol):
    """``forward(tokens, mask, globals) -> (mean, log_std)``, all per link ``[B, N]``."""

    @property
    def output_layer(self) -> nn.Module:
        """The ``nn.Linear`` that produces ``(mean, log_std)``; the rest is the trunk."""
        ...

    def __call__(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]: ...


class CriticModule(Protocol):
    """``forward(tokens, mask, globals, actions) -> q [B]``."""

    @property
    def output_layer(self) -> nn.Module:
        """The ``nn.Linear`` that produces Q; the rest is the trunk."""
        ...

    def __call__(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor: ...


class Backbone(Protocol):
    """A registered backbone: its config presets and its two builders.

    A backbone is a class used as such (never instantiated), so its members are class
    attributes and static methods; mypy checks a class against this protocol where it is
    registered (:data:`morph.backbones.BACKBONES`) or passed to the agent. (The members are not
    declared ``ClassVar`` here: a class object can only match a protocol's plain members.)
    """

    name: str
    """The registry key, e.g. ``"gru"``."""
    Config: type
    """The frozen dataclass of hyper-parameters (one docstring per field)."""
    presets: dict[str, Any]
    """Named ``Config`` instances; must contain ``"default"`` (CPU-friendly) and ``"tiny"`` (tests)."""
    fixed_width: bool
    """True when the networks accept at most ``spec.n_max`` links (the ``mlp``); False means any
    ``N``, so a run can evaluate such an agent zero-shot on longer arms."""
    compile_by_default: bool
    """True where ``torch.compile`` of the SAC update pays for itself (``docs/benchmarks.md``);
    ``morph.train`` then compiles long CPU runs of this backbone unless told otherwise
    (``morph.train.auto_compile``), and unless the run's ``Config`` has a ``static_shapes``
    property that is False (networks whose shapes depend on the data, as the ``gnn``'s sparse
    graph: a compiled graph breaks there and recompiles)."""

    @staticmethod
    def build_actor(spec: BackboneSpec, config: Any) -> nn.Module: ...

    @staticmethod
    def build_critic(spec: BackboneSpec, config: Any) -> nn.Module: ...
