"""Training recipes: named bundles of SAC settings a run starts from (``--recipe``).

A recipe is a layer of defaults under the user's own choices: its SAC values come before the
``--set sac.FIELD=VALUE`` overrides (:meth:`morph.config.TrainConfig.overrides`), so an override
always wins, and its number of arms per training morphology applies only where ``--num-envs`` is
left at 0. The run's ``config.json`` records the recipe's name; :func:`describe` prints what it
sets. A run that resumes, and the analysis that groups runs, read the values from this table by
that name, so a recipe's values never change once runs exist: a better recipe gets a new name
(and may become :data:`DEFAULT_RECIPE`).

* ``morph``: the settings first chosen by the time-to-result measurements
  (``baselines/g_time_to_result.yaml``, ``docs/learning.md``): hindsight relabelling of the reach
  task, four arms per training morphology, one gradient update per two arm-steps. More arms and
  fewer updates per arm-step buy more (and more varied) experience for the same update budget,
  which is what bounds a CPU run's wall clock; relabelling turns the failed early episodes into
  successes at other goals.
* ``morph2`` (the default): ``morph`` with the actor's and critics' learning rates at 1e-3 (not
  3e-4) and ``gamma`` 0.98 (not 0.99). On ``env4`` it first reaches 90 % in about a third of
  ``morph``'s steps, and the default job ends higher on the arm it never trained on; like every
  recipe measured, its success dips for a while after that first rise, as the temperature falls
  (``docs/learning.md``).
* ``sac``: plain Soft Actor-Critic (Haarnoja et al. 2018: one update per arm-step, no
  relabelling), two arms per morphology. Every run written before recipes existed used it, so a
  ``config.json`` without a ``recipe`` key reads as ``sac`` (:data:`LEGACY_RECIPE`).
* ``paper``: ``sac`` with the paper's networks: the ``gru`` backbone's ``paper`` preset (GRU
  hidden 28, 4 x 1024 MLPs, plain critics) in place of ``default``. Rec-SAC as published; the
  paper gives its network sizes but no SAC hyper-parameters, so those are the SAC paper's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


@dataclass(frozen=True)
class Recipe:
    """One recipe: what it changes from :class:`morph.sac.SACConfig`'s and the run's defaults.

    Attributes:
        summary: one line for ``--help`` and the run's start-up message.
        sac: ``FIELD -> VALUE`` (YAML scalars, as ``--set sac.FIELD=VALUE`` takes them).
        arms_per_morphology: arms stepped together per training morphology when ``--num-envs``
            is 0 (a sampler gets four times as many, since it stands for several link counts).
        preset: the backbone preset it uses in place of ``default`` (None: keep the run's).
        backbones: the backbones it is defined for (None: every backbone).
    """

    summary: str
    sac: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    arms_per_morphology: int = 2
    preset: str | None = None
    backbones: tuple[str, ...] | None = None

    def overrides(self) -> tuple[str, ...]:
        """The recipe's SAC values as ``FIELD=VALUE`` overrides."""
        return tuple(f"{k}={v}" for k, v in self.sac.items())


_MORPH = Recipe(
    summary="hindsight relabelling (4 future goals), 4 arms per morphology, "
    "0.5 updates per arm-step",
    sac=MappingProxyType({"her_future_k": "4", "updates_per_step": "0.5"}),
    arms_per_morphology=4,
)

RECIPES: Mapping[str, Recipe] = MappingProxyType(
    {
        "morph": _MORPH,
        "morph2": dataclasses.replace(
            _MORPH,
            summary="morph with actor and critic learning rates 1e-3 and gamma 0.98",
            sac=MappingProxyType(
                {**_MORPH.sac, "actor_lr": "0.001", "critic_lr": "0.001", "gamma": "0.98"}
            ),
        ),
        "sac": Recipe(summary="plain SAC: 1 update per arm-step, 2 arms per morphology"),
        "paper": Recipe(
            summary="plain SAC with the paper's Rec-SAC networks (the gru's paper preset)",
            preset="paper",
            backbones=("gru",),
        ),
    }
)
"""Every recipe by name."""

DEFAULT_RECIPE: str = "morph2"
"""The recipe of a run that names none."""

LEGACY_RECIPE: str = "sac"
"""The recipe of a ``config.json`` written before recipes existed (they all ran plain SAC)."""


def get_recipe(name: str) -> Recipe:
    """The recipe called ``name`` (ValueError naming the accepted ones otherwise)."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; recipes: {', '.join(RECIPES)}")
    return RECIPES[name]


def describe(name: str) -> str:
    """``name: summary`` for messages."""
    return f"{name}: {get_recipe(name).summary}"
