"""Trained agents to start from: ``--init-from zoo:NAME``, ``morph.evaluate zoo:NAME``.

Each entry is a folder ``morph/zoo/NAME/`` holding

* ``agent.pt``: an agent file (:func:`morph.export.agent_payload`: the actor, the critics and their
  targets, the temperature; no optimiser, buffer or random state), so it serves both to act
  (``morph.load_policy("zoo:NAME")``, ``morph.evaluate``, ``morph.render --checkpoint``) and to
  fine-tune from (``python -m morph.train --init-from zoo:NAME``);
* ``eval.csv``: the run's final evaluation, as ``morph.train`` wrote it;
* ``config.json``: the run's configuration, with the command that trained it (``argv``).

Entries are added with ``python -m morph.zoo add NAME RUN_DIR`` (which writes all three from a
finished run directory) and listed with ``python -m morph.zoo``. ``zoo:NAME`` is understood
wherever morph loads a checkpoint (:func:`morph.checkpoint.load_checkpoint`).
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from pathlib import Path

PREFIX: str = "zoo:"
"""How a zoo entry is named where a checkpoint path is expected."""

ZOO_DIR: Path = Path(__file__).resolve().parent
"""Where the entries live (inside the installed package)."""

AGENT_FILE, EVAL_FILE, CONFIG_FILE = "agent.pt", "eval.csv", "config.json"
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


@dataclass(frozen=True)
class ZooEntry:
    """One trained agent of the zoo.

    Attributes:
        name: its name (``zoo:NAME``).
        folder: its folder.
        success: final success rate per evaluated morphology (``eval.csv``).
        command: the command that trained it (``config.json``'s ``argv``).
        train_envs: the morphologies it was trained on.
        total_steps: its training length in env steps.
    """

    name: str
    folder: Path
    success: dict[str, float]
    command: str
    train_envs: tuple[str, ...]
    total_steps: int

    @property
    def agent_file(self) -> Path:
        """The agent file (:data:`AGENT_FILE`)."""
        return self.folder / AGENT_FILE


def is_zoo(source: object) -> bool:
    """Whether ``source`` names a zoo entry (``zoo:NAME``)."""
    return str(source).startswith(PREFIX)


def entry(name: str, root: Path = ZOO_DIR) -> ZooEntry:
    """The entry ``name`` (with or without the ``zoo:`` prefix).

    Raises:
        ValueError: if there is no such entry; the message lists the entries there are.
    """
    name = name[len(PREFIX) :] if is_zoo(name) else name
    folder = root / name
    if not NAME_PATTERN.match(name) or not (folder / AGENT_FILE).is_file():
        known = ", ".join(e.name for e in entries(root)) or "none"
        raise ValueError(f"no zoo entry {name!r}; the zoo has: {known}")
    config = json.loads((folder / CONFIG_FILE).read_text())
    with open(folder / EVAL_FILE, newline="") as f:
        success = {row["morphology"]: float(row["success_rate"]) for row in csv.DictReader(f)}
    return ZooEntry(
        name=name,
        folder=folder,
        success=success,
        command=" ".join(["python -m morph.train", *_flags(config.get("argv", []))]),
        train_envs=tuple(config.get("envs", ())),
        total_steps=int(config.get("total_steps", 0)),
    )


def entries(root: Path = ZOO_DIR) -> list[ZooEntry]:
    """Every entry, by name."""
    names = sorted(p.name for p in root.iterdir() if (p / AGENT_FILE).is_file())
    return [entry(n, root) for n in names]


def resolve(source: str | Path) -> Path:
    """``zoo:NAME`` -> its agent file; any other path as given."""
    return entry(str(source)).agent_file if is_zoo(source) else Path(source)


def _flags(argv: list[str]) -> list[str]:
    """The flags of a recorded ``sys.argv``, without the program path and what only says where
    and how that run printed (``--run-dir``, ``--no-progress``, ``--resume``)."""
    out: list[str] = []
    skip = False
    for arg in argv[1:]:
        if skip:
            skip = False
            continue
        if arg == "--run-dir":
            skip = True
            continue
        if arg.startswith("--run-dir=") or arg in ("--no-progress", "--resume"):
            continue
        out.append(arg)
    return out
