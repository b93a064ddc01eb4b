"""The SAC agent: its networks, optimisers and temperature, acting, the update, its state.

The arithmetic is in :mod:`morph.sac.losses` (pure functions, the formulas are there); this class
draws the policy noise, looks up ``alpha`` per sample, steps the optimisers in SAC's order
(critics, actor, temperature, then every ``target_update_interval`` updates the Polyak targets)
and saves and restores all of it exactly. The networks, their fine-tune modes and the backbone
lookup are in :mod:`morph.sac.networks`; what makes a saved state fit is in :mod:`morph.sac.state`.
The update's statistics are :class:`morph.sac.stats.UpdateStats` (tensors, not synchronised).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from morph.backbones.base import Backbone, BackboneSpec
from morph.buffer import Batch
from morph.hooks import NULL_TIMER, Timer
from morph.layout import VecObs
from morph.sac import losses, networks, state
from morph.sac.alpha import Alpha, make_alpha
from morph.sac.config import SACConfig
from morph.sac.distributions import deterministic_action, sample_masked_tanh_gaussian
from morph.sac.fused import make_fused_step
from morph.sac.networks import FINETUNE_MODES, Networks
from morph.sac.polyak import polyak_update
from morph.sac.precision import matmul_precision
from morph.sac.stats import UpdateStats

__all__ = ["FINETUNE_MODES", "SACAgent"]


class SACAgent:
    """Soft Actor-Critic over any registered backbone (see the module docstring)."""

    def __init__(
        self,
        backbone: str | Backbone,
        spec: BackboneSpec,
        backbone_config: Any = None,
        config: SACConfig | None = None,
        num_groups: int = 1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ) -> None:
        """Build the networks, the target critics, the optimisers and the temperature.

        Args:
            backbone: a name in :data:`morph.backbones.BACKBONES`, or a backbone class (one that
                follows :class:`morph.backbones.base.Backbone`).
            spec: the data sizes (token and global dims, ``n_max``).
            backbone_config: the backbone's config dataclass, a preset name, or ``None`` for the
                ``"default"`` preset.
            config: SAC hyper-parameters; ``SACConfig()`` when ``None``.
            num_groups: number of alpha groups (training morphologies) batches may carry.
            device: where networks and statistics live.
            seed: seeds the network initialisation (without touching torch's global generator)
                and the agent's own sampling generator; ``None`` draws both at random.
        """
        if not isinstance(spec, BackboneSpec):
            raise ValueError(f"spec must be a BackboneSpec; got {type(spec).__name__}")
        if not isinstance(num_groups, int) or isinstance(num_groups, bool) or num_groups < 1:
            raise ValueError(f"num_groups must be an int >= 1; got {num_groups!r}")
        config = SACConfig() if config is None else config
        if not isinstance(config, SACConfig):
            raise ValueError(f"config must be a SACConfig; got {type(config).__name__}")
        self.backbone = networks.resolve_backbone(backbone)
        self.backbone_name: str = self.backbone.name
        self.backbone_config = networks.resolve_backbone_config(self.backbone, backbone_config)
        self.spec, self.config, self.num_groups = spec, config, num_groups
        self.device = torch.device(device)
        init_seed, sample_seed = networks.derive_seeds(seed)
        self.nets: Networks = networks.build_networks(
            self.backbone, spec, self.backbone_config, self.device, init_seed, config.token_units
        )
        self.generator = torch.Generator(device=self.device)
        """Source of every policy sample the agent draws (acting and updating)."""
        if sample_seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(sample_seed)
        self.alpha: Alpha = make_alpha(config, num_groups, self.device)
        self.num_updates = 0
        """Gradient updates done so far (restored by :meth:`load_state_dict`)."""
        self.finetune_mode = "full"
        self.actor_optimizer, self.critic_optimizer = self._build_optimizers()
        self.timer: Timer = NULL_TIMER
        """Labels the sections of :meth:`update` (``critic``, ``actor``, ``temperature``,
        ``target update``; :mod:`morph.hooks`); does nothing unless a measuring timer is set,
        e.g. :class:`morph.bench.timing.SectionTimer`."""
        if config.critic_mode == "crossq":
            networks.check_crossq_critics(self.critics[0], self.backbone_name)
            self.critics.eval()  # running statistics, except in the critic loss's joint pass
        critic_fn, actor_fn = losses.CRITIC_LOSSES[config.critic_mode], losses.actor_loss

        def critic_terms(batch: Batch, noise: torch.Tensor, alpha: torch.Tensor) -> Any:
            return critic_fn(self.nets, batch, noise, alpha, self.config)

        def actor_terms(batch: Batch, noise: torch.Tensor, alpha: torch.Tensor) -> Any:
            return actor_fn(self.nets, batch, noise, alpha, self.config)

        # One definition for both paths; compiled lazily, at the first call (the noise is drawn
        # outside: a torch.Generator argument would break the graph).
        compile_ = torch.compile if config.compile else (lambda f, **_: f)
        self._critic_terms = compile_(critic_terms, dynamic=False)
        self._actor_terms = compile_(actor_terms, dynamic=False)
        self._fused_step = make_fused_step(self.nets, config) if config.fused else None

    @property
    def actor(self) -> nn.Module:
        """The policy network."""
        return self.nets.actor

    @property
    def critics(self) -> nn.ModuleList:
        """The two Q networks."""
        return self.nets.critics

    @property
    def target_critics(self) -> nn.ModuleList:
        """The Polyak averages of :attr:`critics` (not trained)."""
        return self.nets.target_critics

    # ---------------------------------------------------------------- acting

    def policy(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's clamped ``(mean [B, N], log_std [B, N])`` (:func:`losses.policy`)."""
        return losses.policy(self.actor, tokens, mask, globals_, self.config)

    @torch.no_grad()
    def act(
        self,
        tokens: torch.Tensor | np.ndarray,
        mask: torch.Tensor | np.ndarray,
        globals_: torch.Tensor | np.ndarray,
        deterministic: bool = False,
    ) -> torch.Tensor:
        """Actions of K arms in the unit range: ``[K, N]``, exactly 0 at padded slots.

        Args:
            tokens: ``[K, N, F]`` link tokens.
            mask: ``[K, N]`` bool, True at real links.
            globals_: ``[K, G]`` per-arm features.
            deterministic: ``tanh(mean)`` (evaluation) instead of a sample (exploration).

        Returns:
            A tensor on the agent's device; the caller scales it by the env's action scale
            (:data:`morph.morphology.THETA_MAX`) to get radians.
        """
        tokens_t = torch.as_tensor(tokens, dtype=torch.float32, device=self.device)  # [K, N, F]
        mask_t = torch.as_tensor(mask, device=self.device)  # [K, N]
        globals_t = torch.as_tensor(globals_, dtype=torch.float32, device=self.device)  # [K, G]
        if mask_t.dtype != torch.bool or mask_t.shape != tokens_t.shape[:2]:
            raise ValueError(
                f"mask must be bool of shape {tuple(tokens_t.shape[:2])}; got {mask_t.dtype} "
                f"{tuple(mask_t.shape)}"
            )
        with matmul_precision(self.config.matmul_precision):
            mean, log_std = self.policy(tokens_t, mask_t, globals_t)
        if deterministic:
            return deterministic_action(mean, mask_t)  # [K, N]
        return sample_masked_tanh_gaussian(mean, log_std, mask_t, generator=self.generator).action

    def act_np(self, obs: VecObs, deterministic: bool = False) -> np.ndarray:
        """:meth:`act` on a :class:`morph.layout.VecObs`, as a ``float32 [K, N_max]`` array."""
        action = self.act(obs.tokens, obs.mask, obs.globals, deterministic=deterministic)
        return action.cpu().numpy().astype(np.float32, copy=False)

    # ---------------------------------------------------------------- losses and the update

    def _noise(self, batch: Batch) -> torch.Tensor:
        """Standard normal ``[B, N]`` from the agent's generator, as the policy sampler draws it."""
        shape, device, dtype = batch.mask.shape, batch.mask.device, batch.tokens.dtype
        return torch.randn(shape, generator=self.generator, device=device, dtype=dtype)

    def critic_target(self, batch: Batch) -> torch.Tensor:
        """:func:`losses.critic_target` with fresh noise: ``y [B]``, no gradient."""
        alpha = self.alpha.per_sample(batch.group)  # [B]
        return losses.critic_target(self.nets, batch, self._noise(batch), alpha, self.config)

    def critic_loss(self, batch: Batch) -> losses.CriticTerms:
        """The configured critic loss (``sac.critic_mode``) with fresh noise."""
        fn = losses.CRITIC_LOSSES[self.config.critic_mode]
        return fn(
            self.nets, batch, self._noise(batch), self.alpha.per_sample(batch.group), self.config
        )

    def actor_loss(self, batch: Batch) -> losses.ActorTerms:
        """:func:`losses.actor_loss` with fresh noise."""
        alpha = self.alpha.per_sample(batch.group)  # [B]
        return losses.actor_loss(self.nets, batch, self._noise(batch), alpha, self.config)

    def update(self, batch: Batch) -> UpdateStats:
        """One gradient step of the critics, the actor and the temperature; maybe the targets.

        Bitwise the same as :meth:`critic_loss`, a critic step, :meth:`actor_loss` and an actor
        step called in turn (``tests/sac/test_update.py``): the noise of both samples is drawn up
        front in that order, and ``alpha`` per sample is looked up once (it only changes after the
        actor step), so both loss computations are pure tensor programs ``torch.compile`` can take.
        The actor's backward stops at the actor's parameters (``backward(inputs=...)``), so the
        critics' weight gradients of the actor loss are never computed.
        """
        if batch.tokens.device != self.device:
            batch = batch.to(self.device, non_blocking=True)
        self._check_groups(batch.group)
        timer = self.timer
        noise_next = self._noise(batch)  # [B, N] drawn first, as critic_loss draws it
        noise_pi = self._noise(batch)  # [B, N] then the actor loss's
        alpha = self.alpha.per_sample(batch.group)  # [B]
        if self._fused_step is not None:
            return self._fused_update(batch, noise_next, noise_pi, alpha)
        with matmul_precision(self.config.matmul_precision):
            with timer.section("critic"):
                critic = self._critic_terms(batch, noise_next, alpha)
                self._step(self.critic_optimizer, critic.loss)
            with timer.section("actor"):
                actor = self._actor_terms(batch, noise_pi, alpha)
                self._step(self.actor_optimizer, actor.loss, inputs=self._actor_params)
        with timer.section("temperature"):
            n_real = batch.mask.sum(dim=-1)  # [B]
            log_prob = actor.log_prob.detach()  # [B]
            alpha_loss = self.alpha.update(log_prob, n_real, batch.group)
        self.num_updates += 1
        with timer.section("target update"):
            crossq = self.config.critic_mode == "crossq"  # (no target critics to update)
            if not crossq and self.num_updates % self.config.target_update_interval == 0:
                polyak_update(self.critics, self.target_critics, self.config.tau)
        return UpdateStats.of_step(
            critic.loss, actor.loss, critic.q_mean, log_prob, n_real, self.alpha.values(),
            alpha_loss,
        )  # fmt: skip

    def _fused_update(
        self, batch: Batch, noise_next: torch.Tensor, noise_pi: torch.Tensor, alpha: torch.Tensor
    ) -> UpdateStats:
        """:meth:`update` with ``sac.fused``: the critic step, actor step and target update as
        one call (:mod:`morph.sac.fused`), then the temperature step."""
        assert self._fused_step is not None
        polyak = (self.num_updates + 1) % self.config.target_update_interval == 0
        temperature = self.alpha.fusable()
        with matmul_precision(self.config.matmul_precision), self.timer.section("fused step"):
            terms = self._fused_step(
                batch, noise_next, noise_pi, alpha, polyak,
                self.actor_optimizer, self.critic_optimizer, temperature,
            )  # fmt: skip
        n_real = batch.mask.sum(dim=-1)  # [B]
        alpha_loss = terms.alpha_loss
        if temperature is None:
            with self.timer.section("temperature"):
                alpha_loss = self.alpha.update(terms.log_prob, n_real, batch.group)
        self.num_updates += 1
        return UpdateStats.of_step(
            terms.critic_loss, terms.actor_loss, terms.q_mean, terms.log_prob, n_real,
            self.alpha.values(), alpha_loss,
        )  # fmt: skip

    def _step(
        self,
        optimizer: torch.optim.Optimizer,
        loss: torch.Tensor,
        inputs: list[nn.Parameter] | None = None,
    ) -> None:
        """Backward (into ``inputs`` only, when given), clip if configured, step."""
        optimizer.zero_grad(set_to_none=True)
        loss.backward(inputs=inputs)
        if self.config.max_grad_norm is not None:
            params = [p for group in optimizer.param_groups for p in group["params"]]
            nn.utils.clip_grad_norm_(params, self.config.max_grad_norm, foreach=True)
        optimizer.step()

    def _check_groups(self, group: torch.Tensor) -> None:
        """Group ids must lie in ``[0, num_groups)``: a ValueError on the CPU; on an accelerator an
        asynchronous device assert, so the check costs no host synchronisation."""
        valid = ((group >= 0) & (group < self.num_groups)).all()
        if group.device.type != "cpu":
            torch._assert_async(valid, f"batch.group ids must be in [0, {self.num_groups})")
        elif not bool(valid):
            raise ValueError(
                f"batch.group ids must be in [0, {self.num_groups}) (num_groups); got values in "
                f"[{int(group.min())}, {int(group.max())}]"
            )

    # ---------------------------------------------------------------- fine-tuning

    def set_finetune_mode(self, mode: str) -> None:
        """Freeze per ``mode`` (:mod:`morph.sac.networks`) and rebuild the two optimisers.

        The new optimisers cover the trainable parameters only and start with fresh Adam moments;
        the temperature and its optimiser are kept.
        """
        networks.freeze(self.nets, mode)
        self.finetune_mode = mode
        self.actor_optimizer, self.critic_optimizer = self._build_optimizers()

    def _build_optimizers(self) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        actor_params = networks.trainable(self.actor)
        critic_params = networks.trainable(self.critics)
        for params, what in ((actor_params, "actor"), (critic_params, "critics")):
            if not params:
                raise ValueError(
                    f"fine-tune mode {self.finetune_mode!r} leaves the {what} of backbone "
                    f"{self.backbone_name!r} nothing to train (its output_layer has no parameters)"
                )
        self._actor_params = actor_params
        actor = networks.adam(actor_params, self.config.actor_lr)
        return actor, networks.adam(critic_params, self.config.critic_lr)

    def parameter_counts(self) -> dict[str, int]:
        """Parameters of the actor and of ONE critic, in total and trainable (per the fine-tune
        mode; the frozen count is the difference)."""
        return networks.parameter_counts(self.nets)

    # ---------------------------------------------------------------- state (morph.sac.state)

    def state_dict(self) -> dict[str, Any]:
        """Everything an exact resume needs (:func:`morph.sac.state.save`)."""
        return state.save(self)

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` exactly (:func:`morph.sac.state.restore`)."""
        state.restore(self, saved)

    def load_weights(self, saved: dict[str, Any]) -> None:
        """Load only the networks of ``saved`` (:func:`morph.sac.state.load_weights`)."""
        state.load_weights(self, saved)

    def carry_alpha(self, saved: dict[str, Any]) -> list[float]:
        """Start the temperature from ``saved``'s (:func:`morph.sac.state.carry_alpha`)."""
        return state.carry_alpha(self, saved)

    @classmethod
    def from_state_dict(
        cls, saved: dict[str, Any], *, device: torch.device | str = "cpu", backbone: Any = None
    ) -> SACAgent:
        """Rebuild an agent from :meth:`state_dict` alone (:func:`morph.sac.state.rebuild`)."""
        return state.rebuild(cls, saved, device=device, backbone=backbone)
