"""The one place that fixes the data layout between the simulation and the agent.

Single arm (:class:`morph.envs.PlanarReacherEnv`, ``gymnasium.make("morph/PlanarReacher-v0")``)
-------------------------------------------------------------------------------------------------
Observation, ``float32``, shape ``(4 * N + GLOBAL_DIM,)``::

    [p1x, p1y, g1x, g1y,  p2x, p2y, g2x, g2y,  ...,  pNx, pNy, gNx, gNy,  hold]

* ``p_i``: end point of link ``i`` (base to tip) in metres, relative to the base joint;
* ``g_i = g - p_i``: the goal centre ``g`` relative to that end point, in metres;
* ``hold``: consecutive steps the fingertip has been inside the goal square, divided by
  ``HOLD_STEPS`` (so 1.0 on the step that succeeds).

Action, ``float32``, shape ``(N,)``: each joint's angular perturbation in radians, within
``[-THETA_MAX, THETA_MAX]`` (:data:`morph.morphology.THETA_MAX`).

K arms at once (:class:`morph.envs.MultiMorphologyVectorEnv`)
--------------------------------------------------------------
The flat observation is split per link and padded to ``N_max`` (the largest link count the vector
env can hold)::

    tokens   float32 [K, N_max, TOKEN_DIM]   row i = (p_i, g - p_i); padded rows are 0
    mask     bool    [K, N_max]              True = real link; real links come first
    globals  float32 [K, GLOBAL_DIM]         (hold,)

Actions are ``float32 [K, N_max]`` in radians; entries where ``mask`` is False are ignored (never
reach the simulator). ``step`` returns ``(obs, reward [K], terminated [K], truncated [K], infos)``
where ``obs`` is a :class:`VecObs`. An arm whose episode ended is reset at once; the observation of
its last step is kept in ``infos["final_obs"]`` (a :class:`VecObs` over all K arms, valid where
``terminated | truncated``), so the agent bootstraps from the true next state. ``terminated`` means
success (no bootstrap); ``truncated`` means the time limit (bootstrap).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

TOKEN_DIM: int = 4
"""Features per link token: ``(p_x, p_y, g_x - p_x, g_y - p_y)``."""

GLOBAL_DIM: int = 1
"""Features shared by the whole arm: ``(hold,)``."""

HOLD_STEPS: int = 50
"""Consecutive steps in the goal square that make a success."""

SUCCESS_BONUS: float = 250.0
"""Reward added on the step that completes ``HOLD_STEPS``."""


@dataclass(frozen=True)
class VecEnvSpec:
    """The data contract of a vector env, read by whatever consumes its data (the trainer, the
    replay buffer, evaluation) rather than each importing this module's constants.

    Attributes:
        token_dim: features per link token (``tokens [K, N_max, token_dim]``).
        global_dim: features per arm (``globals [K, global_dim]``).
        n_max: the padded link count of observations and actions.
        action_scale: radians per unit of action: a policy's ``[-1, 1]`` output times this is
            what :meth:`~morph.envs.MultiMorphologyVectorEnv.step` takes.
    """

    token_dim: int
    global_dim: int
    n_max: int
    action_scale: float


class VecObs(NamedTuple):
    """Padded observation of K arms (see the module docstring)."""

    tokens: np.ndarray  # [K, N_max, TOKEN_DIM] float32
    mask: np.ndarray  # [K, N_max] bool
    globals: np.ndarray  # [K, GLOBAL_DIM] float32


def split_flat_obs(obs: np.ndarray, n_links: int) -> tuple[np.ndarray, np.ndarray]:
    """Split one arm's flat observation into ``tokens [N, TOKEN_DIM]`` and ``globals [G]``."""
    expected = TOKEN_DIM * n_links + GLOBAL_DIM
    if obs.shape != (expected,):
        raise ValueError(
            f"flat observation of a {n_links}-link arm must have shape ({expected},); got {obs.shape}"
        )
    return obs[: TOKEN_DIM * n_links].reshape(n_links, TOKEN_DIM), obs[TOKEN_DIM * n_links :]


def pad_flat_obs(flat: list[np.ndarray], n_links: list[int], n_max: int) -> VecObs:
    """Pad a list of flat single-arm observations into a :class:`VecObs` with ``N_max = n_max``."""
    k = len(flat)
    tokens = np.zeros((k, n_max, TOKEN_DIM), dtype=np.float32)  # [K, N_max, 4]
    mask = np.zeros((k, n_max), dtype=bool)  # [K, N_max]
    globals_ = np.zeros((k, GLOBAL_DIM), dtype=np.float32)  # [K, G]
    for i, (obs, n) in enumerate(zip(flat, n_links, strict=True)):
        if n > n_max:
            raise ValueError(f"arm {i} has {n} links, more than N_max={n_max}")
        t, g = split_flat_obs(obs, n)
        tokens[i, :n] = t
        mask[i, :n] = True
        globals_[i] = g
    return VecObs(tokens, mask, globals_)
