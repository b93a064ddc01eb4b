"""Checkpoint files: atomic writes, safe loads, and the random-number-generator state.

Payload convention (a ``dict``)::

    format_version  int   FORMAT_VERSION (set by save_checkpoint)
    backbone        str   the registered backbone name, checked by load_checkpoint
    agent           dict  SACAgent.state_dict()
    ...                   anything else the trainer needs (step counts, replay state, rng state)

Every value must be loadable by ``torch.load(weights_only=True)``: tensors, ``int`` (of any size),
``float``, ``bool``, ``str``, ``None`` and ``dict`` / ``list`` / ``tuple`` of these.
:func:`save_checkpoint` checks this before writing, so a bad payload fails at save time with the
offending key, not at the next load. ``torch.save`` streams into :func:`morph.atomic.atomic_open`
(so a large replay buffer is never held twice in memory): a temporary file in the same directory,
fsynced, moved over ``path`` with ``os.replace``, then the directory fsynced. A reader sees the
old or the new checkpoint, never a part of one.
"""

from __future__ import annotations

import os
import pickle
import random
import re
import warnings
import zipfile
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from morph.atomic import atomic_open

FORMAT_VERSION: int = 1
"""Version of the payload layout; bumped when a reader of the old layout would misread the new."""

_SCALARS = (bool, int, float, str, type(None))

_UNSAFE_GLOBAL = re.compile(r"unsupported (?:global: )?GLOBAL (\S+)", re.IGNORECASE)
"""Where torch's weights_only refusal names the global (class or function) a file asks for."""


def save_checkpoint(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> None:
    """Write ``payload`` (see the module docstring) to ``path`` atomically.

    Raises:
        ValueError: if ``payload`` has no string ``backbone``, a ``format_version`` other than
            :data:`FORMAT_VERSION`, or a value ``torch.load(weights_only=True)`` could not read.
    """
    path = Path(path)
    if not isinstance(payload.get("backbone"), str):
        raise ValueError(
            f"checkpoint payload needs a 'backbone' str (the registered name); got "
            f"{payload.get('backbone')!r}"
        )
    version = payload.get("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise ValueError(
            f"checkpoint payload has format_version={version!r}; this morph writes {FORMAT_VERSION}"
        )
    _check_weights_only_safe(payload, "payload")
    data = {**payload, "format_version": FORMAT_VERSION}
    with atomic_open(path, sync_dir=True) as f:
        torch.save(data, f)


def load_checkpoint(
    path: str | os.PathLike[str], *, expected_backbone: str | None = None, mmap: bool = False
) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`, on the CPU, with ``weights_only``.

    Args:
        path: the checkpoint file, or ``zoo:NAME`` (:mod:`morph.zoo`).
        expected_backbone: if given, the checkpoint's ``backbone`` must equal it.
        mmap: map the tensors' storage from the file instead of reading it (``torch.load``'s
            ``mmap``): a cheap look at the counters of a checkpoint with a large replay buffer.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: if the file is truncated or corrupt, holds objects that ``weights_only``
            loading refuses, has no or an unknown ``format_version``, or is of another backbone.
    """
    if str(path).startswith("zoo:"):  # a zoo entry's agent file (morph.zoo)
        from morph.zoo import resolve

        path = resolve(str(path))
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist (or is not a file)")
    try:
        with warnings.catch_warnings():
            # torch warns about the pickle protocol of files it did not write; the error says more
            warnings.filterwarnings("ignore", message=".*pickle protocol", category=UserWarning)
            data = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as err:
        # torch reports both a disallowed global and garbage bytes as "Weights only load failed";
        # only the former names the global ("Unsupported global: GLOBAL x" for a class outside
        # the allow-list, "unsupported GLOBAL x whose module x is blocked" for os, builtins...).
        match = _UNSAFE_GLOBAL.search(str(err))
        if match:
            raise ValueError(
                f"checkpoint {path} holds code or objects that morph will not load (it refers to "
                f"{match.group(1)}): a morph checkpoint holds only tensors, numbers, strings and "
                "containers of them"
            ) from None
        if not zipfile.is_zipfile(path):
            raise ValueError(_not_a_zip(path)) from None
        raise ValueError(
            f"checkpoint {path} is truncated or corrupt (not a torch.save file morph can read): "
            f"{_detail(err)}"
        ) from None
    except PermissionError as err:
        raise ValueError(f"checkpoint {path} could not be read: {err.strerror or err}") from None
    # (torch reports a truncated archive as an OSError too, and arbitrary bytes as the rest)
    except (
        RuntimeError,
        EOFError,
        OSError,
        zipfile.BadZipFile,
        ValueError,
        KeyError,
        IndexError,
    ) as err:
        if not zipfile.is_zipfile(path):
            raise ValueError(_not_a_zip(path)) from None
        raise ValueError(
            f"checkpoint {path} is truncated or corrupt (could not be read by torch.load): "
            f"{_first_line(err)}"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"checkpoint {path} must hold a dict; got {type(data).__name__}")
    if "format_version" not in data:
        raise ValueError(
            f"checkpoint {path} has no 'format_version' key: not a morph checkpoint (keys: "
            f"{sorted(map(str, data))[:8]})"
        )
    version = data["format_version"]
    if version != FORMAT_VERSION:
        raise ValueError(
            f"checkpoint {path} has format_version={version!r}; this morph reads {FORMAT_VERSION}"
        )
    if expected_backbone is not None and data.get("backbone") != expected_backbone:
        raise ValueError(
            f"checkpoint {path} is of backbone {data.get('backbone')!r}, but backbone "
            f"{expected_backbone!r} was asked for"
        )
    return data


def capture_rng_state(np_rng: np.random.Generator | None = None) -> dict[str, Any]:
    """The state of every random number generator a run draws from, weights_only-representable.

    Covers python's ``random``, numpy's global generator, ``np_rng`` (if given: its
    ``bit_generator.state``, whose PCG64 words are 128-bit python ints; ``torch.load`` with
    ``weights_only=True`` reads those), torch's CPU generator and, when CUDA is available, every
    CUDA device's generator. Generators owned by objects (the agent's, the replay buffer's) travel
    in those objects' own ``state_dict``.
    """
    version, words, gauss = random.getstate()
    np_global = np.random.get_state(legacy=False)
    state: dict[str, Any] = {
        "python": {"version": version, "state": list(words), "gauss": gauss},
        "numpy_global": {
            "bit_generator": np_global["bit_generator"],
            "key": [int(x) for x in np_global["state"]["key"]],
            "pos": int(np_global["state"]["pos"]),
            "has_gauss": int(np_global["has_gauss"]),
            "gauss": float(np_global["gauss"]),
        },
        "numpy_generator": None if np_rng is None else _plain(np_rng.bit_generator.state),
        "torch": torch.get_rng_state(),
        "torch_cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
    }
    return state


def restore_rng_state(state: Mapping[str, Any], np_rng: np.random.Generator | None = None) -> None:
    """Inverse of :func:`capture_rng_state` (``np_rng`` must use the same bit generator)."""
    py = state["python"]
    random.setstate((py["version"], tuple(py["state"]), py["gauss"]))
    g = state["numpy_global"]
    np.random.set_state(
        (
            g["bit_generator"],
            np.asarray(g["key"], dtype=np.uint32),
            g["pos"],
            g["has_gauss"],
            g["gauss"],
        )
    )
    saved = state.get("numpy_generator")
    if np_rng is not None:
        if saved is None:
            raise ValueError("rng state holds no numpy Generator state, but np_rng was given")
        name = type(np_rng.bit_generator).__name__
        if saved.get("bit_generator") != name:
            raise ValueError(
                f"rng state is of bit generator {saved.get('bit_generator')!r}; np_rng uses {name!r}"
            )
        np_rng.bit_generator.state = _numpy_state(saved)
    torch.set_rng_state(state["torch"])
    cuda = state.get("torch_cuda")
    if cuda is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(cuda)


def _plain(value: Any) -> Any:
    """numpy scalars/arrays inside a bit-generator state -> python ints/floats/lists."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _numpy_state(value: Any) -> Any:
    """Inverse of :func:`_plain`."""
    if isinstance(value, Mapping):
        if "__ndarray__" in value:
            return np.asarray(value["__ndarray__"], dtype=value["dtype"])
        return {k: _numpy_state(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_numpy_state(v) for v in value]
    return value


def _check_weights_only_safe(value: Any, where: str) -> None:
    # Exact types: subclasses (numpy scalars subclass float, named tuples subclass tuple) pickle
    # by reference to their class, which weights_only loading refuses.
    if type(value) in _SCALARS or type(value) in (torch.Tensor, torch.nn.Parameter, torch.Size):
        return
    if type(value) in (dict, OrderedDict):
        for k, v in value.items():
            if type(k) not in _SCALARS:
                raise ValueError(f"{where} has a key of type {type(k).__name__}; use str or int")
            _check_weights_only_safe(v, f"{where}[{k!r}]")
        return
    if type(value) in (list, tuple):
        for i, v in enumerate(value):
            _check_weights_only_safe(v, f"{where}[{i}]")
        return
    raise ValueError(
        f"{where} is a {type(value).__name__}, which torch.load(weights_only=True) cannot read; "
        "use tensors, python numbers, strings, None, dicts, lists or tuples"
    )


def _first_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if _plain_line(line)]
    return lines[0] if lines else type(err).__name__


def _not_a_zip(path: Path) -> str:
    """The error for a file that is not a zip archive, which every file torch.save writes is.
    Other bytes go to torch.load's legacy reader (still ``weights_only``, so a hostile legacy
    file is named as such first), whose errors on arbitrary bytes (bare ``KeyError``s, "unsupported
    operand") say nothing to a user."""
    return (
        f"checkpoint {path} is truncated or corrupt, or not a checkpoint at all: it is not the "
        "zip archive torch.save writes"
    )


def _detail(err: BaseException) -> str:
    """The informative line of a weights_only unpickling error (torch puts it near the end),
    without torch's advice to load with ``weights_only=False``, which morph never gives."""
    match = re.search(r"WeightsUnpickler error:\s*(.+)", str(err))
    if match and _plain_line(match.group(1)):
        return match.group(1).strip()
    return _first_line(err)


def _plain_line(line: str) -> bool:
    """A non-empty line of an error that does not talk about ``weights_only``."""
    return bool(line.strip()) and "weights_only" not in line and "Weights only" not in line
