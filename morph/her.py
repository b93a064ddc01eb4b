"""Hindsight goal relabelling for the reach task (Andrychowicz et al. 2017).

When an arm's episode ends, each of its transitions ``t`` is copied ``k`` times with the goal
replaced by one drawn from what the same episode did later, at a step ``t' > t`` drawn uniformly:

* ``"future"`` (the paper's strategy): the fingertip position at ``t'``;
* ``"window"``: the centre of the fingertip's bounding box over the :data:`HOLD_STEPS` steps that
  end at ``t'``. The reach task pays its bonus only after the fingertip stayed ``HOLD_STEPS``
  consecutive steps inside the goal square, which an exploring arm that jitters around one place
  rarely does around any single point it visited; it does around the centre of its jitter
  whenever the jitter fits in the square, so this goal turns such stretches into relabelled
  successes (the "future" goal needs the jitter to fit in half the square).

Everything that depends on the goal is recomputed from the stored fingertip trajectory
exactly as :class:`morph.envs.task.ReachEpisode` computes it, so a relabelled transition is one
the env could have produced with that goal (the arm's motion does not depend on the goal):

* the link tokens ``(p_i, g' - p_i)`` of ``s`` and ``s'``;
* the hold counter: it counts the consecutive steps, from the episode's start, with the fingertip
  inside the goal square of side ``GOAL_SIZE * reach`` (``s``'s and ``s'``'s globals, ``hold / 50``);
* the reward ``-|g' - tip| / reach``, plus ``SUCCESS_BONUS`` on the step the counter reaches
  ``HOLD_STEPS``, where ``terminated`` is True; ``truncated`` where the horizon ends the episode
  without success. Transitions after a relabelled success are dropped: with that goal the episode
  would have ended there.

Fingertips are read from the float32 tokens, so the recomputed values agree with the env's float64
arithmetic to float32 rounding (checked against the env in ``tests/test_her.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morph.envs.task import HORIZON, goal_side
from morph.layout import GLOBAL_DIM, HOLD_STEPS, SUCCESS_BONUS, TOKEN_DIM, VecObs
from morph.morphology import Morphology
from morph.sac.config import HER_STRATEGIES


@dataclass
class EpisodeRecord:
    """One arm's episode so far: what relabelling needs (tokens of every state, the actions)."""

    morphology: Morphology
    group: int
    tokens: list[np.ndarray] = field(default_factory=list)
    """``[n_max, F]`` float32 tokens of ``s_0, s_1, ...`` (the last one: the final observation)."""
    actions: list[np.ndarray] = field(default_factory=list)
    """``[n_max]`` float32 unit actions of transitions ``0, 1, ...``."""

    def state(self) -> dict[str, object]:
        """Plain values and tensors-to-be for a checkpoint (see :meth:`from_state`)."""
        return {
            "morphology": {
                "lengths": list(self.morphology.lengths),
                "noise_u": None
                if self.morphology.noise_u is None
                else list(self.morphology.noise_u),
                "beta": self.morphology.beta,
            },
            "group": self.group,
            "tokens": [t.tolist() for t in self.tokens],
            "actions": [a.tolist() for a in self.actions],
        }

    @classmethod
    def from_state(cls, state: dict[str, object]) -> EpisodeRecord:
        """Inverse of :meth:`state`."""
        m = state["morphology"]
        assert isinstance(m, dict)
        noise = m["noise_u"]
        morphology = Morphology(
            tuple(m["lengths"]),
            noise_u=None if noise is None else (float(noise[0]), float(noise[1])),
            beta=m["beta"],
        )
        tokens = state["tokens"]
        actions = state["actions"]
        assert isinstance(tokens, list) and isinstance(actions, list)
        return cls(
            morphology,
            int(state["group"]),  # type: ignore[call-overload]
            [np.asarray(t, dtype=np.float32) for t in tokens],
            [np.asarray(a, dtype=np.float32) for a in actions],
        )


@dataclass(frozen=True)
class Relabelled:
    """Relabelled transitions, ready for :meth:`morph.buffer.ReplayBuffer.add`."""

    obs: VecObs
    actions: np.ndarray  # [M, N_max] float32 unit actions
    reward: np.ndarray  # [M] float32
    next_obs: VecObs
    terminated: np.ndarray  # [M] bool
    truncated: np.ndarray  # [M] bool
    group: np.ndarray  # [M] int64
    step: np.ndarray  # [M] int64, the index of the transition in its episode (for checks)

    def __len__(self) -> int:
        return int(self.reward.shape[0])


def hold_counts(tips: np.ndarray, goals: np.ndarray, half_side: float) -> np.ndarray:
    """The env's hold counter at every step of an episode, for each of several goals.

    Args:
        tips: ``[T + 1, 2]`` fingertip positions of states ``0 ... T``.
        goals: ``[M, 2]`` goal centres.
        half_side: half the goal square's side.

    Returns:
        ``[M, T + 1]`` int: consecutive steps inside the square up to each step (0 at step 0,
        where the env resets the counter).
    """
    inside = (np.abs(tips[None, :, :] - goals[:, None, :]) <= half_side).all(axis=-1)  # [M, T+1]
    inside[:, 0] = False
    steps = np.arange(tips.shape[0])  # [T + 1]
    last_out = np.maximum.accumulate(np.where(inside, 0, steps[None, :]), axis=1)  # [M, T+1]
    return steps[None, :] - last_out


def _check_strategy(strategy: str) -> None:
    if strategy not in HER_STRATEGIES:
        raise ValueError(f"strategy must be one of {HER_STRATEGIES}; got {strategy!r}")


def window_centres(tips: np.ndarray, span: int = HOLD_STEPS) -> np.ndarray:
    """Centre of the fingertip's bounding box over the ``span`` steps ending at each step.

    Args:
        tips: ``[T + 1, 2]`` fingertip positions of states ``0 ... T``.
        span: the window's length; a window never reaches back past step 1 (the hold counter is
            0 at the reset state, so step 0 never counts towards a hold).

    Returns:
        ``[T + 1, 2]``: row ``e`` is the centre of ``tips[max(1, e - span + 1) ... e]`` (row 0:
        ``tips[0]``). A goal there is held at step ``e`` exactly when that box fits in the goal
        square and the window is ``span`` steps long.
    """
    low, high = tips.copy(), tips.copy()  # [T + 1, 2] each
    ends = np.arange(tips.shape[0])  # [T + 1]
    for back in range(1, span):
        start = ends - back  # [T + 1]
        ok = start >= 1
        low[ok] = np.minimum(low[ok], tips[start[ok]])
        high[ok] = np.maximum(high[ok], tips[start[ok]])
    return 0.5 * (low + high)


def relabel_episode(
    record: EpisodeRecord,
    k: int,
    rng: np.random.Generator,
    *,
    horizon: int = HORIZON,
    strategy: str = "future",
) -> Relabelled | None:
    """``k`` relabellings of every transition of a finished episode (see the module docstring);
    ``None`` when there is nothing to relabel.

    Args:
        record: the episode, with ``len(tokens) == len(actions) + 1``.
        k: copies per transition.
        rng: draws the future steps.
        horizon: the env's episode length (where an episode without success is truncated).
        strategy: how a relabelled goal is made from the future step: one of
            :data:`HER_STRATEGIES`.
    """
    _check_strategy(strategy)
    steps = len(record.actions)
    if k <= 0 or steps == 0:
        return None
    if len(record.tokens) != steps + 1:
        raise ValueError(
            f"an episode of {steps} transitions needs {steps + 1} states; got {len(record.tokens)}"
        )
    m = record.morphology
    n = m.n_links
    tokens = np.stack(record.tokens)  # [T + 1, N_max, F]
    actions = np.stack(record.actions)  # [T, N_max]
    n_max = tokens.shape[1]
    points = tokens[:, :n, 0:2].astype(np.float64)  # [T + 1, n, 2] link end points
    tips = points[:, n - 1]  # [T + 1, 2]
    t = np.repeat(np.arange(steps), k)  # [M] the transition relabelled
    future = rng.integers(t + 1, steps + 1)  # [M] a later step, uniform in t+1 ... T
    goals = (tips if strategy == "future" else window_centres(tips))[future]  # [M, 2]
    hold = hold_counts(tips, goals, 0.5 * goal_side(m))  # [M, T + 1]
    success = hold >= HOLD_STEPS  # [M, T + 1]
    first = np.where(success.any(axis=1), success.argmax(axis=1), steps + 1)  # [M]
    keep = t + 1 <= first  # no relabelled success before this transition's step
    t, goals, hold, success = t[keep], goals[keep], hold[keep], success[keep]
    if t.size == 0:
        return None
    rows = np.arange(t.size)

    def obs_at(step: np.ndarray) -> VecObs:
        p = points[step]  # [M, n, 2]
        rel = goals[:, None, :] - p  # [M, n, 2]
        tok = np.zeros((step.size, n_max, TOKEN_DIM), dtype=np.float32)  # [M, N_max, F]
        tok[:, :n, 0:2] = p
        tok[:, :n, 2:4] = rel
        glob = np.zeros((step.size, GLOBAL_DIM), dtype=np.float32)  # [M, G]
        glob[:, 0] = hold[rows, step] / HOLD_STEPS
        mask = np.zeros((step.size, n_max), dtype=bool)  # [M, N_max]
        mask[:, :n] = True
        return VecObs(tok, mask, glob)

    nxt = t + 1
    distance = np.hypot(*(goals - tips[nxt]).T)  # [M]
    won = success[rows, nxt]  # [M]
    reward = -distance / m.reach + np.where(won, SUCCESS_BONUS, 0.0)  # [M]
    return Relabelled(
        obs=obs_at(t),
        actions=actions[t].astype(np.float32),
        reward=reward.astype(np.float32),
        next_obs=obs_at(nxt),
        terminated=won,
        truncated=~won & (nxt >= horizon),
        group=np.full(t.size, record.group, dtype=np.int64),
        step=t.astype(np.int64),
    )


class Hindsight:
    """Per-arm episode records of a vector env, relabelled as each episode ends.

    Args:
        k: relabelled copies per transition (``sac.her_future_k``).
        rng: draws the future steps (its own stream, so relabelling leaves every other draw of a
            run unchanged).
        horizon: the env's episode length.
        strategy: the goal strategy (``sac.her_strategy``), one of :data:`HER_STRATEGIES`.
    """

    def __init__(
        self, k: int, rng: np.random.Generator, horizon: int = HORIZON, strategy: str = "future"
    ) -> None:
        _check_strategy(strategy)  # here too, so that a bad value fails before the first episode
        self.k = k
        self.rng = rng
        self.horizon = horizon
        self.strategy = strategy
        self.records: list[EpisodeRecord] = []

    def start(self, obs: VecObs, morphologies: list[Morphology], groups: list[int]) -> None:
        """Begin a record for every arm at its current first observation."""
        self.records = [
            EpisodeRecord(m, g, [obs.tokens[i].copy()])
            for i, (m, g) in enumerate(zip(morphologies, groups, strict=True))
        ]

    def step(
        self,
        actions: np.ndarray,
        stored_next: VecObs,
        done: np.ndarray,
        next_obs: VecObs,
        morphologies: list[Morphology],
        groups: list[int],
    ) -> list[Relabelled]:
        """Record one vector step; relabel the episodes it ended and start their successors.

        Args:
            actions: ``[K, N_max]`` the unit actions taken.
            stored_next: ``s'`` of each transition (the final observation where ``done``).
            done: ``[K]`` terminated or truncated.
            next_obs: the observations after auto-reset (first ones where ``done``).
            morphologies: each arm's morphology after auto-reset (read only where ``done``; may
                be empty when no episode ended).
            groups: their temperature groups (likewise).
        """
        out = []
        for i, record in enumerate(self.records):
            record.actions.append(np.asarray(actions[i], dtype=np.float32).copy())
            record.tokens.append(stored_next.tokens[i].copy())
            if done[i]:
                relabelled = relabel_episode(
                    record, self.k, self.rng, horizon=self.horizon, strategy=self.strategy
                )
                if relabelled is not None:
                    out.append(relabelled)
                self.records[i] = EpisodeRecord(
                    morphologies[i], groups[i], [next_obs.tokens[i].copy()]
                )
        return out

    def state_dict(self) -> dict[str, object]:
        """The records in progress and the generator, for an exact resume."""
        return {
            "records": [r.state() for r in self.records],
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, object]) -> None:
        """Restore :meth:`state_dict`."""
        records = state["records"]
        assert isinstance(records, list)
        self.records = [EpisodeRecord.from_state(r) for r in records]
        rng = state["rng"]
        assert isinstance(rng, dict)
        self.rng.bit_generator.state = rng
