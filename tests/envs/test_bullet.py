"""PyBullet is imported without its build-time banner."""

from __future__ import annotations

import subprocess
import sys


def test_importing_morph_envs_prints_nothing() -> None:
    out = subprocess.run(
        [sys.executable, "-c", "import morph.envs"], capture_output=True, text=True, check=True
    )
    assert "pybullet build time" not in out.stdout + out.stderr
    assert out.stdout == "" and out.stderr == ""
