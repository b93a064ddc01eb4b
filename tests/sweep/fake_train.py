"""A stand-in for ``python -m morph.train`` in sweep tests: same flags, a plausible run directory.

It trains nothing: it writes ``config.json``, a ``metrics.csv`` whose ``success_rate`` rises along a
logistic curve (faster with ``--init-from``), ``eval.csv``, a ``checkpoint.pt`` of a few bytes, and
``done.json`` last. Environment variables steer it:

* ``FAKE_TRAIN_FAIL_SEEDS=1,3``: runs with these seeds print a traceback-like message to stderr
  and exit 3 (after writing config.json, as a real crash would);
* ``FAKE_TRAIN_LOG=PATH``: append one line per invocation (``run_dir resume``) to PATH;
* ``FAKE_TRAIN_SLEEP=S``: sleep S seconds after writing config.json, as a run that takes time.

As ``morph.train`` does, it writes its checkpoint and exits 128 + 15 on SIGTERM. It writes its pid
to ``fake.pid`` in the run directory, so a test can signal it or check it has ended.

It is run with its directory on ``PYTHONPATH`` (``program: fake_train``).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path

from morph.atomic import atomic_write_bytes, atomic_write_json
from morph.run_dir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    EVAL_FILE,
    METRICS_FILE,
    MetricsWriter,
    write_eval_csv,
)

PID_FILE = "fake.pid"
"""Where the fake writes its process id."""


def pid_of(run_dir: Path, timeout: float = 60.0) -> int:
    """The pid of the fake running in ``run_dir``, once it has started and can be stopped (an
    AssertionError after ``timeout`` seconds)."""
    deadline = time.monotonic() + timeout
    while not (run_dir / PID_FILE).exists():
        assert time.monotonic() < deadline, f"{run_dir} did not start within {timeout}s"
        time.sleep(0.05)
    return int((run_dir / PID_FILE).read_text())


def _kv(text: str) -> tuple[str, str]:
    key, eq, value = text.partition("=")
    if not eq or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE; got {text!r}")
    return key, value


def main() -> int:
    p = argparse.ArgumentParser(prog="fake_train")
    p.add_argument("--backbone", required=True)
    p.add_argument("--preset", default="default")
    p.add_argument("--envs", required=True)
    p.add_argument("--eval-envs", default=None)
    p.add_argument("--total-steps", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--run-dir", type=Path, required=True)
    p.add_argument("--num-envs", type=int, default=1)
    p.add_argument("--updates-per-step", type=float, default=1.0)
    p.add_argument("--eval-every", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--final-eval-episodes", type=int, default=20)
    p.add_argument("--checkpoint-every", type=int, default=100)
    p.add_argument("--n-max", type=int, default=0)
    p.add_argument("--no-save-buffer", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--device", default="cpu")
    p.add_argument("--init-from", default=None)
    p.add_argument("--finetune", default="full")
    p.add_argument("--set", type=_kv, action="append", default=[])
    p.add_argument("--tag", type=_kv, action="append", default=[])
    p.add_argument("--resume", action="store_true")
    a = p.parse_args()

    log = os.environ.get("FAKE_TRAIN_LOG")
    if log:
        with open(log, "a") as f:
            f.write(f"{a.run_dir} {int(a.resume)}\n")
    if a.init_from is not None and not Path(a.init_from).exists():
        print(f"error: --init-from {a.init_from} does not exist", file=sys.stderr)
        return 2

    if not a.resume and (a.run_dir / CONFIG_FILE).exists():  # as morph.train does
        print(f"error: {a.run_dir} already holds a run; pass --resume", file=sys.stderr)
        return 2
    envs = a.envs.split(",")
    eval_envs = (a.eval_envs or a.envs).split(",")
    run_dir: Path = a.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(
        run_dir / CONFIG_FILE,
        {
            "backbone": a.backbone,
            "preset": a.preset,
            "backbone_config": {"hidden": 8},
            "sac": dict(a.set),
            "envs": envs,
            "eval_envs": eval_envs,
            "total_steps": a.total_steps,
            "seed": a.seed,
            "num_envs": a.num_envs,
            "init_from": a.init_from,
            "finetune": a.finetune if a.init_from else None,
            "tags": dict(a.tag),
            "param_counts": {"actor": 100, "critic": 200},
            "argv": sys.argv[1:],
            "morph_version": "fake",
        },
    )

    def stop(signum: int, frame: object) -> None:
        atomic_write_bytes(run_dir / CHECKPOINT_FILE, b"fake checkpoint of a stopped run")
        sys.exit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    atomic_write_bytes(run_dir / PID_FILE, str(os.getpid()).encode())  # (once it can be stopped)
    time.sleep(float(os.environ.get("FAKE_TRAIN_SLEEP", "0")))
    fail = {s for s in os.environ.get("FAKE_TRAIN_FAIL_SEEDS", "").split(",") if s}
    if str(a.seed) in fail:
        print("Traceback (most recent call last):", file=sys.stderr)
        print(f"RuntimeError: fake failure on purpose (seed {a.seed})", file=sys.stderr)
        return 3

    speed = 3.0 if a.init_from else 1.0
    mid = a.total_steps / (2.0 * speed)
    if a.resume:
        MetricsWriter.truncate_after(run_dir / METRICS_FILE, 0)
    writer = MetricsWriter(run_dir / METRICS_FILE)
    final: dict[str, float] = {}
    for step in range(a.eval_every, a.total_steps + 1, a.eval_every):
        rows = []
        for i, env in enumerate(eval_envs):
            x = (step - mid) / (0.15 * a.total_steps) - 0.3 * i + 0.1 * (a.seed % 3)
            rate = round(1.0 / (1.0 + math.exp(-x)), 3)
            rows += [(env, "success_rate", rate), (env, "mean_return", 100.0 * rate)]
            final[env] = rate
        rows += [("all", "critic_loss", 1.0 / step), ("all", "alpha", 0.1)]
        writer.write(step, step / 1000.0, rows)
    writer.close()
    write_eval_csv(
        run_dir / EVAL_FILE,
        [
            {
                "morphology": env,
                "episodes": a.final_eval_episodes,
                "success_rate": rate,
                "success_ci_low": max(0.0, rate - 0.1),
                "success_ci_high": min(1.0, rate + 0.1),
                "mean_return": 100.0 * rate,
                "mean_steps_to_success": 80.0,
            }
            for env, rate in final.items()
        ],
    )
    atomic_write_bytes(run_dir / CHECKPOINT_FILE, b"fake checkpoint")
    atomic_write_json(run_dir / DONE_FILE, {"steps": a.total_steps})
    return 0


if __name__ == "__main__":
    sys.exit(main())
