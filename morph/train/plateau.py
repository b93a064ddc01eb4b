"""Stopping a run once its training arms have plateaued (``--stop-at-success P``).

A paper experiment trains each condition "until its training arms plateau" and reports the steps
used. The rule here makes that a property of the run rather than a guess at its length: after
each periodic evaluation, the run counts how many evaluations in a row have read at least ``P``
on *every* training arm among its evaluation arms, and stops (then makes its final evaluation, as
at the end of its budget) once that count reaches ``--stop-patience``. ``done.json`` records
``stopped_by: "plateau"`` and the step.

Only arms the run trains on count: held-out arms (a zero-shot ``env4``) measure transfer, which
is the result, not the training. For a ``choice:`` sampler its fixed arms are the training arms;
a random sampler has none an evaluation can name, so the rule refuses it.

The count lives in the checkpoint, so a killed run resumes mid-streak exactly. A run that stopped
this way and is then extended (``--resume --total-steps N``) starts a new count: the extension
asks for more training, which the rule would otherwise end at its next evaluation
(:meth:`PlateauState.from_saved`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from morph.evaluation import EvalResult
from morph.morphology import ChoiceSampler, Morphology, Sampler


def training_arms_evaluated(
    train: tuple[Morphology, ...] | Sampler, evals: Sequence[Morphology]
) -> tuple[str, ...]:
    """Labels of the evaluation arms that are also training arms, in evaluation order.

    Raises:
        ValueError: the run trains on a random sampler (no fixed arm to evaluate), or none of its
            training arms is among ``evals``.
    """
    if isinstance(train, ChoiceSampler):
        arms = set(train.choices)
    elif isinstance(train, tuple):
        arms = set(train)
    else:
        raise ValueError(
            "--stop-at-success needs fixed training arms (a list or a choice: sampler) to "
            "evaluate; a random sampler has none"
        )
    watched = tuple(m.label for m in evals if m in arms)
    if not watched:
        raise ValueError(
            "--stop-at-success needs at least one training arm among --eval-envs (the rule reads "
            f"the training arms' success); training arms: {sorted(m.label for m in arms)}, "
            f"evaluation arms: {[m.label for m in evals]}"
        )
    return watched


@dataclass(frozen=True)
class PlateauRule:
    """Stop after ``patience`` evaluations in a row with every watched arm at ``threshold`` or more.

    Attributes:
        threshold: success rate in (0, 1].
        patience: evaluations in a row, >= 1.
        watched: labels of the training arms the evaluations report (:func:`training_arms_evaluated`).
    """

    threshold: float
    patience: int
    watched: tuple[str, ...]

    def __post_init__(self) -> None:
        if not 0 < self.threshold <= 1:
            raise ValueError(f"stop_at_success must lie in (0, 1]; got {self.threshold!r}")
        if self.patience < 1:
            raise ValueError(f"stop_patience must be >= 1; got {self.patience!r}")
        if not self.watched:
            raise ValueError("a plateau rule needs at least one watched arm")

    def streak_after(self, streak: int, results: Sequence[EvalResult]) -> int:
        """The count of qualifying evaluations in a row, after ``results``."""
        by_arm = {r.morphology: r.success_rate for r in results}
        missing = [a for a in self.watched if a not in by_arm]
        if missing:
            raise ValueError(f"the evaluation has no result for training arm(s) {missing}")
        ok = all(by_arm[a] >= self.threshold for a in self.watched)
        return streak + 1 if ok else 0

    def reached(self, streak: int) -> bool:
        """Whether ``streak`` qualifying evaluations in a row end the run."""
        return streak >= self.patience


@dataclass
class PlateauState:
    """What a run's checkpoint keeps of the rule.

    Attributes:
        streak: qualifying evaluations in a row so far.
        stopped_budget: the run's ``total_steps`` when the rule ended it (None: it has not).
    """

    streak: int = 0
    stopped_budget: int | None = None

    @property
    def stopped(self) -> bool:
        """Whether the rule has ended the run (at its current budget)."""
        return self.stopped_budget is not None

    def state_dict(self) -> dict[str, Any]:
        """Plain values for the checkpoint."""
        return {"streak": self.streak, "stopped_budget": self.stopped_budget}

    @classmethod
    def from_saved(cls, saved: dict[str, Any] | None, total_steps: int) -> PlateauState:
        """The state of a checkpoint, for a run whose budget is now ``total_steps``.

        A checkpoint from before the rule existed gives a zero count. One written after the rule
        ended the run stays ended at the same budget (a run killed between that checkpoint and
        its ``done.json`` then goes straight to its final evaluation); at a larger budget the run
        is being extended, and starts a new count.
        """
        if saved is None:
            return cls()
        budget = saved.get("stopped_budget")
        if budget is not None and total_steps > int(budget):
            return cls()
        return cls(int(saved["streak"]), None if budget is None else int(budget))
