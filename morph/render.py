"""Render one episode of an arm to a GIF: ``python -m morph.render``.

::

    python -m morph.render --morphology env8 --out arm.gif [--policy random|scripted]
                           [--steps 200] [--seed 0] [--size 240] [--fps 30] [--every 2]
                           [--checkpoint RUN_DIR_CHECKPOINT_OR_POLICY_FILE]

The rendering itself is :mod:`morph.envs.render` (:func:`render_rollout`, which takes any policy
callable from Python); this module is its command line, and ``--checkpoint`` wraps a trained
agent as such a callable (:func:`checkpoint_policy`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from morph.atomic import check_output_file
from morph.cli import HelpFormatter
from morph.config import split_specs
from morph.envs.reacher import RENDER_SIZE
from morph.envs.render import POLICIES, Policy, RolloutSummary, render_rollout, render_tiled
from morph.envs.task import HORIZON
from morph.layout import pad_flat_obs
from morph.morphology import THETA_MAX, Morphology, parse_spec

__all__ = [
    "POLICIES",
    "Policy",
    "RolloutSummary",
    "checkpoint_policy",
    "main",
    "render_rollout",
    "render_tiled",
]


def checkpoint_policy(path: Path, n_links: int) -> Policy:
    """A trained agent (deterministic actions): a policy file (:mod:`morph.export`), loaded with
    :func:`morph.export.load_policy`, or a checkpoint or run directory, loaded with
    :func:`morph.evaluate.load_agent`.

    Raises:
        ValueError: if the agent code is not available or the file is not a checkpoint.
    """
    from morph.zoo import resolve

    path = resolve(path)  # zoo:NAME -> its agent file
    if not path.exists():
        raise ValueError(
            f"checkpoint {str(path)!r} does not exist; expected a run directory or file"
        )
    if path.is_file():
        from morph.checkpoint import load_checkpoint
        from morph.export import ACTING_FORMATS, load_policy

        if load_checkpoint(path).get("kind") in ACTING_FORMATS:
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


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="python -m morph.render",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--morphology",
        required=True,
        help="the arm: a preset (env1 ... env9) or a spec string; several, comma-separated, are "
        "played side by side in one GIF",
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
        help="a trained agent instead of --policy: a run directory, checkpoint, policy or agent "
        "file, or zoo:NAME (default: none)",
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
    parser.add_argument(
        "--overlay",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="annotate each frame: step, distance to the goal, hold count, success, a scale bar",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command-line interface; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        arms = [parse_spec(spec) for spec in split_specs(args.morphology)]
        if not arms:
            raise ValueError("--morphology names no arm")
        check_output_file(Path(args.out), "--out")
        options = dict(
            steps=args.steps, seed=args.seed, size=args.size, fps=args.fps, every=args.every
        )
        if len(arms) == 1:
            policy: str | Policy = args.policy
            if args.checkpoint is not None:
                policy = checkpoint_policy(args.checkpoint, arms[0].n_links)
            summaries = [render_rollout(arms[0], args.out, policy, overlay=args.overlay, **options)]
        else:
            tiled: str | Callable[[Morphology], Policy] = args.policy
            if args.checkpoint is not None:
                checkpoint = args.checkpoint
                tiled = lambda arm: checkpoint_policy(checkpoint, arm.n_links)  # noqa: E731
            summaries = render_tiled(arms, args.out, tiled, overlay=args.overlay, **options)
    except (ValueError, OSError) as err:
        parser.error(str(err))
    for arm, summary in zip(arms, summaries, strict=True):
        outcome = "success" if summary.success else "no success"
        print(
            f"wrote {summary.path} ({summary.frames} frames): {arm.label}, {summary.steps} "
            f"steps, {outcome}, return {summary.episode_return:.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
