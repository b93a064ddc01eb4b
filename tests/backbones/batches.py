"""Synthetic padded batches for the backbone tests."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import torch

from morph.backbones import BackboneSpec
from morph.layout import GLOBAL_DIM, TOKEN_DIM

GARBAGE_SCALE = 1e3
"""Magnitude of the random values written into padded slots (large but NaN-free)."""


def make_spec(n_max: int) -> BackboneSpec:
    """The project's token and global sizes with ``n_max`` links."""
    return BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=n_max)


class Batch(NamedTuple):
    """A padded batch: ``tokens [B, N, F]``, ``mask [B, N]``, ``globals_ [B, G]``, ``actions [B, N]``."""

    tokens: torch.Tensor
    mask: torch.Tensor
    globals_: torch.Tensor
    actions: torch.Tensor

    def row(self, i: int, n_links: int) -> Batch:
        """Arm ``i`` alone, unpadded (its first ``n_links`` slots)."""
        return Batch(
            self.tokens[i : i + 1, :n_links],
            self.mask[i : i + 1, :n_links],
            self.globals_[i : i + 1],
            self.actions[i : i + 1, :n_links],
        )

    def with_garbage(self, seed: int) -> Batch:
        """The same batch with large random values in every padded token and action slot."""
        gen = torch.Generator().manual_seed(seed)
        noise_t = GARBAGE_SCALE * torch.randn(
            self.tokens.shape, generator=gen, dtype=self.tokens.dtype
        )
        noise_a = GARBAGE_SCALE * torch.randn(
            self.actions.shape, generator=gen, dtype=self.actions.dtype
        )
        pad = ~self.mask
        return self._replace(
            tokens=torch.where(pad.unsqueeze(-1), noise_t, self.tokens),
            actions=torch.where(pad, noise_a, self.actions),
        )


def make_batch(
    lengths: Sequence[int],
    n_slots: int,
    *,
    seed: int = 0,
    dtype: torch.dtype = torch.float64,
) -> Batch:
    """Random arms with the given link ``lengths``, padded with zeros to ``n_slots`` slots.

    Tokens look like the env's (positions and goal offsets of order 1 m); ``globals`` in [0, 1];
    actions in [-1, 1].
    """
    gen = torch.Generator().manual_seed(seed)
    b = len(lengths)
    mask = torch.arange(n_slots).expand(b, n_slots) < torch.tensor(lengths).unsqueeze(1)  # [B, N]
    tokens = torch.randn(b, n_slots, TOKEN_DIM, generator=gen, dtype=dtype)  # [B, N, F]
    globals_ = torch.rand(b, GLOBAL_DIM, generator=gen, dtype=dtype)  # [B, G]
    actions = 2 * torch.rand(b, n_slots, generator=gen, dtype=dtype) - 1  # [B, N]
    zero = torch.zeros((), dtype=dtype)
    return Batch(
        torch.where(mask.unsqueeze(-1), tokens, zero),
        mask,
        globals_,
        torch.where(mask, actions, zero),
    )
