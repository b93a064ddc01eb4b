"""The training progress bar: recent training episodes, a training-time rate and an honest ETA.

tqdm's own rate and remaining time average over the wall clock since the bar started: an
evaluation (no env steps for its whole length) drags the rate down, and the random warm-up (no
gradient updates, so several times faster than training proper) makes the remaining time far too
short. :class:`TrainingProgress` wraps a tqdm bar and shows instead

* ``ret`` and ``succ``: the mean return and the success rate of the last
  :data:`EPISODE_WINDOW` training episodes that finished (as Stable-Baselines3's
  ``ep_rew_mean``), so the bar says how training goes before the first evaluation;
* ``eval``: the mean success rate of the latest evaluation, once there is one;
* ``steps/s``: env steps per second of training time, over about the last
  :data:`RATE_WINDOW_S` seconds of it; the time of evaluations and checkpoints is left out (the
  loop says when one happened, :meth:`TrainingProgress.interrupted`);
* ``eta``: the steps left at the rate measured after the warm-up (``?`` during the warm-up,
  whose rate says nothing about what follows); evaluations still to come are not counted.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

from tqdm import tqdm

EPISODE_WINDOW: int = 100
"""Finished training episodes the bar's ``ret`` and ``succ`` average over."""

RATE_WINDOW_S: float = 30.0
"""Seconds of training time the bar's ``steps/s`` (and so its ``eta``) averages over."""

POSTFIX_EVERY_S: float = 1.0
"""Seconds between two recomputations of the bar's postfix."""

BAR_FORMAT: str = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"
"""tqdm's default layout without its own rate and remaining time."""


class TrainingProgress:
    """A tqdm bar over env steps whose postfix is described in the module docstring.

    Args:
        total: the run's last step.
        initial: the step training starts from (non-zero on resume).
        warmup_end: the step at which gradient updates begin (``sac.learning_starts``).
        enabled: draw the bar (the statistics are kept either way).
        eval_success: the latest evaluation's mean success rate, NaN if none yet.
        clock: the time source in seconds (a fake one in tests).
    """

    def __init__(
        self,
        total: int,
        initial: int,
        warmup_end: int,
        *,
        enabled: bool = True,
        eval_success: float = math.nan,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.total = total
        self.n = initial
        self.warmup_end = warmup_end
        self.eval_success = eval_success
        self._clock = clock
        self._episodes: deque[tuple[float, bool]] = deque(maxlen=EPISODE_WINDOW)
        self._intervals: deque[tuple[int, float]] = deque()  # (steps, seconds) of training
        self._steps_in_window = 0
        self._seconds_in_window = 0.0
        self._window_after_warmup = initial >= warmup_end
        self._last: float | None = None  # clock at the last update; None: skip the next interval
        self._last_postfix = -math.inf
        self._bar = tqdm(
            total=total,
            initial=initial,
            unit="step",
            disable=not enabled,
            dynamic_ncols=True,
            mininterval=1.0,
            bar_format=BAR_FORMAT,
        )

    def episode(self, episode_return: float, success: bool) -> None:
        """Count one finished training episode."""
        self._episodes.append((float(episode_return), bool(success)))

    def update(self, steps: int) -> None:
        """Advance by ``steps`` env steps; the time since the last update counts as training."""
        now = self._clock()
        if self._last is not None:
            after_warmup = self.n >= self.warmup_end  # this interval held the updates at self.n
            if after_warmup and not self._window_after_warmup:
                self._intervals.clear()  # the warm-up's rate says nothing about training's
                self._steps_in_window, self._seconds_in_window = 0, 0.0
                self._window_after_warmup = True
            self._add_interval(steps, now - self._last)
        self._last = now
        self.n += steps
        self._bar.update(steps)
        if now - self._last_postfix >= POSTFIX_EVERY_S:
            self._refresh(now)

    def interrupted(self) -> None:
        """Leave the time since the last update out of the rate: it held an evaluation or a
        checkpoint (the next update's steps are left out with it)."""
        self._last = None

    def evaluated(self, success: float) -> None:
        """An evaluation just ended with mean success rate ``success``."""
        self.eval_success = success
        self.interrupted()
        self._refresh(self._clock())

    def _add_interval(self, steps: int, seconds: float) -> None:
        self._intervals.append((steps, seconds))
        self._steps_in_window += steps
        self._seconds_in_window += seconds
        while len(self._intervals) > 1 and (
            self._seconds_in_window - self._intervals[0][1] >= RATE_WINDOW_S
        ):
            old_steps, old_seconds = self._intervals.popleft()
            self._steps_in_window -= old_steps
            self._seconds_in_window -= old_seconds

    @property
    def steps_per_s(self) -> float:
        """Env steps per second of recent training time (NaN before the first measurement)."""
        if self._seconds_in_window <= 0.0:
            return math.nan
        return self._steps_in_window / self._seconds_in_window

    @property
    def eta_s(self) -> float:
        """Seconds of training left at the post-warm-up rate (NaN during the warm-up)."""
        rate = self.steps_per_s
        if not self._window_after_warmup or not rate > 0.0:
            return math.nan
        return max(self.total - self.n, 0) / rate

    def postfix(self) -> dict[str, str]:
        """What the bar shows after the step counts, as ``name: text``."""
        out: dict[str, str] = {}
        if self._episodes:
            returns = [r for r, _ in self._episodes]
            out["ret"] = f"{sum(returns) / len(returns):.1f}"
            out["succ"] = f"{100.0 * sum(s for _, s in self._episodes) / len(self._episodes):.0f}%"
        if not math.isnan(self.eval_success):
            out["eval"] = f"{100.0 * self.eval_success:.0f}%"
        rate = self.steps_per_s
        if not math.isnan(rate):
            out["steps/s"] = f"{rate:.1f}"
        eta = self.eta_s
        out["eta"] = "?" if math.isnan(eta) else tqdm.format_interval(eta)
        return out

    def _refresh(self, now: float) -> None:
        self._last_postfix = now
        self._bar.set_postfix(self.postfix(), refresh=False)

    def close(self) -> None:
        """Close the bar (safe to call more than once)."""
        self._bar.close()
