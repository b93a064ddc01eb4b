"""Episodes of arms rendered to a GIF (PyBullet's headless software renderer).

Frames are top-down views; with ``every=2`` at ``fps=30`` the GIF plays the 60 Hz control rate
in real time. Each frame is annotated (:func:`annotate`): the step, the fingertip's distance to
the goal centre, the hold count towards success and, once reached, "success", with a scale bar in
metres. :func:`render_rollout` renders one arm; :func:`render_tiled` plays several morphologies
side by side, each to the end of its own episode (a finished arm keeps its last frame).

A policy is any ``Callable[[np.ndarray], np.ndarray]`` (flat observation ``[4N + 1]`` -> action
``[N]`` in radians), or the name of one of :data:`POLICIES`. The command line is
:mod:`morph.render`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import imageio.v3 as iio
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from morph.envs.reacher import RENDER_MARGIN, RENDER_SIZE, PlanarReacherEnv
from morph.envs.scripted import ScriptedReacher
from morph.envs.task import HORIZON
from morph.layout import HOLD_STEPS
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


SCALE_BAR_LENGTHS: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0)
"""Lengths (metres) the scale bar may show: the longest within a quarter of the frame's width."""

_INK = (20, 20, 20)
_SUCCESS_INK = (20, 130, 40)


@dataclass(frozen=True)
class FrameInfo:
    """What a frame's annotation states."""

    step: int
    distance: float  # metres from the fingertip to the goal centre
    hold: int  # consecutive steps in the goal square
    success: bool
    label: str  # the morphology


def annotate(frame: np.ndarray, info: FrameInfo, metres_per_pixel: float) -> np.ndarray:
    """``frame [H, W, 3]`` uint8 with the text of ``info`` (top left) and a scale bar (bottom
    left) drawn on it; a new array."""
    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default()
    line = int(font.getbbox("Ag")[3]) + 1  # pixels per text line
    lines = [info.label, f"step {info.step}", f"d {info.distance:.3f} m"]
    lines.append(f"hold {info.hold}/{HOLD_STEPS}")
    draw.multiline_text((4, 3), "\n".join(lines), fill=_INK, font=font, spacing=1)
    if info.success:
        draw.text((4, 3 + 4 * line), "success", fill=_SUCCESS_INK, font=font)
    height, width = frame.shape[:2]
    fitting = [m for m in SCALE_BAR_LENGTHS if m / metres_per_pixel <= width / 4]
    metres = fitting[-1] if fitting else SCALE_BAR_LENGTHS[0]
    pixels = max(1, round(metres / metres_per_pixel))
    y = height - 6
    draw.line([(4, y), (4 + pixels, y)], fill=_INK, width=2)
    for x in (4, 4 + pixels):
        draw.line([(x, y - 3), (x, y + 1)], fill=_INK, width=1)
    label = f"{metres * 100:g} cm" if metres < 1 else f"{metres:g} m"
    draw.text((8 + pixels, y - line + 2), label, fill=_INK, font=font)
    return np.asarray(image)


@dataclass(frozen=True)
class RolloutSummary:
    """What :func:`render_rollout` (or one tile of :func:`render_tiled`) did.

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


@dataclass(frozen=True)
class _Episode:
    frames: list[np.ndarray]
    steps: int
    success: bool
    episode_return: float


def _play(
    arm: Morphology,
    act: Policy,
    *,
    steps: int,
    seed: int,
    size: int,
    every: int,
    overlay: bool,
) -> _Episode:
    """Run one episode, keeping (annotated) frames at step 0, every ``every`` and the end."""
    env = PlanarReacherEnv(arm, horizon=max(steps, 1), render_mode="rgb_array", render_size=size)
    metres_per_pixel = 2 * RENDER_MARGIN * arm.reach / size

    def frame(info: FrameInfo) -> np.ndarray:
        image = env.render()
        assert image is not None  # the env is in rgb_array mode
        return annotate(image, info, metres_per_pixel) if overlay else image

    try:
        obs, info = env.reset(seed=seed)
        frames = [frame(FrameInfo(0, info["distance"], info["hold"], False, arm.label))]
        total, success, taken = 0.0, False, 0
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            taken = t + 1
            done = terminated or truncated
            success = bool(info["is_success"])
            if done or taken % every == 0 or taken == steps:
                state = FrameInfo(taken, info["distance"], info["hold"], success, arm.label)
                frames.append(frame(state))
            if done:
                break
    finally:
        env.close()
    return _Episode(frames, taken, success, total)


def _check(out: str | Path, steps: int, every: int, seed: int, fps: float) -> Path:
    path = Path(out)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"out must be a .gif path; got {str(path)!r}")
    for name, value in (("steps", steps), ("every", every)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be a positive integer; got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive; got {fps}")
    return path


def _policy_for(policy: str | Policy, arm: Morphology, seed: int) -> Policy:
    if isinstance(policy, str):
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r}; expected one of {', '.join(POLICIES)}")
        return POLICIES[policy](arm.n_links, seed)
    return policy


def _write(out: Path, frames: list[np.ndarray], fps: float) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)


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
    overlay: bool = True,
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
        overlay: annotate the frames (:func:`annotate`).

    Raises:
        ValueError: for a bad morphology, policy name, path or number.
        OSError: when the GIF cannot be written.
    """
    arm = parse_spec(morphology)
    path = _check(out, steps, every, seed, fps)
    act = _policy_for(policy, arm, seed)
    ep = _play(arm, act, steps=steps, seed=seed, size=size, every=every, overlay=overlay)
    _write(path, ep.frames, fps)
    return RolloutSummary(path, ep.steps, len(ep.frames), ep.success, ep.episode_return)


def render_tiled(
    morphologies: Sequence[Morphology | str],
    out: str | Path,
    policy: str | Callable[[Morphology], Policy] = "scripted",
    *,
    steps: int = HORIZON,
    seed: int = 0,
    size: int = RENDER_SIZE,
    fps: float = 30.0,
    every: int = 2,
    overlay: bool = True,
) -> list[RolloutSummary]:
    """One episode of each morphology, played side by side in one GIF (a row of tiles).

    Args:
        morphologies: the arms, left to right.
        policy: a name in :data:`POLICIES`, or a function from a morphology to its policy (a
            trained agent acts on any link count, but each arm has its own observation width).
        out, steps, seed, size, fps, every, overlay: as in :func:`render_rollout`; every arm's
            episode uses ``seed``.

    Returns:
        One summary per arm (``frames`` counts the GIF's frames, the same for all).
    """
    arms = [parse_spec(m) for m in morphologies]
    if not arms:
        raise ValueError("render_tiled needs at least one morphology")
    path = _check(out, steps, every, seed, fps)
    episodes = []
    for arm in arms:
        act = policy(arm) if callable(policy) else _policy_for(policy, arm, seed)
        episodes.append(
            _play(arm, act, steps=steps, seed=seed, size=size, every=every, overlay=overlay)
        )
    length = max(len(ep.frames) for ep in episodes)
    gap = np.full((size, 2, 3), 255, dtype=np.uint8)  # a white line between tiles
    frames = []
    for i in range(length):
        tiles = [ep.frames[min(i, len(ep.frames) - 1)] for ep in episodes]
        row = [tiles[0]]
        for tile in tiles[1:]:
            row += [gap, tile]
        frames.append(np.concatenate(row, axis=1))  # [H, W_total, 3]
    _write(path, frames, fps)
    return [
        RolloutSummary(path, ep.steps, length, ep.success, ep.episode_return) for ep in episodes
    ]
