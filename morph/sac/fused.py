"""The whole gradient step as one pure tensor program: ``sac.fused=true``.

:meth:`morph.sac.agent.SACAgent.update` normally runs the critic loss, its backward and Adam
step, then the actor loss, its backward and Adam step, as separate calls: autograd's engine, the
optimisers and (with ``sac.compile``) two compiled graphs, with Python between them. Here both
losses are differentiated with :func:`torch.func.grad_and_value` over the trainable parameters
(:func:`torch.func.functional_call`), and both Adam steps and the Polyak step are written as
in-place tensor arithmetic on the parameters and the optimisers' own state (``exp_avg``,
``exp_avg_sq``, ``step``), so that the critic step, the actor step and the target update are one
function that ``torch.compile`` can take whole (with ``sac.compile``; eager otherwise).

What it computes is the plain update's, to rounding: the actor loss reads the critics after
their step, its gradient reaches the actor's parameters only, gradient clipping
(``sac.max_grad_norm``) is :func:`torch.nn.utils.clip_grad_norm_`'s, and the Adam arithmetic is
:class:`torch.optim.Adam`'s (no weight decay, no AMSGrad), on the same state tensors, so a
checkpoint written by either path resumes on the other. A shared learned temperature
(``alpha_mode="auto-shared"``, plain Adam) is stepped in the same function, after the actor; a
per-group one (``SparseAdam``, which moves only the rows a batch touched) keeps its own step,
after the function, as in the plain update.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import torch
from torch import nn

from morph.buffer import Batch
from morph.sac import losses
from morph.sac.alpha import Temperature
from morph.sac.config import SACConfig
from morph.sac.networks import Networks


class FusedTerms(NamedTuple):
    """What one fused step computed (all detached)."""

    critic_loss: torch.Tensor  # []
    q_mean: torch.Tensor  # []
    actor_loss: torch.Tensor  # []
    log_prob: torch.Tensor  # [B] the actor's sample, for the temperature step
    alpha_loss: torch.Tensor | None  # [] when the step took the temperature's, else None


class _Losses(nn.Module):
    """The networks as one module, so :func:`torch.func.functional_call` can swap parameters by
    name (``actor.*``, ``critics.0.*``, ``critics.1.*``); ``forward`` is either loss."""

    def __init__(self, nets: Networks, config: SACConfig) -> None:
        super().__init__()
        self.actor, self.critics = nets.actor, nets.critics
        self.target_critics = nets.target_critics
        self.config = config

    def forward(
        self, which: str, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor
    ) -> tuple[torch.Tensor, Any]:
        nets = Networks(self.actor, self.critics, self.target_critics)
        if which == "critic":
            critic = losses.CRITIC_LOSSES[self.config.critic_mode]
            terms: Any = critic(nets, batch, noise, alpha, self.config)
        else:
            terms = losses.actor_loss(nets, batch, noise, alpha, self.config)
        return terms.loss, terms


class _Adam(NamedTuple):
    """One optimiser's trainable parameters, their Adam state tensors and its settings."""

    params: list[torch.Tensor]
    names: list[str]  # each parameter's name in :class:`_Losses`
    exp_avgs: list[torch.Tensor]
    exp_avg_sqs: list[torch.Tensor]
    steps: list[torch.Tensor]  # [] each, on the device and in the dtype torch.optim.Adam uses
    lr: float
    betas: tuple[float, float]
    eps: float


def _adam(optimizer: torch.optim.Optimizer, names: dict[int, str]) -> _Adam:
    """The optimiser's one parameter group and its Adam state, created (zeros, as
    :class:`torch.optim.Adam` creates it at its first step) where missing."""
    if len(optimizer.param_groups) != 1:
        raise ValueError("sac.fused expects one parameter group per optimiser")
    group = optimizer.param_groups[0]
    if group.get("weight_decay", 0) or group.get("amsgrad", False) or group.get("maximize"):
        raise ValueError("sac.fused implements plain Adam: no weight_decay, amsgrad or maximize")
    params: list[torch.Tensor] = list(group["params"])
    # where torch.optim.Adam keeps ``step``: on the parameter's device for the fused and the
    # capturable implementations, else on the CPU (in float64 under a float64 default dtype)
    on_device = group.get("fused") or group.get("capturable")
    dtype = torch.float64 if torch.get_default_dtype() == torch.float64 else torch.float32
    for p in params:
        st = optimizer.state[p]
        if not st:
            step_dtype = torch.float32 if group.get("fused") else dtype
            st["step"] = torch.zeros((), dtype=step_dtype, device=p.device if on_device else "cpu")
            st["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            st["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    states = [optimizer.state[p] for p in params]
    beta1, beta2 = group["betas"]
    return _Adam(
        params,
        [names[id(p)] for p in params],
        [st["exp_avg"] for st in states],
        [st["exp_avg_sq"] for st in states],
        [st["step"] for st in states],
        float(group["lr"]),
        (float(beta1), float(beta2)),
        float(group["eps"]),
    )


def _clip(grads: Sequence[torch.Tensor], max_norm: float | None) -> list[torch.Tensor]:
    """``clip_grad_norm_``'s scaling (total 2-norm, ``max_norm / (norm + 1e-6)`` capped at 1)."""
    if max_norm is None:
        return list(grads)
    norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))
    coef = torch.clamp(max_norm / (norm + 1e-6), max=1.0)
    return [g * coef for g in grads]


def _adam_step(adam: _Adam, grads: Sequence[torch.Tensor]) -> None:
    """:class:`torch.optim.Adam`'s step, in place (no weight decay, no AMSGrad)."""
    beta1, beta2 = adam.betas
    state = zip(adam.params, grads, adam.exp_avgs, adam.exp_avg_sqs, adam.steps, strict=True)
    for p, g, m, v, step in state:
        step.add_(1)
        m.lerp_(g, 1 - beta1)
        v.mul_(beta2).addcmul_(g, g, value=1 - beta2)
        bias1 = 1 - beta1**step
        bias2_sqrt = (1 - beta2**step).sqrt()
        denom = (v.sqrt() / bias2_sqrt).add_(adam.eps)
        p.sub_((adam.lr / bias1) * m / denom)


FusedStep = Callable[
    [Batch, torch.Tensor, torch.Tensor, torch.Tensor, bool, torch.optim.Optimizer,
     torch.optim.Optimizer, Temperature | None],
    FusedTerms,
]  # fmt: skip
"""``(batch, noise_next [B, N], noise_pi [B, N], alpha [B], polyak, actor_optimizer,
critic_optimizer, temperature) -> FusedTerms``."""


def make_fused_step(nets: Networks, config: SACConfig) -> FusedStep:
    """The fused critic step, actor step, (when ``polyak``) target update and (given a
    :class:`Temperature`) temperature step of ``nets``, compiled with ``torch.compile`` when
    ``config.compile``. A per-group temperature (``SparseAdam``) is left to its own step.

    The optimisers are arguments and their parameter lists and state are read at every call, so
    rebuilt optimisers (a fine-tune mode) and loaded state dicts (a resume) are followed.
    """
    if config.critic_mode != "polyak":
        raise ValueError(
            f"sac.fused supports critic_mode='polyak' only; got {config.critic_mode!r} "
            "(CrossQ switches its critics between training and evaluation mode within an update)"
        )
    module = _Losses(nets, config)
    buffers = [name for name, _ in module.named_buffers()]
    if buffers:
        raise ValueError(
            f"sac.fused needs networks without buffers; these have {buffers[:3]} (batch "
            "renormalisation's running statistics, which torch.func cannot update in place): "
            "set sac.fused=false, or backbone.critic_batch_renorm=false"
        )
    names = {id(p): name for name, p in module.named_parameters()}

    def grads_of(
        which: str, batch: Batch, noise: torch.Tensor, alpha: torch.Tensor, adam: _Adam
    ) -> tuple[list[torch.Tensor], Any]:
        def objective(weights: dict[str, torch.Tensor]) -> tuple[torch.Tensor, Any]:
            return torch.func.functional_call(module, weights, (which, batch, noise, alpha))

        weights = dict(zip(adam.names, adam.params, strict=True))
        grads, terms = torch.func.grad(objective, has_aux=True)(weights)
        return _clip([grads[k] for k in adam.names], config.max_grad_norm), terms

    def step(
        batch: Batch,
        noise_next: torch.Tensor,
        noise_pi: torch.Tensor,
        alpha: torch.Tensor,
        polyak: bool,
        actor_adam: _Adam,
        critic_adam: _Adam,
        temp_adam: _Adam | None,
        per_joint: float,
    ) -> FusedTerms:
        grads, critic = grads_of("critic", batch, noise_next, alpha, critic_adam)
        with torch.no_grad():
            _adam_step(critic_adam, grads)
        grads, actor = grads_of("actor", batch, noise_pi, alpha, actor_adam)
        with torch.no_grad():
            _adam_step(actor_adam, grads)
            if polyak:
                online: list[torch.Tensor] = [p for c in nets.critics for p in c.parameters()]
                target: list[torch.Tensor] = [
                    p for c in nets.target_critics for p in c.parameters()
                ]
                torch._foreach_lerp_(target, online, config.tau)
        log_prob = actor.log_prob.detach()  # [B]
        alpha_loss = None
        if temp_adam is not None:
            n_real = batch.mask.sum(dim=-1)  # [B]

            def temperature(weights: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
                loss = losses.temperature_loss(weights["t"][0, 0], log_prob, n_real, per_joint)
                return loss, loss.detach()

            weights = dict(zip(temp_adam.names, temp_adam.params, strict=True))
            grads, alpha_loss = torch.func.grad(temperature, has_aux=True)(weights)
            with torch.no_grad():
                _adam_step(temp_adam, [grads[k] for k in temp_adam.names])
        return FusedTerms(
            critic.loss.detach(), critic.q_mean.detach(), actor.loss.detach(), log_prob,
            alpha_loss,
        )  # fmt: skip

    def step_without_outer_graph(*args: Any) -> FusedTerms:
        # torch.func.grad differentiates inside regardless; outside it nothing needs a graph
        with torch.no_grad():
            return step(*args)

    compiled = (
        torch.compile(step_without_outer_graph, dynamic=False)
        if config.compile
        else step_without_outer_graph
    )

    def run(
        batch: Batch,
        noise_next: torch.Tensor,
        noise_pi: torch.Tensor,
        alpha: torch.Tensor,
        polyak: bool,
        actor_optimizer: torch.optim.Optimizer,
        critic_optimizer: torch.optim.Optimizer,
        temperature: Temperature | None,
    ) -> FusedTerms:
        actor_adam, critic_adam = _adam(actor_optimizer, names), _adam(critic_optimizer, names)
        temp_adam, per_joint = None, 0.0
        if temperature is not None:
            temp_adam = _adam(temperature.optimizer, {id(temperature.log_alpha): "t"})
            per_joint = temperature.target_entropy_per_joint
        return compiled(
            batch, noise_next, noise_pi, alpha, polyak, actor_adam, critic_adam, temp_adam,
            per_joint,
        )  # fmt: skip

    return run


__all__ = ["FusedStep", "FusedTerms", "make_fused_step"]
