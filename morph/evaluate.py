"""Evaluate a trained agent: ``python -m morph.evaluate RUN_DIR_OR_CHECKPOINT --envs env1,... --episodes 200``.

The policy is deterministic (``tanh`` of the mean); episode ``e`` of each morphology uses env seed
``e`` (``0 ... E-1``, like the paper's 200 seeds). Prints a table and writes a CSV with the
morphology, episodes, success rate with its 95 % Wilson interval, mean return and mean steps to
success. Any morphology the backbone supports can be evaluated zero-shot (the ``mlp`` only up to
the link count it was built for).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from morph.checkpoint import load_checkpoint
from morph.config import split_specs
from morph.evaluation import evaluate_policy, format_table
from morph.layout import VecObs
from morph.morphology import MAX_LINKS, parse_env_list
from morph.run_dir import CHECKPOINT_FILE, write_eval_csv
from morph.sac import SACAgent


def load_agent(path: Path, device: str = "cpu") -> tuple[SACAgent, dict]:
    """The agent saved in a checkpoint file or a run directory, and the checkpoint."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_FILE
    ckpt = load_checkpoint(path)
    return SACAgent.from_state_dict(ckpt["agent"], device=device), ckpt


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.evaluate", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("source", type=Path, help="a run directory or a checkpoint file")
    p.add_argument(
        "--envs", default=",".join(f"env{i}" for i in range(1, 10)), help="morphology specs"
    )
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed0", type=int, default=0, help="seed of the first episode")
    p.add_argument("--num-envs", type=int, default=50, help="episodes run side by side")
    p.add_argument(
        "--out", type=Path, default=None, help="CSV path (default: SOURCE_DIR/eval-<envs>.csv)"
    )
    p.add_argument("--device", default="cpu")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.evaluate``."""
    args = build_parser().parse_args(argv)
    try:
        agent, _ = load_agent(args.source, device=args.device)
        arms = parse_env_list(list(split_specs(args.envs)))
        if not isinstance(arms, list):
            raise ValueError("--envs must list morphologies, not a sampler")
        n_max = agent.spec.n_max
        if agent.backbone_name != "mlp":
            n_max = max([n_max, *(m.n_links for m in arms)])
        too_long = [m.label for m in arms if m.n_links > n_max]
        if too_long:
            raise ValueError(
                f"the {agent.backbone_name} agent was built for at most {n_max} links; "
                f"cannot evaluate {too_long} (max supported by morph: {MAX_LINKS})"
            )

        def policy(obs: VecObs):
            return agent.act_np(obs, deterministic=True)

        results = evaluate_policy(
            policy, arms, args.episodes, n_max, num_envs=args.num_envs, seed0=args.seed0
        )
    except (ValueError, FileNotFoundError) as err:
        print(f"morph.evaluate: error: {err}", file=sys.stderr)
        return 2
    print(format_table(results))
    out = args.out
    if out is None:
        base = args.source if args.source.is_dir() else args.source.parent
        out = base / "eval-zero-shot.csv"
    write_eval_csv(out, [r.as_row() for r in results])
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
