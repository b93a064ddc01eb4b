"""n-step returns: per-arm queues that turn one-step transitions into m-step ones.

Arm ``k``'s last ``n`` transitions wait in a queue. Once it holds ``n``, its oldest leaves as
``(s_t, a_t, R, s_{t+n}, terminated, truncated, discount)`` with ``R = sum_{j<n} gamma^j r_{t+j}``
and ``discount = gamma^n``. When the episode ends, every queued transition leaves at once, its sum
running to the last step (``m`` steps left, ``discount = gamma^m``), with the episode's ``s'``
(the final observation), ``terminated`` and ``truncated``: a success is not bootstrapped (the
target ignores the discount), a time limit is bootstrapped from the final observation, as the
one-step target does.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from morph.layout import VecObs


@dataclass(frozen=True)
class Step:
    """One arm's one-step transition (arrays of that arm, padded to ``n_max``)."""

    tokens: np.ndarray  # [N_max, F]
    mask: np.ndarray  # [N_max]
    globals: np.ndarray  # [G]
    action: np.ndarray  # [N_max]
    reward: float
    next_tokens: np.ndarray  # [N_max, F]
    next_globals: np.ndarray  # [G]
    terminated: bool
    truncated: bool
    group: int


@dataclass(frozen=True)
class Emitted:
    """m-step transitions of several arms, ready for :meth:`morph.buffer.ReplayBuffer.add`."""

    obs: VecObs
    actions: np.ndarray  # [M, N_max]
    reward: np.ndarray  # [M] float32
    next_obs: VecObs
    terminated: np.ndarray  # [M] bool
    truncated: np.ndarray  # [M] bool
    group: np.ndarray  # [M] int64
    discount: np.ndarray  # [M] float32


class NStepQueues:
    """One queue per arm (see the module docstring).

    Args:
        n: the return's length (``sac.n_step``).
        gamma: the discount (``sac.gamma``).
        num_envs: the arms K.
    """

    def __init__(self, n: int, gamma: float, num_envs: int) -> None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n must be an int >= 1; got {n!r}")
        self.n = n
        self.gamma = float(gamma)
        self.queues: list[deque[Step]] = [deque() for _ in range(num_envs)]

    def push(
        self,
        obs: VecObs,
        actions: np.ndarray,
        reward: np.ndarray,
        stored_next: VecObs,
        terminated: np.ndarray,
        truncated: np.ndarray,
        group: np.ndarray,
    ) -> Emitted | None:
        """Queue one vector step; return the transitions it completes (``None``: none yet)."""
        out: list[tuple[Step, float, Step, int]] = []
        for k, queue in enumerate(self.queues):
            queue.append(
                Step(
                    obs.tokens[k].copy(),
                    obs.mask[k].copy(),
                    obs.globals[k].copy(),
                    np.asarray(actions[k], dtype=np.float32).copy(),
                    float(reward[k]),
                    stored_next.tokens[k].copy(),
                    stored_next.globals[k].copy(),
                    bool(terminated[k]),
                    bool(truncated[k]),
                    int(group[k]),
                )
            )
            if terminated[k] or truncated[k]:
                while queue:
                    out.append(self._fold(queue))
                    queue.popleft()
            elif len(queue) == self.n:
                out.append(self._fold(queue))
                queue.popleft()
        if not out:
            return None
        first = [s for s, _, _, _ in out]
        last = [e for _, _, e, _ in out]
        return Emitted(
            obs=VecObs(
                np.stack([s.tokens for s in first]),
                np.stack([s.mask for s in first]),
                np.stack([s.globals for s in first]),
            ),
            actions=np.stack([s.action for s in first]),
            reward=np.array([r for _, r, _, _ in out], dtype=np.float32),
            next_obs=VecObs(
                np.stack([e.next_tokens for e in last]),
                np.stack([s.mask for s in first]),
                np.stack([e.next_globals for e in last]),
            ),
            terminated=np.array([e.terminated for e in last]),
            truncated=np.array([e.truncated for e in last]),
            group=np.array([s.group for s in first], dtype=np.int64),
            discount=np.array([self.gamma**m for _, _, _, m in out], dtype=np.float32),
        )

    def _fold(self, queue: deque[Step]) -> tuple[Step, float, Step, int]:
        """``(first step, discounted sum of the queue's rewards, last step, steps m)``."""
        total = 0.0
        for j, step in enumerate(queue):
            total += self.gamma**j * step.reward
        return queue[0], total, queue[-1], len(queue)

    def state_dict(self) -> dict[str, object]:
        """The queued steps as plain values, for an exact resume."""
        return {
            "n": self.n,
            "queues": [
                [
                    {
                        "tokens": s.tokens.tolist(),
                        "mask": s.mask.tolist(),
                        "globals": s.globals.tolist(),
                        "action": s.action.tolist(),
                        "reward": s.reward,
                        "next_tokens": s.next_tokens.tolist(),
                        "next_globals": s.next_globals.tolist(),
                        "terminated": s.terminated,
                        "truncated": s.truncated,
                        "group": s.group,
                    }
                    for s in queue
                ]
                for queue in self.queues
            ],
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore :meth:`state_dict`."""
        if state["n"] != self.n:
            raise ValueError(f"saved n-step queues have n={state['n']}; this run has n={self.n}")
        queues = state["queues"]
        assert isinstance(queues, list)
        if len(queues) != len(self.queues):
            raise ValueError(
                f"saved n-step queues of {len(queues)} arms; this run has {len(self.queues)}"
            )
        f32 = np.float32
        self.queues = [
            deque(
                Step(
                    np.asarray(d["tokens"], f32),
                    np.asarray(d["mask"], bool),
                    np.asarray(d["globals"], f32),
                    np.asarray(d["action"], f32),
                    float(d["reward"]),
                    np.asarray(d["next_tokens"], f32),
                    np.asarray(d["next_globals"], f32),
                    bool(d["terminated"]),
                    bool(d["truncated"]),
                    int(d["group"]),
                )
                for d in queue
            )
            for queue in queues
        ]
