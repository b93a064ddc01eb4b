"""The memory probe (``--memory``): peak RSS of a default training run, bytes per transition.

The probe runs in a fresh Python process (:func:`memory`), since a process's peak RSS only grows
and this one has already run other rows; :func:`memory_child` is what that process runs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import resource
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from morph.bench.train.morph_rows import quiet
from morph.config import TrainConfig
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs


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
    """Peak RSS of a default training run (``TrainConfig()``: gru, ``1-1`` + ``env1``, the default
    recipe's arms).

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
        with quiet():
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
        with quiet():
            trainer.run(stop_on_signal=False)  # nothing to keep: Ctrl-C stops at once
        rss["end of run + checkpoint"] = _max_rss_mb()
        capacity = buf.capacity
        per_transition = buf.memory_bytes_per_transition()
    return {
        "config": f"TrainConfig() defaults: {default.backbone}/{default.preset}, recipe "
        f"{default.recipe}, envs {' + '.join(default.envs)}, K={trainer.layout.num_envs}",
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
        "import json, sys; from morph.bench.train.memory import memory_child; "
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
