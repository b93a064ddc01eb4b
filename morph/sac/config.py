"""Hyper-parameters of the SAC core, as one frozen dataclass.

Counting convention: a *vector-env step* advances K arms at once and yields K transitions; one
transition is one *arm-step*. Every count here (``buffer_size``, ``learning_starts``) and the update
ratio ``updates_per_step`` are per arm-step, so a run means the same thing whatever K is: with
``updates_per_step = 0.25`` and K = 8 arms, each vector-env step earns 2 gradient updates.
:func:`updates_due` turns the arm-step count into the number of updates owed, without state, so a
resumed run keeps exactly the same schedule.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

from morph.backbones.base import LOG_STD_BOUNDS
from morph.sac.units import TOKEN_UNITS

AlphaMode = Literal["auto-shared", "auto-per-group", "fixed"]
ALPHA_MODES: tuple[str, ...] = ("auto-shared", "auto-per-group", "fixed")
"""Accepted values of :attr:`SACConfig.alpha_mode` (see :mod:`morph.sac.alpha`)."""

CriticLoss = Literal["mse", "huber"]
CRITIC_LOSSES: tuple[str, ...] = ("mse", "huber")

CriticMode = Literal["polyak", "crossq"]
CRITIC_MODES: tuple[str, ...] = ("polyak", "crossq")
"""Accepted values of :attr:`SACConfig.critic_loss`."""

HerStrategy = Literal["future", "window"]
HER_STRATEGIES: tuple[str, ...] = ("future", "window")
"""Accepted values of :attr:`SACConfig.her_strategy` (the goals of :mod:`morph.her`)."""

TokenUnits = Literal["metres", "reach"]

MatmulPrecision = Literal["highest", "high", "medium"]
MATMUL_PRECISIONS: tuple[str, ...] = ("highest", "high", "medium")
"""Accepted values of :attr:`SACConfig.matmul_precision` (``torch.set_float32_matmul_precision``)."""


@dataclass(frozen=True)
class SACConfig:
    """Soft Actor-Critic hyper-parameters (defaults follow Haarnoja et al. 2018 / CleanRL)."""

    gamma: float = 0.99
    """Discount factor, in ``[0, 1)``."""

    tau: float = 0.005
    """Polyak coefficient of the target critics, in ``(0, 1]``:
    ``target += tau * (online - target)``."""

    actor_lr: float = 3e-4
    """Adam learning rate of the actor."""

    critic_lr: float = 3e-4
    """Adam learning rate of the two critics (one optimiser over both)."""

    alpha_lr: float = 3e-4
    """Adam learning rate of ``log alpha`` (unused when ``alpha_mode == "fixed"``)."""

    batch_size: int = 256
    """Transitions per gradient update."""

    buffer_size: int = 1_000_000
    """Replay capacity in transitions (arm-steps)."""

    learning_starts: int = 5_000
    """Arm-steps collected (with uniform random actions, by the trainer) before the first update."""

    updates_per_step: float = 1.0
    """Gradient updates per arm-step (not per vector-env step); fractions allowed (``0.125``)."""

    init_alpha: float = 1.0
    """Initial entropy temperature (every group starts here); the value used in ``"fixed"`` mode."""

    alpha_mode: AlphaMode = "auto-shared"
    """``"auto-shared"`` (one learned alpha), ``"auto-per-group"`` (one per training morphology
    group) or ``"fixed"`` (``init_alpha`` for ever). See :mod:`morph.sac.alpha`."""

    backup_entropy: bool = True
    """Whether the critics' TD target carries the entropy bonus, ``- alpha_b log pi(a'|s')`` (soft
    Q-learning, as in Haarnoja et al.). ``False`` bootstraps from ``min_j Q'_j(s', a')`` alone
    (jaxrl's ``backup_entropy=False``): the critics then estimate the task's return, whose scale does
    not move as the temperature falls, and the entropy acts only through the actor's loss."""

    target_entropy_per_joint: float = -1.0
    """Target entropy per real joint; a sample's target is this times its number of real links."""

    log_std_min: float = LOG_STD_BOUNDS[0]
    """Lower clamp of the actor's raw ``log_std`` (default -5: std 0.0067 in pre-tanh units)."""

    log_std_max: float = LOG_STD_BOUNDS[1]
    """Upper clamp of the actor's raw ``log_std`` (default 2: std 7.4)."""

    target_update_interval: int = 1
    """Gradient updates between two Polyak updates of the target critics."""

    critic_loss: CriticLoss = "mse"
    """Regression loss of each critic on its TD target: ``"mse"`` (squared error, as in Haarnoja
    et al. and SB3) or ``"huber"`` (``F.huber_loss`` with :attr:`huber_delta`: quadratic within
    ``delta`` of the target, linear beyond, so one transition's gradient is at most ``delta``
    however far its target jumps). With plain critics, Huber kept the +250 success bonus from
    collapsing learning; the LayerNorm critics of the default presets (``critic_layer_norm``)
    learn better with MSE than with Huber, hence the default. Runs: ``docs/learning.md`` ("env4
    from scratch, ``mlp`` (256×256): what fixed the collapse")."""

    critic_mode: CriticMode = "polyak"
    """How the TD target is bootstrapped. ``"polyak"``: from target critics that trail the
    critics by Polyak averaging (``tau``, ``target_update_interval``), as in SAC.
    ``"crossq"`` (Bhatt et al., ICLR 2024): no target critics; the critics, which must
    batch-renormalise their hidden layers (``--set backbone.critic_batch_renorm=true
    --set backbone.critic_layer_norm=false``), see ``(s, a)`` and ``(s', a')`` in one joint
    forward pass, so that both share the batch statistics, and the target is that pass's
    ``Q(s', a')`` without gradient. The actor's loss reads the critics in evaluation mode (running
    statistics). Not with ``compile``."""

    huber_delta: float = 1.0
    """Where the Huber loss turns from quadratic to linear, in units of Q."""

    max_grad_norm: float | None = None
    """If set, clip the global gradient norm of each optimiser's parameters to this value."""

    matmul_precision: MatmulPrecision = "highest"
    """Precision of float32 matrix products while the agent updates and acts, set with
    ``torch.set_float32_matmul_precision`` for the duration of the call (and restored after):
    ``"highest"``, IEEE float32; ``"high"``, TF32 on CUDA; ``"medium"``, bfloat16 products
    accumulated in float32 (oneDNN on CPUs with AMX / AVX512-BF16, bf16 tensor cores on CUDA).
    Tensors stay float32 either way. ``"medium"`` makes the mlp's update faster (more so with
    ``compile``) without changing what it learns; it does not help the other backbones (their
    small products get slower in bf16). Figures: ``docs/benchmarks.md`` ("Training throughput":
    "What was done, what was measured and dropped", and the "Learning check")."""

    n_step: int = 1
    """Bootstrap from the state ``n`` steps ahead (:mod:`morph.nstep`): a stored transition's
    reward is ``sum_{j<m} gamma^j r_{t+j}`` and its target discount ``gamma^m``, with ``m = n``
    except at an episode's end, where ``m`` is the steps left. A success ends the sum and is not
    bootstrapped; a time limit is, from the final state. ``1``: plain one-step SAC."""

    her_future_k: int = 0
    """Hindsight relabelling of the reach task (:mod:`morph.her`): when an arm's episode ends,
    each of its transitions is stored again this many times, each time with the goal moved to a
    fingertip position reached later in the episode ("future" strategy), its tokens, hold
    counter, reward and ``terminated`` recomputed. ``0`` turns it off. Relabelled transitions
    share the replay buffer with the real ones and earn no gradient updates of their own."""

    her_strategy: HerStrategy = "future"
    """Which goal a relabelled copy gets (:mod:`morph.her`): ``"future"``, the fingertip position
    at a later step of the episode (Andrychowicz et al.); ``"window"``, the centre of the
    fingertip's bounding box over the ``HOLD_STEPS`` steps ending at that later step, which makes
    an arm that jitters in one place a relabelled success whenever the jitter fits in the goal
    square. Only read when ``her_future_k > 0``."""

    token_units: TokenUnits = "metres"
    """The units the networks read link tokens in (:mod:`morph.sac.units`): ``"metres"``, as the
    env gives them, or ``"reach"``, every token divided by its arm's reach (computed from the
    tokens), so that arms which differ only in scale look the same to the agent. Applies to
    every backbone, to acting and to the policy files exported from the run."""

    compile: bool = False
    """Compile the update's two loss computations (critic, actor) with ``torch.compile`` at the
    first update, which then also pays for the compilation (far longer with an empty inductor
    cache than with a warm one). It makes the gru's update faster, and the mlp's only with
    ``matmul_precision="medium"``; it does not help the transformer. Figures:
    ``docs/benchmarks.md`` ("Training throughput": "What was done, what was measured and
    dropped", and "``--compile`` auto: the gru's update compiled by default"). Off by default
    here, where tests and short runs would pay the compilation and the sparse gnn (whose node
    count follows the batch's link counts) would recompile; ``morph.train`` turns it on for long
    CPU runs of backbones that gain from it (``--compile`` auto: the gru, the transformer and the
    gnn with static shapes, its default preset), and records the choice in the run's config so
    that a resumed run keeps it."""

    fused: bool = False
    """Run the critic step, the actor step and the target update as one pure tensor program
    (:mod:`morph.sac.fused`: gradients by ``torch.func``, Adam and Polyak as in-place arithmetic
    on the same parameters and optimiser state), so that with ``compile`` the whole step is one
    ``torch.compile`` graph instead of two graphs with autograd and the optimisers between them.
    The same update to rounding; checkpoints of either path resume on the other. Only with
    ``critic_mode="polyak"`` and networks without buffers. Without ``compile`` it is slower than
    the plain update (``torch.func``'s per-call overhead), so it is meant compiled."""

    def __post_init__(self) -> None:
        _check_real("gamma", self.gamma)
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1); got {self.gamma}")
        _check_real("tau", self.tau)
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1]; got {self.tau}")
        for name in ("actor_lr", "critic_lr", "alpha_lr", "init_alpha", "updates_per_step"):
            value = getattr(self, name)
            _check_real(name, value)
            if not value > 0.0:
                raise ValueError(f"{name} must be > 0; got {value}")
        for name, low in (
            ("batch_size", 1),
            ("buffer_size", 1),
            ("learning_starts", 0),
            ("target_update_interval", 1),
            ("her_future_k", 0),
            ("n_step", 1),
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"{name} must be an int; got {value!r} ({type(value).__name__})")
            if value < low:
                raise ValueError(f"{name} must be >= {low}; got {value}")
        if self.alpha_mode not in ALPHA_MODES:
            raise ValueError(f"alpha_mode must be one of {ALPHA_MODES}; got {self.alpha_mode!r}")
        _check_real("target_entropy_per_joint", self.target_entropy_per_joint)
        _check_real("log_std_min", self.log_std_min)
        _check_real("log_std_max", self.log_std_max)
        if not self.log_std_min < self.log_std_max:
            raise ValueError(
                f"log_std_min must be < log_std_max; got {self.log_std_min} >= {self.log_std_max}"
            )
        if self.critic_loss not in CRITIC_LOSSES:
            raise ValueError(
                f"critic_loss must be one of {CRITIC_LOSSES}; got {self.critic_loss!r}"
            )
        if self.her_strategy not in HER_STRATEGIES:
            raise ValueError(
                f"her_strategy must be one of {HER_STRATEGIES}; got {self.her_strategy!r}"
            )
        if self.critic_mode not in CRITIC_MODES:
            raise ValueError(f"critic_mode must be one of {CRITIC_MODES}; got {self.critic_mode!r}")
        if self.critic_mode == "crossq" and self.compile:
            raise ValueError(
                "critic_mode='crossq' does not support compile=true (its critics switch between "
                "training and evaluation mode within an update): use --no-compile"
            )
        if self.critic_mode == "crossq" and self.fused:
            raise ValueError(
                "critic_mode='crossq' does not support fused=true (its critics switch between "
                "training and evaluation mode within an update): use critic_mode='polyak'"
            )
        _check_real("huber_delta", self.huber_delta)
        if not self.huber_delta > 0.0:
            raise ValueError(f"huber_delta must be > 0; got {self.huber_delta}")
        if self.max_grad_norm is not None:
            _check_real("max_grad_norm", self.max_grad_norm)
            if not self.max_grad_norm > 0.0:
                raise ValueError(f"max_grad_norm must be > 0 or None; got {self.max_grad_norm}")
        if self.matmul_precision not in MATMUL_PRECISIONS:
            raise ValueError(
                f"matmul_precision must be one of {MATMUL_PRECISIONS}; got {self.matmul_precision!r}"
            )
        if self.token_units not in TOKEN_UNITS:
            raise ValueError(f"token_units must be one of {TOKEN_UNITS}; got {self.token_units!r}")
        for name in ("compile", "backup_entropy", "fused"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool; got {getattr(self, name)!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain ``dict`` of the fields (for ``config.json`` and checkpoints)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SACConfig:
        """Inverse of :meth:`to_dict`; unknown keys are an error, missing keys take defaults."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(
                f"unknown SACConfig field(s) {unknown}; expected some of {sorted(known)}"
            )
        return cls(**data)


def updates_due(config: SACConfig, arm_steps: int) -> int:
    """Total gradient updates owed after ``arm_steps`` arm-steps (transitions collected so far).

    Every transition numbered ``t >= max(learning_starts, 1)`` (counting from 1) earns
    ``updates_per_step`` updates, so the owed total is ``floor((arm_steps - start + 1) *
    updates_per_step)`` with ``start = max(learning_starts, 1)`` (and a 1e-9 slack against float
    round-off such as ``100 * 0.29 = 28.999...``). After each vector-env step the trainer runs
    ``updates_due(cfg, steps) - agent.num_updates`` updates; being a pure function of the count,
    the schedule survives a resume unchanged.
    """
    if not isinstance(arm_steps, int) or isinstance(arm_steps, bool) or arm_steps < 0:
        raise ValueError(f"arm_steps must be an int >= 0; got {arm_steps!r}")
    start = max(config.learning_starts, 1)
    if arm_steps < start:
        return 0
    return math.floor((arm_steps - start + 1) * config.updates_per_step + 1e-9)


def _check_real(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
