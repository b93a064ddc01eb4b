"""A morph row: a short run of the real training loop, timed through the trainer's hooks.

:func:`run_morph` trains one :class:`morph.bench.train.cases.Case` with
:class:`morph.train.Trainer` in a temporary directory and passes it a :class:`WindowHooks`: one
:class:`morph.bench.timing.SectionTimer` times the loop's sections (:mod:`morph.hooks`) and, as
the agent's timer, the update's, so that nothing of the trainer is replaced. The result is the
row's env steps/s inside the timed window and the time per env step split by section.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from morph.bench.timing import SectionTimer
from morph.bench.train.cases import (
    BATCH_SIZE,
    LOOP_SECTIONS,
    UPDATE_SECTIONS,
    Case,
    morph_train_config,
)
from morph.hooks import LOOP_SECTIONS as ITERATION_SECTIONS
from morph.hooks import TrainHooks

if TYPE_CHECKING:
    from morph.sac.stats import UpdateStats
    from morph.train import Trainer


class WindowHooks(TrainHooks):
    """The trainer's hooks in a morph row: every section timed, and the timed window.

    All sections go to one :class:`SectionTimer` (the agent's update sections too, when it is
    also the agent's timer). The window opens when the first loop iteration after the first
    gradient update enters its first section (so the first update, which compiles in ``compile``
    rows, stays out of it and is reported apart, as :attr:`first_update_s`): the timer is reset
    then, and :attr:`s0` records the arm-steps done. It closes when the last update returns:
    :attr:`t1` and :attr:`sections` are refreshed after every update inside it.
    """

    def __init__(self, timer: SectionTimer) -> None:
        self.timer = timer
        self.first_update_s: float | None = None
        """Wall seconds of the first update (its compilation included)."""
        self.t0: float | None = None
        """``time.perf_counter()`` when the window opened; None before."""
        self.s0 = 0
        """Arm-steps done when the window opened."""
        self.t1 = 0.0
        """``time.perf_counter()`` at the end of the window's last update."""
        self.updates = 0
        """Updates inside the window."""
        self.sections: dict[str, float] = {}
        """Seconds per section inside the window, up to its last update."""
        self._updated_at = 0  # arm-steps at the last update: the next iteration starts there

    def section(self, name: str) -> contextlib.AbstractContextManager[None]:
        if self.t0 is None and self.first_update_s is not None and name == ITERATION_SECTIONS[0]:
            self.timer.reset()
            self.t0, self.s0 = time.perf_counter(), self._updated_at
        return self.timer.section(name)

    def on_update(self, trainer: Trainer, stats: UpdateStats) -> None:
        self._updated_at = trainer.step
        if self.first_update_s is None:
            self.first_update_s = self.timer.seconds["update"]  # the only update so far
        if self.t0 is not None:
            self.updates += 1
            self.t1 = time.perf_counter()
            self.sections = dict(self.timer.seconds)


def run_morph(case: Case, steps: int, learning_starts: int, seed: int, device: str) -> dict:
    """Train one morph row with the real loop; rates and the per-step breakdown.

    The loop's sections and the update's are timed through :class:`WindowHooks`; the window's
    steps are ``steps - (arm-steps done when it opens)``, each followed by one update per arm.
    """
    from morph.train import Trainer  # the training loop (imported here: it pulls in tqdm etc.)

    config = morph_train_config(case, steps, learning_starts, seed, device)
    timer = SectionTimer(device)
    hooks = WindowHooks(timer)
    with tempfile.TemporaryDirectory(prefix="morph-bench-") as run_dir:
        with quiet():
            trainer = Trainer(config, Path(run_dir), progress=False, hooks=hooks)
        trainer.agent.timer = timer  # the update's own sections, on the same clock
        build_start = time.perf_counter()
        with quiet():
            trainer.run(stop_on_signal=False)  # nothing to keep: Ctrl-C stops at once
        run_s = time.perf_counter() - build_start
        updates = trainer.agent.num_updates
        counts = trainer.agent.parameter_counts()
    if hooks.t0 is None or hooks.first_update_s is None or not hooks.updates:
        raise ValueError(
            f"no update ran: --steps ({steps}) must exceed --learning-starts ({learning_starts}) "
            f"and the buffer must reach the batch size ({BATCH_SIZE})"
        )
    timed_steps = steps - hooks.s0
    seconds = hooks.t1 - hooks.t0
    sections = hooks.sections
    per_step = {name: 1e3 * sections.get(name, 0.0) / timed_steps for name in LOOP_SECTIONS}
    update_ms = 1e3 * sections.get("update", 0.0) / timed_steps
    inner = {name: 1e3 * sections.get(name, 0.0) / timed_steps for name in UPDATE_SECTIONS}
    per_step.update(inner)
    per_step["update other"] = update_ms - sum(inner.values())
    per_step["loop other"] = (
        1e3 * seconds / timed_steps - sum(per_step[name] for name in LOOP_SECTIONS) - update_ms
    )
    return {
        "case": case.label,
        "steps_per_s": timed_steps / seconds,
        "timed_steps": timed_steps,
        "updates": updates,
        "update_ms": 1e3 * sections.get("update", 0.0) / hooks.updates,
        "ms_per_step": per_step,
        "run_s": run_s,
        "first_update_s": hooks.first_update_s,
        "params": counts,
    }


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        yield
