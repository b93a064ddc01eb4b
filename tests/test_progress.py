"""The training progress bar's statistics, driven by a fake clock."""

from __future__ import annotations

import math

import pytest

from morph.progress import EPISODE_WINDOW, RATE_WINDOW_S, TrainingProgress


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _bar(
    total: int = 10_000, initial: int = 0, warmup_end: int = 1_000
) -> tuple[TrainingProgress, Clock]:
    clock = Clock()
    return TrainingProgress(total, initial, warmup_end, enabled=False, clock=clock), clock


def _run(bar: TrainingProgress, clock: Clock, iterations: int, steps: int, seconds: float) -> None:
    for _ in range(iterations):
        clock.now += seconds
        bar.update(steps)


def test_training_episodes_show_before_any_evaluation() -> None:
    bar, _ = _bar()
    assert "ret" not in bar.postfix() and "eval" not in bar.postfix()
    bar.episode(-10.0, False)
    bar.episode(-20.0, True)
    assert bar.postfix()["ret"] == "-15.0" and bar.postfix()["succ"] == "50%"
    for _ in range(EPISODE_WINDOW):
        bar.episode(1.0, True)  # the window keeps the latest episodes only
    assert bar.postfix()["ret"] == "1.0" and bar.postfix()["succ"] == "100%"
    bar.evaluated(0.25)
    assert bar.postfix()["eval"] == "25%"


def test_the_rate_leaves_evaluations_and_checkpoints_out() -> None:
    bar, clock = _bar(warmup_end=0)
    _run(bar, clock, 50, steps=4, seconds=0.1)  # 40 steps/s
    assert bar.steps_per_s == pytest.approx(40.0)
    clock.now += 120.0  # a long evaluation
    bar.evaluated(0.5)
    _run(bar, clock, 50, steps=4, seconds=0.1)
    clock.now += 30.0  # a checkpoint
    bar.interrupted()
    _run(bar, clock, 1, steps=4, seconds=0.1)
    assert bar.steps_per_s == pytest.approx(40.0)
    assert bar.postfix()["steps/s"] == "40.0"


def test_the_eta_waits_for_the_warm_up_and_uses_the_rate_after_it() -> None:
    bar, clock = _bar(total=10_000, warmup_end=1_000)
    _run(bar, clock, 250, steps=4, seconds=0.01)  # warm-up: 400 steps/s, no updates
    assert bar.n == 1_000 and math.isnan(bar.eta_s) and bar.postfix()["eta"] == "?"
    assert bar.steps_per_s == pytest.approx(400.0)
    _run(bar, clock, 100, steps=4, seconds=0.1)  # training: 40 steps/s
    assert bar.steps_per_s == pytest.approx(40.0)  # the warm-up's intervals are gone
    assert bar.eta_s == pytest.approx((10_000 - 1_400) / 40.0)


def test_the_rate_follows_recent_training() -> None:
    bar, clock = _bar(warmup_end=0)
    _run(bar, clock, 1, steps=4, seconds=0.0)
    _run(bar, clock, 1, steps=4, seconds=60.0)  # the first, compiled update
    _run(bar, clock, int(2 * RATE_WINDOW_S / 0.1), steps=4, seconds=0.1)
    assert bar.steps_per_s == pytest.approx(40.0)


def test_a_resumed_run_past_its_warm_up_has_an_eta_at_once() -> None:
    bar, clock = _bar(total=10_000, initial=5_000, warmup_end=1_000)
    _run(bar, clock, 11, steps=10, seconds=1.0)  # the first update only starts the clock
    assert bar.eta_s == pytest.approx((10_000 - 5_110) / 10.0)
    assert bar.postfix()["eta"] == "08:09"
