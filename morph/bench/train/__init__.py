"""``python -m morph.bench train``: morph's SAC training throughput beside Stable-Baselines3's.

What the benchmark measures, and every option, is in :mod:`morph.bench.train.cli` (the command
line). The package is split by purpose, so that each part can be read and changed on its own:

* :mod:`~morph.bench.train.cases`: the rows (:class:`Case`), the equal work they share, the
  :class:`morph.config.TrainConfig` of a morph row;
* :mod:`~morph.bench.train.morph_rows`: a morph row, run by the real training loop and timed
  through its hooks (:mod:`morph.hooks`);
* :mod:`~morph.bench.train.sb3_rows`: the Stable-Baselines3 row;
* :mod:`~morph.bench.train.floors`: the floors beside each morph row (bare fwd+bwd, GEMMs alone);
* :mod:`~morph.bench.train.tables`: the throughput and scaling tables (repeats, medians);
* :mod:`~morph.bench.train.memory`: the memory probe, in a fresh process;
* :mod:`~morph.bench.train.machine`: what is recorded about the machine;
* :mod:`~morph.bench.train.report`: printing the tables;
* :mod:`~morph.bench.train.cli`: the command line.
"""

from morph.bench.train.cases import (
    BATCH_SIZE,
    BENCH_ENV,
    LOOP_SECTIONS,
    SCALING_ARMS,
    SCALING_LINKS,
    SCALING_MIXES,
    UPDATE_SECTIONS,
    Case,
)
from morph.bench.train.cli import build_parser, main
from morph.bench.train.morph_rows import run_morph
from morph.bench.train.sb3_rows import run_sb3, sb3_available

__all__ = [
    "BATCH_SIZE",
    "BENCH_ENV",
    "LOOP_SECTIONS",
    "SCALING_ARMS",
    "SCALING_LINKS",
    "SCALING_MIXES",
    "UPDATE_SECTIONS",
    "Case",
    "build_parser",
    "main",
    "run_morph",
    "run_sb3",
    "sb3_available",
]
