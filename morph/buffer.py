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
    discount: torch.Tensor | None = None
    """``[B]`` float32 bootstrap discount ``gamma ** m`` of ``m``-step transitions
    (``sac.n_step``); ``None``: one-step transitions, discounted by ``sac.gamma``."""

    def to(self, device: torch.device | str, non_blocking: bool = False) -> Batch:
        """The same batch on ``device``."""
        moved = [None if t is None else t.to(device, non_blocking=non_blocking) for t in self]
        return Batch(*moved)  # type: ignore[arg-type]


_FIELDS: tuple[str, ...] = Batch._fields[:-1]
"""The fields every buffer stores (``discount`` only with ``store_discount``)."""
_LINK_FIELDS: frozenset[str] = frozenset({"tokens", "mask", "actions", "next_tokens"})
"""Fields with a link axis (dim 1), zero-padded from the arms' N to ``n_max`` when stored."""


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
        store_discount: bool = False,
    ) -> None:
        """Args:
        capacity: the most transitions kept; older ones are overwritten.
        n_max: padded link count of the stored states.
        token_dim: features per link token (``morph.layout.TOKEN_DIM``).
        global_dim: features per arm (``morph.layout.GLOBAL_DIM``).
        device: where the storage (and sampled batches) live.
        seed: seed of the sampling generator; ``None`` for a fresh random seed.
        num_groups: if given, :meth:`add` checks ``0 <= group < num_groups``.
        store_discount: also store each transition's bootstrap discount (n-step returns:
            :meth:`add` then needs ``discount``, and batches carry it).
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
        self.store_discount = bool(store_discount)
        self._fields: tuple[str, ...] = _FIELDS
        if self.store_discount:
            self._storage["discount"] = torch.zeros((c,), dtype=torch.float32, **kw)  # [C]
            self._fields = (*_FIELDS, "discount")
        self._host: dict[str, np.ndarray] | None = (
            {name: t.numpy() for name, t in self._storage.items()}
            if self.device.type == "cpu"
            else None
        )  # NumPy views of the CPU storage (same memory), written by add()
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
        discount: ArrayLike | None = None,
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
            discount: ``[K]`` bootstrap discounts in ``[0, 1]``; required exactly when the buffer
                was built with ``store_discount``.
        """
        # Validation and padding run in NumPy: on arrays of a few arms a NumPy call is several
        # times cheaper than a torch call (docs/benchmarks.md, "What was done"). Tensors from any
        # device are accepted (copied to the host first).
        tokens = self._float(obs.tokens, "obs.tokens")  # [K, N, F]
        if tokens.ndim != 3 or tokens.shape[2] != self.token_dim:
            raise ValueError(
                f"obs.tokens must have shape [K, N, {self.token_dim}]; got {list(tokens.shape)}"
            )
        k, n = tokens.shape[0], tokens.shape[1]
        if k == 0:
            raise ValueError("add needs at least one arm; got K=0")
        if n > self.n_max:
            raise ValueError(f"observations have N={n} link slots, more than n_max={self.n_max}")
        mask = _numpy(obs.mask)  # [K, N]
        if mask.dtype != np.bool_ or mask.shape != (k, n):
            raise ValueError(
                f"obs.mask must be bool [{k}, {n}]; got {mask.dtype} {list(mask.shape)}"
            )
        if not np.array_equal(_numpy(next_obs.mask), mask):
            raise ValueError(
                "next_obs.mask must equal obs.mask (the arm does not change within a transition; "
                "for a done arm pass its final_obs)"
            )
        if not mask.any(axis=1).all():
            raise ValueError("every arm needs at least one real link (a mask row is all False)")
        next_tokens = self._float(next_obs.tokens, "next_obs.tokens")  # [K, N, F]
        self._check_shape(next_tokens, (k, n, self.token_dim), "next_obs.tokens")
        globals_ = self._float(obs.globals, "obs.globals")  # [K, G]
        self._check_shape(globals_, (k, self.global_dim), "obs.globals")
        next_globals = self._float(next_obs.globals, "next_obs.globals")  # [K, G]
        self._check_shape(next_globals, (k, self.global_dim), "next_obs.globals")
        act = _numpy(actions).astype(np.float32, copy=False)  # [K, N]
        self._check_shape(act, (k, n), "actions")
        act = np.where(mask, act, np.float32(0.0))  # [K, N]
        if not np.isfinite(act).all() or (np.abs(act) > 1.0).any():
            raise ValueError(
                "actions must be finite and in the unit range [-1, 1] (store the agent's squashed "
                "actions, not radians)"
            )
        rew = self._float(rewards, "rewards")  # [K]
        self._check_shape(rew, (k,), "rewards")
        term = self._bool(terminated, (k,), "terminated")  # [K]
        trunc = self._bool(truncated, (k,), "truncated")  # [K]
        grp = _numpy(group)
        if grp.ndim == 0:
            grp = np.broadcast_to(grp, (k,))
        if not np.issubdtype(grp.dtype, np.integer):
            raise ValueError(f"group must hold integers; got {grp.dtype}")
        self._check_shape(grp, (k,), "group")
        grp = grp.astype(np.int64, copy=False)  # [K]
        if (grp < 0).any() or (self.num_groups is not None and (grp >= self.num_groups).any()):
            raise ValueError(
                f"group ids must be in [0, {self.num_groups or 'num_groups'}); got {grp.tolist()}"
            )

        if (discount is not None) != self.store_discount:
            raise ValueError(
                "discount must be given exactly when the buffer stores discounts (store_discount="
                f"{self.store_discount}); got {'one' if discount is not None else 'none'}"
            )
        extra = {}
        if discount is not None:
            disc = self._float(discount, "discount")  # [K]
            self._check_shape(disc, (k,), "discount")
            if ((disc < 0) | (disc > 1)).any():
                raise ValueError(f"discount must lie in [0, 1]; got {disc.tolist()}")
            extra["discount"] = disc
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
            **extra,
        }
        keep = min(k, self.capacity)  # if K > capacity only the last `capacity` arms survive
        idx = (self._ptr + np.arange(k - keep, k)) % self.capacity  # [keep]
        for name, value in values.items():
            value = value[k - keep :]
            if name in _LINK_FIELDS and n < self.n_max:
                # Narrower arms: the slots n..n_max of these rows are cleared (zero padding).
                self._write(name, idx, value, links=n)
            else:
                self._write(name, idx, value)
        self._full = self._full or self._ptr + k >= self.capacity
        self._ptr = (self._ptr + k) % self.capacity
        self.total_added += k

    def _write(
        self, name: str, idx: np.ndarray, value: np.ndarray, links: int | None = None
    ) -> None:
        """``storage[name][idx] = value`` (``value`` covering the first ``links`` link slots, the
        rest zeroed), through a NumPy view on the CPU, as one host-to-device copy otherwise."""
        if self._host is not None:
            target = self._host[name]
            if links is None:
                target[idx] = value
            else:
                target[idx] = 0
                target[idx, :links] = value
            return
        storage = self._storage[name]
        idx_t = torch.from_numpy(idx).to(self.device)
        value_t = torch.from_numpy(np.ascontiguousarray(value)).to(self.device)
        if links is None:
            storage[idx_t] = value_t
        else:
            storage[idx_t] = 0
            storage[idx_t, :links] = value_t

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement."""
        if not isinstance(batch_size, int) or isinstance(batch_size, bool) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1; got {batch_size!r}")
        size = len(self)
        if size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = torch.randint(size, (batch_size,), generator=self._generator).to(self.device)  # [B]
        # index_select rather than storage[idx]: the same rows, with less per-call work
        # (docs/benchmarks.md, "What was done").
        return Batch(*(torch.index_select(self._storage[name], 0, idx) for name in self._fields))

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

    def load_state_dict(self, state: dict[str, Any], *, grow: bool = False) -> None:
        """Restore :meth:`state_dict` exactly (same sizes required).

        Args:
            state: what :meth:`state_dict` returned.
            grow: also accept the state of a smaller buffer that never overwrote a transition
                (``total_added <= capacity``): it then sits in this larger one exactly as it would
                had this one been filled from the start (same rows, pointer and sampling).
        """
        for key in ("capacity", "n_max", "token_dim", "global_dim"):
            if key == "capacity" and grow and state[key] < self.capacity:
                if int(state["total_added"]) > state[key]:
                    raise ValueError(
                        f"cannot grow a replay buffer that has overwritten transitions (capacity "
                        f"{state[key]}, {state['total_added']} added) into capacity {self.capacity}"
                    )
                continue
            if state[key] != getattr(self, key):
                raise ValueError(
                    f"replay state has {key}={state[key]}; this buffer has {getattr(self, key)}"
                )
        self.total_added = int(state["total_added"])
        if state["capacity"] == self.capacity:
            self._ptr = int(state["ptr"])
            self._full = bool(state["full"])
        else:  # grown: nothing was overwritten, so the rows are 0 .. total_added - 1
            self._ptr = self.total_added % self.capacity
            self._full = self.total_added >= self.capacity
        size = len(self)
        for name, t in self._storage.items():
            saved = state["storage"].get(name)
            if saved is None:
                raise ValueError(
                    f"replay state has no field {name!r} (it was saved by a buffer without "
                    "discounts: resume with the run's own sac.n_step)"
                )
            if saved.shape[0] != size or saved.shape[1:] != t.shape[1:] or saved.dtype != t.dtype:
                raise ValueError(
                    f"replay state field {name!r} has {saved.dtype} {tuple(saved.shape)}; expected "
                    f"{t.dtype} {(size, *t.shape[1:])}"
                )
            t.zero_()
            t[:size] = saved.to(self.device)
        self._generator.set_state(state["generator"])

    @staticmethod
    def _float(x: ArrayLike, name: str) -> np.ndarray:
        a = _numpy(x)
        if not (np.issubdtype(a.dtype, np.floating) or a.dtype in (np.int32, np.int64)):
            raise ValueError(f"{name} must be numeric; got {a.dtype}")
        a = a.astype(np.float32, copy=False)
        if not np.isfinite(a).all():
            raise ValueError(f"{name} holds NaN or inf")
        return a

    @staticmethod
    def _bool(x: ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
        a = _numpy(x)
        if a.dtype != np.bool_:
            raise ValueError(f"{name} must be a bool array; got {a.dtype}")
        ReplayBuffer._check_shape(a, shape, name)
        return a

    @staticmethod
    def _check_shape(a: np.ndarray, shape: tuple[int, ...], name: str) -> None:
        if tuple(a.shape) != shape:
            raise ValueError(f"{name} must have shape {list(shape)}; got {list(a.shape)}")


def _numpy(x: ArrayLike | int | float | list[Any]) -> np.ndarray:
    """A NumPy view of a CPU tensor or array (a host copy of a device tensor)."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)
