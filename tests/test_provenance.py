"""morph.provenance: the commit recorded with results."""

from __future__ import annotations

import re
import subprocess

import pytest

from morph import provenance


def test_git_commit_is_a_commit_of_this_checkout_or_unknown():
    commit = provenance.git_commit()
    assert re.fullmatch(r"[0-9a-f]{7,40}(\+dirty)?|unknown", commit), commit
    full = provenance.git_commit(short=False)
    if commit != "unknown":
        assert full.removesuffix("+dirty").startswith(commit.removesuffix("+dirty"))
        assert len(full.removesuffix("+dirty")) == 40


def test_git_commit_without_git_is_unknown(monkeypatch):
    def missing(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(subprocess, "run", missing)
    assert provenance.git_commit() == "unknown"


def test_only_code_edits_make_a_checkout_dirty(tmp_path):
    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    try:
        git("init", "-q")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("git is not available")
    git("config", "user.email", "ci@example.com")
    git("config", "user.name", "ci")
    (tmp_path / "morph").mkdir()
    (tmp_path / "docs" / "results").mkdir(parents=True)
    (tmp_path / "morph" / "code.py").write_text("x = 1\n")
    (tmp_path / "docs" / "results" / "table.csv").write_text("a\n1\n")
    (tmp_path / "README.md").write_text("# r\n")
    git("add", "-A")
    git("commit", "-qm", "init")
    clean = provenance.describe(tmp_path / "morph")
    assert re.fullmatch(r"[0-9a-f]{7,40}", clean), clean

    # A rebuilt report, an edited page, a new untracked run: still the committed code.
    (tmp_path / "docs" / "results" / "table.csv").write_text("a\n2\n")
    (tmp_path / "README.md").write_text("# r, edited\n")
    (tmp_path / "morph" / "new.py").write_text("y = 2\n")
    assert provenance.describe(tmp_path / "morph") == clean

    (tmp_path / "morph" / "code.py").write_text("x = 2\n")
    assert provenance.describe(tmp_path / "docs") == clean + "+dirty"
