"""One episode of a single arm rendered to a GIF (PyBullet's headless software renderer).

Frames are top-down views; with ``every=2`` at ``fps=30`` the GIF plays the 60 Hz control rate
in real time. The rollout stops when the episode ends. A policy is any
``Callable[[np.ndarray], np.ndarray]`` (flat observation ``[4N + 1]`` -> action ``[N]`` in
radians), or the name of one of :data:`POLICIES`. The command line is :mod:`morph.render`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from morph.envs.reacher import RENDER_SIZE, PlanarReacherEnv
from morph.envs.scripted import ScriptedReacher
from morph.envs.task import HORIZON
from morph.morphology import THETA_MAX, Morphology, parse_spec

Policy = Callable[[np.ndarray], np.ndarray]
"""Flat observation ``[4N + 1]`` -> action ``[N]`` in radians."""


def random_policy(n_links: int, seed: int) -> Policy:
    """Uniform random actions in ``[-THETA_MAX, THETA_MAX]`` from a seeded generator."""
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        return rng.uniform(-THETA_MAX, THETA_MAX, size=n_links).astype(np.float32)

    return act


def scripted_policy(n_links: int, seed: int) -> Policy:
    """The damped-least-squares controller :class:`morph.envs.ScriptedReacher` (deterministic)."""
    return ScriptedReacher(n_links)


POLICIES: dict[str, Callable[[int, int], Policy]] = {
    "random": random_policy,
    "scripted": scripted_policy,
}
"""Named policies of the CLI: ``name -> factory(n_links, seed)``."""


def _frame(env: PlanarReacherEnv) -> np.ndarray:
    frame = env.render()
    assert frame is not None  # the env is in rgb_array mode
    return frame


@dataclass(frozen=True)
class RolloutSummary:
    """What :func:`render_rollout` did.

    Attributes:
        path: the GIF written.
        steps: control steps taken.
        frames: frames in the GIF.
        success: whether the episode ended in success.
        episode_return: sum of the rewards.
    """

    path: Path
    steps: int
    frames: int
    success: bool
    episode_return: float


def render_rollout(
    morphology: Morphology | str,
    out: str | Path,
    policy: str | Policy = "scripted",
    *,
    steps: int = HORIZON,
    seed: int = 0,
    size: int = RENDER_SIZE,
    fps: float = 30.0,
    every: int = 2,
) -> RolloutSummary:
    """Run one episode and write it as a GIF.

    Args:
        morphology: the arm (a :class:`Morphology` or spec string).
        out: the GIF path (must end in ``.gif``).
        policy: a name in :data:`POLICIES` or a callable (see :data:`Policy`).
        steps: most control steps to run (the episode may end sooner).
        seed: env seed (and the random policy's).
        size: frame side in pixels.
        fps: GIF frame rate.
        every: keep every ``every``-th step's frame (the first and last are always kept).

    Raises:
        ValueError: for a bad morphology, policy name, path or number.
        OSError: when the GIF cannot be written.
    """
    arm = parse_spec(morphology)
    out = Path(out)
    if out.suffix.lower() != ".gif":
        raise ValueError(f"out must be a .gif path; got {str(out)!r}")
    for name, value in (("steps", steps), ("every", every)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer; got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive; got {fps}")
    if isinstance(policy, str):
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r}; expected one of {', '.join(POLICIES)}")
        act = POLICIES[policy](arm.n_links, seed)
    else:
        act = policy
    env = PlanarReacherEnv(arm, horizon=max(steps, 1), render_mode="rgb_array", render_size=size)
    try:
        obs, _ = env.reset(seed=seed)
        frames = [_frame(env)]
        total = 0.0
        success = False
        taken = 0
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            taken = t + 1
            done = terminated or truncated
            if done or taken % every == 0 or taken == steps:
                frames.append(_frame(env))
            if done:
                success = bool(info["is_success"])
                break
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return RolloutSummary(out, taken, len(frames), success, total)
