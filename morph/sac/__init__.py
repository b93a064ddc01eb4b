"""The backbone-agnostic Soft Actor-Critic core.

* :mod:`morph.sac.config`: :class:`SACConfig` and the update schedule :func:`updates_due`;
* :mod:`morph.sac.distributions`: the masked tanh-squashed Gaussian;
* :mod:`morph.sac.losses`: the SAC losses as pure functions (critic target and loss, CrossQ's,
  actor, temperature);
* :mod:`morph.sac.networks`: building the actor and critics, fine-tune freezing;
* :mod:`morph.sac.alpha`: the entropy temperature strategies;
* :mod:`morph.sac.polyak`: target-network averaging;
* :mod:`morph.sac.agent`: :class:`SACAgent` (acting, the update's orchestration, state);
* :mod:`morph.sac.state`: saving and restoring an agent, compatibility, upgrades of old states;
* :mod:`morph.sac.stats`: what one update measured (:class:`UpdateStats`);
* :mod:`morph.sac.precision`: the scoped float32 matmul precision;
* :mod:`morph.sac.units`: the units the networks read link tokens in (``token_units``).

Measuring code is not part of the core: the agent labels its update's sections through
:mod:`morph.hooks`, and ``python -m morph.bench update`` (:mod:`morph.bench.update`) times an
update and an act.
"""

from morph.sac import losses
from morph.sac.agent import FINETUNE_MODES, SACAgent
from morph.sac.alpha import Alpha, AutoAlpha, FixedAlpha, make_alpha
from morph.sac.config import ALPHA_MODES, SACConfig, updates_due
from morph.sac.distributions import (
    PolicySample,
    deterministic_action,
    masked_tanh_gaussian_log_prob,
    sample_masked_tanh_gaussian,
)
from morph.sac.losses import ActorTerms, CriticTerms, target_entropy
from morph.sac.networks import Networks
from morph.sac.polyak import polyak_update
from morph.sac.stats import UpdateStats

__all__ = [
    "ALPHA_MODES",
    "ActorTerms",
    "CriticTerms",
    "Networks",
    "losses",
    "FINETUNE_MODES",
    "Alpha",
    "AutoAlpha",
    "FixedAlpha",
    "PolicySample",
    "SACAgent",
    "SACConfig",
    "UpdateStats",
    "deterministic_action",
    "make_alpha",
    "masked_tanh_gaussian_log_prob",
    "polyak_update",
    "sample_masked_tanh_gaussian",
    "target_entropy",
    "updates_due",
]
