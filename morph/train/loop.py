"""Train one SAC agent over one or more arm morphologies: ``python -m morph.train --backbone gru``.

With no other flag this runs the paper's headline experiment at a CPU-sized budget: one agent
trained on a 2-link and a 4-link arm together (``1-1`` and ``env1``), evaluated on both and,
zero-shot, on the 3-link arm ``env4``; it ends by printing the success rate per morphology.

The loop (explicit, one place):

1. act: uniform random unit actions until ``sac.learning_starts`` arm-steps (or the pretrained
   policy when fine-tuning with ``--init-from``), then samples of the policy;
2. step the K arms (actions scaled by the env's ``action_scale`` into radians); store the transitions, with
   ``final_obs`` as the next state of arms whose episode just ended;
3. run the gradient updates owed (:func:`morph.sac.config.updates_due`, per arm-step);
4. log, evaluate, checkpoint on their schedules.

A killed run resumes with ``--resume``: the checkpoint holds the networks, optimisers, log alpha,
the replay buffer (unless ``--no-save-buffer``), every RNG state, the envs' state and the counters;
``metrics.csv`` rows written after that checkpoint are dropped so none is duplicated, and a
``metrics.csv`` that lacks rows logged before it (deleted, truncated) is refused, not continued.
One process at a time works on a run directory (:mod:`morph.run_lock`).

SIGTERM, SIGINT or SIGHUP (a preempted job, ``kill``, Ctrl-C, a closed terminal) does not lose the
steps since the last checkpoint: the loop finishes the step it is in, writes a checkpoint and
raises :class:`Stopped` (:mod:`morph.signals`); the CLI then exits with status 128 + the signal's
number, and ``--resume`` continues exactly as from a periodic checkpoint.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

import morph
from morph import seeding
from morph.atomic import atomic_write_json
from morph.backbones import get_backbone
from morph.backbones.base import BackboneSpec
from morph.buffer import ReplayBuffer
from morph.checkpoint import capture_rng_state, load_checkpoint, restore_rng_state, save_checkpoint
from morph.config import RunLayout, TrainConfig
from morph.envs import MultiMorphologyVectorEnv
from morph.evaluation import EvalResult, evaluate_policy
from morph.her import Hindsight
from morph.hooks import NULL_HOOKS, TrainHooks
from morph.layout import VecObs
from morph.morphology import Morphology
from morph.nstep import NStepQueues
from morph.progress import TrainingProgress
from morph.recipes import describe as describe_recipe
from morph.run_dir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    EVAL_FILE,
    METRICS_FILE,
    MetricsWriter,
    check_mirrors,
    open_mirrors,
    write_eval_csv,
)
from morph.sac import SACAgent, SACConfig, updates_due
from morph.sac.state import saved_token_units
from morph.sac.stats import LoggedStats, UpdateStats
from morph.signals import StopRequest
from morph.train.plateau import PlateauRule, PlateauState, training_arms_evaluated


def finetune_sac_config(sac: SACConfig, config: TrainConfig) -> SACConfig:
    """``sac`` with a fine-tune's own warm-up when the run has ``init_from`` and does not set
    ``sac.learning_starts`` itself: one batch (``sac.batch_size`` transitions, collected with the
    pretrained policy), so that a fine-tune starts updating at once instead of after the
    from-scratch warm-up meant for a random policy. Otherwise ``sac`` is returned unchanged."""
    explicit = any(o.partition("=")[0].strip() == "learning_starts" for o in config.sac_overrides)
    if config.init_from is None or explicit:
        return sac
    return dataclasses.replace(sac, learning_starts=sac.batch_size)


def inherit_token_units(sac: SACConfig, config: TrainConfig, saved: dict[str, Any]) -> SACConfig:
    """``sac`` reading tokens in the units of the pretrained agent ``saved`` (a fine-tune's
    ``init_from``), unless the run sets ``sac.token_units`` itself: its weights only mean
    something in the units they were trained in (a run that sets other units fails to load them,
    :func:`morph.sac.state.load_weights`)."""
    explicit = any(o.partition("=")[0].strip() == "token_units" for o in config.sac_overrides)
    if explicit:
        return sac
    return dataclasses.replace(sac, token_units=saved_token_units(saved))


class Stopped(Exception):
    """The training stopped on a stop signal after writing a checkpoint at ``step``."""

    def __init__(self, signum: int, step: int, total_steps: int) -> None:
        super().__init__(f"stopped by signal {signum} at step {step}; the checkpoint is written")
        self.signum = signum
        self.step = step
        self.total_steps = total_steps


class Trainer:
    """Builds everything a run needs from its config, and runs the loop."""

    def __init__(
        self,
        config: TrainConfig,
        run_dir: Path,
        *,
        progress: bool = True,
        hooks: TrainHooks | None = None,
    ) -> None:
        self.config = config
        self.run_dir = Path(run_dir)
        self.progress = progress
        self.hooks = hooks if hooks is not None else NULL_HOOKS
        """Sections and callbacks of the loop (:mod:`morph.hooks`); by default they do nothing."""
        self.backbone_config = config.backbone_config()
        self.sac_config = finetune_sac_config(config.sac_config(), config)
        init = None
        if config.init_from is not None:
            init = load_checkpoint(config.init_from, expected_backbone=config.backbone)
            if "agent" not in init:
                raise ValueError(
                    f"--init-from {config.init_from} is a {init.get('kind', 'file')} without "
                    "critics; fine-tune from a checkpoint, a run directory, an agent file "
                    "(python -m morph.export --with-critics) or zoo:NAME"
                )
            self.sac_config = inherit_token_units(self.sac_config, config, init["agent"])
        layout = RunLayout.from_config(config)
        if init is not None and not config.n_max:
            n_max = max(layout.n_max, int(init["n_max"]))
            layout = RunLayout(layout.train, layout.eval, n_max, layout.num_envs, layout.num_groups)
        self.layout = layout
        if config.device.startswith("cuda") and not torch.cuda.is_available():
            raise ValueError("--device cuda was asked for but torch.cuda.is_available() is False")
        train_arms = list(layout.train) if isinstance(layout.train, tuple) else layout.train
        self.env = MultiMorphologyVectorEnv(
            train_arms, num_envs=layout.num_envs, n_max=layout.n_max, seed=config.seed
        )
        data = self.env.data_spec  # the env's data contract: what the networks and buffer hold
        self.action_scale = data.action_scale
        """Radians per unit of the policy's actions."""
        self.spec = BackboneSpec(data.token_dim, data.global_dim, data.n_max)
        self.agent = SACAgent(
            get_backbone(config.backbone),
            self.spec,
            self.backbone_config,
            self.sac_config,
            num_groups=layout.num_groups,
            device=config.device,
            seed=config.seed,
        )
        self.carried: dict[str, Any] | None = None
        """What a fine-tune took from its pretrained agent (written to ``config.json``)."""
        if init is not None:
            self.carried = self._load_pretrained(init)
        # Every arm-step stores one transition, plus her_future_k relabelled copies of it.
        capacity = min(
            self.sac_config.buffer_size, config.total_steps * (1 + self.sac_config.her_future_k)
        )
        self.buffer = ReplayBuffer(
            capacity,
            data.n_max,
            data.token_dim,
            data.global_dim,
            device=config.device,
            seed=seeding.purpose_seed(config.seed, seeding.BUFFER),
            store_discount=self.sac_config.n_step > 1,
        )
        self.nstep: NStepQueues | None = None
        if self.sac_config.n_step > 1:
            self.nstep = NStepQueues(
                self.sac_config.n_step, self.sac_config.gamma, self.layout.num_envs
            )
        self.np_rng = seeding.generator(config.seed, seeding.EXPLORATION)
        self.hindsight: Hindsight | None = None
        if self.sac_config.her_future_k > 0:
            self.hindsight = Hindsight(
                self.sac_config.her_future_k,
                seeding.generator(config.seed, seeding.HINDSIGHT),
                self.env.horizon,
                self.sac_config.her_strategy,
            )
        self.plateau_rule: PlateauRule | None = None
        """``--stop-at-success``: when the training arms have plateaued (None: off)."""
        if config.stop_at_success > 0:
            watched = training_arms_evaluated(layout.train, layout.eval)
            self.plateau_rule = PlateauRule(config.stop_at_success, config.stop_patience, watched)
        self.plateau = PlateauState()
        self.step = 0
        self._saved_step: int | None = None  # the step of the last checkpoint written or read
        self.wall_time = 0.0
        self.obs: VecObs | None = None
        self.ep_stats: dict[str, list[tuple[float, bool]]] = defaultdict(list)
        """(return, success) of the episodes that ended since the last metrics row."""
        self.last_update: UpdateStats | LoggedStats | None = None
        """What the latest update measured (None before the first): each metrics row after it
        carries it, also one that follows a resume before the next update (with fewer than one
        update per log interval)."""

    # ------------------------------------------------------------------ setup

    def _load_pretrained(self, ckpt: dict[str, Any]) -> dict[str, Any]:
        """Load the pretrained networks (and temperature), set the fine-tune mode, and return
        what was carried over."""
        try:
            self.agent.load_weights(ckpt["agent"])
        except (RuntimeError, ValueError) as err:
            raise ValueError(
                f"cannot initialise from {self.config.init_from}: its networks do not fit this run "
                f"(it was built for n_max={ckpt.get('n_max')}, backbone config "
                f"{ckpt.get('backbone_config')}; this run needs n_max={self.layout.n_max}): {err}"
            ) from None
        self.agent.set_finetune_mode(self.config.finetune)
        carried: dict[str, Any] = {
            "init_from": self.config.init_from,
            "networks": "actor, critics, target critics",
            "finetune": self.config.finetune,
            "learning_starts": self.sac_config.learning_starts,
            "token_units": self.sac_config.token_units,
        }
        if self.config.finetune_reset_alpha or self.sac_config.alpha_mode == "fixed":
            why = "--finetune-reset-alpha" if self.config.finetune_reset_alpha else "alpha_mode"
            carried["log_alpha"] = f"not carried ({why}): init_alpha={self.sac_config.init_alpha}"
        else:
            carried["log_alpha"] = self.agent.carry_alpha(ckpt["agent"])
        return carried

    def config_json(self) -> dict[str, Any]:
        """What ``config.json`` holds."""
        out = self.config.to_json()
        out.update(
            backbone_config=dataclasses.asdict(self.backbone_config),
            sac=self.sac_config.to_dict(),
            param_counts=self.agent.parameter_counts(),
            carried=self.carried,
            n_max_resolved=self.layout.n_max,
            num_envs_resolved=self.layout.num_envs,
            argv=sys.argv,
            morph_version=morph.__version__,
        )
        return out

    # ------------------------------------------------------------- checkpoints

    def save(self) -> None:
        """Write the checkpoint atomically."""
        payload = {
            "backbone": self.config.backbone,
            "backbone_config": dataclasses.asdict(self.backbone_config),
            "sac_config": self.sac_config.to_dict(),
            "n_max": self.layout.n_max,
            "train_config": self.config.to_json(),
            "agent": self.agent.state_dict(),
            "buffer": self.buffer.state_dict() if self.config.save_buffer else None,
            "env": self.env.state_dict(),
            "rng": capture_rng_state(self.np_rng),
            "step": self.step,
            "wall_time": self.wall_time,
            "episodes_since_log": {k: [list(e) for e in v] for k, v in self.ep_stats.items()},
            "last_update": (
                list(self.last_update.to_floats()) if self.last_update is not None else None
            ),
            "hindsight": self.hindsight.state_dict() if self.hindsight is not None else None,
            "nstep": self.nstep.state_dict() if self.nstep is not None else None,
            "plateau": self.plateau.state_dict(),
        }
        save_checkpoint(self.run_dir / CHECKPOINT_FILE, payload)
        self._saved_step = self.step

    def restore(self) -> None:
        """Load the run's checkpoint (for ``--resume``)."""
        ckpt = load_checkpoint(
            self.run_dir / CHECKPOINT_FILE, expected_backbone=self.config.backbone
        )
        self.agent.load_state_dict(ckpt["agent"])
        if ckpt["buffer"] is not None:
            # grow: a run extended past its end (--resume --total-steps) has a larger buffer
            self.buffer.load_state_dict(ckpt["buffer"], grow=True)
        self.obs = self.env.load_state_dict(ckpt["env"])
        if self.hindsight is not None:
            self.hindsight.load_state_dict(ckpt["hindsight"])
        if self.nstep is not None:
            self.nstep.load_state_dict(ckpt["nstep"])
        restore_rng_state(ckpt["rng"], self.np_rng)
        self.step = int(ckpt["step"])
        self._saved_step = self.step
        self.wall_time = float(ckpt["wall_time"])
        self.plateau = PlateauState.from_saved(ckpt.get("plateau"), self.config.total_steps)
        self.ep_stats = defaultdict(list)
        for label, eps in ckpt["episodes_since_log"].items():
            self.ep_stats[label] = [(float(r), bool(s)) for r, s in eps]
        saved = ckpt.get("last_update")  # (absent from checkpoints older than the field)
        self.last_update = LoggedStats.of_saved(saved) if saved is not None else None

    # -------------------------------------------------------------------- loop

    def _explore(self, obs: VecObs) -> np.ndarray:
        """Unit actions ``[K, N_max]``: random during warm-up (unless fine-tuning), else sampled."""
        warm = self.step < self.sac_config.learning_starts and self.config.init_from is None
        if warm:
            actions = self.np_rng.uniform(-1.0, 1.0, size=obs.mask.shape).astype(np.float32)
            return np.where(obs.mask, actions, 0.0).astype(np.float32)  # [K, N_max]
        return self.agent.act_np(obs, deterministic=False)

    def _out_of_time(self) -> bool:
        limit = self.config.max_wall_time
        return limit > 0 and self.wall_time >= limit

    def _relabel(
        self, actions: np.ndarray, stored_next: VecObs, done: np.ndarray, next_obs: VecObs
    ) -> None:
        """Record the step for hindsight relabelling and store the relabelled copies of the
        episodes it ended."""
        assert self.hindsight is not None
        arms: list[Morphology] = []
        groups: list[int] = []
        if done.any():  # the arms of the next episodes, after auto-reset (read only when needed)
            arms = list(self.env.morphologies)
            groups = [self.layout.group_of(m) for m in arms]
        for r in self.hindsight.step(actions, stored_next, done, next_obs, arms, groups):
            # relabelled transitions are one-step ones, also with sac.n_step > 1
            one_step = (
                np.full(len(r), self.sac_config.gamma) if self.buffer.store_discount else None
            )
            self.buffer.add(
                r.obs, r.actions, r.reward, r.next_obs, r.terminated, r.truncated, r.group, one_step
            )

    def _store(
        self,
        obs: VecObs,
        actions: np.ndarray,
        reward: np.ndarray,
        stored_next: VecObs,
        terminated: np.ndarray,
        truncated: np.ndarray,
        groups: np.ndarray,
    ) -> None:
        """Store one vector step's transitions: as they are, or through the n-step queues."""
        if self.nstep is None:
            self.buffer.add(obs, actions, reward, stored_next, terminated, truncated, groups)
            return
        e = self.nstep.push(obs, actions, reward, stored_next, terminated, truncated, groups)
        if e is not None:
            self.buffer.add(
                e.obs,
                e.actions,
                e.reward,
                e.next_obs,
                e.terminated,
                e.truncated,
                e.group,
                e.discount,
            )

    def _evaluate(self, writer: MetricsWriter | None, episodes: int) -> list[EvalResult]:
        """Evaluate the deterministic policy; write its rows at the current step (unless
        ``writer`` is None)."""

        def policy(o: VecObs) -> np.ndarray:
            return self.agent.act_np(o, deterministic=True)

        results = evaluate_policy(policy, self.layout.eval, episodes, self.layout.n_max)
        if writer is not None:
            writer.write(self.step, self.wall_time, _eval_rows(results))
        return results

    def _count_plateau(self, results: list[EvalResult]) -> None:
        """Count a periodic evaluation towards ``--stop-at-success``; end the run when due."""
        rule = self.plateau_rule
        if rule is None:
            return
        self.plateau.streak = rule.streak_after(self.plateau.streak, results)
        if rule.reached(self.plateau.streak):
            self.plateau.stopped_budget = self.config.total_steps

    def _stopped_by(self) -> str:
        """What ended the training: ``done.json``'s ``stopped_by``."""
        if self.plateau.stopped:
            return "plateau"
        return "total_steps" if self.step >= self.config.total_steps else "max_wall_time"

    def _stop(self, stop: StopRequest) -> None:
        """Write the checkpoint of this step (unless the periodic one just did) and raise
        :class:`Stopped`."""
        if self._saved_step != self.step:
            self.save()
        raise Stopped(int(stop.signum or 0), self.step, self.config.total_steps)

    def run(self, resume: bool = False, *, stop_on_signal: bool = True) -> list[EvalResult]:
        """Train to ``total_steps``, evaluate, write ``eval.csv`` and ``done.json``.

        With ``stop_on_signal`` (the default), SIGTERM, SIGINT or SIGHUP stops the run after the
        step it arrives in, with a checkpoint there (:class:`Stopped`); one that arrives during
        the final evaluation lets the run finish.
        """
        cfg = self.config
        check_mirrors(tensorboard=cfg.tensorboard, wandb=cfg.wandb)  # before anything is written
        self.run_dir.mkdir(parents=True, exist_ok=True)
        metrics_path = self.run_dir / METRICS_FILE
        if resume:
            self.restore()
            MetricsWriter.truncate_after(metrics_path, self.step)
        else:
            atomic_write_json(self.run_dir / CONFIG_FILE, self.config_json())
            metrics_path.unlink(missing_ok=True)
            self.obs = self.env.reset(seed=cfg.seed)
            if self.hindsight is not None:
                arms = list(self.env.morphologies)
                self.hindsight.start(self.obs, arms, [self.layout.group_of(m) for m in arms])
        print(
            f"morph.train: backbone={cfg.backbone}/{cfg.preset} envs={','.join(cfg.envs)} "
            f"K={self.layout.num_envs} n_max={self.layout.n_max} run_dir={self.run_dir}\n"
            f"morph.train: recipe {describe_recipe(cfg.recipe)}\n"
            f"morph.train: parameters ({self.agent.finetune_mode}): "
            f"{describe_parameters(self.agent.parameter_counts())}",
            flush=True,
        )
        if self.carried is not None:
            print(
                f"morph.train: fine-tune from {cfg.init_from}: log alpha "
                f"{self.carried['log_alpha']}, first update after "
                f"{self.sac_config.learning_starts} steps",
                flush=True,
            )
        if self.plateau_rule is not None:
            rule = self.plateau_rule
            print(
                f"morph.train: stops once {', '.join(rule.watched)} read >= {rule.threshold:g} in "
                f"{rule.patience} evaluations in a row (--stop-at-success)",
                flush=True,
            )
        if self.sac_config.compile:
            whole = " as one graph (sac.fused)" if self.sac_config.fused else ""
            print(
                f"morph.train: the SAC update is compiled with torch.compile{whole} (--no-compile "
                "turns it off); the first update takes up to a minute",
                flush=True,
            )
        warnings = run_warnings(cfg, self.sac_config, self.layout.num_envs)  # main prints them
        mirrors = open_mirrors(
            self.run_dir,
            tensorboard=cfg.tensorboard,
            wandb=cfg.wandb,
            resume_step=self.step if resume else None,
            config=self.config_json(),
        )
        writer = MetricsWriter(metrics_path, mirrors)
        latest_success = float("nan")
        if cfg.eval_at_start and self.step == 0:
            results = self._evaluate(writer, cfg.eval_episodes)
            latest_success = float(np.mean([r.success_rate for r in results]))
        k = self.layout.num_envs
        next_log = _next_multiple(self.step, cfg.log_every)
        next_eval = _next_multiple(self.step, cfg.eval_every)
        next_ckpt = _next_multiple(self.step, cfg.checkpoint_every)
        ep_stats = self.ep_stats
        bar = TrainingProgress(
            cfg.total_steps,
            self.step,
            self.sac_config.learning_starts,
            enabled=self.progress,
            eval_success=latest_success,
        )
        t_last, s_last = time.perf_counter(), self.step
        t0 = time.perf_counter() - self.wall_time
        obs = self.obs
        assert obs is not None
        hooks = self.hooks
        stop = StopRequest(
            "morph.train",
            "writing a checkpoint after this step, then stopping",
            enabled=stop_on_signal,
        )
        try:
            with stop:
                while (
                    self.step < cfg.total_steps
                    and not self._out_of_time()
                    and not self.plateau.stopped
                ):
                    arms = list(self.env.morphologies)  # before the step: auto-reset may resample
                    with hooks.section("act"):
                        actions = self._explore(obs)  # [K, N_max] unit
                    with hooks.section("env"):
                        next_obs, reward, terminated, truncated, infos = self.env.step(
                            actions * self.action_scale
                        )
                    done = terminated | truncated
                    stored_next = _where_done(done, obs.mask, infos.get("final_obs"), next_obs)
                    groups = np.array([self.layout.group_of(m) for m in arms], dtype=np.int64)
                    with hooks.section("buffer add"):
                        self._store(
                            obs, actions, reward, stored_next, terminated, truncated, groups
                        )
                    if self.hindsight is not None:
                        with hooks.section("hindsight"):
                            self._relabel(actions, stored_next, done, next_obs)
                    for i in np.flatnonzero(done):
                        episode = (float(infos["episode_return"][i]), bool(infos["is_success"][i]))
                        ep_stats[arms[i].label].append(episode)
                        bar.episode(*episode)
                    obs = next_obs
                    self.step += k
                    bar.update(k)
                    owed = updates_due(self.sac_config, self.step) - self.agent.num_updates
                    if len(self.buffer) >= self.sac_config.batch_size:
                        for _ in range(owed):
                            with hooks.section("buffer sample"):
                                batch = self.buffer.sample(self.sac_config.batch_size)
                            with hooks.section("update"):
                                stats = self.agent.update(batch)
                            self.last_update = stats
                            hooks.on_update(self, stats)
                    self.wall_time = time.perf_counter() - t0
                    if self.step >= next_log:
                        now = time.perf_counter()
                        rate = (self.step - s_last) / max(now - t_last, 1e-9)
                        t_last, s_last = now, self.step
                        writer.write(
                            self.step, self.wall_time, _train_rows(ep_stats, self.last_update, rate)
                        )
                        ep_stats.clear()
                        next_log = _next_multiple(self.step, cfg.log_every)
                    # A periodic evaluation due at the last step is left to the final one (one row per
                    # step and arm, from the final evaluation's episodes).
                    if cfg.eval_every and next_eval <= self.step < cfg.total_steps:
                        results = self._evaluate(None, cfg.eval_episodes)
                        self._count_plateau(results)
                        if not self.plateau.stopped:  # (else the final evaluation has this step)
                            writer.write(self.step, self.wall_time, _eval_rows(results))
                        latest_success = float(np.mean([r.success_rate for r in results]))
                        bar.evaluated(latest_success)
                        next_eval = _next_multiple(self.step, cfg.eval_every)
                    if self.step >= next_ckpt:
                        self.obs = obs
                        self.save()
                        bar.interrupted()
                        next_ckpt = _next_multiple(self.step, cfg.checkpoint_every)
                    if stop.requested:  # SIGTERM / SIGINT / SIGHUP: keep every step done so far
                        self.obs = obs
                        self._stop(stop)
                bar.close()
                self.obs = obs
                if stop.requested:  # (one that arrives during the final evaluation waits for it)
                    self._stop(stop)
                results = self._evaluate(writer, cfg.final_eval_episodes)
                write_eval_csv(self.run_dir / EVAL_FILE, [r.as_row() for r in results])
                self.save()
                atomic_write_json(
                    self.run_dir / DONE_FILE,
                    {
                        "step": self.step,
                        "wall_time": self.wall_time,
                        "stopped_by": self._stopped_by(),
                        "num_updates": self.agent.num_updates,
                        "warnings": warnings,
                        "eval": [r.as_row() for r in results],
                    },
                )
        finally:
            bar.close()
            writer.close()
            self.env.close()
        return results


def describe_parameters(counts: dict[str, int]) -> str:
    """``actor 1,234 trainable / 56 frozen; critic (each) ...`` from
    :meth:`morph.sac.SACAgent.parameter_counts`."""
    parts = []
    for role, label in (("actor", "actor"), ("critic", "critic (each of 2)")):
        total, trainable = counts[role], counts[f"{role}_trainable"]
        parts.append(f"{label} {trainable:,} trainable / {total - trainable:,} frozen")
    return "; ".join(parts)


def _next_multiple(step: int, every: int) -> int:
    return (step // every + 1) * every if every > 0 else sys.maxsize


def run_warnings(config: TrainConfig, sac: SACConfig, num_envs: int) -> list[str]:
    """What a run is asked to do that defeats its purpose: learn nothing, or be unresumable."""
    out = []
    if config.checkpoint_every == 0:
        out.append(
            "--checkpoint-every 0: no checkpoint is written before the end, so a run killed "
            "before it finishes cannot be resumed and starts again from step 0"
        )
    # The loop runs whole vector steps; the owed updates run once the buffer holds a batch.
    last = -(-config.total_steps // num_envs) * num_envs
    filled = min(last, sac.buffer_size, config.total_steps)
    updates = updates_due(sac, last) if filled >= sac.batch_size else 0
    if config.stop_at_success > 0 and config.eval_every > 0:
        periodic = (config.total_steps - 1) // config.eval_every  # (the last one is the final)
        if periodic < config.stop_patience:
            out.append(
                f"--stop-at-success can never stop this run: it makes {periodic} periodic "
                f"evaluation(s) (--eval-every {config.eval_every} within --total-steps "
                f"{config.total_steps}) and needs {config.stop_patience} in a row "
                "(--stop-patience)"
            )
    if updates == 0 or config.total_steps <= sac.learning_starts:
        out.append(
            f"this run makes {updates} gradient update(s): --total-steps {config.total_steps} is "
            f"not above sac.learning_starts {sac.learning_starts} (or the buffer never holds "
            f"sac.batch_size {sac.batch_size}), so its networks stay (nearly) as initialised; "
            "raise --total-steps or lower --set sac.learning_starts=N"
        )
    return out


def _where_done(done: np.ndarray, mask: np.ndarray, final: VecObs | None, nxt: VecObs) -> VecObs:
    """``final`` where the episode ended, else ``nxt``: the true s' of every transition.

    The mask is that of s (an arm resampled at its auto-reset may have another link count in
    ``nxt``, but the transition belongs to the arm that acted).
    """
    if final is None or not done.any():
        return VecObs(nxt.tokens, mask, nxt.globals)
    return VecObs(
        np.where(done[:, None, None], final.tokens, nxt.tokens),
        mask,
        np.where(done[:, None], final.globals, nxt.globals),
    )


def _train_rows(
    ep_stats: dict[str, list[tuple[float, bool]]],
    stats: UpdateStats | LoggedStats | None,
    rate: float,
) -> list[tuple[str, str, float]]:
    rows: list[tuple[str, str, float]] = [("all", "env_steps_per_s", rate)]
    for label, eps in sorted(ep_stats.items()):
        rows.append((label, "train_return", float(np.mean([r for r, _ in eps]))))
        rows.append((label, "train_success_rate", float(np.mean([s for _, s in eps]))))
        rows.append((label, "episodes", float(len(eps))))
    if stats is not None:
        scalars, alphas = stats.to_floats()
        for name, value in scalars.items():
            rows.append(("all", name, value))
        for g, value in enumerate(alphas):
            rows.append(("all" if len(alphas) == 1 else f"group{g}", "alpha", value))
    return rows


def _eval_rows(results: list[EvalResult]) -> list[tuple[str, str, float]]:
    rows = []
    for r in results:
        rows.append((r.morphology, "success_rate", r.success_rate))
        rows.append((r.morphology, "mean_return", r.mean_return))
    return rows
