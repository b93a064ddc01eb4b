"""Evaluate a trained agent: ``python -m morph.evaluate RUN_DIR_OR_CHECKPOINT --envs env1,... --episodes 200``.

The policy is deterministic (``tanh`` of the mean); episode ``e`` of each morphology uses env seed
``e`` (``0 ... E-1``, like the paper's 200 seeds). Prints a table and writes a CSV with the
morphology, episodes, success rate with its 95 % Wilson interval, mean return and mean steps to
success. Any morphology the backbone supports can be evaluated zero-shot (the ``mlp`` only up to
the link count it was built for). The CSV is named after what was evaluated,
``eval-<envs>.csv`` beside the checkpoint (see :func:`default_out`), so evaluations of other arms
do not overwrite each other, nor the run's own ``eval.csv``; ``--out`` chooses another path.
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from morph.atomic import check_output_file
from morph.cli import HelpFormatter
from morph.config import split_specs
from morph.layout import VecObs
from morph.morphology import MAX_LINKS, Morphology, parse_env_list
from morph.run_dir import CHECKPOINT_FILE, write_eval_csv
from morph.zoo import is_zoo

if TYPE_CHECKING:
    from morph.evaluation import Policy
    from morph.sac import SACAgent

# torch, the agent and the simulator are imported where they are used, so --help is quick.


def load_agent(path: Path, device: str = "cpu") -> tuple[SACAgent, dict]:
    """The agent saved in a checkpoint file or a run directory, and the checkpoint."""
    from morph.checkpoint import load_checkpoint
    from morph.sac import SACAgent

    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_FILE
    ckpt = load_checkpoint(path)
    return SACAgent.from_state_dict(ckpt["agent"], device=device), ckpt


MAX_STEM: int = 80
"""Longest ``<envs>`` part of a default output name; a longer one is cut and given a hash."""


def default_out(source: Path, labels: Sequence[str]) -> Path:
    """``eval-<labels joined by '_'>.csv`` in the run directory (that of ``source``).

    Characters other than letters, digits and ``_.+=-`` become ``-``; a name longer than
    :data:`MAX_STEM` keeps its start and gains 8 hex digits of a hash of the whole list.
    """
    source = Path(source)
    base = source if source.is_dir() else source.parent
    joined = "_".join(labels)
    stem = re.sub(r"[^A-Za-z0-9_.+=-]+", "-", joined)
    if len(stem) > MAX_STEM:
        stem = f"{stem[:MAX_STEM]}-{hashlib.sha256(joined.encode()).hexdigest()[:8]}"
    return base / f"eval-{stem}.csv"


def check_device(device: str) -> None:
    """Raise ValueError unless ``device`` is ``cpu`` or a ``cuda[:N]`` this torch can use."""
    if device == "cpu":
        return
    import torch

    if not re.fullmatch(r"cuda(:\d+)?", device):
        raise ValueError(f"--device must be cpu or cuda[:N]; got {device!r}")
    if not torch.cuda.is_available():
        raise ValueError(f"--device {device} was asked for but torch.cuda.is_available() is False")
    index = int(device.partition(":")[2] or 0)
    if index >= torch.cuda.device_count():
        raise ValueError(
            f"--device {device}: this machine has {torch.cuda.device_count()} CUDA device(s)"
        )


SCRIPTED: str = "scripted"
"""The ``source`` that names the scripted reference controller instead of a trained agent."""


def _policy(source: Path, device: str, arms: list[Morphology]) -> tuple[Policy, int]:
    """The deterministic policy of ``source`` and the padded width to evaluate ``arms`` at."""
    from morph.backbones import get_backbone
    from morph.checkpoint import load_checkpoint
    from morph.evaluation import scripted_policy
    from morph.export import ACTING_FORMATS, policy_from_payload
    from morph.sac import SACAgent

    widest = max(m.n_links for m in arms)
    if str(source) == SCRIPTED:
        return scripted_policy, widest
    path = Path(source) / CHECKPOINT_FILE if Path(source).is_dir() else Path(source)
    data = load_checkpoint(path)
    if data.get("kind") in ACTING_FORMATS:
        backbone, n_max = data["backbone"], int(data["spec"]["n_max"])
        policy: Policy = policy_from_payload(data, device=device)
    else:
        agent = SACAgent.from_state_dict(data["agent"], device=device)
        backbone, n_max = agent.backbone_name, agent.spec.n_max

        def policy(obs: VecObs) -> np.ndarray:
            return agent.act_np(obs, deterministic=True)

    if not get_backbone(backbone).fixed_width:
        n_max = max(n_max, widest)
    too_long = [m.label for m in arms if m.n_links > n_max]
    if too_long:
        raise ValueError(
            f"the {backbone} agent was built for at most {n_max} links; "
            f"cannot evaluate {too_long} (max supported by morph: {MAX_LINKS})"
        )
    return policy, n_max


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    p = argparse.ArgumentParser(
        prog="python -m morph.evaluate",
        description=__doc__.split("\n\n")[0],
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "source",
        type=Path,
        help=f"a run directory, a checkpoint, policy or agent file, zoo:NAME (python -m "
        f"morph.zoo lists them), or '{SCRIPTED}' (the scripted reference controller, no training)",
    )
    p.add_argument(
        "--envs",
        default=",".join(f"env{i}" for i in range(1, 10)),
        help="arms to evaluate: presets or spec strings, comma-separated",
    )
    p.add_argument("--episodes", type=int, default=200, help="episodes per arm")
    p.add_argument(
        "--seed0", type=int, default=0, help="env seed of the first episode (then +1 each)"
    )
    p.add_argument("--num-envs", type=int, default=50, help="episodes run side by side")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="CSV path (default: SOURCE_DIR/eval-<envs>.csv, the labels joined by '_'; "
        f"required with source '{SCRIPTED}')",
    )
    p.add_argument(
        "--markdown",
        type=Path,
        default=None,
        help="also write the table as Markdown to this path, with the command that made it "
        "(default: none)",
    )
    p.add_argument("--device", default="cpu", help="where the policy runs: cpu or cuda[:N]")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m morph.evaluate``."""
    args = build_parser().parse_args(argv)
    from morph.evaluation import evaluate_policy, format_markdown, format_table

    try:
        for name in ("episodes", "num_envs"):
            if getattr(args, name) < 1:
                raise ValueError(
                    f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}"
                )
        if args.seed0 < 0:
            raise ValueError(f"--seed0 must be >= 0; got {args.seed0}")
        check_device(args.device)
        arms = parse_env_list(list(split_specs(args.envs)))
        if not isinstance(arms, list):
            raise ValueError("--envs must list morphologies, not a sampler")
        policy, n_max = _policy(args.source, args.device, arms)
        if str(args.source) == SCRIPTED and args.out is None:
            raise ValueError(f"with source '{SCRIPTED}', give --out (there is no run directory)")
        if args.out is None and is_zoo(args.source):  # not inside the installed package
            args.out = Path(f"eval-{str(args.source)[len('zoo:') :]}.csv")
        out = (
            args.out if args.out is not None else default_out(args.source, [m.label for m in arms])
        )
        check_output_file(out, "--out")
        if args.markdown is not None:
            check_output_file(args.markdown, "--markdown")
        results = evaluate_policy(
            policy, arms, args.episodes, n_max, num_envs=args.num_envs, seed0=args.seed0
        )
        print(format_table(results))
        write_eval_csv(out, [r.as_row() for r in results])
        if args.markdown is not None:
            args.markdown.parent.mkdir(parents=True, exist_ok=True)
            command = " ".join(
                ["python -m morph.evaluate", *(argv if argv is not None else sys.argv[1:])]
            )
            args.markdown.write_text(format_markdown(results, command))
    except (ValueError, OSError) as err:
        print(f"morph.evaluate: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
