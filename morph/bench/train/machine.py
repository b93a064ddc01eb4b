"""What the benchmark records about the machine it ran on, beside its results.

Throughput depends on the CPU (its vector extensions above all), the library versions and the
other work sharing the machine, so every result carries the CPU model and flags, the versions, the
commit, the date and the load average (:func:`load_average`, printed around every run).
"""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
from pathlib import Path
from typing import Any

import torch

from morph.provenance import git_commit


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
