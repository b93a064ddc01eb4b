"""Benchmark: training throughput of morph's SAC beside Stable-Baselines3 SAC, on equal work.

Run ``python -m morph.bench train`` (``--help`` for every option)::

    --steps 1500 --learning-starts 1000     env steps per run; the first 1000 are random warm-up
    --backbones mlp,gru,gnn,transformer     morph rows (each backbone's "default" preset; the mlp
                                            without its critic LayerNorm: SB3's network)
    --sb3 / --no-sb3                        the Stable-Baselines3 row (skipped, with a message,
                                            when stable-baselines3 is not installed)
    --arms 4,8                              extra morph `mlp` rows with K arms stepped together
    --bf16                                  extra rows with SACConfig.matmul_precision="medium"
    --compile                               extra rows with SACConfig.compile=True (and with
                                            both, given both flags)
    --repeats 3 --threads 1 --device cpu --json PATH
    --scaling                               env steps/s as N grows and as morphologies mix
    --memory                                peak RSS of a default training run, bytes/transition

Equal work: every row trains on the same env (``env4``, a 3-link arm) with the same batch (256),
one gradient update per env step, the same number of steps and the same warm-up; SB3 and morph's
``mlp`` use the same network (two hidden layers of 256), Adam at 3e-4, a learned temperature with
target entropy -3, gamma 0.99, tau 0.005. SB3 runs ``SAC("MlpPolicy", gymnasium.make(
"morph/PlanarReacher-v0", morphology="env4"))``; morph runs its real training loop,
:class:`morph.train.Trainer` (a short run in a temporary directory), whose loop sections (env,
act, buffer add, buffer sample, update: :mod:`morph.hooks`) and whose agent's update sections are
timed by one :class:`morph.bench.timing.SectionTimer`, through the trainer's hooks. Rows with K arms make K updates per vector step (one per arm-step): the same work
per transition.

Printed per row: env steps/s after the first update (the median over the repeats; the rows of one
repeat run back to back, so SB3 and morph share the machine's load), the ratio to SB3, and for
morph the time per env step split into env, act, buffer add, buffer sample and the update's
sections (critic, actor, temperature, target update, rest of the update), beside a floor: the bare
forward+backward time of the same networks at the same batch (actor fwd+bwd + 2 x critic fwd+bwd,
:func:`morph.bench.backbones.bench_case`), and the wall time of the first update (which includes
``torch.compile``'s compilation in ``--compile`` rows). Per backbone, the GEMM floor of one update
(:func:`update_gemm_floor_ms`, :mod:`morph.bench.gemm`: its matrix products alone, timed in float32,
in bfloat16 and each in its faster dtype) and the update time that 3x SB3's env steps/s would leave.
The load average is printed before, after each run and at the end: the 2-core build machine is
shared, so compare rows of one invocation.

``--scaling`` adds env steps/s per backbone for one arm of N = 2, 4, 8, 16 links
(:data:`SCALING_LINKS`) and for K = 4 arms drawn from 1, 2 or 4 distinct morphologies
(:data:`SCALING_MIXES`). ``--memory`` runs :func:`memory_child` in a fresh process: the peak RSS of
a default training run and the replay buffer's bytes per transition.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from morph.backbones import BACKBONES
from morph.backbones.base import BackboneSpec
from morph.bench import output_path_error
from morph.bench.backbones import bench_case, parse_case
from morph.bench.gemm import gemm_floor_ms, record_gemms
from morph.bench.timing import SectionTimer
from morph.cli import HelpFormatter
from morph.config import TrainConfig
from morph.hooks import LOOP_SECTIONS as ITERATION_SECTIONS
from morph.hooks import TrainHooks
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs
from morph.provenance import git_commit
from morph.sac.config import MATMUL_PRECISIONS, SACConfig

if TYPE_CHECKING:
    from morph.sac.agent import UpdateStats
    from morph.train import Trainer

BENCH_ENV: str = "env4"
"""The arm every throughput row trains on (3 links of 0.25 m, no noise)."""

BATCH_SIZE: int = 256
"""Transitions per gradient update in every row."""

SB3_NET: tuple[int, ...] = (256, 256)
"""Hidden layers of SB3's actor and critics: those of morph's ``mlp`` default preset."""

MLP_AS_SB3: tuple[str, ...] = ("critic_layer_norm=false",)
"""Overrides that make morph's ``mlp`` default preset SB3's network (plain critics)."""

LOOP_SECTIONS: tuple[str, ...] = ("env", "act", "buffer add", "buffer sample")
"""Sections of the trainer's loop (:mod:`morph.hooks`) reported per env step, in the breakdown's
column order."""

UPDATE_SECTIONS: tuple[str, ...] = ("critic", "actor", "temperature", "target update")
"""Sections timed inside :meth:`morph.sac.SACAgent.update`."""

SCALING_LINKS: tuple[int, ...] = (2, 4, 8, 16)
"""Link counts of the scaling table (arms of N links of length L, one arm)."""

SCALING_MIXES: tuple[tuple[str, ...], ...] = (
    ("1-1-1-1",),
    ("1-1-1-1", "1-1"),
    ("1-1-1-1", "1-1", "1-1-1", "0.5-1-1.5-1"),
)
"""Training sets of 1, 2 and 4 distinct morphologies (N_max = 4) for the mixing table."""

SCALING_ARMS: int = 4
"""Arms stepped together in the mixing table (the same K for every mix)."""


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One row: SB3, or morph with a backbone, a number of arms and SAC speed options."""

    backbone: str
    """``"sb3"`` or a registered morph backbone."""
    arms: int = 1
    """K, the arms stepped together (morph only)."""
    precision: str = "highest"
    """``SACConfig.matmul_precision`` (morph only)."""
    compile: bool = False
    """``SACConfig.compile`` (morph only)."""
    envs: tuple[str, ...] = (BENCH_ENV,)
    """Training morphologies (morph only; SB3 always trains on :data:`BENCH_ENV`)."""

    @property
    def label(self) -> str:
        """Row label, e.g. ``morph mlp K=4 bf16``."""
        if self.backbone == "sb3":
            return "sb3 mlp"
        parts = [f"morph {self.backbone}", f"K={self.arms}"]
        if self.precision != "highest":
            parts.append({"medium": "bf16", "high": "tf32"}[self.precision])
        if self.compile:
            parts.append("compiled")
        if self.envs != (BENCH_ENV,):
            parts.append("+".join(self.envs))
        return " ".join(parts)


def default_cases(args: argparse.Namespace) -> list[Case]:
    """The rows of one repeat, in the order they run."""
    cases: list[Case] = [Case("sb3")] if args.sb3 else []
    for name in args.backbones:
        cases.append(Case(name))
        if args.bf16:
            cases.append(Case(name, precision="medium"))
        if args.compile:
            cases.append(Case(name, compile=True))
        if args.bf16 and args.compile:
            cases.append(Case(name, precision="medium", compile=True))
    if "mlp" in args.backbones:
        cases += [Case("mlp", arms=k) for k in args.arms if k != 1]
    return cases


# --------------------------------------------------------------------------- morph rows


def morph_train_config(
    case: Case, steps: int, learning_starts: int, seed: int, device: str
) -> TrainConfig:
    """The :class:`TrainConfig` of a morph row: a short run with no evaluation or checkpoint."""
    return TrainConfig(
        backbone=case.backbone,
        preset="default",
        envs=case.envs,
        eval_envs=(BENCH_ENV,),
        total_steps=steps,
        seed=seed,
        num_envs=case.arms,
        eval_every=0,
        eval_episodes=1,
        final_eval_episodes=1,
        checkpoint_every=0,
        save_buffer=False,
        device=device,
        sac_overrides=(
            f"batch_size={BATCH_SIZE}",
            f"learning_starts={learning_starts}",
            "updates_per_step=1.0",
            f"matmul_precision={case.precision}",
            f"compile={str(case.compile).lower()}",
        ),
        # SB3's network: the mlp's critic without the LayerNorm of its default preset.
        backbone_overrides=MLP_AS_SB3 if case.backbone == "mlp" else (),
    )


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
        with _quiet():
            trainer = Trainer(config, Path(run_dir), progress=False, hooks=hooks)
        trainer.agent.timer = timer  # the update's own sections, on the same clock
        build_start = time.perf_counter()
        with _quiet():
            trainer.run()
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


# --------------------------------------------------------------------------- SB3 row


def sb3_available() -> bool:
    """Whether ``stable_baselines3`` can be imported."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def run_sb3(steps: int, learning_starts: int, seed: int, device: str) -> dict:
    """Train SB3 SAC on :data:`BENCH_ENV` with morph's ``mlp`` network; env steps/s after warm-up.

    SB3 trains after an env step once ``num_timesteps > learning_starts``. As for morph, the
    window opens after the first update: at the callback of step ``learning_starts + 2``, just
    before the second update (the env step before it is left out), and closes when ``learn``
    returns.
    """
    import gymnasium
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    import morph.envs

    class Window(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0: float | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps == learning_starts + 2:
                self.t0 = time.perf_counter()
            return True

    env = gymnasium.make(morph.envs.ENV_ID, morphology=BENCH_ENV)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=steps,
        learning_starts=learning_starts,
        batch_size=BATCH_SIZE,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto",
        policy_kwargs={"net_arch": list(SB3_NET)},
        seed=seed,
        device=device,
        verbose=0,
    )
    window = Window()
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=window, progress_bar=False)
    end = time.perf_counter()
    env.close()
    if window.t0 is None:
        raise ValueError(f"--steps ({steps}) must exceed --learning-starts ({learning_starts}) + 2")
    timed_steps = steps - learning_starts - 1  # updates 2 .. steps - learning_starts
    return {
        "case": "sb3 mlp",
        "steps_per_s": timed_steps / (end - window.t0),
        "timed_steps": timed_steps,
        "updates": int(model._n_updates),
        "run_s": end - start,
    }


# --------------------------------------------------------------------------- floor


def _row_case(backbone: str) -> str:
    """The ``morph.bench.backbones`` case of a row's networks: the default preset, and for the mlp
    SB3's network (:data:`MLP_AS_SB3`)."""
    return f"{backbone}:default" + (":" + ",".join(MLP_AS_SB3) if backbone == "mlp" else "")


def floor_ms(backbone: str, n_links: int, repeats: int = 5) -> dict[str, float]:
    """Bare fwd+bwd ms of the row's networks at batch 256: actor, critic, and ``actor + 2 *
    critic``; the best of ``repeats`` (a floor: other processes only ever slow a repeat down)."""
    result = bench_case(_row_case(backbone), BATCH_SIZE, n_links, repeats, iters=10, warmup=3)
    actor, critic = result.actor_ms[1], result.critic_ms[1]  # (median, min): the min
    return {"actor": actor, "critic": critic, "total": actor + 2.0 * critic}


def update_gemm_floor_ms(backbone: str, n_links: int) -> dict[str, float]:
    """The GEMM floor (:mod:`morph.bench.gemm`) of one eager SAC update of the row's networks, at
    batch 256 of full ``n_links``-link arms: ``{"float32": ms, "bfloat16": ms, "calls": n,
    "gflop": g}``."""
    from morph.bench.update import synthetic_batch
    from morph.sac.agent import SACAgent

    _, _, config = parse_case(_row_case(backbone))
    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=n_links)
    agent = SACAgent(backbone, spec, config, SACConfig(batch_size=BATCH_SIZE), seed=0)
    batch = synthetic_batch(BATCH_SIZE, n_links)
    full = torch.ones_like(batch.mask)  # [B, N] every link real, as on env4
    batch = batch._replace(mask=full, group=torch.zeros_like(batch.group))
    return gemm_floor_ms(record_gemms(lambda: agent.update(batch)))


# --------------------------------------------------------------------------- machine


def machine_info() -> dict[str, Any]:
    """CPU model, cores, versions, date, git commit and load average (recorded with results)."""
    model, flags = platform.processor() or "unknown", "flags unknown"
    with contextlib.suppress(OSError):
        fields: dict[str, str] = {}  # the first CPU's "key: value" lines
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        model = fields.get("model name", model)
        present = set(fields.get("flags", "").split())
        wanted = ("amx_bf16", "avx512_bf16", "avx512f", "avx2")
        flags = " ".join(f for f in wanted if f in present) or "no avx2"
    commit = git_commit()
    return {
        "cpu": model,
        "cpu_count": os.cpu_count(),
        "cpu_flags": flags,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "git_commit": commit,
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }


def load_average() -> tuple[float, float, float]:
    """``os.getloadavg()`` (NaNs where the platform has none)."""
    try:
        return os.getloadavg()
    except OSError:
        return (float("nan"),) * 3


# --------------------------------------------------------------------------- throughput table


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def throughput(args: argparse.Namespace) -> dict[str, Any]:
    """Run every case ``args.repeats`` times, interleaved; medians per case."""
    cases = default_cases(args)
    runs: dict[str, list[dict]] = {c.label: [] for c in cases}
    loads = [load_average()]
    for repeat in range(args.repeats):
        for case in cases:
            if case.backbone == "sb3":
                result = run_sb3(args.steps, args.learning_starts, args.seed, args.device)
            else:
                result = run_morph(case, args.steps, args.learning_starts, args.seed, args.device)
            runs[case.label].append(result)
            print(
                f"  repeat {repeat + 1}/{args.repeats} {case.label:<28} "
                f"{result['steps_per_s']:8.1f} env steps/s (load {load_average()[0]:.2f})",
                flush=True,
            )
        loads.append(load_average())
    rows = []
    sb3 = _median([r["steps_per_s"] for r in runs.get("sb3 mlp", [])]) if args.sb3 else None
    floors: dict[str, dict[str, float]] = {}
    gemm_floors: dict[str, dict[str, float]] = {}
    for case in cases:
        results = runs[case.label]
        row: dict[str, Any] = {
            "case": case.label,
            "backbone": case.backbone,
            "arms": case.arms,
            "precision": case.precision,
            "compile": case.compile,
            "steps_per_s": _median([r["steps_per_s"] for r in results]),
            "steps_per_s_all": [r["steps_per_s"] for r in results],
            "timed_steps": results[0]["timed_steps"],
        }
        row["ratio_to_sb3"] = row["steps_per_s"] / sb3 if sb3 else None
        if case.backbone != "sb3":
            keys = results[0]["ms_per_step"].keys()
            row["ms_per_step"] = {k: _median([r["ms_per_step"][k] for r in results]) for k in keys}
            row["update_ms"] = _median([r["update_ms"] for r in results])
            row["run_s"] = _median([r["run_s"] for r in results])
            row["first_update_s"] = _median([r["first_update_s"] for r in results])
            if args.device == "cpu":  # bench_case builds on the CPU: no floor for other devices
                if case.backbone not in floors:
                    floors[case.backbone] = floor_ms(case.backbone, n_links=3)
                    gemm_floors[case.backbone] = update_gemm_floor_ms(case.backbone, n_links=3)
                row["floor_ms"] = floors[case.backbone]
                row["gemm_floor_ms"] = gemm_floors[case.backbone]
        rows.append(row)
    return {"rows": rows, "load_average": loads, "sb3_steps_per_s": sb3}


def print_throughput(result: dict[str, Any]) -> None:
    """The throughput table and the breakdown table."""
    rows = result["rows"]
    print(
        f"\n{'row':<30}{'env steps/s':>12}{'x SB3':>8}{'update ms':>11}{'floor ms':>10}"
        f"{'1st update s':>14}"
    )
    for r in rows:
        ratio = f"{r['ratio_to_sb3']:.2f}" if r["ratio_to_sb3"] else "-"
        upd = f"{r['update_ms']:.2f}" if "update_ms" in r else "-"
        floor = f"{r['floor_ms']['total']:.2f}" if "floor_ms" in r else "-"
        first = f"{r['first_update_s']:.2f}" if "first_update_s" in r else "-"
        print(f"{r['case']:<30}{r['steps_per_s']:>12.1f}{ratio:>8}{upd:>11}{floor:>10}{first:>14}")
    morph = [r for r in rows if "ms_per_step" in r]
    if not morph:
        return
    keys = list(morph[0]["ms_per_step"])
    print("\nms per env step (median over repeats):")
    print(f"{'row':<30}" + "".join(f"{k:>14}" for k in keys))
    for r in morph:
        print(f"{r['case']:<30}" + "".join(f"{r['ms_per_step'][k]:>14.3f}" for k in keys))
    print("\nfloor: bare fwd+bwd ms at batch 256, N=3 (actor, critic; floor = actor + 2 x critic)")
    for backbone, f in _per_backbone(morph, "floor_ms").items():
        print(
            f"  {backbone:<12} actor {f['actor']:.2f}  critic {f['critic']:.2f}  floor {f['total']:.2f}"
        )
    print_gemm_floor(result)


def _per_backbone(rows: list[dict[str, Any]], key: str) -> dict[str, Any]:
    """``row[key]`` of each backbone's rows (one value per backbone), in row order."""
    return {r["backbone"]: r[key] for r in rows if key in r}


def print_gemm_floor(result: dict[str, Any]) -> None:
    """The GEMM floor of one update per backbone, and what 3x SB3's env steps/s would leave."""
    floors = _per_backbone(result["rows"], "gemm_floor_ms")
    if not floors:
        return
    print(
        "\nGEMM floor of one eager update (its matrix products alone, each timed in isolation; "
        "morph.bench.gemm):"
    )
    print(
        f"{'backbone':<14}{'GEMMs':>8}{'GFLOP':>8}{'float32 ms':>12}{'bfloat16 ms':>13}"
        f"{'best of both ms':>17}"
    )
    for backbone, g in floors.items():
        print(
            f"{backbone:<14}{g['calls']:>8.0f}{g['gflop']:>8.3f}{g['float32']:>12.2f}"
            f"{g['bfloat16']:>13.2f}{g['best']:>17.2f}"
        )
    sb3 = result.get("sb3_steps_per_s")
    base = next((r for r in result["rows"] if r["case"] == "morph mlp K=1"), None)
    if sb3 and base is not None:
        loop = sum(base["ms_per_step"][k] for k in (*LOOP_SECTIONS, "loop other"))
        budget = 1e3 / (3.0 * sb3) - loop
        print(
            f"3x SB3 ({3.0 * sb3:.1f} env steps/s) leaves {budget:.2f} ms per update after the "
            f"mlp row's {loop:.2f} ms of env, act, buffer and loop"
        )


# --------------------------------------------------------------------------- scaling


def scaling(args: argparse.Namespace) -> dict[str, Any]:
    """Env steps/s per backbone as the link count grows and as morphologies mix (medians)."""
    steps = args.scaling_learning_starts + args.scaling_steps
    by_links: dict[str, dict[int, list[float]]] = {
        b: {n: [] for n in SCALING_LINKS} for b in args.backbones
    }
    by_mix: dict[str, dict[int, list[float]]] = {
        b: {len(m): [] for m in SCALING_MIXES} for b in args.backbones
    }
    for _ in range(args.repeats):
        for name in args.backbones:
            for n in SCALING_LINKS:
                case = Case(name, envs=("-".join(["1"] * n),))
                r = run_morph(case, steps, args.scaling_learning_starts, args.seed, args.device)
                by_links[name][n].append(r["steps_per_s"])
                print(f"  {name:<12} N={n:<3} K=1  {r['steps_per_s']:8.1f} env steps/s", flush=True)
            for mix in SCALING_MIXES:
                case = Case(name, arms=SCALING_ARMS, envs=mix)
                r = run_morph(case, steps, args.scaling_learning_starts, args.seed, args.device)
                by_mix[name][len(mix)].append(r["steps_per_s"])
                print(
                    f"  {name:<12} {len(mix)} morphologies K={SCALING_ARMS}  "
                    f"{r['steps_per_s']:8.1f} env steps/s",
                    flush=True,
                )
    return {
        "links": {b: {n: _median(v) for n, v in d.items()} for b, d in by_links.items()},
        "mix": {b: {m: _median(v) for m, v in d.items()} for b, d in by_mix.items()},
        "timed_steps": args.scaling_steps,
    }


def print_scaling(result: dict[str, Any]) -> None:
    """The two scaling tables, with ms per step relative to N = 2 (linear growth would be N/2)."""
    print("\nenv steps/s by link count N (one arm; in brackets: time per step / time at N=2)")
    print(f"{'backbone':<14}" + "".join(f"{'N=' + str(n):>18}" for n in SCALING_LINKS))
    for b, d in result["links"].items():
        base = d[SCALING_LINKS[0]]
        cells = "".join(f"{d[n]:>10.1f} ({base / d[n]:4.2f}x)" for n in SCALING_LINKS)
        print(f"{b:<14}{cells}")
    print(f"\nenv steps/s by distinct morphologies in the batch (K={SCALING_ARMS}, N_max=4)")
    mixes = [len(m) for m in SCALING_MIXES]
    print(f"{'backbone':<14}" + "".join(f"{str(m) + ' morph.':>14}" for m in mixes))
    for b, d in result["mix"].items():
        print(f"{b:<14}" + "".join(f"{d[m]:>14.1f}" for m in mixes))


# --------------------------------------------------------------------------- memory


def _max_rss_mb() -> float:
    """Peak resident set size of this process in MiB.

    ``VmHWM`` of ``/proc/self/status`` where there is one: Linux keeps ``ru_maxrss`` across
    ``execve``, so in a child started by a large parent it reports the parent's peak; ``VmHWM``
    belongs to the child's own address space. Elsewhere ``ru_maxrss`` (KiB on Linux, bytes on
    macOS).
    """
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0  # kB
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def memory_child(steps: int) -> dict[str, Any]:
    """Peak RSS of a default training run (``TrainConfig()``: gru, ``1-1`` + ``env1``, K = 4).

    The replay buffer is preallocated but its pages only become resident as it fills, so a short
    run would understate the peak of the full one. The buffer is therefore filled to its default
    capacity first (through :meth:`ReplayBuffer.add`), then the real loop runs ``steps`` steps
    past ``learning_starts`` (gradient updates included) and ends, as a default run does, with a
    checkpoint that holds the whole buffer. Run in a fresh process (``ru_maxrss`` is per process).
    """
    from morph.train import Trainer

    torch.set_num_threads(1)
    default = TrainConfig()
    rss: dict[str, float] = {"imports done": _max_rss_mb()}
    with tempfile.TemporaryDirectory(prefix="morph-mem-") as run_dir:
        with _quiet():
            trainer = Trainer(default, Path(run_dir), progress=False)
        rss["trainer built"] = _max_rss_mb()
        buf = trainer.buffer
        chunk = 10_000
        n = trainer.layout.n_max
        mask = np.ones((chunk, n), dtype=bool)
        tokens = np.zeros((chunk, n, TOKEN_DIM), dtype=np.float32)
        glob = np.zeros((chunk, GLOBAL_DIM), dtype=np.float32)
        obs = VecObs(tokens, mask, glob)
        zeros = np.zeros(chunk, dtype=np.float32)
        flags = np.zeros(chunk, dtype=bool)
        while len(buf) < buf.capacity:
            buf.add(obs, np.zeros((chunk, n), np.float32), zeros, obs, flags, flags, 0)
        rss["buffer filled"] = _max_rss_mb()
        learning_starts = trainer.sac_config.learning_starts
        trainer.config = dataclasses.replace(
            default,
            total_steps=learning_starts + steps,
            eval_every=0,
            final_eval_episodes=1,
            checkpoint_every=0,
        )
        with _quiet():
            trainer.run()
        rss["end of run + checkpoint"] = _max_rss_mb()
        capacity = buf.capacity
        per_transition = buf.memory_bytes_per_transition()
    return {
        "config": "TrainConfig() defaults: gru/default, envs 1-1 + env1, K=4, 100k steps",
        "capacity": capacity,
        "n_max": n,
        "bytes_per_transition": per_transition,
        "buffer_mb": capacity * per_transition / 2**20,
        "updates": trainer.agent.num_updates,
        "peak_rss_mb": rss,
    }


def memory(args: argparse.Namespace) -> dict[str, Any]:
    """:func:`memory_child` in a fresh Python process; also bytes/transition for N = 4 and 16."""
    code = (
        "import json, sys; from morph.bench.train import memory_child; "
        f"print(json.dumps(memory_child({int(args.memory_steps)})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=3600
    )
    if out.returncode != 0:
        raise RuntimeError(f"memory probe failed:\n{out.stderr[-2000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    from morph.buffer import ReplayBuffer

    result["bytes_per_transition_by_n"] = {
        n: ReplayBuffer(1, n, TOKEN_DIM, GLOBAL_DIM).memory_bytes_per_transition()
        for n in (2, 3, 4, 8, 16)
    }
    return result


def print_memory(result: dict[str, Any]) -> None:
    """The memory figures."""
    print(f"\nmemory: {result['config']}")
    for stage, mb in result["peak_rss_mb"].items():
        print(f"  peak RSS at {stage:<26}{mb:9.1f} MiB")
    print(
        f"  replay buffer: {result['capacity']:,} transitions x {result['bytes_per_transition']} B "
        f"(N_max={result['n_max']}) = {result['buffer_mb']:.1f} MiB"
    )
    per_n = ", ".join(f"N={n}: {b} B" for n, b in result["bytes_per_transition_by_n"].items())
    print(f"  bytes per transition by N_max: {per_n}")


# --------------------------------------------------------------------------- CLI


def _csv(kind: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    def parse(text: str) -> list[Any]:
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not items:
            raise argparse.ArgumentTypeError("expected a comma-separated list")
        try:
            return [kind(t) for t in items]
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def _backbone(name: str) -> str:
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; registered: {', '.join(sorted(BACKBONES))}")
    return name


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.bench train",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument("--steps", type=int, default=1500, help="env steps per run (all arms)")
    p.add_argument("--learning-starts", type=int, default=1000, help="random warm-up steps")
    p.add_argument(
        "--backbones",
        type=_csv(_backbone),
        default=list(BACKBONES),
        help=f"morph rows, comma-separated (default: {','.join(BACKBONES)})",
    )
    p.add_argument("--sb3", action=argparse.BooleanOptionalAction, default=True, help="SB3 row")
    p.add_argument(
        "--arms",
        type=_csv(int),
        default=[4, 8],
        help="extra mlp rows with K arms, comma-separated (default: 4,8)",
    )
    p.add_argument("--bf16", action="store_true", help="extra rows with matmul_precision=medium")
    p.add_argument("--compile", action="store_true", help="extra rows with SACConfig.compile")
    p.add_argument("--repeats", type=int, default=3, help="interleaved repeats (medians reported)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads (0: keep)")
    p.add_argument("--device", default="cpu", help="cpu or cuda")
    p.add_argument("--seed", type=int, default=0, help="seed of every run")
    p.add_argument(
        "--no-throughput", dest="throughput", action="store_false", help="skip the main table"
    )
    p.add_argument("--scaling", action="store_true", help="also the scaling tables")
    p.add_argument("--scaling-steps", type=int, default=100, help="timed steps per scaling run")
    p.add_argument(
        "--scaling-learning-starts",
        type=int,
        default=300,
        help="random warm-up steps of each scaling run",
    )
    p.add_argument("--memory", action="store_true", help="also the memory probe")
    p.add_argument("--memory-steps", type=int, default=200, help="steps with updates in the probe")
    p.add_argument(
        "--json", type=Path, default=None, help="write every result here (default: none)"
    )
    return p


def _check_args(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    for name in ("steps", "repeats", "scaling_steps"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}")
    if args.learning_starts < BATCH_SIZE or args.scaling_learning_starts < BATCH_SIZE:
        p.error(f"--learning-starts must be >= the batch size {BATCH_SIZE} (no burst of updates)")
    if args.steps <= args.learning_starts:
        p.error(f"--steps ({args.steps}) must exceed --learning-starts ({args.learning_starts})")
    if any(k < 1 for k in args.arms):
        p.error(f"--arms must be positive ints; got {args.arms}")
    if args.threads < 0:
        p.error(f"--threads must be >= 0; got {args.threads}")
    if args.device not in ("cpu", "cuda") and not args.device.startswith("cuda:"):
        p.error(f"--device must be cpu or cuda[:N]; got {args.device!r}")
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        p.error("--device cuda was asked for but torch.cuda.is_available() is False")
    if args.json is not None and (problem := output_path_error(args.json)):
        p.error(f"--json: {problem}")
    assert "medium" in MATMUL_PRECISIONS and SACConfig().matmul_precision in MATMUL_PRECISIONS


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns the exit status."""
    p = build_parser()
    args = p.parse_args(argv)
    _check_args(p, args)
    if args.sb3 and args.throughput and not sb3_available():
        print(
            "stable-baselines3 is not installed: skipping the SB3 row "
            '(pip install -e ".[bench]" to add it)'
        )
        args.sb3 = False
    if args.threads:
        torch.set_num_threads(args.threads)
    info = machine_info()
    print(
        f"morph.bench train: {info['cpu']} ({info['cpu_count']} cores; {info['cpu_flags']}), "
        f"torch {info['torch']}, {torch.get_num_threads()} threads, device {args.device}, "
        f"commit {info['git_commit']}, {info['date']}, load average {load_average()[0]:.2f}"
    )
    print(
        f"env {BENCH_ENV}, batch {BATCH_SIZE}, 1 update per env step, {args.steps} steps of which "
        f"{args.learning_starts} warm-up, {args.repeats} interleaved repeats"
    )
    out: dict[str, Any] = {"machine": info, "args": _jsonable(vars(args))}
    if args.throughput:
        out["throughput"] = throughput(args)
        print_throughput(out["throughput"])
    if args.scaling:
        out["scaling"] = scaling(args)
        print_scaling(out["scaling"])
    if args.memory:
        out["memory"] = memory(args)
        print_memory(out["memory"])
    out["load_average_end"] = load_average()
    print(f"\nload average at the end: {out['load_average_end'][0]:.2f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
    return 0


def _jsonable(values: dict[str, Any]) -> dict[str, Any]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in values.items()}


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
        yield


if __name__ == "__main__":
    raise SystemExit(main())
