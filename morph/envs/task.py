"""The reach task of one arm: initial state, goal, noisy servo targets, reward and episode end.

:class:`ReachEpisode` is pure Python bookkeeping (no simulator): the single env and the vector env
both drive their arms through it, which is what makes them agree step for step.

Chosen constants (the paper gives none; see ``docs/env.md``):

* The goal is an axis-aligned square of side :data:`GOAL_SIZE` ``* reach`` (0.2 m for a 1 m
  arm: "the size of the 2D space is proportionally scaled"). 0.2 rather than 0.1, which a
  CPU-sized budget did not learn (``docs/learning.md``). Its centre is drawn uniformly by area
  in the annulus of radii ``[inner_reach + h, reach - h]`` where ``h = side / sqrt(2)`` is half the
  square's diagonal, so the whole square is reachable. Where that annulus is empty (a one-link
  arm, or one long link with short others) the centre sits on the middle radius
  ``(inner_reach + reach) / 2``, which the fingertip can still reach.
* Initial joint angles: joint 1 uniform in ``[-pi, pi]``, the others uniform in
  ``[-pi/2, pi/2]`` (:data:`FIRST_JOINT_RANGE`, :data:`JOINT_RANGE`); the arm starts at rest.
* Reward per step ``-d / reach`` with ``d`` the fingertip-to-goal-centre distance; on the step
  that completes :data:`morph.layout.HOLD_STEPS` consecutive steps with the fingertip inside the
  square (border included), :data:`morph.layout.SUCCESS_BONUS` is added and the episode terminates.
* Episodes are truncated after :data:`HORIZON` steps (``truncated`` is False when the last step
  also succeeds: success wins).
* Actions outside ``[-THETA_MAX, THETA_MAX]`` are clipped to it; non-finite actions or a wrong
  shape raise ``ValueError``.

Random draws, all from the generator handed in (the env's ``np_random``), in this order: at reset
the ``N`` initial angles, then the goal radius and the goal angle; at each step, only for arms with
``noise_u``, one ``U`` per joint.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from morph.envs.kinematics import link_points
from morph.layout import HOLD_STEPS, SUCCESS_BONUS
from morph.morphology import THETA_MAX, Morphology

GOAL_SIZE: float = 0.2
"""Side of the goal square as a fraction of the arm's reach."""

HORIZON: int = 200
"""Steps after which an episode is truncated."""

FIRST_JOINT_RANGE: float = math.pi
"""Joint 1 starts uniformly in ``[-FIRST_JOINT_RANGE, FIRST_JOINT_RANGE]`` radians."""

JOINT_RANGE: float = 0.5 * math.pi
"""Joints 2 ... N start uniformly in ``[-JOINT_RANGE, JOINT_RANGE]`` radians."""


def goal_side(morphology: Morphology) -> float:
    """Side of the goal square for ``morphology``, in metres."""
    return GOAL_SIZE * morphology.reach


def goal_radius_range(morphology: Morphology) -> tuple[float, float]:
    """Smallest and largest distance of the goal centre from the base joint, in metres."""
    half_diagonal = goal_side(morphology) / math.sqrt(2.0)
    lo = morphology.inner_reach + half_diagonal
    hi = morphology.reach - half_diagonal
    if lo > hi:
        lo = hi = 0.5 * (morphology.inner_reach + morphology.reach)
    return lo, hi


def check_horizon(horizon: int) -> int:
    """Validate an episode length."""
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer number of steps; got {horizon!r}")
    return int(horizon)


def check_action(action: Any, n_links: int) -> np.ndarray:
    """Validate one arm's action and clip it to ``[-THETA_MAX, THETA_MAX]``.

    Args:
        action: the requested perturbations, radians, shape ``(n_links,)``.
        n_links: the arm's link count.

    Returns:
        ``[N]`` float64 copy, clipped.

    Raises:
        ValueError: for a wrong shape, a non-numeric value, NaN or inf.
    """
    expected = f"action must have shape ({n_links},): one angular perturbation in radians per joint"
    try:
        theta = np.asarray(action, dtype=np.float64)  # [N]
    except (TypeError, ValueError):
        raise ValueError(f"{expected}; got a non-numeric {type(action).__name__}") from None
    if theta.shape != (n_links,):
        raise ValueError(f"{expected}; got shape {theta.shape}")
    if not np.isfinite(theta).all():
        raise ValueError(f"{expected}, all finite; got {theta.tolist()}")
    return np.clip(theta, -THETA_MAX, THETA_MAX)  # [N]


class ReachEpisode:
    """One arm's episode state and the task rules.

    Args:
        morphology: the arm.
        horizon: steps after which an episode is truncated.
    """

    def __init__(self, morphology: Morphology, horizon: int = HORIZON) -> None:
        self.morphology = morphology
        self.n_links = morphology.n_links
        self.horizon = check_horizon(horizon)
        self.lengths = morphology.lengths
        self.reach = morphology.reach
        self.half_side = 0.5 * goal_side(morphology)
        self.radius_range = goal_radius_range(morphology)
        self.goal = (0.0, 0.0)
        self.angles: list[float] = [0.0] * self.n_links
        self.hold = 0
        self.steps = 0
        self.episode_return = 0.0

    def reset(self, rng: np.random.Generator) -> list[float]:
        """Start an episode: draw initial angles and a goal (in that order).

        Returns:
            The initial joint angles in radians, to place the arm at.
        """
        n = self.n_links
        first = rng.uniform(-FIRST_JOINT_RANGE, FIRST_JOINT_RANGE)
        rest = rng.uniform(-JOINT_RANGE, JOINT_RANGE, size=n - 1)
        self.angles = [float(first), *rest.tolist()]
        lo, hi = self.radius_range
        radius = math.sqrt(rng.uniform(lo * lo, hi * hi))  # uniform by area
        bearing = rng.uniform(-math.pi, math.pi)
        self.goal = (radius * math.cos(bearing), radius * math.sin(bearing))
        self.hold = 0
        self.steps = 0
        self.episode_return = 0.0
        return list(self.angles)

    def targets(self, theta: np.ndarray, rng: np.random.Generator) -> list[float]:
        """Servo targets for a validated, clipped action: ``angles + F(theta) + U``.

        Args:
            theta: ``[N]`` requested perturbations in radians (see :func:`check_action`).
            rng: the generator ``U`` is drawn from (only for arms with ``noise_u``).
        """
        noise_u = self.morphology.noise_u
        u = rng.uniform(noise_u[0], noise_u[1], size=self.n_links) if noise_u is not None else 0.0
        delta = self.morphology.realised_delta(theta, u).tolist()  # [N]
        return [a + d for a, d in zip(self.angles, delta, strict=True)]

    def _features(self, angles: list[float]) -> tuple[list[float], float, float]:
        """The link features ``[p1, g - p1, ..., pN, g - pN]`` and the fingertip-to-goal vector."""
        points = link_points(self.lengths, angles)
        gx, gy = self.goal
        values: list[float] = []
        for i in range(0, 2 * self.n_links, 2):
            px = points[i]
            py = points[i + 1]
            values += (px, py, gx - px, gy - py)
        return values, values[-2], values[-1]

    def observation(self) -> tuple[np.ndarray, dict[str, Any]]:
        """The current observation and info (right after :meth:`reset`: the first ones)."""
        values, dx, dy = self._features(self.angles)
        values.append(self.hold / HOLD_STEPS)
        obs = np.array(values, dtype=np.float32)  # [4N + 1]
        success = self.hold >= HOLD_STEPS
        return obs, {"distance": math.hypot(dx, dy), "hold": self.hold, "is_success": success}

    def state(self) -> dict[str, Any]:
        """The episode's progress as plain Python values (see :meth:`restore`)."""
        return {
            "angles": list(self.angles),
            "goal": list(self.goal),
            "hold": self.hold,
            "steps": self.steps,
            "episode_return": self.episode_return,
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`state` of an episode of the same morphology."""
        angles = [float(a) for a in state["angles"]]
        if len(angles) != self.n_links:
            raise ValueError(
                f"saved episode has {len(angles)} joint angles; this arm has {self.n_links} links"
            )
        self.angles = angles
        gx, gy = (float(v) for v in state["goal"])
        self.goal = (gx, gy)
        self.hold = int(state["hold"])
        self.steps = int(state["steps"])
        self.episode_return = float(state["episode_return"])

    def update(self, angles: list[float]) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance the episode by one step given the joint angles the step ended at.

        Returns:
            ``(observation, reward, terminated, truncated, info)`` as in ``gymnasium.Env.step``.
        """
        self.steps += 1
        self.angles = angles
        values, dx, dy = self._features(angles)
        half = self.half_side
        self.hold = self.hold + 1 if (-half <= dx <= half and -half <= dy <= half) else 0
        values.append(self.hold / HOLD_STEPS)
        obs = np.array(values, dtype=np.float32)  # [4N + 1]
        distance = math.hypot(dx, dy)
        success = self.hold >= HOLD_STEPS
        reward_distance = -distance / self.reach
        reward_success = SUCCESS_BONUS if success else 0.0
        reward = reward_distance + reward_success
        self.episode_return += reward
        truncated = not success and self.steps >= self.horizon
        info = {
            "distance": distance,
            "hold": self.hold,
            "is_success": success,
            "reward_distance": reward_distance,
            "reward_success": reward_success,
        }
        return obs, reward, success, truncated, info
