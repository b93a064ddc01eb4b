"""A scripted closed-loop controller: damped-least-squares inverse kinematics toward the goal.

It reads nothing but the flat observation of :mod:`morph.layout` (link end points and the goal
relative to them), so it works on any arm, noisy or not, and serves as a reference policy for
tests and for ``python -m morph.render --policy scripted``.
"""

from __future__ import annotations

import numpy as np

from morph.envs.kinematics import fingertip_jacobian
from morph.layout import TOKEN_DIM
from morph.morphology import THETA_MAX


class ScriptedReacher:
    """Each step, the joint increment that moves the fingertip toward the goal centre.

    ``dq = J^T (J J^T + lambda^2 I)^-1 (gain * (g - tip))``, scaled down as a whole so that no
    joint exceeds ``THETA_MAX`` (the direction is kept). ``J`` is the fingertip Jacobian at the
    observed configuration and ``lambda = damping * reach`` keeps the step bounded near
    singular (stretched or folded) configurations.

    Args:
        n_links: the arm's link count.
        damping: DLS damping as a fraction of the arm's reach.
        gain: fraction of the fingertip error to close per step (1: as fast as possible).
    """

    def __init__(self, n_links: int, damping: float = 0.05, gain: float = 1.0) -> None:
        if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
            raise ValueError(f"n_links must be a positive integer; got {n_links!r}")
        if not damping > 0.0:
            raise ValueError(f"damping must be positive; got {damping}")
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain must lie in (0, 1]; got {gain}")
        self.n_links = n_links
        self.damping = damping
        self.gain = gain

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action ``[N]`` (float32 radians) for one flat observation ``[4N + 1]``."""
        n = self.n_links
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (TOKEN_DIM * n + 1,):
            raise ValueError(
                f"observation of a {n}-link arm must have shape ({TOKEN_DIM * n + 1},); "
                f"got {obs.shape}"
            )
        tokens = obs[: TOKEN_DIM * n].reshape(n, TOKEN_DIM)  # [N, 4]
        points = tokens[:, :2]  # [N, 2]
        goal = points[0] + tokens[0, 2:]  # [2]
        error = self.gain * (goal - points[-1])  # [2]
        jacobian = fingertip_jacobian(points)  # [2, N]
        joints = np.vstack((np.zeros((1, 2)), points))  # [N + 1, 2]
        reach = float(np.linalg.norm(np.diff(joints, axis=0), axis=1).sum())
        lam2 = (self.damping * reach) ** 2
        dq = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + lam2 * np.eye(2), error)  # [N]
        largest = float(np.abs(dq).max())
        if largest > THETA_MAX:
            dq *= THETA_MAX / largest
        return dq.astype(np.float32)
