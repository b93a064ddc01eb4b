"""``PlanarReacherEnv``: one planar N-link arm reaching a square goal, simulated in PyBullet.

The observation and action layouts are fixed by :mod:`morph.layout`; the task rules and their
constants are in :mod:`morph.envs.task`; the physics (rates, servo gains, solver) in
:mod:`morph.envs.physics`. Registered as ``morph/PlanarReacher-v0`` by ``import morph.envs``::

    env = gymnasium.make("morph/PlanarReacher-v0", morphology="env3")

The time limit (:data:`morph.envs.task.HORIZON` steps, or ``horizon=``) is inside the env, so a bare
``PlanarReacherEnv`` and :class:`morph.envs.MultiMorphologyVectorEnv` truncate alike.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from morph.envs import physics
from morph.envs.bullet import p
from morph.envs.task import HORIZON, ReachEpisode, check_action, goal_side
from morph.morphology import THETA_MAX, Morphology, parse_spec

RENDER_SIZE: int = 240
"""Default side of the square ``rgb_array`` frame, in pixels."""

RENDER_MARGIN: float = 1.1
"""The top-down view shows ``[-m * reach, m * reach]`` in x and y, with this ``m``."""

RENDER_FOV: float = 10.0
"""Vertical field of view of the top-down camera in degrees: narrow, so nearly orthographic."""

_GOAL_RGBA = (0.15, 0.75, 0.25, 1.0)
_GOAL_Z = -0.05  # the goal marker lies below the arm (links have radius 0.02 m at z = 0)


class PlanarReacherEnv(gym.Env[np.ndarray, np.ndarray]):
    """A planar N-link arm whose fingertip must stay in a square goal for 50 steps.

    Args:
        morphology: the arm, as a :class:`Morphology` or a spec string (``"env3"``,
            ``"1-1.5-0.5+U"``; see :func:`morph.morphology.parse_spec`).
        horizon: steps after which an episode is truncated.
        render_mode: ``None`` or ``"rgb_array"`` (a top-down frame from PyBullet's software
            renderer, headless).
        render_size: side of the square frame in pixels.

    Raises:
        ValueError: for an unknown preset, a malformed spec, a bad horizon or render mode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / physics.CONTROL_DT)}

    def __init__(
        self,
        morphology: Morphology | str = "env1",
        horizon: int = HORIZON,
        render_mode: str | None = None,
        render_size: int = RENDER_SIZE,
    ) -> None:
        self.morphology = parse_spec(morphology)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}; "
                f"got {render_mode!r}"
            )
        if isinstance(render_size, bool) or not isinstance(render_size, int) or render_size < 16:
            raise ValueError(f"render_size must be an integer >= 16 pixels; got {render_size!r}")
        self.render_mode = render_mode
        self.render_size = render_size
        self._task = ReachEpisode(self.morphology, horizon)
        self.horizon = self._task.horizon
        n = self.morphology.n_links
        self.n_links = n
        reach = self.morphology.reach
        slack = 1e-6 * reach
        # Per link: p_i within the reach disc, g - p_i within twice that; then hold in [0, 1].
        low = np.array([-reach, -reach, -2 * reach, -2 * reach] * n + [0.0]) - slack  # [4N + 1]
        high = np.array([reach, reach, 2 * reach, 2 * reach] * n + [1.0]) + slack  # [4N + 1]
        self.observation_space = gym.spaces.Box(
            low.astype(np.float32), high.astype(np.float32), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(-THETA_MAX, THETA_MAX, shape=(n,), dtype=np.float32)
        self._client = physics.connect()
        self._arm = physics.Arm(self._client, self.morphology)
        self._started = False
        self._ended = False
        self._goal_body: int | None = None
        self._camera: tuple[list[float], list[float]] | None = None

    @property
    def client_id(self) -> int:
        """The PyBullet ``physicsClientId`` of this env (-1 once closed)."""
        return self._client

    @property
    def body_id(self) -> int:
        """The PyBullet body id of the arm (joints ``0 ... N-1``, fingertip link ``N``)."""
        return self._arm.body

    @property
    def joint_angles(self) -> list[float]:
        """The joint angles in radians at the end of the last step (or reset), base to tip."""
        return list(self._task.angles)

    @property
    def goal(self) -> tuple[float, float]:
        """The goal centre in metres, relative to the base joint."""
        return self._task.goal

    def _check_open(self) -> None:
        if self._client < 0:
            raise RuntimeError("this PlanarReacherEnv is closed; make a new one")

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: random initial angles (at rest) and a random goal.

        Args:
            seed: reseeds ``self.np_random`` (the source of every random draw: initial angles,
                goal, joint noise); the same seed gives the same episode.
            options: unused.
        """
        self._check_open()
        super().reset(seed=seed)
        self._arm.reset(self._task.reset(self.np_random))
        self._started = True
        self._ended = False
        if self._goal_body is not None:
            self._place_goal()
        return self._task.observation()

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one action (per-joint angular perturbations in radians) for one control step.

        Raises:
            ValueError: if ``action`` does not have shape ``(N,)`` or is not finite.
            RuntimeError: before the first ``reset()``, and after a step that returned
                ``terminated`` or ``truncated`` until the next ``reset()`` (stepping on would pay
                the success reward again), as gymnasium's ``OrderEnforcing`` expects.
        """
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError("the episode has ended (terminated or truncated); call reset()")
        theta = check_action(action, self.n_links)
        self._arm.command(self._task.targets(theta, self.np_random))
        physics.step(self._client)
        obs, reward, terminated, truncated, info = self._task.update(self._arm.angles())
        self._ended = terminated or truncated
        return obs, reward, terminated, truncated, info

    # --- rendering -------------------------------------------------------------------------------

    def _place_goal(self) -> None:
        assert self._goal_body is not None
        gx, gy = self._task.goal
        p.resetBasePositionAndOrientation(
            self._goal_body, [gx, gy, _GOAL_Z], [0, 0, 0, 1], physicsClientId=self._client
        )

    def _make_goal_marker(self) -> None:
        half = 0.5 * goal_side(self.morphology)
        shape = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=[half, half, 0.001],
            rgbaColor=list(_GOAL_RGBA),
            physicsClientId=self._client,
        )
        # Visual only (no collision shape, no mass): it never touches the dynamics.
        self._goal_body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=shape,
            physicsClientId=self._client,
        )
        self._place_goal()
        # A camera far above the base with a narrow field of view that spans the margin box.
        half_width = RENDER_MARGIN * self.morphology.reach
        height = half_width / math.tan(math.radians(0.5 * RENDER_FOV))
        view = p.computeViewMatrix(
            cameraEyePosition=[0.0, 0.0, height],
            cameraTargetPosition=[0.0, 0.0, 0.0],
            cameraUpVector=[0.0, 1.0, 0.0],
            physicsClientId=self._client,
        )
        projection = p.computeProjectionMatrixFOV(
            RENDER_FOV, 1.0, height - 1.0, height + 1.0, physicsClientId=self._client
        )
        self._camera = (list(view), list(projection))

    def render(self) -> np.ndarray | None:
        """A top-down ``(H, W, 3)`` uint8 frame of the arm and the goal (``rgb_array`` mode).

        The image's x axis is the world's x, its up direction the world's y; the view spans
        ``RENDER_MARGIN * reach`` either side of the base. Returns None without a render mode.
        """
        self._check_open()
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._goal_body is None:
            self._make_goal_marker()
        assert self._camera is not None
        view, projection = self._camera
        size = self.render_size
        _, _, rgba, _, _ = p.getCameraImage(
            size,
            size,
            viewMatrix=view,
            projectionMatrix=projection,
            shadow=0,
            lightDirection=[0.3, 0.3, 1.0],
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self._client,
        )
        frame = np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)  # [H, W, 4]
        return np.ascontiguousarray(frame[:, :, :3])  # [H, W, 3]

    def close(self) -> None:
        """Disconnect the physics client (safe to call more than once)."""
        if self._client >= 0:
            physics.disconnect(self._client)
            self._client = -1
        super().close()

    def __del__(self) -> None:
        # Best effort: a client left open by a forgotten close() goes with the env.
        client = getattr(self, "_client", -1)
        if client >= 0:
            with contextlib.suppress(Exception):
                physics.disconnect(client)
