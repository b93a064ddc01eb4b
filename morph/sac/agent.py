"""The SAC agent: actor, twin critics, their targets, optimisers and the entropy temperature.

The agent only talks to the backbone contract (:mod:`morph.backbones.base`): it never looks inside
the networks except for their ``.output_layer`` (fine-tuning). One update on a :class:`morph.buffer.Batch`
(all terms per sample, with ``alpha_b = alpha[group_b]``):

* critic target ``y = r + gamma * (1 - terminated) * (min_j Q'_j(s', a') - alpha_b log pi(a'|s'))``
  with ``a' ~ pi(.|s')``: a time-limit step (``truncated``) still bootstraps, a success
  (``terminated``) does not; with n-step transitions (``sac.n_step``) ``r`` is the m-step return
  and ``gamma`` is the batch's ``discount = gamma ** m``;
* critic loss ``L(Q_1(s, a), y) + L(Q_2(s, a), y)`` with ``L`` MSE (default) or Huber, one Adam
  over both critics;
* actor loss ``mean(alpha_b log pi(a~|s) - min_j Q_j(s, a~))`` with ``a~ ~ pi(.|s)``
  (reparameterised); gradients are taken w.r.t. the actor's parameters only;
* the temperature step of :mod:`morph.sac.alpha` on the same ``log pi(a~|s)``;
* every ``target_update_interval`` updates, Polyak averaging of the target critics with ``tau``.

Padded joints never carry gradient: sampled actions are 0 there via ``torch.where`` (see
:mod:`morph.sac.distributions`), the batch's stored actions are masked the same way before they
reach a critic, and the padded slots of the actor's outputs get exactly zero gradient.

Fine-tuning modes (:meth:`SACAgent.set_finetune_mode`). A module's *trunk* is every parameter
but those of its ``output_layer`` (:mod:`morph.backbones.base`), so a mode freezes the same part of
every backbone:

* ``"full"``: everything trains (the default);
* ``"frozen-trunk"``: the actor's trunk is frozen, so the policy is re-fitted as a linear read-out
  of the pretrained features; the critics train fully (the value function must re-fit to the new
  arm even when the policy's features are kept);
* ``"heads"``: the trunks of the actor and of both critics are frozen; only the three output layers
  train.

:meth:`SACAgent.parameter_counts` reports what each mode leaves trainable.

Statistics (:class:`UpdateStats`) stay tensors on the agent's device: converting to python floats
forces a host-device synchronisation, so the trainer converts only the updates it logs
(:meth:`UpdateStats.to_floats`, one synchronisation for all fields).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morph.backbones.base import BackboneSpec
from morph.buffer import Batch
from morph.layout import VecObs
from morph.sac.alpha import Alpha, make_alpha
from morph.sac.config import SACConfig
from morph.sac.distributions import deterministic_action, sample_masked_tanh_gaussian
from morph.sac.polyak import polyak_update
from morph.sac.timing import NULL_TIMER, NullTimer, SectionTimer

FINETUNE_MODES: tuple[str, ...] = ("full", "frozen-trunk", "heads")
"""Accepted values of :meth:`SACAgent.set_finetune_mode` (see the module docstring)."""


@dataclass(frozen=True)
class UpdateStats:
    """What one :meth:`SACAgent.update` measured; tensors on the agent's device, not synced."""

    critic_loss: torch.Tensor  # [] L(Q1, y) + L(Q2, y)
    actor_loss: torch.Tensor  # [] mean(alpha log pi - min Q)
    alpha: torch.Tensor  # [num_groups] temperature per group after the step
    alpha_loss: torch.Tensor | None  # [] temperature loss; None with alpha_mode="fixed"
    entropy: torch.Tensor  # [] mean over the batch of -log pi(a~|s) / n_real_joints
    q_mean: torch.Tensor  # [] mean of Q_1(s, a) and Q_2(s, a) over the batch

    def to_floats(self) -> tuple[dict[str, float], list[float]]:
        """``({name: value} for the scalar fields, alpha per group)``, with one host sync."""
        names = ["critic_loss", "actor_loss", "entropy", "q_mean"]
        if self.alpha_loss is not None:
            names.append("alpha_loss")
        scalars = torch.stack([getattr(self, n).detach().float() for n in names])  # [S]
        flat = torch.cat([scalars, self.alpha.detach().float().reshape(-1)]).tolist()
        return dict(zip(names, flat[: len(names)], strict=True)), flat[len(names) :]


class SACAgent:
    """Soft Actor-Critic over any registered backbone (see the module docstring)."""

    def __init__(
        self,
        backbone: str | Any,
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
        if config is None:
            config = SACConfig()
        if not isinstance(config, SACConfig):
            raise ValueError(f"config must be a SACConfig; got {type(config).__name__}")
        self.backbone = resolve_backbone(backbone)
        self.backbone_name: str = self.backbone.name
        self.backbone_config = resolve_backbone_config(self.backbone, backbone_config)
        self.spec = spec
        self.config = config
        self.num_groups = num_groups
        self.device = torch.device(device)

        init_seed, sample_seed = _derive_seeds(seed)
        # With a seed, initialise under a forked CPU generator so torch's global one is untouched.
        seeded = torch.random.fork_rng(devices=[]) if init_seed is not None else nullcontext()
        with seeded:
            if init_seed is not None:
                torch.manual_seed(init_seed)
            actor = self.backbone.build_actor(spec, self.backbone_config)
            critics = [self.backbone.build_critic(spec, self.backbone_config) for _ in range(2)]
        self.actor: nn.Module = actor.to(self.device)
        self.critics = nn.ModuleList(critics).to(self.device)
        self.target_critics = copy.deepcopy(self.critics)
        self.target_critics.requires_grad_(False)
        for module, what in ((self.actor, "actor"), (self.critics[0], "critic")):
            _output_params(module, what, self.backbone_name)  # fails early without output_layer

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
        self.timer: NullTimer | SectionTimer = NULL_TIMER
        """Times the sections of :meth:`update` (``critic``, ``actor``, ``temperature``,
        ``target update``) when set to a :class:`morph.sac.timing.SectionTimer`; the default
        does nothing."""
        self._critic_terms_fn = self._critic_terms
        self._actor_terms_fn = self._actor_terms
        if config.critic_mode == "crossq":
            _check_crossq_critics(self.critics[0], self.backbone_name)
            self._critic_terms_fn = self._crossq_critic_terms
            self.critics.eval()  # running statistics, except in the critic loss's joint pass
        if config.compile:
            # Compiled lazily, at the first call; the noise is drawn outside (a torch.Generator
            # argument would break the graph).
            self._critic_terms_fn = torch.compile(self._critic_terms, dynamic=False)
            self._actor_terms_fn = torch.compile(self._actor_terms, dynamic=False)

    # ---------------------------------------------------------------- acting

    def policy(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's ``(mean [B, N], log_std [B, N])`` with ``log_std`` clamped to
        ``[config.log_std_min, config.log_std_max]`` (a hard clamp: no gradient beyond them)."""
        mean, log_std = self.actor(tokens, mask, globals_)  # [B, N], [B, N]
        return mean, log_std.clamp(self.config.log_std_min, self.config.log_std_max)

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
            A tensor on the agent's device; the caller scales it by
            :data:`morph.morphology.THETA_MAX` to get radians.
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

    # ---------------------------------------------------------------- losses

    def _alpha_per_sample(self, group: torch.Tensor) -> torch.Tensor:
        return self.alpha.per_sample(group)  # [B]

    def _noise(self, batch: Batch) -> torch.Tensor:
        """Standard normal ``[B, N]`` from the agent's generator, as the policy sampler draws it."""
        return torch.randn(
            batch.mask.shape,
            generator=self.generator,
            device=batch.mask.device,
            dtype=batch.tokens.dtype,
        )

    @torch.no_grad()
    def critic_target(self, batch: Batch) -> torch.Tensor:
        """``y [B]`` of the module docstring (no gradient)."""
        return self._target(batch, self._noise(batch), self._alpha_per_sample(batch.group))

    def critic_loss(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """``(loss(Q1, y) + loss(Q2, y), mean Q)`` on the batch's stored actions (MSE or Huber,
        :attr:`SACConfig.critic_loss`)."""
        return self._critic_terms(batch, self._noise(batch), self._alpha_per_sample(batch.group))

    def actor_loss(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean(alpha log pi - min Q), log pi [B])`` for a fresh reparameterised sample."""
        return self._actor_terms(batch, self._noise(batch), self._alpha_per_sample(batch.group))

    @torch.no_grad()
    def _target(self, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
        """``y [B]`` with the next-state policy noise ``[B, N]`` and ``alpha [B]`` given."""
        mean, log_std = self.policy(batch.next_tokens, batch.mask, batch.next_globals)
        nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
        q_next = torch.minimum(
            self.target_critics[0](batch.next_tokens, batch.mask, batch.next_globals, nxt.action),
            self.target_critics[1](batch.next_tokens, batch.mask, batch.next_globals, nxt.action),
        )  # [B]
        return self._bootstrapped(batch, q_next - alpha * nxt.log_prob)  # [B]

    def _bootstrapped(self, batch: Batch, soft_v: torch.Tensor) -> torch.Tensor:
        """``y = r + discount * (1 - terminated) * soft_v [B]``: a time limit (``truncated``)
        still bootstraps; ``discount`` is ``gamma``, or the batch's ``gamma ** m`` for m-step
        transitions (whose ``r`` is the m-step return)."""
        not_done = (~batch.terminated).to(soft_v.dtype)  # [B]
        if batch.discount is not None:
            return batch.reward + batch.discount * not_done * soft_v  # [B]
        return batch.reward + self.config.gamma * not_done * soft_v  # [B]

    def _regression(
        self, q1: torch.Tensor, q2: torch.Tensor, y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(L(q1, y) + L(q2, y), mean Q)`` with ``L`` the configured MSE or Huber loss."""
        if self.config.critic_loss == "huber":
            delta = self.config.huber_delta
            loss = F.huber_loss(q1, y, delta=delta) + F.huber_loss(q2, y, delta=delta)
        else:
            loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        return loss, 0.5 * (q1.detach().mean() + q2.detach().mean())

    def _critic_terms(
        self, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`critic_loss` with the target's policy noise ``[B, N]`` and ``alpha [B]`` given."""
        y = self._target(batch, noise, alpha)  # [B]
        actions = torch.where(batch.mask, batch.actions, batch.actions.new_zeros(()))  # [B, N]
        q1 = self.critics[0](batch.tokens, batch.mask, batch.globals, actions)  # [B]
        q2 = self.critics[1](batch.tokens, batch.mask, batch.globals, actions)  # [B]
        return self._regression(q1, q2, y)

    def _crossq_critic_terms(
        self, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """CrossQ's critic loss (``config.critic_mode``): ``(s, a)`` and ``(s', a')`` through each
        critic in one pass in training mode, the target from that pass's ``Q(s', a')``."""
        with torch.no_grad():
            mean, log_std = self.policy(batch.next_tokens, batch.mask, batch.next_globals)
            nxt = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
        b = batch.reward.shape[0]
        actions = torch.where(batch.mask, batch.actions, batch.actions.new_zeros(()))  # [B, N]
        tokens = torch.cat((batch.tokens, batch.next_tokens))  # [2B, N, F]
        mask = torch.cat((batch.mask, batch.mask))  # [2B, N]
        globals_ = torch.cat((batch.globals, batch.next_globals))  # [2B, G]
        both = torch.cat((actions, nxt.action))  # [2B, N]
        self.critics.train()
        try:
            q1, q1_next = self.critics[0](tokens, mask, globals_, both).split(b)  # [B] x2
            q2, q2_next = self.critics[1](tokens, mask, globals_, both).split(b)  # [B] x2
        finally:
            self.critics.eval()
        with torch.no_grad():
            y = self._bootstrapped(batch, torch.minimum(q1_next, q2_next) - alpha * nxt.log_prob)
        return self._regression(q1, q2, y)

    def _actor_terms(
        self, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`actor_loss` with the policy noise ``[B, N]`` and ``alpha [B]`` given."""
        mean, log_std = self.policy(batch.tokens, batch.mask, batch.globals)  # [B, N] x2
        pi = sample_masked_tanh_gaussian(mean, log_std, batch.mask, noise=noise)
        q = torch.minimum(
            self.critics[0](batch.tokens, batch.mask, batch.globals, pi.action),
            self.critics[1](batch.tokens, batch.mask, batch.globals, pi.action),
        )  # [B]
        loss = (alpha * pi.log_prob - q).mean()
        return loss, pi.log_prob

    # ---------------------------------------------------------------- update

    def update(self, batch: Batch) -> UpdateStats:
        """One gradient step of the critics, the actor and the temperature; maybe the targets.

        The arithmetic of :meth:`critic_loss`, a critic step, :meth:`actor_loss` and an actor step,
        with the same random draws (``tests/bench/test_train_bench.py`` checks that the result is
        bitwise that of calling those methods in turn). For speed (figures from
        ``python -m morph.bench train``, in ``docs/benchmarks.md``, "Training throughput"):

        * the noise of both policy samples is drawn up front, in the order the two losses draw it,
          and ``alpha`` per sample is looked up once (it only changes after the actor step), so
          that the loss computations are pure tensor functions that ``torch.compile`` can take;
        * ``config.compile`` swaps in compiled versions of them (gru -26 % per update);
        * ``config.matmul_precision`` is applied around the network passes, and restored after
          (``"medium"``: mlp -14 %);
        * the actor's backward stops at the actor's parameters (``backward(inputs=...)``): the
          critics' weight gradients of the actor loss are never computed;
        * :attr:`timer` sections cost a method call unless a
          :class:`~morph.sac.timing.SectionTimer` is set.

        Measured and not kept (slower on the CPU): one actor pass over ``[s'; s]`` (its backward
        then runs over twice the rows: +28 % actor time for the mlp), and both critics as one
        ``vmap`` ensemble (+28 %) or batched-matmul ensemble (no gain with bf16 products).
        """
        if batch.tokens.device != self.device:
            batch = batch.to(self.device, non_blocking=True)
        self._check_groups(batch.group)
        timer = self.timer
        noise_next = self._noise(batch)  # [B, N] drawn first, as critic_loss draws it
        noise_pi = self._noise(batch)  # [B, N] then the actor loss's
        alpha = self._alpha_per_sample(batch.group)  # [B]
        with matmul_precision(self.config.matmul_precision):
            with timer.section("critic"):
                critic_loss, q_mean = self._critic_terms_fn(batch, noise_next, alpha)
                self.critic_optimizer.zero_grad(set_to_none=True)
                critic_loss.backward()
                self._clip(self.critic_optimizer)
                self.critic_optimizer.step()
            with timer.section("actor"):
                actor_loss, log_prob = self._actor_terms_fn(batch, noise_pi, alpha)
                self.actor_optimizer.zero_grad(set_to_none=True)
                # No gradient is computed for, or accumulated into, the critics.
                actor_loss.backward(inputs=self._actor_params)
                self._clip(self.actor_optimizer)
                self.actor_optimizer.step()
        with timer.section("temperature"):
            n_real = batch.mask.sum(dim=-1)  # [B]
            log_prob = log_prob.detach()  # [B]
            alpha_loss = self.alpha.update(log_prob, n_real, batch.group)
        self.num_updates += 1
        with timer.section("target update"):
            crossq = self.config.critic_mode == "crossq"  # (no target critics to update)
            if not crossq and self.num_updates % self.config.target_update_interval == 0:
                polyak_update(self.critics, self.target_critics, self.config.tau)
        return UpdateStats(
            critic_loss=critic_loss.detach(),
            actor_loss=actor_loss.detach(),
            alpha=self.alpha.values().clone(),
            alpha_loss=alpha_loss,
            entropy=(-log_prob / n_real.to(log_prob.dtype)).mean(),
            q_mean=q_mean,
        )

    def _check_groups(self, group: torch.Tensor) -> None:
        """Group ids must lie in ``[0, num_groups)``: a ValueError on the CPU; on an accelerator an
        asynchronous device assert, so the check costs no host synchronisation."""
        valid = ((group >= 0) & (group < self.num_groups)).all()
        if group.device.type == "cpu":
            if not bool(valid):
                raise ValueError(
                    f"batch.group ids must be in [0, {self.num_groups}) (num_groups); got values in "
                    f"[{int(group.min())}, {int(group.max())}]"
                )
        else:
            torch._assert_async(valid, f"batch.group ids must be in [0, {self.num_groups})")

    def _clip(self, optimizer: torch.optim.Optimizer) -> None:
        if self.config.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(_params_of(optimizer), self.config.max_grad_norm, foreach=True)

    # ---------------------------------------------------------------- fine-tuning

    def set_finetune_mode(self, mode: str) -> None:
        """Freeze per ``mode`` (see the module docstring) and rebuild the two network optimisers.

        The new optimisers cover the trainable parameters only and start with fresh Adam moments;
        the temperature and its optimiser are kept.
        """
        if mode not in FINETUNE_MODES:
            raise ValueError(f"fine-tune mode must be one of {FINETUNE_MODES}; got {mode!r}")
        self.actor.requires_grad_(True)
        self.critics.requires_grad_(True)
        frozen = [self.actor] if mode == "frozen-trunk" else []
        if mode == "heads":
            frozen = [self.actor, *self.critics]
        for module in frozen:
            module.requires_grad_(False)
            module.output_layer.requires_grad_(True)
        self.finetune_mode = mode
        self.actor_optimizer, self.critic_optimizer = self._build_optimizers()

    def _build_optimizers(self) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        actor_params = [p for p in self.actor.parameters() if p.requires_grad]
        critic_params = [p for p in self.critics.parameters() if p.requires_grad]
        for params, what in ((actor_params, "actor"), (critic_params, "critics")):
            if not params:
                raise ValueError(
                    f"fine-tune mode {self.finetune_mode!r} leaves the {what} of backbone "
                    f"{self.backbone_name!r} nothing to train (its output_layer has no parameters)"
                )
        self._actor_params = actor_params
        return (
            _adam(actor_params, self.config.actor_lr),
            _adam(critic_params, self.config.critic_lr),
        )

    # ---------------------------------------------------------------- bookkeeping

    def parameter_counts(self) -> dict[str, int]:
        """Parameters of the actor and of ONE critic, in total and trainable (per the fine-tune
        mode; the frozen count is the difference)."""
        return {
            "actor": _count(self.actor.parameters()),
            "critic": _count(self.critics[0].parameters()),
            "actor_trainable": _count(p for p in self.actor.parameters() if p.requires_grad),
            "critic_trainable": _count(p for p in self.critics[0].parameters() if p.requires_grad),
        }

    def state_dict(self) -> dict[str, Any]:
        """Everything an exact resume needs, as tensors, numbers, strings, dicts and lists.

        Readable by ``torch.load(weights_only=True)``. Tensors are references (as with
        ``nn.Module.state_dict``); ``torch.save`` copies them.
        """
        return {
            "backbone": self.backbone_name,
            "backbone_config": _config_dict(self.backbone_config),
            "spec": dataclasses.asdict(self.spec),
            "sac_config": self.config.to_dict(),
            "num_groups": self.num_groups,
            "finetune_mode": self.finetune_mode,
            "actor": self.actor.state_dict(),
            "critics": [c.state_dict() for c in self.critics],
            "target_critics": [c.state_dict() for c in self.target_critics],
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha": self.alpha.state_dict(),
            "num_updates": self.num_updates,
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` exactly: networks, targets, optimisers, alpha, counter, RNG.

        The optimisers' hyper-parameters (learning rates) come back from the saved state.

        Raises:
            ValueError: if the state is of another backbone, backbone config, spec, group count
                or alpha mode.
        """
        self._check_compatible(state)
        if state["alpha"]["mode"] != self.config.alpha_mode:
            raise ValueError(
                f"state uses alpha_mode {state['alpha']['mode']!r}; this agent uses "
                f"{self.config.alpha_mode!r}"
            )
        if state["num_groups"] != self.num_groups:
            raise ValueError(
                f"state has num_groups={state['num_groups']}; this agent has {self.num_groups}"
            )
        self.load_weights(state)
        self.set_finetune_mode(state["finetune_mode"])
        # deepcopy: Optimizer.load_state_dict keeps the given moment tensors by reference.
        self.actor_optimizer.load_state_dict(copy.deepcopy(state["actor_optimizer"]))
        self.critic_optimizer.load_state_dict(copy.deepcopy(state["critic_optimizer"]))
        self.alpha.load_state_dict(state["alpha"])
        self.num_updates = int(state["num_updates"])
        self.generator.set_state(state["generator"])

    def load_weights(self, state: dict[str, Any]) -> None:
        """Load only the actor, critics and target critics of ``state`` (for fine-tuning).

        Keeps this agent's optimisers, temperature, counter, generator and fine-tune mode; a
        fine-tune carries the saved temperature over with :meth:`carry_alpha`. ``spec.n_max`` may differ from the saved one (to
        fine-tune or evaluate on longer arms): backbones whose weights do not depend on it load
        fine, the others (``mlp``) fail with a ValueError naming the mismatch.
        """
        self._check_compatible(state, same_n_max=False)
        pairs = [(self.actor, state["actor"], "actor")]
        pairs += [(m, sd, "critic") for m, sd in zip(self.critics, state["critics"], strict=True)]
        pairs += [
            (m, sd, "target critic")
            for m, sd in zip(self.target_critics, state["target_critics"], strict=True)
        ]
        for module, saved, what in pairs:
            try:
                module.load_state_dict(saved)
            except RuntimeError as err:
                raise ValueError(
                    f"the saved {what} does not fit this agent (saved spec {state.get('spec')}, "
                    f"this agent's {dataclasses.asdict(self.spec)}): {str(err).splitlines()[0]}"
                ) from None

    def carry_alpha(self, state: dict[str, Any]) -> list[float]:
        """Start this agent's temperature from the one saved in ``state`` (a fine-tune).

        With as many groups as the saved agent, group ``g`` gets the saved group ``g``; otherwise
        (a 2+4-link agent fine-tuned on one arm, say) every group gets the mean of the saved
        ``log alpha``. The temperature's optimiser starts afresh.

        Returns:
            The carried ``log alpha`` per group.
        """
        saved = torch.as_tensor(state["alpha"]["log_alpha"], dtype=torch.float32).reshape(-1)
        if saved.numel() == 0 or not bool(torch.isfinite(saved).all()):
            raise ValueError(f"the saved log alpha must be finite numbers; got {saved.tolist()}")
        if saved.numel() != self.num_groups:
            saved = saved.mean().expand(self.num_groups)
        self.alpha.set_log_alpha(saved.to(self.device))
        return [float(v) for v in self.alpha.log_alpha().cpu()]

    def _check_compatible(self, state: dict[str, Any], *, same_n_max: bool = True) -> None:
        if state.get("backbone") != self.backbone_name:
            raise ValueError(
                f"state is of backbone {state.get('backbone')!r}; this agent uses "
                f"{self.backbone_name!r}"
            )
        mine = _config_dict(self.backbone_config)
        saved_config = state.get("backbone_config")
        if self.backbone_config is not None:
            saved_config = _saved_backbone_config(saved_config, type(self.backbone_config))
        if saved_config != mine:
            raise ValueError(
                f"state has backbone config {state.get('backbone_config')}; this agent has {mine}"
            )
        spec = dataclasses.asdict(self.spec)
        saved = dict(state.get("spec") or {})
        if not same_n_max:
            saved.pop("n_max", None)
            spec.pop("n_max")
        if saved != spec:
            raise ValueError(f"state has spec {state.get('spec')}; this agent has {self.spec}")

    @classmethod
    def from_state_dict(
        cls,
        state: dict[str, Any],
        *,
        device: torch.device | str = "cpu",
        backbone: Any = None,
    ) -> SACAgent:
        """Rebuild an agent from :meth:`state_dict` alone (e.g. to evaluate a checkpoint).

        Args:
            state: what :meth:`state_dict` returned (possibly through a checkpoint file).
            device: where to put it.
            backbone: the backbone class, if it is not in the registry as ``state["backbone"]``.
        """
        bb = resolve_backbone(state["backbone"] if backbone is None else backbone)
        config_cls = type(bb.presets["default"])
        saved_config = _saved_backbone_config(state.get("backbone_config"), config_cls)
        backbone_config = config_cls(**saved_config) if saved_config is not None else None
        agent = cls(
            bb,
            BackboneSpec(**state["spec"]),
            backbone_config,
            SACConfig.from_dict(state["sac_config"]),
            num_groups=int(state["num_groups"]),
            device=device,
        )
        agent.load_state_dict(state)
        return agent


@contextmanager
def matmul_precision(precision: str) -> Iterator[None]:
    """Run the block with ``torch.set_float32_matmul_precision(precision)``, then restore it.

    A no-op (no call into torch) when the process already uses ``precision``.
    """
    before = torch.get_float32_matmul_precision()
    if before == precision:
        yield
        return
    torch.set_float32_matmul_precision(precision)
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)


def resolve_backbone(backbone: str | Any) -> Any:
    """A backbone class from a registry name, or the class itself after a contract check."""
    if isinstance(backbone, str):
        try:
            from morph.backbones import get_backbone
        except ImportError as err:
            raise ValueError(
                f"cannot look up backbone {backbone!r}: the registry morph.backbones is not "
                f"available ({err}); pass a backbone class instead"
            ) from None
        return get_backbone(backbone)
    missing = [
        a for a in ("name", "presets", "build_actor", "build_critic") if not hasattr(backbone, a)
    ]
    if missing:
        raise ValueError(
            f"backbone must be a registered name or a class with name, presets, build_actor and "
            f"build_critic; {backbone!r} lacks {missing}"
        )
    return backbone


def resolve_backbone_config(backbone: Any, config: Any) -> Any:
    """``None`` -> the ``"default"`` preset; a string -> that preset; anything else as given."""
    if config is None:
        config = "default"
    if isinstance(config, str):
        if config not in backbone.presets:
            raise ValueError(
                f"backbone {backbone.name!r} has no preset {config!r}; presets: "
                f"{sorted(backbone.presets)}"
            )
        return backbone.presets[config]
    return config


def _adam(params: list[nn.Parameter], lr: float) -> torch.optim.Optimizer:
    """Adam with the fused kernel where the device supports it, else the multi-tensor one."""
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


def _params_of(optimizer: torch.optim.Optimizer) -> list[torch.Tensor]:
    return [p for group in optimizer.param_groups for p in group["params"]]


def _check_crossq_critics(critic: nn.Module, backbone: str) -> None:
    """CrossQ needs critics that batch-renormalise (and no LayerNorm in their Q layers)."""
    names = {type(m).__name__ for m in critic.modules()}
    if "BatchRenorm1d" not in names:
        raise ValueError(
            f"sac.critic_mode=crossq needs critics with batch renormalisation; backbone "
            f"{backbone!r} built one without: --set backbone.critic_batch_renorm=true "
            "--set backbone.critic_layer_norm=false"
        )


def _output_params(module: nn.Module, what: str, backbone: str) -> set[int]:
    """Ids of the parameters of ``module.output_layer``, checked to be the module's own."""
    layer = getattr(module, "output_layer", None)
    if not isinstance(layer, nn.Module):
        raise ValueError(
            f"backbone {backbone!r} built a {what} without an output_layer module "
            "(see morph.backbones.base)"
        )
    own = {id(p) for p in module.parameters()}
    ids = {id(p) for p in layer.parameters()}
    if not ids or not ids <= own:
        raise ValueError(
            f"backbone {backbone!r}: the {what}'s output_layer must be a sub-module with "
            "parameters (see morph.backbones.base)"
        )
    return ids


def _count(params: Iterable[nn.Parameter]) -> int:
    return int(sum(p.numel() for p in params))


def _config_dict(config: Any) -> dict[str, Any] | None:
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return dataclasses.asdict(config)
    return None


def _derive_seeds(seed: int | None) -> tuple[int | None, int | None]:
    """Two independent 63-bit seeds (initialisation, sampling) from one, via a SeedSequence."""
    if seed is None:
        return None, None
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be an int >= 0 or None; got {seed!r}")
    words = np.random.SeedSequence(seed).generate_state(2, dtype=np.uint64)
    return int(words[0] >> np.uint64(1)), int(words[1] >> np.uint64(1))


def _saved_backbone_config(saved: dict[str, Any] | None, config_cls: type) -> dict[str, Any] | None:
    """A checkpoint's backbone config, brought up to date: checkpoints written before
    ``critic_layer_norm`` existed (it is now True by default) had critics without LayerNorm, and
    those written before ``critic_batch_renorm`` existed had none of it."""
    if saved is None:
        return saved
    names = {f.name for f in dataclasses.fields(config_cls)}
    upgraded = dict(saved)
    if "critic_layer_norm" in names and "critic_layer_norm" not in saved:
        upgraded["critic_layer_norm"] = False
    if "critic_batch_renorm" in names and "critic_batch_renorm" not in saved:
        upgraded["critic_batch_renorm"] = False
    return upgraded
