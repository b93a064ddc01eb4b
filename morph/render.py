"""Render one episode of an arm to a GIF: ``python -m morph.render``.

::

    python -m morph.render --morphology env8 --out arm.gif [--policy random|scripted]
                           [--steps 200] [--seed 0] [--size 240] [--fps 30] [--every 2]
                           [--checkpoint RUN_DIR_CHECKPOINT_OR_POLICY_FILE]

Frames are top-down views from PyBullet's software renderer (headless); ``--every 2`` at
``--fps 30`` plays the 60 Hz control rate in real time. The rollout stops when the episode ends.

To render another policy from Python, pass any ``Callable[[np.ndarray], np.ndarray]`` (flat
observation ``[4N + 1]`` -> action ``[N]`` in radians) as ``policy`` to :func:`render_rollout`.
``--checkpoint`` wraps a trained agent this way (:func:`checkpoint_policy`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from morph.cli import HelpFormatter
from morph.envs.reacher import RENDER_SIZE, PlanarReacherEnv
from morph.envs.scripted import ScriptedReacher
from morph.envs.task import HORIZON
from morph.layout import pad_flat_obs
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


def checkpoint_policy(path: Path, n_links: int) -> Policy:
    """A trained agent (deterministic actions): a policy file (:mod:`morph.export`), loaded with
    :func:`morph.export.load_policy`, or a checkpoint or run directory, loaded with
    :func:`morph.evaluate.load_agent`.

    Raises:
        ValueError: if the agent code is not available or the file is not a checkpoint.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(
            f"checkpoint {str(path)!r} does not exist; expected a run directory or file"
        )
    if path.is_file():
        from morph.checkpoint import load_checkpoint
        from morph.export import POLICY_FORMAT, load_policy

        if load_checkpoint(path).get("kind") == POLICY_FORMAT:
            return load_policy(path, radians=True)  # flat [4N + 1] -> [N] radians
    try:
        from morph.evaluate import load_agent
    except ImportError as err:
        raise ValueError(
            f"--checkpoint is not available: morph.evaluate.load_agent cannot be imported ({err})"
        ) from None
    try:
        agent, checkpoint = load_agent(path)
    except FileNotFoundError as err:
        raise ValueError(str(err)) from None
    n_max = max(n_links, int(checkpoint.get("n_max") or n_links))

    def act(obs: np.ndarray) -> np.ndarray:
        vec = pad_flat_obs([np.asarray(obs, dtype=np.float32)], [n_links], n_max)
        unit = agent.act_np(vec, deterministic=True)  # [1, N_max] in [-1, 1]
        return (unit[0, :n_links] * THETA_MAX).astype(np.float32)

    return act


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


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="python -m morph.render",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--morphology", required=True, help="the arm: a preset (env1 ... env9) or a spec string"
    )
    parser.add_argument("--out", required=True, type=Path, help="the GIF to write")
    parser.add_argument(
        "--policy",
        default="scripted",
        choices=sorted(POLICIES),
        help="a built-in policy: the scripted reference controller or uniform random actions",
    )
    parser.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="a trained agent instead of --policy: a run directory, checkpoint or policy file "
        "(default: none)",
    )
    parser.add_argument(
        "--steps", type=int, default=HORIZON, help="most control steps (the episode may end sooner)"
    )
    parser.add_argument("--seed", type=int, default=0, help="env seed (and the random policy's)")
    parser.add_argument("--size", type=int, default=RENDER_SIZE, help="frame side in pixels")
    parser.add_argument("--fps", type=float, default=30.0, help="GIF frame rate")
    parser.add_argument(
        "--every",
        type=int,
        default=2,
        help="keep every n-th step's frame (the first and last are always kept)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command-line interface; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        arm = parse_spec(args.morphology)
        policy: str | Policy = args.policy
        if args.checkpoint is not None:
            policy = checkpoint_policy(args.checkpoint, arm.n_links)
        summary = render_rollout(
            arm,
            args.out,
            policy,
            steps=args.steps,
            seed=args.seed,
            size=args.size,
            fps=args.fps,
            every=args.every,
        )
    except (ValueError, OSError) as err:
        parser.error(str(err))
    outcome = "success" if summary.success else "no success"
    print(
        f"wrote {summary.path} ({summary.frames} frames): {arm.label}, {summary.steps} steps, "
        f"{outcome}, return {summary.episode_return:.1f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
