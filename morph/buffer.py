"""Replay buffer of padded multi-arm transitions, preallocated as torch tensors.

One transition is one arm-step ``(s, a, r, s', terminated, truncated, group)``. States use the
layout of :mod:`morph.layout` (link tokens, link mask, globals). The arm does not change within a
transition, so one mask serves ``s`` and ``s'``: with auto-reset the ``s'`` of an arm whose episode
ended is its ``final_obs``, which has the same morphology as ``s`` (:meth:`ReplayBuffer.add`
checks that the two masks agree). ``terminated`` (success: no bootstrap) is stored apart from
``truncated`` (time limit: bootstrap); the critic target uses only ``terminated``, ``truncated`` is
kept for the record.

Memory per transition (:meth:`ReplayBuffer.memory_bytes_per_transition`), with ``N = n_max``,
``F = token_dim``, ``G = global_dim``::

    4 * (2*N*F + 2*G + N + 1)   tokens, next_tokens, globals, next_globals, actions, reward
                                (float32)
    + N + 2                     mask, terminated, truncated (bool)
    + 8                         group (int64)

which for the layout's ``F = 4, G = 1`` is ``37 N + 22`` bytes: 170 B at ``N = 4`` (170 MB per
million transitions) and 614 B at ``N = 16`` (614 MB per million).

Sampling draws indices uniformly with replacement from a seeded :class:`torch.Generator`, whose
state is part of :meth:`ReplayBuffer.state_dict`, so sampling is reproducible and survives a resume.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch

from morph.layout import VecObs

ArrayLike = np.ndarray | torch.Tensor


class Batch(NamedTuple):
    """A sampled minibatch of transitions (all tensors on the buffer's device)."""

    tokens: torch.Tensor  # [B, N_max, F] float32
    mask: torch.Tensor  # [B, N_max] bool, True = real link (same for s and s')
    globals: torch.Tensor  # [B, G] float32
    actions: torch.Tensor  # [B, N_max] float32 in [-1, 1], 0 at padded slots
    reward: torch.Tensor  # [B] float32
    next_tokens: torch.Tensor  # [B, N_max, F] float32
    next_globals: torch.Tensor  # [B, G] float32
    terminated: torch.Tensor  # [B] bool, success: no bootstrap
    truncated: torch.Tensor  # [B] bool, time limit: bootstrap (for the record)
    group: torch.Tensor  # [B] int64, the alpha group / training morphology index

    def to(self, device: torch.device | str, non_blocking: bool = False) -> Batch:
        """The same batch on ``device``."""
        return Batch(*(t.to(device, non_blocking=non_blocking) for t in self))


_FIELDS: tuple[str, ...] = Batch._fields


class ReplayBuffer:
    """A ring buffer of transitions from K arms at a time (see the module docstring)."""

    def __init__(
        self,
        capacity: int,
        n_max: int,
        token_dim: int,
        global_dim: int,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        *,
        num_groups: int | None = None,
    ) -> None:
        """Args:
        capacity: the most transitions kept; older ones are overwritten.
        n_max: padded link count of the stored states.
        token_dim: features per link token (``morph.layout.TOKEN_DIM``).
        global_dim: features per arm (``morph.layout.GLOBAL_DIM``).
        device: where the storage (and sampled batches) live.
        seed: seed of the sampling generator; ``None`` for a fresh random seed.
        num_groups: if given, :meth:`add` checks ``0 <= group < num_groups``.
        """
        for name, value, low in (
            ("capacity", capacity, 1),
            ("n_max", n_max, 1),
            ("token_dim", token_dim, 1),
            ("global_dim", global_dim, 0),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"{name} must be an int >= {low}; got {value!r}")
        if num_groups is not None and (not isinstance(num_groups, int) or num_groups < 1):
            raise ValueError(f"num_groups must be an int >= 1 or None; got {num_groups!r}")
        self.capacity = capacity
        self.n_max = n_max
        self.token_dim = token_dim
        self.global_dim = global_dim
        self.num_groups = num_groups
        self.device = torch.device(device)
        c, n, f, g = capacity, n_max, token_dim, global_dim
        kw: dict[str, Any] = {"device": self.device}
        self._storage: dict[str, torch.Tensor] = {
            "tokens": torch.zeros((c, n, f), dtype=torch.float32, **kw),  # [C, N_max, F]
            "mask": torch.zeros((c, n), dtype=torch.bool, **kw),  # [C, N_max]
            "globals": torch.zeros((c, g), dtype=torch.float32, **kw),  # [C, G]
            "actions": torch.zeros((c, n), dtype=torch.float32, **kw),  # [C, N_max]
            "reward": torch.zeros((c,), dtype=torch.float32, **kw),  # [C]
            "next_tokens": torch.zeros((c, n, f), dtype=torch.float32, **kw),  # [C, N_max, F]
            "next_globals": torch.zeros((c, g), dtype=torch.float32, **kw),  # [C, G]
            "terminated": torch.zeros((c,), dtype=torch.bool, **kw),  # [C]
            "truncated": torch.zeros((c,), dtype=torch.bool, **kw),  # [C]
            "group": torch.zeros((c,), dtype=torch.int64, **kw),  # [C]
        }
        self._ptr = 0
        self._full = False
        self.total_added = 0
        """Transitions ever added (not capped by the capacity)."""
        self._generator = torch.Generator()  # CPU: indices are drawn on the host, then moved
        if seed is None:
            self._generator.seed()
        else:
            self._generator.manual_seed(seed)

    def __len__(self) -> int:
        """Transitions currently stored."""
        return self.capacity if self._full else self._ptr

    def memory_bytes_per_transition(self) -> int:
        """Bytes of storage per transition (formula and figures in the module docstring)."""
        total = sum(t.element_size() * t[0].numel() for t in self._storage.values())
        return int(total)

    def add(
        self,
        obs: VecObs,
        actions: ArrayLike,
        rewards: ArrayLike,
        next_obs: VecObs,
        terminated: ArrayLike,
        truncated: ArrayLike,
        group: ArrayLike | int,
    ) -> None:
        """Store the transitions of K arms (numpy arrays or tensors, on any device).

        Args:
            obs: the observations ``s`` (tokens ``[K, N, F]``, mask ``[K, N]``, globals ``[K, G]``)
                with ``N <= n_max`` (zero-padded to ``n_max`` here).
            actions: ``[K, N]`` the squashed actions in ``[-1, 1]`` (not radians); padded
                entries are ignored and stored as 0.
            rewards: ``[K]``.
            next_obs: the observations ``s'``; for an arm whose episode ended, its ``final_obs``.
                Its mask must equal ``obs.mask``.
            terminated: ``[K]`` bool, success.
            truncated: ``[K]`` bool, time limit.
            group: ``[K]`` int (or one int for all arms), the alpha group of each arm.
        """
        tokens = self._float(obs.tokens, "obs.tokens")  # [K, N, F]
        if tokens.dim() != 3 or tokens.shape[2] != self.token_dim:
            raise ValueError(
                f"obs.tokens must have shape [K, N, {self.token_dim}]; got {tuple(tokens.shape)}"
            )
        k, n = tokens.shape[0], tokens.shape[1]
        if k == 0:
            raise ValueError("add needs at least one arm; got K=0")
        if n > self.n_max:
            raise ValueError(f"observations have N={n} link slots, more than n_max={self.n_max}")
        mask = torch.as_tensor(obs.mask)
        next_mask = torch.as_tensor(next_obs.mask)
        if mask.dtype != torch.bool or tuple(mask.shape) != (k, n):
            raise ValueError(
                f"obs.mask must be bool [{k}, {n}]; got {mask.dtype} {tuple(mask.shape)}"
            )
        if not torch.equal(next_mask.to(mask.device), mask):
            raise ValueError(
                "next_obs.mask must equal obs.mask (the arm does not change within a transition; "
                "for a done arm pass its final_obs)"
            )
        if not bool(mask.any(dim=1).all()):
            raise ValueError("every arm needs at least one real link (a mask row is all False)")
        next_tokens = self._float(next_obs.tokens, "next_obs.tokens")
        self._check_shape(next_tokens, (k, n, self.token_dim), "next_obs.tokens")
        globals_ = self._float(obs.globals, "obs.globals")
        self._check_shape(globals_, (k, self.global_dim), "obs.globals")
        next_globals = self._float(next_obs.globals, "next_obs.globals")
        self._check_shape(next_globals, (k, self.global_dim), "next_obs.globals")
        act = torch.as_tensor(actions).to(torch.float32)
        self._check_shape(act, (k, n), "actions")
        act = torch.where(mask.to(act.device), act, act.new_zeros(()))  # [K, N]
        if not bool(torch.isfinite(act).all()) or bool((act.abs() > 1.0).any()):
            raise ValueError(
                "actions must be finite and in the unit range [-1, 1] (store the agent's squashed "
                "actions, not radians)"
            )
        rew = self._float(rewards, "rewards")
        self._check_shape(rew, (k,), "rewards")
        term = self._bool(terminated, (k,), "terminated")
        trunc = self._bool(truncated, (k,), "truncated")
        grp = torch.as_tensor(group)
        if grp.dim() == 0:
            grp = grp.expand(k)
        if grp.dtype in (torch.bool,) or grp.is_floating_point() or grp.is_complex():
            raise ValueError(f"group must hold integers; got {grp.dtype}")
        self._check_shape(grp, (k,), "group")
        grp = grp.to(torch.int64)
        if bool((grp < 0).any()) or (
            self.num_groups is not None and bool((grp >= self.num_groups).any())
        ):
            raise ValueError(
                f"group ids must be in [0, {self.num_groups or 'num_groups'}); got {grp.tolist()}"
            )

        pad = self.n_max - n
        if pad:
            tokens = torch.nn.functional.pad(tokens, (0, 0, 0, pad))
            next_tokens = torch.nn.functional.pad(next_tokens, (0, 0, 0, pad))
            mask = torch.nn.functional.pad(mask, (0, pad), value=False)
            act = torch.nn.functional.pad(act, (0, pad))
        values = {
            "tokens": tokens,
            "mask": mask,
            "globals": globals_,
            "actions": act,
            "reward": rew,
            "next_tokens": next_tokens,
            "next_globals": next_globals,
            "terminated": term,
            "truncated": trunc,
            "group": grp,
        }
        keep = min(k, self.capacity)  # if K > capacity only the last `capacity` arms survive
        offsets = torch.arange(k - keep, k, device=self.device)
        idx = (self._ptr + offsets) % self.capacity  # [keep]
        for name, value in values.items():
            self._storage[name][idx] = value[k - keep :].to(self.device)
        self._full = self._full or self._ptr + k >= self.capacity
        self._ptr = (self._ptr + k) % self.capacity
        self.total_added += k

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        if not isinstance(batch_size, int) or isinstance(batch_size, bool) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1; got {batch_size!r}")
        size = len(self)
        if size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = torch.randint(size, (batch_size,), generator=self._generator).to(self.device)  # [B]
        return Batch(*(self._storage[name][idx] for name in _FIELDS))

    def state_dict(self) -> dict[str, Any]:
        """Stored transitions (only the filled part, on the CPU), pointer and generator state."""
        size = len(self)
        return {
            "capacity": self.capacity,
            "n_max": self.n_max,
            "token_dim": self.token_dim,
            "global_dim": self.global_dim,
            "ptr": self._ptr,
            "full": self._full,
            "total_added": self.total_added,
            "storage": {name: t[:size].cpu().clone() for name, t in self._storage.items()},
            "generator": self._generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` exactly (same sizes required)."""
        for key in ("capacity", "n_max", "token_dim", "global_dim"):
            if state[key] != getattr(self, key):
                raise ValueError(
                    f"replay state has {key}={state[key]}; this buffer has {getattr(self, key)}"
                )
        self._ptr = int(state["ptr"])
        self._full = bool(state["full"])
        self.total_added = int(state["total_added"])
        size = len(self)
        for name, t in self._storage.items():
            saved = state["storage"][name]
            if saved.shape[0] != size or saved.shape[1:] != t.shape[1:] or saved.dtype != t.dtype:
                raise ValueError(
                    f"replay state field {name!r} has {saved.dtype} {tuple(saved.shape)}; expected "
                    f"{t.dtype} {(size, *t.shape[1:])}"
                )
            t.zero_()
            t[:size] = saved.to(self.device)
        self._generator.set_state(state["generator"])

    @staticmethod
    def _float(x: ArrayLike, name: str) -> torch.Tensor:
        t = torch.as_tensor(x)
        if not (t.is_floating_point() or t.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"{name} must be numeric; got {t.dtype}")
        t = t.to(torch.float32)
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"{name} holds NaN or inf")
        return t

    @staticmethod
    def _bool(x: ArrayLike, shape: tuple[int, ...], name: str) -> torch.Tensor:
        t = torch.as_tensor(x)
        if t.dtype != torch.bool:
            raise ValueError(f"{name} must be a bool array; got {t.dtype}")
        ReplayBuffer._check_shape(t, shape, name)
        return t

    @staticmethod
    def _check_shape(t: torch.Tensor, shape: tuple[int, ...], name: str) -> None:
        if tuple(t.shape) != shape:
            raise ValueError(f"{name} must have shape {list(shape)}; got {list(t.shape)}")
