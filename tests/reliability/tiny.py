"""Shared pieces of the reliability tests: tiny training arguments, paths, waiting for a file."""

from __future__ import annotations

import time
from pathlib import Path

from morph.hooks import TrainHooks

REPO = Path(__file__).resolve().parents[2]
"""The repository root (the working directory of the CLI subprocesses)."""

SWEEP_DIR = REPO / "tests" / "sweep"
"""Where ``fake_train.py``, the sweep tests' stand-in training program, lives."""

TINY = [
    "--recipe", "sac",
    "--preset", "tiny",
    "--set", "sac.learning_starts=64",
    "--set", "sac.batch_size=32",
    "--eval-every", "200",
    "--eval-episodes", "2",
    "--final-eval-episodes", "2",
    "--checkpoint-every", "200",
    "--log-every", "100",
    "--no-progress",
]  # fmt: skip
"""A run of a few seconds: plain SAC (one update per arm-step), tiny networks, early updates,
two-episode evaluations."""

TINY_RUN = [*TINY, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4"]
"""A tiny mlp run on the 3-link arm (add ``--total-steps`` and ``--run-dir``)."""


def wait_for(path: Path, timeout: float) -> None:
    """Block until ``path`` exists (an AssertionError after ``timeout`` seconds)."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} did not appear within {timeout}s")
        time.sleep(0.05)


class Killed(Exception):
    """What :class:`KillAt` raises."""


class KillAt(TrainHooks):
    """Raise :class:`Killed` at the first update once the run reaches ``step``, as a SIGKILL would
    end it (after the checkpoints written so far)."""

    def __init__(self, step: int) -> None:
        self.step = step

    def on_update(self, trainer, stats) -> None:  # type: ignore[no-untyped-def]
        if trainer.step >= self.step:
            raise Killed
