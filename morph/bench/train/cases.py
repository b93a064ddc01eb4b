"""The rows of the throughput benchmark and the equal work they share.

Every row trains on :data:`BENCH_ENV` with batches of :data:`BATCH_SIZE` and one gradient update
per arm-step; SB3's row and morph's ``mlp`` rows use the same network (:data:`SB3_NET`,
:data:`MLP_AS_SB3`). A :class:`Case` names one row (SB3, or a morph backbone with its arms and
speed options); :func:`default_cases` lists the rows one repeat runs, in order, and
:func:`morph_train_config` turns a morph row into the short :class:`morph.config.TrainConfig` that
the real training loop runs. The section names of the per-step breakdown are here too, since they
fix its columns.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any

from morph.config import TrainConfig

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


UPDATE_SECTIONS: tuple[str, ...] = (
    "critic",
    "actor",
    "fused step",
    "temperature",
    "target update",
)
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
    fused: bool = False
    """``SACConfig.fused`` (morph only): critic step, actor step and target update as one
    call (``fused step``), one compiled graph with ``compile``."""
    envs: tuple[str, ...] = (BENCH_ENV,)
    """Training morphologies (morph only; SB3 always trains on :data:`BENCH_ENV`)."""
    overrides: tuple[str, ...] = ()
    """``FIELD=VALUE`` changes to the backbone's default preset (a variant's row)."""

    @classmethod
    def of(cls, row: str, **fields: object) -> Case:
        """The case of a ``--backbones`` item: ``NAME`` or ``NAME:FIELD=VALUE[:FIELD=VALUE...]``
        (e.g. ``gnn:graph=sparse``), with the other ``fields`` as given."""
        name, *overrides = row.split(":")
        return cls(name, overrides=tuple(overrides), **fields)  # type: ignore[arg-type]

    def backbone_config(self) -> Any:
        """The network config of a morph row: its backbone's default preset with the
        :attr:`overrides`."""
        from morph.backbones import resolve_preset

        return resolve_preset(self.backbone, overrides=self.overrides)

    @property
    def label(self) -> str:
        """Row label, e.g. ``morph mlp K=4 bf16`` or ``morph gnn[graph=sparse] K=1``."""
        if self.backbone == "sb3":
            return "sb3 mlp"
        variant = f"[{','.join(self.overrides)}]" if self.overrides else ""
        parts = [f"morph {self.backbone}{variant}", f"K={self.arms}"]
        if self.precision != "highest":
            parts.append({"medium": "bf16", "high": "tf32"}[self.precision])
        if self.compile:
            parts.append("compiled")
        if self.fused:
            parts.append("fused")
        if self.envs != (BENCH_ENV,):
            parts.append("+".join(self.envs))
        return " ".join(parts)


def default_cases(args: argparse.Namespace) -> list[Case]:
    """The rows of one repeat, in the order they run."""
    cases: list[Case] = [Case("sb3")] if args.sb3 else []
    for name in args.backbones:
        cases.append(Case.of(name))
        if args.bf16:
            cases.append(Case.of(name, precision="medium"))
        if args.compile:
            cases.append(Case.of(name, compile=True))
        if args.bf16 and args.compile:
            cases.append(Case.of(name, precision="medium", compile=True))
        if args.fused:
            cases.append(Case.of(name, compile=True, fused=True))
        if args.fused and args.bf16:
            cases.append(Case.of(name, precision="medium", compile=True, fused=True))
    if "mlp" in args.backbones:
        cases += [Case("mlp", arms=k) for k in args.arms if k != 1]
    return cases


def morph_train_config(
    case: Case, steps: int, learning_starts: int, seed: int, device: str
) -> TrainConfig:
    """The :class:`TrainConfig` of a morph row: a short run with no evaluation or checkpoint."""
    return TrainConfig(
        recipe="sac",  # plain SAC: the equal work of the SB3 row (no relabelling)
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
            f"fused={str(case.fused).lower()}",
        ),
        # SB3's network: the mlp's critic without the LayerNorm of its default preset.
        backbone_overrides=(*(MLP_AS_SB3 if case.backbone == "mlp" else ()), *case.overrides),
    )
