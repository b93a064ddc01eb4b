"""morph.provenance: the commit recorded with results."""

from __future__ import annotations

import re
import subprocess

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
