"""Training: ``python -m morph.train --backbone gru``.

* :mod:`morph.train.loop`: :class:`Trainer`, which builds a run from its config and runs the loop
  (act, step, store, update; log, evaluate, checkpoint);
* :mod:`morph.train.resume`: resuming and extending a run from its directory;
* :mod:`morph.train.cli`: the command line (:func:`main`, :func:`build_parser`).

The names below are imported on first use, so ``python -m morph.train --help`` and the sweep's
reading of the flags do not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "Trainer": "loop",
    "Stopped": "loop",
    "finetune_sac_config": "loop",
    "describe_parameters": "loop",
    "run_warnings": "loop",
    "resumed_config": "resume",
    "main": "cli",
    "build_parser": "cli",
    "config_from_args": "cli",
    "auto_compile": "cli",
    "cxx_compiler": "cli",
    "AUTO_COMPILE_MIN_STEPS": "cli",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'morph.train' has no attribute {name!r}")
    return getattr(importlib.import_module(f"morph.train.{_EXPORTS[name]}"), name)
