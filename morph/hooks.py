"""Named sections and a per-update callback, so that measuring code can look into training.

The training loop (:meth:`morph.train.Trainer.run`) and the SAC update
(:meth:`morph.sac.SACAgent.update`) label their phases with ``with hooks.section(name):``. The
core defines only this interface and its do-nothing default: what is measured, and how, lives
with the measuring code (``python -m morph.bench train`` times every section with
:class:`morph.bench.timing.SectionTimer`), so the core holds no benchmark code and the benchmark
replaces none of the trainer's methods.

The defaults cost next to nothing: :data:`NULL_TIMER` and :data:`NULL_HOOKS` return one shared,
reusable ``contextlib.nullcontext`` from every ``section`` call (no clock is read, nothing is
recorded), and :meth:`TrainHooks.on_update` returns at once. A hook observes; it must not draw
random numbers or change the objects it is shown, so that a run with hooks computes what a run
without them does.

Sections of :meth:`morph.train.Trainer.run`, in the order one loop iteration enters them:
:data:`LOOP_SECTIONS`, then per gradient update :data:`UPDATE_LOOP_SECTIONS` followed by a call of
:meth:`TrainHooks.on_update`. Sections of :meth:`morph.sac.SACAgent.update` (on the agent's own
``timer``): :data:`AGENT_SECTIONS`.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:  # (type names only: morph.train imports this module)
    from morph.sac.stats import UpdateStats
    from morph.train import Trainer

LOOP_SECTIONS: tuple[str, ...] = ("act", "env", "buffer add", "hindsight")
"""Sections of one loop iteration, in order: choosing the actions, stepping the arms, storing the
transitions (through the n-step queues when ``sac.n_step > 1``), and hindsight relabelling (only
entered when ``sac.her_future_k > 0``; its own stores are part of it)."""

UPDATE_LOOP_SECTIONS: tuple[str, ...] = ("buffer sample", "update")
"""Sections of each gradient update the loop runs: drawing the batch, then the agent's update."""

AGENT_SECTIONS: tuple[str, ...] = (
    "critic",
    "actor",
    "fused step",
    "temperature",
    "target update",
)
"""Sections inside :meth:`morph.sac.SACAgent.update` (the last only on the updates that step the
Polyak targets; with ``sac.fused``, ``fused step`` in place of the critic, actor and target
sections, and of the temperature where the fused step takes it)."""

_NULL_CONTEXT = contextlib.nullcontext()


class Timer(Protocol):
    """Anything that can label a block of work: ``with timer.section("critic"): ...``."""

    def section(self, name: str) -> contextlib.AbstractContextManager[None]:
        """A context manager around the block labelled ``name``."""
        ...


class NullTimer:
    """A timer that measures nothing: the default of :attr:`morph.sac.SACAgent.timer`."""

    def section(self, name: str) -> contextlib.AbstractContextManager[None]:
        """A no-op context manager (the same object every call, so nothing is allocated)."""
        return _NULL_CONTEXT


NULL_TIMER = NullTimer()
"""The shared do-nothing timer."""


class TrainHooks(NullTimer):
    """What :class:`morph.train.Trainer` calls while it trains; every method does nothing here.

    Subclass it and override :meth:`section` (to time or count the loop's phases) and
    :meth:`on_update` (to read the trainer after each gradient update). Pass the instance as
    ``Trainer(config, run_dir, hooks=...)``.
    """

    def on_update(self, trainer: Trainer, stats: UpdateStats) -> None:
        """Called after each gradient update with the trainer and the update's statistics
        (tensors on the agent's device: converting them synchronises a GPU)."""


NULL_HOOKS = TrainHooks()
"""The shared do-nothing hooks (the trainer's default)."""
